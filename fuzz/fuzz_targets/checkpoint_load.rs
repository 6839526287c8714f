//! Checkpoint loading: any `checkpoint.json` and `ema.safetensors` give a policy or a typed
//! error, never a panic; a policy that loads also predicts a chunk without one.
//! `XDIFF_FUZZ_VERBOSE=1` prints each result.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use xdiffusion_fuzz::{checkpoint_one, scratch_dir, write_seeds_if_asked};

fuzz_target!(init: write_seeds_if_asked(), |data: &[u8]| {
    static DIR: OnceLock<std::path::PathBuf> = OnceLock::new();
    let dir = DIR.get_or_init(|| scratch_dir("checkpoint"));
    let r = checkpoint_one(dir, data);
    if std::env::var_os("XDIFF_FUZZ_VERBOSE").is_some() {
        eprintln!("{r:?}");
    }
});

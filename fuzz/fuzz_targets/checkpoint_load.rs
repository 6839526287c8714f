//! Checkpoint loading: any `checkpoint.json` and `ema.safetensors` give a policy or a typed
//! error, never a panic. A policy that loads must also predict a chunk and select its
//! executed actions without a panic (what `eval` does next).
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use xdiffusion::diffusion::Policy;
use xdiffusion_fuzz::{scratch_dir, split_checkpoint, write_checkpoint, write_seeds_if_asked};

fuzz_target!(init: write_seeds_if_asked(), |data: &[u8]| {
    static DIR: OnceLock<std::path::PathBuf> = OnceLock::new();
    let dir = DIR.get_or_init(|| scratch_dir("checkpoint"));
    let Some((json, weights)) = split_checkpoint(data) else {
        return;
    };
    write_checkpoint(dir, json, weights);
    let loaded = Policy::load(dir);
    if std::env::var_os("XDIFF_FUZZ_VERBOSE").is_some() {
        eprintln!("{:?}", loaded.as_ref().map(|p| p.shape()).map_err(|e| e.to_string()));
    }
    let Ok(policy) = loaded else {
        return;
    };
    let shape = policy.shape();
    let obs = vec![0.25f32; shape.cond_dim];
    if let Ok(chunk) = policy.predict(&obs, 1) {
        let _ = policy.executable(&chunk);
    }
});

//! MCAP dataset decoding: any bytes give a dataset or a typed error, never a panic, an abort
//! or an allocation beyond what the bytes hold. Framed inputs (first byte 1) are rebuilt into
//! a well-formed MCAP first, so that mutations reach the message decoders behind the chunk
//! CRCs. `XDIFF_FUZZ_VERBOSE=1` prints each result.
#![no_main]

use libfuzzer_sys::fuzz_target;
use xdiffusion_fuzz::{mcap_one, write_seeds_if_asked};

fuzz_target!(init: write_seeds_if_asked(), |data: &[u8]| {
    let r = mcap_one(data);
    if std::env::var_os("XDIFF_FUZZ_VERBOSE").is_some() {
        eprintln!("{r:?}");
    }
});

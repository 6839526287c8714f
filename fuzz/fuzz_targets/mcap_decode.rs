//! MCAP dataset decoding: any bytes give a dataset or a typed error, never a panic, an abort
//! or an allocation beyond what the bytes hold. Framed inputs (first byte 1) are rebuilt into
//! a well-formed MCAP first, so that mutations reach the message decoders behind the chunk
//! CRCs.
#![no_main]

use libfuzzer_sys::fuzz_target;
use xdiffusion_fuzz::{FRAMED, framed_to_mcap, write_seeds_if_asked};

fuzz_target!(init: write_seeds_if_asked(), |data: &[u8]| {
    let bytes = match data.first() {
        Some(&FRAMED) => match framed_to_mcap(data) {
            Some(b) => b,
            None => return,
        },
        _ => data.to_vec(),
    };
    let decoded = xdiffusion::data::decode_dataset(&bytes);
    if std::env::var_os("XDIFF_FUZZ_VERBOSE").is_some() {
        eprintln!("{:?}", decoded.as_ref().map(|d| d.len()).map_err(|e| e.to_string()));
    }
    if let Ok(ds) = decoded {
        // What `inspect` does with a dataset that decodes.
        let _ = xdiffusion::data::DatasetSummary::new(&ds).to_text();
    }
});

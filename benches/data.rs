//! Writing and reading a 100-episode synthetic dataset (120 steps, 4 keypoints, 14 frames per
//! step; the synthetic defaults, about one real 12 s demo each).
//!
//! Run: `cargo bench --bench data`. Throughput is reported against the *file* size (MB of
//! MCAP) and against episodes; bytes per episode are printed first.

use divan::Bencher;
use divan::counter::{BytesCount, ItemsCount};
use xdiffusion::data::synthetic::{self, SyntheticConfig};
use xdiffusion::data::{Dataset, decode_dataset, encode_dataset, read_dataset, write_dataset};

const EPISODES: usize = 100;

fn dataset() -> Dataset {
    synthetic::dataset(EPISODES, 0, &SyntheticConfig::default())
}

fn main() {
    let ds = dataset();
    let bytes = encode_dataset(&ds).expect("encode");
    println!(
        "{EPISODES} episodes, {} steps: {} bytes, {:.0} bytes/episode",
        ds.total_steps(),
        bytes.len(),
        bytes.len() as f64 / EPISODES as f64
    );
    divan::main();
}

/// Encode to an in-memory MCAP (no disk).
#[divan::bench(sample_count = 10)]
fn encode(bencher: Bencher) {
    let ds = dataset();
    let n = encode_dataset(&ds).expect("encode").len();
    bencher
        .counter(BytesCount::new(n))
        .counter(ItemsCount::new(EPISODES))
        .bench(|| encode_dataset(divan::black_box(&ds)).expect("encode"));
}

/// Decode an in-memory MCAP back to a `Dataset`.
#[divan::bench(sample_count = 10)]
fn decode(bencher: Bencher) {
    let bytes = encode_dataset(&dataset()).expect("encode");
    bencher
        .counter(BytesCount::new(bytes.len()))
        .counter(ItemsCount::new(EPISODES))
        .bench(|| decode_dataset(divan::black_box(&bytes)).expect("decode"));
}

/// Atomic write to a file in the temp dir, fsync included.
#[divan::bench(sample_count = 10)]
fn write_file(bencher: Bencher) {
    let ds = dataset();
    let path = std::env::temp_dir().join(format!("xdiff-bench-{}.mcap", std::process::id()));
    let n = encode_dataset(&ds).expect("encode").len();
    bencher
        .counter(BytesCount::new(n))
        .counter(ItemsCount::new(EPISODES))
        .bench(|| write_dataset(&path, &ds).expect("write"));
    let _ = std::fs::remove_file(&path);
}

/// Read a file back (read + decode).
#[divan::bench(sample_count = 10)]
fn read_file(bencher: Bencher) {
    let ds = dataset();
    let path = std::env::temp_dir().join(format!("xdiff-bench-r-{}.mcap", std::process::id()));
    write_dataset(&path, &ds).expect("write");
    let n = std::fs::metadata(&path).expect("stat").len() as usize;
    bencher
        .counter(BytesCount::new(n))
        .counter(ItemsCount::new(EPISODES))
        .bench(|| read_dataset(&path).expect("read"));
    let _ = std::fs::remove_file(&path);
}

//! Integration tests of one area, one test binary: datasets: the file utilities, demo generation,
//! MCAP round trips, the LeRobot export read by pyarrow. Each file is a module; `cargo test
//! --release --test data` runs them all, `cargo test --release --test data <module>::` one file's
//! (docs/experiments/tools.md).

mod data_fsutil;
mod data_generate;
mod data_mcap;
mod export_interop;

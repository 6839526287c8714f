//! Integration tests of one area, one test binary: hostile input to the CLI and the decoders (issue
//! 20), the fuzz regressions. Each file is a module; `cargo test --release --test cli` runs them
//! all, `cargo test --release --test cli <module>::` one file's (docs/experiments/tools.md).

mod bad_input;

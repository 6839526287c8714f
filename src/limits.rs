//! Named limits on every count and size a user or a file can ask for.
//!
//! Counts drive allocations (one simulated scene per rollout, a `batch × hidden` activation,
//! one thread per `--threads`), so an unchecked `--rollouts 1e12` aborts on allocation instead
//! of failing. Each limit is checked at the edge (CLI flags, study TOML, checkpoint JSON), and
//! its error names the limit, so a user knows which knob to turn. The bounds are far above any
//! run of the paper's protocol (100 rollouts, batch 256, hidden 256), and low enough that the
//! memory they imply fits a workstation.

/// A count or size outside its limit, or a seed range that would wrap.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LimitError {
    #[error("{field} = {value}: {what} must be in {min}..={max} (limit {name})")]
    OutOfRange {
        /// The flag or field that carried the value (`--rollouts`, `train.hidden`).
        field: String,
        value: u64,
        what: &'static str,
        min: u64,
        max: u64,
        /// The limit's name, as in this module (`MAX_ROLLOUTS`).
        name: &'static str,
    },
    #[error(
        "{field}: {count} seeds from {first} run past the largest seed, {}",
        u64::MAX
    )]
    SeedOverflow {
        field: String,
        first: u64,
        count: u64,
    },
}

impl LimitError {
    /// The message without the field name, for errors that name the field themselves.
    pub fn problem(&self) -> String {
        match self {
            LimitError::OutOfRange {
                value,
                what,
                min,
                max,
                name,
                ..
            } => format!("is {value}: {what} must be in {min}..={max} (limit {name})"),
            LimitError::SeedOverflow { first, count, .. } => {
                format!(
                    "{count} seeds from {first} run past the largest seed, {}",
                    u64::MAX
                )
            }
        }
    }
}

/// One named bound `min..=max`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limit {
    pub name: &'static str,
    /// What is counted, for the message.
    pub what: &'static str,
    pub min: u64,
    pub max: u64,
}

impl Limit {
    /// `value` if it lies in `min..=max`; otherwise an error naming `field` and the limit.
    pub fn check(&self, field: &str, value: u64) -> Result<u64, LimitError> {
        if (self.min..=self.max).contains(&value) {
            Ok(value)
        } else {
            Err(LimitError::OutOfRange {
                field: field.to_string(),
                value,
                what: self.what,
                min: self.min,
                max: self.max,
                name: self.name,
            })
        }
    }

    /// [`Self::check`] for a `usize` count (every `usize` fits a `u64` on supported targets).
    pub fn check_usize(&self, field: &str, value: usize) -> Result<usize, LimitError> {
        self.check(field, value as u64).map(|v| v as usize)
    }
}

/// Test rollouts per evaluation: all run in lockstep, one physics scene each (≈ 1 MB).
pub const MAX_ROLLOUTS: Limit = Limit {
    name: "MAX_ROLLOUTS",
    what: "rollouts per evaluation",
    min: 1,
    max: 10_000,
};

/// Episodes per `generate`: every episode is held in memory until the file is written, and
/// training seeds stay below the test seeds anyway.
pub const MAX_EPISODES: Limit = Limit {
    name: "MAX_EPISODES",
    what: "episodes per dataset",
    min: 1,
    max: crate::eval::FIRST_TEST_SEED,
};

/// Demos per body of one training run ([`crate::generate::DemoSpec`] gives each data seed a
/// block of this many episode seeds).
pub const MAX_DEMOS: Limit = Limit {
    name: "MAX_DEMOS",
    what: "demos per body",
    min: 0,
    max: 1000,
};

/// Noise draws averaged per (window, k) by the classifier: rows of every batched call.
pub const MAX_DRAWS: Limit = Limit {
    name: "MAX_DRAWS",
    what: "noise draws per step",
    min: 1,
    max: 1024,
};

/// Training batch size: `batch × hidden` activations per layer.
pub const MAX_BATCH: Limit = Limit {
    name: "MAX_BATCH",
    what: "batch size",
    min: 1,
    max: 8192,
};

/// Width of a network layer (MLP hidden width, U-Net channels, step embedding): weights grow
/// with its square.
pub const MAX_WIDTH: Limit = Limit {
    name: "MAX_WIDTH",
    what: "layer width",
    min: 1,
    max: 4096,
};

/// Trainable parameters of one network (an upper estimate, before anything is allocated):
/// four copies are kept (weights, EMA, two AdamW moments), 1.6 GB at this limit. The
/// reference's largest U-Net has 65 M.
pub const MAX_PARAMS: Limit = Limit {
    name: "MAX_PARAMS",
    what: "network parameters",
    min: 1,
    max: 100_000_000,
};

/// Residual blocks of the MLP, levels of the U-Net, U-Net kernel size.
pub const MAX_DEPTH: Limit = Limit {
    name: "MAX_DEPTH",
    what: "network depth or kernel size",
    min: 1,
    max: 64,
};

/// Dimensions of a network's input or output (T_p, A, T_o·S): real ones are below 200.
pub const MAX_NET_DIM: Limit = Limit {
    name: "MAX_NET_DIM",
    what: "network input/output size",
    min: 1,
    max: 65_536,
};

/// Optimizer steps (the trainer keeps one loss per step).
pub const MAX_STEPS: Limit = Limit {
    name: "MAX_STEPS",
    what: "optimizer steps",
    min: 1,
    max: 100_000_000,
};

/// Cells of a study in flight at once: each holds its datasets and networks.
pub const MAX_PARALLEL_CELLS: Limit = Limit {
    name: "MAX_PARALLEL_CELLS",
    what: "cells in flight",
    min: 1,
    max: 256,
};

/// How many threads per core `--threads` may ask for.
pub const THREADS_PER_CORE: u64 = 4;

/// Worker threads: at most [`THREADS_PER_CORE`] per core of this machine. More never speeds
/// anything up, and an unbounded count spawns threads until memory runs out.
pub fn max_threads() -> Limit {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
    Limit {
        name: "MAX_THREADS (4 per core)",
        what: "worker threads",
        min: 1,
        max: THREADS_PER_CORE * cores,
    }
}

/// The inclusive seed range `first ..= first + count − 1`, or an error if it would wrap past
/// `u64::MAX` (a wrapped range would silently reuse seed 0 and the training seeds after it).
/// `count` must be ≥ 1.
pub fn seed_range(field: &str, first: u64, count: u64) -> Result<(u64, u64), LimitError> {
    count
        .checked_sub(1)
        .and_then(|n| first.checked_add(n))
        .map(|last| (first, last))
        .ok_or_else(|| LimitError::SeedOverflow {
            field: field.to_string(),
            first,
            count,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_limit_names_itself_and_the_field() {
        assert_eq!(MAX_ROLLOUTS.check("--rollouts", 100), Ok(100));
        let e = MAX_ROLLOUTS.check("--rollouts", u64::MAX).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("--rollouts") && text.contains("MAX_ROLLOUTS"),
            "{text}"
        );
        assert!(MAX_ROLLOUTS.check("--rollouts", 0).is_err());
        assert!(max_threads().check("--threads", 1).is_ok());
        assert!(max_threads().check("--threads", 1 << 40).is_err());
    }

    #[test]
    fn seed_ranges_never_wrap() {
        assert_eq!(seed_range("s", 5, 1), Ok((5, 5)));
        assert_eq!(seed_range("s", u64::MAX, 1), Ok((u64::MAX, u64::MAX)));
        assert!(seed_range("s", u64::MAX, 2).is_err());
        assert!(seed_range("s", u64::MAX - 5, 7).is_err());
        assert!(seed_range("s", 0, 0).is_err());
    }
}

//! Classifier and k* speed at the task shapes: A = 10, T_p = 16, cond = T_o·S = 2·30 = 60.
//!
//! - `p_robot`: one forward of the default MLP classifier (128 × 2) at batch 4096;
//! - `curves`: full k* curves (K = 100, M = 8) for 100 human windows, i.e. 80 000 rows;
//! - `refined`: k* at τ ∈ {0.5, 0.45, 0.4} from a stride-10 grid with refinement;
//! - `train_step`-level cost is in the report of `Classifier::train` (`steps_per_s`).
//!
//! ```text
//! cargo bench --bench kstar
//! RAYON_NUM_THREADS=1 cargo bench --bench kstar     # one thread
//! ```

use chacha20::ChaCha8Rng;
use divan::Bencher;
use rand::{RngExt, SeedableRng};
use xdiffusion::diffusion::{BetaSchedule, K, NoiseSchedule, Normalizer, ObsActNormalizer, Window};
use xdiffusion::policy_data::{HUMAN_TAG, ROBOT_TAG};
use xdiffusion::xdiff::classifier::{Classifier, ClassifierConfig};
use xdiffusion::xdiff::kstar::{self, KstarConfig, REPORT_TAUS};

const TO: usize = 2;
const TP: usize = 16;
const A: usize = 10;
const S: usize = 30;

fn windows(tag: u32, n: usize, seed: u64) -> Vec<Window> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|i| Window {
            obs: (0..TO * S).map(|_| r.random_range(-1.0..1.0)).collect(),
            actions: (0..TP * A).map(|_| r.random_range(-1.0..1.0)).collect(),
            episode: i / 20,
            tag,
            current: i % 20,
        })
        .collect()
}

struct Setup {
    clf: Classifier,
    human: Vec<Window>,
    norm: ObsActNormalizer,
    schedule: NoiseSchedule,
}

fn setup() -> Setup {
    let robot = windows(ROBOT_TAG, 200, 1);
    let human = windows(HUMAN_TAG, 100, 2);
    let mut all = robot.clone();
    all.extend(human.iter().cloned());
    let norm = ObsActNormalizer {
        obs: Normalizer::fit(all.iter().flat_map(|w| w.obs.chunks(S)), S, "obs").unwrap(),
        action: Normalizer::fit(all.iter().flat_map(|w| w.actions.chunks(A)), A, "act").unwrap(),
    };
    let schedule = NoiseSchedule::new(BetaSchedule::SquaredcosCapV2, K).unwrap();
    // Synthetic windows, not the unified layout: no planar shift.
    let cfg = ClassifierConfig {
        steps: 20,
        shift_m: 0.0,
        ..ClassifierConfig::quick()
    };
    let (clf, _) = Classifier::train(&cfg, &all, &norm, &schedule).unwrap();
    Setup {
        clf,
        human,
        norm,
        schedule,
    }
}

fn main() {
    divan::main();
}

#[divan::bench(sample_count = 10)]
fn p_robot(b: Bencher) {
    let s = setup();
    let n = 4096;
    let k: Vec<u16> = (0..n).map(|i| (i % K) as u16).collect();
    let x: Vec<f32> = (0..n * TP * A).map(|i| (i as f32 * 0.37).sin()).collect();
    let o: Vec<f32> = (0..n * TO * S).map(|i| (i as f32 * 0.11).cos()).collect();
    b.bench(|| s.clf.p_robot(&k, &x, &o).unwrap());
}

#[divan::bench(sample_count = 5)]
fn curves(b: Bencher) {
    let s = setup();
    let cfg = KstarConfig::default();
    b.bench(|| kstar::curves(&s.clf, &s.human, &s.norm, &s.schedule, &cfg).unwrap());
}

#[divan::bench(sample_count = 5)]
fn refined(b: Bencher) {
    let s = setup();
    let cfg = KstarConfig::default();
    b.bench(|| {
        kstar::kstars_refined(
            &s.clf,
            &s.human,
            &s.norm,
            &s.schedule,
            &cfg,
            &REPORT_TAUS,
            10,
        )
        .unwrap()
    });
}

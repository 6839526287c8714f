//! Helpers shared by the integration tests.
#![allow(dead_code)]

use xdiffusion::embodiment::panda::{N_JOINTS, Panda};
use xdiffusion::sim::Sim;

/// Checks the Panda's limits after every physics step: the position limits are never passed,
/// the velocity limits never by more than 1%.
#[derive(Default)]
pub struct LimitMonitor {
    pub steps: usize,
    pub max_velocity_ratio: [f64; N_JOINTS],
}

impl LimitMonitor {
    pub fn check(&mut self, panda: &Panda, sim: &Sim) {
        let lim = &panda.model.limits;
        let (q, qd) = (panda.q(sim), panda.qd(sim));
        for i in 0..N_JOINTS {
            assert!(
                q[i] >= lim.lower[i] && q[i] <= lim.upper[i],
                "step {}: joint {} at {} rad, outside [{}, {}]",
                self.steps,
                i + 1,
                q[i],
                lim.lower[i],
                lim.upper[i]
            );
            let r = qd[i].abs() / lim.velocity[i];
            assert!(
                r <= 1.01,
                "step {}: joint {} at {:.4} rad/s, {:.2}% of its limit {}",
                self.steps,
                i + 1,
                qd[i],
                100.0 * r,
                lim.velocity[i]
            );
            self.max_velocity_ratio[i] = self.max_velocity_ratio[i].max(r);
        }
        self.steps += 1;
    }
}

//! The cell runner of `xdiff study`: one cell = generate (or reuse) the demos, train the method,
//! roll it out on the Panda.
//!
//! Everything a cell computes is a pure function of the cell and the config, so the harness can
//! resume, shard and run cells in any order. What several cells share goes through the
//! content-hash cache: the robot demos (per task, seed and robot-demo count, shared across
//! gaps), the human demos with their replay labels (per task, gap and seed, shared across
//! methods and robot-demo counts; robot-only loads them too, for the replay-feasible share of
//! its cell), x-diffusion's k*, and each trained policy's report and rollouts, keyed by the
//! fingerprint of the trainer's inputs ([`method::Prepared::fingerprint`]).

use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::config::StudyConfig;
use super::{Cell, CellContext, CellOutcome, CellRunner, StudyError};
use crate::data::{Dataset, decode_dataset, encode_dataset};
use crate::embodiment::panda::PandaModel;
use crate::eval::{FIRST_TEST_SEED, evaluate};
use crate::generate::{DemoSpec, demos};
use crate::method::{self, KstarReport, MethodConfig, TrainedActor};
use crate::task;

/// The runner behind `xdiff study`.
pub struct XdiffRunner {
    model: Arc<PandaModel>,
}

impl Default for XdiffRunner {
    fn default() -> Self {
        Self {
            model: Arc::new(PandaModel::embedded()),
        }
    }
}

/// The classifier summary of a k\* report, with its fallback, for `results.json`.
fn classifier_json(k: &KstarReport) -> serde_json::Value {
    let mut v = serde_json::to_value(&k.classifier).unwrap_or_default();
    if let Some(o) = v.as_object_mut() {
        o.insert("fallback".into(), serde_json::json!(k.fallback));
        o.remove("fit_s");
        o.remove("curves_s");
    }
    v
}

fn quantiles_json(s: &crate::xdiff::kstar::KstarSummary) -> serde_json::Value {
    let q = &s.kstar;
    serde_json::json!({
        "p10": q.p10, "p25": q.p25, "p50": q.p50, "p75": q.p75, "p90": q.p90,
        "never_share": s.never_share,
    })
}

impl XdiffRunner {
    /// A dataset through the cache, stored as MCAP bytes (the cache files open in Foxglove).
    fn dataset(
        &self,
        ctx: &CellContext,
        key: &impl Serialize,
        kind: &str,
        make: impl FnOnce() -> Result<Dataset, StudyError>,
    ) -> Result<Dataset, StudyError> {
        ctx.cached_decoded(
            key,
            kind,
            || encode_dataset(&make()?).map_err(StudyError::runner),
            decode_dataset,
        )
    }

    fn demos(
        &self,
        cell: &Cell,
        cfg: &StudyConfig,
        ctx: &CellContext,
    ) -> Result<(Dataset, Dataset), StudyError> {
        let t = task::by_name(&cell.task).map_err(StudyError::runner)?;
        let spec = |robot, human, gap_level| DemoSpec {
            task: cell.task.clone(),
            gap_level,
            robot,
            human,
            seed: cell.seed,
            replay: true,
        };
        let robot_spec = spec(cfg.robot_demos_of(cell), 0, 0.0);
        ctx.stage("robot demos");
        let robot = self.dataset(ctx, &robot_spec, "robot-demos", || {
            Ok(demos(t.as_ref(), self.model.clone(), &robot_spec, false)
                .map_err(StudyError::runner)?
                .0)
        })?;
        let human_spec = spec(0, cfg.data.human_demos, cell.gap);
        ctx.stage("human demos + replay");
        let human = self.dataset(ctx, &human_spec, "human-demos", || {
            Ok(demos(t.as_ref(), self.model.clone(), &human_spec, false)
                .map_err(StudyError::runner)?
                .1)
        })?;
        Ok((robot, human))
    }

    fn run_cell(
        &self,
        cell: &Cell,
        cfg: &StudyConfig,
        ctx: &CellContext,
    ) -> Result<CellOutcome, StudyError> {
        let started = Instant::now();
        let m = cell.method;
        let t = task::by_name(&cell.task).map_err(StudyError::runner)?;
        let (robot, human) = self.demos(cell, cfg, ctx)?;
        let data_s = started.elapsed().as_secs_f64();
        let feasible_share = feasible_share(&human);
        let mc = cfg.method_config(t.policy_view(), cell.seed)?;
        let r: Vec<_> = robot.episodes.iter().collect();
        let h: Vec<_> = human.episodes.iter().collect();
        // x-diffusion's k* through the cache: the classifier is the expensive part of a rerun.
        let kstar = if m.needs_kstar() {
            ctx.stage("classifier + k*");
            let key = (cell, &cfg.data_of(cell), &mc);
            Some(ctx.cached_decoded(
                &key,
                "kstar",
                || {
                    let used = m.humans_used(&h).map_err(StudyError::runner)?;
                    let (rep, _) = method::kstar_for(&r, &used, &mc).map_err(StudyError::runner)?;
                    serde_json::to_vec(&rep).map_err(StudyError::runner)
                },
                |b: &[u8]| serde_json::from_slice::<KstarReport>(b),
            )?)
        } else {
            None
        };
        let prepared = method::prepare(m, &r, &h, &mc, kstar.as_ref().map(|k| k.kstar.clone()))
            .map_err(StudyError::runner)?;
        let policy_key = prepared.fingerprint();
        let own = prepared.report().clone();
        // Training and rollouts through the cache, keyed by what the trainer sees: cells whose
        // methods end up with the same inputs (robot-only at every gap, filtered when every
        // demo is feasible, x-diffusion when every k* is 0, all as naive) share one policy.
        let key = (&policy_key, &cell.task, cfg.eval.rollouts, FIRST_TEST_SEED);
        let mut times = None;
        let before_s = started.elapsed().as_secs_f64();
        let outcome: PolicyOutcome = ctx.cached_decoded(
            &key,
            "policy-outcome",
            || {
                ctx.stage(format!("training {m}"));
                let t_fit = Instant::now();
                let (actor, report) = prepared
                    .train(&cell.task, cell.gap, None, false)
                    .map_err(StudyError::runner)?;
                let fit_s = t_fit.elapsed().as_secs_f64();
                ctx.stage(format!("{} rollouts", cfg.eval.rollouts));
                let t_eval = Instant::now();
                let eval = evaluate(
                    t.as_ref(),
                    self.model.clone(),
                    &actor_with_sampler(actor, &mc),
                    cfg.eval.rollouts,
                    FIRST_TEST_SEED,
                    None,
                )
                .map_err(StudyError::runner)?;
                times = Some((fit_s, t_eval.elapsed().as_secs_f64()));
                serde_json::to_vec(&PolicyOutcome { report, eval }).map_err(StudyError::runner)
            },
            |b: &[u8]| serde_json::from_slice(b),
        )?;
        let PolicyOutcome { report, eval: ev } = outcome;
        // A cell that found its policy computed spent no training or rollout time of its own
        // (nor is the wait for the cell computing it counted).
        let (fit_s, eval_s) = times.unwrap_or((0.0, 0.0));
        let train_s = before_s + fit_s;
        let (kstar_json, by_tau, admitted, accuracy) = match &kstar {
            Some(k) => (
                Some(quantiles_json(&k.summary)),
                Some(serde_json::Value::Object(
                    k.by_tau
                        .iter()
                        .map(|s| (format!("{}", s.tau), quantiles_json(s)))
                        .collect(),
                )),
                Some(k.summary.admitted_by_k.clone()),
                Some(k.accuracy_by_k.clone()),
            ),
            None => (None, None, None, None),
        };
        Ok(CellOutcome {
            success_rate: ev.success_rate,
            ci95: ev.ci95,
            rollouts: ev.rollouts,
            seeds: ev.seeds,
            successes: ev.successes,
            kstar: kstar_json,
            kstar_by_tau: by_tau,
            robot_null: kstar.as_ref().map(|k| quantiles_json(&k.robot_null)),
            classifier: kstar.as_ref().map(classifier_json),
            admitted_by_k: admitted,
            accuracy_by_k: accuracy,
            replay_feasible_share: feasible_share,
            failures: ev.failure_breakdown,
            train_s,
            eval_s,
            extra: serde_json::json!({
                "policy_key": policy_key,
                "robot_windows": own.robot_windows,
                "human_windows": own.human_windows,
                "human_episodes_used": own.human_episodes_used,
                "human_admitted_share": own.human_admitted_share,
                "robot_slot_share": report.robot_slot_share,
                "final_loss": report.final_loss,
                "train_steps": report.train_steps,
                "data_s": data_s,
                "fit_s": fit_s,
                "classifier_s": kstar.as_ref().map(|k| k.classifier_s),
                "kstar_s": kstar.as_ref().map(|k| k.kstar_s),
                "non_finite_actions": ev.non_finite_actions,
                // Whole distributions, for the claims' bootstrap (`results::KstarWindows`).
                "kstar_windows": kstar.as_ref().filter(|k| !k.robot_null_kstar.is_empty()).map(|k| {
                    let w = crate::study::results::KstarWindows {
                        human: k.kstar.clone(),
                        robot_null: k.robot_null_kstar.clone(),
                    };
                    crate::study::results::KstarHistograms::of(&w, crate::diffusion::K)
                }),
            }),
        })
    }
}

/// A policy's training report and its rollouts: what cells with one trainer input share.
#[derive(Serialize, Deserialize)]
struct PolicyOutcome {
    report: method::MethodReport,
    eval: crate::eval::EvalReport,
}

/// Share of the replayed human demos that succeeded on the Panda (as `xdiff inspect` has it).
fn feasible_share(human: &Dataset) -> Option<f64> {
    crate::data::DatasetSummary::new(human).robot_feasible_share
}

/// The policy as the study evaluates it: the config's sampler on every network.
fn actor_with_sampler(actor: TrainedActor, mc: &MethodConfig) -> TrainedActor {
    let s = mc.train.sampler;
    match actor {
        TrainedActor::One(mut p) => {
            p.set_sampler(s);
            TrainedActor::One(p)
        }
        TrainedActor::Chained {
            mut high,
            mut low,
            switch_k,
        } => {
            high.set_sampler(s);
            low.set_sampler(s);
            TrainedActor::Chained {
                high,
                low,
                switch_k,
            }
        }
        TrainedActor::Keyspace(mut k) => {
            k.policy_mut().set_sampler(s);
            TrainedActor::Keyspace(k)
        }
    }
}

impl CellRunner for XdiffRunner {
    fn run(
        &self,
        cell: &Cell,
        cfg: &StudyConfig,
        ctx: &CellContext,
    ) -> Result<CellOutcome, StudyError> {
        self.run_cell(cell, cfg, ctx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::Method;

    #[test]
    fn the_paper_profile_runs_every_method_in_table_order() {
        assert_eq!(StudyConfig::paper().methods, Method::ALL);
    }
}

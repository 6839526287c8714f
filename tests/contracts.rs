//! Contracts every registered task and method keeps, driven by the registries: a task or a
//! method added to its table is tested here without a line of its own.

use std::sync::Arc;

use xdiffusion::diffusion::ObsFrame;
use xdiffusion::diffusion::{DenoiserConfig, MlpConfig, Profile, TrainConfig};
use xdiffusion::embodiment::gap::Gap;
use xdiffusion::embodiment::panda::PandaModel;
use xdiffusion::embodiment::proprio::PROPRIO_DIM;
use xdiffusion::eval::{FIRST_TEST_SEED, evaluate};
use xdiffusion::generate::{DemoSpec, demos};
use xdiffusion::method::{self, Method, MethodConfig, RECIPES, TrainedActor};
use xdiffusion::rollout::{run_human_expert, run_robot_expert};
use xdiffusion::task::{self, KeypointView, PolicyView, REGISTRY};

/// Each entry's embedded scene is the shipped file, parses into its task, and names it.
#[test]
fn every_registered_task_builds_from_its_shipped_scene() {
    for e in REGISTRY {
        let path = format!("{}/scenes/{}.toml", env!("CARGO_MANIFEST_DIR"), e.name);
        let on_disk = std::fs::read_to_string(&path).unwrap_or_else(|err| panic!("{path}: {err}"));
        assert_eq!(
            on_disk, e.scene,
            "{}: the embedded scene is the file",
            e.name
        );
        let t = task::by_name(e.name).unwrap_or_else(|err| panic!("{}: {err}", e.name));
        assert_eq!(t.name(), e.name);
        assert!(!t.phases().names.is_empty(), "{}: no phases", e.name);
    }
    assert_eq!(task::all().len(), REGISTRY.len());
    let names: Vec<&str> = REGISTRY.iter().map(|e| e.name).collect();
    assert_eq!(names, task::NAMES);
    assert!(matches!(
        task::by_name("push-pate"),
        Err(task::TaskError::Unknown(_))
    ));
}

/// Each task's experts do their job on a few seeds, in both bodies at g = 0.
#[test]
fn every_registered_task_has_experts_that_succeed() {
    let model = Arc::new(PandaModel::embedded());
    for t in task::all() {
        for seed in 0..2 {
            let robot = run_robot_expert(t.as_ref(), model.clone(), seed);
            assert!(robot.success, "{}: robot expert, seed {seed}", t.name());
            let human = run_human_expert(t.as_ref(), &Gap::NONE, seed)
                .unwrap_or_else(|e| panic!("{}: human expert: {e}", t.name()));
            assert!(
                human.success,
                "{}: human expert at g = 0, seed {seed}",
                t.name()
            );
        }
    }
}

/// `robot` and `human` demos of `t` at gap `gap` from seed 0, the human ones replayed.
fn demo_sets(
    t: &dyn task::Task,
    model: &Arc<PandaModel>,
    gap: f32,
    robot: usize,
    human: usize,
) -> (xdiffusion::data::Dataset, xdiffusion::data::Dataset) {
    let spec = DemoSpec {
        task: t.name().to_string(),
        gap_level: gap,
        robot,
        human,
        seed: 0,
        replay: human > 0,
    };
    demos(t, model.clone(), &spec, false).unwrap()
}

/// A tiny, fast configuration: a few optimizer steps of a small MLP, a short classifier.
fn tiny() -> MethodConfig {
    tiny_for(PolicyView::default())
}

/// [`tiny`] for a task seen in `view`.
fn tiny_for(view: PolicyView) -> MethodConfig {
    let mut c =
        MethodConfig::resolve(Profile::Quick, view, 7, None, &[]).expect("profile resolves");
    c.train.net = DenoiserConfig::Mlp(MlpConfig {
        hidden: 32,
        blocks: 1,
        step_embed_dim: 16,
    });
    c.train.steps = 8;
    c.train.warmup_steps = 1;
    c.train.checkpoint_every = 0;
    c.classifier.steps = 10;
    c.kstar.draws = 2;
    c.kstar.folds = 3;
    c
}

/// Each method trains on real demos, saves, loads back as the same kind of actor, and rolls
/// out on the Panda.
#[test]
fn every_registered_method_trains_saves_loads_and_rolls_out() {
    let t = task::by_name("push-plate").unwrap();
    let model = Arc::new(PandaModel::embedded());
    let (robot, human) = demo_sets(t.as_ref(), &model, 0.5, 3, 3);
    let (r, _) = method::split(&robot.episodes);
    let (_, h) = method::split(&human.episodes);
    // Filtered needs a feasible human demo to train on; at g = 0.5 some replays fail.
    assert!(
        h.iter().any(|e| e.meta.robot_feasible == Some(true)),
        "no feasible human demo among the three"
    );
    let cfg = tiny();
    for recipe in RECIPES {
        let m = recipe.method;
        let dir = std::env::temp_dir().join(format!(
            "xdiff_contract_{}_{}",
            m.name(),
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        let (_, report) = method::train(m, &r, &h, &cfg, None, t.name(), 0.5, Some(&dir), false)
            .unwrap_or_else(|e| panic!("{m}: {e}"));
        assert_eq!(report.method, m.name());
        assert_eq!(report.human_episodes_used > 0, m.uses_human(), "{m}");
        assert_eq!(report.kstar.is_some(), m.needs_kstar(), "{m}");
        let (actor, meta) = TrainedActor::load(&dir).unwrap_or_else(|e| panic!("{m}: {e}"));
        assert_eq!(meta.method, m);
        let chained = matches!(actor, TrainedActor::Chained { .. });
        assert_eq!(
            chained,
            recipe.procedure == method::Procedure::Chained,
            "{m}"
        );
        let saved: MethodConfig = serde_json::from_slice(
            &std::fs::read(dir.join(method::CONFIG_FILE)).expect("config.json beside the weights"),
        )
        .unwrap();
        assert_eq!(
            saved, cfg,
            "{m}: the saved configuration is the one trained with"
        );
        let ev = evaluate(t.as_ref(), model.clone(), &actor, 2, FIRST_TEST_SEED, None)
            .unwrap_or_else(|e| panic!("{m}: {e}"));
        assert_eq!(ev.rollouts, 2, "{m}");
        assert_eq!(ev.non_finite_actions, 0, "{m}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
    assert_eq!(Method::ALL.len(), RECIPES.len());
}

/// Each task's policy view gives the profile its observation frame and execution horizon, and
/// a policy in that frame trains on the task's robot demos and rolls out.
#[test]
fn every_registered_task_trains_in_its_policy_view() {
    let model = Arc::new(PandaModel::embedded());
    for t in task::all() {
        let view = t.policy_view();
        let cfg = tiny_for(view);
        let frame = match view.keypoints {
            KeypointView::World => ObsFrame::Absolute,
            KeypointView::FromGrasp => ObsFrame::PointsFromGrasp { skip: PROPRIO_DIM },
            KeypointView::Both => ObsFrame::AlsoFromGrasp { skip: PROPRIO_DIM },
        };
        let t_a = view.execute.unwrap_or(TrainConfig::quick().horizons.t_a);
        assert_eq!(cfg.train.obs_frame, frame, "{}", t.name());
        assert_eq!(cfg.train.horizons.t_a, t_a, "{}", t.name());
        let (robot, _) = demo_sets(t.as_ref(), &model, 0.0, 2, 0);
        let (r, _) = method::split(&robot.episodes);
        let (actor, _) = method::train(
            Method::RobotOnly,
            &r,
            &[],
            &cfg,
            None,
            t.name(),
            0.0,
            None,
            false,
        )
        .unwrap_or_else(|e| panic!("{}: {e}", t.name()));
        let ev = evaluate(t.as_ref(), model.clone(), &actor, 1, FIRST_TEST_SEED, None)
            .unwrap_or_else(|e| panic!("{}: {e}", t.name()));
        assert_eq!(ev.rollouts, 1, "{}", t.name());
        assert_eq!(ev.non_finite_actions, 0, "{}", t.name());
    }
}

//! The robot-demo count as a study axis (`data.robot_demos = [2, 3]`): config parsing and its
//! errors, the cells, outputs and report section of a tiny study with the test runner of
//! `study_harness`, and that one count (`robot_demos = 5`) leaves a study as it was.

use std::path::{Path, PathBuf};

use super::study_harness::{HashRunner, opts, results_without_timing, small_config, tmp};
use xdiffusion::study::claims::claims_json;
use xdiffusion::study::config::RobotDemos;
use xdiffusion::study::report::{claims, fmt_rate};
use xdiffusion::study::results::{Pooled, Summary, rebuild_outputs};
use xdiffusion::study::{
    Cell, CellFile, CellOutcome, GridOverrides, Shard, StudyConfig, StudyError, config_hash, grid,
    run_study, shard_cells,
};

fn quick_text() -> &'static str {
    StudyConfig::embedded_text("quick").expect("embedded")
}

/// The quick profile with its `robot_demos = 5` line replaced by `robot_demos = <value>`.
fn with_robot_demos(value: &str) -> String {
    let text = quick_text();
    assert!(text.contains("robot_demos = 5\n"), "profile lacks the line");
    text.replacen("robot_demos = 5\n", &format!("robot_demos = {value}\n"), 1)
}

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

#[test]
fn robot_demos_parse_as_one_count_or_a_list() {
    let one = StudyConfig::from_toml(quick_text(), "q.toml").expect("scalar form");
    assert_eq!(one.data.robot_demos, RobotDemos::One(5));
    assert_eq!(one.data.robot_demos.counts(), [5]);
    let axis =
        StudyConfig::from_toml(&with_robot_demos("[5, 10, 20, 40]"), "a.toml").expect("list form");
    assert_eq!(axis.data.robot_demos, RobotDemos::Axis(vec![5, 10, 20, 40]));
    assert_eq!(axis.data.robot_demos.primary(), 5);
    // Each form is written back as it was given, and loads back equal.
    let text = axis.to_toml();
    assert!(text.contains("robot_demos = [5, 10, 20, 40]"), "{text}");
    assert_eq!(StudyConfig::from_toml(&text, "back.toml").unwrap(), axis);
    assert!(one.to_toml().contains("robot_demos = 5\n"));
    // `--set` takes the list as JSON.
    let set: StudyConfig =
        xdiffusion::overrides::apply(&one, &["data.robot_demos=[2, 3]".to_string()]).unwrap();
    assert_eq!(set.data.robot_demos, RobotDemos::Axis(vec![2, 3]));
    set.validate("--set").expect("a valid axis");
    // Cells: one per count on the axis, named by it; none with one count.
    assert_eq!(grid(&axis).len(), 4 * grid(&one).len());
    assert!(grid(&one).iter().all(|c| c.robot_demos.is_none()));
    // Counts vary inside a (task, gap, seed), methods inside a count.
    let c = &grid(&axis)[axis.methods.len()];
    assert_eq!(c.robot_demos, Some(10));
    assert_eq!(c.id(), "close-drawer_g0_robot-only_s0_r10");
}

#[test]
fn robot_demos_errors_name_the_key() {
    let cases = [
        ("[]", "data.robot_demos", "at least one count"),
        ("[5, 0]", "data.robot_demos[1]", "≥ 1"),
        ("[5, 10, 5]", "data.robot_demos[2]", "5 is listed twice"),
        ("[5, 1001]", "data.robot_demos[1]", "MAX_DEMOS"),
        ("0", "data.robot_demos", "≥ 1"),
        ("1001", "data.robot_demos", "MAX_DEMOS"),
    ];
    for (value, key, problem) in cases {
        let err = StudyConfig::from_toml(&with_robot_demos(value), "my-study.toml")
            .expect_err(&format!("robot_demos = {value} must be rejected"));
        match &err {
            StudyError::Invalid { file, field, .. } => {
                assert_eq!(
                    (file.as_str(), field.as_str()),
                    ("my-study.toml", key),
                    "{value}"
                )
            }
            other => panic!("robot_demos = {value}: expected a field error, got {other:?}"),
        }
        assert!(err.to_string().contains(problem), "{value}: {err}");
    }
    // Not a count at all: a parse error naming the file, the line and what is expected.
    for value in ["-1", "\"five\"", "[5, \"ten\"]", "2.5"] {
        let err =
            StudyConfig::from_toml(&with_robot_demos(value), "my-study.toml").expect_err(value);
        assert!(matches!(err, StudyError::Parse { .. }), "{value}: {err:?}");
        let msg = err.to_string();
        assert!(
            msg.contains("my-study.toml") && msg.contains("robot_demos"),
            "{value}: {msg}"
        );
    }
}

#[test]
fn every_shipped_study_config_loads() {
    let mut files = Vec::new();
    for dir in ["studies", "results"] {
        for e in std::fs::read_dir(repo(dir)).expect("dir") {
            let p = e.expect("entry").path();
            if p.extension().is_some_and(|x| x == "toml") {
                files.push(p);
            } else if p.is_dir() {
                // results/<name>/config.toml, and a seed's own under results/<name>/<seed>/.
                for q in [p.join("config.toml"), p.join("seed1").join("config.toml")] {
                    if q.is_file() {
                        files.push(q);
                    }
                }
            }
        }
    }
    assert!(files.len() >= 8, "{files:?}");
    for f in &files {
        StudyConfig::load(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
    }
    // The robot-demo profile of issue 15: 5 tasks × {0, 1} × {robot-only, x-diffusion} ×
    // {5, 10, 20, 40} robot demos, 100 human demos, 50 rollouts.
    let c = StudyConfig::load(&repo("studies/robot_demos.toml")).expect("robot_demos.toml");
    assert_eq!(c.tasks.len(), 5);
    assert_eq!(c.gaps, vec![0.0, 1.0]);
    assert_eq!(
        c.methods,
        [
            xdiffusion::method::Method::RobotOnly,
            xdiffusion::method::Method::XDiffusion
        ]
    );
    assert_eq!(c.data.robot_demos, RobotDemos::Axis(vec![5, 10, 20, 40]));
    assert_eq!((c.data.human_demos, c.eval.rollouts), (100, 50));
    assert!((1..=2).contains(&c.seeds));
    assert_eq!(c.train, StudyConfig::quick().train);
}

/// 2 tasks × {0, 1} × 4 methods × 1 seed, at robot demos `rd`.
fn axis_config(rd: RobotDemos) -> StudyConfig {
    let mut cfg = small_config()
        .with_overrides(&GridOverrides {
            gaps: Some(vec![0.0, 1.0]),
            seeds: Some(1),
            ..Default::default()
        })
        .expect("valid");
    cfg.data.robot_demos = rd;
    cfg.validate("test").expect("valid");
    cfg
}

/// The report row of `task | gap | count |` in §6.
fn section_row<'a>(report: &'a str, task: &str, gap: &str, count: usize) -> Vec<&'a str> {
    let start = report
        .find("## 6. Against the robot-demo count")
        .expect("the section");
    let head = format!("| {task} | {gap} | {count} |");
    let line = report[start..]
        .lines()
        .find(|l| l.starts_with(&head))
        .unwrap_or_else(|| panic!("no row {head}"));
    line.split('|').map(str::trim).collect()
}

#[test]
fn a_robot_demo_axis_gives_cells_outputs_and_a_section_per_count() {
    let cfg = axis_config(RobotDemos::Axis(vec![2, 3]));
    let out = tmp("rd-axis");
    let runner = HashRunner::new();
    let r = run_study(&cfg, &runner, &opts(&out)).expect("study runs");
    assert_eq!(r.cells.len(), 32);
    for n in [2, 3] {
        assert_eq!(
            r.cells
                .iter()
                .filter(|(c, _)| c.robot_demos == Some(n))
                .count(),
            16
        );
    }
    // The human "dataset" of a (task, gap, seed) is shared by both counts.
    assert_eq!(
        runner.data_made.load(std::sync::atomic::Ordering::SeqCst),
        4
    );

    // results.json and results.csv carry the count.
    let v = results_without_timing(&out);
    let cells = v["cells"].as_array().expect("cells");
    assert_eq!(cells.len(), 32);
    for c in cells {
        let n = c["robot_demos"].as_u64().expect("robot_demos per cell");
        assert!(
            c["id"].as_str().unwrap().ends_with(&format!("_r{n}")),
            "{c}"
        );
    }
    assert_eq!(
        v["config"]["data"]["robot_demos"],
        serde_json::json!([2, 3])
    );
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|&h| h == "robot_demos")
        .expect("column");
    let counts: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(col).unwrap())
        .collect();
    assert_eq!(counts.iter().filter(|&&n| n == "3").count(), 16, "{csv}");

    // The section: per task, gap and count, each method's pooled success and k*.
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("use the primary count, 2 robot demos"),
        "{report}"
    );
    let pooled = |task: &str, gap: f32, m: &str, n: usize| {
        let mut p = Pooled::default();
        for (c, o) in &r.cells {
            if c.task == task && c.gap == gap && c.method.name() == m && c.robot_demos == Some(n) {
                let (k, t) = o.counts();
                p.successes += k;
                p.rollouts += t;
            }
        }
        fmt_rate(&p)
    };
    let methods: Vec<&str> = cfg.methods.iter().map(|m| m.name()).collect();
    for task in ["push-plate", "serve-egg"] {
        for (gap, g) in [(0.0, "0"), (1.0, "1")] {
            for n in [2, 3] {
                let row = section_row(&report, task, g, n);
                for (i, m) in methods.iter().enumerate() {
                    let cell = row[4 + i].trim_matches('*');
                    assert_eq!(cell, pooled(task, gap, m, n), "{task} g{g} r{n} {m}");
                }
            }
        }
    }
    // The test runner's human k* median is 2 + 60 g + 15 × task index + count (IQR ±3); the
    // robot null's sits at 2.
    let k = methods.len() + 4;
    assert_eq!(
        section_row(&report, "push-plate", "0", 2)[k],
        "4.0 [1.0, 7.0]"
    );
    assert_eq!(
        section_row(&report, "serve-egg", "1", 3)[k],
        "80.0 [77.0, 83.0]"
    );
    assert_eq!(
        section_row(&report, "serve-egg", "1", 3)[k + 1],
        "2.0 [-1.0, 5.0]"
    );

    // §1 (at the nearest grid gap, 0) is the primary count's.
    let t1 = report
        .lines()
        .find(|l| l.starts_with("| push-plate |"))
        .expect("§1 row");
    let first: Vec<&str> = t1.split('|').map(str::trim).collect();
    let row = section_row(&report, "push-plate", "0", 2);
    assert_eq!(
        first[2..2 + methods.len()],
        row[4..4 + methods.len()],
        "{t1}"
    );

    // The claims are those of the primary count's cells alone, as a one-count study has them.
    let mut one = cfg.clone();
    one.data.robot_demos = RobotDemos::One(2);
    let primary: Vec<(Cell, CellOutcome)> = r
        .cells
        .iter()
        .filter(|(c, _)| c.robot_demos == Some(2))
        .map(|(c, o)| {
            let mut c = c.clone();
            c.robot_demos = None;
            (c, o.clone())
        })
        .collect();
    assert_eq!(
        claims_json(&r.claims),
        claims_json(&claims(&Summary::new(&one, &primary)))
    );

    // Both plots, one panel per task and gap, beside the gap plots.
    for f in [
        "vs_robot_demos.svg",
        "kstar_vs_robot_demos.svg",
        "success_vs_gap.svg",
    ] {
        let svg = std::fs::read_to_string(out.join("plots").join(f)).expect(f);
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{f}"
        );
        if f != "success_vs_gap.svg" {
            assert!(svg.contains("serve-egg, g = 1"), "{f}");
        }
        assert!(report.contains(&format!("(plots/{f})")), "report lacks {f}");
    }
}

#[test]
fn the_robot_demo_axis_grows_resumes_and_shards_whole_groups() {
    let cfg = axis_config(RobotDemos::Axis(vec![2, 3]));
    let out = tmp("rd-grow");
    run_study(&cfg, &HashRunner::new(), &opts(&out)).expect("first run");
    // A third count reuses every finished cell: only its own cells run.
    let more = axis_config(RobotDemos::Axis(vec![2, 3, 4]));
    let r = run_study(&more, &HashRunner::new(), &opts(&out)).expect("axis grows");
    assert_eq!((r.resumed, r.ran), (32, 16));
    // A one-count study in the same directory is another study.
    let err = run_study(
        &axis_config(RobotDemos::One(2)),
        &HashRunner::new(),
        &opts(&out),
    )
    .expect_err("a different study")
    .to_string();
    assert!(err.contains("data.robot_demos"), "{err}");
    // Shards keep each (task, gap, seed) group, all counts and methods, together.
    for n in [2usize, 3] {
        let mut seen = 0;
        for i in 0..n {
            let part = shard_cells(&more, Some(Shard { index: i, count: n }));
            for c in &part {
                let group = part
                    .iter()
                    .filter(|d| (&d.task, d.gap, d.seed) == (&c.task, c.gap, c.seed))
                    .count();
                assert_eq!(group, 12, "{}", c.id());
            }
            seen += part.len();
        }
        assert_eq!(seen, grid(&more).len());
    }
}

#[test]
fn one_robot_demo_count_keeps_cells_ids_and_outputs_as_before() {
    // A study with one count: the cells, their files and results.json have no count of their
    // own, and the report no axis.
    let cfg = axis_config(RobotDemos::One(5));
    let out = tmp("rd-one");
    run_study(&cfg, &HashRunner::new(), &opts(&out)).expect("study runs");
    let v = results_without_timing(&out);
    for c in v["cells"].as_array().unwrap() {
        assert!(c.get("robot_demos").is_none(), "{c}");
        let id = format!(
            "{}_g{}_{}_s{}",
            c["task"].as_str().unwrap(),
            c["gap"].as_f64().unwrap() as f32,
            c["method"].as_str().unwrap(),
            c["seed"]
        );
        assert_eq!(c["id"].as_str(), Some(id.as_str()), "{c}");
    }
    let file = std::fs::read_to_string(out.join("cells/push-plate_g0_naive_s0.json")).unwrap();
    assert!(!file.contains("robot_demos"), "{file}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(!report.contains("robot-demo count"), "{report}");
    assert!(!out.join("plots/vs_robot_demos.svg").exists());

    // The committed quick study rebuilt from its own cells (as results.json lists them) gives
    // back its results.json and report.md, apart from the git revision.
    let src = repo("results/quick");
    let cfg = StudyConfig::load(&src.join("config.toml")).expect("committed config");
    let committed: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(src.join("results.json")).unwrap()).unwrap();
    let out = tmp("rd-committed");
    std::fs::create_dir_all(out.join("cells")).unwrap();
    std::fs::copy(src.join("timing.json"), out.join("timing.json")).unwrap();
    let hash = config_hash(&cfg);
    let ids: Vec<String> = grid(&cfg).iter().map(Cell::id).collect();
    let listed: Vec<&str> = committed["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["id"].as_str().unwrap())
        .collect();
    assert_eq!(listed, ids, "cell ids and grid order are as before");
    for c in committed["cells"].as_array().unwrap() {
        let file = CellFile {
            format: 1,
            crate_version: env!("CARGO_PKG_VERSION").into(),
            config_hash: hash.clone(),
            cell: serde_json::from_value(c.clone()).unwrap(),
            outcome: serde_json::from_value(c.clone()).unwrap(),
        };
        let name = format!("{}.json", file.cell.id());
        std::fs::write(
            out.join("cells").join(name),
            serde_json::to_string(&file).unwrap(),
        )
        .unwrap();
    }
    rebuild_outputs(&out, &cfg).expect("rebuild");
    let strip_revision = |text: String| {
        text.lines()
            .filter(|l| !l.contains("git_revision") && !l.contains("git revision"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    for f in ["results.json", "report.md"] {
        let want = strip_revision(std::fs::read_to_string(src.join(f)).unwrap());
        let got = strip_revision(std::fs::read_to_string(out.join(f)).unwrap());
        assert!(want == got, "{f} differs from the committed one");
    }
}

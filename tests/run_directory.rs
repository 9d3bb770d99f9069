//! The run directory as a boundary, at the library level: a run written by the
//! runtime reads back through `rundir`'s types to the byte, the viewer's reader
//! names malformed files, and the reports and metrics made from the files say
//! what the runs did.

use rundir::files;
use rundir::scenario::{NETWORK_SCENARIO, parse};
use runtime::plan::Plan;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicUsize;
use topology::analysis::Analysis;
use viewer::report::{analyse, metrics, render, settling_from};
use viewer::rundata::RunData;

/// Removes the scratch directory, even when the test fails.
struct Scratch(PathBuf);
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn a_run_reads_back_and_bad_files_are_named_with_the_line() {
    let guard = Scratch(std::env::temp_dir().join(format!("gs-rundata-{}", std::process::id())));
    let dir = guard.0.clone();
    let text = NETWORK_SCENARIO.replace("steps = 300", "steps = 20");
    let ls = parse(Path::new("t.toml"), text).unwrap();
    let plan = Plan::build(&ls, &runtime::host::LIMITS).unwrap();
    runtime::commands::simulate(&ls, &plan, &dir, Default::default(), &AtomicUsize::new(0))
        .unwrap();
    let run = RunData::load(&dir).unwrap();
    assert_eq!((run.n, run.dim, run.steps()), (20, 2, 20));
    assert_eq!(run.states[0][3][..2], plan.x0[3][..2]);
    assert_eq!(run.disagreement.len(), 21);
    // Deviations from the mean sum to zero at every step.
    for row in run.deviation(0) {
        assert!(row.iter().sum::<f64>().abs() < 1e-9);
    }
    let traj = dir.join("trajectories.csv");
    let good = std::fs::read_to_string(&traj).unwrap();
    for (broken, says) in [
        (good.replacen("\n0,3,", "\n0,x,", 1), "line 5: no agent"),
        (
            good.replacen("\n0,3,", "\n0,99,", 1),
            "line 5: agent out of range",
        ),
        (
            "step,agent\n".to_string(),
            "does not have step, agent and 2 states",
        ),
    ] {
        std::fs::write(&traj, broken).unwrap();
        let e = RunData::load(&dir).unwrap_err().to_string();
        assert!(e.contains("trajectories.csv") && e.contains(says), "{e}");
    }
}

// --- report and metrics

/// The reference run of a shipped scenario in a scratch directory (removed on
/// drop), read back.
struct Run(PathBuf);
impl Run {
    fn of(file: &str, text: &str) -> (Run, RunData, Analysis) {
        let dir = std::env::temp_dir().join(format!("gs-report-{}-{file}", std::process::id()));
        let ls = parse(Path::new(file), text.to_string()).expect("a reference run");
        let plan = Plan::build(&ls, &runtime::host::LIMITS).expect("a reference run");
        runtime::commands::simulate(&ls, &plan, &dir, Default::default(), &AtomicUsize::new(0))
            .expect("a reference run");
        let run = RunData::load(&dir).expect("a reference run");
        let a = analyse(&run).expect("a reference run");
        (Run(dir), run, a)
    }
}
impl Drop for Run {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn get<'a>(m: &'a [(String, Value)], k: &str) -> &'a Value {
    &m.iter()
        .find(|(n, _)| n == k)
        .unwrap_or_else(|| panic!("no {k}"))
        .1
}

#[test]
fn two_more_nodes_at_step_150_converge_faster_than_one() {
    let (_g1, one, a1) = Run::of(
        "one.toml",
        include_str!("../scenarios/section-6-3-one-more.toml"),
    );
    let (_g2, two, a2) = Run::of(
        "two.toml",
        include_str!("../scenarios/section-6-3-two-more.toml"),
    );
    let (m1, m2) = (metrics(&one, &a1), metrics(&two, &a2));
    for m in [&m1, &m2] {
        assert_eq!(get(m, "countermeasure_step"), 150);
        assert_eq!(get(m, "identified"), &serde_json::json!([0]));
        assert_eq!(get(m, "recovered"), true);
        // Diverging until the scripted step: D(150) ≫ D(50).
        let (d50, d150) = (get(m, "d_attack"), get(m, "d_countermeasure"));
        assert!(d150.as_f64().unwrap() > 10.0 * d50.as_f64().unwrap());
    }
    assert_eq!(get(&m1, "added").as_array().unwrap().len(), 1);
    assert_eq!(get(&m2, "added").as_array().unwrap().len(), 2);
    let f = |m: &[(String, Value)], k: &str| get(m, k).as_f64().unwrap();
    assert!(f(&m2, "lambda_bar1_after") > f(&m1, "lambda_bar1_after"));
    assert!(f(&m2, "rate_countermeasure_measured") < f(&m1, "rate_countermeasure_measured"));
    assert!(f(&m2, "settling_x1") < f(&m1, "settling_x1"));
    // Settling is counted from the countermeasure, and tracks the slowest mode.
    assert_eq!(settling_from(&one), 150);
    let (s, slow) = (f(&m1, "settling_x1"), f(&m1, "settling_slowest_mode"));
    assert!(s > 0.5 * slow && s < 1.5 * slow, "{s} vs {slow}");
    let report = render(&one, &a1);
    assert!(
        report.contains("| λ̄1 after the countermeasure | 0.5654 | 0.630579 |"),
        "{report}"
    );
    // `metrics --threshold`: two more nodes take D below a thousandth of its
    // value at the countermeasure sooner, and below 10⁻³ sooner too.
    let t = |run: &RunData| {
        let m = viewer::report::threshold_metrics(run, 1e-3);
        (
            get(&m, "below_threshold_step").as_u64().expect("absolute"),
            get(&m, "below_relative_threshold_steps")
                .as_u64()
                .expect("relative"),
        )
    };
    let ((abs1, rel1), (abs2, rel2)) = (t(&one), t(&two));
    assert!(abs2 < abs1 && rel2 < rel1, "{abs1} {rel1} {abs2} {rel2}");
    assert!(abs1 > 150 && rel1 > 0, "{abs1} {rel1}");
    assert!(one.disagreement[abs1 as usize..].iter().all(|&d| d < 1e-3));
    assert!(one.disagreement[abs1 as usize - 1] >= 1e-3);
}

#[test]
fn a_diverging_run_has_no_settling_time() {
    let (_g, run, a) = Run::of("loss.toml", include_str!("../scenarios/section-6-2.toml"));
    let m = metrics(&run, &a);
    assert_eq!(get(&m, "settling_x1"), &Value::Null);
    assert_eq!(get(&m, "settling_slowest_mode"), &Value::Null);
    assert!(get(&m, "rate_grounded_measured").as_f64().unwrap() > 1.0);
}

// --- the typed files round-trip

/// Section 6.3's default scenario — node 0 frozen, the alarm, the identification,
/// a ground-more with its numbers and the measured rates — written by the
/// runtime, read back through `rundir`'s types and written again: the same bytes,
/// for `summary.json`, every line of `events.jsonl` and `attacks.jsonl`, and
/// `plan.json`. A field the
/// writer has and the reader lacks (or reads differently) fails here.
#[test]
fn a_defended_attacked_run_reads_back_to_the_byte() {
    let guard = Scratch(std::env::temp_dir().join(format!("gs-roundtrip-{}", std::process::id())));
    let dir = guard.0.clone();
    let ls = parse(
        Path::new("default.toml"),
        rundir::scenario::DEFAULT_SCENARIO.to_string(),
    )
    .unwrap();
    let plan = Plan::build(&ls, &runtime::host::LIMITS).unwrap();
    let written =
        runtime::commands::simulate(&ls, &plan, &dir, Default::default(), &AtomicUsize::new(0))
            .unwrap();

    let summary = files::read_summary(&dir).unwrap();
    assert_eq!(summary.format, rundir::summary::FORMAT_VERSION);
    // What it covers: an attack, an identification, a countermeasure, rates.
    assert!(!summary.attacks.is_empty() && !summary.identified.is_empty());
    assert!(summary.last_countermeasure().is_some(), "{summary:?}");
    assert!(summary.rates.iter().any(|r| r.measured.is_some()));
    let text = std::fs::read_to_string(dir.join(files::SUMMARY)).unwrap();
    assert_eq!(serde_json::to_string_pretty(&summary).unwrap() + "\n", text);
    assert_eq!(
        serde_json::to_value(&summary).unwrap(),
        serde_json::to_value(&written).unwrap()
    );

    let events = files::read_events(&dir).unwrap();
    let lines: Vec<String> = std::fs::read_to_string(dir.join(files::EVENTS))
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    assert!(lines.len() >= 3, "{lines:?}");
    assert_eq!(events.len(), lines.len());
    for (e, line) in events.iter().zip(&lines) {
        assert_eq!(&serde_json::to_string(e).unwrap(), line);
    }

    // attacks.jsonl: the scenario's one attack, as the swarm's relay records it.
    let attacks = files::read_attacks(&dir).unwrap();
    assert_eq!(attacks.len(), 1);
    assert_eq!(attacks, summary.applied_attacks);
    assert_eq!(attacks[0].applied, Some(summary.attacks[0].at));
    let line = std::fs::read_to_string(dir.join(files::ATTACKS)).unwrap();
    assert_eq!(serde_json::to_string(&attacks[0]).unwrap() + "\n", line);

    let facts = files::read_plan(&dir).unwrap();
    assert_eq!(facts, plan.facts());
    let text = std::fs::read_to_string(dir.join(files::PLAN)).unwrap();
    assert_eq!(serde_json::to_string_pretty(&facts).unwrap() + "\n", text);
}

#[test]
fn a_newer_format_or_a_renamed_field_is_refused_by_name() {
    let guard = Scratch(std::env::temp_dir().join(format!("gs-format-{}", std::process::id())));
    let dir = guard.0.clone();
    let ls = parse(
        Path::new("t.toml"),
        NETWORK_SCENARIO.replace("steps = 300", "steps = 5"),
    )
    .unwrap();
    let plan = Plan::build(&ls, &runtime::host::LIMITS).unwrap();
    runtime::commands::simulate(&ls, &plan, &dir, Default::default(), &AtomicUsize::new(0))
        .unwrap();
    let path = dir.join(files::SUMMARY);
    let good = std::fs::read_to_string(&path).unwrap();
    let newer = good.replacen(
        &format!("\"format\": {}", rundir::summary::FORMAT_VERSION),
        "\"format\": 99",
        1,
    );
    assert_ne!(newer, good);
    std::fs::write(&path, newer).unwrap();
    let e = files::read_summary(&dir).unwrap_err().to_string();
    assert!(e.contains("summary.json") && e.contains("format 99"), "{e}");
    std::fs::write(&path, good.replacen("\"outcome\"", "\"result\"", 1)).unwrap();
    let e = files::read_summary(&dir).unwrap_err().to_string();
    assert!(e.contains("outcome"), "{e}");
    // A file without the version (written before it existed) still reads.
    let without = good.replacen(
        &format!("\"format\": {},", rundir::summary::FORMAT_VERSION),
        "",
        1,
    );
    assert_ne!(without, good);
    std::fs::write(&path, without).unwrap();
    assert_eq!(files::read_summary(&dir).unwrap().format, 0);
}

#[test]
fn a_zero_noise_leaves_every_shipped_scenario_byte_identical() {
    // Each shipped scenario, and the same with `[noise]` of σ = 0 (no noise at
    // all): every file the run writes is the same bytes, but for the wall
    // time, speed and directory in the summary and the scenario's own copy.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut seen = 0;
    for entry in std::fs::read_dir(&root).expect("scenarios") {
        let path = entry.expect("entry").path();
        let text = std::fs::read_to_string(&path).expect("read");
        if path.extension().is_none_or(|e| e != "toml") || text.contains("[noise]") {
            continue;
        }
        seen += 1;
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let out = |tag: &str, text: String| {
            let dir = Scratch(
                std::env::temp_dir()
                    .join(format!("gs-zero-noise-{}-{name}-{tag}", std::process::id())),
            );
            let ls = parse(&path, text).expect("scenario");
            let plan = Plan::build(&ls, &runtime::host::LIMITS).expect("plan");
            runtime::commands::simulate(
                &ls,
                &plan,
                &dir.0,
                Default::default(),
                &AtomicUsize::new(0),
            )
            .expect("simulate");
            dir
        };
        let plain = out("plain", text.clone());
        let zero = out(
            "zero",
            text + "\n[noise]\nprocess = 0.0\nmeasurement = 0.0\nseed = 5\n",
        );
        for f in [
            "trajectories.csv",
            "disagreement.csv",
            "events.jsonl",
            "plan.json",
            "attacks.jsonl",
        ] {
            let (a, b) = (plain.0.join(f), zero.0.join(f));
            if !a.exists() {
                assert!(!b.exists(), "{name}: {f}");
                continue;
            }
            assert!(
                std::fs::read(&a).expect("read") == std::fs::read(&b).expect("read"),
                "{name}: {f} differs"
            );
        }
        let summary = |d: &Path| {
            let mut v: Value =
                serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap())
                    .unwrap();
            let m = v.as_object_mut().unwrap();
            for k in ["wall_time_s", "steps_per_s", "run_dir"] {
                m.remove(k);
            }
            v
        };
        assert_eq!(summary(&plain.0), summary(&zero.0), "{name}: summary.json");
    }
    assert!(seen >= 9, "{seen} scenarios");
}

#[test]
fn ground_more_grounds_the_nodes_its_strategy_chooses() {
    // The 6.3 story with M(A) = 1.33: node 0 frozen leaves δ̄ ≈ 1.056, and
    // three more nodes are needed whichever strategy picks them. The defender
    // grounds what `topology` chooses by the same strategy, and `exact`'s
    // three reach the largest δ̄ any three do (greedy's: 1.345, exact's: 1.375).
    let base = include_str!("../scenarios/section-6-3.toml")
        .replace("[[1.07, 1.0], [0.0, 1.0]]", "[[1.33, 1.0], [0.0, 1.0]]");
    assert!(base.contains("1.33"));
    let mut deltas = vec![];
    for (strategy, extra) in [
        ("greedy", ""),
        ("exact", "strategy_budget = 100000\n"),
        ("degree", ""),
        ("random", "strategy_seed = 3\n"),
    ] {
        let text = base.replace(
            "policy = \"ground-more\"\n",
            &format!("policy = \"ground-more\"\nstrategy = \"{strategy}\"\n{extra}"),
        );
        let ls = parse(Path::new("s.toml"), text.clone()).expect("scenario");
        let plan = Plan::build(&ls, &runtime::host::LIMITS).expect("plan");
        let (_g, run, a) = Run::of(&format!("{strategy}.toml"), &text);
        let m = metrics(&run, &a);
        let added: Vec<usize> = get(&m, "added")
            .as_array()
            .expect("added")
            .iter()
            .map(|v| v.as_u64().expect("node") as usize)
            .collect();
        let d = topology::Dynamics::parse("1.33,1;0,1", "0;1").expect("dynamics");
        let k = d.gain(&plan.k()).expect("K");
        let sel = topology::countermeasure::Selection {
            strategy: plan.network.defence_strategy,
            min_added: 0,
            max_added: topology::countermeasure::DEFAULT_MAX_ADDED,
        };
        assert_eq!(sel.strategy.name(), strategy);
        let cm = topology::countermeasure::ground_more(
            &plan.graph,
            &topology::GroundSet::new(20, &[0]).expect("set"),
            d.unstable_product(),
            Some(topology::countermeasure::Gains {
                dynamics: &d,
                current: Some(&k),
                zeta: None,
            }),
            topology::Method::Auto,
            &sel,
        )
        .expect("countermeasure");
        assert_eq!(added, cm.added, "{strategy}");
        assert!(cm.achieved, "{strategy}");
        let report = viewer::report::summary_text(&run.summary);
        assert_eq!(
            report.contains(&format!("({strategy})")),
            strategy != "greedy",
            "{report}"
        );
        deltas.push((
            strategy,
            added.len(),
            get(&m, "delta_bar_after").as_f64().expect("δ̄"),
        ));
    }
    let (greedy, exact) = (deltas[0], deltas[1]);
    assert_eq!((greedy.1, exact.1), (3, 3), "{deltas:?}");
    for other in &deltas {
        assert!(
            other.1 > exact.1 || other.2 <= exact.2 + 1e-12,
            "{deltas:?}"
        );
    }
    assert!(exact.2 > greedy.2 + 0.02, "{deltas:?}");

    // The keys are checked: only ground-more picks nodes, only exact has a
    // budget, only random a seed, and an unknown strategy is named.
    for (defence, key) in [
        (
            "policy = \"redesign\"\nstrategy = \"exact\"",
            "defence.strategy",
        ),
        (
            "policy = \"ground-more\"\nstrategy = \"best\"",
            "defence.strategy",
        ),
        (
            "policy = \"ground-more\"\nstrategy_budget = 10",
            "defence.strategy_budget",
        ),
        (
            "policy = \"ground-more\"\nstrategy = \"exact\"\nstrategy_seed = 1",
            "defence.strategy_seed",
        ),
        (
            "policy = \"ground-more\"\nstrategy = \"exact\"\nstrategy_budget = 0",
            "defence.strategy",
        ),
    ] {
        let text = base.replace("policy = \"ground-more\"", defence);
        let ls = parse(Path::new("s.toml"), text).expect("scenario");
        let e = Plan::build(&ls, &runtime::host::LIMITS).expect_err(defence);
        assert!(e.to_string().contains(key), "{defence}: {e}");
    }
}

//! The `coordinator` binary's input handling: every bad scenario is one clear error
//! naming the field, exit code 2, and nothing created.

use std::path::{Path, PathBuf};
use std::process::Command;

struct Scratch(PathBuf);
impl Scratch {
    fn new(tag: &str) -> Scratch {
        let p = std::env::temp_dir().join(format!("coord-cli-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&p).expect("mkdir");
        Scratch(p)
    }
    fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).expect("write");
        p
    }
}
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn coordinator(args: &[&str]) -> (Option<i32>, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_coordinator"))
        .args(args)
        .output()
        .expect("spawn coordinator");
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

const GOOD: &str = rundir::scenario::NETWORK_SCENARIO;

fn nothing_created(name: &str) -> bool {
    let root = agent::protocol::swarm_root(name);
    let prefix = agent::protocol::swarm_prefix(name);
    !Path::new(&root).exists()
        && std::fs::read_dir(agent::protocol::shm_base())
            .map(|d| {
                d.flatten()
                    .all(|e| !e.file_name().to_string_lossy().starts_with(&prefix))
            })
            .unwrap_or(true)
}

#[test]
fn bad_scenarios_name_the_field_and_create_nothing() {
    let dir = Scratch::new("bad");
    let name = format!("bad{}", std::process::id());
    let good = GOOD.replace("name = \"demo\"", &format!("name = \"{name}\""));
    dir.file(
        "loop.json",
        r#"{"n": 3, "edges": [[0, 1], [1, 2], [2, 2]]}"#,
    );
    let cases: Vec<(String, &str)> = vec![
        (good.replace("steps = 300", "steps = 300\nsped = 3"), "sped"),
        (good.replace("n = 20\nd = 6", "n = 21\nd = 5"), "graph.d"),
        (good.replace("d = 6", "d = 20"), "below n"),
        (
            good.replace("b = [0.0, 1.0]", "b = [0.0, 1.0, 0.0]"),
            "dynamics.b",
        ),
        (
            good.replace(
                "a = [[1.07, 1.0], [0.0, 1.0]]",
                "a = [[1.07, nan], [0.0, 1.0]]",
            ),
            "NaN",
        ),
        (good.replace("scale = 5.0", "scale = inf"), "initial.scale"),
        (good.replace("steps = 300", "steps = 0"), "steps"),
        (
            good.replace("n = 20\nd = 6\nseed = 1051", "file = \"loop.json\""),
            "self-loop",
        ),
        (
            good.replace("# k = [0.0476, 0.2036]", "k = [0.1, 0.2, 0.3]"),
            "dynamics.k",
        ),
        (
            good.replace("steps = 300", "steps = \"many\""),
            "steps (line",
        ),
        // Offsets consensus on x − h cannot hold: (A − I)(h_i − h_0) ≠ 0.
        (
            good.clone()
                + "[formation]\noffsets = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0], [5.0, 0.0], [6.0, 0.0], [7.0, 0.0], [8.0, 0.0], [9.0, 0.0], [10.0, 0.0], [11.0, 0.0], [12.0, 0.0], [13.0, 0.0], [14.0, 0.0], [15.0, 0.0], [16.0, 0.0], [17.0, 0.0], [18.0, 0.0], [19.0, 0.0]]\n",
            "formation.offsets: row 1: (A − I)(h_1 − h_0)",
        ),
        (
            good.replace(
                "a = [[1.07, 1.0], [0.0, 1.0]]",
                "a = [[1.0, 1.0], [0.0, 1.0]]",
            ) + "[formation]\noffsets = [[0.0, 0.0], [0.0, 1.0], [0.0, 2.0], [0.0, 3.0], [0.0, 4.0], [0.0, 5.0], [0.0, 6.0], [0.0, 7.0], [0.0, 8.0], [0.0, 9.0], [0.0, 10.0], [0.0, 11.0], [0.0, 12.0], [0.0, 13.0], [0.0, 14.0], [0.0, 15.0], [0.0, 16.0], [0.0, 17.0], [0.0, 18.0], [0.0, 19.0]]\n",
            "formation.offsets: row 1",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let path = dir.file(&format!("s{i}.toml"), text);
        let out = dir.0.join(format!("out{i}"));
        let (code, _, err) = coordinator(&[
            "run",
            path.to_str().expect("utf-8 path"),
            "--out",
            out.to_str().expect("utf-8 path"),
        ]);
        assert_eq!(code, Some(2), "case {i}: {err}");
        assert!(err.contains(want), "case {i}: want {want:?} in {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "case {i}: {err}");
        assert!(nothing_created(&name), "case {i} created shared memory");
        assert!(!out.exists(), "case {i} created its run directory");
    }
    let (code, _, err) = coordinator(&["run", "/nonexistent/s.toml"]);
    assert_eq!(code, Some(2), "{err}");
}

#[test]
fn simulate_writes_a_complete_run_directory() {
    let dir = Scratch::new("sim");
    let out = dir.0.join("ref");
    let (code, stdout, err) =
        coordinator(&["simulate", "--out", out.to_str().expect("utf-8"), "--json"]);
    assert_eq!(code, Some(0), "{err}");
    let s: serde_json::Value = serde_json::from_str(&stdout).expect("summary json");
    // The embedded default is the section 6.3 story.
    assert_eq!(s["n_agents"], 20);
    assert_eq!(s["steps_completed"], 1100);
    assert_eq!(s["policy"], "ground-more");
    assert_eq!(s["identified"][0]["node"], 0, "{s}");
    for f in [
        "scenario.toml",
        "graph.json",
        "plan.json",
        "trajectories.csv",
        "disagreement.csv",
        "summary.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let traj = std::fs::read_to_string(out.join("trajectories.csv")).expect("read");
    let mut lines = traj.lines();
    assert_eq!(lines.next(), Some("step,agent,x1,x2"));
    assert_eq!(lines.count(), 1101 * 20);
    let g =
        topology::Graph::from_json(&std::fs::read_to_string(out.join("graph.json")).expect("read"))
            .expect("graph");
    assert_eq!(g.regular_degree(), Some(6));
}

#[test]
fn every_shipped_scenario_is_valid() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut checked = 0;
    for e in std::fs::read_dir(&dir).expect("scenarios/").flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "toml") {
            let (code, out, err) = coordinator(&["check", p.to_str().expect("utf-8")]);
            assert_eq!(code, Some(0), "{}: {err}", p.display());
            assert!(out.split_whitespace().count() == 2, "{out}");
            checked += 1;
        }
    }
    assert!(checked >= 2, "only {checked} scenarios found");
}

#[test]
fn durations_and_rates_out_of_bounds_are_exit_2_and_create_nothing() {
    let dir = Scratch::new("durations");
    let name = format!("dur{}", std::process::id());
    let sc = dir.file(
        "s.toml",
        &GOOD.replace("name = \"demo\"", &format!("name = \"{name}\"")),
    );
    let out = dir.0.join("out");
    for (flag, bad) in [
        ("--rate", "1e-300"),
        ("--rate", "1e300"),
        ("--rate", "0"),
        ("--hold", "1e300"),
        ("--step-timeout", "1e300"),
        ("--join-timeout", "1e300"),
        ("--hold", "-1"),
    ] {
        let arg = format!("{flag}={bad}");
        let (code, _, err) = coordinator(&[
            "run",
            sc.to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
            &arg,
        ]);
        assert_eq!(code, Some(2), "{flag} {bad}: {err}");
        assert!(
            err.contains(flag) && !err.contains("panicked"),
            "{flag} {bad}: {err}"
        );
        assert!(!out.exists(), "{flag} {bad}: the run directory was created");
        assert!(nothing_created(&name), "{flag} {bad}: shared memory left");
    }
}

#[test]
fn a_directory_holding_another_run_is_refused_unless_forced_and_only_run_files_go() {
    let dir = Scratch::new("force");
    let out = dir.0.join("run");
    let out_s = out.to_str().expect("utf-8");
    let sc = dir.file("s.toml", &GOOD.replace("steps = 300", "steps = 20"));
    let sc = sc.to_str().expect("utf-8");
    let (code, _, err) = coordinator(&["simulate", sc, "--out", out_s]);
    assert_eq!(code, Some(0), "{err}");
    // A figure of that run, and a file of the user's own, beside it.
    std::fs::write(out.join("states.png"), b"old figure").expect("write");
    std::fs::write(out.join("notes.txt"), b"mine").expect("write");
    let before = std::fs::read(out.join("trajectories.csv")).expect("read");
    let log = std::fs::read(out.join("run.log")).expect("read");
    for cmd in ["simulate", "run"] {
        let (code, _, err) = coordinator(&[cmd, sc, "--out", out_s]);
        assert_eq!(code, Some(2), "{cmd}: {err}");
        assert!(
            err.contains("holds another run") && err.contains("--force"),
            "{cmd}: {err}"
        );
        // Untouched: not a byte of the old run changed, not even its log.
        assert_eq!(
            std::fs::read(out.join("trajectories.csv")).expect("read"),
            before
        );
        assert_eq!(std::fs::read(out.join("run.log")).expect("read"), log);
    }
    let steps40 = GOOD.replace("steps = 300", "steps = 40");
    let sc40 = dir.file("s40.toml", &steps40);
    let (code, _, err) = coordinator(&[
        "simulate",
        sc40.to_str().expect("utf-8"),
        "--out",
        out_s,
        "--force",
    ]);
    assert_eq!(code, Some(0), "{err}");
    let traj = std::fs::read_to_string(out.join("trajectories.csv")).expect("read");
    assert_eq!(traj.lines().count(), 1 + 41 * 20, "the new run's");
    assert!(
        !out.join("states.png").exists(),
        "the old run's figure stayed"
    );
    assert_eq!(std::fs::read(out.join("notes.txt")).expect("read"), b"mine");
}

#[test]
fn a_scenario_takes_its_graph_in_networkx_formats_too() {
    let dir = Scratch::new("nxgraph");
    // A 10-cycle, as networkx writes it both ways.
    let edges: Vec<(usize, usize)> = (0..10).map(|i| (i, (i + 1) % 10)).collect();
    let edge_list: String = edges
        .iter()
        .map(|(i, j)| format!("{i} {j} {{}}\n"))
        .collect();
    let node_link = format!(
        "{{\"directed\": false, \"multigraph\": false, \"graph\": {{}}, \"nodes\": [{}], \"edges\": [{}]}}",
        (0..10)
            .map(|i| format!("{{\"id\": {i}}}"))
            .collect::<Vec<_>>()
            .join(", "),
        edges
            .iter()
            .map(|(i, j)| format!("{{\"source\": {i}, \"target\": {j}}}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    for (file, text) in [("ring.txt", edge_list), ("ring.json", node_link)] {
        dir.file(file, &text);
        let sc = dir.file(
            "s.toml",
            &format!(
                "name = \"nxring\"\nsteps = 5\n[graph]\nfile = \"{file}\"\n[dynamics]\n\
                 a = [[1.0, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\nk = [0.0476, 0.2036]\n\
                 [initial]\nseed = 7\nscale = 5.0\n"
            ),
        );
        let (code, stdout, err) = coordinator(&["check", sc.to_str().expect("utf-8"), "--json"]);
        assert_eq!(code, Some(0), "{file}: {err}");
        let facts: serde_json::Value = serde_json::from_str(&stdout).expect("json");
        assert_eq!(facts["n_agents"], 10, "{file}: {facts}");
    }
    // A bad one is named by the scenario's field.
    dir.file("bad.txt", "0 1\n1 two\n");
    let sc = dir.file(
        "s.toml",
        "name = \"nxring\"\nsteps = 5\n[graph]\nfile = \"bad.txt\"\n[dynamics]\n\
         a = [[1.0, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\n[initial]\nseed = 7\nscale = 5.0\n",
    );
    let (code, _, err) = coordinator(&["check", sc.to_str().expect("utf-8")]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("graph.file") && err.contains("line 2"),
        "{err}"
    );
}

//! The `topology` binary as a user runs it: outputs, JSON keys, exit codes, and one
//! clear line on stderr for every kind of bad input.

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn topology(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_topology"))
        .args(args)
        .output()
        .expect("spawn topology")
}

fn with_stdin(args: &[&str], input: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_topology"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn topology");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(input.as_bytes())
        .expect("write stdin");
    child.wait_with_output().expect("wait")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn graph_file(dir: &tempdir::Dir, name: &str, args: &[&str]) -> String {
    let path = dir.path(name);
    let mut full = vec!["generate"];
    full.extend_from_slice(args);
    full.extend_from_slice(&["-o", &path]);
    let o = topology(&full);
    assert!(o.status.success(), "{}", stderr(&o));
    path
}

/// A scratch directory removed on drop, even when the test fails.
mod tempdir {
    pub struct Dir(std::path::PathBuf);
    impl Dir {
        pub fn new(tag: &str) -> Dir {
            let p = std::env::temp_dir().join(format!("topology-cli-{tag}-{}", std::process::id()));
            std::fs::create_dir_all(&p).expect("mkdir");
            Dir(p)
        }
        pub fn path(&self, name: &str) -> String {
            self.0.join(name).to_string_lossy().into_owned()
        }
    }
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

#[test]
fn generate_is_reproducible_and_valid() {
    let a = topology(&["generate", "--n", "20", "--d", "6", "--seed", "7"]);
    let b = topology(&["generate", "--n", "20", "--d", "6", "--seed", "7"]);
    assert!(a.status.success());
    assert_eq!(a.stdout, b.stdout);
    let v: serde_json::Value = serde_json::from_slice(&a.stdout).expect("json");
    assert_eq!(v["n"], 20);
    assert_eq!(v["edges"].as_array().expect("edges").len(), 60);
    let p = topology(&["generate", "--kind", "petersen"]);
    let v: serde_json::Value = serde_json::from_slice(&p.stdout).expect("json");
    assert_eq!(v["edges"].as_array().expect("edges").len(), 15);
}

#[test]
fn analyze_json_section_6_2() {
    let dir = tempdir::Dir::new("a62");
    let g = graph_file(&dir, "g.json", &["--n", "20", "--d", "6", "--seed", "1051"]);
    let o = topology(&[
        "analyze",
        "--graph",
        &g,
        "--ground",
        "0",
        "--a",
        "1.07,1;0,1",
        "--b",
        "0;1",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let delta = v["laplacian"]["delta"].as_f64().expect("delta");
    let delta_bar = v["grounded"]["delta"].as_f64().expect("grounded delta");
    assert!(delta_bar < 1.07 && 1.07 < delta, "{delta_bar} {delta}");
    assert_eq!(v["dynamics"]["consensusable"], true);
    assert_eq!(v["dynamics"]["grounded_consensusable"], false);
    assert!(v["gain"]["spectral_radius"].as_f64().expect("rho") < 1.0);
    assert!(
        v["gain"]["grounded_spectral_radius"]
            .as_f64()
            .expect("rho bar")
            > 1.0
    );
    let added = v["countermeasure"]["added"].as_array().expect("added");
    let hist = v["countermeasure"]["delta_history"]
        .as_array()
        .expect("history");
    assert_eq!(added.len(), hist.len());
    assert!(hist.last().and_then(|x| x.as_f64()).expect("last") > 1.07);
    assert_eq!(
        v["laplacian"]["eigenvalues"].as_array().expect("eig").len(),
        20
    );
}

#[test]
fn complete_graph_delta_is_inf_and_stdin_works() {
    let g = stdout(&topology(&["generate", "--kind", "complete", "--n", "8"]));
    let o = with_stdin(&["analyze", "--graph", "-", "--ground", "0", "--json"], &g);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(v["laplacian"]["delta"], "inf");
    let d = v["grounded"]["delta"].as_f64().expect("δ̄");
    assert!((d - 9.0 / 7.0).abs() < 1e-12);
}

#[test]
fn design_and_countermeasure_commands() {
    let dir = tempdir::Dir::new("dc");
    let g = graph_file(&dir, "g.json", &["--n", "20", "--d", "6", "--seed", "1051"]);
    let o = topology(&[
        "design",
        "--graph",
        &g,
        "--a",
        "1.07,1;0,1",
        "--b",
        "0;1",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!(v["spectral_radius"]["radius"].as_f64().expect("rho") < 1.0);
    assert!(v["mari_residual_margin"].as_f64().expect("margin") > 0.0);
    // The robust design cannot exist here: exit 1 and both numbers on stderr.
    let o = topology(&[
        "design",
        "--graph",
        &g,
        "--a",
        "1.07,1;0,1",
        "--b",
        "0;1",
        "--robust",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(e.contains("M(A) = 1.07") && e.contains("δ = "), "{e}");
    assert_eq!(e.lines().count(), 1, "{e}");
    let o = topology(&[
        "countermeasure",
        "--graph",
        &g,
        "--ground",
        "0",
        "--a",
        "1.07,1;0,1",
        "--b",
        "0;1",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!(!v["added"].as_array().expect("added").is_empty());
    let o = topology(&["cheeger", "--graph", &g, "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!(v["h"].as_f64().expect("h") > 0.0);
}

#[test]
fn bad_input_is_one_line_and_exit_2() {
    let dir = tempdir::Dir::new("bad");
    let g = graph_file(&dir, "g.json", &["--n", "20", "--d", "6", "--seed", "1"]);
    let disconnected = dir.path("disc.json");
    std::fs::write(&disconnected, r#"{"n": 4, "edges": [[0, 1], [2, 3]]}"#).expect("write");
    let selfloop = dir.path("loop.json");
    std::fs::write(&selfloop, r#"{"n": 3, "edges": [[0, 1], [2, 2]]}"#).expect("write");
    let malformed = dir.path("bad.json");
    std::fs::write(&malformed, r#"{"n": 3, "edges": [[0, 1]"#).expect("write");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["generate", "--n", "5", "--d", "3"], "odd"),
        (vec!["generate", "--n", "6", "--d", "6"], "below n"),
        (vec!["generate", "--n", "6", "--d", "0"], "at least 1"),
        (
            vec!["analyze", "--graph", &disconnected],
            "graph is disconnected: λ2 = 0",
        ),
        (vec!["analyze", "--graph", &selfloop], "[2, 2]"),
        (vec!["analyze", "--graph", &malformed], "graph file"),
        (
            vec!["analyze", "--graph", "/nonexistent/g.json"],
            "reading graph file",
        ),
        (
            vec!["analyze", "--graph", &g, "--a", "1,1;0,1", "--b", "0;1;1"],
            "B must be 2×1",
        ),
        (
            vec!["analyze", "--graph", &g, "--a", "1,1;0", "--b", "0;1"],
            "row 1 has 1",
        ),
        (
            vec!["analyze", "--graph", &g, "--a", "1,NaN;0,1", "--b", "0;1"],
            "NaN",
        ),
        (
            vec![
                "analyze", "--graph", &g, "--a", "1,1;0,1", "--b", "0;1", "--k", "1,2,3",
            ],
            "K must be 1×2",
        ),
        (
            vec!["analyze", "--graph", &g, "--ground", "20"],
            "node 20 does not exist",
        ),
        (
            vec!["analyze", "--graph", &g, "--ground", "3,3"],
            "listed twice",
        ),
        (
            vec!["analyze", "--graph", &g, "--target", "1.07"],
            "needs a grounded set",
        ),
        (
            vec!["analyze", "--graph", &g, "--a", "1,1;0,1"],
            "--a and --b go together",
        ),
        (
            vec![
                "design",
                "--graph",
                &g,
                "--a",
                "1.07,1;0,1",
                "--b",
                "0;1",
                "--zeta",
                "0.99",
            ],
            "outside the admissible",
        ),
        (vec!["cheeger", "--graph", &g, "--bogus"], "bogus"),
    ];
    for (args, want) in cases {
        let o = topology(&args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(want), "{args:?}: {e}");
        assert!(
            !e.contains("panicked") && !e.contains("backtrace"),
            "{args:?}: {e}"
        );
        if args[0] != "cheeger" {
            assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
        }
    }
}

#[test]
fn large_cheeger_is_refused() {
    let g = stdout(&topology(&["generate", "--n", "30", "--d", "4"]));
    let o = with_stdin(&["cheeger", "--graph", "-"], &g);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("exceeds the limit 24"));
}

#[test]
fn sweep_json_rows_and_bad_sizes() {
    let o = topology(&[
        "sweep",
        "--n",
        "10,30",
        "--seeds",
        "3",
        "--nodes",
        "8",
        "--json",
        "--progress",
        "never",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("json");
    let rows = v["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[1]["n"], 30);
    assert_eq!(rows[1]["nodes_per_graph"], 8);
    let (r, rb) = (
        rows[1]["r"].as_f64().unwrap(),
        rows[1]["r_bar"].as_f64().unwrap(),
    );
    assert!(
        rb < r && rb <= rows[1]["r_bar_bound"].as_f64().unwrap(),
        "{v}"
    );
    // No progress bar when told not to (and none when stderr is not a terminal).
    assert!(stderr(&o).is_empty(), "{}", stderr(&o));
    for bad in [
        vec!["--n", "5", "--d", "5"],
        vec!["--n", "11", "--d", "3"],
        vec!["--n", "10,x"],
    ] {
        let mut args = vec!["sweep"];
        args.extend(bad.iter().copied());
        let o = topology(&args);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
        assert!(stderr(&o).starts_with("topology: error:"), "{}", stderr(&o));
    }
}

#[test]
fn a_device_or_a_huge_graph_is_refused_at_once() {
    let o = topology(&["analyze", "--graph", "/dev/zero"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0));
    assert!(err.contains("not a regular file"), "{err}");
    let o = with_stdin(
        &["analyze", "--graph", "-"],
        r#"{"n": 1000000000000, "edges": []}"#,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0));
    assert!(err.contains("larger than this tool takes"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let o = topology(&["generate", "--n", "100000000000", "--d", "6"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0));
    assert!(err.contains("larger than this tool takes"), "{err}");
}

#[test]
fn a_question_with_no_answer_still_prints_what_was_computed_and_why() {
    let dir = tempdir::Dir::new("noanswer");
    let g = graph_file(&dir, "g.json", &["--n", "20", "--d", "6", "--seed", "1051"]);
    // M(A) a hair below δ = 1.654054 (4·10⁻⁶): no ζ of the range certifies a
    // leaderless gain, not the midpoint nor any of the search (at 5.4·10⁻⁵ one
    // does).
    let thin = ["--graph", &g, "--a", "1.65405,1;0,1", "--b", "0;1"];
    let o = topology(&[&["design"][..], &thin].concat());
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stdout(&o)
            .contains("no gain for [2.431836, 9.868030] (λ2, λN): δ = 1.654054, M(A) = 1.654050"),
        "{}",
        stdout(&o)
    );
    assert!(stderr(&o).contains("no certificate"), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("no ζ certifies a gain"),
        "{}",
        stderr(&o)
    );
    let o = topology(&[&["design"][..], &thin, &["--json"]].concat());
    assert_eq!(o.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("json");
    assert!(
        v["error"]
            .as_str()
            .is_some_and(|e| e.contains("no certificate")),
        "{v}"
    );
    assert!((v["delta"].as_f64().expect("δ") - 1.654054).abs() < 1e-6);
    // The countermeasure, with no leaderless K to check, still answers.
    let o = topology(&[&["countermeasure", "--ground", "0"][..], &thin].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("redesigned K"), "{}", stdout(&o));
    assert!(
        stderr(&o).contains("no leaderless K to check"),
        "{}",
        stderr(&o)
    );
    // A budget of none says it did not reach the target, not that nothing was needed.
    let o = topology(&[
        "countermeasure",
        "--graph",
        &g,
        "--ground",
        "0",
        "--a",
        "1.07,1;0,1",
        "--b",
        "0;1",
        "--max-added",
        "0",
    ]);
    assert!(stdout(&o).contains("target NOT reached"), "{}", stdout(&o));
    assert!(!stdout(&o).contains("already exceeds"), "{}", stdout(&o));
}

#[test]
fn choices_places_a_value_among_greedy_and_random_choices() {
    let o = topology(&[
        "choices",
        "--n",
        "12",
        "--d",
        "3",
        "--seeds",
        "6",
        "--ground",
        "0",
        "--more",
        "2",
        "--value",
        "1:0.3:1.05",
        "--value",
        "2:99",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).expect("json");
    assert_eq!(v["more"].as_array().map(Vec::len), Some(2));
    let greedy = &v["more"][0]["greedy_delta"];
    let random = &v["more"][0]["random_delta"];
    // Greedy's median beats random's median.
    assert!(greedy[3].as_f64().expect("p50") >= random[3].as_f64().expect("p50"));
    // A λ̄1 above every choice is at the 100th percentile of both.
    assert_eq!(v["values"][1]["lambda_bar1_percentile_random"], 100.0);
    assert_eq!(v["values"][1]["lambda_bar1_percentile_greedy"], 100.0);
    for bad in ["3:0.5", "1:x", "0.5"] {
        let o = topology(&[
            "choices", "--n", "12", "--d", "3", "--seeds", "1", "--value", bad,
        ]);
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", stderr(&o));
        assert!(stderr(&o).contains("--value"), "{bad}: {}", stderr(&o));
    }
}

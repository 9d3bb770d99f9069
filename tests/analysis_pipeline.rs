//! The analysis as a script would chain it: separate `topology` processes passing
//! files and JSON between them must agree with each other.

use grounding_swarm::workspace_bin;
use serde_json::Value;
use std::process::Command;

fn run(args: &[&str]) -> Value {
    let o = Command::new(workspace_bin("topology"))
        .args(args)
        .output()
        .expect("spawn topology");
    assert!(
        o.status.success(),
        "topology {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("json output")
}

struct Scratch(std::path::PathBuf);
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn design_then_analyze_then_countermeasure_agree() {
    let dir = Scratch(std::env::temp_dir().join(format!("gs-pipeline-{}", std::process::id())));
    std::fs::create_dir_all(&dir.0).expect("mkdir");
    let g = dir.0.join("g.json").to_string_lossy().into_owned();
    let o = Command::new(workspace_bin("topology"))
        .args([
            "generate", "--n", "20", "--d", "6", "--seed", "1051", "-o", &g,
        ])
        .output()
        .expect("generate");
    assert!(o.status.success());
    let (a, b) = ("1.07,1;0,1", "0;1");

    // A designed K fed back with --k gives the radius the design reported.
    let design = run(&["design", "--graph", &g, "--a", a, "--b", b, "--json"]);
    let k: Vec<String> = design["k"]
        .as_array()
        .expect("k")
        .iter()
        .map(|x| format!("{:e}", x.as_f64().expect("number")))
        .collect();
    let k = k.join(",");
    let analysis = run(&[
        "analyze", "--graph", &g, "--a", a, "--b", b, "--k", &k, "--ground", "0", "--json",
    ]);
    let r_design = design["spectral_radius"]["radius"]
        .as_f64()
        .expect("design radius");
    let r_analyze = analysis["gain"]["spectral_radius"]
        .as_f64()
        .expect("analyze radius");
    assert!(
        (r_design - r_analyze).abs() < 1e-12,
        "{r_design} vs {r_analyze}"
    );

    // Grounding the nodes the countermeasure chose restores consensusability.
    let cm = run(&[
        "countermeasure",
        "--graph",
        &g,
        "--ground",
        "0",
        "--a",
        a,
        "--b",
        b,
        "--k",
        &k,
        "--json",
    ]);
    let set: Vec<String> = cm["final_set"]
        .as_array()
        .expect("final set")
        .iter()
        .map(|v| v.to_string())
        .collect();
    assert!(set.len() >= 2);
    let after = run(&[
        "analyze",
        "--graph",
        &g,
        "--a",
        a,
        "--b",
        b,
        "--k",
        &k,
        "--ground",
        &set.join(","),
        "--json",
    ]);
    assert_eq!(after["dynamics"]["grounded_consensusable"], true);
    let d = after["grounded"]["delta"].as_f64().expect("δ̄");
    let last = cm["delta_history"]
        .as_array()
        .and_then(|h| h.last())
        .and_then(Value::as_f64)
        .expect("history");
    assert!((d - last).abs() < 1e-12, "{d} vs {last}");
    // And the grounded loop under the current K agrees between the two commands.
    let r1 = cm["current_k_radius"]["radius"]
        .as_f64()
        .expect("cm radius");
    let r2 = after["gain"]["grounded_spectral_radius"]
        .as_f64()
        .expect("grounded radius");
    assert!((r1 - r2).abs() < 1e-12);
}

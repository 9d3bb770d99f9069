//! `--set KEY=VALUE` through the real binary: a run with overrides records the
//! overridden scenario, which reruns bit for bit; each override reaches the
//! plan (`check --json` shows it); a bad one is exit 2 naming it, before any
//! file is written.

use grounding_swarm::workspace_bin;
use std::path::PathBuf;
use std::process::{Command, Output};

struct Scratch(PathBuf);
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn coordinator(args: &[&str]) -> Output {
    Command::new(workspace_bin("coordinator"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("coordinator")
}

#[test]
fn overrides_reach_the_plan_are_recorded_and_rerun_bit_for_bit() {
    let s = Scratch(std::env::temp_dir().join(format!("gs-set-{}", std::process::id())));
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/section-6-3.toml");
    let first = s.0.join("first");
    let o = coordinator(&[
        "simulate",
        scenario,
        "--set",
        "steps=400",
        "--set",
        "graph.seed=7",
        "--set",
        "attack[0].at=30",
        "--set",
        "defence.policy=none",
        "--out",
        first.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let recorded = first.join("scenario.toml");
    let text = std::fs::read_to_string(&recorded).expect("scenario.toml");
    assert!(
        text.contains("--set steps=400 --set graph.seed=7"),
        "{text}"
    );
    // The recorded scenario is what ran: as a file of its own, the same bits.
    let again = s.0.join("again");
    let o = coordinator(&[
        "simulate",
        recorded.to_str().expect("utf-8"),
        "--out",
        again.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["trajectories.csv", "events.jsonl", "attacks.jsonl"] {
        assert_eq!(
            std::fs::read(first.join(f)).expect("first"),
            std::fs::read(again.join(f)).expect("again"),
            "{f}"
        );
    }
    // Each override reached the plan and the run.
    let facts = coordinator(&[
        "check",
        scenario,
        "--json",
        "--set",
        "graph.seed=7",
        "--set",
        "steps=400",
    ]);
    let facts: serde_json::Value = serde_json::from_slice(&facts.stdout).expect("facts");
    assert_eq!(facts["steps"], 400);
    let attacks = std::fs::read_to_string(first.join("attacks.jsonl")).expect("attacks");
    assert!(attacks.contains("\"applied\":30"), "{attacks}");
    let plain = std::fs::read(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/section-6-3.toml"),
    )
    .expect("scenario");
    assert_ne!(plain, text.as_bytes());

    // Bad overrides: exit 2 naming them, nothing written.
    let bad = s.0.join("bad");
    for (set, says) in [
        ("graph.sed=7", "--set graph.sed=7: unknown field `sed`"),
        ("steps=soon", "--set steps=soon"),
        ("attack[4].mode=freeze", "attack[4]"),
        ("defence.policy=sometimes", "--set defence.policy=sometimes"),
        ("graph.d=25", "graph.d"),
    ] {
        let o = coordinator(&[
            "simulate",
            scenario,
            "--set",
            set,
            "--out",
            bad.to_str().expect("utf-8"),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {err}");
        assert!(err.contains(says), "{set}: {err}");
        assert!(!bad.exists(), "{set}: wrote {}", bad.display());
    }
}

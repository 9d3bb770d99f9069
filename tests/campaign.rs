//! A campaign's vocabulary through the real binary. `--set KEY=VALUE`: a run
//! with overrides records the overridden scenario, which reruns bit for bit,
//! each override reaches the plan, and a bad one is exit 2 naming it before any
//! file is written. `coordinator campaign`: three shards run at once
//! and merged equal the unsharded campaign row for row (wall time aside); a
//! campaign interrupted by SIGINT keeps every finished row and `--resume`
//! completes it to the same rows; `rerun` writes one row's run directory with
//! the campaign's numbers; bad campaigns are exit 2 before anything runs.

use grounding_swarm::workspace_bin;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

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

fn ok(args: &[&str]) -> String {
    let o = coordinator(args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// results.csv without its wall-time column (the last).
fn rows(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("results.csv"))
        .expect("results.csv")
        .lines()
        .map(|l| l.rsplit_once(',').map_or(l, |(head, _)| head).to_string())
        .collect()
}

fn campaign_file(s: &Scratch, name: &str, axes: &str) -> String {
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/section-6-3.toml");
    let p = s.0.join(name);
    std::fs::write(&p, format!("scenario = \"{scenario}\"\n[axes]\n{axes}")).expect("write");
    p.display().to_string()
}

#[test]
fn shards_merge_to_the_whole_and_an_interrupted_campaign_resumes() {
    let s = Scratch(std::env::temp_dir().join(format!("gs-campaign-{}", std::process::id())));
    std::fs::create_dir_all(&s.0).expect("mkdir");
    let file = campaign_file(
        &s,
        "c.toml",
        "\"graph.seed\" = { from = 1, to = 10 }\n\"defence.policy\" = [\"ground-more\", \"redesign\"]\nsteps = [400]\n",
    );
    let whole = s.0.join("whole");
    let text = ok(&["campaign", &file, "--out", whole.to_str().expect("utf-8")]);
    assert!(text.contains("20 of 20 rows"), "{text}");
    let all = rows(&whole);
    assert_eq!(all.len(), 21);
    // Every row ran: 6.3 on ten graphs, node 0 identified alone each time.
    assert!(
        all[1..].iter().all(|r| r.contains(",completed,")),
        "{all:?}"
    );
    assert!(all[1..].iter().all(|r| r.contains(",0,0,true,")), "{all:?}");

    // With --keep-runs, the same rows, and each row's run directory beside them.
    let kept = s.0.join("kept");
    ok(&[
        "campaign",
        &file,
        "--out",
        kept.to_str().expect("utf-8"),
        "--keep-runs",
    ]);
    assert_eq!(rows(&kept), all);
    for r in 0..20 {
        let d = kept.join("runs").join(format!("row-{r}"));
        assert!(d.join("trajectories.csv").is_file(), "{}", d.display());
    }

    // Three shards at once, merged.
    let shard_dirs: Vec<PathBuf> = (1..=3).map(|k| s.0.join(format!("shard-{k}"))).collect();
    let children: Vec<_> = shard_dirs
        .iter()
        .enumerate()
        .map(|(k, d)| {
            Command::new(workspace_bin("coordinator"))
                .args([
                    "campaign",
                    &file,
                    "--out",
                    d.to_str().expect("utf-8"),
                    "--shard",
                ])
                .arg(format!("{}/3", k + 1))
                .args(["--jobs", "1"])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .expect("spawn")
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().expect("shard");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let merged = s.0.join("merged");
    let mut args = vec!["campaign".to_string(), "merge".into()];
    args.extend(shard_dirs.iter().map(|d| d.display().to_string()));
    args.extend(["--out".into(), merged.display().to_string()]);
    let text = ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(text.contains("20 of 20 rows"), "{text}");
    assert_eq!(rows(&merged), all);
    // A shard twice, or of another campaign, is refused.
    let o = coordinator(&[
        "campaign",
        "merge",
        shard_dirs[0].to_str().expect("utf-8"),
        shard_dirs[0].to_str().expect("utf-8"),
        "--out",
        s.0.join("twice").to_str().expect("utf-8"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("in two shards"));
    let other = campaign_file(&s, "other.toml", "\"graph.seed\" = [1, 2]\n");
    let other_dir = s.0.join("other");
    ok(&[
        "campaign",
        &other,
        "--out",
        other_dir.to_str().expect("utf-8"),
    ]);
    let o = coordinator(&[
        "campaign",
        "merge",
        whole.to_str().expect("utf-8"),
        other_dir.to_str().expect("utf-8"),
        "--out",
        s.0.join("mixed").to_str().expect("utf-8"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("is of campaign"));

    // Rerun one row: its run directory has the row's numbers.
    let run = s.0.join("row-7");
    ok(&[
        "campaign",
        "rerun",
        whole.to_str().expect("utf-8"),
        "7",
        "--out",
        run.to_str().expect("utf-8"),
    ]);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).expect("summary"))
            .expect("json");
    let row7 = &all[8];
    let head: Vec<&str> = all[0].split(',').collect();
    let col = |name: &str| {
        row7.split(',')
            .nth(head.iter().position(|h| *h == name).expect(name))
            .expect(name)
    };
    assert_eq!(
        summary["final_disagreement"]
            .as_f64()
            .expect("D")
            .to_string(),
        col("final_d"),
        "{row7}"
    );
    assert_eq!(summary["detection_step"].to_string(), col("detection_step"));
    // The rerun is the kept run of that row, bit for bit.
    assert_eq!(
        std::fs::read(run.join("trajectories.csv")).expect("rerun"),
        std::fs::read(kept.join("runs/row-7/trajectories.csv")).expect("kept")
    );

    // Interrupted, then resumed: the same rows. (A campaign large enough to
    // be stopped part way, one run at a time.)
    let big = campaign_file(
        &s,
        "big.toml",
        "\"graph.seed\" = { from = 1, to = 3000 }\nsteps = [300]\n",
    );
    let cut = s.0.join("cut");
    let mut child = Command::new(workspace_bin("coordinator"))
        .args([
            "campaign",
            &big,
            "--out",
            cut.to_str().expect("utf-8"),
            "--jobs",
            "1",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let t = Instant::now();
    while rows_so_far(&cut) < 50 && t.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(20));
    }
    // SIGINT, as Ctrl-C sends it.
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let status = child.wait().expect("wait");
    // (Lines, the header among them: every row seen before the signal is kept.)
    let partial = rows(&cut);
    assert!(partial.len() >= 50, "{}", partial.len());
    if partial.len() < 3001 {
        assert_eq!(status.code(), Some(130), "{status:?}");
        // Without --resume, the directory is not overwritten.
        let o = coordinator(&["campaign", &big, "--out", cut.to_str().expect("utf-8")]);
        assert_eq!(o.status.code(), Some(2));
    }
    ok(&[
        "campaign",
        &big,
        "--out",
        cut.to_str().expect("utf-8"),
        "--resume",
    ]);
    let full = s.0.join("full");
    ok(&["campaign", &big, "--out", full.to_str().expect("utf-8")]);
    let resumed = rows(&cut);
    assert_eq!(resumed.len(), 3001);
    assert_eq!(resumed, rows(&full));
}

fn rows_so_far(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("results.csv")).map_or(0, |t| t.lines().count())
}

#[test]
fn bad_campaigns_are_refused_before_anything_runs() {
    let s = Scratch(std::env::temp_dir().join(format!("gs-campaign-bad-{}", std::process::id())));
    std::fs::create_dir_all(&s.0).expect("mkdir");
    let out = s.0.join("out");
    for (axes, says) in [
        ("\"graph.sed\" = [1, 2]\n", "axis graph.sed = 1"),
        ("\"graph.d\" = [6, 20]\n", "axis graph.d = 20"),
        ("", "the grid is empty"),
        (
            "\"graph.seed\" = { from = 1, to = 100000 }\n\"initial.seed\" = { from = 1, to = 1000 }\n",
            "pass --yes",
        ),
    ] {
        let file = campaign_file(&s, "bad.toml", axes);
        let o = coordinator(&["campaign", &file, "--out", out.to_str().expect("utf-8")]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{axes}: {err}");
        assert!(err.contains(says), "{axes}: {err}");
        assert!(!out.exists(), "{axes}: wrote {}", out.display());
    }
    let file = campaign_file(&s, "ok.toml", "\"graph.seed\" = [1]\n");
    for (args, says) in [
        (vec!["--shard", "4/3"], "K runs from 1 to M"),
        (vec!["--jobs", "0"], "--jobs 0"),
    ] {
        let mut full = vec![
            "campaign",
            file.as_str(),
            "--out",
            out.to_str().expect("utf-8"),
        ];
        full.extend(args);
        let o = coordinator(&full);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(says), "{err}");
    }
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

#[test]
fn vector_axes_are_quoted_and_resume_refuses_another_campaign() {
    let s = Scratch(std::env::temp_dir().join(format!("gs-campaign-vec-{}", std::process::id())));
    std::fs::create_dir_all(&s.0).expect("mkdir");
    let file = campaign_file(
        &s,
        "a.toml",
        "\"dynamics.a\" = [[[1.07, 1.0], [0.0, 1.0]], [[1.33, 1.0], [0.0, 1.0]]]\n\"graph.seed\" = [1, 2]\nsteps = [300]\n",
    );
    let out = s.0.join("a");
    ok(&["campaign", &file, "--out", out.to_str().expect("utf-8")]);
    let m: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("campaign.json")).expect("campaign.json"),
    )
    .expect("json");
    assert_eq!(
        (m["rows"].as_u64(), m["failed"].as_u64()),
        (Some(4), Some(0)),
        "{m}"
    );
    let text = std::fs::read_to_string(out.join("results.csv")).expect("results");
    // The matrix is one quoted field; every line has the header's width.
    assert!(text.contains(",\"[[1.33, 1.0], [0.0, 1.0]]\","), "{text}");
    // The same directory, another campaign: --resume refuses it by its hash.
    let other = campaign_file(
        &s,
        "a.toml",
        "\"dynamics.a\" = [[[1.07, 1.0], [0.0, 1.0]], [[1.33, 1.0], [0.0, 1.0]]]\n\"graph.seed\" = [1, 3]\nsteps = [300]\n",
    );
    let o = coordinator(&[
        "campaign",
        &other,
        "--out",
        out.to_str().expect("utf-8"),
        "--resume",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("holds rows of campaign"), "{err}");
}

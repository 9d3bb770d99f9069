//! `coordinator plot` through the real binary: the figures of a run directory are
//! valid PNG (decodable, the size asked for, not blank, the event colours present)
//! and valid SVG (well-formed XML, the same size, text as text), the report names
//! the events, and bad input is exit 2 with the path named.

use grounding_swarm::workspace_bin;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A scratch directory removed on drop, even when the test fails.
struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Scratch {
        let d = std::env::temp_dir().join(format!("gs-plot-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("mkdir");
        Scratch(d)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn run(bin: &str, args: &[&str]) -> Output {
    Command::new(workspace_bin(bin))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("spawn")
}

fn ok(bin: &str, args: &[&str]) -> String {
    let o = run(bin, args);
    assert!(
        o.status.success(),
        "{bin} {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn scenario() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/section-6-3.toml")
}

/// A reference run of the section 6.3 scenario (freeze, alarm, ground-more).
fn reference_run(s: &Scratch, sub: &str) -> PathBuf {
    let out = s.0.join(sub);
    ok(
        "coordinator",
        &[
            "simulate",
            scenario().to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
        ],
    );
    out
}

/// Decodes a PNG and checks its size; returns its RGB pixels.
fn png_pixels(p: &Path, w: u32, h: u32) -> Vec<[u8; 3]> {
    let file = std::fs::File::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut dec = png::Decoder::new(std::io::BufReader::new(file));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().expect("PNG header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("PNG data");
    assert_eq!((info.width, info.height), (w, h), "{}: size", p.display());
    let ch = info.color_type.samples();
    assert!(ch >= 3, "{}: colour PNG expected", p.display());
    buf[..info.buffer_size()]
        .chunks(ch)
        .map(|c| [c[0], c[1], c[2]])
        .collect()
}

/// Not blank: a fair share of non-white pixels, and some of the given colour
/// (within a small distance: antialiasing blends edges).
fn assert_drawn(p: &Path, px: &[[u8; 3]], colour: [u8; 3], what: &str) {
    let inked = px.iter().filter(|c| **c != [255, 255, 255]).count();
    assert!(
        inked * 100 > px.len(),
        "{}: only {inked} of {} pixels drawn",
        p.display(),
        px.len()
    );
    let near = |c: &[u8; 3]| (0..3).all(|i| (c[i] as i32 - colour[i] as i32).abs() <= 12);
    let hits = px.iter().filter(|c| near(c)).count();
    assert!(
        hits > 50,
        "{}: {what} ({colour:?}) not drawn ({hits} pixels)",
        p.display()
    );
}

/// Parses an SVG and checks its size and that it has text.
fn assert_svg(p: &Path, w: u32, h: u32, must_say: &str) {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let doc = roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "svg");
    assert_eq!(root.attribute("width"), Some(w.to_string().as_str()));
    assert_eq!(root.attribute("height"), Some(h.to_string().as_str()));
    let said: String = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| n.text())
        .collect::<Vec<_>>()
        .join("|");
    assert!(
        said.contains(must_say),
        "{}: no text {must_say:?} in {said}",
        p.display()
    );
    assert!(
        doc.descendants()
            .filter(|n| n.has_tag_name("polyline") || n.has_tag_name("path"))
            .count()
            > 5
    );
}

const RED: [u8; 3] = [205, 30, 30];
const GREEN: [u8; 3] = [20, 150, 60];

#[test]
fn a_run_directory_gets_valid_png_and_svg_figures_and_a_report() {
    let s = Scratch::new("run");
    let dir = reference_run(&s, "ref");
    let listed = ok("coordinator", &["plot", dir.to_str().expect("utf-8")]);
    for (stem, w, h, says) in [
        ("states", 1200, 900, "freeze [0] (k = 50)"),
        ("disagreement", 1200, 600, "freeze [0] (k = 50)"),
        ("network", 900, 960, "attacked: 0"),
    ] {
        let png = dir.join(format!("{stem}.png"));
        let svg = dir.join(format!("{stem}.svg"));
        assert!(
            listed.contains(&png.display().to_string()),
            "{stem}.png not listed: {listed}"
        );
        let px = png_pixels(&png, w, h);
        assert_drawn(&png, &px, RED, "the attacked node");
        if stem != "disagreement" {
            assert_drawn(&png, &px, GREEN, "the defensively grounded node");
        }
        assert_svg(&svg, w, h, says);
    }
    let report = std::fs::read_to_string(dir.join("report.md")).expect("report.md");
    for must in [
        "| 50 | attack | freeze [0] |",
        "| 51 | identified | node 0",
        "grounded [7] more",
        "![network](network.png)",
        // Enough to make the run again from the report alone.
        "## Reproducing this run",
        "| A | [[1.07, 1], [0, 1]] |",
        "(designed by topology: leaderless",
        "random 6-regular, N = 20, seed 1051",
        "seed 7 |",
        "| attack order #0 | freeze on nodes [0], from the scenario's attack 0, applied from step 50 |",
        "name = \"",
    ] {
        assert!(report.contains(must), "report.md lacks {must:?}:\n{report}");
    }
    let analysis: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("analysis.json")).expect("analysis.json"),
    )
    .expect("analysis.json is JSON");
    let delta = analysis["laplacian"]["delta"].as_f64().expect("δ");
    assert!((delta - 1.654054).abs() < 1e-6, "δ = {delta}");
}

#[test]
fn runs_side_by_side_and_the_eigenratio_sweep() {
    let s = Scratch::new("cmp");
    let a = reference_run(&s, "a");
    let b = reference_run(&s, "b");
    let stem = s.0.join("fig/both");
    let stem_s = stem.to_str().expect("utf-8");
    ok(
        "coordinator",
        &[
            "plot",
            a.to_str().expect("utf-8"),
            b.to_str().expect("utf-8"),
            "--out",
            stem_s,
            "--label",
            "first",
            "--label",
            "second",
            "--component",
            "2",
        ],
    );
    // Two panels side by side.
    let png = PathBuf::from(format!("{stem_s}.png"));
    let px = png_pixels(&png, 1400, 530);
    assert_drawn(&png, &px, RED, "the attacked node");
    assert_svg(&PathBuf::from(format!("{stem_s}.svg")), 1400, 530, "second");
    let dis = PathBuf::from(format!("{stem_s}-disagreement.png"));
    png_pixels(&dis, 1200, 600);

    let sweep = s.0.join("sweep.json");
    ok(
        "topology",
        &[
            "sweep",
            "--d",
            "4",
            "--n",
            "10,20,40",
            "--seeds",
            "3",
            "--progress",
            "never",
            "-o",
            sweep.to_str().expect("utf-8"),
        ],
    );
    let fig5 = s.0.join("fig5");
    ok(
        "coordinator",
        &[
            "plot",
            "--sweep",
            sweep.to_str().expect("utf-8"),
            "--out",
            fig5.to_str().expect("utf-8"),
        ],
    );
    let p = fig5.with_extension("png");
    let px = png_pixels(&p, 1400, 620);
    assert!(px.iter().filter(|c| **c != [255, 255, 255]).count() * 100 > px.len());
    assert_svg(&fig5.with_extension("svg"), 1400, 620, "N");
}

#[test]
fn metrics_give_the_runs_numbers_for_scripts() {
    let s = Scratch::new("metrics");
    let dir = reference_run(&s, "ref");
    let d = dir.to_str().expect("utf-8");
    let text = ok("coordinator", &["metrics", d]);
    let get = |k: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(&format!("{k} ")))
            .unwrap_or_else(|| panic!("no {k} in\n{text}"))
            .to_string()
    };
    // The section 6.3 story: node 0 frozen at 50, alarm at 53, node 7 grounded.
    assert_eq!(get("identified"), "0");
    assert_eq!(get("identified_step"), "51");
    assert_eq!(get("countermeasure_step"), get("detection_step"));
    assert_eq!(get("added"), "7");
    assert_eq!(get("recovered"), "true");
    let delta_bar: f64 = get("delta_bar").parse().expect("δ̄");
    let m: f64 = get("unstable_product").parse().expect("M(A)");
    assert!(delta_bar < m, "δ̄ {delta_bar} < M(A) {m}");
    let predicted: f64 = get("rate_countermeasure_predicted").parse().expect("ρ̄");
    let measured: f64 = get("rate_countermeasure_measured").parse().expect("rate");
    assert!((measured - predicted).abs() < 5e-3 * predicted);
    // Settles after the countermeasure, near its slowest mode's time.
    let settle: f64 = get("settling_x1").parse().expect("settling");
    let slowest: f64 = get("settling_slowest_mode").parse().expect("slowest mode");
    assert!(
        settle > 0.5 * slowest && settle < 1.5 * slowest,
        "{settle} vs {slowest}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&ok("coordinator", &["metrics", d, "--json"])).expect("JSON");
    assert_eq!(json["added"], serde_json::json!([7]));
    let o = run(
        "coordinator",
        &["metrics", s.0.join("none").to_str().expect("utf-8")],
    );
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn bad_input_is_exit_2_naming_the_path() {
    let s = Scratch::new("bad");
    let missing = s.0.join("no-such-run");
    let empty = s.0.join("empty");
    std::fs::create_dir_all(&empty).expect("mkdir");
    let junk = s.0.join("junk.json");
    std::fs::write(&junk, "{ not json").expect("write");
    let cases: Vec<(Vec<String>, String)> = vec![
        (
            vec![missing.display().to_string()],
            missing.display().to_string(),
        ),
        (vec![empty.display().to_string()], "summary.json".into()),
        (
            vec![],
            "run directories, --sweep FILE, --noise DIR or --selection FILE".into(),
        ),
        (
            vec![
                "--sweep".into(),
                junk.display().to_string(),
                "--out".into(),
                s.0.join("x").display().to_string(),
            ],
            "junk.json".into(),
        ),
        (
            vec![
                empty.display().to_string(),
                "--label".into(),
                "a".into(),
                "--label".into(),
                "b".into(),
            ],
            "--label".into(),
        ),
    ];
    for (args, names) in cases {
        let mut full = vec!["plot".to_string()];
        full.extend(args.iter().cloned());
        let refs: Vec<&str> = full.iter().map(String::as_str).collect();
        let o = run("coordinator", &refs);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "plot {args:?}: {err}");
        assert!(
            err.contains(&names),
            "plot {args:?}: stderr does not name {names:?}: {err}"
        );
    }
    // Nothing written into the bad directory.
    assert_eq!(std::fs::read_dir(&empty).expect("read").count(), 0);
}

#[test]
fn a_run_that_overflowed_is_still_drawn() {
    // States up to 1e307, then NaN: the run ended on its overflow; its figures
    // are drawn (no infinite axis, no endless tick search) and say what they can.
    let s = Scratch::new("overflow");
    let sc = s.0.join("huge.toml");
    std::fs::write(
        &sc,
        "name = \"plothuge\"\nsteps = 1000\n[graph]\nn = 8\nd = 3\nseed = 1\n[dynamics]\n\
         a = [[10.0, 1.0], [0.0, 10.0]]\nb = [0.0, 1.0]\nk = [0.0, 0.0]\n\
         [initial]\nseed = 1\nscale = 5.0\n",
    )
    .expect("write");
    let dir = s.0.join("run");
    let o = run(
        "coordinator",
        &[
            "simulate",
            sc.to_str().expect("utf-8"),
            "--out",
            dir.to_str().expect("utf-8"),
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let mut child = Command::new(workspace_bin("coordinator"))
        .args(["plot", dir.to_str().expect("utf-8")])
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("plot");
    let t = std::time::Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().expect("try_wait") {
            break st;
        }
        if t.elapsed() > std::time::Duration::from_secs(60) {
            let _ = child.kill();
            panic!("plot of an overflowed run did not finish");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    assert!(status.success());
    assert!(dir.join("states.png").exists() && dir.join("report.md").exists());
}

#[test]
fn detect_measures_the_noisy_detector_and_its_figure_is_drawn() {
    let s = Scratch::new("detect");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let noisy = root.join("scenarios/section-6-3-noisy.toml");
    let noisy = noisy.to_str().expect("path");
    // Three runs of 100 steps: node 0, frozen at step 50, is found at its first
    // frozen state in each; every other agent-step, and node 0's first 50
    // states, are clean: 3 × (19 × 100 + 50).
    let text = ok(
        "coordinator",
        &["detect", noisy, "--runs", "3", "--steps", "100", "--json"],
    );
    let study: rundir::study::Study = serde_json::from_str(&text).expect("a study");
    assert_eq!((study.runs, study.steps), (3, 100));
    assert_eq!(study.clean_agent_steps, 3 * (19 * 100 + 50));
    assert_eq!(study.detector, "chi2");
    assert_eq!(study.detections.len(), 3);
    for d in &study.detections {
        assert_eq!(
            (d.node, d.at, d.delay, d.named_first),
            (0, 50, Some(1), true)
        );
        assert!(d.size_sigmas > 5.0, "{d:?}");
    }
    assert!(
        study.floor.is_none(),
        "an attacked network has no floor measured"
    );
    // The figure from a directory of studies.
    let dir = s.0.join("study");
    std::fs::create_dir_all(dir.join("delay")).expect("mkdir");
    std::fs::write(dir.join("delay/chi2.json"), &text).expect("write");
    let stem = s.0.join("noise");
    ok(
        "coordinator",
        &[
            "plot",
            "--noise",
            dir.to_str().expect("path"),
            "--out",
            stem.to_str().expect("path"),
        ],
    );
    for ext in ["png", "svg"] {
        let f = s.0.join(format!("noise.{ext}"));
        assert!(std::fs::metadata(&f).expect(ext).len() > 1000, "{f:?}");
    }
    // Bad input: exit 2, naming what is wrong.
    let plain = root.join("scenarios/section-6-3.toml");
    let empty = s.0.join("empty");
    std::fs::create_dir_all(&empty).expect("mkdir");
    for (args, says) in [
        (vec!["detect", plain.to_str().expect("path")], "no [noise]"),
        (vec!["detect", noisy, "--kind", "bayes"], "chi2 or cusum"),
        (vec!["detect", noisy, "--runs", "0"], "--runs 0"),
        (
            vec!["detect", noisy, "--alpha", "0.7"],
            "detector.false_alarm_rate",
        ),
        (
            vec![
                "plot",
                "--noise",
                empty.to_str().expect("path"),
                "--out",
                "x",
            ],
            "no study",
        ),
        (
            vec!["plot", "--noise", empty.to_str().expect("path")],
            "--noise needs --out",
        ),
    ] {
        let o = run("coordinator", &args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}

#[test]
fn the_selection_study_draws_its_figure_and_bad_input_is_named() {
    let s = Scratch::new("selection");
    let study = s.0.join("selection.json");
    let study_arg = study.display().to_string();
    let table = ok(
        "topology",
        &[
            "selection",
            "--n",
            "14",
            "--d",
            "4",
            "--seeds",
            "3",
            "--fractions",
            "0.3,0.7",
            "--progress",
            "never",
            "-o",
            &study_arg,
        ],
    );
    // Exact's count is proven on every case at N = 14, and it is optimal.
    assert!(table.contains("exact's count unknown in 0"), "{table}");
    assert!(
        table
            .lines()
            .any(|l| l.contains(" exact ") && l.contains("100%")),
        "{table}"
    );
    let stem = s.0.join("fig/selection");
    ok(
        "coordinator",
        &[
            "plot",
            "--selection",
            &study_arg,
            "--out",
            &stem.display().to_string(),
        ],
    );
    let png = stem.with_extension("png");
    let px = png_pixels(&png, 1400, 620);
    // Greedy's curve in the honest agents' blue.
    assert_drawn(&png, &px, [70, 110, 160], "greedy");
    assert_svg(&stem.with_extension("svg"), 1400, 620, "nodes added until");

    let junk = s.0.join("junk.json");
    std::fs::write(&junk, "{\"cases\": 3}").expect("write");
    for (args, names) in [
        (
            vec!["plot", "--selection", &study_arg],
            "--selection needs --out",
        ),
        (
            vec![
                "plot",
                "--selection",
                junk.to_str().expect("utf-8"),
                "--out",
                "x",
            ],
            "junk.json",
        ),
    ] {
        let o = run("coordinator", &args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(names), "{args:?}: {err}");
    }
    for (args, names) in [
        (
            vec!["selection", "--n", "14", "--d", "4", "--fractions", "1.5"],
            "1.5",
        ),
        (vec!["selection", "--n", "3", "--d", "2"], "not 3"),
        (vec!["selection", "--n", "14,x", "--d", "4"], "--n"),
    ] {
        let o = run("topology", &args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(names), "{args:?}: {err}");
    }
}

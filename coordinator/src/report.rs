//! `report.md` and `analysis.json` of a run directory: the network's numbers (from
//! `topology`, for the graph and gain the run used, grounded at the attacked
//! nodes), the events, the predicted against the measured rates, the paper's
//! numbers beside this run's when the scenario has a `[paper]` table, and the
//! figures.

use crate::plot::PlotError;
use crate::rundata::{MarkerKind, RunData};
use nalgebra::DMatrix;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::PathBuf;
use topology::analysis::{self, Analysis, AnalyzeOptions};
use topology::{Dynamics, GroundSet};

/// The run's network analysed by `topology`: leaderless spectrum, the grounded one
/// at the attacked nodes, M(A), the gain's radii and the greedy countermeasure.
pub fn analyse(run: &RunData) -> Result<Analysis, PlotError> {
    let here = run.dir.join("scenario.toml");
    let d = &run.scenario.dynamics;
    let n = d.a.len();
    let a = DMatrix::from_fn(n, n, |i, j| d.a[i].get(j).copied().unwrap_or(f64::NAN));
    let b = DMatrix::from_column_slice(d.b.len(), 1, &d.b);
    let dynamics = Dynamics::new(a, b).map_err(|e| PlotError::input(&here, e.to_string()))?;
    let k: Vec<f64> = run.summary["k"]
        .as_array()
        .map(|v| v.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default();
    let k = dynamics
        .gain(&k)
        .map_err(|e| PlotError::input(&run.dir.join("summary.json"), e.to_string()))?;
    let ground = if run.attacked.is_empty() {
        None
    } else {
        Some(
            GroundSet::new(run.n, &run.attacked)
                .map_err(|e| PlotError::input(&here, e.to_string()))?,
        )
    };
    let opts = AnalyzeOptions {
        ground,
        dynamics: Some(dynamics),
        k: Some(k),
        ..AnalyzeOptions::default()
    };
    analysis::analyze(&run.graph, &opts)
        .map_err(|e| PlotError::input(&run.dir.join("graph.json"), e.to_string()))
}

/// A JSON array of numbers to 6 decimals, "[a, b]".
fn fv(v: &Value) -> String {
    let items: Vec<String> = v
        .as_array()
        .into_iter()
        .flatten()
        .map(|x| x.as_f64().map_or_else(|| x.to_string(), f6))
        .collect();
    format!("[{}]", items.join(", "))
}

fn f6(v: f64) -> String {
    if v.is_infinite() {
        "∞".into()
    } else {
        format!("{v:.6}")
    }
}

fn opt_f(v: &Value) -> Option<f64> {
    v.as_f64()
}

/// The band of the settling times: 2 % of the peak deviation.
pub const SETTLING_BAND: f64 = 0.02;

/// The step settling times count from: the first disturbance (the section 6.1
/// platoon is hijacked at step 0 and disturbed at 10), else the last
/// countermeasure (what settles is the countered network), else the first attack,
/// else 0.
pub fn settling_from(run: &RunData) -> u64 {
    let steps = |kind: MarkerKind| {
        run.markers
            .iter()
            .filter(move |m| m.kind == kind)
            .map(|m| m.step)
    };
    steps(MarkerKind::Disturbance)
        .min()
        .or_else(|| steps(MarkerKind::Countermeasure).max())
        .or_else(|| steps(MarkerKind::Attack).min())
        .unwrap_or(0)
}

/// The run's figures in one flat list, for scripts (`coordinator metrics`): the
/// network's numbers, the events, the rates and the settling times. Absent
/// quantities are null.
pub fn metrics(run: &RunData, a: &Analysis) -> Vec<(String, Value)> {
    let s = &run.summary;
    let mut m: Vec<(String, Value)> = Vec::new();
    let mut put = |k: &str, v: Value| m.push((k.to_string(), v));
    put("name", run.name.clone().into());
    put("n", run.n.into());
    put("steps", s["steps_completed"].clone());
    put("outcome", s["outcome"].clone());
    put("final_disagreement", s["final_disagreement"].clone());
    put("converged", s["converged"].clone());
    put("delta", a.laplacian.delta.into());
    put("delta_bar", a.grounded.as_ref().map(|g| g.delta).into());
    put(
        "lambda_bar1",
        a.grounded.as_ref().map(|g| g.lambda_min).into(),
    );
    put(
        "unstable_product",
        a.dynamics.as_ref().map(|d| d.unstable_product).into(),
    );
    put("attacked", run.attacked.clone().into());
    put("disturbed", run.disturbed.clone().into());
    let identified: Vec<Value> = s["identified"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|i| i["node"].clone())
        .collect();
    put("identified", identified.into());
    put("identified_step", s["identified"][0]["step"].clone());
    put("detection_step", s["detection_step"].clone());
    let cm = last_countermeasure(s);
    put(
        "countermeasure_step",
        cm.map_or(Value::Null, |c| c["step"].clone()),
    );
    put("added", run.defended.clone().into());
    put(
        "countermeasure_nodes",
        cm.map_or(Value::Null, |c| c["nodes"].clone()),
    );
    put(
        "lambda_bar1_after",
        cm.map_or(Value::Null, |c| c["interval"][0].clone()),
    );
    put(
        "delta_bar_after",
        cm.map_or(Value::Null, |c| c["delta"].clone()),
    );
    // The first rate of each kind unsuffixed, later ones _2, _3, …
    let mut seen: Vec<&str> = Vec::new();
    for r in s["rates"].as_array().into_iter().flatten() {
        let after = r["after"].as_str().unwrap_or("?");
        seen.push(after);
        let nth = seen.iter().filter(|&&a| a == after).count();
        let key = if nth == 1 {
            after.to_string()
        } else {
            format!("{after}_{nth}")
        };
        put(&format!("rate_{key}_step"), r["step"].clone());
        put(&format!("rate_{key}_predicted"), r["predicted"].clone());
        put(&format!("rate_{key}_measured"), r["measured"].clone());
    }
    // D(k) at the first attack and at the last countermeasure: lost or not.
    let d_at = |k: Option<u64>| -> Value {
        k.and_then(|k| run.disagreement.get(k as usize).copied())
            .into()
    };
    let first_attack = run
        .markers
        .iter()
        .filter(|m| m.kind == MarkerKind::Attack)
        .map(|m| m.step)
        .min();
    put("d_attack", d_at(first_attack));
    put(
        "d_countermeasure",
        d_at(cm.and_then(|c| c["step"].as_u64())),
    );
    // The regime after the last event, whatever it was.
    let last = s["rates"].as_array().and_then(|r| r.last());
    for (k, f) in [
        ("step", "step"),
        ("predicted", "predicted"),
        ("measured", "measured"),
    ] {
        put(
            &format!("rate_last_{k}"),
            last.map_or(Value::Null, |r| r[f].clone()),
        );
    }
    put("recovered", s["recovered"].clone());
    let from = settling_from(run);
    put("settling_from", from.into());
    for c in 0..run.dim {
        put(
            &format!("settling_x{}", c + 1),
            run.settling_time(c, from, SETTLING_BAND).into(),
        );
    }
    put("settling_slowest_mode", slowest_mode_settling(s).into());
    m
}

/// Steps for the slowest mode of the regime after the last event to shrink to the
/// band, ⌈ln(band) / ln ρ⌉ (ρ predicted by `topology`): the settling time of a
/// disturbance that excites that mode as much as any. A disturbance at one agent of
/// a large grounded network excites it little, so the measured time can be shorter.
pub fn slowest_mode_settling(summary: &Value) -> Option<u64> {
    let rho = summary["rates"].as_array()?.last()?["predicted"].as_f64()?;
    (rho > 0.0 && rho < 1.0).then(|| (SETTLING_BAND.ln() / rho.ln()).ceil() as u64)
}

/// Writes `report.md` and `analysis.json` into the run directory; returns the
/// report's path.
pub fn write(run: &RunData) -> Result<PathBuf, PlotError> {
    let a = analyse(run)?;
    let apath = run.dir.join("analysis.json");
    let json =
        serde_json::to_string_pretty(&a).map_err(|e| PlotError::input(&apath, e.to_string()))?;
    std::fs::write(&apath, json + "\n").map_err(|e| PlotError::input(&apath, e.to_string()))?;
    let path = run.dir.join("report.md");
    std::fs::write(&path, render(run, &a)).map_err(|e| PlotError::input(&path, e.to_string()))?;
    Ok(path)
}

/// The last countermeasure applied (not refused), from `summary.json`.
fn last_countermeasure(summary: &Value) -> Option<&Value> {
    summary["countermeasures"]
        .as_array()?
        .iter()
        .rfind(|e| e["event"] == "countermeasure")
}

/// The report's text.
pub fn render(run: &RunData, a: &Analysis) -> String {
    let s = &run.summary;
    let mut t = String::new();
    let _ = writeln!(t, "# {}\n", run.name);
    let _ = writeln!(
        t,
        "{} run, N = {} agents ({}), state dimension {}, {} of {} steps, outcome **{}**; \
         final disagreement {:.3e} ({}).\n",
        s["mode"].as_str().unwrap_or("?"),
        run.n,
        a.graph.regular_degree.map_or_else(
            || format!("{} edges", a.graph.edges),
            |d| format!("{d}-regular")
        ),
        run.dim,
        s["steps_completed"].as_u64().unwrap_or(0),
        s["steps_requested"].as_u64().unwrap_or(0),
        s["outcome"].as_str().unwrap_or("?"),
        s["final_disagreement"].as_f64().unwrap_or(f64::NAN),
        if s["converged"].as_bool() == Some(true) {
            "consensus"
        } else {
            "no consensus"
        }
    );

    let _ = writeln!(t, "## The network and the gain\n");
    let _ = writeln!(t, "| quantity | value |\n|---|---|");
    let l = &a.laplacian;
    let _ = writeln!(t, "| λ2, λN | {}, {} |", f6(l.lambda2), f6(l.lambda_max));
    let _ = writeln!(t, "| r = λ2/λN | {} |", f6(l.eigenratio));
    let _ = writeln!(t, "| δ = (1 + r)/(1 − r) | {} |", f6(l.delta));
    if let Some(g) = &a.grounded {
        let _ = writeln!(t, "| grounded (attacked) nodes | {:?} |", g.nodes);
        let _ = writeln!(
            t,
            "| λ̄1, λ̄max | {}, {} |",
            f6(g.lambda_min),
            f6(g.lambda_max)
        );
        let _ = writeln!(t, "| r̄ = λ̄1/λ̄max | {} |", f6(g.eigenratio));
        let _ = writeln!(t, "| δ̄ | {} |", f6(g.delta));
    }
    if let Some(d) = &a.dynamics {
        let _ = writeln!(t, "| M(A) = ∏ \\|λᵘ(A)\\| | {} |", f6(d.unstable_product));
        let _ = writeln!(
            t,
            "| consensusable (M(A) < δ) | {} |",
            if d.consensusable { "yes" } else { "no" }
        );
        if let Some(gc) = d.grounded_consensusable {
            let _ = writeln!(
                t,
                "| grounded consensusable (M(A) < δ̄) | {} |",
                if gc { "yes" } else { "no" }
            );
        }
    }
    if let Some(g) = &a.gain {
        let _ = writeln!(
            t,
            "| K | [{}] |",
            g.k.iter().map(|&v| f6(v)).collect::<Vec<_>>().join(", ")
        );
        let _ = writeln!(
            t,
            "| ρ on the disagreement subspace | {} |",
            f6(g.spectral_radius)
        );
        if let Some(r) = g.grounded_spectral_radius {
            let _ = writeln!(t, "| ρ̄ on the grounded loop | {} |", f6(r));
        }
    }

    let _ = writeln!(t, "\n## Events\n");
    let _ = writeln!(t, "| step | event | details |\n|---|---|---|");
    let mut rows: Vec<(u64, String, String)> = Vec::new();
    for m in &run.markers {
        match m.kind {
            MarkerKind::Attack => rows.push((m.step, "attack".into(), m.label.clone())),
            MarkerKind::Disturbance => {
                rows.push((m.step, "disturbance".into(), m.label.clone()));
            }
            // Alarm and countermeasure come with their details from the summary.
            MarkerKind::Alarm | MarkerKind::Countermeasure => {}
        }
    }
    for i in s["identified"].as_array().into_iter().flatten() {
        rows.push((
            i["step"].as_u64().unwrap_or(0),
            "identified".into(),
            format!("node {} left the consensus law", i["node"]),
        ));
    }
    for r in s["rejoined"].as_array().into_iter().flatten() {
        rows.push((
            r["step"].as_u64().unwrap_or(0),
            "rejoined".into(),
            format!("node {} follows the consensus law again", r["node"]),
        ));
    }
    if let Some(k) = s["detection_step"].as_u64() {
        rows.push((k, "alarm".into(), "consensus loss detected".into()));
    }
    for c in s["countermeasures"].as_array().into_iter().flatten() {
        let added = &c["added"];
        let what = if added.as_array().is_some_and(|v| !v.is_empty()) {
            format!("grounded {added} more")
        } else {
            "K redesigned".to_string()
        };
        rows.push((
            c["step"].as_u64().unwrap_or(0),
            format!("countermeasure ({})", c["policy"].as_str().unwrap_or("?")),
            format!(
                "{what}; set {}; λ̄1 = {}, δ̄ = {}; {}; predicted ρ̄ = {}",
                c["nodes"],
                c["interval"][0].as_f64().map_or("?".into(), f6),
                c["delta"].as_f64().map_or("∞".into(), f6),
                if c["k_old"] == c["k_new"] {
                    format!("K = {} kept", fv(&c["k_new"]))
                } else {
                    format!("K {} → {}", fv(&c["k_old"]), fv(&c["k_new"]))
                },
                c["predicted_radius"].as_f64().map_or("?".into(), f6)
            ),
        ));
    }
    rows.sort_by_key(|r| r.0);
    if rows.is_empty() {
        let _ = writeln!(t, "| – | none | |");
    }
    for (k, e, d) in rows {
        let _ = writeln!(t, "| {k} | {e} | {d} |");
    }

    if let Some(rates) = s["rates"].as_array().filter(|r| !r.is_empty()) {
        let _ = writeln!(t, "\n## Rates of D(k)\n");
        let _ = writeln!(
            t,
            "Measured: exp of the least-squares slope of ln D over {} steps starting {} after the event.\n",
            crate::defence::RATE_FIT_STEPS,
            crate::defence::RATE_FIT_SKIP
        );
        let _ = writeln!(
            t,
            "| after | step | predicted ρ | measured |\n|---|---|---|---|"
        );
        for r in rates {
            let _ = writeln!(
                t,
                "| {} | {} | {} | {} |",
                r["after"].as_str().unwrap_or("?"),
                r["step"],
                opt_f(&r["predicted"]).map_or("–".into(), f6),
                opt_f(&r["measured"]).map_or("– (window cut short)".into(), f6)
            );
        }
    }

    if let Some(p) = &run.scenario.paper {
        let _ = writeln!(t, "\n## Against the paper (section {})\n", p.section);
        let _ = writeln!(
            t,
            "The paper's random graph is not published: graph-dependent numbers come from \
             this scenario's own graph.\n"
        );
        let cm = last_countermeasure(s);
        let ours: [(&str, Option<f64>, Option<f64>); 5] = [
            ("δ", p.delta, Some(a.laplacian.delta)),
            (
                "δ̄ (attacked nodes grounded)",
                p.delta_bar,
                a.grounded.as_ref().map(|g| g.delta),
            ),
            (
                "M(A)",
                p.unstable_product,
                a.dynamics.as_ref().map(|d| d.unstable_product),
            ),
            (
                "λ̄1 after the countermeasure",
                p.lambda_bar1_after,
                cm.and_then(|c| c["interval"][0].as_f64()),
            ),
            (
                "δ̄ after the countermeasure",
                p.delta_bar_after,
                cm.and_then(|c| c["delta"].as_f64()),
            ),
        ];
        let mut rows: Vec<String> = ours
            .iter()
            .filter_map(|(q, paper, mine)| {
                paper.map(|paper| format!("| {q} | {paper} | {} |", mine.map_or("–".into(), f6)))
            })
            .collect();
        if let Some(check) = p.settling_check {
            let c = p.settling_component.unwrap_or(run.dim).clamp(1, run.dim) - 1;
            let measured = run.settling_time(c, settling_from(run), SETTLING_BAND);
            rows.push(format!(
                "| 2 % settling of x{} (steps; the paper shows it in a figure, this is an \
                 independent check's) | ≈ {check} | {} measured; slowest mode {} |",
                c + 1,
                measured.map_or("not settled".into(), |v| v.to_string()),
                slowest_mode_settling(s).map_or("–".into(), |v| v.to_string())
            ));
        }
        if !rows.is_empty() {
            let _ = writeln!(t, "| quantity | paper | this run |\n|---|---|---|");
            for r in rows {
                let _ = writeln!(t, "{r}");
            }
        }
        if let Some(note) = &p.note {
            let _ = writeln!(t, "\n{note}");
        }
    }

    let from = settling_from(run);
    let _ = writeln!(
        t,
        "\n## Settling\n\nSteps from step {from} until the followers' largest deviation (from \
         the leader in a grounded run, from the agents' mean otherwise) stays within {} % \
         of its peak.\n",
        SETTLING_BAND * 100.0
    );
    let _ = writeln!(t, "| component | settling time |\n|---|---|");
    for c in 0..run.dim {
        let v = run.settling_time(c, from, SETTLING_BAND);
        let _ = writeln!(
            t,
            "| x{} | {} |",
            c + 1,
            v.map_or("not settled by the end".into(), |v| format!("{v} steps"))
        );
    }
    if let Some(v) = slowest_mode_settling(s) {
        let _ = writeln!(
            t,
            "| the slowest mode, ⌈ln {} / ln ρ⌉ | {v} steps |",
            SETTLING_BAND
        );
    }
    let _ = writeln!(t, "\n## Figures\n");
    for (f, what) in [
        ("states", "states (deviation from the agents' mean)"),
        ("disagreement", "disagreement D(k), events marked"),
        (
            "network",
            "the network, attacked and defensively grounded nodes coloured",
        ),
    ] {
        let _ = writeln!(t, "- {what}: [{f}.svg]({f}.svg)\n\n  ![{f}]({f}.png)");
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::commands;
    use crate::plan::Plan;
    use crate::scenario::parse;
    use std::path::Path;

    /// The reference run of a shipped scenario in a scratch directory (removed on
    /// drop), read back.
    struct Run(PathBuf);
    impl Run {
        fn of(file: &str, text: &str) -> (Run, RunData, Analysis) {
            let dir = std::env::temp_dir().join(format!("gs-report-{}-{file}", std::process::id()));
            let ls = parse(Path::new(file), text.to_string()).unwrap();
            let plan = Plan::build(&ls).unwrap();
            commands::simulate(&ls, &plan, &dir).unwrap();
            let run = RunData::load(&dir).unwrap();
            let a = analyse(&run).unwrap();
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
            include_str!("../../scenarios/section-6-3-one-more.toml"),
        );
        let (_g2, two, a2) = Run::of(
            "two.toml",
            include_str!("../../scenarios/section-6-3-two-more.toml"),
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
    }

    #[test]
    fn a_diverging_run_has_no_settling_time() {
        let (_g, run, a) = Run::of(
            "loss.toml",
            include_str!("../../scenarios/section-6-2.toml"),
        );
        let m = metrics(&run, &a);
        assert_eq!(get(&m, "settling_x1"), &Value::Null);
        assert_eq!(get(&m, "settling_slowest_mode"), &Value::Null);
        assert!(get(&m, "rate_grounded_measured").as_f64().unwrap() > 1.0);
    }
}

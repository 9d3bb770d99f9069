//! `report.md` and `analysis.json` of a run directory: the network's numbers (from
//! `topology`, for the graph and gain the run used, grounded at the attacked
//! nodes), the events, the predicted against the measured rates, the paper's
//! numbers beside this run's when the scenario has a `[paper]` table, and the
//! figures.

use crate::error::PlotError;
use crate::rundata::{MarkerKind, RunData};
use nalgebra::DMatrix;
use rundir::files;
use rundir::rates::{MODE_FIT_SKIP, RATE_FIT_SKIP, RATE_FIT_STEPS};
use rundir::summary::{Event, Rate, Summary};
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
    let k = dynamics
        .gain(&run.summary.k)
        .map_err(|e| PlotError::input(&run.dir.join(files::SUMMARY), e.to_string()))?;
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

/// Numbers to 6 decimals, "[a, b]".
fn fv(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|&x| f6(x)).collect();
    format!("[{}]", items.join(", "))
}

/// A number as its file writes it plainly (JSON: NaN and ∞ are null).
fn plain(v: f64) -> Value {
    Value::from(v)
}

/// A number as its file writes it with ∞ as "inf" (δ̄).
fn with_inf(v: f64) -> Value {
    if v.is_infinite() {
        Value::from(if v > 0.0 { "inf" } else { "-inf" })
    } else {
        Value::from(v)
    }
}

/// A number for the report, "?" when it is not one (NaN, written null).
fn f6_or(v: f64, missing: &str) -> String {
    if v.is_nan() { missing.into() } else { f6(v) }
}

/// The word a file writes for a unit enum value ("completed", "swarm").
fn word(v: &impl serde::Serialize) -> String {
    match serde_json::to_value(v) {
        Ok(Value::String(w)) => w,
        _ => "?".into(),
    }
}

/// A list of ids as JSON writes it: "[7,3]".
fn ids(v: &[usize]) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

/// The parts of an applied countermeasure the report and the metrics show.
struct Applied<'a> {
    step: u64,
    nodes: &'a [usize],
    lambda_bar1: f64,
    delta: f64,
}

fn applied(summary: &Summary) -> Option<Applied<'_>> {
    match summary.last_countermeasure()? {
        Event::Countermeasure {
            step,
            nodes,
            interval,
            delta,
            ..
        } => Some(Applied {
            step: *step,
            nodes,
            lambda_bar1: interval[0],
            delta: *delta,
        }),
        _ => None,
    }
}

fn f6(v: f64) -> String {
    if v.is_infinite() {
        "∞".into()
    } else {
        format!("{v:.6}")
    }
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

/// The first step from `from` on after which D(k) stays below `eps` to the
/// end of the run (none when its last value is not below, or there is none;
/// a NaN is not below).
pub fn stays_below(d: &[f64], eps: f64, from: usize) -> Option<usize> {
    match d.iter().rposition(|&v| v >= eps || v.is_nan()) {
        Some(last_above) if last_above + 1 >= d.len() => None,
        Some(last_above) => Some((last_above + 1).max(from)),
        None => (!d.is_empty()).then_some(from),
    }
}

/// With `metrics --threshold ε`: the step from which D(k) stays below ε, and
/// the steps after the last countermeasure until D stays below ε·D(k_c).
pub fn threshold_metrics(run: &RunData, eps: f64) -> Vec<(String, Value)> {
    let d = &run.disagreement;
    let absolute = stays_below(d, eps, 0);
    let relative = applied(&run.summary).and_then(|c| {
        let at = c.step as usize;
        stays_below(d.get(at..)?, eps * d.get(at).copied()?, 0)
    });
    vec![
        ("threshold".into(), eps.into()),
        ("below_threshold_step".into(), absolute.into()),
        ("below_relative_threshold_steps".into(), relative.into()),
    ]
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
    put("steps", s.steps_completed.into());
    put("outcome", word(&s.outcome).into());
    put("final_disagreement", plain(s.final_disagreement));
    put("converged", s.converged.into());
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
    let identified: Vec<usize> = s.identified.iter().map(|i| i.node).collect();
    put("identified", identified.into());
    put(
        "identified_step",
        s.identified.first().map(|i| i.step).into(),
    );
    put("detection_step", s.detection_step.into());
    let cm = applied(s);
    put("countermeasure_step", cm.as_ref().map(|c| c.step).into());
    put("added", run.defended.clone().into());
    put(
        "countermeasure_nodes",
        cm.as_ref().map_or(Value::Null, |c| c.nodes.to_vec().into()),
    );
    put(
        "lambda_bar1_after",
        cm.as_ref().map_or(Value::Null, |c| plain(c.lambda_bar1)),
    );
    put(
        "delta_bar_after",
        cm.as_ref().map_or(Value::Null, |c| with_inf(c.delta)),
    );
    // The first rate of each kind unsuffixed, later ones _2, _3, …
    let mut seen: Vec<&str> = Vec::new();
    for r in &s.rates {
        let after = r.after.name();
        seen.push(after);
        let nth = seen.iter().filter(|&&a| a == after).count();
        let key = if nth == 1 {
            after.to_string()
        } else {
            format!("{after}_{nth}")
        };
        put(&format!("rate_{key}_step"), r.step.into());
        put(&format!("rate_{key}_predicted"), plain(r.predicted));
        put(&format!("rate_{key}_measured"), r.measured.into());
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
    put("d_countermeasure", d_at(cm.as_ref().map(|c| c.step)));
    // The regime after the last event, whatever it was.
    let last: Option<&Rate> = s.rates.last();
    put("rate_last_step", last.map(|r| r.step).into());
    put(
        "rate_last_predicted",
        last.map_or(Value::Null, |r| plain(r.predicted)),
    );
    put("rate_last_measured", last.and_then(|r| r.measured).into());
    put("recovered", s.recovered.into());
    put(
        "verdict",
        s.verdict.as_ref().map_or(Value::Null, |v| v.name().into()),
    );
    put(
        "held_disagreement",
        match &s.verdict {
            Some(rundir::summary::Verdict::Held { disagreement, .. }) => plain(*disagreement),
            _ => Value::Null,
        },
    );
    // Under noise: the floor the verdict compared the last window with.
    let floor = s.verdict.as_ref().and_then(|v| match v {
        rundir::summary::Verdict::Consensus { floor, .. }
        | rundir::summary::Verdict::Held { floor, .. } => *floor,
        rundir::summary::Verdict::OffFloor { floor, .. } => Some(*floor),
        _ => None,
    });
    put(
        "noise_floor_predicted",
        floor.map_or(Value::Null, |f| plain(f.predicted)),
    );
    put(
        "noise_floor_measured",
        floor.map_or(Value::Null, |f| plain(f.measured)),
    );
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
pub fn slowest_mode_settling(summary: &Summary) -> Option<u64> {
    let rho = summary.rates.last()?.predicted;
    (rho > 0.0 && rho < 1.0).then(|| (SETTLING_BAND.ln() / rho.ln()).ceil() as u64)
}

/// Writes `report.md` and `analysis.json` into the run directory; returns the
/// report's path.
pub fn write(run: &RunData) -> Result<PathBuf, PlotError> {
    let a = analyse(run)?;
    let apath = run.dir.join(rundir::files::ANALYSIS);
    let json =
        serde_json::to_string_pretty(&a).map_err(|e| PlotError::input(&apath, e.to_string()))?;
    std::fs::write(&apath, json + "\n").map_err(|e| PlotError::input(&apath, e.to_string()))?;
    let path = run.dir.join(rundir::files::REPORT);
    std::fs::write(&path, render(run, &a)).map_err(|e| PlotError::input(&path, e.to_string()))?;
    Ok(path)
}

/// A list of numbers as written in a scenario.
fn list(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter()
            .map(|x| format!("{x}"))
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// The report's "Reproducing this run" section: A, B, K and where K came from,
/// the graph and initial states with their seeds, the orders the agents
/// received, the commands, and the scenario as run — enough for the report
/// alone to make the run again.
fn reproduce(t: &mut String, run: &RunData) {
    use std::fmt::Write as _;
    let sc = &run.scenario;
    let _ = writeln!(t, "\n## Reproducing this run\n");
    let _ = writeln!(t, "| input | value |\n|---|---|");
    let a: Vec<String> = sc.dynamics.a.iter().map(|r| list(r)).collect();
    let _ = writeln!(t, "| A | [{}] |", a.join(", "));
    let _ = writeln!(t, "| B | {} |", list(&sc.dynamics.b));
    let robust = sc
        .defence
        .as_ref()
        .is_some_and(|d| d.policy == rundir::scenario::Policy::Robust);
    let zeta = sc
        .dynamics
        .zeta
        .map_or_else(String::new, |z| format!(", ζ = {z}"));
    let source = match (&sc.dynamics.k, robust) {
        (Some(_), _) => "given in the scenario".to_string(),
        (None, true) => format!(
            "designed by topology: robust to any single grounding ([min_v λ̄1({{v}}), λN]{zeta})"
        ),
        (None, false) => format!("designed by topology: leaderless ([λ2, λN], eqs. 5, 6{zeta})"),
    };
    let _ = writeln!(t, "| K | {} ({source}) |", list(&run.summary.k));
    let graph = match (&sc.graph.file, sc.graph.n, sc.graph.d) {
        (Some(f), _, _) => format!("from the file {f} (copied here as graph.json)"),
        (None, Some(n), Some(d)) => format!(
            "random {d}-regular, N = {n}, seed {} (topology generate --n {n} --d {d} --seed {})",
            sc.graph.seed.unwrap_or(1),
            sc.graph.seed.unwrap_or(1)
        ),
        _ => "see graph.json".to_string(),
    };
    let _ = writeln!(t, "| graph | {graph} |");
    let init = &sc.initial;
    let initial = match (&init.states, init.scale) {
        (Some(_), _) => "given in the scenario, one row per agent".to_string(),
        (None, Some(scale)) => format!(
            "uniform in centre ± {scale} per component, centre {}, seed {}",
            init.centre.as_deref().map_or_else(|| "0".to_string(), list),
            init.seed.unwrap_or(1)
        ),
        (None, None) => "see scenario.toml".to_string(),
    };
    let _ = writeln!(t, "| x(0) | {initial} |");
    let _ = writeln!(
        t,
        "| defence | {} |",
        sc.defence
            .as_ref()
            .map_or("none".to_string(), |d| d.policy.name().to_string())
    );
    let orders = &run.summary.applied_attacks;
    if orders.is_empty() {
        let _ = writeln!(t, "| attack orders received | none |");
    }
    for o in orders {
        let from = match o.source {
            rundir::summary::OrderSource::Scenario { index } => {
                format!("the scenario's attack {index}")
            }
            rundir::summary::OrderSource::Attacker => format!(
                "an attacker process{}{}",
                o.pid.map_or_else(String::new, |p| format!(" (pid {p})")),
                o.host
                    .as_ref()
                    .map_or_else(String::new, |h| format!(" on host {h:?}"))
            ),
        };
        let when = match (o.applied, &o.refused) {
            (Some(k), _) if k == o.attack.at => format!("applied from step {k}"),
            (Some(k), _) => format!("asked for step {}, applied from step {k}", o.attack.at),
            (None, Some(why)) => format!("refused: {why}"),
            (None, None) => "not applied".to_string(),
        };
        let _ = writeln!(
            t,
            "| attack order #{} | {} on nodes {:?}, from {from}, {when} |",
            o.sequence,
            o.attack.mode.name(),
            o.attack.nodes
        );
    }
    let extra = if orders
        .iter()
        .any(|o| o.source == rundir::summary::OrderSource::Attacker)
    {
        " Orders from other attacker processes are not in the scenario: add each as an \
         `[[attack]]` with `at` = the step it was applied from to make them part of the run."
    } else {
        ""
    };
    let _ = writeln!(
        t,
        "\nThe same run: `coordinator run scenario.toml` (real processes) or \
         `coordinator simulate scenario.toml` (the in-process reference, equal to it bit for bit), \
         with the scenario as run, beside this report and below.{extra}\n"
    );
    let text = std::fs::read_to_string(run.dir.join(rundir::files::SCENARIO)).unwrap_or_default();
    let _ = writeln!(t, "```toml\n{}\n```", text.trim_end());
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
        word(&s.mode),
        run.n,
        a.graph.regular_degree.map_or_else(
            || format!("{} edges", a.graph.edges),
            |d| format!("{d}-regular")
        ),
        run.dim,
        s.steps_completed,
        s.steps_requested,
        word(&s.outcome),
        s.final_disagreement,
        verdict_text(s)
    );

    network_section(&mut t, a);
    events_section(&mut t, run);
    rates_section(&mut t, s);
    paper_section(&mut t, run, a);
    settling_section(&mut t, run);
    reproduce(&mut t, run);
    figures_section(&mut t);
    t
}

/// The network's spectra, the dynamics' instability and the gain, as a table.
fn network_section(t: &mut String, a: &Analysis) {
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
}

/// Every event in step order: attacks, disturbances, identifications, the alarm,
/// each countermeasure with its numbers.
fn events_section(t: &mut String, run: &RunData) {
    let _ = writeln!(t, "\n## Events\n");
    let _ = writeln!(t, "| step | event | details |\n|---|---|---|");
    let rows = event_rows(run);
    if rows.is_empty() {
        let _ = writeln!(t, "| – | none | |");
    }
    for (k, e, d) in rows {
        let _ = writeln!(t, "| {k} | {e} | {d} |");
    }
}

/// The events table's rows (step, event, details), in step order.
fn event_rows(run: &RunData) -> Vec<(u64, String, String)> {
    let s = &run.summary;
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
    for i in &s.identified {
        rows.push((
            i.step,
            "identified".into(),
            format!("node {} left the consensus law", i.node),
        ));
    }
    for r in &s.rejoined {
        rows.push((
            r.step,
            "rejoined".into(),
            format!("node {} follows the consensus law again", r.node),
        ));
    }
    if let Some(k) = s.detection_step {
        rows.push((k, "alarm".into(), "consensus loss detected".into()));
    }
    for c in &s.countermeasures {
        match c {
            Event::Countermeasure {
                step,
                policy,
                nodes,
                added,
                interval,
                delta,
                k_old,
                k_new,
                predicted_radius,
                ..
            } => {
                let what = if added.is_empty() {
                    "K redesigned".to_string()
                } else {
                    format!("grounded {} more", ids(added))
                };
                rows.push((
                    *step,
                    format!("countermeasure ({})", policy.name()),
                    format!(
                        "{what}; set {}; λ̄1 = {}, δ̄ = {}; {}; predicted ρ̄ = {}",
                        ids(nodes),
                        f6_or(interval[0], "?"),
                        f6_or(*delta, "∞"),
                        if k_old == k_new {
                            format!("K = {} kept", fv(k_new))
                        } else {
                            format!("K {} → {}", fv(k_old), fv(k_new))
                        },
                        f6_or(*predicted_radius, "?")
                    ),
                ));
            }
            Event::CountermeasureRefused {
                step,
                policy,
                reason,
            } => rows.push((
                *step,
                format!("countermeasure ({})", policy.name()),
                format!("refused: {reason}"),
            )),
            Event::CountermeasureUndone {
                step,
                released,
                k_restored,
            } => rows.push((
                *step,
                "countermeasure undone".into(),
                format!(
                    "every identified agent follows the law again: released {released:?}{}",
                    k_restored
                        .as_ref()
                        .map_or_else(String::new, |k| format!(", K = {} restored", fv(k)))
                ),
            )),
            _ => {}
        }
    }
    rows.sort_by_key(|r| r.0);
    rows
}

/// The measured rates of the disagreement after each event, beside the predicted.
fn rates_section(t: &mut String, s: &Summary) {
    if !s.rates.is_empty() {
        let _ = writeln!(t, "\n## Rates of the disagreement\n");
        let _ = writeln!(
            t,
            "Measured: identified from the run over a window of up to {RATE_FIT_STEPS} steps from \
             {MODE_FIT_SKIP} after the event — the followers' deviation decoupled by the \
             Laplacian's eigenvectors, each graph mode's one-step map fitted by least squares, \
             the largest spectral radius among them; where the deviation follows no linear map, \
             the exp of the least-squares slope of the log of its norm from {RATE_FIT_SKIP} steps \
             after the event.\n"
        );
        let _ = writeln!(
            t,
            "| after | step | predicted ρ | measured | from | window | note |\n|---|---|---|---|---|---|---|"
        );
        for r in &s.rates {
            let predicted = match r.excited {
                Some(e) => format!(
                    "{} ({} over the modes carried)",
                    f6_or(r.predicted, "–"),
                    f6(e)
                ),
                None => f6_or(r.predicted, "–"),
            };
            let _ = writeln!(
                t,
                "| {} | {} | {predicted} | {} | {} | {} | {} |",
                r.after.name(),
                r.step,
                r.measured.map_or("–".into(), f6),
                r.series.as_deref().unwrap_or("–"),
                r.window.map_or("–".into(), |[a, b]| format!("{a}–{b}")),
                r.note.as_deref().unwrap_or("").replace('|', "/")
            );
        }
    }
}

/// The paper's numbers beside this run's, when the scenario cites a section.
fn paper_section(t: &mut String, run: &RunData, a: &Analysis) {
    let s = &run.summary;
    if let Some(p) = &run.scenario.paper {
        let _ = writeln!(t, "\n## Against the paper (section {})\n", p.section);
        let _ = writeln!(
            t,
            "The paper's random graph is not published: graph-dependent numbers come from \
             this scenario's own graph.\n"
        );
        let cm = applied(s);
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
                cm.as_ref().map(|c| c.lambda_bar1).filter(|v| !v.is_nan()),
            ),
            (
                "δ̄ after the countermeasure",
                p.delta_bar_after,
                cm.as_ref().map(|c| c.delta).filter(|v| v.is_finite()),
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
}

/// The settling time of each component, and of the slowest mode.
fn settling_section(t: &mut String, run: &RunData) {
    let s = &run.summary;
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
}

/// Links to the figures.
fn figures_section(t: &mut String) {
    let _ = writeln!(t, "\n## Figures\n");
    let [states, disagreement, network] = rundir::files::FIGURES;
    for (f, what) in [
        (
            states,
            "states (deviation from the leader an attack made, or else from the agents' mean)",
        ),
        (disagreement, "disagreement D(k), events marked"),
        (
            network,
            "the network, attacked and defensively grounded nodes coloured",
        ),
    ] {
        let _ = writeln!(t, "- {what}: [{f}.svg]({f}.svg)\n\n  ![{f}]({f}.png)");
    }
}

/// How the run ended as to consensus: the summary's verdict, or for a run
/// directory from before verdicts, whether D fell below its relative floor.
pub fn verdict_text(s: &Summary) -> String {
    match &s.verdict {
        Some(v) => v.text(),
        None if s.converged => "consensus".into(),
        None => "no consensus".into(),
    }
}

/// The summary as `coordinator run` and `simulate` print it: one line, then one
/// line per attack, identification, alarm, countermeasure and measured rate.
pub fn summary_text(s: &Summary) -> String {
    let mut t = format!(
        "{} {}: {} agents, {}/{} steps, D = {:.3e} ({}), {:.0} steps/s, {:.2} s\n",
        s.name,
        word(&s.outcome),
        s.n_agents,
        s.steps_completed,
        s.steps_requested,
        s.final_disagreement,
        verdict_text(s),
        s.steps_per_s,
        s.wall_time_s,
    );
    for a in &s.attacks {
        t += &format!(
            "  attack      {} on nodes {:?} from step {}\n",
            a.mode.name(),
            a.nodes,
            a.at
        );
    }
    for i in &s.identified {
        t += &format!(
            "  identified  node {} (its state left the law at step {})\n",
            i.node, i.step
        );
    }
    for i in &s.rejoined {
        t += &format!(
            "  rejoined    node {} (follows the law again from step {})\n",
            i.node, i.step
        );
    }
    if let Some(d) = s.detection_step {
        t += &format!("  alarm       consensus loss detected at step {d}\n");
    }
    for c in &s.countermeasures {
        match c {
            Event::Countermeasure {
                step,
                policy,
                added,
                strategy,
                delta,
                k_old,
                k_new,
                zeta,
                margins,
                ..
            } => {
                t += &format!(
                    "  defence     {} at step {step}: {}δ̄ = {}, K {}{}\n",
                    policy.name(),
                    match (added.is_empty(), strategy) {
                        (true, _) => String::new(),
                        (false, None) => format!("grounded {added:?}, "),
                        (false, Some(by)) => format!("grounded {added:?} ({by}), "),
                    },
                    topology::consensus::fmt_delta(*delta),
                    match zeta {
                        _ if k_old == k_new => "kept".to_string(),
                        Some(z) => format!("redesigned to {k_new:?} at ζ = {z}"),
                        None => format!("redesigned to {k_new:?}"),
                    },
                    margins.map_or_else(String::new, |[dm, rm]| format!(
                        " (margins: δ̄ − M(A) = {dm:.4}, 1 − ρ̄ = {rm:.4})"
                    ))
                );
            }
            Event::CountermeasureRefused { step, reason, .. } => {
                t += &format!("  defence     refused at step {step}: {reason}\n");
            }
            Event::CountermeasureUndone {
                step,
                released,
                k_restored,
            } => {
                t += &format!(
                    "  defence     undone at step {step}: released {released:?}{}\n",
                    if k_restored.is_some() {
                        ", the plan's K restored"
                    } else {
                        ""
                    }
                );
            }
            _ => {}
        }
    }
    for r in &s.rates {
        if let Some(m) = r.measured {
            let carried = r.excited.map_or(String::new(), |e| {
                format!(", {e:.5} over the modes the run carried")
            });
            t += &format!(
                "  rate        after {} at step {}: {m:.5} per step (predicted {:.5}{carried})\n",
                r.after.name(),
                r.step,
                r.predicted
            );
        } else {
            t += &format!(
                "  rate        after {} at step {}: predicted {:.5}, not measured: {}\n",
                r.after.name(),
                r.step,
                r.predicted,
                r.note.as_deref().unwrap_or("no window")
            );
        }
    }
    match s.recovered {
        Some(rec) => t += &format!("  recovered   {}\n", if rec { "yes" } else { "no" }),
        None if !s.countermeasure_steps.is_empty() => {
            t += "  recovered   not yet known (the run ended before the verdict)\n";
        }
        None => {}
    }
    t += &format!("run directory: {}\n", s.run_dir);
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use rundir::files::RunWriter;
    use rundir::summary::{GainSource, PlanFacts};

    /// A small run written through `rundir`'s writer, as the runtime writes
    /// one: N = 4 on a cycle, x⁺ = x + 0.3 Σ (x_j − x_i), node 2 identified at
    /// step 3 (an event to render), 40 steps.
    fn tiny_run(dir: &std::path::Path) -> RunData {
        let k = 0.3;
        let scenario = "name = \"tiny\"\nsteps = 40\n[graph]\nn = 4\nd = 2\n\
                        [dynamics]\na = [[1.0]]\nb = [1.0]\nk = [0.3]\n[initial]\nstates = [[1.0], [-2.0], [0.5], [3.0]]\n";
        let graph = topology::generate::cycle(4).expect("cycle");
        let facts = PlanFacts {
            name: "tiny".into(),
            n_agents: 4,
            dim: 1,
            steps: 40,
            k: vec![k],
            gain_source: GainSource::Given,
            policy: Default::default(),
            trigger: Default::default(),
            defence_zeta: None,
            defence_strategy: None,
            detector: None,
        };
        let mut w = RunWriter::create(dir, scenario, &graph.to_json(), &facts).expect("create");
        let mut x: Vec<[f64; law::MAX_DIM]> = [1.0, -2.0, 0.5, 3.0]
            .iter()
            .map(|&v| {
                let mut s = [0.0; law::MAX_DIM];
                s[0] = v;
                s
            })
            .collect();
        let zero = vec![[0.0; law::MAX_DIM]; 4];
        let mut d = 0.0;
        for step in 0..=40u64 {
            d = law::disagreement(&x, &zero, 1).0;
            w.step(step, &x, d).expect("step");
            let next: Vec<_> = (0..4)
                .map(|i| {
                    let mut s = x[i];
                    s[0] += k * graph
                        .neighbors(i)
                        .iter()
                        .map(|&j| x[j][0] - x[i][0])
                        .sum::<f64>();
                    s
                })
                .collect();
            x = next;
        }
        w.event(&Event::Identified {
            step: 3,
            nodes: vec![2],
            residuals: vec![0.25],
        })
        .expect("event");
        let summary: Summary = serde_json::from_value(serde_json::json!({
            "format": rundir::summary::FORMAT_VERSION, "name": "tiny", "mode": "reference",
            "n_agents": 4, "dim": 1, "steps_requested": 40, "steps_completed": 40,
            "final_disagreement": d, "converged": true, "wall_time_s": 0.0, "steps_per_s": 0.0,
            "k": [k], "attacks": [], "applied_attacks": [], "detection_step": null,
            "identified": [{"node": 2, "step": 3}], "rejoined": [], "policy": "none",
            "countermeasure_steps": [], "countermeasures": [], "rates": [],
            "verdict": {"verdict": "consensus", "radius": 0.4}, "outcome": "completed",
            "run_dir": dir.display().to_string(),
        }))
        .expect("summary");
        w.summary(&summary).expect("summary");
        RunData::load(dir).expect("load")
    }

    #[test]
    fn stays_below_is_the_step_after_the_last_value_at_or_above() {
        let d = [5.0, 0.5, 2.0, 0.4, 0.3, 0.2];
        assert_eq!(stays_below(&d, 1.0, 0), Some(3));
        assert_eq!(stays_below(&d, 1.0, 4), Some(4));
        assert_eq!(stays_below(&d, 10.0, 0), Some(0));
        assert_eq!(stays_below(&d, 0.2, 0), None, "the last value is not below");
        assert_eq!(stays_below(&[0.1, f64::NAN], 1.0, 0), None);
        assert_eq!(stays_below(&[], 1.0, 0), None);
    }

    #[test]
    fn the_report_of_a_small_run_says_what_it_ran_and_what_happened() {
        let dir = std::env::temp_dir().join(format!("gs-report-{}", std::process::id()));
        let run = tiny_run(&dir);
        let a = analyse(&run).expect("analysis");
        let report = render(&run, &a);
        let _ = std::fs::remove_dir_all(&dir);
        // C4: λ2 = 2, λN = 4, so r = 1/2 and δ = 3; K = 0.3 gives the
        // disagreement radius max |1 − 0.3 λ| over {2, 4} = 0.4.
        assert!(
            (a.laplacian.lambda2 - 2.0).abs() < 1e-12,
            "{:?}",
            a.laplacian
        );
        assert!((a.laplacian.lambda_max - 4.0).abs() < 1e-12);
        for says in [
            "# tiny\n",
            "N = 4 agents (2-regular), state dimension 1, 40 of 40 steps, outcome **completed**",
            "consensus (ρ = 0.40000)",
            "| λ2, λN | 2.000000, 4.000000 |",
            "| δ = (1 + r)/(1 − r) | 3.000000 |",
            "| consensusable (M(A) < δ) | yes |",
            "| ρ on the disagreement subspace | 0.400000 |",
            "| 3 | identified | node 2 left the consensus law |",
            "| K | [0.3] (given in the scenario) |",
            "| attack orders received | none |",
            "## Figures",
        ] {
            assert!(report.contains(says), "no {says:?} in:\n{report}");
        }
    }
}

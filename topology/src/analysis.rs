//! The `analyze` report: everything the paper computes about one network, in one
//! serialisable value, plus its human-readable rendering. The CLI prints this; the
//! coordinator will build its plan from the same functions.

use crate::consensus::{self, Dynamics, fmt_delta};
use crate::countermeasure::{self, Countermeasure};
use crate::error::{Error, Result};
use crate::graph::{Graph, GroundSet};
use crate::spectrum::{self, DENSE_MAX_N, Method, Spectrum};
use crate::synthesis::{self, Design, LoopRadius};
use nalgebra::DMatrix;
use serde::{Serialize, Serializer};

/// Serialises f64 with ∞ as the string "inf" (JSON has no infinity).
pub fn ser_f64_inf<S: Serializer>(v: &f64, s: S) -> std::result::Result<S::Ok, S::Error> {
    if v.is_infinite() {
        s.serialize_str(if *v > 0.0 { "inf" } else { "-inf" })
    } else {
        s.serialize_f64(*v)
    }
}

/// Serialises a vector of f64 with ∞ as "inf".
pub fn ser_vec_inf<S: Serializer>(v: &[f64], s: S) -> std::result::Result<S::Ok, S::Error> {
    use serde::ser::SerializeSeq;
    let mut seq = s.serialize_seq(Some(v.len()))?;
    for x in v {
        if x.is_infinite() {
            seq.serialize_element("inf")?;
        } else {
            seq.serialize_element(x)?;
        }
    }
    seq.end()
}

/// What `analyze` is asked.
#[derive(Debug, Clone)]
pub struct AnalyzeOptions {
    /// Grounded set, if any.
    pub ground: Option<GroundSet>,
    /// Agent dynamics, if any.
    pub dynamics: Option<Dynamics>,
    /// A given gain; designed (leaderless) when absent and dynamics are given.
    pub k: Option<DMatrix<f64>>,
    /// Replaces M(A) as the bound the countermeasure must beat.
    pub target: Option<f64>,
    /// ζ for designed gains.
    pub zeta: Option<f64>,
    /// Spectrum method.
    pub method: Method,
    /// List every eigenvalue even above [`DENSE_MAX_N`] nodes.
    pub all_eigenvalues: bool,
    /// Bound on the nodes the countermeasure may add.
    pub max_added: usize,
}

impl Default for AnalyzeOptions {
    fn default() -> Self {
        AnalyzeOptions {
            ground: None,
            dynamics: None,
            k: None,
            target: None,
            zeta: None,
            method: Method::Auto,
            all_eigenvalues: false,
            max_added: countermeasure::DEFAULT_MAX_ADDED,
        }
    }
}

/// Graph facts.
#[derive(Debug, Clone, Serialize)]
pub struct GraphFacts {
    /// Nodes.
    pub n: usize,
    /// Edges.
    pub edges: usize,
    /// d when the graph is d-regular.
    pub regular_degree: Option<usize>,
}

/// The Laplacian section.
#[derive(Debug, Clone, Serialize)]
pub struct LaplacianReport {
    /// λ2.
    pub lambda2: f64,
    /// λN.
    pub lambda_max: f64,
    /// r = λ2/λN.
    pub eigenratio: f64,
    /// δ(r) ("inf" when r = 1).
    #[serde(serialize_with = "ser_f64_inf")]
    pub delta: f64,
    /// How λ2, λN were computed.
    pub method: Method,
    /// Every eigenvalue, ascending (N ≤ 500 or `--all-eigenvalues`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eigenvalues: Option<Vec<f64>>,
}

/// The grounded section.
#[derive(Debug, Clone, Serialize)]
pub struct GroundedReport {
    /// Grounded nodes.
    pub nodes: Vec<usize>,
    /// λ̄1.
    pub lambda_min: f64,
    /// λ̄max.
    pub lambda_max: f64,
    /// r̄ = λ̄1/λ̄max.
    pub eigenratio: f64,
    /// δ̄ ("inf" when r̄ = 1).
    #[serde(serialize_with = "ser_f64_inf")]
    pub delta: f64,
    /// How λ̄1, λ̄max were computed.
    pub method: Method,
    /// Every eigenvalue of L̄(S), ascending.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eigenvalues: Option<Vec<f64>>,
}

/// The dynamics section.
#[derive(Debug, Clone, Serialize)]
pub struct DynamicsReport {
    /// M(A).
    pub unstable_product: f64,
    /// M(A) < δ.
    pub consensusable: bool,
    /// M(A) < δ̄ (with a grounded set).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grounded_consensusable: Option<bool>,
}

/// The gain section.
#[derive(Debug, Clone, Serialize)]
pub struct GainReport {
    /// K.
    pub k: Vec<f64>,
    /// "given" or "designed".
    pub source: &'static str,
    /// max_{i≥2} ρ(A − λ_i BK): the disagreement dynamics.
    pub spectral_radius: f64,
    /// What the radius was taken over.
    pub basis: synthesis::RadiusBasis,
    /// max_i ρ(A − λ̄_i BK) with a grounded set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grounded_spectral_radius: Option<f64>,
    /// The design behind a designed gain.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub design: Option<Design>,
}

/// The whole report.
#[derive(Debug, Clone, Serialize)]
pub struct Analysis {
    /// Graph facts.
    pub graph: GraphFacts,
    /// L.
    pub laplacian: LaplacianReport,
    /// L̄(S).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grounded: Option<GroundedReport>,
    /// M(A) against δ and δ̄.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dynamics: Option<DynamicsReport>,
    /// The gain and its radii.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gain: Option<GainReport>,
    /// Why no gain could be designed, when that is the answer.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gain_error: Option<String>,
    /// The greedy ground-more choice.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub countermeasure: Option<Countermeasure>,
}

fn list_all(n: usize, opts: &AnalyzeOptions) -> bool {
    opts.all_eigenvalues || n <= DENSE_MAX_N
}

/// Runs the analysis.
pub fn analyze(g: &Graph, opts: &AnalyzeOptions) -> Result<Analysis> {
    if opts.target.is_some() && opts.ground.is_none() {
        return Err(Error::InvalidGroundSet(
            "a target sets the countermeasure's bound, which needs a grounded set".into(),
        ));
    }
    if let (Some(k), Some(d)) = (&opts.k, &opts.dynamics) {
        crate::linalg::check_gain(k, d.n())?;
    } else if opts.k.is_some() {
        return Err(Error::Dimension(
            "a gain K needs the dynamics A and B".into(),
        ));
    }
    let full = spectrum::laplacian_spectrum(g, opts.method, list_all(g.n(), opts))?;
    let grounded = match &opts.ground {
        Some(s) => Some(spectrum::grounded_spectrum(
            g,
            s,
            opts.method,
            list_all(g.n() - s.len(), opts),
        )?),
        None => None,
    };
    let mut out = Analysis {
        graph: GraphFacts {
            n: g.n(),
            edges: g.edges().len(),
            regular_degree: g.regular_degree(),
        },
        laplacian: LaplacianReport {
            lambda2: full.lo,
            lambda_max: full.hi,
            eigenratio: full.eigenratio(),
            delta: full.delta(),
            method: full.method,
            eigenvalues: full.eigenvalues.clone(),
        },
        grounded: grounded
            .as_ref()
            .zip(opts.ground.as_ref())
            .map(|(s, set)| GroundedReport {
                nodes: set.nodes().to_vec(),
                lambda_min: s.lo,
                lambda_max: s.hi,
                eigenratio: s.eigenratio(),
                delta: s.delta(),
                method: s.method,
                eigenvalues: s.eigenvalues.clone(),
            }),
        dynamics: None,
        gain: None,
        gain_error: None,
        countermeasure: None,
    };
    let mut current_k: Option<DMatrix<f64>> = None;
    if let Some(d) = &opts.dynamics {
        let m = d.unstable_product();
        out.dynamics = Some(DynamicsReport {
            unstable_product: m,
            consensusable: consensus::consensusable(m, full.delta()),
            grounded_consensusable: grounded
                .as_ref()
                .map(|s| consensus::consensusable(m, s.delta())),
        });
        let (k, source, design) = match &opts.k {
            Some(k) => (Some(k.clone()), "given", None),
            None => match synthesis::leaderless_for(&full, d, opts.zeta) {
                Ok(des) => (Some(d.gain(&des.k)?), "designed", Some(des)),
                Err(
                    e @ (Error::NotConsensusable { .. }
                    | Error::MariFailed { .. }
                    | Error::NoZetaCertifies { .. }),
                ) => {
                    out.gain_error = Some(e.to_string());
                    (None, "designed", None)
                }
                Err(e) => return Err(e),
            },
        };
        if let Some(k) = &k {
            let r: LoopRadius = synthesis::loop_radius(d, k, &full, true);
            out.gain = Some(GainReport {
                k: k.iter().copied().collect(),
                source,
                spectral_radius: r.radius,
                basis: r.basis,
                grounded_spectral_radius: grounded
                    .as_ref()
                    .map(|s| synthesis::loop_radius(d, k, s, false).radius),
                design,
            });
        }
        current_k = k;
    }
    if let Some(set) = &opts.ground {
        let target = opts
            .target
            .or(opts.dynamics.as_ref().map(Dynamics::unstable_product));
        if let Some(target) = target {
            let gains = opts.dynamics.as_ref().map(|d| countermeasure::Gains {
                dynamics: d,
                current: current_k.as_ref(),
                // The leaderless ζ need not be admissible for a grounded set.
                zeta: None,
            });
            out.countermeasure = Some(countermeasure::ground_more(
                g,
                set,
                target,
                gains,
                opts.method,
                &countermeasure::Selection::greedy(0, opts.max_added),
            )?);
        }
    }
    Ok(out)
}

fn spectrum_line(label: &str, s: &Spectrum, lo: &str, hi: &str, r: &str, d: &str) -> String {
    format!(
        "{label:<16}{lo} = {:.6}  {hi} = {:.6}  {r} = {:.6}  {d} = {}  ({})\n",
        s.lo,
        s.hi,
        s.eigenratio(),
        fmt_delta(s.delta()),
        match s.method {
            Method::Sparse => "Lanczos",
            _ => "dense",
        }
    )
}

fn fmt_vec(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:.6}")).collect();
    format!("[{}]", parts.join(", "))
}

/// Human-readable table of a report.
pub fn render(a: &Analysis) -> String {
    let mut out = String::new();
    out.push_str(&format!(
        "{:<16}n = {}, {} edges{}\n",
        "graph",
        a.graph.n,
        a.graph.edges,
        a.graph
            .regular_degree
            .map(|d| format!(", {d}-regular"))
            .unwrap_or_default()
    ));
    let l = &a.laplacian;
    let ls = Spectrum {
        lo: l.lambda2,
        hi: l.lambda_max,
        eigenvalues: None,
        method: l.method,
    };
    out.push_str(&spectrum_line("Laplacian", &ls, "λ2", "λN", "r", "δ"));
    if let Some(gr) = &a.grounded {
        let gs = Spectrum {
            lo: gr.lambda_min,
            hi: gr.lambda_max,
            eigenvalues: None,
            method: gr.method,
        };
        out.push_str(&spectrum_line(
            &format!("grounded {:?}", gr.nodes),
            &gs,
            "λ̄1",
            "λ̄max",
            "r̄",
            "δ̄",
        ));
    }
    if let Some(d) = &a.dynamics {
        out.push_str(&format!(
            "{:<16}{}: {}\n",
            "dynamics",
            synthesis::consensusability_line(d.unstable_product, a.laplacian.delta, "δ"),
            if d.consensusable {
                "consensusable"
            } else {
                "NOT consensusable"
            }
        ));
        if let (Some(gc), Some(gr)) = (d.grounded_consensusable, &a.grounded) {
            out.push_str(&format!(
                "{:<16}{}: grounded network {}\n",
                "",
                synthesis::consensusability_line(d.unstable_product, gr.delta, "δ̄"),
                if gc {
                    "consensusable"
                } else {
                    "NOT consensusable"
                }
            ));
        }
    }
    if let Some(g) = &a.gain {
        out.push_str(&format!(
            "{:<16}K = {} ({}{})\n",
            "gain",
            fmt_vec(&g.k),
            g.source,
            g.design
                .as_ref()
                .map(|d| format!(", ζ = {:.6}", d.zeta))
                .unwrap_or_default()
        ));
        out.push_str(&format!(
            "{:<16}ρ = {:.6} on the disagreement subspace{}\n",
            "",
            g.spectral_radius,
            match g.basis {
                synthesis::RadiusBasis::Interval => " (bound over [λ2, λN])",
                synthesis::RadiusBasis::Eigenvalues => "",
            }
        ));
        if let Some(r) = g.grounded_spectral_radius {
            out.push_str(&format!(
                "{:<16}ρ̄ = {:.6} on the grounded loop: {}\n",
                "",
                r,
                if r < 1.0 { "stable" } else { "UNSTABLE" }
            ));
        }
    }
    if let Some(e) = &a.gain_error {
        out.push_str(&format!("{:<16}{e}\n", "gain"));
    }
    if let Some(cm) = &a.countermeasure {
        out.push_str(&render_countermeasure(cm));
    }
    out
}

/// Human-readable countermeasure.
pub fn render_countermeasure(cm: &Countermeasure) -> String {
    let mut out = format!(
        "{:<16}target {:.6}; δ̄({:?}) = {}; {} ({} grounded spectra evaluated)\n",
        "countermeasure",
        cm.target,
        cm.initial,
        fmt_delta(cm.initial_delta),
        cm.strategy,
        cm.spectra
    );
    if !cm.achieved {
        out.push_str(&format!(
            "{:<16}target NOT reached within {} added nodes (raise --max-added)\n",
            "",
            cm.added.len()
        ));
    }
    if cm.added.is_empty() && cm.achieved {
        out.push_str(&format!(
            "{:<16}nothing to add: δ̄ already exceeds the target\n",
            ""
        ));
    }
    for (i, (&v, &d)) in cm.added.iter().zip(&cm.delta_history).enumerate() {
        out.push_str(&format!(
            "{:<16}+ node {v:<5} δ̄ = {}  λ̄1 = {:.6}\n",
            "",
            fmt_delta(d),
            cm.lambda_min_history[i]
        ));
    }
    if let Some(ok) = cm.current_k_stabilises {
        out.push_str(&format!(
            "{:<16}current K on {:?}: ρ̄ = {:.6} ({})\n",
            "",
            cm.final_set,
            cm.current_k_radius.map_or(f64::NAN, |r| r.radius),
            if ok { "keeps it" } else { "redesign needed" }
        ));
    }
    if let Some(why) = &cm.redesign_failed {
        out.push_str(&format!("{:<16}no gain designed for it: {why}\n", ""));
    }
    if let Some(d) = &cm.redesigned {
        out.push_str(&format!(
            "{:<16}redesigned K = {} (ζ = {:.6}), ρ̄ = {:.6}\n",
            "",
            fmt_vec(&d.k),
            d.zeta,
            d.spectral_radius.radius
        ));
    }
    out
}

/// Human-readable design.
pub fn render_design(d: &Design) -> String {
    let mut out = format!(
        "{:<16}{}{}\n",
        "design",
        d.kind,
        if d.ground.is_empty() {
            String::new()
        } else {
            format!(" {:?}", d.ground)
        }
    );
    out.push_str(&format!(
        "{:<16}[{:.6}, {:.6}]  δ = {}  M(A) = {:.6}\n",
        "interval",
        d.interval[0],
        d.interval[1],
        fmt_delta(d.delta),
        d.unstable_product
    ));
    out.push_str(&format!(
        "{:<16}ζ = {:.6} in [{:.6}, {:.6}{}\n",
        "zeta",
        d.zeta,
        d.zeta_range.lo,
        d.zeta_range.hi,
        if d.zeta_range.hi_inclusive { "]" } else { ")" }
    ));
    out.push_str(&format!(
        "{:<16}{} iterations{}, residual margin {:.3e}\n",
        "MARI",
        d.mari_iterations,
        if d.mari_converged { " (converged)" } else { "" },
        d.mari_residual_margin
    ));
    out.push_str(&format!("{:<16}K = {}\n", "gain", fmt_vec(&d.k)));
    out.push_str(&format!(
        "{:<16}ρ = {:.6} at λ = {:.6}{}\n",
        "radius",
        d.spectral_radius.radius,
        d.spectral_radius.worst_lambda,
        match d.spectral_radius.basis {
            synthesis::RadiusBasis::Interval => " (over the interval)",
            synthesis::RadiusBasis::Eigenvalues => "",
        }
    ));
    if let Some((v, r)) = &d.worst_grounding {
        out.push_str(&format!(
            "{:<16}worst single grounding: node {v}, ρ̄ = {:.6}\n",
            "", r.radius
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{self, RegularMethod};

    fn paper_graph(seed: u64) -> Graph {
        generate::random_regular(20, 6, seed, RegularMethod::Auto).unwrap()
    }

    #[test]
    fn json_has_the_documented_keys() {
        let g = paper_graph(1051);
        let opts = AnalyzeOptions {
            ground: Some(GroundSet::new(20, &[6, 10]).unwrap()),
            dynamics: Some(Dynamics::parse("1.07,1;0,1", "0;1").unwrap()),
            ..Default::default()
        };
        let a = analyze(&g, &opts).unwrap();
        let v = serde_json::to_value(&a).unwrap();
        for path in [
            "/laplacian/lambda2",
            "/laplacian/lambda_max",
            "/laplacian/eigenratio",
            "/laplacian/delta",
            "/laplacian/eigenvalues",
            "/grounded/nodes",
            "/grounded/lambda_min",
            "/grounded/lambda_max",
            "/grounded/eigenratio",
            "/grounded/delta",
            "/grounded/eigenvalues",
            "/dynamics/unstable_product",
            "/dynamics/consensusable",
            "/dynamics/grounded_consensusable",
            "/gain/k",
            "/gain/spectral_radius",
            "/gain/grounded_spectral_radius",
            "/countermeasure/added",
            "/countermeasure/delta_history",
        ] {
            assert!(v.pointer(path).is_some(), "missing {path}");
        }
        assert_eq!(
            v.pointer("/laplacian/eigenvalues")
                .unwrap()
                .as_array()
                .unwrap()
                .len(),
            20
        );
        assert!(render(&a).contains("δ̄"));
    }

    #[test]
    fn infinity_is_the_string_inf() {
        let g = generate::complete(6).unwrap();
        let a = analyze(&g, &AnalyzeOptions::default()).unwrap();
        let v = serde_json::to_value(&a).unwrap();
        assert_eq!(v.pointer("/laplacian/delta").unwrap(), "inf");
    }

    #[test]
    fn target_needs_a_grounded_set() {
        let g = paper_graph(1);
        let opts = AnalyzeOptions {
            target: Some(1.07),
            ..Default::default()
        };
        assert!(analyze(&g, &opts).is_err());
    }

    /// Section 6.2 over many seeds: δ around the paper's 1.69 leaderless, δ̄ ≈ 1.06 after one
    /// grounding, so M(A) = 1.07 falls between; one more greedy node restores δ̄ > 1.07.
    #[test]
    fn section_6_2_behaves_as_the_paper_reports_over_many_seeds() {
        let seeds = 200u64;
        let (mut deltas, mut grounded, mut between, mut one_more) = (vec![], vec![], 0, 0);
        for seed in 0..seeds {
            let g = paper_graph(seed);
            let full = spectrum::laplacian_spectrum(&g, Method::Dense, false).unwrap();
            let set = GroundSet::new(20, &[0]).unwrap();
            let gs = spectrum::grounded_spectrum(&g, &set, Method::Dense, false).unwrap();
            deltas.push(full.delta());
            grounded.push(gs.delta());
            if gs.delta() < 1.07 && 1.07 < full.delta() {
                between += 1;
                let cm = countermeasure::ground_more(
                    &g,
                    &set,
                    1.07,
                    None,
                    Method::Dense,
                    &countermeasure::Selection::greedy(0, countermeasure::DEFAULT_MAX_ADDED),
                )
                .unwrap();
                if cm.added.len() == 1 {
                    one_more += 1;
                }
            }
        }
        deltas.sort_by(f64::total_cmp);
        grounded.sort_by(f64::total_cmp);
        let q = |v: &[f64], p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        eprintln!(
            "δ: median {:.4}, 5–95 % [{:.4}, {:.4}]; δ̄: median {:.4}, range [{:.4}, {:.4}]; \
             1.07 between in {between}/{seeds}; one more node enough in {one_more}",
            q(&deltas, 0.5),
            q(&deltas, 0.05),
            q(&deltas, 0.95),
            q(&grounded, 0.5),
            grounded[0],
            grounded[grounded.len() - 1]
        );
        // The paper's single graph: δ = 1.6935, δ̄ = 1.0596. Both must be typical here.
        assert!(
            q(&deltas, 0.05) < 1.6935 && 1.6935 < q(&deltas, 0.95),
            "δ quantiles"
        );
        assert!(
            (q(&grounded, 0.5) - 1.0596).abs() < 0.005,
            "δ̄ median {}",
            q(&grounded, 0.5)
        );
        assert!(
            grounded[grounded.len() - 1] < 1.07,
            "one grounding always breaks 1.07"
        );
        assert!(
            between as f64 >= 0.9 * seeds as f64,
            "1.07 between in {between}/{seeds}"
        );
        assert!(
            one_more as f64 >= 0.9 * between as f64,
            "one node enough in {one_more}/{between}"
        );
    }
}

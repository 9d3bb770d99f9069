//! `topology`: the analysis command line. Glue only: parse flags, read files, call
//! the library, print; errors become one line on stderr and exit code 2 (bad input)
//! or 1 (a valid question with no answer, e.g. no stabilising gain).

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use std::io::Write;
use std::process::ExitCode;
use topology::analysis::{self, AnalyzeOptions};
use topology::answer::{self, DesignAnswer, DesignFor};
use topology::generate::{self, RegularMethod};
use topology::graph::MAX_GRAPH_FILE;
use topology::{Dynamics, Error, Graph, GroundSet, Method, countermeasure};

#[derive(Parser)]
#[command(
    name = "topology",
    version,
    about = "Grounding analysis of consensus networks",
    after_help = "Example:\n  topology analyze --graph g.json --ground 0 --a \"1.07,1;0,1\" --b \"0;1\""
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Generate a graph and write it in the JSON file format.
    #[command(after_help = "Example:\n  topology generate --n 20 --d 6 --seed 1051 -o g.json")]
    Generate(GenerateArgs),
    /// Spectra, eigenratios, consensusability, gain radii and the countermeasure.
    #[command(
        after_help = "Example:\n  topology analyze --graph g.json --ground 0 --a \"1.07,1;0,1\" --b \"0;1\""
    )]
    Analyze(AnalyzeArgs),
    /// Design a gain K (leaderless, grounded or robust).
    #[command(
        after_help = "Example:\n  topology design --graph g.json --a \"1.07,1;0,1\" --b \"0;1\""
    )]
    Design(DesignArgs),
    /// Choose extra nodes to ground until the network is consensusable again.
    #[command(
        after_help = "Example:\n  topology countermeasure --graph g.json --ground 0 --a \"1.07,1;0,1\" --b \"0;1\""
    )]
    Countermeasure(CountermeasureArgs),
    /// The exact Cheeger constant (n ≤ 24) and the paper's bounds.
    #[command(after_help = "Example:\n  topology cheeger --graph g.json")]
    Cheeger(CheegerArgs),
    /// Figure 5: eigenratio against N, nongrounded vs grounded, medians over seeds.
    #[command(
        after_help = "Example:\n  topology sweep --d 4 --n 10,20,50 --seeds 5 --nodes 8 -o sweep.json"
    )]
    Sweep(SweepArgs),
    /// Which nodes to ground: the extra nodes greedy, degree and random need
    /// against the fewest (exact) and the paper's worst case, over random
    /// graphs and a sweep of M(A) from δ̄({0}) to δ.
    #[command(
        after_help = "Example:\n  topology selection --n 14 --d 4 --seeds 3 --fractions 0.3,0.7"
    )]
    Selection(SelectionArgs),
    /// Where a countermeasure's numbers fall: λ̄1 and δ̄ after grounding m more
    /// nodes, chosen greedily and at random, over seeded random graphs.
    #[command(
        after_help = "Example:\n  topology choices --n 20 --d 6 --seeds 50 --ground 0 --more 2 --value 1:0.5654:1.1266 --value 2:0.7026"
    )]
    Choices(ChoicesArgs),
}

#[derive(Args)]
struct ChoicesArgs {
    /// Nodes N.
    #[arg(long, default_value_t = 20)]
    n: usize,
    /// Degree d.
    #[arg(long, default_value_t = 6)]
    d: usize,
    /// Graphs: seeds 1..=seeds of the runtime's generator.
    #[arg(long, default_value_t = 200)]
    seeds: usize,
    /// The grounded set every graph starts from, e.g. "0".
    #[arg(long, default_value = "0")]
    ground: String,
    /// Up to how many more nodes.
    #[arg(long, default_value_t = 2)]
    more: usize,
    /// A value to place, "m:λ̄1" or "m:λ̄1:δ̄" (repeatable): its percentile
    /// among greedy and among random choices of m more nodes.
    #[arg(long)]
    value: Vec<String>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum Kind {
    Regular,
    Cycle,
    Complete,
    Circulant,
    Petersen,
}

#[derive(Clone, Copy, ValueEnum)]
enum GenMethod {
    Auto,
    Pairing,
    StegerWormald,
}

#[derive(Clone, Copy, ValueEnum)]
enum SpecMethod {
    Auto,
    Dense,
    Sparse,
}

impl From<SpecMethod> for Method {
    fn from(m: SpecMethod) -> Method {
        match m {
            SpecMethod::Auto => Method::Auto,
            SpecMethod::Dense => Method::Dense,
            SpecMethod::Sparse => Method::Sparse,
        }
    }
}

#[derive(Args)]
struct GenerateArgs {
    /// Graph family.
    #[arg(long, value_enum, default_value = "regular")]
    kind: Kind,
    /// Number of nodes (not for petersen).
    #[arg(long)]
    n: Option<usize>,
    /// Degree of a random regular graph.
    #[arg(long)]
    d: Option<usize>,
    /// Seed of a random regular graph.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Circulant offsets, e.g. "1,2,3".
    #[arg(long)]
    offsets: Option<String>,
    /// Random regular algorithm (auto: pairing for d ≤ 4, Steger–Wormald above).
    #[arg(long, value_enum, default_value = "auto")]
    method: GenMethod,
    /// Output file (stdout when absent).
    #[arg(short, long)]
    output: Option<std::path::PathBuf>,
}

#[derive(Args)]
struct GraphArg {
    /// Graph file: the JSON format, networkx node-link JSON or an edge list, told apart by content ("-" reads stdin).
    #[arg(long)]
    graph: String,
    /// Spectrum method (auto: dense up to 500 nodes, Lanczos above).
    #[arg(long, value_enum, default_value = "auto")]
    method: SpecMethod,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct DynArgs {
    /// A, rows separated by ';', entries by ',' (e.g. "1.07,1;0,1").
    #[arg(long, allow_hyphen_values = true)]
    a: Option<String>,
    /// B, an n×1 column (e.g. "0;1").
    #[arg(long, allow_hyphen_values = true)]
    b: Option<String>,
}

#[derive(Args)]
struct AnalyzeArgs {
    #[command(flatten)]
    graph: GraphArg,
    #[command(flatten)]
    dynamics: DynArgs,
    /// Grounded nodes, e.g. "6,10".
    #[arg(long)]
    ground: Option<String>,
    /// A given gain K, e.g. "0.0157,0.1826" (designed when absent).
    #[arg(long, allow_hyphen_values = true)]
    k: Option<String>,
    /// The bound δ̄ must exceed, instead of M(A).
    #[arg(long)]
    target: Option<f64>,
    /// ζ for a designed gain.
    #[arg(long)]
    zeta: Option<f64>,
    /// List every eigenvalue even above 500 nodes.
    #[arg(long)]
    all_eigenvalues: bool,
    /// Most nodes the countermeasure may add.
    #[arg(long, default_value_t = countermeasure::DEFAULT_MAX_ADDED)]
    max_added: usize,
}

#[derive(Args)]
struct DesignArgs {
    #[command(flatten)]
    graph: GraphArg,
    #[command(flatten)]
    dynamics: DynArgs,
    /// Design for the network grounded at these nodes.
    #[arg(long, conflicts_with = "robust")]
    ground: Option<String>,
    /// One K for the leaderless network and every single grounding.
    #[arg(long)]
    robust: bool,
    /// ζ (default: the midpoint of the admissible interval, or, when it certifies
    /// no gain, the first of a search from there towards either end).
    #[arg(long)]
    zeta: Option<f64>,
}

#[derive(Args)]
struct CountermeasureArgs {
    #[command(flatten)]
    graph: GraphArg,
    #[command(flatten)]
    dynamics: DynArgs,
    /// Nodes already grounded.
    #[arg(long)]
    ground: String,
    /// The gain in use (designed leaderless when absent).
    #[arg(long, allow_hyphen_values = true)]
    k: Option<String>,
    /// The bound δ̄ must exceed, instead of M(A).
    #[arg(long)]
    target: Option<f64>,
    /// Most nodes the countermeasure may add.
    #[arg(long, default_value_t = countermeasure::DEFAULT_MAX_ADDED)]
    max_added: usize,
    /// Fewest nodes to add, even once δ̄ exceeds the target (more converge faster).
    #[arg(long, default_value_t = 0)]
    min_added: usize,
    /// Which nodes: greedy (Lemma 3's largest eigenratio, one at a time), exact
    /// (a smallest set, the largest δ̄ among those), degree or random.
    #[arg(long, default_value = "greedy")]
    strategy: String,
    /// exact: grounded spectra the search may evaluate before it gives up.
    #[arg(long, default_value_t = topology::select::DEFAULT_EXACT_BUDGET)]
    budget: u64,
    /// random: the seed of the draws.
    #[arg(long, default_value_t = topology::select::DEFAULT_RANDOM_SEED)]
    seed: u64,
}

#[derive(Args)]
struct SweepArgs {
    /// Degree d.
    #[arg(long, default_value_t = 4)]
    d: usize,
    /// Graph sizes, e.g. "10,20,50,100".
    #[arg(long, default_value = "10,20,50,100,200,500,1000,2000")]
    n: String,
    /// Graphs (seeds) per size.
    #[arg(long, default_value_t = 20)]
    seeds: usize,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Grounded nodes evaluated per graph: every node up to this many nodes, a
    /// seeded sample of this many above.
    #[arg(long, default_value_t = 32)]
    nodes: usize,
    /// Spectrum method (auto: dense up to 500 nodes, Lanczos above).
    #[arg(long, value_enum, default_value = "auto")]
    method: SpecMethod,
    /// Also write the JSON to this file.
    #[arg(short, long)]
    output: Option<std::path::PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Progress bar on stderr: auto (when stderr is a terminal), always, never.
    #[arg(long, value_enum, default_value = "auto")]
    progress: Progress,
}

#[derive(Args)]
struct SelectionArgs {
    /// Degree d.
    #[arg(long, default_value_t = 6)]
    d: usize,
    /// Graph sizes, e.g. "20,50".
    #[arg(long, default_value = "20,50")]
    n: String,
    /// Graphs (seeds) per size.
    #[arg(long, default_value_t = 100)]
    seeds: usize,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Targets M(A), as fractions of the way from δ̄({0}) to δ.
    #[arg(long, default_value = "0.05,0.25,0.5,0.75,0.95")]
    fractions: String,
    /// Grounded spectra one size's exact search may evaluate (beyond it the
    /// case's exact count is reported unknown, with a lower bound).
    #[arg(long, default_value_t = topology::selection::DEFAULT_STUDY_BUDGET)]
    budget: u64,
    /// Also write the JSON to this file.
    #[arg(short, long)]
    output: Option<std::path::PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Progress bar on stderr: auto (when stderr is a terminal), always, never.
    #[arg(long, value_enum, default_value = "auto")]
    progress: Progress,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum Progress {
    Auto,
    Always,
    Never,
}

impl Progress {
    /// Whether the bar is drawn: auto draws it when stderr is a terminal.
    fn shown(self) -> bool {
        match self {
            Progress::Auto => std::io::IsTerminal::is_terminal(&std::io::stderr()),
            Progress::Always => true,
            Progress::Never => false,
        }
    }
}

/// The selection study's table: per size, target and strategy, the nodes
/// added against exact's count, and λ̄1 at exact's count against exact's.
fn render_selection(s: &topology::selection::SelectionStudy) -> String {
    let rows = topology::selection::summarise(s);
    let unknown = s
        .cases
        .iter()
        .filter(|c| c.exact_at_least.is_some())
        .count();
    let mut out = format!(
        "selection       d = {}, {} graphs per size, grounded [0]; {} cases, exact's count unknown in {unknown} (budget {} spectra per size)\n\
         {:>5} {:>6} {:<8} {:>6} {:>9} {:>5} {:>9} {:>7} {:>10}\n",
        s.d,
        s.seeds,
        s.cases.len(),
        s.budget,
        "N",
        "M at",
        "strategy",
        "cases",
        "mean add",
        "max",
        "optimal",
        "excess",
        "λ̄1/exact"
    );
    for r in rows {
        out += &format!(
            "{:>5} {:>6.2} {:<8} {:>6} {:>9.2} {:>5} {:>8.0}% {:>7} {:>10}\n",
            r.n,
            r.fraction,
            r.strategy,
            r.cases,
            r.mean_needed,
            r.max_needed,
            100.0 * r.optimal as f64 / r.cases as f64,
            r.max_excess,
            r.lambda_bar1_ratio
                .map_or_else(|| "–".to_string(), |v| format!("{v:.3}"))
        );
    }
    out
}

/// A one-line progress bar redrawn in place on stderr.
fn progress_bar(enabled: bool) -> impl FnMut(usize, usize) {
    let start = std::time::Instant::now();
    let mut drawn = start;
    move |done, total| {
        // Redrawn at most ten times a second, and once at the end.
        if !enabled || total == 0 || (done < total && drawn.elapsed().as_millis() < 100) {
            return;
        }
        drawn = std::time::Instant::now();
        const WIDTH: usize = 30;
        let filled = done * WIDTH / total;
        let elapsed = start.elapsed().as_secs_f64();
        let eta = if done > 0 {
            elapsed * (total - done) as f64 / done as f64
        } else {
            0.0
        };
        eprint!(
            "\r[{}{}] {done}/{total} graphs, {elapsed:.0} s, ~{eta:.0} s left ",
            "#".repeat(filled),
            "-".repeat(WIDTH - filled)
        );
        if done == total {
            eprintln!();
        }
    }
}

fn render_sweep(s: &topology::sweep::Sweep) -> String {
    let mut out = format!(
        "eigenratio sweep: {}-regular random graphs, medians over {} seeds (limit of r: {:.4})\n",
        s.d, s.seeds, s.r_limit
    );
    out += &format!(
        "{:>7} {:>9} {:>9} {:>10} {:>10} {:>10} {:>10} {:>7}\n",
        "N", "λ2", "r", "λ̄1", "d/(N-1)", "r̄", "r̄ worst", "N·r̄"
    );
    for r in &s.rows {
        out += &format!(
            "{:>7} {:>9.5} {:>9.5} {:>10.3e} {:>10.3e} {:>10.3e} {:>10.3e} {:>7.3}\n",
            r.n,
            r.lambda2,
            r.r,
            r.lambda_bar1,
            r.lambda_bar1_bound,
            r.r_bar,
            r.r_bar_worst,
            r.n_times_r_bar
        );
    }
    out
}

#[derive(Args)]
struct CheegerArgs {
    /// Graph file: the JSON format, networkx node-link JSON or an edge list, told apart by content ("-" reads stdin).
    #[arg(long)]
    graph: String,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

fn read_graph(path: &str) -> Result<Graph> {
    use std::io::Read;
    let mut text = String::new();
    let what = if path == "-" {
        std::io::stdin()
            .take(MAX_GRAPH_FILE + 1)
            .read_to_string(&mut text)
            .context("reading the graph from stdin")?;
        "stdin".to_string()
    } else {
        // A device or a pipe (/dev/zero) is not a graph file: refused, not read.
        let meta = std::fs::metadata(path).with_context(|| format!("reading graph file {path}"))?;
        if !meta.is_file() {
            anyhow::bail!("graph file {path} is not a regular file");
        }
        std::fs::File::open(path)
            .and_then(|f| f.take(MAX_GRAPH_FILE + 1).read_to_string(&mut text))
            .with_context(|| format!("reading graph file {path}"))?;
        format!("graph file {path}")
    };
    if text.len() as u64 > MAX_GRAPH_FILE {
        anyhow::bail!("{what} is larger than {MAX_GRAPH_FILE} bytes");
    }
    Graph::parse(&text).with_context(|| format!("in {path}"))
}

fn dynamics(d: &DynArgs) -> Result<Option<Dynamics>> {
    match (&d.a, &d.b) {
        (Some(a), Some(b)) => Ok(Some(Dynamics::parse(a, b)?)),
        (None, None) => Ok(None),
        _ => Err(Error::Dimension("--a and --b go together".into()).into()),
    }
}

fn required_dynamics(d: &DynArgs) -> Result<Dynamics> {
    dynamics(d)?.ok_or_else(|| Error::Dimension("this command needs --a and --b".into()).into())
}

fn finite(name: &str, v: Option<f64>) -> Result<Option<f64>> {
    match v {
        Some(x) if !x.is_finite() => Err(Error::NotFinite(name.into()).into()),
        _ => Ok(v),
    }
}

fn emit<T: serde::Serialize>(
    json: bool,
    value: &T,
    text: impl FnOnce() -> String,
) -> Result<String> {
    Ok(if json {
        serde_json::to_string_pretty(value)? + "\n"
    } else {
        text()
    })
}

fn run(cli: Cli) -> Result<String> {
    match cli.cmd {
        Cmd::Generate(a) => {
            let need = |v: Option<usize>, name: &str| {
                v.ok_or_else(|| anyhow::anyhow!("--kind needs --{name}"))
            };
            let g = match a.kind {
                Kind::Regular => {
                    let method = match a.method {
                        GenMethod::Auto => RegularMethod::Auto,
                        GenMethod::Pairing => RegularMethod::Pairing,
                        GenMethod::StegerWormald => RegularMethod::StegerWormald,
                    };
                    generate::random_regular(need(a.n, "n")?, need(a.d, "d")?, a.seed, method)?
                }
                Kind::Cycle => generate::cycle(need(a.n, "n")?)?,
                Kind::Complete => generate::complete(need(a.n, "n")?)?,
                Kind::Circulant => {
                    let text = a
                        .offsets
                        .ok_or_else(|| anyhow::anyhow!("--kind circulant needs --offsets"))?;
                    let offs = text
                        .split(',')
                        .map(|s| s.trim().parse::<usize>())
                        .collect::<std::result::Result<Vec<_>, _>>()
                        .with_context(|| format!("--offsets {text:?} is not a list of integers"))?;
                    generate::circulant(need(a.n, "n")?, &offs)?
                }
                Kind::Petersen => generate::petersen(),
            };
            match a.output {
                Some(path) => {
                    std::fs::write(&path, g.to_json())
                        .with_context(|| format!("writing {}", path.display()))?;
                    Ok(format!(
                        "wrote {}: n = {}, {} edges\n",
                        path.display(),
                        g.n(),
                        g.edges().len()
                    ))
                }
                None => Ok(g.to_json()),
            }
        }
        Cmd::Analyze(a) => {
            let g = read_graph(&a.graph.graph)?;
            let d = dynamics(&a.dynamics)?;
            let k = match (&a.k, &d) {
                (Some(k), Some(d)) => Some(d.parse_gain(k)?),
                (Some(_), None) => {
                    return Err(Error::Dimension("--k needs --a and --b".into()).into());
                }
                _ => None,
            };
            let opts = AnalyzeOptions {
                ground: a
                    .ground
                    .as_deref()
                    .map(|s| GroundSet::parse(g.n(), s))
                    .transpose()?,
                dynamics: d,
                k,
                target: finite("--target", a.target)?,
                zeta: finite("--zeta", a.zeta)?,
                method: a.graph.method.into(),
                all_eigenvalues: a.all_eigenvalues,
                max_added: a.max_added,
            };
            let report = analysis::analyze(&g, &opts)?;
            emit(a.graph.json, &report, || analysis::render(&report))
        }
        Cmd::Design(a) => {
            let g = read_graph(&a.graph.graph)?;
            let d = required_dynamics(&a.dynamics)?;
            let zeta = finite("--zeta", a.zeta)?;
            let ground = a
                .ground
                .as_deref()
                .map(|s| GroundSet::parse(g.n(), s))
                .transpose()?;
            let what = match (&ground, a.robust) {
                (_, true) => DesignFor::Robust,
                (Some(set), false) => DesignFor::Grounded(set),
                (None, false) => DesignFor::Leaderless,
            };
            match answer::design(&g, &d, what, zeta, a.graph.method.into())? {
                DesignAnswer::Gain(design) => {
                    emit(a.graph.json, &design, || analysis::render_design(&design))
                }
                // A question with no answer: what was computed, then the reason.
                DesignAnswer::NoGain(no, e) => {
                    let out = emit(a.graph.json, &no, || {
                        format!(
                            "design          no gain for [{:.6}, {:.6}] ({}): δ = {:.6}, M(A) = {:.6}\n",
                            no.interval[0],
                            no.interval[1],
                            no.symbols,
                            no.delta,
                            no.unstable_product
                        )
                    })?;
                    print!("{out}");
                    Err(e.into())
                }
            }
        }
        Cmd::Choices(a) => {
            let probe = GroundSet::parse(a.n.max(1), &a.ground)?;
            let c = topology::choice::choices(a.n, a.d, a.seeds, probe.nodes(), a.more)?;
            let mut values = Vec::new();
            for v in &a.value {
                let parts: Vec<&str> = v.split(':').collect();
                let bad = || Error::InvalidArgument(format!("--value {v:?}: write m:λ̄1 or m:λ̄1:δ̄"));
                if !(2..=3).contains(&parts.len()) {
                    return Err(bad().into());
                }
                let m: usize = parts[0].parse().map_err(|_| bad())?;
                let nums: Vec<f64> = parts[1..]
                    .iter()
                    .map(|p| {
                        p.parse::<f64>()
                            .ok()
                            .filter(|x| x.is_finite())
                            .ok_or_else(bad)
                    })
                    .collect::<std::result::Result<_, _>>()?;
                if m == 0 || m > a.more {
                    return Err(Error::InvalidArgument(format!(
                        "--value {v:?}: m must be within 1..={}",
                        a.more
                    ))
                    .into());
                }
                values.push((m, nums));
            }
            let ps = [1.0, 5.0, 25.0, 50.0, 75.0, 95.0, 99.0];
            use topology::choice::{percentile, quantile};
            let mut json = serde_json::json!({
                "n": c.n, "d": c.d, "seeds": c.seeds, "initial": c.initial,
                "percentiles": ps, "more": [], "values": [],
            });
            let mut text = format!(
                "choices         N = {}, d = {}, {} graphs (seeds 1..={}), grounded {:?}; greedy: max r̄ (Lemma 3), random: every subset alike\n",
                c.n, c.d, c.seeds, c.seeds, c.initial
            );
            for dist in &c.distributions {
                let q = |v: &[f64]| ps.iter().map(|&p| quantile(v, p)).collect::<Vec<f64>>();
                let row = |v: &[f64]| {
                    q(v).iter()
                        .map(|x| format!("{x:.4}"))
                        .collect::<Vec<_>>()
                        .join("  ")
                };
                text += &format!(
                    "  {} more       percentile  {}\n    λ̄1 greedy    {}\n    λ̄1 random    {}\n    δ̄  greedy    {}\n    δ̄  random    {}\n",
                    dist.more,
                    ps.iter()
                        .map(|p| format!("{:>6}", format!("p{p}")))
                        .collect::<Vec<_>>()
                        .join(""),
                    row(&dist.greedy_lambda_bar1),
                    row(&dist.random_lambda_bar1),
                    row(&dist.greedy_delta),
                    row(&dist.random_delta),
                );
                if let Some(arr) = json["more"].as_array_mut() {
                    arr.push(serde_json::json!({
                        "more": dist.more,
                        "greedy_lambda_bar1": q(&dist.greedy_lambda_bar1),
                        "random_lambda_bar1": q(&dist.random_lambda_bar1),
                        "greedy_delta": q(&dist.greedy_delta),
                        "random_delta": q(&dist.random_delta),
                    }));
                }
            }
            for (m, nums) in &values {
                let dist = &c.distributions[m - 1];
                let mut entry = serde_json::json!({ "more": m, "lambda_bar1": nums[0],
                    "lambda_bar1_percentile_greedy": percentile(&dist.greedy_lambda_bar1, nums[0]),
                    "lambda_bar1_percentile_random": percentile(&dist.random_lambda_bar1, nums[0]) });
                text += &format!(
                    "  λ̄1 = {} with {m} more: percentile {:.1} of greedy choices, {:.1} of random ones\n",
                    nums[0],
                    percentile(&dist.greedy_lambda_bar1, nums[0]),
                    percentile(&dist.random_lambda_bar1, nums[0])
                );
                if let Some(&delta) = nums.get(1) {
                    entry["delta"] = delta.into();
                    entry["delta_percentile_greedy"] = percentile(&dist.greedy_delta, delta).into();
                    entry["delta_percentile_random"] = percentile(&dist.random_delta, delta).into();
                    text += &format!(
                        "  δ̄  = {delta} with {m} more: percentile {:.1} of greedy choices, {:.1} of random ones\n",
                        percentile(&dist.greedy_delta, delta),
                        percentile(&dist.random_delta, delta)
                    );
                }
                if let Some(arr) = json["values"].as_array_mut() {
                    arr.push(entry);
                }
            }
            Ok(if a.json {
                serde_json::to_string_pretty(&json)? + "\n"
            } else {
                text
            })
        }
        Cmd::Countermeasure(a) => {
            let g = read_graph(&a.graph.graph)?;
            let d = required_dynamics(&a.dynamics)?;
            let set = GroundSet::parse(g.n(), &a.ground)?;
            let k = a.k.as_deref().map(|k| d.parse_gain(k)).transpose()?;
            let strategy =
                topology::select::Strategy::from_name(&a.strategy, Some(a.budget), Some(a.seed))
                    .context("--strategy")?;
            let answer = answer::countermeasure(
                &g,
                &d,
                &set,
                k,
                finite("--target", a.target)?,
                a.graph.method.into(),
                &countermeasure::Selection {
                    strategy,
                    min_added: a.min_added,
                    max_added: a.max_added,
                },
            )?;
            if let Some(note) = &answer.note {
                eprintln!("topology: note: {note}");
            }
            let cm = answer.countermeasure;
            emit(a.graph.json, &cm, || analysis::render_countermeasure(&cm))
        }
        Cmd::Sweep(a) => {
            let sizes =
                a.n.split(',')
                    .map(|s| s.trim().parse::<usize>())
                    .collect::<std::result::Result<Vec<_>, _>>()
                    .with_context(|| format!("--n {:?} is not a list of sizes", a.n))?;
            let opts = topology::sweep::SweepOptions {
                d: a.d,
                sizes,
                seeds: a.seeds,
                base_seed: a.seed,
                nodes: a.nodes,
                method: a.method.into(),
            };
            let show = a.progress.shown();
            let s = topology::sweep::sweep(&opts, progress_bar(show))?;
            if let Some(path) = &a.output {
                std::fs::write(path, serde_json::to_string_pretty(&s)? + "\n")
                    .with_context(|| format!("writing {}", path.display()))?;
            }
            emit(a.json, &s, || render_sweep(&s))
        }
        Cmd::Selection(a) => {
            let list = |what: &str, text: &str| -> anyhow::Result<Vec<String>> {
                let v: Vec<String> = text.split(',').map(|s| s.trim().to_string()).collect();
                anyhow::ensure!(
                    !v.iter().any(String::is_empty),
                    "{what} {text:?} has an empty entry"
                );
                Ok(v)
            };
            let sizes = list("--n", &a.n)?
                .iter()
                .map(|s| s.parse::<usize>())
                .collect::<std::result::Result<Vec<_>, _>>()
                .with_context(|| format!("--n {:?} is not a list of sizes", a.n))?;
            let fractions = list("--fractions", &a.fractions)?
                .iter()
                .map(|s| s.parse::<f64>())
                .collect::<std::result::Result<Vec<_>, _>>()
                .with_context(|| {
                    format!("--fractions {:?} is not a list of numbers", a.fractions)
                })?;
            let opts = topology::selection::SelectionOptions {
                sizes,
                d: a.d,
                seeds: a.seeds,
                base_seed: a.seed,
                fractions,
                budget: a.budget,
            };
            let show = a.progress.shown();
            let bar = std::sync::Mutex::new(progress_bar(show));
            let s = topology::selection::study(&opts, &|done, total| {
                if let Ok(mut b) = bar.lock() {
                    b(done, total)
                }
            })?;
            if let Some(path) = &a.output {
                std::fs::write(path, serde_json::to_string_pretty(&s)? + "\n")
                    .with_context(|| format!("writing {}", path.display()))?;
            }
            emit(a.json, &s, || render_selection(&s))
        }
        Cmd::Cheeger(a) => {
            let g = read_graph(&a.graph)?;
            let c = answer::cheeger(&g)?;
            emit(a.json, &c, || {
                format!(
                    "h(G) = {:.6} (|∂X| = {}, X = {:?})\nλ2 ∈ [{:.6}, {:.6}] (eq. 12), λ2/λN ≥ {:.6} (eq. 13)\n",
                    c.h,
                    c.boundary,
                    c.set,
                    c.lambda2_lower_bound,
                    c.lambda2_upper_bound,
                    c.eigenratio_lower_bound
                )
            })
        }
    }
}

/// Exit 1 for questions that are valid but have no answer; 2 for bad input.
fn exit_code(e: &anyhow::Error) -> u8 {
    match e.downcast_ref::<Error>() {
        Some(e) if e.is_no_answer() => 1,
        _ => 2,
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(out) => {
            let mut stdout = std::io::stdout().lock();
            match stdout
                .write_all(out.as_bytes())
                .and_then(|()| stdout.flush())
            {
                // A closed pipe (`| head`) is a normal end, not an error.
                Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
                    eprintln!("topology: error: writing output: {e}");
                    ExitCode::from(2)
                }
                _ => ExitCode::SUCCESS,
            }
        }
        Err(e) => {
            eprintln!("topology: error: {e:#}");
            ExitCode::from(exit_code(&e))
        }
    }
}

//! `coordinator`: runs a scenario as a swarm of agent processes (`run`), in-process
//! (`simulate`), or measures the runtime (`bench`). Glue only: flags, logging,
//! signals, exit codes (0 done, 1 failed, 2 bad input, 130/143 interrupted).

use clap::{Args, Parser, Subcommand};
use rundir::scenario::{LoadedScenario, Policy};
use runtime::commands::{self, CommandError};
use runtime::error::RunError;
use runtime::observers::Extra;
use runtime::pace::{SPIN_US_ACROSS_HOSTS, SPIN_US_PER_AGENT, SPIN_US_RANGE};
use runtime::plan::Plan;
use runtime::swarm::{Hosts, RunOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicUsize;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use viewer::commands::ViewError;
use viewer::report::summary_text;

#[derive(Parser)]
#[command(
    name = "coordinator",
    version,
    about = "Drive a grounding-swarm consensus network",
    after_help = "Example:\n  coordinator run scenarios/network.toml --out runs/net"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario as real processes (one per agent) over iceoryx2.
    #[command(after_help = "Example:\n  coordinator run scenarios/network.toml --out runs/net")]
    Run(RunArgs),
    /// Run a scenario in one process (the reference simulator).
    #[command(
        after_help = "Example:\n  coordinator simulate scenarios/network.toml --out runs/net-ref"
    )]
    Simulate(SimArgs),
    /// Measure the runtime: steps/s, latency, CPU per agent-step, join time.
    #[command(after_help = "Example:\n  coordinator bench --n 20,100 --steps 500")]
    Bench(BenchArgs),
    /// The noisy detector measured on its own: a noisy scenario run on many
    /// noise seeds in process, every agent tested at every step with no
    /// defender acting — its false-alarm rate, and each attack's size and
    /// detection delay.
    #[command(
        after_help = "Example:\n  coordinator detect scenarios/section-6-3-noisy.toml --runs 20 --alpha 1e-3"
    )]
    Detect(DetectArgs),
    /// Many runs of one scenario over axes of overrides (a grid, or a seeded
    /// sample of it), in process on every core: one row of results.csv per run;
    /// `merge` joins shards, `rerun` writes one row's run directory.
    #[command(
        args_conflicts_with_subcommands = true,
        after_help = "Example:\n  coordinator campaign campaigns/policies.toml --out runs/campaign --shard 1/4"
    )]
    Campaign(CampaignArgs),
    /// Validate a scenario and print "NAME N" (or JSON): nothing is created.
    #[command(
        after_help = "Example:\n  coordinator check scenarios/network.toml --set graph.d=4 --set graph.seed=3"
    )]
    Check(CheckArgs),
    /// Figures (PNG and SVG) and report.md of run directories; with --out, one
    /// figure comparing them (or, with --sweep, figure 5 from `topology sweep -o`;
    /// with --noise, the noisy detectors' figure from `detect --json` studies).
    #[command(after_help = "Example:\n  coordinator plot runs/net-ref")]
    Plot(PlotArgs),
    /// A run directory's figures as `key value` lines (or JSON): the network's
    /// numbers, events, rates, settling times — what the scripts check.
    #[command(after_help = "Example:\n  coordinator metrics runs/net-ref --json")]
    Metrics(MetricsArgs),
}

#[derive(Args)]
struct MetricsArgs {
    /// The run directory.
    run: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// Also the step from which D stays below ε (below_threshold_step) and the
    /// steps after the countermeasure until D stays below ε·D there
    /// (below_relative_threshold_steps).
    #[arg(long, value_name = "ε", allow_hyphen_values = true)]
    threshold: Option<f64>,
}

#[derive(Args)]
struct PlotArgs {
    /// Run directories: each gets states, disagreement and network figures and a
    /// report.md.
    runs: Vec<PathBuf>,
    /// Also write one figure of all the runs side by side to OUT.png/OUT.svg (and
    /// their D(k) overlaid to OUT-disagreement.*); with --sweep, figure 5.
    #[arg(long)]
    out: Option<PathBuf>,
    /// A panel title per run, in order (default: the run's name).
    #[arg(long = "label")]
    labels: Vec<String>,
    /// The state component of the side-by-side panels (1-based).
    #[arg(long, default_value_t = 1)]
    component: usize,
    /// The side-by-side figure's title.
    #[arg(long)]
    title: Option<String>,
    /// A sweep file written by `topology sweep -o` (needs --out).
    #[arg(long)]
    sweep: Option<PathBuf>,
    /// A directory of `coordinator detect --json` studies (false-alarms/,
    /// delay/, roc/; needs --out): the noisy detector's figure.
    #[arg(long)]
    noise: Option<PathBuf>,
    /// A study written by `topology selection -o` (needs --out): which nodes
    /// to ground, the strategies against the fewest.
    #[arg(long)]
    selection: Option<PathBuf>,
}

#[derive(Args)]
struct CampaignArgs {
    #[command(subcommand)]
    cmd: Option<CampaignCmd>,
    /// The campaign file (TOML): a base scenario and [axes].
    file: Option<PathBuf>,
    /// The campaign's directory: results.csv, campaign.json.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run only the K-th of M disjoint slices of the rows (for a batch system's
    /// array jobs); `campaign merge` joins them.
    #[arg(long, value_name = "K/M")]
    shard: Option<String>,
    /// Go on with the rows already in --out's results.csv (after Ctrl-C or a crash).
    #[arg(long)]
    resume: bool,
    /// Run a grid of more than 10⁷ rows.
    #[arg(long)]
    yes: bool,
    /// Runs at once (default: every core).
    #[arg(long)]
    jobs: Option<usize>,
    /// Print campaign.json instead of a line.
    #[arg(long)]
    json: bool,
    /// Also write each row's run directory (as `simulate` writes it) to
    /// DIR/runs/row-N.
    #[arg(long)]
    keep_runs: bool,
}

#[derive(Subcommand)]
enum CampaignCmd {
    /// Join shard directories of one campaign into one results.csv.
    #[command(
        after_help = "Example:\n  coordinator campaign merge runs/c-1 runs/c-2 runs/c-3 --out runs/c"
    )]
    Merge {
        /// The shards' directories.
        dirs: Vec<PathBuf>,
        /// Where the merged results.csv and campaign.json go.
        #[arg(long)]
        out: PathBuf,
    },
    /// Write the full run directory of one row, bit-equal to the campaign's run.
    #[command(
        after_help = "Example:\n  coordinator campaign rerun runs/campaign 3 --out runs/row-3"
    )]
    Rerun {
        /// The campaign's directory.
        dir: PathBuf,
        /// The row (results.csv's `row`).
        row: u64,
        /// The run directory to write.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Args)]
struct CheckArgs {
    /// Scenario file (TOML); the embedded default scenario when absent.
    scenario: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
    /// Override a scenario key (as `run --set`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

#[derive(Args)]
struct Common {
    /// Scenario file (TOML); the embedded default scenario when absent.
    scenario: Option<PathBuf>,
    /// Run directory [default: runs/swarm/<name> for `run`, runs/reference/<name>
    /// for `simulate`]. A directory that holds another run is refused unless --force.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Replace the run the directory holds: its run files, figures and report are
    /// removed first (nothing else in it is touched).
    #[arg(long)]
    force: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// The defender's countermeasure policy (overrides the scenario's `[defence]`;
    /// `robust` is chosen in the scenario: it shapes the plan's K before anything runs).
    #[arg(long, value_parser = policy_parser())]
    policy: Option<Policy>,
    /// Override a scenario key, e.g. `--set graph.seed=7 --set defence.policy=redesign`
    /// (a TOML value, or a string when it is not one; repeatable; the run
    /// directory records the scenario as overridden).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

/// `--policy`: the names of the policies that act at run time.
fn policy_parser() -> impl clap::builder::TypedValueParser<Value = Policy> {
    use clap::builder::TypedValueParser as _;
    let names: Vec<&'static str> = Policy::ALL
        .into_iter()
        .filter(|p| p.acts_at_run_time())
        .map(Policy::name)
        .collect();
    clap::builder::PossibleValuesParser::new(names)
        .map(|name: String| Policy::from_name(&name).unwrap_or_default())
}

#[derive(Args, Clone)]
struct Runtime {
    /// Purely blocking waits (no spinning): no CPU burnt while waiting.
    #[arg(long, conflicts_with = "spin_us")]
    blocking: bool,
    /// Spin budget of every wait before blocking, µs [default: 5 µs per agent, 400 µs more across
    /// hosts, within 200–1,000].
    #[arg(long)]
    spin_us: Option<u64>,
    /// Let the scheduler place the agents instead of pinning each wake group to a CPU.
    #[arg(long)]
    no_pin: bool,
    /// Seconds to wait for all agents to join.
    #[arg(long)]
    join_timeout: Option<f64>,
    /// Seconds a step may take before the silent agents are named.
    #[arg(long, default_value_t = 5.0)]
    step_timeout: f64,
    /// The agent binary (default: `agent` beside this binary).
    #[arg(long, env = "GROUNDING_SWARM_AGENT")]
    agent_bin: Option<PathBuf>,
    /// The attacker binary for scenario attacks (default: `attacker` beside this binary).
    #[arg(long, env = "GROUNDING_SWARM_ATTACKER")]
    attacker_bin: Option<PathBuf>,
}

#[derive(Args)]
struct RunArgs {
    #[command(flatten)]
    common: Common,
    #[command(flatten)]
    runtime: Runtime,
    /// Wait for agents started by someone else (`agent --swarm NAME --id I`).
    #[arg(long)]
    join: bool,
    /// Pace the clock to this many steps per second.
    #[arg(long)]
    rate: Option<f64>,
    /// Seconds to hold between "all joined" and step 0.
    #[arg(long, default_value_t = 0.0)]
    hold: f64,
    /// A hosts file: the swarm spans several hosts. This host runs its agents
    /// and a bridge to the others; on each other host run `bridge SCENARIO
    /// --hosts FILE --host NAME`.
    #[arg(long)]
    hosts: Option<PathBuf>,
    /// The bridge binary (default: `bridge` beside this binary).
    #[arg(long, env = "GROUNDING_SWARM_BRIDGE")]
    bridge_bin: Option<PathBuf>,
}

#[derive(Args)]
struct SimArgs {
    #[command(flatten)]
    common: Common,
}

#[derive(Args)]
struct BenchArgs {
    /// Swarm sizes, e.g. "20,100,200".
    #[arg(long, default_value = "20,100,200")]
    n: String,
    /// Degree of the random regular graphs.
    #[arg(long, default_value_t = 6)]
    d: usize,
    /// Steps per run.
    #[arg(long, default_value_t = 2000)]
    steps: u64,
    /// Process and measurement noise of this σ on every agent (the χ²
    /// detector testing every agent at every step).
    #[arg(long, value_name = "SIGMA")]
    noise: Option<f64>,
    #[command(flatten)]
    runtime: Runtime,
    /// Pace the clock to this many steps per second.
    #[arg(long)]
    rate: Option<f64>,
    /// Across hosts: a hosts file for the one size given with --n. This host
    /// runs the coordinator, its agents and a bridge; start every other
    /// host's bridge with the scenario --print-scenario prints.
    #[arg(long)]
    hosts: Option<PathBuf>,
    /// The bridge binary (default: `bridge` beside this binary).
    #[arg(long, env = "GROUNDING_SWARM_BRIDGE")]
    bridge_bin: Option<PathBuf>,
    /// Print the benchmark scenario of the one size given with --n (the
    /// file every other host's bridge is given for --hosts) and exit.
    #[arg(long)]
    print_scenario: bool,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct DetectArgs {
    /// Scenario file (TOML) with [noise].
    scenario: PathBuf,
    /// Runs, on noise seeds seed, seed + 1, … (the scenario's seed first).
    #[arg(long, default_value_t = 100)]
    runs: u64,
    /// The detector instead of the scenario's: chi2 or cusum.
    #[arg(long)]
    kind: Option<String>,
    /// α per agent and step instead of the scenario's.
    #[arg(long)]
    alpha: Option<f64>,
    /// Steps per run instead of the scenario's.
    #[arg(long)]
    steps: Option<u64>,
    /// With no attack, D² is averaged from this step on (default: half the run).
    #[arg(long)]
    settle: Option<u64>,
    /// An attack counts as found when its first alarm comes within this many
    /// steps (for the summary line).
    #[arg(long, default_value_t = viewer::commands::NOISE_ROC_WITHIN)]
    within: u64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

fn options(rt: &Runtime, join: bool, rate: Option<f64>, hold: f64) -> Result<RunOptions, String> {
    let rate = rate.map(|r| agent::cli::rate("--rate", r)).transpose()?;
    let beside = |name: &str| -> Result<PathBuf, String> {
        Ok(std::env::current_exe()
            .map_err(|e| format!("cannot locate this binary: {e}"))?
            .with_file_name(format!("{name}{}", std::env::consts::EXE_SUFFIX)))
    };
    let agent_bin = match &rt.agent_bin {
        Some(p) => p.clone(),
        None => beside("agent")?,
    };
    let attacker_bin = match &rt.attacker_bin {
        Some(p) => p.clone(),
        None => beside("attacker")?,
    };
    if !join && !agent_bin.is_file() {
        return Err(format!(
            "agent binary {} not found (build it, or give --agent-bin)",
            agent_bin.display()
        ));
    }
    Ok(RunOptions {
        join,
        rate_hz: rate,
        spin_us: if rt.blocking { Some(0) } else { rt.spin_us },
        pin: !rt.no_pin,
        agent_bin,
        attacker_bin,
        join_timeout: agent::cli::seconds(
            "--join-timeout",
            rt.join_timeout.unwrap_or(if join { 60.0 } else { 10.0 }),
        )?,
        step_timeout: agent::cli::seconds("--step-timeout", rt.step_timeout)?,
        hold: agent::cli::seconds("--hold", hold)?,
        keep_latencies: false,
        hosts: None,
    })
}

/// A hosts file's layout for `n` agents, and the bridge binary (checked to exist).
fn layout_and_bridge(
    file: &Path,
    bridge_bin: Option<&Path>,
    n: usize,
) -> Result<(rundir::hosts::Layout, PathBuf), String> {
    let text = std::fs::read_to_string(file).map_err(|e| format!("{}: {e}", file.display()))?;
    let layout =
        rundir::hosts::Layout::parse(&text, n).map_err(|e| format!("{}: {e}", file.display()))?;
    let bridge_bin = match bridge_bin {
        Some(p) => p.to_path_buf(),
        None => std::env::current_exe()
            .map_err(|e| format!("cannot locate this binary: {e}"))?
            .with_file_name(format!("bridge{}", std::env::consts::EXE_SUFFIX)),
    };
    if !bridge_bin.is_file() {
        return Err(format!(
            "bridge binary {} not found (build it, or give --bridge-bin)",
            bridge_bin.display()
        ));
    }
    Ok((layout, bridge_bin))
}

/// `bench --hosts`: the hosts file, for the one size benchmarked.
fn bench_hosts(
    file: &Path,
    bridge_bin: Option<&Path>,
    n: usize,
) -> Result<commands::BenchHosts, String> {
    let (layout, bridge_bin) = layout_and_bridge(file, bridge_bin, n)?;
    Ok(commands::BenchHosts {
        layout,
        file: file.to_path_buf(),
        bridge_bin,
    })
}

/// `--hosts`: the layout of a swarm across hosts, checked against the plan.
fn hosts(a: &RunArgs, plan: &Plan) -> Result<Option<Hosts>, String> {
    let Some(file) = &a.hosts else {
        return Ok(None);
    };
    let Some(scenario) = a.common.scenario.clone() else {
        return Err(
            "--hosts needs a scenario file (every host's bridge is given the same file)".into(),
        );
    };
    let (layout, bridge_bin) = layout_and_bridge(file, a.bridge_bin.as_deref(), plan.n())?;
    Ok(Some(Hosts {
        layout,
        file: file.clone(),
        scenario,
        bridge_bin,
        stats: None,
    }))
}

/// Writes to stdout; a closed pipe (`| head`) is not an error.
fn out(text: &str) {
    let mut o = std::io::stdout().lock();
    let _ = o.write_all(text.as_bytes()).and_then(|()| o.flush());
}

/// Diagnostics: warnings on stderr, the run's story (info) in its `run.log`;
/// `RUST_LOG` overrides both.
fn init_logging(log_file: Option<&Path>) {
    let filter = |default: &str| {
        tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default))
    };
    use std::io::IsTerminal;
    // Colour only for a person at a terminal: not into a file or a pipe.
    let stderr = tracing_subscriber::fmt::layer()
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .with_filter(filter("warn"));
    let file = log_file
        .and_then(|p| std::fs::File::create(p).ok())
        .map(|f| {
            tracing_subscriber::fmt::layer()
                .with_ansi(false)
                .with_writer(std::sync::Mutex::new(f))
                .with_filter(filter("info,iceoryx2=warn"))
        });
    let _ = tracing_subscriber::registry()
        .with(stderr)
        .with(file)
        .try_init();
}

use tracing_subscriber::Layer;

/// Loads the scenario, makes the run directory and starts logging into it.
fn prepare(common: &Common, swarm: bool) -> Result<(LoadedScenario, Plan, PathBuf), ExitCode> {
    let (ls, mut plan) =
        commands::load_plan(common.scenario.as_deref(), &common.sets).map_err(|e| fail(&e))?;
    // Before any file is touched: the live run of a swarm of this name (whose
    // directory may well be the default one here) must not be harmed.
    if swarm && let Err(e) = runtime::host::ensure_not_running(&plan.name) {
        return Err(fail(&CommandError::Run(e)));
    }
    if let Some(p) = common.policy {
        plan.network.policy = p;
        // The scenario's trigger was checked against its own policy.
        if let Err((field, why)) = plan.trigger.check(plan.policy, plan.steps, plan.n()) {
            eprintln!(
                "coordinator: error: {}: {field}: {why} (with --policy {})",
                ls.path.display(),
                plan.policy.name()
            );
            return Err(ExitCode::from(2));
        }
    }
    let dir = common.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs")
            .join(if swarm { "swarm" } else { "reference" })
            .join(&plan.name)
    });
    // Another run's files must not end up beside this one's (its figures and
    // report would describe the wrong run): refused, or cleared with --force.
    let held = rundir::files::run_files_in(&dir);
    if !held.is_empty() {
        if !common.force {
            eprintln!(
                "coordinator: error: run directory {} holds another run ({}); pass --force to replace it, or choose another --out",
                dir.display(),
                held.join(", ")
            );
            return Err(ExitCode::from(2));
        }
        if let Err(e) = rundir::files::clear_run(&dir) {
            eprintln!(
                "coordinator: error: run directory {}: clearing the old run: {e}",
                dir.display()
            );
            return Err(ExitCode::from(1));
        }
    }
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("coordinator: error: run directory {}: {e}", dir.display());
        return Err(ExitCode::from(2));
    }
    init_logging(Some(&dir.join("run.log")));
    Ok((ls, plan, dir))
}

fn fail(e: &CommandError) -> ExitCode {
    eprintln!("coordinator: error: {e}");
    ExitCode::from(match e {
        CommandError::Scenario(_)
        | CommandError::Usage(_)
        | CommandError::Run(RunError::AlreadyRunning { .. })
        | CommandError::Run(RunError::Protocol(_)) => 2,
        CommandError::Run(RunError::Interrupted { signal, .. }) => (128 + signal) as u8,
        _ => 1,
    })
}

fn fail_view(e: &ViewError) -> ExitCode {
    eprintln!("coordinator: error: {e}");
    ExitCode::from(match e {
        ViewError::Usage(_) | ViewError::Plot(viewer::error::PlotError::Input { .. }) => 2,
        _ => 1,
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // SIGHUP (a closed terminal) stops a run as SIGTERM does: in order.
    let signal = match agent::cli::stop_signals() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("coordinator: error: {e}");
            return ExitCode::from(1);
        }
    };
    let _ = rlimit::increase_nofile_limit(u64::MAX);
    match cli.cmd {
        Cmd::Check(a) => check(a),
        Cmd::Plot(a) => plot(a),
        Cmd::Metrics(a) => metrics(a),
        Cmd::Simulate(a) => simulate(a, &signal),
        Cmd::Run(a) => run(a, &signal),
        Cmd::Bench(a) => bench(a, &signal),
        Cmd::Detect(a) => detect(a),
        Cmd::Campaign(a) => campaign(a, &signal),
    }
}

/// `coordinator campaign` (and its `merge` and `rerun`).
fn campaign(a: CampaignArgs, signal: &AtomicUsize) -> ExitCode {
    use runtime::campaign::{self, Campaign, Shard};
    match a.cmd {
        Some(CampaignCmd::Merge { dirs, out: dir }) => {
            return match campaign::merge(&dirs, &dir) {
                Ok(m) => {
                    out(&format!(
                        "merged {} shards: {} of {} rows ({} failed, {} missing) into {}\n",
                        dirs.len(),
                        m.rows,
                        m.rows_total,
                        m.failed,
                        m.missing,
                        dir.join("results.csv").display()
                    ));
                    ExitCode::SUCCESS
                }
                Err(e) => usage_error(&e.to_string()),
            };
        }
        Some(CampaignCmd::Rerun { dir, row, out: run }) => {
            return match campaign::rerun(&dir, row, &run, signal) {
                Ok(s) => {
                    out(&summary_text(&s));
                    ExitCode::SUCCESS
                }
                Err(e) => fail(&e),
            };
        }
        None => {}
    }
    let (Some(file), Some(dir)) = (a.file, a.out) else {
        return usage_error("campaign needs a campaign file and --out DIR (or merge, rerun)");
    };
    let shard = match a.shard.as_deref().map(Shard::parse).transpose() {
        Ok(s) => s,
        Err(e) => return usage_error(&e),
    };
    if a.jobs == Some(0) {
        return usage_error("--jobs 0: at least one run at a time");
    }
    let c = match Campaign::load(&file, a.yes) {
        Ok(c) => c,
        Err(e) => return usage_error(&e.to_string()),
    };
    init_logging(None);
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let show = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let start = std::time::Instant::now();
    let drawn = std::sync::Mutex::new(start);
    let bar = |done: u64, total: u64| {
        let Ok(mut last) = drawn.lock() else { return };
        if !show || (done < total && last.elapsed().as_millis() < 100) {
            return;
        }
        *last = std::time::Instant::now();
        let (per, left) = campaign::rate(done, total, start.elapsed());
        let filled = (done * 30 / total.max(1)) as usize;
        eprint!(
            "\r[{}{}] {done}/{total} runs, {per:.0} runs/s, ~{left:.0} s left ",
            "#".repeat(filled),
            "-".repeat(30 - filled)
        );
        if done == total {
            eprintln!();
        }
    };
    let opts = campaign::Options {
        shard,
        resume: a.resume,
        jobs,
        keep_runs: a.keep_runs,
    };
    match campaign::run(&c, &dir, &opts, signal, &bar) {
        Ok(done) => {
            let m = &done.manifest;
            if a.json {
                out(&json(m));
            } else {
                out(&format!(
                    "campaign {}: {} of {} rows{} ({} run now, {} failed, {} missing) in {:.1} s ({:.0} runs/s): {}\n",
                    file.display(),
                    m.rows,
                    m.rows_total,
                    shard.map_or_else(String::new, |s| format!(" in shard {}/{}", s.index, s.of)),
                    done.ran,
                    m.failed,
                    m.missing,
                    m.wall_s,
                    done.ran as f64 / m.wall_s.max(1e-9),
                    dir.join("results.csv").display()
                ));
            }
            if done.interrupted {
                eprintln!(
                    "coordinator: campaign interrupted: every finished row is kept; --resume goes on"
                );
                ExitCode::from(130)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => {
            eprintln!("coordinator: error: {e}");
            ExitCode::from(match e {
                campaign::CampaignError::Input { .. } => 2,
                campaign::CampaignError::Io { .. } => 1,
            })
        }
    }
}

/// A usage or input error: its message on stderr, exit 2.
fn usage_error(why: &str) -> ExitCode {
    eprintln!("coordinator: error: {why}");
    ExitCode::from(2)
}

/// `coordinator detect`'s lines for a person (and for scripts' awk).
fn detect_text(s: &rundir::study::Study, within: u64) -> String {
    let mut t = format!(
        "{} {} at α = {:e}: {} false alarms in {} clean agent-steps ({} runs × {} steps): \
         rate {:.4e} (95 % of draws at α within [{:.4e}, {:.4e}])\n",
        s.name,
        s.detector,
        s.false_alarm_rate,
        s.false_alarms,
        s.clean_agent_steps,
        s.runs,
        s.steps,
        s.measured_rate,
        s.rate_interval[0],
        s.rate_interval[1],
    );
    if !s.detections.is_empty() {
        let d = &s.detections;
        let found: Vec<u64> = d
            .iter()
            .filter_map(|x| x.delay)
            .filter(|&k| k <= within)
            .collect();
        let named = d
            .iter()
            .filter(|x| x.named_first && x.delay.is_some_and(|k| k <= within))
            .count();
        let size = d.iter().map(|x| x.size_sigmas).sum::<f64>() / d.len() as f64;
        t += &format!(
            "attacks {} (size {:.3} σ): found within {within} steps {}, named first {}, mean delay {}\n",
            d.len(),
            size,
            found.len(),
            named,
            if found.is_empty() {
                "-".to_string()
            } else {
                format!(
                    "{:.2}",
                    found.iter().sum::<u64>() as f64 / found.len() as f64
                )
            }
        );
    }
    if let Some(f) = &s.floor {
        t += &format!(
            "floor: mean D² {:.4e} over {} samples from step {} against E[D²] = {:.4e} predicted (ratio {:.4})\n",
            f.measured,
            f.samples,
            f.from,
            f.predicted,
            f.measured / f.predicted
        );
    }
    t
}

/// `coordinator detect`: the study of the scenario's detector.
fn detect(a: DetectArgs) -> ExitCode {
    let kind: Option<rundir::scenario::DetectorKind> = match a
        .kind
        .as_ref()
        .map(|k| serde_json::from_value(serde_json::Value::String(k.clone())))
        .transpose()
    {
        Ok(k) => k,
        Err(_) => {
            return usage_error(&format!(
                "--kind {}: chi2 or cusum",
                a.kind.as_deref().unwrap_or_default()
            ));
        }
    };
    let loaded = rundir::scenario::load(&a.scenario).map(|mut ls| {
        let det = ls.scenario.detector.get_or_insert_with(Default::default);
        if kind.is_some() {
            det.kind = kind;
        }
        if a.alpha.is_some() {
            det.false_alarm_rate = a.alpha;
        }
        if let Some(s) = a.steps {
            ls.scenario.steps = s;
        }
        ls
    });
    let plan = loaded.and_then(|ls| runtime::plan::Plan::build(&ls, &runtime::host::LIMITS));
    let plan = match plan {
        Ok(p) => p,
        Err(e) => return usage_error(&e.to_string()),
    };
    if a.runs == 0 {
        return usage_error("--runs 0: at least one run");
    }
    let settle = a.settle.unwrap_or(plan.steps / 2);
    let Some(study) = runtime::study::detect(&plan, a.runs, settle) else {
        return usage_error(&format!(
            "{}: no [noise]: the exact detector has no false alarm to measure",
            a.scenario.display()
        ));
    };
    if a.json {
        out(&json(&study));
    } else {
        out(&detect_text(&study, a.within));
    }
    ExitCode::SUCCESS
}

/// `coordinator check`: the plan's facts, or why the scenario is refused.
fn check(a: CheckArgs) -> ExitCode {
    match commands::load_plan(a.scenario.as_deref(), &a.sets) {
        Ok((_, plan)) => {
            if a.json {
                out(&json(&plan.facts()));
            } else {
                out(&format!("{} {}\n", plan.name, plan.n()));
            }
            ExitCode::SUCCESS
        }
        Err(e) => fail(&e),
    }
}

/// `coordinator plot`: figures and reports of run directories.
fn plot(a: PlotArgs) -> ExitCode {
    match viewer::commands::plot(
        &a.runs,
        a.out.as_deref(),
        &a.labels,
        a.component,
        a.title.as_deref(),
        viewer::commands::Studies {
            sweep: a.sweep.as_deref(),
            noise: a.noise.as_deref(),
            selection: a.selection.as_deref(),
        },
    ) {
        Ok(files) => {
            for f in files {
                out(&format!("{}\n", f.display()));
            }
            ExitCode::SUCCESS
        }
        Err(e) => fail_view(&e),
    }
}

/// `coordinator metrics`: a run's numbers as `key value` lines or one JSON object.
fn metrics(a: MetricsArgs) -> ExitCode {
    match viewer::commands::metrics(&a.run, a.threshold) {
        Ok(m) => {
            if a.json {
                let obj: serde_json::Map<String, serde_json::Value> = m.into_iter().collect();
                out(&format!("{}\n", serde_json::Value::Object(obj)));
            } else {
                let mut t = String::new();
                for (k, v) in m {
                    t += &format!("{k} {}\n", viewer::commands::metric_text(&v));
                }
                out(&t);
            }
            ExitCode::SUCCESS
        }
        Err(e) => fail_view(&e),
    }
}

/// `coordinator simulate`: the in-process reference.
fn simulate(a: SimArgs, signal: &AtomicUsize) -> ExitCode {
    let (ls, plan, dir) = match prepare(&a.common, false) {
        Ok(x) => x,
        Err(code) => return code,
    };
    tracing::info!(
        agents = plan.n(),
        steps = plan.steps,
        "reference simulation"
    );
    match commands::simulate(&ls, &plan, &dir, Extra::default(), signal) {
        Ok(s) => {
            out(&if a.common.json {
                json(&s)
            } else {
                summary_text(&s)
            });
            ExitCode::SUCCESS
        }
        Err(e) => fail(&e),
    }
}

/// `coordinator run`: the real swarm; its summary is printed whatever happened.
fn run(a: RunArgs, signal: &AtomicUsize) -> ExitCode {
    let opts = match options(&a.runtime, a.join, a.rate, a.hold) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("coordinator: error: {e}");
            return ExitCode::from(2);
        }
    };
    let (ls, plan, dir) = match prepare(&a.common, true) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let opts = match hosts(&a, &plan) {
        Ok(hosts) => RunOptions { hosts, ..opts },
        Err(e) => {
            eprintln!("coordinator: error: {e}");
            return ExitCode::from(2);
        }
    };
    match commands::run(&ls, &plan, &dir, opts, Extra::default(), signal) {
        Ok((s, _)) => {
            out(&if a.common.json {
                json(&s)
            } else {
                summary_text(&s)
            });
            ExitCode::SUCCESS
        }
        Err(b) => {
            let (s, e) = *b;
            out(&if a.common.json {
                json(&s)
            } else {
                summary_text(&s)
            });
            fail(&e)
        }
    }
}

/// `coordinator bench`: real swarms of each size against the reference.
fn bench(a: BenchArgs, signal: &AtomicUsize) -> ExitCode {
    let ns: Result<Vec<usize>, _> = a.n.split(',').map(|s| s.trim().parse::<usize>()).collect();
    let Ok(ns) = ns else {
        eprintln!("coordinator: error: --n {:?} is not a list of sizes", a.n);
        return ExitCode::from(2);
    };
    if (a.print_scenario || a.hosts.is_some()) && ns.len() != 1 {
        eprintln!(
            "coordinator: error: --{} takes one size (--n {:?} gives {})",
            if a.print_scenario {
                "print-scenario"
            } else {
                "hosts"
            },
            a.n,
            ns.len()
        );
        return ExitCode::from(2);
    }
    if let Some(s) = a.noise
        && !(s.is_finite() && s > 0.0)
    {
        eprintln!("coordinator: error: --noise {s}: σ is a positive finite number");
        return ExitCode::from(2);
    }
    let spec = commands::BenchSpec {
        ns,
        d: a.d,
        steps: a.steps,
        noise: a.noise,
    };
    if a.print_scenario {
        let n = spec.ns[0];
        out(&commands::bench_scenario(
            &commands::bench_name(n, true),
            n,
            &spec,
        ));
        return ExitCode::SUCCESS;
    }
    let opts = match options(&a.runtime, false, a.rate, 0.0) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("coordinator: error: {e}");
            return ExitCode::from(2);
        }
    };
    let hosts = match &a.hosts {
        Some(file) => match bench_hosts(file, a.bridge_bin.as_deref(), spec.ns[0]) {
            Ok(h) => Some(h),
            Err(e) => {
                eprintln!("coordinator: error: {e}");
                return ExitCode::from(2);
            }
        },
        None => None,
    };
    init_logging(None);
    let scratch = std::env::temp_dir().join(format!("gs-bench-{}", std::process::id()));
    let rows = commands::bench(&spec, &opts, hosts.as_ref(), &scratch, signal);
    let _ = std::fs::remove_dir_all(&scratch);
    match rows {
        Ok(rows) => {
            if a.json {
                out(&json(&rows));
            } else {
                out(&format!(
                    "mode: {}, {}\n{:>6} {:>10} {:>9} {:>9} {:>14} {:>8} {:>8} {:>12}\n",
                    match opts.spin_us {
                        Some(0) => "blocking".to_string(),
                        Some(us) => format!("spin {us} µs then block"),
                        None => format!(
                            "spin about one step ({} µs per agent{} within {}–{} µs) then block",
                            SPIN_US_PER_AGENT,
                            if hosts.is_some() {
                                format!(", {SPIN_US_ACROSS_HOSTS} µs more across hosts")
                            } else {
                                String::new()
                            },
                            SPIN_US_RANGE.0,
                            SPIN_US_RANGE.1
                        ),
                    },
                    if opts.pin {
                        "agents pinned by wake group"
                    } else {
                        "agents unpinned"
                    },
                    "N",
                    "steps/s",
                    "p50 µs",
                    "p99 µs",
                    "CPU µs/ag-st",
                    "coord %",
                    "join s",
                    "ref steps/s"
                ));
                for r in rows {
                    out(&format!(
                        "{:>6} {:>10.0} {:>9.1} {:>9.1} {:>14.2} {:>8.1} {:>8.3} {:>12.0}\n",
                        r.n,
                        r.steps_per_s,
                        r.p50_us,
                        r.p99_us,
                        r.cpu_us_per_agent_step,
                        100.0 * r.coordinator_cpu_share,
                        r.join_s,
                        r.reference_steps_per_s
                    ));
                }
            }
            ExitCode::SUCCESS
        }
        Err(e) => fail(&e),
    }
}

fn json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string_pretty(v).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}")) + "\n"
}

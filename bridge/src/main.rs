//! `bridge`: one host's link to the others of a swarm that spans several.
//! Glue only: flags, logging, signals, exit code.

use bridge::link::{Tls, Zenoh};
use bridge::{BridgeError, Context, hub, remote};
use clap::Parser;
use rundir::hosts::Layout;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicUsize;

#[derive(Parser)]
#[command(
    name = "bridge",
    version,
    about = "Links one host of a grounding-swarm swarm to the others (zenoh between hosts, iceoryx2 inside)",
    after_help = "On the coordinator's host the coordinator starts the bridge itself \
                  (`coordinator run SCENARIO --hosts HOSTS`); on every other host start one:\n\n\
                  Example:\n  bridge scenarios/section-6-2.toml --hosts hosts.toml --host b"
)]
struct Cli {
    /// The scenario file (the same file the coordinator runs: its text is in
    /// the layout hash every frame carries).
    scenario: PathBuf,
    /// The hosts file: which agents run where, how hosts reach each other.
    #[arg(long)]
    hosts: PathBuf,
    /// This host's name in the hosts file.
    #[arg(long)]
    host: String,
    /// The swarm's name [default: the scenario's `name`].
    #[arg(long)]
    swarm: Option<String>,
    /// Wait for agents started here by someone else instead of starting them.
    #[arg(long)]
    join: bool,
    /// The agent binary (default: `agent` beside this binary).
    #[arg(long, env = "GROUNDING_SWARM_AGENT")]
    agent_bin: Option<PathBuf>,
    /// Seconds to wait for the coordinator's host, then for this host's agents.
    #[arg(long, default_value_t = 30.0)]
    join_timeout: f64,
    /// A directory with `ca.pem`, `<host>.pem` and `<host>.key`
    /// (`scripts/tls-credentials.sh` makes them): TLS with mutual
    /// certificates (the hosts file's endpoints then say tls/).
    #[arg(long, env = "GROUNDING_SWARM_TLS_DIR")]
    tls_dir: Option<PathBuf>,
    /// Write what this bridge did over the steps (frames, bytes, CPU) to this
    /// file as JSON when the run completes.
    #[arg(long)]
    stats: Option<PathBuf>,
    /// The coordinator paces its clock (it says so to the bridge it starts):
    /// the hub sleeps through most of each period instead of spinning.
    #[arg(long)]
    paced: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // zenoh warns of what this project chose (no gossip: the star needs none;
    // no name check: hosts are IP addresses); a TLS peer refused for want of
    // a certificate is logged.
    agent::cli::init_stderr_logging_with(
        "warn,zenoh=error,zenoh_link_tls=error,zenoh_link_tls::unicast=debug",
    );
    let signal = match agent::cli::stop_signals() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("bridge: error: {e}");
            return ExitCode::from(1);
        }
    };
    match run(&cli, &signal) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Usage(e)) => {
            eprintln!("bridge: error: {e}");
            ExitCode::from(2)
        }
        Err(Failure::Run(e)) => {
            eprintln!("bridge: host {}: error: {e}", cli.host);
            ExitCode::from(1)
        }
    }
}

enum Failure {
    Usage(String),
    Run(BridgeError),
}

impl From<BridgeError> for Failure {
    fn from(e: BridgeError) -> Failure {
        Failure::Run(e)
    }
}

fn run(cli: &Cli, signal: &AtomicUsize) -> Result<(), Failure> {
    let (ls, plan) = runtime::commands::load_plan(Some(&cli.scenario), &[])
        .map_err(|e| Failure::Usage(e.to_string()))?;
    let text = std::fs::read_to_string(&cli.hosts)
        .map_err(|e| Failure::Usage(format!("{}: {e}", cli.hosts.display())))?;
    let layout = Layout::parse(&text, plan.n())
        .map_err(|e| Failure::Usage(format!("{}: {e}", cli.hosts.display())))?;
    let me = layout.host(&cli.host).ok_or_else(|| {
        Failure::Usage(format!(
            "{}: no host {:?} (its hosts: {})",
            cli.hosts.display(),
            cli.host,
            layout
                .hosts
                .iter()
                .map(|h| h.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ))
    })?;
    let swarm = cli.swarm.clone().unwrap_or_else(|| plan.name.clone());
    agent::protocol::check_swarm_name(&swarm).map_err(|e| Failure::Usage(e.to_string()))?;
    let join_timeout =
        agent::cli::seconds("--join-timeout", cli.join_timeout).map_err(Failure::Usage)?;
    let tls = match &cli.tls_dir {
        Some(dir) => {
            let file = |name: String| {
                let p = dir.join(&name);
                if p.is_file() {
                    Ok(p)
                } else {
                    Err(Failure::Usage(format!(
                        "--tls-dir: {} is missing",
                        p.display()
                    )))
                }
            };
            Some(Tls {
                ca: file("ca.pem".into())?,
                certificate: file(format!("{}.pem", cli.host))?,
                key: file(format!("{}.key", cli.host))?,
            })
        }
        None => None,
    };
    let wants_tls = layout.hosts.iter().any(|h| h.endpoint.protocol == "tls");
    if wants_tls != tls.is_some() {
        return Err(Failure::Usage(if wants_tls {
            "the hosts file's endpoints say tls/: give --tls-dir with the credentials".into()
        } else {
            "--tls-dir needs tls/ endpoints in the hosts file".into()
        }));
    }
    let cx = Context {
        layout: &layout,
        me,
        swarm: &swarm,
        hash: layout.hash(ls.text.as_bytes()),
        dim: plan.dim(),
    };
    let link = Zenoh::open(&layout, me, &swarm, tls.as_ref()).map_err(BridgeError::from)?;
    tracing::info!(host = %cli.host, swarm, hub = me == layout.coordinator, "bridge up");
    let stats = if me == layout.coordinator {
        hub::run(&cx, &link, cli.paced, signal)?
    } else {
        let bin = if cli.join {
            None
        } else {
            Some(match &cli.agent_bin {
                Some(p) => p.clone(),
                None => std::env::current_exe()
                    .map_err(|e| Failure::Usage(format!("cannot locate this binary: {e}")))?
                    .with_file_name(format!("agent{}", std::env::consts::EXE_SUFFIX)),
            })
        };
        remote::run(&cx, &link, &remote::Agents { bin, join_timeout }, signal)?
    };
    if let Some(file) = &cli.stats {
        let text = serde_json::to_string_pretty(&stats)
            .map_err(|e| Failure::Usage(format!("--stats: {e}")))?;
        std::fs::write(file, text + "\n")
            .map_err(|e| Failure::Usage(format!("--stats {}: {e}", file.display())))?;
    }
    Ok(())
}

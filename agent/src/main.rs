//! `agent`: one consensus agent. Glue only: flags, logging, signals, exit code.

use clap::Parser;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "agent",
    version,
    about = "One agent of a grounding-swarm consensus network"
)]
struct Cli {
    /// Swarm to join.
    #[arg(long)]
    swarm: String,
    /// This agent's id (0-based).
    #[arg(long)]
    id: usize,
    /// Seconds to wait for the swarm's coordinator.
    #[arg(long, default_value_t = 10.0)]
    join_timeout: f64,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .init();
    if !(cli.join_timeout.is_finite() && cli.join_timeout >= 0.0) {
        eprintln!("agent: error: --join-timeout must be a non-negative number of seconds");
        return ExitCode::from(2);
    }
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        if let Err(e) = signal_hook::flag::register(sig, Arc::clone(&stop)) {
            eprintln!("agent: error: installing the signal handler: {e}");
            return ExitCode::from(1);
        }
    }
    let opts = agent::process::AgentOptions {
        swarm: cli.swarm,
        id: cli.id,
        join_timeout: Duration::from_secs_f64(cli.join_timeout),
    };
    match agent::process::run(&opts, &stop) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("agent: error: {e}");
            match e {
                agent::process::AgentError::Protocol(_)
                | agent::process::AgentError::IdOutOfRange { .. } => ExitCode::from(2),
                agent::process::AgentError::Terminated { .. } => ExitCode::from(143),
                _ => ExitCode::from(1),
            }
        }
    }
}

//! `agent`: one consensus agent. Glue only: flags, logging, signals, exit code.

use clap::Parser;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

#[derive(Parser)]
#[command(
    name = "agent",
    version,
    about = "One agent of a grounding-swarm consensus network",
    after_help = "Example:\n  agent --swarm demo --id 3"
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
    agent::cli::init_stderr_logging();
    let join_timeout = match agent::cli::seconds("--join-timeout", cli.join_timeout) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("agent: error: {e}");
            return ExitCode::from(2);
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    // SIGHUP (a closed terminal) stops a run as SIGTERM does: in order.
    for sig in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        if let Err(e) = signal_hook::flag::register(sig, Arc::clone(&stop)) {
            eprintln!("agent: error: installing the signal handler: {e}");
            return ExitCode::from(1);
        }
    }
    let opts = agent::process::AgentOptions {
        swarm: cli.swarm,
        id: cli.id,
        join_timeout,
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

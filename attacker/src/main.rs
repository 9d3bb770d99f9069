//! `attacker`: grounds agents of a running swarm. Glue only: flags, output, exit
//! codes (0 injected, 1 failure, 2 bad input — including "no such swarm").

use attacker::cli::Cli;
use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = Cli::parse();
    agent::cli::init_stderr_logging();
    let join_timeout = match agent::cli::seconds("--join-timeout", cli.join_timeout) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("attacker: error: {e}");
            return ExitCode::from(2);
        }
    };
    let attack = match cli.attack() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("attacker: error: {e}");
            return ExitCode::from(2);
        }
    };
    match attacker::inject(&cli.swarm, &attack, join_timeout) {
        Ok(inj) => {
            for w in &inj.resolved.warnings {
                eprintln!("attacker: warning: {w}");
            }
            let when = match inj.swarm_step {
                Some(s) if inj.late => format!(
                    "late: the swarm already issued step {s}; it applies from the next step"
                ),
                Some(s) => format!("the swarm is at step {s}"),
                None => "the swarm has not started".to_string(),
            };
            println!(
                "{} on nodes {:?} from step {} ({when}; order #{} on the attack port)",
                attack.mode.name(),
                inj.resolved.nodes,
                inj.resolved.order.at,
                inj.sequence
            );
            if let Some(c0) = &inj.resolved.steady_state {
                println!("hijacked steady state c0 = (I − (A − BK1))⁻¹ B c1 = {c0:?}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("attacker: error: {e}");
            ExitCode::from(if e.is_bad_input() { 2 } else { 1 })
        }
    }
}

//! `attacker`: grounds agents of a running swarm. Glue only: flags, output, exit
//! codes (0 applied, 1 failure — the port stayed full, the order was not
//! applied —, 2 bad input, including "no such swarm").

use attacker::cli::Cli;
use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = Cli::parse();
    agent::cli::init_stderr_logging();
    let bad = |e: String| {
        eprintln!("attacker: error: {e}");
        ExitCode::from(2)
    };
    let join = match agent::cli::seconds("--join-timeout", cli.join_timeout) {
        Ok(d) => d,
        Err(e) => return bad(e),
    };
    let appear = match agent::cli::seconds("--wait-for-swarm", cli.wait_for_swarm) {
        Ok(d) => d,
        Err(e) => return bad(e),
    };
    let attack = match cli.attack() {
        Ok(a) => a,
        Err(e) => return bad(e),
    };
    match attacker::inject(&cli.swarm, &attack, attacker::Patience { appear, join }) {
        Ok(inj) => {
            for w in &inj.resolved.warnings {
                eprintln!("attacker: warning: {w}");
            }
            let asked = inj.resolved.order.at;
            let when = match (inj.applied, inj.swarm_step) {
                (None, _) => "queued: the coordinator has not taken it yet; it applies \
                              when taken, and the run's attacks.jsonl records the step"
                    .to_string(),
                (Some(a), _) if a > asked => format!(
                    "late: the swarm had already issued step {asked}, so every target applies it from step {a}"
                ),
                (_, Some(s)) => format!("the swarm is at step {s}"),
                (_, None) => "the swarm has not started".to_string(),
            };
            println!(
                "{} on nodes {:?} from step {} ({when}; order #{} on the attack port)",
                attack.mode.name(),
                inj.resolved.nodes,
                inj.applied.unwrap_or(asked),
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

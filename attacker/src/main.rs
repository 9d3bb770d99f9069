//! `attacker`: grounds agents of a running swarm. Glue only: flags, output, exit
//! codes (0 injected, 1 failure, 2 bad input — including "no such swarm").

use attacker::{RawAttack, RawMode, parse_nodes, parse_rows, parse_vector};
use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "attacker",
    version,
    about = "Inject grounding attacks into a running swarm"
)]
struct Cli {
    /// The swarm to attack.
    #[arg(long)]
    swarm: String,
    /// Target node(s), e.g. "6" or "6,10".
    #[arg(long)]
    node: String,
    /// First step of the attack (x(at+1) is the first state it shapes).
    #[arg(long)]
    at: u64,
    /// Seconds to wait for the swarm to be running.
    #[arg(long, default_value_t = 5.0, global = true)]
    join_timeout: f64,
    #[command(subcommand)]
    mode: Mode,
}

#[derive(Subcommand)]
enum Mode {
    /// Mode 1: x_i(k) = c from step `at` on (c: the state at `at` by default).
    Freeze {
        /// c, e.g. "1.5,0".
        #[arg(long, allow_hyphen_values = true)]
        value: Option<String>,
    },
    /// Mode 2: u_i = 0, x_i(k+1) = Ā x_i(k) (Ā = A by default).
    CutInput {
        /// Ā, rows separated by ';'.
        #[arg(long, allow_hyphen_values = true)]
        abar: Option<String>,
    },
    /// Mode 3: u_i = −K1 x_i + c1.
    Hijack {
        /// K1, e.g. "0.0157,0.1826".
        #[arg(long, allow_hyphen_values = true)]
        k1: String,
        /// c1.
        #[arg(long, allow_hyphen_values = true)]
        c1: f64,
    },
    /// Not a grounding: an additive input w on steps [at, until].
    Disturb {
        /// w.
        #[arg(long, allow_hyphen_values = true)]
        input: f64,
        /// Last disturbed step.
        #[arg(long)]
        until: u64,
    },
    /// End an attack: the agent returns to the consensus law.
    Release,
}

fn raw(cli: &Cli) -> Result<RawAttack, String> {
    let mode = match &cli.mode {
        Mode::Freeze { value } => RawMode::Freeze {
            value: value
                .as_deref()
                .map(|v| parse_vector("--value", v))
                .transpose()?,
        },
        Mode::CutInput { abar } => RawMode::CutInput {
            abar: abar
                .as_deref()
                .map(|v| parse_rows("--abar", v))
                .transpose()?,
        },
        Mode::Hijack { k1, c1 } => RawMode::Hijack {
            k1: parse_vector("--k1", k1)?,
            c1: *c1,
        },
        Mode::Disturb { input, until } => RawMode::Disturb {
            input: *input,
            until: *until,
        },
        Mode::Release => RawMode::Release,
    };
    Ok(RawAttack {
        nodes: parse_nodes(&cli.node)?,
        at: cli.at,
        mode,
    })
}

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
    let attack = match raw(&cli) {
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
                cli.mode_name(),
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

impl Cli {
    fn mode_name(&self) -> &'static str {
        match self.mode {
            Mode::Freeze { .. } => "freeze",
            Mode::CutInput { .. } => "cut-input",
            Mode::Hijack { .. } => "hijack",
            Mode::Disturb { .. } => "disturb",
            Mode::Release => "release",
        }
    }
}

//! The attacker's command line: flags, and the [`law::Attack`] they describe.
//! [`law::Attack::cli_args`] writes this command line for an attack; the tests
//! here parse it back.

use clap::{Parser, Subcommand};
use law::{Attack, AttackMode};

/// `attacker --swarm S --node I --at K MODE [flags]`.
#[derive(Parser, Debug)]
#[command(
    name = "attacker",
    version,
    about = "Inject grounding attacks into a running swarm",
    after_help = "Example:\n  attacker --swarm demo --node 6 --at 50 freeze"
)]
pub struct Cli {
    /// The swarm to attack.
    #[arg(long)]
    pub swarm: String,
    /// Target node(s), e.g. "6" or "6,10".
    #[arg(long)]
    pub node: String,
    /// First step of the attack (x(at+1) is the first state it shapes).
    #[arg(long)]
    pub at: u64,
    /// Seconds to wait for a swarm that is being set up to be ready, and for the
    /// coordinator to take the order.
    #[arg(long, default_value_t = 5.0, global = true)]
    pub join_timeout: f64,
    /// Seconds to wait for the swarm to appear at all (0: a swarm of which
    /// nothing exists is refused at once).
    #[arg(long, default_value_t = 0.0, global = true)]
    pub wait_for_swarm: f64,
    /// The mode.
    #[command(subcommand)]
    pub mode: ModeArgs,
}

/// The mode and its flags, as given.
#[derive(Subcommand, Debug)]
pub enum ModeArgs {
    /// Mode 1: x_i(k) = c from step `at` on (c: the state at `at` by default).
    #[command(
        after_help = "Example:\n  attacker --swarm demo --node 6 --at 50 freeze --value \"1,0\""
    )]
    Freeze {
        /// c, e.g. "1.5,0".
        #[arg(long, allow_hyphen_values = true)]
        value: Option<String>,
    },
    /// Mode 2: u_i = 0, x_i(k+1) = Ā x_i(k) (Ā = A by default).
    #[command(
        after_help = "Example:\n  attacker --swarm demo --node 3 --at 60 cut-input --abar \"1,1;0,1\""
    )]
    CutInput {
        /// Ā, rows separated by ';'.
        #[arg(long, allow_hyphen_values = true)]
        abar: Option<String>,
    },
    /// Mode 3: u_i = −K1 x_i + c1.
    #[command(
        after_help = "Example:\n  attacker --swarm demo --node 3 --at 60 hijack --k1 \"0.0157,0.1826\" --c1 1"
    )]
    Hijack {
        /// K1, e.g. "0.0157,0.1826".
        #[arg(long, allow_hyphen_values = true)]
        k1: String,
        /// c1.
        #[arg(long, allow_hyphen_values = true)]
        c1: f64,
    },
    /// Not a grounding: an additive input w on steps [at, until].
    #[command(
        after_help = "Example:\n  attacker --swarm demo --node 3 --at 10 disturb --input 0.5 --until 20"
    )]
    Disturb {
        /// w.
        #[arg(long, allow_hyphen_values = true)]
        input: f64,
        /// Last disturbed step.
        #[arg(long)]
        until: u64,
    },
    /// End an attack: the agent returns to the consensus law.
    #[command(after_help = "Example:\n  attacker --swarm demo --node 3 --at 90 release")]
    Release,
}

impl Cli {
    /// The attack the flags describe (unchecked against a swarm); an error names
    /// the flag.
    pub fn attack(&self) -> Result<Attack, String> {
        let mode = match &self.mode {
            ModeArgs::Freeze { value } => AttackMode::Freeze {
                value: value
                    .as_deref()
                    .map(|v| parse_vector("--value", v))
                    .transpose()?,
            },
            ModeArgs::CutInput { abar } => AttackMode::CutInput {
                abar: abar
                    .as_deref()
                    .map(|v| parse_rows("--abar", v))
                    .transpose()?,
            },
            ModeArgs::Hijack { k1, c1 } => AttackMode::Hijack {
                k1: parse_vector("--k1", k1)?,
                c1: *c1,
            },
            ModeArgs::Disturb { input, until } => AttackMode::Disturb {
                input: *input,
                until: *until,
            },
            ModeArgs::Release => AttackMode::Release {},
        };
        Ok(Attack {
            nodes: parse_nodes(&self.node)?,
            at: self.at,
            mode,
        })
    }
}

/// Parses "1,2.5" (a vector); an error names the flag.
pub fn parse_vector(flag: &str, text: &str) -> Result<Vec<f64>, String> {
    text.split(',')
        .map(|e| {
            e.trim()
                .parse::<f64>()
                .map_err(|_| format!("{flag}: {:?} is not a number", e.trim()))
        })
        .collect()
}

/// Parses "a,b;c,d" (rows); an error names the flag.
pub fn parse_rows(flag: &str, text: &str) -> Result<Vec<Vec<f64>>, String> {
    text.split(';').map(|r| parse_vector(flag, r)).collect()
}

/// Parses "6,10" (node ids).
pub fn parse_nodes(text: &str) -> Result<Vec<usize>, String> {
    text.split(',')
        .map(|e| {
            e.trim()
                .parse::<usize>()
                .map_err(|_| format!("--node: {:?} is not a node id", e.trim()))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The command line an attack writes parses back into the same attack, bit
    /// for bit (floats in shortest round-trip form), for every mode.
    #[test]
    fn args_round_trip_through_the_command_line() {
        let third = 1.0 / 3.0;
        let attacks = [
            AttackMode::Hijack {
                k1: vec![0.1, third],
                c1: -1e-300,
            },
            AttackMode::Freeze { value: None },
            AttackMode::Freeze {
                value: Some(vec![-2.5, third]),
            },
            AttackMode::CutInput { abar: None },
            AttackMode::CutInput {
                abar: Some(vec![vec![1.07, 1.0], vec![0.0, -third]]),
            },
            AttackMode::Disturb {
                input: -0.75,
                until: 90,
            },
            AttackMode::Release {},
        ]
        .map(|mode| Attack {
            nodes: vec![6, 10],
            at: 50,
            mode,
        });
        for a in attacks {
            let args = a.cli_args();
            let argv = ["attacker", "--swarm", "demo"]
                .into_iter()
                .map(String::from)
                .chain(args.iter().cloned());
            let cli = Cli::try_parse_from(argv).unwrap_or_else(|e| panic!("{args:?}: {e}"));
            assert_eq!(cli.swarm, "demo");
            assert_eq!(cli.attack(), Ok(a.clone()), "{args:?}");
        }
    }

    #[test]
    fn bad_numbers_name_their_flag() {
        let cli = Cli::try_parse_from([
            "attacker", "--swarm", "x", "--node", "1,a", "--at", "5", "release",
        ])
        .unwrap();
        assert!(cli.attack().unwrap_err().contains("--node"));
        let cli = Cli::try_parse_from([
            "attacker", "--swarm", "x", "--node", "1", "--at", "5", "freeze", "--value", "1,zz",
        ])
        .unwrap();
        assert!(cli.attack().unwrap_err().contains("--value"));
    }
}

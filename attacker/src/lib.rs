//! # attacker
//!
//! Grounds agents of a running swarm. An attack is written as a [`RawAttack`] (from
//! the command line or a scenario's `[[attack]]`), checked against the swarm's plan
//! ([`resolve`]: node ids, vector sizes, finiteness), and published on the swarm's
//! fault-injection port (`S/attack`) as one [`agent::protocol::AttackOrder`]. The
//! targeted agents apply it at the step it names; the coordinator is not told.

use agent::dynamics::{Grounding, Order, State};
use agent::protocol::{self, AgentPlan, AttackOrder, MAX_DIM, SwarmInfo, Tick};
use iceoryx2::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};
use thiserror::Error;

use agent::protocol::Ipc;

/// An attack as written, before it is checked against a swarm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "kebab-case", deny_unknown_fields)]
pub enum RawMode {
    /// Mode 1: x_i = c from `at` on (c: the state at `at` when absent).
    Freeze {
        /// c.
        #[serde(default)]
        value: Option<Vec<f64>>,
    },
    /// Mode 2: u_i = 0, x_i(k+1) = Ā x_i(k) (Ā = A when absent).
    CutInput {
        /// Ā, row by row.
        #[serde(default)]
        abar: Option<Vec<Vec<f64>>>,
    },
    /// Mode 3: u_i = −K1 x_i + c1.
    Hijack {
        /// K1.
        k1: Vec<f64>,
        /// c1.
        c1: f64,
    },
    /// An additive input w on steps [at, until].
    Disturb {
        /// w.
        input: f64,
        /// Last disturbed step.
        until: u64,
    },
    /// End an attack.
    Release,
}

/// An attack on one or more nodes.
#[derive(Debug, Clone, PartialEq)]
pub struct RawAttack {
    /// Targets.
    pub nodes: Vec<usize>,
    /// First step.
    pub at: u64,
    /// What.
    pub mode: RawMode,
}

/// Why an attack cannot be made.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum AttackError {
    /// Occurs when the swarm name is invalid.
    #[error(transparent)]
    Protocol(#[from] protocol::ProtocolError),
    /// Occurs when no swarm of that name is running.
    #[error("swarm {swarm:?} is not running (waited {waited:.1} s)")]
    NoSwarm {
        /// Swarm.
        swarm: String,
        /// Seconds waited.
        waited: f64,
    },
    /// Occurs when a node id is not below N, or none is given, or one is repeated.
    #[error("{0}")]
    Nodes(String),
    /// Occurs when a vector or matrix does not fit the state dimension.
    #[error("{what} has {got} entries; the swarm's state dimension needs {want}")]
    Dimension {
        /// Which parameter.
        what: &'static str,
        /// Entries given.
        got: usize,
        /// Entries needed.
        want: usize,
    },
    /// Occurs when a parameter is NaN or infinite.
    #[error("{0} contains NaN or infinity")]
    NotFinite(&'static str),
    /// Occurs when `until` precedes `at`.
    #[error("--until {until} is before --at {at}")]
    UntilBeforeAt {
        /// at.
        at: u64,
        /// until.
        until: u64,
    },
    /// Occurs when an iceoryx2 operation fails.
    #[error("{what}: {detail}")]
    Ipc {
        /// What was attempted.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
}

impl AttackError {
    /// Whether the error is the user's input (exit 2) rather than a failure.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, AttackError::Ipc { .. })
    }
}

fn ipc<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> AttackError {
    let what = what.into();
    move |e| AttackError::Ipc {
        what,
        detail: format!("{e:?}"),
    }
}

fn vector(what: &'static str, v: &[f64], dim: usize) -> Result<State, AttackError> {
    if v.len() != dim {
        return Err(AttackError::Dimension {
            what,
            got: v.len(),
            want: dim,
        });
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(AttackError::NotFinite(what));
    }
    let mut s = [0.0; MAX_DIM];
    s[..dim].copy_from_slice(v);
    Ok(s)
}

/// What the attack does, checked against the swarm: N agents of dimension `dim`
/// with dynamics (A, B). Warnings (not errors) are returned beside the order.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    /// The order.
    pub order: Order,
    /// Targets, ascending.
    pub nodes: Vec<usize>,
    /// Warnings for the user (e.g. A − BK1 not Schur).
    pub warnings: Vec<String>,
    /// Hijack: the set point c0 = (I − (A − BK1))⁻¹ B c1, when it exists.
    pub steady_state: Option<Vec<f64>>,
}

/// Checks an attack against a swarm's size and dynamics.
pub fn resolve(
    raw: &RawAttack,
    n_agents: usize,
    plan: &AgentPlan,
) -> Result<Resolved, AttackError> {
    let dim = plan.dim as usize;
    let mut nodes = raw.nodes.clone();
    nodes.sort_unstable();
    if nodes.is_empty() {
        return Err(AttackError::Nodes("no node to attack (--node)".into()));
    }
    if let Some(&bad) = nodes.iter().find(|&&v| v >= n_agents) {
        return Err(AttackError::Nodes(format!(
            "node {bad} does not exist: the swarm has {n_agents} agents (ids 0..{n_agents})"
        )));
    }
    if let Some(w) = nodes.windows(2).find(|w| w[0] == w[1]) {
        return Err(AttackError::Nodes(format!("node {} is listed twice", w[0])));
    }
    let mut warnings = Vec::new();
    let mut steady_state = None;
    let what = match &raw.mode {
        RawMode::Freeze { value } => Grounding::Freeze {
            c: value
                .as_deref()
                .map(|v| vector("--value", v, dim))
                .transpose()?,
        },
        RawMode::CutInput { abar } => Grounding::CutInput {
            abar: match abar {
                None => None,
                Some(rows) => {
                    if rows.len() != dim {
                        return Err(AttackError::Dimension {
                            what: "--abar (rows)",
                            got: rows.len(),
                            want: dim,
                        });
                    }
                    let mut m = [0.0; MAX_DIM * MAX_DIM];
                    for (r, row) in rows.iter().enumerate() {
                        let v = vector("--abar (a row)", row, dim)?;
                        m[r * MAX_DIM..r * MAX_DIM + dim].copy_from_slice(&v[..dim]);
                    }
                    Some(m)
                }
            },
        },
        RawMode::Hijack { k1, c1 } => {
            let k1 = vector("--k1", k1, dim)?;
            if !c1.is_finite() {
                return Err(AttackError::NotFinite("--c1"));
            }
            let a = nalgebra::DMatrix::from_fn(dim, dim, |i, j| plan.a[i * MAX_DIM + j]);
            let b = nalgebra::DMatrix::from_column_slice(dim, 1, &plan.b[..dim]);
            let k = nalgebra::DMatrix::from_row_slice(1, dim, &k1[..dim]);
            let closed = &a - &b * &k;
            let rho = topology::linalg::spectral_radius(&closed);
            if rho >= 1.0 {
                warnings.push(format!(
                    "A − BK1 is not Schur (spectral radius {rho:.6}): the hijacked node itself diverges"
                ));
            }
            let i_minus = nalgebra::DMatrix::<f64>::identity(dim, dim) - &closed;
            steady_state = i_minus
                .lu()
                .solve(&(&b * *c1))
                .map(|v| v.iter().copied().collect());
            Grounding::Hijack { k1, c1: *c1 }
        }
        RawMode::Disturb { input, until } => {
            if !input.is_finite() {
                return Err(AttackError::NotFinite("--input"));
            }
            if *until < raw.at {
                return Err(AttackError::UntilBeforeAt {
                    at: raw.at,
                    until: *until,
                });
            }
            Grounding::Disturb {
                w: *input,
                until: *until,
            }
        }
        RawMode::Release => Grounding::Release,
    };
    Ok(Resolved {
        order: Order { at: raw.at, what },
        nodes,
        warnings,
        steady_state,
    })
}

/// The command-line arguments that make the `attacker` binary perform `raw` (how a
/// coordinator hands a scenario's attack to an attacker process). Floats are
/// written in shortest round-trip form, so nothing is lost.
pub fn to_args(swarm: &str, raw: &RawAttack) -> Vec<String> {
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    let nodes: Vec<String> = raw.nodes.iter().map(usize::to_string).collect();
    let mut args = vec![
        "--swarm".to_string(),
        swarm.to_string(),
        "--node".into(),
        nodes.join(","),
        "--at".into(),
        raw.at.to_string(),
    ];
    match &raw.mode {
        RawMode::Freeze { value } => {
            args.push("freeze".into());
            if let Some(v) = value {
                args.extend(["--value".into(), list(v)]);
            }
        }
        RawMode::CutInput { abar } => {
            args.push("cut-input".into());
            if let Some(rows) = abar {
                let m: Vec<String> = rows.iter().map(|r| list(r)).collect();
                args.extend(["--abar".into(), m.join(";")]);
            }
        }
        RawMode::Hijack { k1, c1 } => {
            args.extend([
                "hijack".into(),
                "--k1".into(),
                list(k1),
                "--c1".into(),
                format!("{c1}"),
            ]);
        }
        RawMode::Disturb { input, until } => {
            args.extend([
                "disturb".into(),
                "--input".into(),
                format!("{input}"),
                "--until".into(),
                until.to_string(),
            ]);
        }
        RawMode::Release => args.push("release".into()),
    }
    args
}

/// What an injection did.
#[derive(Debug, Clone, PartialEq)]
pub struct Injection {
    /// The checked attack.
    pub resolved: Resolved,
    /// The last step the swarm had issued when the order went out (None: not started).
    pub swarm_step: Option<u64>,
    /// Whether the order named a step already passed (it applies from the next step).
    pub late: bool,
    /// The order's sequence number on the swarm's attack port.
    pub sequence: u64,
}

/// Slice of the wait for a swarm to appear.
const POLL: Duration = Duration::from_millis(20);
/// How long to wait for another attacker to release the attack port's writer.
const WRITER_PATIENCE: Duration = Duration::from_secs(5);

/// Joins swarm `swarm`, checks the attack against its plan, and publishes it.
pub fn inject(
    swarm: &str,
    raw: &RawAttack,
    join_timeout: Duration,
) -> Result<Injection, AttackError> {
    let cfg = protocol::swarm_config(swarm)?;
    let start = Instant::now();
    let no_swarm = |start: Instant| AttackError::NoSwarm {
        swarm: swarm.to_string(),
        waited: start.elapsed().as_secs_f64(),
    };
    while !std::path::Path::new(&protocol::swarm_root(swarm)).is_dir() {
        if start.elapsed() >= join_timeout {
            return Err(no_swarm(start));
        }
        std::thread::sleep(POLL);
    }
    let name =
        NodeName::new(&format!("attacker-{}", std::process::id())).map_err(ipc("node name"))?;
    let node = NodeBuilder::new()
        .name(&name)
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(ipc("creating the attacker's node"))?;
    let plan_svc = loop {
        match node
            .service_builder(&protocol::plan_service(swarm)?)
            .blackboard_opener::<u64>()
            .max_readers(1)
            .max_nodes(1)
            .open()
        {
            Ok(s) => break s,
            Err(_) if start.elapsed() < join_timeout => std::thread::sleep(POLL),
            Err(_) => return Err(no_swarm(start)),
        }
    };
    let reader = plan_svc
        .reader_builder()
        .create()
        .map_err(ipc("plan reader"))?;
    let info = reader
        .entry::<SwarmInfo>(&protocol::INFO_KEY)
        .map_err(ipc("plan info"))?;
    while info.get().ready == 0 {
        if start.elapsed() >= join_timeout {
            return Err(no_swarm(start));
        }
        std::thread::sleep(POLL);
    }
    let n = info.get().n_agents as usize;
    // Every agent shares the dynamics; the first target's plan gives them (an id
    // out of range is reported by `resolve` before it is looked up).
    let probe = raw.nodes.iter().copied().find(|&v| v < n).unwrap_or(0);
    let plan = *reader
        .entry::<AgentPlan>(&(probe as u64))
        .map_err(ipc("agent plan"))?
        .get();
    let resolved = resolve(raw, n, &plan)?;
    let tick = *node
        .service_builder(&protocol::control_service(swarm)?)
        .blackboard_opener::<u64>()
        .max_readers(1)
        .max_nodes(1)
        .open()
        .map_err(ipc("opening the control board"))?
        .reader_builder()
        .create()
        .map_err(ipc("control reader"))?
        .entry::<Tick>(&protocol::TICK_KEY)
        .map_err(ipc("tick entry"))?
        .get();
    let swarm_step = (tick.command == protocol::Command::RUN).then_some(tick.step);
    let board = node
        .service_builder(&protocol::attack_service(swarm)?)
        .blackboard_opener::<u64>()
        .max_readers(1)
        .max_nodes(1)
        .open()
        .map_err(ipc("opening the attack port"))?;
    let count_reader = board
        .reader_builder()
        .create()
        .map_err(ipc("attack count reader"))?
        .entry::<u64>(&protocol::ATTACK_COUNT_KEY)
        .map_err(ipc("attack count"))?;
    // One writer at a time: another attacker holding it makes us wait our turn.
    let writer = loop {
        match board.writer_builder().create() {
            Ok(w) => break w,
            Err(_) if start.elapsed() < join_timeout + WRITER_PATIENCE => std::thread::sleep(POLL),
            Err(e) => return Err(ipc("taking the attack port's writer")(e)),
        }
    };
    let count = *count_reader.get();
    let slot = count % protocol::ATTACK_SLOTS as u64;
    writer
        .entry::<AttackOrder>(&slot)
        .map_err(ipc("attack slot"))?
        .update_with_copy(AttackOrder::new(&resolved.nodes, &resolved.order));
    // The count last: an agent that sees it finds the order already written.
    writer
        .entry::<u64>(&protocol::ATTACK_COUNT_KEY)
        .map_err(ipc("attack count writer"))?
        .update_with_copy(count + 1);
    drop(writer);
    Ok(Injection {
        late: swarm_step.is_some_and(|s| s >= resolved.order.at),
        swarm_step,
        sequence: count,
        resolved,
    })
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

    fn plan2() -> AgentPlan {
        let mut p = AgentPlan::EMPTY;
        p.dim = 2;
        p.a[0] = 1.0;
        p.a[1] = 1.0;
        p.a[MAX_DIM + 1] = 1.0;
        p.b[1] = 1.0;
        p
    }

    fn raw(mode: RawMode) -> RawAttack {
        RawAttack {
            nodes: vec![6],
            at: 50,
            mode,
        }
    }

    #[test]
    fn checks_nodes_and_sizes() {
        let p = plan2();
        assert!(resolve(&raw(RawMode::Release), 20, &p).is_ok());
        let e = resolve(
            &RawAttack {
                nodes: vec![20],
                ..raw(RawMode::Release)
            },
            20,
            &p,
        )
        .unwrap_err();
        assert!(e.to_string().contains("node 20 does not exist"), "{e}");
        assert!(
            resolve(
                &RawAttack {
                    nodes: vec![3, 3],
                    ..raw(RawMode::Release)
                },
                20,
                &p
            )
            .is_err()
        );
        assert!(
            resolve(
                &RawAttack {
                    nodes: vec![],
                    ..raw(RawMode::Release)
                },
                20,
                &p
            )
            .is_err()
        );
        let e = resolve(
            &raw(RawMode::Freeze {
                value: Some(vec![1.0]),
            }),
            20,
            &p,
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                AttackError::Dimension {
                    got: 1,
                    want: 2,
                    ..
                }
            ),
            "{e}"
        );
        let e = resolve(
            &raw(RawMode::Freeze {
                value: Some(vec![1.0, f64::NAN]),
            }),
            20,
            &p,
        )
        .unwrap_err();
        assert!(matches!(e, AttackError::NotFinite(_)));
        let e = resolve(
            &raw(RawMode::Disturb {
                input: 1.0,
                until: 10,
            }),
            20,
            &p,
        )
        .unwrap_err();
        assert!(matches!(e, AttackError::UntilBeforeAt { .. }));
        let e = resolve(
            &raw(RawMode::CutInput {
                abar: Some(vec![vec![1.0, 0.0]]),
            }),
            20,
            &p,
        )
        .unwrap_err();
        assert!(matches!(e, AttackError::Dimension { .. }));
    }

    #[test]
    fn hijack_reports_the_set_point_and_warns_when_unstable() {
        let p = plan2();
        // Section 6.1's lead vehicle: K1 = K, c1 = 1 → c0 = [1/k1, 0].
        let r = resolve(
            &raw(RawMode::Hijack {
                k1: vec![0.0157, 0.1826],
                c1: 1.0,
            }),
            20,
            &p,
        )
        .unwrap();
        assert!(r.warnings.is_empty());
        let c0 = r.steady_state.unwrap();
        assert!(
            (c0[0] - 1.0 / 0.0157).abs() < 1e-9 && c0[1].abs() < 1e-12,
            "{c0:?}"
        );
        let r = resolve(
            &raw(RawMode::Hijack {
                k1: vec![-1.0, 0.0],
                c1: 1.0,
            }),
            20,
            &p,
        )
        .unwrap();
        assert!(r.warnings[0].contains("not Schur"));
    }

    #[test]
    fn args_round_trip_through_the_order() {
        let a = RawAttack {
            nodes: vec![6, 10],
            at: 50,
            mode: RawMode::Hijack {
                k1: vec![0.1, 1.0 / 3.0],
                c1: 1.0,
            },
        };
        let args = to_args("demo", &a);
        assert_eq!(
            args[..6],
            ["--swarm", "demo", "--node", "6,10", "--at", "50"]
        );
        assert!(args.contains(&format!("{},{}", 0.1, 1.0 / 3.0)));
    }
}

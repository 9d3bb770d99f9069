//! A grounding attack, in its three stages, in this one file:
//!
//! 1. [`AttackMode`] / [`Attack`]: as a user writes it — a scenario's `[[attack]]`
//!    (the same field names, parsed by serde), the attacker's command line
//!    ([`Attack::cli_args`] is its inverse), `summary.json`'s `attacks`. Its
//!    [`name`](AttackMode::name) and [`effect`](AttackMode::effect) (does it ground?)
//!    are said here and nowhere else.
//! 2. [`Order`] / [`Grounding`]: checked against a swarm ([`Attack::resolve`]:
//!    ids, sizes, finiteness) into fixed-size values, defaults not yet taken
//!    (a freeze without a value freezes the state held when it takes effect).
//! 3. [`Mode`]: the law an agent follows at a step, from its [`Schedule`] of
//!    orders, and [`step_mode`], how each mode computes the next state.
//!
//! A new grounding mode is a variant in each stage here (and its arithmetic in
//! [`step_mode`]), its wire code in the agent's protocol, and its flags in the
//! attacker's command line: three files.

use crate::step::{Law, affine};
use crate::{Block, MAX_DIM, State};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// An attack mode as written, before it is checked against a swarm. Serialized
/// with its name under `mode` and its parameters beside it, as a scenario's
/// `[[attack]]` lists them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "kebab-case", deny_unknown_fields)]
pub enum AttackMode {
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
    /// Not a grounding: an additive input w on steps [at, until].
    Disturb {
        /// w.
        input: f64,
        /// Last disturbed step.
        until: u64,
    },
    /// End an attack: back to the consensus law. (A struct variant with no
    /// field, not a unit one: serde ignores extra keys beside a unit variant of
    /// a tagged enum, and a stray `k1` must be refused here too.)
    Release {},
}

/// What an attack mode does to the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Effect {
    /// The agent stops listening: it becomes a leader (the paper's grounding).
    Grounds,
    /// The agent keeps the law and adds an input: a disturbance, not a grounding.
    Disturbs,
    /// The agent returns to the law.
    Releases,
}

impl AttackMode {
    /// Every mode's name, as scenarios and the attacker's subcommands spell it.
    pub const NAMES: [&'static str; 5] = ["freeze", "cut-input", "hijack", "disturb", "release"];

    /// The mode's name, as scenarios and the attacker's subcommands spell it.
    pub fn name(&self) -> &'static str {
        match self {
            AttackMode::Freeze { .. } => "freeze",
            AttackMode::CutInput { .. } => "cut-input",
            AttackMode::Hijack { .. } => "hijack",
            AttackMode::Disturb { .. } => "disturb",
            AttackMode::Release {} => "release",
        }
    }

    /// What the mode does.
    pub fn effect(&self) -> Effect {
        match self {
            AttackMode::Freeze { .. } | AttackMode::CutInput { .. } | AttackMode::Hijack { .. } => {
                Effect::Grounds
            }
            AttackMode::Disturb { .. } => Effect::Disturbs,
            AttackMode::Release {} => Effect::Releases,
        }
    }

    /// Whether the mode grounds its targets (turns them into leaders).
    pub fn grounds(&self) -> bool {
        self.effect() == Effect::Grounds
    }
}

/// An attack on one or more nodes, as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attack {
    /// Targets.
    pub nodes: Vec<usize>,
    /// First step.
    pub at: u64,
    /// What.
    pub mode: AttackMode,
}

/// Why an attack does not fit a swarm.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum AttackError {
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
    /// Occurs when a parameter is finite but so large that one step of its effect
    /// leaves [`STATE_LIMIT`]: the states would overflow the disagreement D(k).
    #[error(
        "{what} is too large: it puts {effect:.1e} into one step's state, beyond the limit {STATE_LIMIT:e} (larger states overflow the disagreement D(k))"
    )]
    TooLarge {
        /// Which parameter.
        what: &'static str,
        /// Its effect on one step (its magnitude times its coupling into a state).
        effect: f64,
    },
    /// Occurs when `until` precedes `at`.
    #[error("--until {until} is before --at {at}")]
    UntilBeforeAt {
        /// at.
        at: u64,
        /// until.
        until: u64,
    },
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

/// The largest state magnitude an attack may inject into one step. D(k) sums
/// squared deviations over up to [`crate::MAX_AGENTS`] agents and [`MAX_DIM`]
/// components; states beyond about 1e152 make it overflow, so an attack whose
/// one-step effect exceeds this cannot leave the run finite, and is refused.
pub const STATE_LIMIT: f64 = 1e150;

/// ‖v‖∞ of the first `dim` entries.
fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m: f64, x| m.max(x.abs()))
}

/// Refuses a parameter whose effect on one step (magnitude × coupling) leaves
/// [`STATE_LIMIT`]; the product is formed so that it cannot overflow itself.
fn bounded(what: &'static str, magnitude: f64, coupling: f64) -> Result<(), AttackError> {
    let coupling = coupling.max(1.0);
    if magnitude > STATE_LIMIT / coupling {
        return Err(AttackError::TooLarge {
            what,
            effect: magnitude * coupling,
        });
    }
    Ok(())
}

/// An attack checked against a swarm. Warnings (not errors) come beside the order.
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

impl Attack {
    /// Checks the attack against a swarm of `n_agents` agents following `law`
    /// (its dimension, A, B and K), whose largest degree is `max_degree`: ids,
    /// sizes, finiteness, and that no value's one-step effect leaves
    /// [`STATE_LIMIT`] (a frozen value reaches each neighbour through BK, up to
    /// `max_degree` times; c1 and w through B; K1 and Ā multiply the state).
    pub fn resolve(
        &self,
        n_agents: usize,
        max_degree: usize,
        law: &Law,
    ) -> Result<Resolved, AttackError> {
        let dim = law.dim;
        let b_norm = max_abs(&law.b[..dim]);
        let mut nodes = self.nodes.clone();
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
        let what = match &self.mode {
            AttackMode::Freeze { value } => {
                let c = value
                    .as_deref()
                    .map(|v| vector("--value", v, dim))
                    .transpose()?;
                if let Some(c) = &c {
                    let bk = b_norm * law.k[..dim].iter().map(|x| x.abs()).sum::<f64>();
                    bounded("--value", max_abs(&c[..dim]), bk * max_degree as f64)?;
                }
                Grounding::Freeze { c }
            }
            AttackMode::CutInput { abar } => Grounding::CutInput {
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
                            let sum: f64 = v[..dim].iter().map(|x| x.abs()).sum();
                            bounded("--abar", sum, 1.0)?;
                            m[r * MAX_DIM..r * MAX_DIM + dim].copy_from_slice(&v[..dim]);
                        }
                        Some(m)
                    }
                },
            },
            AttackMode::Hijack { k1, c1 } => {
                let k1 = vector("--k1", k1, dim)?;
                if !c1.is_finite() {
                    return Err(AttackError::NotFinite("--c1"));
                }
                bounded("--k1", k1[..dim].iter().map(|x| x.abs()).sum(), b_norm)?;
                bounded("--c1", c1.abs(), b_norm)?;
                let a = nalgebra::DMatrix::from_fn(dim, dim, |i, j| law.a[i * MAX_DIM + j]);
                let b = nalgebra::DMatrix::from_column_slice(dim, 1, &law.b[..dim]);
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
            AttackMode::Disturb { input, until } => {
                if !input.is_finite() {
                    return Err(AttackError::NotFinite("--input"));
                }
                bounded("--input", input.abs(), b_norm)?;
                if *until < self.at {
                    return Err(AttackError::UntilBeforeAt {
                        at: self.at,
                        until: *until,
                    });
                }
                Grounding::Disturb {
                    w: *input,
                    until: *until,
                }
            }
            AttackMode::Release {} => Grounding::Release,
        };
        Ok(Resolved {
            order: Order { at: self.at, what },
            nodes,
            warnings,
            steady_state,
        })
    }

    /// The `attacker` command line (after `--swarm S`) that performs this attack:
    /// how a coordinator hands a scenario's attack to an attacker process. Floats
    /// are written in shortest round-trip form, so nothing is lost.
    pub fn cli_args(&self) -> Vec<String> {
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x}"))
                .collect::<Vec<_>>()
                .join(",")
        };
        let nodes: Vec<String> = self.nodes.iter().map(usize::to_string).collect();
        let mut args = vec![
            "--node".to_string(),
            nodes.join(","),
            "--at".into(),
            self.at.to_string(),
            self.mode.name().to_string(),
        ];
        match &self.mode {
            AttackMode::Freeze { value } => {
                if let Some(v) = value {
                    args.extend(["--value".into(), list(v)]);
                }
            }
            AttackMode::CutInput { abar } => {
                if let Some(rows) = abar {
                    let m: Vec<String> = rows.iter().map(|r| list(r)).collect();
                    args.extend(["--abar".into(), m.join(";")]);
                }
            }
            AttackMode::Hijack { k1, c1 } => {
                args.extend(["--k1".into(), list(k1), "--c1".into(), format!("{c1}")]);
            }
            AttackMode::Disturb { input, until } => {
                args.extend([
                    "--input".into(),
                    format!("{input}"),
                    "--until".into(),
                    until.to_string(),
                ]);
            }
            AttackMode::Release {} => {}
        }
        args
    }
}

/// How an agent computes its next state: the consensus law, or one of the paper's
/// grounding modes (section 2.2), or the law plus a disturbance (section 6.1).
// Fixed-size and Copy on purpose: no heap in the step loop; Ā is the large variant.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// Eqs. (1), (2).
    Law,
    /// Mode 1: x_i(k) = c from the attack on (the state published for k0 + 1 and
    /// after is `c`; with c = x_i(k0), the state simply stops).
    Freeze {
        /// The frozen value.
        c: State,
    },
    /// Mode 2: u_i = 0, x_i(k+1) = Ā x_i(k).
    CutInput {
        /// Ā, row-major MAX_DIM×MAX_DIM block (A by default).
        abar: Block,
    },
    /// Mode 3: u_i = −K1 x_i + c1, so x_i(k+1) = (A − BK1) x_i(k) + B c1.
    Hijack {
        /// K1.
        k1: State,
        /// c1.
        c1: f64,
    },
    /// Not a grounding: the consensus law plus an additive input w.
    Disturb {
        /// w.
        w: f64,
    },
}

/// One step of agent i in `mode`. `Mode::Law` is exactly [`step`]: the same
/// operations in the same order, so an unattacked agent's bits do not depend on
/// which function computed them.
pub fn step_mode<'a>(
    law: &Law,
    mode: &Mode,
    x: &State,
    h: &State,
    neighbors: impl Iterator<Item = (&'a State, &'a State)>,
) -> State {
    step_mode_read(law, mode, x, x, h, neighbors)
}

/// [`step_mode`] for an agent whose controller reads `read` for its own state
/// (its noisy measurement, [`crate::noise`]) while its dynamics advance the
/// state `x` itself. With `read` = `x`, the same operations as [`step_mode`].
pub fn step_mode_read<'a>(
    law: &Law,
    mode: &Mode,
    x: &State,
    read: &State,
    h: &State,
    neighbors: impl Iterator<Item = (&'a State, &'a State)>,
) -> State {
    step_mode_input(law, mode, x, read, h, neighbors).0
}

/// [`step_mode_read`] with the consensus input the law computed on the way,
/// where the mode computes it (the law's and a disturbance's; none for a
/// grounding): a detector that needs both pays for the sum once.
pub fn step_mode_input<'a>(
    law: &Law,
    mode: &Mode,
    x: &State,
    read: &State,
    h: &State,
    neighbors: impl Iterator<Item = (&'a State, &'a State)>,
) -> (State, Option<f64>) {
    match mode {
        // step(): the input, then the advance.
        Mode::Law => {
            let u = law.input(read, h, neighbors);
            (law.advance(x, u), Some(u))
        }
        Mode::Freeze { c } => (*c, None),
        Mode::CutInput { abar } => (affine(abar, &law.b, x, 0.0, law.dim), None),
        Mode::Hijack { k1, c1 } => {
            // u = −K1 x + c1, then x⁺ = A x + B u: the law's own advance, so the
            // grounded agent's arithmetic matches the paper's (A − BK1) x + B c1.
            let mut kx = 0.0;
            for c in 0..law.dim {
                kx += k1[c] * read[c];
            }
            (law.advance(x, -kx + c1), None)
        }
        Mode::Disturb { w } => {
            let u = law.input(read, h, neighbors);
            (law.advance(x, u + w), Some(u))
        }
    }
}

#[cfg(test)]
mod mode_tests {
    use super::*;

    use crate::step::step;
    use crate::step::tests::s;

    fn law() -> Law {
        crate::step::tests::law_with(1.07, [0.0476, 0.2036])
    }

    #[test]
    fn law_mode_is_bit_identical_to_step() {
        let l = law();
        let (x, h) = (s(&[0.3, -1.7]), s(&[]));
        let nb = [s(&[1.1, 0.2]), s(&[-0.4, 2.5]), s(&[7.0, -3.0])];
        let z = s(&[]);
        let a = step(&l, &x, &h, nb.iter().map(|v| (v, &z)));
        let b = step_mode(&l, &Mode::Law, &x, &h, nb.iter().map(|v| (v, &z)));
        assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
    }

    #[test]
    fn freeze_and_cut_input_ignore_the_neighbours() {
        let l = law();
        let x = s(&[2.0, 1.0]);
        let z = s(&[]);
        let far = [s(&[100.0, 100.0])];
        let c = s(&[5.0, 0.0]);
        assert_eq!(
            step_mode(&l, &Mode::Freeze { c }, &x, &z, far.iter().map(|v| (v, &z))),
            c
        );
        // Cut input with Ā = A: x⁺ = A x exactly.
        let cut = step_mode(
            &l,
            &Mode::CutInput { abar: l.a },
            &x,
            &z,
            far.iter().map(|v| (v, &z)),
        );
        assert_eq!(cut[0], 1.07 * 2.0 + 1.0 * 1.0);
        assert_eq!(cut[1], 1.0);
    }

    #[test]
    fn hijack_converges_to_the_papers_set_point() {
        // Section 6.1's lead vehicle: A double integrator, K1 = K, c1 = 1:
        // c0 = (I − (A − BK1))⁻¹ B c1 = [c1/k1, 0].
        let mut l = law();
        l.a[0] = 1.0;
        let k1 = s(&[0.0157, 0.1826]);
        let mut x = s(&[3.0, -2.0]);
        let z = s(&[]);
        for _ in 0..5000 {
            x = step_mode(
                &l,
                &Mode::Hijack { k1, c1: 1.0 },
                &x,
                &z,
                std::iter::empty(),
            );
        }
        assert!((x[0] - 1.0 / 0.0157).abs() < 1e-6, "{x:?}");
        assert!(x[1].abs() < 1e-9);
    }

    #[test]
    fn disturbance_adds_to_the_input() {
        let l = law();
        let x = s(&[1.0, 2.0]);
        let z = s(&[]);
        let nb = [s(&[2.0, 2.0])];
        let base = step(&l, &x, &z, nb.iter().map(|v| (v, &z)));
        let dist = step_mode(
            &l,
            &Mode::Disturb { w: 0.5 },
            &x,
            &z,
            nb.iter().map(|v| (v, &z)),
        );
        assert_eq!(dist[0], base[0]);
        assert!((dist[1] - base[1] - 0.5).abs() < 1e-15);
    }
}

/// An attack order checked against a swarm, defaults not yet taken: what travels
/// to the agents.
// Fixed-size and Copy, like `Mode`.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Grounding {
    /// Mode 1; `None` freezes the state the agent holds when the order takes effect.
    Freeze {
        /// c, or the state at k0.
        c: Option<State>,
    },
    /// Mode 2; `None` keeps Ā = A.
    CutInput {
        /// Ā, or A.
        abar: Option<Block>,
    },
    /// Mode 3.
    Hijack {
        /// K1.
        k1: State,
        /// c1.
        c1: f64,
    },
    /// An additive input w on steps [at, until].
    Disturb {
        /// w.
        w: f64,
        /// Last step disturbed.
        until: u64,
    },
    /// Back to the consensus law.
    Release,
}

/// One order for one agent, effective from step `at` (applied when computing
/// x(at + 1) from the states of `at`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Order {
    /// First step it applies to.
    pub at: u64,
    /// What to do.
    pub what: Grounding,
}

impl Order {
    /// The order as a user would write it, for targets `nodes` of a swarm of
    /// state dimension `dim`: the inverse of [`Attack::resolve`] (what a run
    /// directory records of an order that travelled the wire).
    pub fn written(&self, nodes: Vec<usize>, dim: usize) -> Attack {
        let v = |s: &State| s[..dim].to_vec();
        let mode = match &self.what {
            Grounding::Freeze { c } => AttackMode::Freeze {
                value: c.as_ref().map(v),
            },
            Grounding::CutInput { abar } => AttackMode::CutInput {
                abar: abar.as_ref().map(|m| {
                    (0..dim)
                        .map(|r| m[r * MAX_DIM..r * MAX_DIM + dim].to_vec())
                        .collect()
                }),
            },
            Grounding::Hijack { k1, c1 } => AttackMode::Hijack { k1: v(k1), c1: *c1 },
            Grounding::Disturb { w, until } => AttackMode::Disturb {
                input: *w,
                until: *until,
            },
            Grounding::Release => AttackMode::Release {},
        };
        Attack {
            nodes,
            at: self.at,
            mode,
        }
    }
}

/// The orders of one agent, and the mode in force: the one place that says which
/// law an agent follows at step k. The agent process and the reference simulator
/// both step through it, so attacked runs stay bit-equal too.
#[derive(Debug, Clone, Default)]
pub struct Schedule {
    pending: Vec<Order>,
    current: Option<(Mode, Option<u64>)>,
}

impl Schedule {
    /// Adds an order (orders for the same step apply in the order given).
    pub fn push(&mut self, order: Order) {
        // Stable: equal steps keep their arrival order.
        let pos = self.pending.partition_point(|o| o.at <= order.at);
        self.pending.insert(pos, order);
    }

    /// Whether no order is pending or in force.
    pub fn is_idle(&self) -> bool {
        self.pending.is_empty() && self.current.is_none()
    }

    /// The mode for the step from k to k+1, given x_i(k); takes effect every
    /// order with `at ≤ k` and ends a disturbance after its last step.
    pub fn mode_at(&mut self, law: &Law, k: u64, x: &State) -> Mode {
        while self.pending.first().is_some_and(|o| o.at <= k) {
            let o = self.pending.remove(0);
            self.current = match o.what {
                Grounding::Release => None,
                Grounding::Freeze { c } => Some((Mode::Freeze { c: c.unwrap_or(*x) }, None)),
                Grounding::CutInput { abar } => Some((
                    Mode::CutInput {
                        abar: abar.unwrap_or(law.a),
                    },
                    None,
                )),
                Grounding::Hijack { k1, c1 } => Some((Mode::Hijack { k1, c1 }, None)),
                Grounding::Disturb { w, until } => Some((Mode::Disturb { w }, Some(until))),
            };
        }
        if let Some((_, Some(until))) = self.current
            && k > until
        {
            self.current = None;
        }
        self.current.map_or(Mode::Law, |(m, _)| m)
    }
}

#[cfg(test)]
mod schedule_tests {
    use super::*;

    fn law() -> Law {
        let mut a = [0.0; MAX_DIM * MAX_DIM];
        a[0] = 1.0;
        a[MAX_DIM + 1] = 1.0;
        Law {
            dim: 2,
            a,
            b: [0.0; MAX_DIM],
            k: [0.0; MAX_DIM],
        }
    }

    #[test]
    fn orders_take_effect_at_their_step_and_disturbances_end() {
        let l = law();
        let mut s = Schedule::default();
        let x = [1.0, 2.0, 0.0, 0.0, 0.0, 0.0];
        s.push(Order {
            at: 5,
            what: Grounding::Freeze { c: None },
        });
        s.push(Order {
            at: 2,
            what: Grounding::Disturb { w: 1.0, until: 3 },
        });
        assert_eq!(s.mode_at(&l, 1, &x), Mode::Law);
        assert_eq!(s.mode_at(&l, 2, &x), Mode::Disturb { w: 1.0 });
        assert_eq!(s.mode_at(&l, 3, &x), Mode::Disturb { w: 1.0 });
        assert_eq!(s.mode_at(&l, 4, &x), Mode::Law);
        assert_eq!(s.mode_at(&l, 5, &x), Mode::Freeze { c: x });
        // The frozen value is the state at k0, not at later steps.
        assert_eq!(s.mode_at(&l, 6, &[9.0; MAX_DIM]), Mode::Freeze { c: x });
        s.push(Order {
            at: 7,
            what: Grounding::Release,
        });
        assert_eq!(s.mode_at(&l, 7, &x), Mode::Law);
        assert!(s.is_idle());
    }

    #[test]
    fn a_late_order_applies_at_the_next_step() {
        let l = law();
        let mut s = Schedule::default();
        let x = [0.0; MAX_DIM];
        assert_eq!(s.mode_at(&l, 10, &x), Mode::Law);
        s.push(Order {
            at: 3,
            what: Grounding::CutInput { abar: None },
        });
        assert_eq!(s.mode_at(&l, 11, &x), Mode::CutInput { abar: l.a });
    }
}

#[cfg(test)]
mod resolve_tests {
    use super::*;

    /// The paper's double integrator, A = [[1, 1], [0, 1]], B = [0; 1].
    fn law2() -> Law {
        let mut a = [0.0; MAX_DIM * MAX_DIM];
        a[0] = 1.0;
        a[1] = 1.0;
        a[MAX_DIM + 1] = 1.0;
        let mut b = [0.0; MAX_DIM];
        b[1] = 1.0;
        Law {
            dim: 2,
            a,
            b,
            k: [0.0; MAX_DIM],
        }
    }

    fn raw(mode: AttackMode) -> Attack {
        Attack {
            nodes: vec![6],
            at: 50,
            mode,
        }
    }

    #[test]
    fn an_order_is_written_back_as_the_attack_it_came_from() {
        let p = law2();
        for mode in [
            AttackMode::Freeze { value: None },
            AttackMode::Freeze {
                value: Some(vec![1.5, -2.0]),
            },
            AttackMode::CutInput { abar: None },
            AttackMode::CutInput {
                abar: Some(vec![vec![1.0, 0.5], vec![0.0, 0.9]]),
            },
            AttackMode::Hijack {
                k1: vec![0.1, 0.7],
                c1: 0.3,
            },
            AttackMode::Disturb {
                input: 0.25,
                until: 80,
            },
            AttackMode::Release {},
        ] {
            let a = Attack {
                nodes: vec![3, 6],
                at: 50,
                mode,
            };
            let r = a.resolve(20, 6, &p).unwrap();
            assert_eq!(r.order.written(r.nodes.clone(), 2), a);
        }
    }

    #[test]
    fn values_whose_one_step_effect_leaves_the_state_limit_are_refused() {
        let mut p = law2();
        p.k[0] = 0.5;
        p.k[1] = 0.5;
        // A frozen value reaches each of up to 6 neighbours through BK (‖BK‖ = 1).
        let freeze = |c: f64| {
            raw(AttackMode::Freeze {
                value: Some(vec![c, 0.0]),
            })
            .resolve(20, 6, &p)
        };
        assert!(freeze(1e149).is_ok());
        let e = freeze(1e150).unwrap_err();
        assert!(
            matches!(
                e,
                AttackError::TooLarge {
                    what: "--value",
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("6.0e150"), "{e}");
        assert!(freeze(-f64::MAX).is_err());
        let e = raw(AttackMode::Disturb {
            input: 1e200,
            until: 60,
        })
        .resolve(20, 6, &p)
        .unwrap_err();
        assert!(
            matches!(
                e,
                AttackError::TooLarge {
                    what: "--input",
                    ..
                }
            ),
            "{e}"
        );
        let e = raw(AttackMode::Hijack {
            k1: vec![0.0, 1e300],
            c1: 0.0,
        })
        .resolve(20, 6, &p)
        .unwrap_err();
        assert!(
            matches!(e, AttackError::TooLarge { what: "--k1", .. }),
            "{e}"
        );
        let e = raw(AttackMode::Hijack {
            k1: vec![0.0, 0.0],
            c1: 1e151,
        })
        .resolve(20, 6, &p)
        .unwrap_err();
        assert!(
            matches!(e, AttackError::TooLarge { what: "--c1", .. }),
            "{e}"
        );
        let e = raw(AttackMode::CutInput {
            abar: Some(vec![vec![1e300, 0.0], vec![0.0, 1.0]]),
        })
        .resolve(20, 6, &p)
        .unwrap_err();
        assert!(
            matches!(e, AttackError::TooLarge { what: "--abar", .. }),
            "{e}"
        );
        // Large but sane values pass.
        assert!(
            raw(AttackMode::Disturb {
                input: 1e6,
                until: 60
            })
            .resolve(20, 6, &p)
            .is_ok()
        );
    }

    #[test]
    fn checks_nodes_and_sizes() {
        let p = law2();
        assert!(raw(AttackMode::Release {}).resolve(20, 6, &p).is_ok());
        let e = Attack {
            nodes: vec![20],
            ..raw(AttackMode::Release {})
        }
        .resolve(20, 6, &p)
        .unwrap_err();
        assert!(e.to_string().contains("node 20 does not exist"), "{e}");
        let e = Attack {
            nodes: vec![3, 3],
            ..raw(AttackMode::Release {})
        }
        .resolve(20, 6, &p)
        .unwrap_err();
        assert!(e.to_string().contains("node 3 is listed twice"), "{e}");
        let e = Attack {
            nodes: vec![],
            ..raw(AttackMode::Release {})
        }
        .resolve(20, 6, &p)
        .unwrap_err();
        assert!(e.to_string().contains("no node to attack"), "{e}");
        let e = raw(AttackMode::Freeze {
            value: Some(vec![1.0]),
        })
        .resolve(20, 6, &p)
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
        let e = raw(AttackMode::Freeze {
            value: Some(vec![1.0, f64::NAN]),
        })
        .resolve(20, 6, &p)
        .unwrap_err();
        assert!(matches!(e, AttackError::NotFinite(_)));
        let e = raw(AttackMode::Disturb {
            input: 1.0,
            until: 10,
        })
        .resolve(20, 6, &p)
        .unwrap_err();
        assert!(matches!(e, AttackError::UntilBeforeAt { .. }));
        let e = raw(AttackMode::CutInput {
            abar: Some(vec![vec![1.0, 0.0]]),
        })
        .resolve(20, 6, &p)
        .unwrap_err();
        assert!(matches!(e, AttackError::Dimension { .. }));
    }

    #[test]
    fn hijack_reports_the_set_point_and_warns_when_unstable() {
        let p = law2();
        // Section 6.1's lead vehicle: K1 = K, c1 = 1 → c0 = [1/k1, 0].
        let r = raw(AttackMode::Hijack {
            k1: vec![0.0157, 0.1826],
            c1: 1.0,
        })
        .resolve(20, 6, &p)
        .unwrap();
        assert!(r.warnings.is_empty());
        let c0 = r.steady_state.unwrap();
        assert!(
            (c0[0] - 1.0 / 0.0157).abs() < 1e-9 && c0[1].abs() < 1e-12,
            "{c0:?}"
        );
        let r = raw(AttackMode::Hijack {
            k1: vec![-1.0, 0.0],
            c1: 1.0,
        })
        .resolve(20, 6, &p)
        .unwrap();
        assert!(r.warnings[0].contains("not Schur"));
    }

    #[test]
    fn names_and_effects_are_those_serde_writes() {
        let modes = [
            AttackMode::Freeze { value: None },
            AttackMode::CutInput { abar: None },
            AttackMode::Hijack {
                k1: vec![0.1],
                c1: 1.0,
            },
            AttackMode::Disturb {
                input: 1.0,
                until: 3,
            },
            AttackMode::Release {},
        ];
        for (m, name) in modes.iter().zip(AttackMode::NAMES) {
            assert_eq!(m.name(), name);
            let json = serde_json::to_value(m).unwrap();
            assert_eq!(json["mode"], name, "{json}");
            let back: AttackMode = serde_json::from_value(json).unwrap();
            assert_eq!(&back, m);
        }
        let effects: Vec<Effect> = modes.iter().map(AttackMode::effect).collect();
        assert_eq!(
            effects,
            [
                Effect::Grounds,
                Effect::Grounds,
                Effect::Grounds,
                Effect::Disturbs,
                Effect::Releases
            ]
        );
        // A parameter of another mode is refused, naming it — release included.
        for bad in [
            r#"{"mode": "freeze", "k1": [1.0]}"#,
            r#"{"mode": "release", "k1": [1.0]}"#,
        ] {
            let e = serde_json::from_str::<AttackMode>(bad)
                .unwrap_err()
                .to_string();
            assert!(e.contains("k1"), "{bad}: {e}");
        }
        // The optional parameters are written as null when absent, as the
        // summary always wrote them.
        assert_eq!(
            serde_json::to_string(&AttackMode::Freeze { value: None }).unwrap(),
            r#"{"mode":"freeze","value":null}"#
        );
    }
}

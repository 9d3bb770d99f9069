//! The one stepper: the only code that turns (an agent's schedule of orders, the
//! control of a tick) into the agent's next state. The agent process, the
//! reference simulator and the defender's identification each hold one
//! [`AgentStepper`] per agent they compute, so a gain switch, a schedule lookup
//! and the defender's freeze-with-relay happen in the same order everywhere.

use crate::attack::{Mode, Order, Schedule, step_mode_input};
use crate::noise::Noise;
use crate::step::Law;
use crate::{AgentSet, MAX_DIM, State};
use thiserror::Error;

/// What the coordinator tells every agent at a step, beyond "compute step k": the
/// gain in force and the defender's grounding (countermeasure 2b). A tick carries
/// it; the reference simulator and the defender hold it as it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Control {
    /// 0: the plan's K. Each countermeasure that redesigns K increments it; an
    /// agent switches to `gain` at the first step whose control carries it.
    pub gain_epoch: u64,
    /// The gain in force from `gain_epoch` ≥ 1.
    pub gain: State,
    /// Agents the defender has grounded: they publish `relay` instead of
    /// following the law.
    pub grounded: AgentSet,
    /// The identified leader's next state as the coordinator predicts it, so that
    /// the defensively grounded agents and the leader act as one leader.
    pub relay: State,
}

impl Control {
    /// The control before any countermeasure: the plan's gain, nobody grounded.
    pub const INITIAL: Control = Control {
        gain_epoch: 0,
        gain: [0.0; MAX_DIM],
        grounded: AgentSet::EMPTY,
        relay: [0.0; MAX_DIM],
    };
}

impl Default for Control {
    fn default() -> Self {
        Control::INITIAL
    }
}

/// A neighbour as the stepper asks for its state: its position in the agent's
/// neighbour list (the order of the sum) and its id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Neighbor {
    /// Position in [`AgentStepper::neighbors`].
    pub slot: usize,
    /// The neighbour's id.
    pub id: usize,
}

/// Why a stepper cannot be made.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum StepperError {
    /// Occurs when the neighbour ids are not strictly ascending (the order the
    /// consensus law sums them in, which bit-equality depends on).
    #[error("agent {id}: neighbour ids must be strictly ascending, found {found:?}")]
    NeighborOrder {
        /// The agent.
        id: usize,
        /// The list given.
        found: Vec<usize>,
    },
    /// Occurs when an agent lists itself as a neighbour.
    #[error("agent {id} lists itself as a neighbour")]
    SelfLoop {
        /// The agent.
        id: usize,
    },
}

/// One agent's computation: its law (K switches with the control's gain epoch),
/// its offset and its neighbours' (ascending ids: the order of the sum), and the
/// schedule of the orders it has received.
#[derive(Debug, Clone)]
pub struct AgentStepper {
    id: usize,
    law: Law,
    gain_epoch: u64,
    h: State,
    neighbors: Vec<usize>,
    neighbor_h: Vec<State>,
    schedule: Schedule,
    noise: Option<Noise>,
    /// The last state published, with its step and the state it measured: the
    /// step from it reads the same y without drawing v again.
    last_published: Option<(u64, State, State)>,
}

impl AgentStepper {
    /// Agent `id` following `law` with offset `h`; `neighbors` are (id, offset)
    /// pairs in ascending id order.
    pub fn new(
        id: usize,
        law: Law,
        h: State,
        neighbors: impl IntoIterator<Item = (usize, State)>,
    ) -> Result<AgentStepper, StepperError> {
        let (ids, offsets): (Vec<usize>, Vec<State>) = neighbors.into_iter().unzip();
        if !ids.windows(2).all(|w| w[0] < w[1]) {
            return Err(StepperError::NeighborOrder { id, found: ids });
        }
        if ids.contains(&id) {
            return Err(StepperError::SelfLoop { id });
        }
        Ok(AgentStepper {
            id,
            law,
            gain_epoch: 0,
            h,
            neighbors: ids,
            neighbor_h: offsets,
            schedule: Schedule::default(),
            noise: None,
            last_published: None,
        })
    }

    /// This stepper with the run's noise (none: the noise-free law, bit for bit).
    pub fn with_noise(mut self, noise: Option<Noise>) -> AgentStepper {
        self.noise = noise;
        self
    }

    /// What the agent publishes for step k when its state is `x`: y = x + v(k)
    /// under measurement noise, `x` itself without.
    pub fn published(&mut self, k: u64, x: &State) -> State {
        match &self.noise {
            Some(noise) if noise.measurement.is_some() => {
                let y = noise.publish(self.id, k, x);
                self.last_published = Some((k, *x, y));
                y
            }
            _ => *x,
        }
    }

    /// y(k) for state `x`: the one published last, if it was this one.
    fn measured(&self, noise: &Noise, k: u64, x: &State) -> State {
        match &self.last_published {
            Some((at, from, y)) if *at == k && from == x => *y,
            _ => noise.publish(self.id, k, x),
        }
    }

    /// The terms of the law's sum: each neighbour's state (from `state_of`)
    /// with its offset, in ascending id order.
    fn terms<'s, 'a: 's>(
        &'s self,
        state_of: impl Fn(Neighbor) -> &'a State + 's,
    ) -> impl Iterator<Item = (&'s State, &'s State)> + 's {
        self.neighbors.iter().zip(&self.neighbor_h).enumerate().map(
            move |(slot, (&id, h))| -> (&'s State, &'s State) {
                (state_of(Neighbor { slot, id }), h)
            },
        )
    }

    /// The agent's id.
    pub fn id(&self) -> usize {
        self.id
    }

    /// The neighbours' ids, in the order the law sums them.
    pub fn neighbors(&self) -> &[usize] {
        &self.neighbors
    }

    /// The law in force (K is the last control's gain once its epoch is ≥ 1).
    pub fn law(&self) -> &Law {
        &self.law
    }

    /// The gain epoch in force.
    pub fn gain_epoch(&self) -> u64 {
        self.gain_epoch
    }

    /// Takes an order into the schedule (orders for one step apply in the order
    /// received; one whose step has passed applies at the next step computed).
    pub fn push(&mut self, order: Order) {
        self.schedule.push(order);
    }

    /// The consensus input u_i the law computes from x_i = `x` and the
    /// neighbours' states from `state_of`, summed as [`AgentStepper::step`] sums
    /// them under the gain in force: the same bits.
    pub fn law_input<'a>(&self, x: &State, state_of: impl Fn(Neighbor) -> &'a State) -> f64 {
        self.law.input(x, &self.h, self.terms(state_of))
    }

    /// x_i(k+1) from x_i(k) = `x` under `control`: switch to the control's gain on
    /// a new epoch, take the mode from the schedule, follow the relay if the
    /// defender grounds this agent and no attack holds it, and apply the law with the neighbours'
    /// step-k states from `state_of` (what they published), summed in ascending
    /// id order. Under noise the controller reads the agent's own published
    /// state, and the process noise is added to every step but a frozen one.
    pub fn step<'a>(
        &mut self,
        k: u64,
        x: &State,
        control: &Control,
        state_of: impl Fn(Neighbor) -> &'a State,
    ) -> State {
        self.step_input(k, x, control, state_of).0
    }

    /// [`AgentStepper::step`] with the consensus input the law computed on the
    /// way (none where the step is a grounding's): the same bits, the sum paid
    /// for once by a detector that needs both.
    pub fn step_input<'a>(
        &mut self,
        k: u64,
        x: &State,
        control: &Control,
        state_of: impl Fn(Neighbor) -> &'a State,
    ) -> (State, Option<f64>) {
        if control.gain_epoch != self.gain_epoch {
            self.gain_epoch = control.gain_epoch;
            self.law.k = control.gain;
        }
        let mut mode = self.schedule.mode_at(&self.law, k, x);
        if control.grounded.contains(self.id) && matches!(mode, Mode::Law) {
            // Grounded by the defender (countermeasure 2b): follow the leader —
            // unless an attack holds the agent, which then acts as it would
            // anywhere (an attacker that seizes an agent is not stopped by the
            // coordinator's relay; the defender sees it leave the relay at once).
            mode = Mode::Freeze { c: control.relay };
        }
        match &self.noise {
            None => step_mode_input(&self.law, &mode, x, x, &self.h, self.terms(state_of)),
            Some(noise) => {
                let read = self.measured(noise, k, x);
                let (next, u) =
                    step_mode_input(&self.law, &mode, x, &read, &self.h, self.terms(state_of));
                if matches!(mode, Mode::Freeze { .. }) {
                    (next, u)
                } else {
                    (noise.perturb(self.id, k, &next), u)
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attack::{Grounding, step_mode};
    use crate::step::step;

    fn law() -> Law {
        let mut a = [0.0; MAX_DIM * MAX_DIM];
        a[0] = 1.07;
        a[1] = 1.0;
        a[MAX_DIM + 1] = 1.0;
        let mut b = [0.0; MAX_DIM];
        b[1] = 1.0;
        let mut k = [0.0; MAX_DIM];
        k[..2].copy_from_slice(&[0.0476, 0.2036]);
        Law { dim: 2, a, b, k }
    }

    fn s(v: &[f64]) -> State {
        let mut x = [0.0; MAX_DIM];
        x[..v.len()].copy_from_slice(v);
        x
    }

    /// Agent 1 of a path 0 – 1 – 2, with offsets.
    fn middle() -> (AgentStepper, [State; 3], [State; 3]) {
        let xs = [s(&[1.0, -2.0]), s(&[0.5, 0.25]), s(&[-3.0, 1.5])];
        let hs = [s(&[0.1, 0.0]), s(&[0.0, 0.2]), s(&[-0.3, 0.0])];
        let st = AgentStepper::new(1, law(), hs[1], [(0, hs[0]), (2, hs[2])]).unwrap();
        (st, xs, hs)
    }

    #[test]
    fn an_honest_step_is_the_law_bit_for_bit() {
        let (mut st, xs, hs) = middle();
        let got = st.step(0, &xs[1], &Control::INITIAL, |n| &xs[n.id]);
        let want = step(
            &law(),
            &xs[1],
            &hs[1],
            [(&xs[0], &hs[0]), (&xs[2], &hs[2])].into_iter(),
        );
        assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits));
        // By position or by id: the same neighbours.
        let by_slot = [xs[0], xs[2]];
        let again = st.step(0, &xs[1], &Control::INITIAL, |n| &by_slot[n.slot]);
        assert_eq!(again, got);
    }

    #[test]
    fn a_new_epoch_switches_the_gain_and_the_relay_overrides_the_law_not_an_attack() {
        let (mut st, xs, hs) = middle();
        let mut control = Control::INITIAL;
        control.gain_epoch = 1;
        control.gain = s(&[0.01, 0.3]);
        let got = st.step(5, &xs[1], &control, |n| &xs[n.id]);
        let mut switched = law();
        switched.k = control.gain;
        let want = step(
            &switched,
            &xs[1],
            &hs[1],
            [(&xs[0], &hs[0]), (&xs[2], &hs[2])].into_iter(),
        );
        assert_eq!(got, want);
        assert_eq!((st.gain_epoch(), st.law().k), (1, control.gain));
        // Grounded by the defender: the relay, where the agent would follow the law.
        control.grounded = AgentSet::from_ids(&[1]).unwrap();
        control.relay = s(&[9.0, -9.0]);
        assert_eq!(st.step(6, &xs[1], &control, |n| &xs[n.id]), control.relay);
        // An attack on the grounded agent takes it over: the attack's law, not
        // the relay (the defender then sees it leave the relay).
        st.push(Order {
            at: 7,
            what: Grounding::Hijack {
                k1: s(&[1.0, 1.0]),
                c1: 3.0,
            },
        });
        let hijacked = st.step(7, &xs[1], &control, |n| &xs[n.id]);
        let want = step_mode(
            &switched,
            &Mode::Hijack {
                k1: s(&[1.0, 1.0]),
                c1: 3.0,
            },
            &xs[1],
            &hs[1],
            std::iter::empty(),
        );
        assert_eq!(hijacked, want);
        assert_ne!(hijacked, control.relay);
        // Released by the defender: the hijack still in force.
        control.grounded = AgentSet::EMPTY;
        assert_eq!(st.step(8, &xs[1], &control, |n| &xs[n.id]), want);
        assert_eq!(hijacked, want);
    }

    #[test]
    fn neighbours_out_of_order_or_itself_are_refused() {
        let z = [0.0; MAX_DIM];
        assert_eq!(
            AgentStepper::new(1, law(), z, [(2, z), (0, z)]).unwrap_err(),
            StepperError::NeighborOrder {
                id: 1,
                found: vec![2, 0]
            }
        );
        assert!(AgentStepper::new(1, law(), z, [(0, z), (0, z)]).is_err());
        assert_eq!(
            AgentStepper::new(1, law(), z, [(0, z), (1, z)]).unwrap_err(),
            StepperError::SelfLoop { id: 1 }
        );
    }
}

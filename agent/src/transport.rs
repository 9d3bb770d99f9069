//! The agent's only way to the swarm: [`Transport`], a small interface — read the
//! tick, read a neighbour's state, publish its own, arm and wait for a wake-up,
//! take attack orders. The agent's loop ([`crate::process::step_loop`]) is written
//! against it alone, so a different carrier (a per-host bridge in front of the
//! boards, an in-memory swarm in a test) stands in without the agent changing.
//!
//! [`SharedMemory`] is the first implementation: the swarm's iceoryx2 boards
//! ([`crate::protocol`]) and the wake sockets ([`crate::wake`]).

use crate::protocol::{
    self, AttackOrder, ClockReader, Command, IpcError, OrderInbox, StateReader, StateSample,
    StateWriter, Tick, ipc,
};
use crate::wake::{self, WakeListener, WakeNotifier, Woken};
use iceoryx2::prelude::*;
use law::Neighbor;
use std::time::Duration;

/// What the agent's loop needs from the swarm, and nothing more.
pub trait Transport {
    /// The tick the coordinator wrote last. A group leader's transport also
    /// passes a tick it has not seen before on to the followers that sleep for
    /// it (all of them for STOP and ABORT): the wake-up tree is the transport's
    /// business.
    fn tick(&mut self) -> Tick;

    /// What neighbour `n`'s board holds for `step` (the caller checks that
    /// `StateSample::step` is `step`: a wrong one is an error, never used).
    fn neighbor(&self, n: Neighbor, step: u64) -> StateSample;

    /// Publishes this agent's state.
    fn publish(&mut self, sample: StateSample);

    /// Says "this agent is about to block for the tick of `step`", fenced so
    /// that whoever writes that tick next sees it (see [`crate::wake`]). The
    /// caller looks at the tick once more before it [`Transport::wait`]s.
    fn arm(&mut self, step: u64);

    /// Blocks until a wake-up, a signal, or at most [`WAIT_SLICE`].
    fn wait(&mut self) -> Result<(), IpcError>;

    /// Hands the attack orders delivered since the last call, up to the tick's
    /// count `upto` ([`Tick::orders`]), to `take`, oldest first; returns how
    /// many were lost before they could be read (none while the relay keeps
    /// its bound).
    fn orders(&mut self, upto: u64, take: &mut dyn FnMut(AttackOrder)) -> u64;
}

/// Slice of a blocking wait. Every slice costs a wake-up (one `recv`), so an idle
/// swarm of N agents pays N/slice wake-ups per second; 500 ms keeps 200 idle agents
/// near 2 % of one core, and adds at most 0.5 s to noticing a dead coordinator
/// (signals interrupt the wait at once).
pub const WAIT_SLICE: Duration = Duration::from_millis(500);

/// A leader's: its followers' wake sockets and state boards (for their armed
/// entries), in one order.
struct Relay {
    followers: WakeNotifier,
    armed: Vec<StateReader>,
    relayed: (u64, Command),
}

/// The transport over one host's shared memory: the swarm's boards and wake
/// sockets, opened for agent `id` with the plan it read.
pub struct SharedMemory {
    own: StateWriter,
    neighbors: Vec<StateReader>,
    clock: ClockReader,
    wake: WakeListener,
    relay: Option<Relay>,
    attacks: OrderInbox,
}

impl SharedMemory {
    /// Opens agent `id`'s ports on `node` for a swarm of `n` agents: its own state
    /// board (taking its writer), its neighbours' (`neighbors`, in the order the
    /// law sums them), the clock, its wake socket, its followers' if it leads
    /// wake group `group`, and the delivered attack orders.
    pub fn open(
        node: &Node<Ipc>,
        swarm: &str,
        id: usize,
        n: usize,
        neighbors: &[usize],
        leads: Option<usize>,
    ) -> Result<Self, OpenError> {
        let own = StateWriter::open(node, swarm, id).map_err(|e| match e {
            protocol::StateOpenError::Taken => OpenError::Taken,
            protocol::StateOpenError::Ipc(e) => OpenError::Ipc(e),
        })?;
        let neighbors = neighbors
            .iter()
            .map(|&j| StateReader::open(node, swarm, j))
            .collect::<Result<Vec<_>, _>>()?;
        let clock = ClockReader::open(node, swarm)?;
        // Bound before x(0) is published, so the join barrier implies every wake
        // socket exists; the id is ours (we hold its state writer), so a file left
        // by a dead agent of the same id may be replaced.
        let wake = WakeListener::bind(protocol::wake_socket(swarm, id), WAIT_SLICE)
            .map_err(ipc("binding the wake socket"))?;
        let relay = match leads {
            Some(group) => {
                let followers = protocol::group_followers(n, group);
                let armed = followers
                    .iter()
                    .map(|&m| StateReader::open(node, swarm, m))
                    .collect::<Result<Vec<_>, _>>()?;
                let sockets = followers.iter().map(|&m| protocol::wake_socket(swarm, m));
                Some(Relay {
                    followers: WakeNotifier::new(sockets),
                    armed,
                    relayed: (u64::MAX, Command::WAIT),
                })
            }
            None => None,
        };
        // The orders the relay delivers from the fault-injection port.
        let attacks = OrderInbox::open(node, swarm)?;
        Ok(SharedMemory {
            own,
            neighbors,
            clock,
            wake,
            relay,
            attacks,
        })
    }
}

use crate::protocol::Ipc;

/// Why an agent's ports cannot be opened.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OpenError {
    /// Occurs when another process already writes this id's state.
    #[error("the id is taken")]
    Taken,
    /// Occurs when a board or the wake socket cannot be opened.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

impl Transport for SharedMemory {
    fn tick(&mut self) -> Tick {
        let t = self.clock.tick();
        if let Some(r) = &mut self.relay
            && (t.step, t.command) != r.relayed
            && t.command != Command::WAIT
        {
            r.relayed = (t.step, t.command);
            r.followers
                .notify(|m| t.command.ends() || r.armed[m].armed() == t.step);
        }
        t
    }

    fn neighbor(&self, n: Neighbor, step: u64) -> StateSample {
        self.neighbors[n.slot].sample(step)
    }

    fn publish(&mut self, sample: StateSample) {
        self.own.publish(sample);
    }

    fn arm(&mut self, step: u64) {
        wake::arm(|| self.own.arm(step));
    }

    fn wait(&mut self) -> Result<(), IpcError> {
        // However it ended (a signal: the caller's stop flag decides), look again.
        let _: Woken = self
            .wake
            .wait()
            .map_err(ipc("waiting on the wake socket"))?;
        Ok(())
    }

    fn orders(&mut self, upto: u64, take: &mut dyn FnMut(AttackOrder)) -> u64 {
        self.attacks.drain(upto, take)
    }
}

//! One host's share of a swarm: the boards in its shared memory, created from
//! the agents' plans, and the wake-ups of the agents that sleep there. The
//! coordinator owns its host's ([`crate::swarm::Swarm`]); on every other host
//! of a swarm that spans several, the bridge owns that host's, filled with the
//! plan bytes the coordinator built. Either way the owner writes the tick,
//! wakes its host's sleepers, and leaves nothing behind ([`Host::remove_files`]).
//!
//! **Waking across hosts.** Wake groups are contiguous id ranges over the whole
//! swarm, so a group can straddle hosts: its leader's datagrams cannot reach a
//! follower elsewhere. The owner of each host wakes the group leaders on it and
//! every agent on it whose leader is not ([`wakers`]); with every agent local,
//! that is the leaders alone, as before.

use crate::swarm::{RunError, clean_stale, restrict_shm};
use agent::protocol::{
    self, AgentPlan, AttackBoard, ClockBoard, Delivered, Ipc, OrderBoard, OrderReceipt, PlanBoard,
    StateBoard, StateSample, Tick,
};
use agent::wake::WakeNotifier;
use iceoryx2::prelude::*;

/// The boards of one host, as its owner created them, and its sleepers' wake
/// sockets.
pub struct Host {
    swarm: String,
    cfg: iceoryx2::config::Config,
    node: Option<Node<Ipc>>,
    boards: Option<Boards>,
}

struct Boards {
    plan: PlanBoard,
    states: Vec<StateBoard>,
    clock: ClockBoard,
    /// The wake sockets of [`wakers`], in their order.
    go: WakeNotifier,
    wakers: Vec<usize>,
    attack: AttackBoard,
    orders: OrderBoard,
}

/// The agents a host's owner wakes for a tick: on the host (`local[i]`), each
/// wake group's leader and every member whose leader is elsewhere, ascending.
pub fn wakers(local: &[bool]) -> Vec<usize> {
    let mut out = Vec::new();
    for g in protocol::wake_groups(local.len()) {
        if local[g.start] {
            // It passes the tick on to its group (members elsewhere are never
            // armed on this host's boards: it sends them nothing).
            out.push(g.start);
        } else {
            out.extend(g.filter(|&i| local[i]));
        }
    }
    out
}

impl Host {
    /// Cleans what a dead run of the swarm left on this host, creates every
    /// board for `plans` (agent i's at index i) under a node named `node_name`,
    /// and says the plans are ready. `local[i]`: agent i runs on this host.
    pub fn create(
        swarm: &str,
        plans: &[AgentPlan],
        local: &[bool],
        node_name: &str,
    ) -> Result<Host, RunError> {
        protocol::check_swarm_name(swarm)?;
        let n = plans.len();
        // Before anything exists: the longest wake-socket path must fit a Unix
        // socket address, or every agent would fail to join.
        let longest = protocol::wake_socket(swarm, n.saturating_sub(1));
        std::os::unix::net::SocketAddr::from_pathname(&longest).map_err(|e| RunError::Setup {
            what: format!("the wake socket path {}", longest.display()),
            detail: format!("{e}; set {} to a shorter directory", protocol::SHM_BASE_ENV),
        })?;
        clean_stale(swarm)?;
        // From here on, whatever of the swarm exists on this host was made by
        // this call: a failure half-way removes it.
        let made = (|| -> Result<Host, RunError> {
            let cfg = protocol::create_swarm_config(swarm)?;
            let node = protocol::swarm_node(&cfg, node_name)?;
            // iceoryx2 makes its global management segment (in /dev/shm itself)
            // writable by everyone; the swarm's processes are all this user's.
            restrict_shm(&cfg);
            let mut host = Host {
                swarm: swarm.to_string(),
                cfg,
                node: None,
                boards: None,
            };
            let boards = create_boards(&node, swarm, plans, local);
            host.node = Some(node);
            let boards = boards?;
            boards.plan.mark_ready();
            host.boards = Some(boards);
            Ok(host)
        })();
        if made.is_err() {
            remove_files(swarm);
        }
        made
    }

    fn boards(&self) -> &Boards {
        // Present from `create` until `release`, after which nothing calls these.
        self.boards
            .as_ref()
            .expect("the boards exist until they are released")
    }

    /// The swarm's iceoryx2 configuration on this host.
    pub fn config(&self) -> &iceoryx2::config::Config {
        &self.cfg
    }

    /// Whether the boards still exist.
    pub fn is_open(&self) -> bool {
        self.boards.is_some()
    }

    /// Writes the tick.
    pub fn publish(&self, tick: Tick) {
        self.boards().clock.publish(tick);
    }

    /// Wakes this host's sleepers for `tick` (all of them when it ends the
    /// run): the wakers armed for its step; leaders pass it on to their groups.
    pub fn wake(&mut self, tick: Tick) {
        if let Some(Boards {
            go, wakers, states, ..
        }) = self.boards.as_mut()
        {
            go.notify(|w| tick.command.ends() || states[wakers[w]].reader().armed() == tick.step);
        }
    }

    /// Takes agent `i`'s writer on this host: a bridge writes there the states
    /// of agents that run elsewhere.
    pub fn writer(&self, i: usize) -> Result<protocol::StateWriter, RunError> {
        let node = self.node.as_ref().ok_or_else(|| RunError::Setup {
            what: format!("agent {i}'s state writer"),
            detail: "the host's boards are released".into(),
        })?;
        protocol::StateWriter::open(node, &self.swarm, i).map_err(|e| RunError::Setup {
            what: format!("agent {i}'s state writer"),
            detail: match e {
                protocol::StateOpenError::Taken => "another process writes it".into(),
                other => other.to_string(),
            },
        })
    }

    /// What agent `i`'s board holds for `step`.
    pub fn sample(&self, i: usize, step: u64) -> StateSample {
        self.boards().states[i].reader().sample(step)
    }

    /// The fault-injection port.
    pub fn attack(&self) -> &AttackBoard {
        &self.boards().attack
    }

    /// Delivers an order to this host's agents (the next in sequence).
    pub fn deliver(&self, d: Delivered) {
        self.boards().orders.deliver(d);
    }

    /// Writes the receipt of an order of this host's port (the next in its
    /// sequence) for the attacker that appended it.
    pub fn receipt(&self, r: OrderReceipt) {
        self.boards().orders.receipt(r);
    }

    /// Removes the resources of dead processes, then drops every board and the
    /// node: what is left are files for [`Host::remove_files`].
    pub fn release(&mut self) {
        if let Some(node) = &self.node {
            let _ = node.try_cleanup_dead_nodes();
        }
        self.boards = None;
        self.node = None;
    }

    /// Removes the swarm's root and its prefixed shared-memory files on this
    /// host, and the user's root once none of their swarms uses it.
    pub fn remove_files(&self) {
        remove_files(&self.swarm);
    }
}

/// Removes swarm `swarm`'s root and its prefixed shared-memory files on this
/// host, and the user's root once none of their swarms uses it.
fn remove_files(swarm: &str) {
    let _ = std::fs::remove_dir_all(protocol::swarm_root(swarm));
    crate::swarm::remove_prefixed_shm(swarm);
    let _ = std::fs::remove_dir(protocol::user_root());
}

fn create_boards(
    node: &Node<Ipc>,
    swarm: &str,
    plans: &[AgentPlan],
    local: &[bool],
) -> Result<Boards, RunError> {
    let n = plans.len();
    let plan = PlanBoard::create(node, swarm, plans)?;
    let states = plans
        .iter()
        .enumerate()
        .map(|(i, p)| StateBoard::create(node, swarm, i, p.degree as usize))
        .collect::<Result<Vec<_>, _>>()?;
    let clock = ClockBoard::create(node, swarm, n)?;
    // The agents bind their wake sockets in here when they join.
    let wake_dir = protocol::wake_dir(swarm);
    {
        use std::os::unix::fs::DirBuilderExt;
        // Its sockets are reachable by this user alone.
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&wake_dir)
            .map_err(protocol::ipc(format!("creating {wake_dir}")))?;
    }
    let wakers = wakers(local);
    let go = WakeNotifier::new(wakers.iter().map(|&i| protocol::wake_socket(swarm, i)));
    let attack = AttackBoard::create(node, swarm, n)?;
    let orders = OrderBoard::create(node, swarm, n)?;
    Ok(Boards {
        plan,
        states,
        clock,
        go,
        wakers,
        attack,
        orders,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_host_wakes_its_leaders_and_the_members_whose_leader_is_elsewhere() {
        // N = 10: groups of 4 — 0..4, 4..8, 8..10.
        let all = vec![true; 10];
        assert_eq!(wakers(&all), protocol::group_leaders(10));
        // Agents 0–5 here, 6–9 elsewhere: leaders 0 and 4 here; 8's group is
        // all elsewhere.
        let mut a = vec![false; 10];
        a[..6].fill(true);
        assert_eq!(wakers(&a), vec![0, 4]);
        // The other side: 6 and 7 lost their leader (4), 8 leads its own.
        let b: Vec<bool> = a.iter().map(|x| !x).collect();
        assert_eq!(wakers(&b), vec![6, 7, 8]);
        assert!(wakers(&[false; 5]).is_empty());
    }
}

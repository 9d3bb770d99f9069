//! One host's share of a swarm: the boards in its shared memory, created from
//! the agents' plans (each agent's share of the network as the plan board
//! carries it, [`agent_plan`]), and the wake-ups of the agents that sleep there. The
//! coordinator owns its host's (its swarm); on every other host
//! of a swarm that spans several, the bridge owns that host's, filled with the
//! plan bytes the coordinator built. Either way the owner writes the tick,
//! wakes its host's sleepers, and leaves nothing behind ([`Host::remove_files`]).
//!
//! **Waking across hosts.** Wake groups are contiguous id ranges over the whole
//! swarm, so a group can straddle hosts: its leader's datagrams cannot reach a
//! follower elsewhere. The owner of each host wakes the group leaders on it and
//! every agent on it whose leader is not ([`wakers`]); with every agent local,
//! that is the leaders alone, as before.
//!
//! **A host's shared memory.** Before it creates anything the owner removes
//! what a dead run of the same swarm left ([`clean_stale`]; a live owner is
//! refused, [`ensure_not_running`]), and it makes what it created this user's
//! alone.

use crate::error::RunError;
use crate::plan::{Limits, Plan};
use agent::protocol::{
    self, AgentPlan, AttackBoard, ClockBoard, Delivered, Ipc, OrderBoard, OrderReceipt, PlanBoard,
    StateBoard, StateSample, Tick,
};
use agent::wake::WakeNotifier;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use law::MAX_DIM;
use std::time::{Duration, Instant};

/// What the shared-memory boards carry: every plan a swarm runs on them is
/// built within these ([`crate::plan::Plan::build`]).
pub const LIMITS: Limits = Limits {
    max_degree: protocol::MAX_DEGREE,
    max_attacks: protocol::ATTACK_BUFFER,
    check_name: |name| protocol::check_swarm_name(name).map_err(|e| e.to_string()),
};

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

    /// An agent whose node died on this host (its process ended without
    /// leaving), if any: how a coordinator notices an agent it did not spawn.
    pub fn dead_agent(&self) -> Option<usize> {
        let mut dead = None;
        let _ = Node::<Ipc>::list(&self.cfg, |state| {
            if let NodeState::Dead(view) = &state
                && let Some(id) = view
                    .details()
                    .as_ref()
                    .and_then(|d| protocol::agent_id_of_node(d.name().as_str()))
            {
                dead = Some(id);
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        });
        dead
    }

    /// Alive agent nodes on this host, and the other processes attached
    /// besides the coordinator (attackers, observers).
    pub fn alive_nodes(&self) -> (usize, usize) {
        let (mut agents, mut others) = (0, 0);
        let _ = Node::<Ipc>::list(&self.cfg, |state| {
            if let NodeState::Alive(view) = &state
                && let Some(d) = view.details().as_ref()
            {
                let name = d.name().as_str();
                if protocol::agent_id_of_node(name).is_some() {
                    agents += 1;
                } else if name != protocol::COORDINATOR_NODE {
                    others += 1;
                }
            }
            CallbackProgression::Continue
        });
        (agents, others)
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
    remove_prefixed_shm(swarm);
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

/// Agent `id`'s share of the network, as the plan board carries it.
pub fn agent_plan(plan: &Plan, id: usize, spin_us: u64, pin: u64) -> AgentPlan {
    let net = &plan.network;
    let mut p = AgentPlan::EMPTY;
    p.id = id as u64;
    p.dim = net.dim() as u64;
    let nb = net.graph.neighbors(id);
    p.degree = nb.len() as u64;
    p.spin_us = spin_us;
    let groups = protocol::wake_groups(net.n());
    let g = groups.iter().position(|r| r.contains(&id)).unwrap_or(0);
    p.group = g as u64;
    p.leader = u64::from(groups.get(g).is_some_and(|r| r.start == id));
    p.pin = pin;
    p.a = net.law.a;
    p.b = net.law.b;
    p.k = net.law.k;
    p.x0 = net.x0[id];
    p.h = net.offsets[id];
    for (slot, &j) in nb.iter().enumerate() {
        p.neighbors[slot] = j as u64;
        p.neighbor_h[slot * MAX_DIM..(slot + 1) * MAX_DIM].copy_from_slice(&net.offsets[j]);
    }
    p.set_noise(plan.agent_noise.as_ref());
    p
}

/// Refuses when a coordinator of swarm `swarm` is alive, touching nothing: what
/// a run checks before it creates a single file, so that a second coordinator
/// of a running swarm cannot harm the live run's directory.
pub fn ensure_not_running(swarm: &str) -> Result<(), RunError> {
    let Some(cfg) = existing_config(swarm)? else {
        return Ok(());
    };
    let mut owner = None;
    let _ = Node::<Ipc>::list(&cfg, |state| {
        if let NodeState::Alive(view) = &state
            && let Some(found) = owner_and_pid(view)
        {
            owner = Some(found);
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    match owner {
        Some((owner, pid)) => Err(RunError::AlreadyRunning {
            swarm: swarm.to_string(),
            owner,
            pid,
        }),
        None => Ok(()),
    }
}

/// Whether a node of this name owns a host's boards (the coordinator, or the
/// bridge of a host without it), and what to call it.
fn owner_of(node: &str) -> Option<&'static str> {
    match node {
        protocol::COORDINATOR_NODE => Some("coordinator"),
        protocol::BRIDGE_NODE => Some("bridge"),
        _ => None,
    }
}

/// What an alive node that owns a host's boards is called, and its pid (0 when
/// the platform does not say); None for every other node.
fn owner_and_pid<V: NodeView>(view: &V) -> Option<(&'static str, u32)> {
    let what = view
        .details()
        .as_ref()
        .and_then(|d| owner_of(d.name().as_str()))?;
    let pid = view
        .id()
        .pid::<Ipc>()
        .map(|p| p.value() as u32)
        .unwrap_or(0);
    Some((what, pid))
}

/// The configuration of the swarm's existing root, if there is one with a run
/// id (None: nothing of the swarm exists, or only a root half made); an error
/// when the user's root is not theirs alone.
fn existing_config(swarm: &str) -> Result<Option<iceoryx2::config::Config>, RunError> {
    match protocol::swarm_config(swarm) {
        Ok(cfg) => Ok(Some(cfg)),
        Err(protocol::ProtocolError::NotSetUp(_)) => Ok(None),
        Err(e) => Err(e.into()),
    }
}

/// Removes what a dead run of this swarm left behind. Refuses when a coordinator of
/// the swarm is alive; waits briefly for orphaned agents (they exit by themselves
/// once the heartbeat stops).
pub fn clean_stale(swarm: &str) -> Result<(), RunError> {
    let root = protocol::swarm_root(swarm);
    let Some(cfg) = existing_config(swarm)? else {
        // Nothing a live process could use: a root half made, or none.
        let _ = std::fs::remove_dir_all(&root);
        remove_prefixed_shm(swarm);
        return Ok(());
    };
    let deadline = Instant::now() + Duration::from_millis(protocol::COORDINATOR_SILENCE_MS + 1_500);
    loop {
        let mut alive_agents = 0usize;
        let mut coordinator: Option<(&'static str, u32)> = None;
        let mut dead = Vec::new();
        let listed = Node::<Ipc>::list(&cfg, |state| {
            match state {
                NodeState::Alive(view) => match owner_and_pid(&view) {
                    Some(found) => coordinator = Some(found),
                    None => alive_agents += 1,
                },
                NodeState::Dead(view) => dead.push(view),
                _ => {}
            }
            CallbackProgression::Continue
        });
        if listed.is_err() {
            break;
        }
        for view in dead {
            let _ = view.try_remove_stale_resources();
        }
        if let Some((owner, pid)) = coordinator {
            return Err(RunError::AlreadyRunning {
                swarm: swarm.to_string(),
                owner,
                pid,
            });
        }
        if alive_agents == 0 || Instant::now() >= deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    // Nothing of this swarm is alive: whatever remains is stale.
    let _ = std::fs::remove_dir_all(&root);
    remove_prefixed_shm(swarm);
    Ok(())
}

/// Removes this user's files of every run of the swarm from the shm base and
/// from `/dev/shm` itself (iceoryx2 puts its shared memory there whatever the
/// root, so with `GROUNDING_SWARM_SHM` set both hold files of the swarm): those
/// whose names start with the swarm's prefix, and only if this user owns them.
pub(crate) fn remove_prefixed_shm(swarm: &str) {
    use std::os::unix::fs::MetadataExt;
    let prefix = protocol::swarm_prefix(swarm);
    let me = protocol::current_uid();
    let mut dirs = vec![protocol::shm_base()];
    if dirs[0] != protocol::SHM_BASE {
        dirs.push(protocol::SHM_BASE.to_string());
    }
    for dir in dirs {
        if let Ok(entries) = std::fs::read_dir(&dir) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix)
                    && e.metadata().is_ok_and(|m| m.uid() == me)
                {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
}

/// Makes every file of this run in the shm base and in /dev/shm that this user
/// owns readable and writable by this user alone (0600).
pub(crate) fn restrict_shm(cfg: &iceoryx2::config::Config) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let prefix = String::from_utf8_lossy(cfg.global.prefix.as_bytes()).into_owned();
    let me = protocol::current_uid();
    let mut dirs = vec![protocol::shm_base()];
    if dirs[0] != protocol::SHM_BASE {
        dirs.push(protocol::SHM_BASE.to_string());
    }
    for dir in dirs {
        for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix)
                && let Ok(m) = e.metadata()
                && m.uid() == me
                && m.mode() & 0o077 != 0
            {
                let _ = std::fs::set_permissions(e.path(), std::fs::Permissions::from_mode(0o600));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_agent_plan_carries_its_neighbours_in_ascending_order() {
        let ls = rundir::scenario::parse(
            std::path::Path::new("t.toml"),
            rundir::scenario::NETWORK_SCENARIO.to_string(),
        )
        .expect("scenario");
        let p = crate::plan::Plan::build(&ls, &crate::host::LIMITS).expect("plan");
        let ap = agent_plan(&p, 3, 200, protocol::PIN_BY_GROUP);
        assert_eq!(ap.degree, 6);
        assert_eq!((ap.spin_us, ap.pin), (200, protocol::PIN_BY_GROUP));
        assert_eq!(
            &ap.neighbors[..6],
            &p.graph
                .neighbors(3)
                .iter()
                .map(|&j| j as u64)
                .collect::<Vec<_>>()[..]
        );
    }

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

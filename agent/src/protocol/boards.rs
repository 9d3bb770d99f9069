//! The swarm's five boards, each one type that owns its layout — its keys, its
//! reader and node counts, and the order of its writes — with a creating side
//! (the coordinator's) and an opening side (agents', attackers'). Nothing else in
//! the project names a key, sizes a service or opens a port.
//!
//! | board | creator | opener(s) |
//! |---|---|---|
//! | `S/plan` | [`PlanBoard`] | [`PlanReader`] (agents, attackers) |
//! | `S/agent/<i>/state` | [`StateBoard`] (reads every state) | [`StateWriter`] (agent i, or a bridge), [`StateReader`] (neighbours, the group's leader) |
//! | `S/control` | [`ClockBoard`] (writes the tick) | [`ClockReader`] (agents, attackers) |
//! | `S/attack` | [`AttackBoard`] (the relay reads it) | [`AttackSender`] (attackers) |
//! | `S/orders` | [`OrderBoard`] (the relay, or a host's bridge, writes it) | [`OrderInbox`] (agents), [`AttackSender`] (attackers' receipts) |

use super::{
    ARMED_KEY, ATTACK_COUNT_KEY, ATTACK_EXTRA_READERS, ATTACK_SLOTS, ATTACK_WRITER_RECLAIM,
    AgentPlan, AttackOrder, Delivered, EXTRA_STATE_READERS, INFO_KEY, Ipc, IpcError, NO_STEP,
    OrderReceipt, ProtocolError, RECEIPT_BASE, RECEIPTS_KEY, StateSample, SwarmInfo, TAKEN_KEY,
    TICK_KEY, Tick, attack_service, control_service, ipc, orders_service, plan_service, slot,
    state_service,
};
use iceoryx2::port::reader::EntryHandle;
use iceoryx2::port::writer::EntryHandleMut;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::blackboard::BlackboardOpenError;
use iceoryx2::service::port_factory::blackboard::PortFactory;
use std::time::{Duration, Instant};
use thiserror::Error;

/// Readers (and nodes) of the swarm-wide boards beyond the agents: the coordinator
/// and a few observers (attackers).
const SWARM_WIDE_EXTRA: usize = 8;

/// Readers and nodes of the swarm-wide boards of N agents.
fn swarm_wide(n: usize) -> usize {
    n + SWARM_WIDE_EXTRA
}

fn open_board(
    node: &Node<Ipc>,
    name: Result<ServiceName, ProtocolError>,
    what: &str,
) -> Result<PortFactory<Ipc, u64>, IpcError> {
    node.service_builder(&name?)
        .blackboard_opener::<u64>()
        .max_readers(1)
        .max_nodes(1)
        .open()
        .map_err(ipc(format!("opening {what}")))
}

/// Whether an error is "this board does not exist" (as opposed to half-made or
/// refused): a swarm that is gone, not one still being set up.
pub fn is_missing(e: &IpcError) -> bool {
    e.source_is(&BlackboardOpenError::DoesNotExist)
}

// ---------------------------------------------------------------------------
// S/plan

/// The plan board's creating side: every agent's [`AgentPlan`] and the
/// [`SwarmInfo`], which says "ready" once the plans are in.
pub struct PlanBoard {
    _service: PortFactory<Ipc, u64>,
    info: EntryHandleMut<Ipc, u64, SwarmInfo>,
    n: usize,
}

impl PlanBoard {
    /// Creates `S/plan` holding `plans` (agent i's at key i), not yet ready.
    pub fn create(node: &Node<Ipc>, swarm: &str, plans: &[AgentPlan]) -> Result<Self, IpcError> {
        let n = plans.len();
        let wide = swarm_wide(n);
        let mut builder = node
            .service_builder(&plan_service(swarm)?)
            .blackboard_creator::<u64>()
            .max_readers(wide)
            .max_nodes(wide)
            .add::<SwarmInfo>(
                INFO_KEY,
                SwarmInfo {
                    n_agents: n as u64,
                    ready: 0,
                },
            );
        for (i, p) in plans.iter().enumerate() {
            builder = builder.add::<AgentPlan>(i as u64, *p);
        }
        let service = builder.create().map_err(ipc("creating the plan board"))?;
        let info = service
            .writer_builder()
            .create()
            .map_err(ipc("plan writer"))?
            .entry::<SwarmInfo>(&INFO_KEY)
            .map_err(ipc("plan info entry"))?;
        Ok(PlanBoard {
            _service: service,
            info,
            n,
        })
    }

    /// Marks the plans ready: agents waiting for them go on.
    pub fn mark_ready(&self) {
        self.info.update_with_copy(SwarmInfo {
            n_agents: self.n as u64,
            ready: 1,
        });
    }
}

/// The plan board's opening side.
pub struct PlanReader {
    reader: iceoryx2::port::reader::Reader<Ipc, u64>,
    info: EntryHandle<Ipc, u64, SwarmInfo>,
}

impl PlanReader {
    /// Opens `S/plan`. The coordinator may still be creating it: an error that
    /// is not [`is_missing`] may pass on a retry.
    pub fn open(node: &Node<Ipc>, swarm: &str) -> Result<Self, IpcError> {
        let service = node
            .service_builder(&plan_service(swarm)?)
            .blackboard_opener::<u64>()
            .max_readers(1)
            .max_nodes(1)
            .open()
            .map_err(ipc("opening the plan"))?;
        let reader = service
            .reader_builder()
            .create()
            .map_err(ipc("plan reader"))?;
        let info = reader
            .entry::<SwarmInfo>(&INFO_KEY)
            .map_err(ipc("plan info entry"))?;
        Ok(PlanReader { reader, info })
    }

    /// The swarm's facts: N, and whether the plans are in yet.
    pub fn info(&self) -> SwarmInfo {
        *self.info.get()
    }

    /// Agent `id`'s plan (check `id` against [`PlanReader::info`] first).
    pub fn agent(&self, id: usize) -> Result<AgentPlan, IpcError> {
        Ok(*self
            .reader
            .entry::<AgentPlan>(&(id as u64))
            .map_err(ipc(format!("agent {id}'s plan entry")))?
            .get())
    }
}

// ---------------------------------------------------------------------------
// S/agent/<i>/state

/// Reads one agent's state board: the slot of a step and the "armed" entry.
pub struct StateReader {
    slots: [EntryHandle<Ipc, u64, StateSample>; 2],
    armed: EntryHandle<Ipc, u64, u64>,
}

impl StateReader {
    fn of(service: &PortFactory<Ipc, u64>, id: usize) -> Result<Self, IpcError> {
        let r = service
            .reader_builder()
            .create()
            .map_err(ipc(format!("agent {id}'s state reader")))?;
        Ok(StateReader {
            slots: [
                r.entry::<StateSample>(&0)
                    .map_err(ipc(format!("agent {id}'s state slot 0")))?,
                r.entry::<StateSample>(&1)
                    .map_err(ipc(format!("agent {id}'s state slot 1")))?,
            ],
            armed: r
                .entry::<u64>(&ARMED_KEY)
                .map_err(ipc(format!("agent {id}'s armed entry")))?,
        })
    }

    /// Opens agent `id`'s state board for reading (a neighbour, a leader).
    pub fn open(node: &Node<Ipc>, swarm: &str, id: usize) -> Result<Self, IpcError> {
        let service = open_board(
            node,
            state_service(swarm, id),
            &format!("agent {id}'s state"),
        )?;
        Self::of(&service, id)
    }

    /// What the slot of `step` holds: the state of `step`, or of `step` ± 2 (or
    /// nothing yet) — the caller checks `StateSample::step`.
    pub fn sample(&self, step: u64) -> StateSample {
        *self.slots[slot(step) as usize].get()
    }

    /// The step whose tick the agent is about to block for ([`NO_STEP`]: none).
    pub fn armed(&self) -> u64 {
        *self.armed.get()
    }
}

/// One agent's state board, creating side: created empty, sized for the agent's
/// degree, and read by the coordinator.
pub struct StateBoard {
    _service: PortFactory<Ipc, u64>,
    reader: StateReader,
}

impl StateBoard {
    /// Creates agent `id`'s board for `degree` neighbours as readers, plus
    /// [`EXTRA_STATE_READERS`] (the coordinator, the group's leader, an observer).
    pub fn create(
        node: &Node<Ipc>,
        swarm: &str,
        id: usize,
        degree: usize,
    ) -> Result<Self, IpcError> {
        let readers = degree + EXTRA_STATE_READERS;
        let service = node
            .service_builder(&state_service(swarm, id)?)
            .blackboard_creator::<u64>()
            .max_readers(readers)
            // The writer, the readers, the creator.
            .max_nodes(readers + 2)
            .add::<StateSample>(0, StateSample::EMPTY)
            .add::<StateSample>(1, StateSample::EMPTY)
            .add::<u64>(ARMED_KEY, NO_STEP)
            .create()
            .map_err(ipc(format!("creating agent {id}'s state board")))?;
        let reader = StateReader::of(&service, id)?;
        Ok(StateBoard {
            _service: service,
            reader,
        })
    }

    /// The board's reader.
    pub fn reader(&self) -> &StateReader {
        &self.reader
    }
}

/// Why an agent's state board cannot be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StateOpenError {
    /// Occurs when another process already holds the board's writer: that id runs.
    #[error("the state board already has a writer")]
    Taken,
    /// Occurs when the board cannot be opened.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

/// The writing side of one agent's state board: the agent itself (or a bridge
/// mirroring a remote agent). One writer at a time: holding it is holding the id.
pub struct StateWriter {
    slots: [EntryHandleMut<Ipc, u64, StateSample>; 2],
    armed: EntryHandleMut<Ipc, u64, u64>,
}

impl StateWriter {
    /// Opens agent `id`'s board and takes its writer.
    pub fn open(node: &Node<Ipc>, swarm: &str, id: usize) -> Result<Self, StateOpenError> {
        let service = open_board(
            node,
            state_service(swarm, id),
            &format!("agent {id}'s state"),
        )?;
        let w = service
            .writer_builder()
            .create()
            .map_err(|_| StateOpenError::Taken)?;
        Ok(StateWriter {
            slots: [
                w.entry::<StateSample>(&0)
                    .map_err(ipc(format!("agent {id}'s state slot 0")))?,
                w.entry::<StateSample>(&1)
                    .map_err(ipc(format!("agent {id}'s state slot 1")))?,
            ],
            armed: w
                .entry::<u64>(&ARMED_KEY)
                .map_err(ipc(format!("agent {id}'s armed entry")))?,
        })
    }

    /// Publishes a state into its step's slot (by parity: a fast neighbour
    /// writing step k + 1 never overwrites the step-k state a slow one reads).
    pub fn publish(&self, sample: StateSample) {
        self.slots[slot(sample.step) as usize].update_with_copy(sample);
    }

    /// Writes "armed = step" (the caller fences; see `crate::wake::arm`).
    pub fn arm(&self, step: u64) {
        self.armed.update_with_copy(step);
    }
}

// ---------------------------------------------------------------------------
// S/control

/// The clock's creating side: the coordinator, its only writer.
pub struct ClockBoard {
    _service: PortFactory<Ipc, u64>,
    tick: EntryHandleMut<Ipc, u64, Tick>,
}

impl ClockBoard {
    /// Creates `S/control` for N agents, holding [`Tick::INITIAL`].
    pub fn create(node: &Node<Ipc>, swarm: &str, n: usize) -> Result<Self, IpcError> {
        let wide = swarm_wide(n);
        let service = node
            .service_builder(&control_service(swarm)?)
            .blackboard_creator::<u64>()
            .max_readers(wide)
            .max_nodes(wide)
            .add::<Tick>(TICK_KEY, Tick::INITIAL)
            .create()
            .map_err(ipc("creating the control board"))?;
        let tick = service
            .writer_builder()
            .create()
            .map_err(ipc("control writer"))?
            .entry::<Tick>(&TICK_KEY)
            .map_err(ipc("tick entry"))?;
        Ok(ClockBoard {
            _service: service,
            tick,
        })
    }

    /// Writes the tick.
    pub fn publish(&self, tick: Tick) {
        self.tick.update_with_copy(tick);
    }
}

/// The clock's opening side.
pub struct ClockReader {
    tick: EntryHandle<Ipc, u64, Tick>,
}

impl ClockReader {
    /// Opens `S/control`.
    pub fn open(node: &Node<Ipc>, swarm: &str) -> Result<Self, IpcError> {
        let tick = open_board(node, control_service(swarm), "the control board")?
            .reader_builder()
            .create()
            .map_err(ipc("control reader"))?
            .entry::<Tick>(&TICK_KEY)
            .map_err(ipc("tick entry"))?;
        Ok(ClockReader { tick })
    }

    /// The tick now.
    pub fn tick(&self) -> Tick {
        *self.tick.get()
    }
}

// ---------------------------------------------------------------------------
// S/attack, S/orders

/// The fault-injection port's creating side, which the coordinator's relay reads
/// (the defender is not told). Sized for a few attackers.
pub struct AttackBoard {
    _service: PortFactory<Ipc, u64>,
    count: EntryHandle<Ipc, u64, u64>,
    slots: Vec<EntryHandle<Ipc, u64, AttackOrder>>,
}

impl AttackBoard {
    /// Creates `S/attack` for N agents: [`ATTACK_SLOTS`] empty orders and a count of 0.
    pub fn create(node: &Node<Ipc>, swarm: &str, n: usize) -> Result<Self, IpcError> {
        let mut builder = node
            .service_builder(&attack_service(swarm)?)
            .blackboard_creator::<u64>()
            .max_readers(1 + ATTACK_EXTRA_READERS)
            .max_nodes(swarm_wide(n))
            .add::<u64>(ATTACK_COUNT_KEY, 0);
        for i in 0..ATTACK_SLOTS as u64 {
            builder = builder.add::<AttackOrder>(i, AttackOrder::NONE);
        }
        let service = builder.create().map_err(ipc("creating the attack port"))?;
        let reader = service
            .reader_builder()
            .create()
            .map_err(ipc("attack port reader"))?;
        let count = reader
            .entry::<u64>(&ATTACK_COUNT_KEY)
            .map_err(ipc("attack count"))?;
        let slots = (0..ATTACK_SLOTS as u64)
            .map(|i| reader.entry::<AttackOrder>(&i))
            .collect::<Result<Vec<_>, _>>()
            .map_err(ipc("attack slots"))?;
        Ok(AttackBoard {
            _service: service,
            count,
            slots,
        })
    }

    /// Orders appended so far.
    pub fn count(&self) -> u64 {
        *self.count.get()
    }

    /// Order number `sequence`. Valid for a sequence below [`count`](Self::count)
    /// and not yet receipted: an attacker never overwrites an order whose
    /// receipt is not written (see [`AttackSender::send`]) — by the relay, or
    /// on a host without the coordinator by its bridge.
    pub fn order(&self, sequence: u64) -> AttackOrder {
        *self.slots[(sequence % ATTACK_SLOTS as u64) as usize].get()
    }
}

/// The delivery and receipt rings' creating side: the coordinator's relay,
/// their only writer (on a host without the coordinator, that host's bridge).
pub struct OrderBoard {
    _service: PortFactory<Ipc, u64>,
    taken: EntryHandleMut<Ipc, u64, u64>,
    slots: Vec<EntryHandleMut<Ipc, u64, Delivered>>,
    receipts: EntryHandleMut<Ipc, u64, u64>,
    receipt_slots: Vec<EntryHandleMut<Ipc, u64, OrderReceipt>>,
}

impl OrderBoard {
    /// Creates `S/orders` for N agents, empty.
    pub fn create(node: &Node<Ipc>, swarm: &str, n: usize) -> Result<Self, IpcError> {
        let mut builder = node
            .service_builder(&orders_service(swarm)?)
            .blackboard_creator::<u64>()
            .max_readers(n + ATTACK_EXTRA_READERS)
            .max_nodes(swarm_wide(n))
            .add::<u64>(TAKEN_KEY, 0)
            .add::<u64>(RECEIPTS_KEY, 0);
        for i in 0..ATTACK_SLOTS as u64 {
            builder = builder
                .add::<Delivered>(i, Delivered::NONE)
                .add::<OrderReceipt>(RECEIPT_BASE + i, OrderReceipt::NONE);
        }
        let service = builder.create().map_err(ipc("creating the orders board"))?;
        let writer = service
            .writer_builder()
            .create()
            .map_err(ipc("orders writer"))?;
        let taken = writer
            .entry::<u64>(&TAKEN_KEY)
            .map_err(ipc("orders taken"))?;
        let slots = (0..ATTACK_SLOTS as u64)
            .map(|i| writer.entry::<Delivered>(&i))
            .collect::<Result<Vec<_>, _>>()
            .map_err(ipc("orders slots"))?;
        let receipts = writer
            .entry::<u64>(&RECEIPTS_KEY)
            .map_err(ipc("receipts written"))?;
        let receipt_slots = (0..ATTACK_SLOTS as u64)
            .map(|i| writer.entry::<OrderReceipt>(&(RECEIPT_BASE + i)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(ipc("receipt slots"))?;
        Ok(OrderBoard {
            _service: service,
            taken,
            slots,
            receipts,
            receipt_slots,
        })
    }

    /// Delivers order `d.sequence` (the next one): its slot first, then the
    /// count delivered. The agents take it once a tick counts it
    /// ([`super::Tick::orders`]).
    pub fn deliver(&self, d: Delivered) {
        self.slots[(d.sequence % ATTACK_SLOTS as u64) as usize].update_with_copy(d);
        self.taken.update_with_copy(d.sequence + 1);
    }

    /// Writes the receipt of order `r.sequence` of this host's port (the next
    /// one): its slot first, then the count, so an attacker that sees the
    /// count finds its receipt written — and may append again into the slot
    /// of the order it took.
    pub fn receipt(&self, r: OrderReceipt) {
        self.receipt_slots[(r.sequence % ATTACK_SLOTS as u64) as usize].update_with_copy(r);
        self.receipts.update_with_copy(r.sequence + 1);
    }
}

/// An agent's view of the delivery ring.
pub struct OrderInbox {
    slots: Vec<EntryHandle<Ipc, u64, Delivered>>,
    seen: u64,
}

impl OrderInbox {
    /// Opens `S/orders`. Orders already delivered are new to this inbox: a
    /// scenario's attacks are delivered before step 0, possibly before a late
    /// agent joins.
    pub fn open(node: &Node<Ipc>, swarm: &str) -> Result<Self, IpcError> {
        let reader = open_board(node, orders_service(swarm), "the orders board")?
            .reader_builder()
            .create()
            .map_err(ipc("orders reader"))?;
        let slots = (0..ATTACK_SLOTS as u64)
            .map(|i| reader.entry::<Delivered>(&i))
            .collect::<Result<Vec<_>, _>>()
            .map_err(ipc("orders slots"))?;
        Ok(OrderInbox { slots, seen: 0 })
    }

    /// Hands the orders numbered from the last call's end up to `upto` (a tick's
    /// [`super::Tick::orders`]) to `take`, oldest first; returns how many slots held
    /// another order than expected (none, while the relay keeps its bound).
    pub fn drain(&mut self, upto: u64, take: &mut dyn FnMut(AttackOrder)) -> u64 {
        self.drain_delivered(upto, &mut |d| take(d.order))
    }

    /// [`OrderInbox::drain`], handing each order as delivered (with its
    /// sequence number): what a bridge forwards to another host's board.
    pub fn drain_delivered(&mut self, upto: u64, take: &mut dyn FnMut(Delivered)) -> u64 {
        let mut lost = 0;
        while self.seen < upto {
            let d = *self.slots[(self.seen % ATTACK_SLOTS as u64) as usize].get();
            if d.sequence == self.seen {
                take(d);
            } else {
                lost += 1;
            }
            self.seen += 1;
        }
        lost
    }
}

/// What became of an attacker's order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Receipt {
    /// No receipt yet: not taken by the relay, or (on a host without the
    /// coordinator) on its way to it or back.
    Waiting,
    /// Delivered: every target applies it at this step.
    Applies(u64),
    /// Refused by the relay (an unknown kind, a target beyond N, an agent
    /// not on the host whose port it came through).
    Refused,
    /// Taken, but its receipt was overwritten by later orders before it was read.
    Unknown,
}

/// Why an attacker could not append an order.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SendError {
    /// Occurs when [`ATTACK_SLOTS`] orders wait for the relay until the deadline:
    /// the swarm does not take them (stalled, or ending).
    #[error(
        "the attack port is full: {waiting} orders wait for their receipts (the coordinator takes orders at every step; is the swarm stalled?)"
    )]
    Full {
        /// Orders appended and not taken.
        waiting: u64,
    },
    /// Occurs when another, live attacker holds the port's one writer until the
    /// deadline.
    #[error("another attacker held the attack port until the deadline ({0})")]
    Busy(IpcError),
    /// Occurs when an IPC operation fails.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

/// An attacker's side of the ports: appends one order at a time to `S/attack`
/// and reads its receipt on `S/orders`. (The coordinator's host's bridge is
/// one too: it appends the orders of the other hosts' ports.)
pub struct AttackSender {
    service: PortFactory<Ipc, u64>,
    count: EntryHandle<Ipc, u64, u64>,
    taken: EntryHandle<Ipc, u64, u64>,
    receipts: Vec<EntryHandle<Ipc, u64, OrderReceipt>>,
}

impl AttackSender {
    /// Opens `S/attack` and `S/orders`.
    pub fn open(node: &Node<Ipc>, swarm: &str) -> Result<Self, IpcError> {
        let service = open_board(node, attack_service(swarm), "the attack port")?;
        let count = service
            .reader_builder()
            .create()
            .map_err(ipc("attack count reader"))?
            .entry::<u64>(&ATTACK_COUNT_KEY)
            .map_err(ipc("attack count"))?;
        let orders = open_board(node, orders_service(swarm), "the orders board")?
            .reader_builder()
            .create()
            .map_err(ipc("orders reader"))?;
        let taken = orders
            .entry::<u64>(&RECEIPTS_KEY)
            .map_err(ipc("receipts written"))?;
        let receipts = (0..ATTACK_SLOTS as u64)
            .map(|i| orders.entry::<OrderReceipt>(&(RECEIPT_BASE + i)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(ipc("receipt slots"))?;
        Ok(AttackSender {
            service,
            count,
            taken,
            receipts,
        })
    }

    /// Appends `order` and returns its sequence number. Takes the board's one
    /// writer (waiting for another attacker to let go; a writer whose attacker
    /// died is reclaimed through `node`), and appends only while fewer than
    /// [`ATTACK_SLOTS`] orders wait for the relay, so that no order is ever
    /// overwritten before it is taken; refuses at `deadline`.
    pub fn send(
        &self,
        node: &Node<Ipc>,
        order: &AttackOrder,
        deadline: Instant,
    ) -> Result<u64, SendError> {
        const POLL: Duration = Duration::from_millis(20);
        let start = Instant::now();
        let mut reclaimed = false;
        loop {
            let writer = match self.service.writer_builder().create() {
                Ok(w) => w,
                Err(e) => {
                    if Instant::now() >= deadline {
                        return Err(SendError::Busy(ipc("taking its writer")(e)));
                    }
                    if !reclaimed && start.elapsed() >= ATTACK_WRITER_RECLAIM {
                        reclaimed = true;
                        let _ = node.try_cleanup_dead_nodes();
                    }
                    std::thread::sleep(POLL);
                    continue;
                }
            };
            // While holding the writer, nobody else appends: the count is ours.
            let count = *self.count.get();
            let waiting = count.saturating_sub(*self.taken.get());
            if waiting >= ATTACK_SLOTS as u64 {
                drop(writer);
                if Instant::now() >= deadline {
                    return Err(SendError::Full { waiting });
                }
                std::thread::sleep(POLL);
                continue;
            }
            writer
                .entry::<AttackOrder>(&(count % ATTACK_SLOTS as u64))
                .map_err(ipc("attack slot"))?
                .update_with_copy(*order);
            // The count last: the relay that sees it finds the order already written.
            writer
                .entry::<u64>(&ATTACK_COUNT_KEY)
                .map_err(ipc("attack count writer"))?
                .update_with_copy(count + 1);
            return Ok(count);
        }
    }

    /// What became of order `sequence`.
    pub fn receipt(&self, sequence: u64) -> Receipt {
        if *self.taken.get() <= sequence {
            return Receipt::Waiting;
        }
        let r = *self.receipts[(sequence % ATTACK_SLOTS as u64) as usize].get();
        match r.sequence == sequence {
            false => Receipt::Unknown,
            true if r.applied == NO_STEP => Receipt::Refused,
            true => Receipt::Applies(r.applied),
        }
    }
}

//! The frames hosts exchange: at each step one per host and direction — the
//! states of a host's agents up to the coordinator's host, and down the tick
//! and the orders delivered since the last (as the bytes the coordinator
//! wrote, [`agent::protocol::wire`]) with the states of other hosts' agents
//! that the host's agents read — and, once, the plan down to a host that said
//! hello. Each frame names its format version, the layout hash
//! ([`rundir::hosts::Layout::hash`]), the swarm, the sending host and the
//! step; [`decode`] checks every one against what the receiver expects, and
//! every state for being finite, so that a frame of another swarm, step or
//! layout is an error with its reason, never a number used.
//!
//! Attack orders travel with them: a host's bridge sends up the orders its
//! own attack port took ([`Kind::Orders`]), and each tick down carries, besides
//! the orders delivered, the receipts of that host's orders ([`TickRecords`]).
//!
//! Layout (little-endian): `"GSWF"`, version u16, kind u8, 0u8, layout u64,
//! step u64, host u16, name length u8 and the name, dim u8, count u32, (kinds
//! with records: their length u32 and the records), then count × (agent u32,
//! dim × f64). A tick's records: the tick, k u32, k × [`Delivered`], then
//! [`OrderReceipt`]s to the end; an orders frame's: [`Delivered`]s, each
//! numbered in the sending host's port.

use agent::protocol::wire::{Out, Wire};
use agent::protocol::{Delivered, MAX_NAME_LEN, OrderReceipt, Tick};
use law::{MAX_AGENTS, MAX_DIM, State};
use thiserror::Error;

/// The frame layout's version; a frame of another is refused by name.
pub const FRAME_VERSION: u16 = 3;
/// The first bytes of every frame.
pub const MAGIC: [u8; 4] = *b"GSWF";
/// The most record bytes a frame carries: a plan of [`MAX_AGENTS`] agents.
pub const MAX_RECORDS: usize = 16 + MAX_AGENTS * <agent::protocol::AgentPlan as Wire>::SIZE;
/// The most bytes of a frame's head (magic to record length, with the
/// longest swarm name).
pub const MAX_HEAD: usize = 36 + MAX_NAME_LEN;
/// The most bytes a frame [`decode`] accepts can have: the head, the most
/// records and [`MAX_AGENTS`] states of [`MAX_DIM`].
pub const MAX_FRAME: usize = MAX_HEAD + MAX_RECORDS + MAX_AGENTS * (4 + 8 * MAX_DIM);

/// What a frame is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A host's agents' states, up to the coordinator's host.
    States = 1,
    /// The tick and the orders delivered since the last (records), and the
    /// boundary states, down to a host.
    Tick = 2,
    /// The swarm's facts and every agent's plan (records), down to a host
    /// that said hello.
    Plan = 3,
    /// "This host is here" (up, until the plan comes, then while it idles).
    Hello = 4,
    /// Why a host gives up (records: the message), up.
    Fault = 5,
    /// The orders a host's attack port took (records), up.
    Orders = 6,
}

impl Kind {
    fn of(byte: u8) -> Option<Kind> {
        Some(match byte {
            1 => Kind::States,
            2 => Kind::Tick,
            3 => Kind::Plan,
            4 => Kind::Hello,
            5 => Kind::Fault,
            6 => Kind::Orders,
            _ => return None,
        })
    }

    /// Whether its frames carry records.
    pub fn has_records(self) -> bool {
        matches!(self, Kind::Tick | Kind::Plan | Kind::Fault | Kind::Orders)
    }
}

/// One frame, decoded.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Which way it goes.
    pub kind: Kind,
    /// The swarm.
    pub swarm: String,
    /// The layout hash of the sender's hosts file and plan.
    pub layout: u64,
    /// The step the states are of (up), or the step the tick starts (down).
    pub step: u64,
    /// The sending host's index in the layout.
    pub host: u16,
    /// State dimension.
    pub dim: usize,
    /// The records' bytes (kinds [`Kind::has_records`]; empty otherwise).
    pub records: Vec<u8>,
    /// (agent, state), agents ascending.
    pub states: Vec<(u32, State)>,
}

/// What a receiver expects of the next frame.
#[derive(Debug, Clone, Copy)]
pub struct Expect<'a> {
    /// The kinds it takes.
    pub kinds: &'a [Kind],
    /// The swarm.
    pub swarm: &'a str,
    /// The layout hash.
    pub layout: u64,
    /// The step (None: any).
    pub step: Option<u64>,
    /// The sending host (None: any).
    pub host: Option<u16>,
    /// State dimension.
    pub dim: usize,
    /// N (agent ids are below it).
    pub n: usize,
}

/// Why a frame was refused.
#[derive(Debug, Error, PartialEq)]
pub enum FrameError {
    /// Occurs when the bytes end before the frame does.
    #[error("frame too short: {what} needs {need} bytes, {got} left")]
    Short {
        /// The field being read.
        what: &'static str,
        /// Bytes it needs.
        need: usize,
        /// Bytes left.
        got: usize,
    },
    /// Occurs when the first bytes are not [`MAGIC`].
    #[error("not a grounding-swarm frame (first bytes {0:02x?})")]
    Magic([u8; 4]),
    /// Occurs when the frame is of another layout version.
    #[error("frame version {got}, this build reads {FRAME_VERSION}")]
    Version {
        /// The frame's.
        got: u16,
    },
    /// Occurs when the kind byte is unknown or not the one expected.
    #[error("frame kind {got}, expected {}", want.iter().map(|k| format!("{k:?}")).collect::<Vec<_>>().join(" or "))]
    Kind {
        /// The frame's.
        got: u8,
        /// Expected.
        want: Vec<Kind>,
    },
    /// Occurs when the sender's hosts file or plan differs from the receiver's.
    #[error(
        "layout hash {got:#018x}, this host's is {want:#018x}: the hosts were started with another hosts file or scenario"
    )]
    Layout {
        /// The frame's.
        got: u64,
        /// This host's.
        want: u64,
    },
    /// Occurs when the frame is of another swarm.
    #[error("frame of swarm {got:?}, this is {want:?}")]
    Swarm {
        /// The frame's.
        got: String,
        /// This one.
        want: String,
    },
    /// Occurs when the frame is of another step.
    #[error("frame of step {got}, expected step {want}")]
    Step {
        /// The frame's.
        got: u64,
        /// Expected.
        want: u64,
    },
    /// Occurs when the frame comes from another host than expected.
    #[error("frame from host {got}, expected host {want}")]
    Host {
        /// The frame's.
        got: u16,
        /// Expected.
        want: u16,
    },
    /// Occurs when the swarm name field is not a valid name.
    #[error("frame's swarm name is not a swarm name ({0})")]
    Name(String),
    /// Occurs when the state dimension differs.
    #[error("frame of dimension {got}, expected {want}")]
    Dim {
        /// The frame's.
        got: usize,
        /// Expected.
        want: usize,
    },
    /// Occurs when a frame holds more states or a longer tick than any swarm has.
    #[error("frame holds {what} {got}, at most {max}")]
    TooLarge {
        /// Which count.
        what: &'static str,
        /// The frame's.
        got: usize,
        /// The bound.
        max: usize,
    },
    /// Occurs when an agent id is not below N.
    #[error("frame names agent {agent}, not in a swarm of {n}")]
    AgentRange {
        /// The id.
        agent: u32,
        /// N.
        n: usize,
    },
    /// Occurs when agent ids are not ascending (a repeat included).
    #[error("frame lists agent {agent} after agent {previous}: ids go ascending, once each")]
    AgentOrder {
        /// The id out of order.
        agent: u32,
        /// The one before it.
        previous: u32,
    },
    /// Occurs when a state is NaN or infinite.
    #[error(
        "frame's state of agent {agent}, component {component}, is {value}: not a number to use"
    )]
    NotFinite {
        /// The agent.
        agent: u32,
        /// The component.
        component: usize,
        /// The value.
        value: f64,
    },
    /// Occurs when bytes follow the last state.
    #[error("frame has {0} bytes after its last state")]
    Trailing(usize),
    /// Occurs when a frame's records are not what its kind holds.
    #[error("frame's records: {0}")]
    Records(String),
}

/// What a tick frame's records hold.
#[derive(Debug, Clone, PartialEq)]
pub struct TickRecords {
    /// The tick, as the coordinator wrote it.
    pub tick: Tick,
    /// Orders delivered since the last tick sent to the host (numbered in the
    /// coordinator's sequence).
    pub orders: Vec<Delivered>,
    /// Receipts of orders the host's own port took (numbered in its sequence).
    pub receipts: Vec<OrderReceipt>,
}

impl TickRecords {
    /// The records' bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut o = Out(Vec::with_capacity(
            Tick::SIZE
                + 4
                + self.orders.len() * Delivered::SIZE
                + self.receipts.len() * OrderReceipt::SIZE,
        ));
        self.tick.put(&mut o);
        o.0.extend_from_slice(&(self.orders.len() as u32).to_le_bytes());
        for d in &self.orders {
            d.put(&mut o);
        }
        for r in &self.receipts {
            r.put(&mut o);
        }
        o.0
    }

    /// Reads a tick frame's records.
    pub fn from_bytes(records: &[u8]) -> Result<TickRecords, FrameError> {
        let bad = FrameError::Records;
        let (tick, rest) = records.split_at_checked(Tick::SIZE).ok_or_else(|| {
            bad(format!(
                "{} bytes, where a tick alone is {}",
                records.len(),
                Tick::SIZE
            ))
        })?;
        let tick = Tick::from_bytes(tick).map_err(|e| bad(e.to_string()))?;
        let (k, rest) = rest
            .split_at_checked(4)
            .ok_or_else(|| bad("no count of orders after the tick".into()))?;
        let k = u32::from_le_bytes([k[0], k[1], k[2], k[3]]) as usize;
        let (orders, receipts) = rest
            .split_at_checked(k.saturating_mul(Delivered::SIZE))
            .ok_or_else(|| {
                bad(format!(
                    "{k} orders announced, {} bytes of them",
                    rest.len()
                ))
            })?;
        Ok(TickRecords {
            tick,
            orders: records_of(orders)?,
            receipts: records_of(receipts)?,
        })
    }
}

/// The records of an orders frame: `orders`, each numbered in the sending
/// host's port.
pub fn order_records(orders: &[Delivered]) -> Vec<u8> {
    let mut o = Out(Vec::with_capacity(orders.len() * Delivered::SIZE));
    for d in orders {
        d.put(&mut o);
    }
    o.0
}

/// The orders of an orders frame's records.
pub fn orders_of(records: &[u8]) -> Result<Vec<Delivered>, FrameError> {
    records_of(records)
}

fn records_of<T: Wire>(bytes: &[u8]) -> Result<Vec<T>, FrameError> {
    if !bytes.len().is_multiple_of(T::SIZE) {
        return Err(FrameError::Records(format!(
            "{} bytes are not a whole number of records of {} bytes ({})",
            bytes.len(),
            T::SIZE,
            T::NAME
        )));
    }
    bytes
        .chunks_exact(T::SIZE)
        .map(T::from_bytes)
        .collect::<Result<_, _>>()
        .map_err(|e| FrameError::Records(e.to_string()))
}

/// Appends the bytes of `f` to `out`.
pub fn encode(f: &Frame, out: &mut Vec<u8>) {
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FRAME_VERSION.to_le_bytes());
    out.push(f.kind as u8);
    out.push(0);
    out.extend_from_slice(&f.layout.to_le_bytes());
    out.extend_from_slice(&f.step.to_le_bytes());
    out.extend_from_slice(&f.host.to_le_bytes());
    out.push(f.swarm.len() as u8);
    out.extend_from_slice(f.swarm.as_bytes());
    out.push(f.dim as u8);
    out.extend_from_slice(&(f.states.len() as u32).to_le_bytes());
    if f.kind.has_records() {
        out.extend_from_slice(&(f.records.len() as u32).to_le_bytes());
        out.extend_from_slice(&f.records);
    }
    for (agent, x) in &f.states {
        out.extend_from_slice(&agent.to_le_bytes());
        for v in &x[..f.dim] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
}

impl<'a> Reader<'a> {
    fn take(&mut self, what: &'static str, need: usize) -> Result<&'a [u8], FrameError> {
        if self.bytes.len() < need {
            return Err(FrameError::Short {
                what,
                need,
                got: self.bytes.len(),
            });
        }
        let (head, rest) = self.bytes.split_at(need);
        self.bytes = rest;
        Ok(head)
    }

    fn array<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], FrameError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(what, N)?);
        Ok(a)
    }
}

/// The sending host and the kind byte of what looks like a frame, read
/// without any check: to name the sender of a frame [`decode`] refused.
pub fn peek(bytes: &[u8]) -> Option<(u8, u16)> {
    if bytes.len() < 32 || bytes[..4] != MAGIC {
        return None;
    }
    Some((bytes[6], u16::from_le_bytes([bytes[24], bytes[25]])))
}

/// Decodes a frame and checks it against `expect`: version, kind, layout,
/// swarm, step, sending host, dimension, agent ids, finite states, no bytes
/// left over. The first fault found is the error.
pub fn decode(bytes: &[u8], expect: &Expect<'_>) -> Result<Frame, FrameError> {
    let mut r = Reader { bytes };
    let magic = r.array::<4>("the magic")?;
    if magic != MAGIC {
        return Err(FrameError::Magic(magic));
    }
    let version = u16::from_le_bytes(r.array("the version")?);
    if version != FRAME_VERSION {
        return Err(FrameError::Version { got: version });
    }
    let [kind, _] = r.array::<2>("the kind")?;
    let kind = match Kind::of(kind) {
        Some(k) if expect.kinds.contains(&k) => k,
        _ => {
            return Err(FrameError::Kind {
                got: kind,
                want: expect.kinds.to_vec(),
            });
        }
    };
    let layout = u64::from_le_bytes(r.array("the layout hash")?);
    if layout != expect.layout {
        return Err(FrameError::Layout {
            got: layout,
            want: expect.layout,
        });
    }
    let step = u64::from_le_bytes(r.array("the step")?);
    let host = u16::from_le_bytes(r.array("the host")?);
    let [len] = r.array::<1>("the name's length")?;
    let name = r.take("the swarm name", usize::from(len))?;
    let swarm = std::str::from_utf8(name)
        .map_err(|e| FrameError::Name(e.to_string()))
        .and_then(|s| {
            agent::protocol::check_swarm_name(s)
                .map(|()| s.to_string())
                .map_err(|e| FrameError::Name(e.to_string()))
        })?;
    debug_assert!(swarm.len() <= MAX_NAME_LEN);
    if swarm != expect.swarm {
        return Err(FrameError::Swarm {
            got: swarm,
            want: expect.swarm.to_string(),
        });
    }
    if let Some(want) = expect.step
        && step != want
    {
        return Err(FrameError::Step { got: step, want });
    }
    if let Some(want) = expect.host
        && host != want
    {
        return Err(FrameError::Host { got: host, want });
    }
    let [dim] = r.array::<1>("the dimension")?;
    let dim = usize::from(dim);
    if dim != expect.dim || dim > MAX_DIM {
        return Err(FrameError::Dim {
            got: dim,
            want: expect.dim,
        });
    }
    let count = u32::from_le_bytes(r.array("the count")?) as usize;
    if count > MAX_AGENTS.min(expect.n) {
        return Err(FrameError::TooLarge {
            what: "states",
            got: count,
            max: MAX_AGENTS.min(expect.n),
        });
    }
    let records = if kind.has_records() {
        let len = u32::from_le_bytes(r.array("the records' length")?) as usize;
        if len > MAX_RECORDS {
            return Err(FrameError::TooLarge {
                what: "record bytes",
                got: len,
                max: MAX_RECORDS,
            });
        }
        r.take("the records", len)?.to_vec()
    } else {
        Vec::new()
    };
    let mut states = Vec::with_capacity(count);
    let mut previous: Option<u32> = None;
    for _ in 0..count {
        let agent = u32::from_le_bytes(r.array("an agent id")?);
        if agent as usize >= expect.n {
            return Err(FrameError::AgentRange { agent, n: expect.n });
        }
        if let Some(p) = previous
            && agent <= p
        {
            return Err(FrameError::AgentOrder { agent, previous: p });
        }
        previous = Some(agent);
        let mut x: State = [0.0; MAX_DIM];
        for (c, v) in x.iter_mut().enumerate().take(dim) {
            *v = f64::from_le_bytes(r.array("a state")?);
            if !v.is_finite() {
                return Err(FrameError::NotFinite {
                    agent,
                    component: c,
                    value: *v,
                });
            }
        }
        states.push((agent, x));
    }
    if !r.bytes.is_empty() {
        return Err(FrameError::Trailing(r.bytes.len()));
    }
    Ok(Frame {
        kind,
        swarm,
        layout,
        step,
        host,
        dim,
        records,
        states,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(v: &[f64]) -> State {
        let mut x = [0.0; MAX_DIM];
        x[..v.len()].copy_from_slice(v);
        x
    }

    fn frame(kind: Kind) -> Frame {
        Frame {
            kind,
            swarm: "demo".into(),
            layout: 0x1234_5678_9abc_def0,
            step: 41,
            host: 1,
            dim: 2,
            records: if kind.has_records() {
                vec![7, 0, 0, 0, 1, 2]
            } else {
                Vec::new()
            },
            states: vec![
                (10, state(&[1.5, -0.25])),
                (11, state(&[f64::MIN_POSITIVE, -0.0])),
                (19, state(&[1e300, 3.0])),
            ],
        }
    }

    fn expect(kind: Kind) -> Expect<'static> {
        let kinds: &'static [Kind] = match kind {
            Kind::States => &[Kind::States],
            Kind::Tick => &[Kind::Tick],
            Kind::Plan => &[Kind::Plan],
            Kind::Hello => &[Kind::Hello],
            Kind::Fault => &[Kind::Fault],
            Kind::Orders => &[Kind::Orders],
        };
        Expect {
            kinds,
            swarm: "demo",
            layout: 0x1234_5678_9abc_def0,
            step: Some(41),
            host: Some(1),
            dim: 2,
            n: 20,
        }
    }

    fn bytes(f: &Frame) -> Vec<u8> {
        let mut out = Vec::new();
        encode(f, &mut out);
        out
    }

    #[test]
    fn frames_round_trip_to_the_bit() {
        for kind in [
            Kind::States,
            Kind::Tick,
            Kind::Plan,
            Kind::Hello,
            Kind::Fault,
            Kind::Orders,
        ] {
            let f = frame(kind);
            let b = bytes(&f);
            let back = decode(&b, &expect(kind)).expect("decodes");
            assert_eq!(back, f);
            for ((_, x), (_, y)) in back.states.iter().zip(&f.states) {
                assert!(x.iter().zip(y).all(|(a, b)| a.to_bits() == b.to_bits()));
            }
        }
        // Up: 4 + 2 + 2 + 8 + 8 + 2 + 1 + 4 + 1 + 4 bytes of header, 20 per state.
        assert_eq!(bytes(&frame(Kind::States)).len(), 36 + 3 * 20);
    }

    #[test]
    fn every_malformed_frame_is_refused_with_its_reason() {
        let good = bytes(&frame(Kind::States));
        let e = expect(Kind::States);
        let with = |f: &dyn Fn(&mut Frame)| {
            let mut fr = frame(Kind::States);
            f(&mut fr);
            bytes(&fr)
        };
        let patched = |at: usize, v: u8| {
            let mut b = good.clone();
            b[at] = v;
            b
        };
        let cases: Vec<(Vec<u8>, Expect<'_>, &str)> = vec![
            (
                good[..3].to_vec(),
                e,
                "frame too short: the magic needs 4 bytes, 3 left",
            ),
            (
                good[..good.len() - 1].to_vec(),
                e,
                "frame too short: a state needs 8 bytes, 7 left",
            ),
            (patched(0, b'X'), e, "not a grounding-swarm frame"),
            (patched(4, 9), e, "frame version 9, this build reads 3"),
            (patched(6, 7), e, "frame kind 7, expected States"),
            (
                good.clone(),
                Expect {
                    kinds: &[Kind::Hello, Kind::Fault],
                    ..e
                },
                "frame kind 1, expected Hello or Fault",
            ),
            (
                good.clone(),
                expect(Kind::Tick),
                "frame kind 1, expected Tick",
            ),
            (
                good.clone(),
                Expect { layout: 1, ..e },
                "layout hash 0x123456789abcdef0, this host's is 0x0000000000000001",
            ),
            (
                good.clone(),
                Expect {
                    swarm: "other",
                    ..e
                },
                "frame of swarm \"demo\", this is \"other\"",
            ),
            (
                good.clone(),
                Expect {
                    step: Some(42),
                    ..e
                },
                "frame of step 41, expected step 42",
            ),
            (
                good.clone(),
                Expect { host: Some(0), ..e },
                "frame from host 1, expected host 0",
            ),
            (
                good.clone(),
                Expect { dim: 3, ..e },
                "frame of dimension 2, expected 3",
            ),
            (
                good.clone(),
                Expect { n: 15, ..e },
                "frame names agent 19, not in a swarm of 15",
            ),
            (
                with(&|f| f.swarm = "no spaces".into()),
                e,
                "not a swarm name",
            ),
            (
                with(&|f| f.states[1].0 = 10),
                e,
                "frame lists agent 10 after agent 10",
            ),
            (
                with(&|f| f.states[2].1[1] = f64::NAN),
                e,
                "agent 19, component 1, is NaN",
            ),
            (
                with(&|f| f.states[0].1[0] = f64::INFINITY),
                e,
                "agent 10, component 0, is inf",
            ),
            (
                [good.clone(), vec![0]].concat(),
                e,
                "frame has 1 bytes after its last state",
            ),
        ];
        for (b, e, says) in cases {
            let err = decode(&b, &e).expect_err(says).to_string();
            assert!(err.contains(says), "{says}: {err}");
        }
        // A count larger than the swarm is refused before anything is read for it.
        let mut b = good.clone();
        let count_at = 4 + 2 + 2 + 8 + 8 + 2 + 1 + 4 + 1;
        b[count_at..count_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        let err = decode(&b, &e).expect_err("count").to_string();
        assert!(
            err.contains("frame holds states 4294967295, at most 20"),
            "{err}"
        );
    }

    #[test]
    fn a_frame_checks_its_records_length() {
        let mut b = bytes(&frame(Kind::Tick));
        let at = 36;
        b[at..at + 4].copy_from_slice(&(MAX_RECORDS as u32 + 1).to_le_bytes());
        let err = decode(&b, &expect(Kind::Tick))
            .expect_err("records")
            .to_string();
        assert!(
            err.contains(&format!(
                "record bytes {}, at most {MAX_RECORDS}",
                MAX_RECORDS + 1
            )),
            "{err}"
        );
        // Longer than what is left: short, not read past the end.
        let mut b = bytes(&frame(Kind::Plan));
        b[at..at + 4].copy_from_slice(&1000u32.to_le_bytes());
        let err = decode(&b, &expect(Kind::Plan))
            .expect_err("short")
            .to_string();
        assert!(err.contains("the records needs 1000 bytes"), "{err}");
    }

    #[test]
    fn tick_and_order_records_round_trip_and_refuse_what_does_not_fit() {
        let mut tick = Tick::INITIAL;
        tick.step = 12;
        tick.orders = 2;
        let mut d = Delivered::NONE;
        d.sequence = 1;
        d.order.kind = agent::protocol::AttackOrder::FREEZE;
        d.order.origin = 2;
        d.order.c[1] = -0.5;
        let r = OrderReceipt {
            sequence: 0,
            applied: 300,
        };
        let t = TickRecords {
            tick,
            orders: vec![Delivered::NONE, d],
            receipts: vec![r, OrderReceipt::NONE],
        };
        let bytes = t.to_bytes();
        assert_eq!(TickRecords::from_bytes(&bytes).unwrap(), t);
        let bare = TickRecords {
            tick,
            orders: vec![],
            receipts: vec![],
        };
        assert_eq!(TickRecords::from_bytes(&bare.to_bytes()).unwrap(), bare);
        assert_eq!(orders_of(&order_records(&[d, d])).unwrap(), vec![d, d]);
        let why = |r: Result<TickRecords, FrameError>| r.unwrap_err().to_string();
        assert!(why(TickRecords::from_bytes(&bytes[..10])).contains("where a tick alone is"));
        assert!(
            why(TickRecords::from_bytes(&bytes[..Tick::SIZE + 2])).contains("no count of orders")
        );
        // More orders announced than the bytes hold.
        let mut more = bytes.clone();
        more[Tick::SIZE..Tick::SIZE + 4].copy_from_slice(&9u32.to_le_bytes());
        assert!(why(TickRecords::from_bytes(&more)).contains("9 orders announced"));
        // A receipt cut short.
        assert!(
            why(TickRecords::from_bytes(&bytes[..bytes.len() - 3]))
                .contains("(an order's receipt)")
        );
        assert!(
            orders_of(&order_records(&[d])[1..])
                .unwrap_err()
                .to_string()
                .contains("a delivered order")
        );
    }
}

//! # bridge
//!
//! One swarm across several hosts: iceoryx2 inside each host, one bridge
//! process per host between them, over zenoh — the only code of the project
//! that links it (it brings tokio: the agents and the coordinator stay free of
//! an async runtime). The coordinator's host is the hub of a star ([`hub`]);
//! every other host's bridge owns that host's boards ([`remote`]). What the
//! hosts must agree on:
//!
//! - the hosts file ([`rundir::hosts`], which the coordinator reads too) —
//!   which agents run where, how hosts reach each other, which host holds the
//!   coordinator — checked as a whole, and the layout hash every frame carries;
//! - [`frame`]: the bytes one host sends another (states and the host's
//!   attack orders up; the tick, the orders, the receipts and the boundary
//!   states down; the plan once), versioned and
//!   self-checking, so that a frame of another swarm, step or layout is an
//!   error, never a number used;
//! - [`link`]: the zenoh session, with the hosts file's endpoints only.

pub mod frame;
pub mod hub;
pub mod link;
pub mod meter;
pub mod remote;

use frame::{Expect, FrameError, Kind};
use rundir::hosts::Layout;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;
use thiserror::Error;

/// A send that takes this long is logged: the link backs up.
const SLOW_SEND: Duration = Duration::from_millis(100);

/// Silence after which a bridge gives up on the other side (the hub on a
/// host, a host on the hub): the agents' own patience with a silent
/// coordinator, so that a host's agents and its bridge stop together.
pub const SILENCE: Duration = Duration::from_millis(agent::protocol::COORDINATOR_SILENCE_MS);
/// The longest a bridge blocks on the link at a time while a frame is due
/// (one that comes wakes it at once, so this costs no latency): what it also
/// watches meanwhile — a signal, its agents' health, the hub's heartbeats, a
/// run aborted — is seen at most this late, and a paced swarm's bridge wakes
/// for nothing at most 50 times a second (1 ms here cost 2 % of a core at
/// `--rate 50`).
pub const LINK_WAIT: Duration = Duration::from_millis(20);

/// What a bridge knows of the run it serves.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a> {
    /// The hosts.
    pub layout: &'a Layout,
    /// This host's index.
    pub me: usize,
    /// The swarm.
    pub swarm: &'a str,
    /// The layout hash (hosts file and scenario) every frame carries.
    pub hash: u64,
    /// State dimension.
    pub dim: usize,
}

impl Context<'_> {
    /// The bytes of a frame of `kind` from this host.
    pub fn frame(
        &self,
        kind: Kind,
        step: u64,
        records: Vec<u8>,
        states: Vec<(u32, law::State)>,
    ) -> Vec<u8> {
        let f = frame::Frame {
            kind,
            swarm: self.swarm.to_string(),
            layout: self.hash,
            step,
            host: self.me as u16,
            dim: self.dim,
            records,
            states,
        };
        let mut bytes = Vec::new();
        frame::encode(&f, &mut bytes);
        bytes
    }

    /// Sends a frame of `kind` to host `to`: the one send of both roles. A
    /// send that blocked (a link that backs up) is logged with the host.
    pub fn send(
        &self,
        link: &impl link::Link,
        to: usize,
        kind: Kind,
        step: u64,
        records: Vec<u8>,
        states: Vec<(u32, law::State)>,
    ) -> Result<(), BridgeError> {
        let bytes = self.frame(kind, step, records, states);
        let t = std::time::Instant::now();
        link.send(to, &bytes)?;
        if t.elapsed() >= SLOW_SEND {
            tracing::warn!(
                host = %self.layout.hosts[to].name,
                ms = t.elapsed().as_millis() as u64,
                "a send to the host blocked"
            );
        }
        Ok(())
    }

    /// Says hello to host `to` at `step` (`protocol::NO_STEP` before the
    /// plan): this host lives.
    pub fn hello(&self, link: &impl link::Link, to: usize, step: u64) -> Result<(), BridgeError> {
        self.send(link, to, Kind::Hello, step, Vec::new(), Vec::new())
    }

    /// What a frame from host `from` must be.
    pub fn expect<'k>(&self, kinds: &'k [Kind], from: usize) -> Expect<'k>
    where
        Self: 'k,
    {
        Expect {
            host: Some(from as u16),
            ..self.any(kinds)
        }
    }

    /// What a frame from any host must be.
    pub fn any<'k>(&self, kinds: &'k [Kind]) -> Expect<'k>
    where
        Self: 'k,
    {
        Expect {
            kinds,
            swarm: self.swarm,
            layout: self.hash,
            step: None,
            host: None,
            dim: self.dim,
            n: self.layout.n,
        }
    }
}

/// Watches, from a thread of its own, when each host was last heard: a send
/// that blocks on a dead link (zenoh's blocking congestion control waits for
/// the link) must not keep the silence from being seen. When a host it
/// watches is silent for [`SILENCE`], it says so on stderr as the bridge's
/// error and ends the process with exit 1.
pub struct Watchdog {
    start: std::time::Instant,
    /// Milliseconds since `start` when each host was last heard; 0: not watched.
    heard: Vec<std::sync::atomic::AtomicU64>,
    step: std::sync::atomic::AtomicU64,
}

impl Watchdog {
    /// A watchdog of `hosts` hosts (none watched yet), running on a thread
    /// that speaks for host `me` of `layout`.
    pub fn start(layout: &Layout, me: usize) -> std::sync::Arc<Watchdog> {
        let w = std::sync::Arc::new(Watchdog {
            start: std::time::Instant::now(),
            heard: (0..layout.hosts.len())
                .map(|_| std::sync::atomic::AtomicU64::new(0))
                .collect(),
            step: std::sync::atomic::AtomicU64::new(0),
        });
        let names: Vec<String> = layout.hosts.iter().map(|h| h.name.clone()).collect();
        let watch = std::sync::Arc::clone(&w);
        std::thread::spawn(move || {
            loop {
                std::thread::sleep(Duration::from_millis(50));
                let now = watch.start.elapsed().as_millis() as u64;
                for (h, at) in watch.heard.iter().enumerate() {
                    let at = at.load(Ordering::Relaxed);
                    if at != 0 && now.saturating_sub(at) >= SILENCE.as_millis() as u64 {
                        let e = BridgeError::HostSilent {
                            host: names[h].clone(),
                            step: watch.step.load(Ordering::Relaxed),
                            silent: (now - at) as f64 / 1000.0,
                        };
                        eprintln!("bridge: host {}: error: {e}", names[me]);
                        std::process::exit(1);
                    }
                }
            }
        });
        w
    }

    /// Host `h` was heard now (and is watched from now on).
    pub fn heard(&self, h: usize) {
        let now = (self.start.elapsed().as_millis() as u64).max(1);
        if let Some(a) = self.heard.get(h) {
            a.store(now, Ordering::Relaxed);
        }
    }

    /// The step the run is at, for the error.
    pub fn at(&self, step: u64) {
        self.step.store(step, Ordering::Relaxed);
    }
}

/// The signal that asked this process to stop, if one did.
pub fn ended(signal: &AtomicUsize) -> Option<i32> {
    match signal.load(Ordering::Relaxed) {
        0 => None,
        s => Some(s as i32),
    }
}

/// Why a bridge stopped before the run's end.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum BridgeError {
    /// Occurs when SIGINT, SIGTERM or SIGHUP asked it to stop.
    #[error("stopped by signal {0}")]
    Signal(i32),
    /// Occurs when the coordinator's host never answered the hello.
    #[error(
        "the coordinator's host {hub:?} ({endpoint}) did not answer within {waited:.1} s (is its \
         coordinator running with this hosts file, and the port open?)"
    )]
    HubNeverAnswered {
        /// The hub's name.
        hub: String,
        /// Its endpoint.
        endpoint: String,
        /// Seconds waited.
        waited: f64,
    },
    /// Occurs when a frame is refused.
    #[error("a frame from host {from}: {err}")]
    Frame {
        /// The sender.
        from: String,
        /// Why it was refused.
        err: FrameError,
    },
    /// Occurs when the other side refused this host.
    #[error("refused by host {by:?}: {why}")]
    Refused {
        /// Who refused.
        by: String,
        /// Why.
        why: String,
    },
    /// Occurs when what the hub sent or holds does not fit the run.
    #[error("{0}")]
    Plan(String),
    /// Occurs when a host reports a fault.
    #[error("host {host:?} gave up at step {step}: {why}")]
    HostFault {
        /// The host.
        host: String,
        /// Its last step.
        step: u64,
        /// What it said.
        why: String,
    },
    /// Occurs when a host stops sending.
    #[error("host {host:?} is silent since step {step} ({silent:.1} s)")]
    HostSilent {
        /// The host.
        host: String,
        /// The last step issued.
        step: u64,
        /// Seconds of silence.
        silent: f64,
    },
    /// Occurs when the hub stops sending.
    #[error("the coordinator's host {hub:?} is silent since step {step} ({silent:.1} s)")]
    HubSilent {
        /// The hub.
        hub: String,
        /// The last step seen.
        step: u64,
        /// Seconds of silence.
        silent: f64,
    },
    /// Occurs when the coordinator's heartbeat stops.
    #[error("the coordinator is silent since step {step} ({silent:.1} s)")]
    CoordinatorSilent {
        /// The last step.
        step: u64,
        /// Seconds of silence.
        silent: f64,
    },
    /// Occurs when the coordinator ended the run without completing it.
    #[error("the coordinator ended the run before its end (at step {step})")]
    Aborted {
        /// The step.
        step: u64,
    },
    /// Occurs when this host's agents did not all publish x(0).
    #[error("agents {missing} of this host did not join within {waited:.1} s")]
    AgentsNeverJoined {
        /// The missing ids.
        missing: String,
        /// Seconds waited.
        waited: f64,
    },
    /// Occurs when an agent of this host exited.
    #[error("agent {id} exited at step {step} ({status})")]
    AgentDied {
        /// The agent.
        id: usize,
        /// The step.
        step: u64,
        /// How it ended.
        status: String,
    },
    /// Occurs when an agent cannot be started.
    #[error("starting agent {id} from {bin}: {err}")]
    Spawn {
        /// The agent.
        id: usize,
        /// The binary.
        bin: String,
        /// Why.
        err: String,
    },
    /// Occurs when the network fails.
    #[error(transparent)]
    Link(#[from] link::LinkError),
    /// Occurs when this host's boards cannot be made or used.
    #[error(transparent)]
    Run(#[from] runtime::error::RunError),
    /// Occurs when a board cannot be opened.
    #[error(transparent)]
    Ipc(#[from] agent::protocol::IpcError),
    /// Occurs when the swarm's name or root is not usable.
    #[error(transparent)]
    Protocol(#[from] agent::protocol::ProtocolError),
}

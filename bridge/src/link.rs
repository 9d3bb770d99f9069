//! The network between hosts: one zenoh session per bridge, in peer mode, with
//! the endpoints of the hosts file only — no multicast or gossip scouting, so
//! a bridge talks to the hosts it was told of and listens on its own address
//! alone. The coordinator's host is the hub of a star: every other host
//! connects to it, publishes its frames on `gs/v1/<swarm>/up/<host>` and
//! takes the hub's on `gs/v1/<swarm>/down/<host>`.
//!
//! [`Link`] is what the bridge's roles need of it (send to a host, receive the
//! next frame), so the exchange does not name zenoh.
//!
//! zenoh's low-latency transport (no batching: a third of the round trip
//! under load) carries no message longer than its batch, so a frame goes as
//! [`pieces`] of at most [`PIECE`] bytes, each headed by its index and count,
//! and is put together again by [`Reassembly`] (one publisher per key: its
//! pieces arrive in order).

use rundir::hosts::Layout;
use std::time::Duration;
use thiserror::Error;
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;

/// The version of the key space: a bridge of another never hears this one.
pub const KEY_VERSION: &str = "v2";
/// The most bytes of a frame one zenoh message carries: below the 65,535
/// bytes of a batch of zenoh's low-latency transport, with room for its
/// headers and the piece's.
pub const PIECE: usize = 60_000;
/// Bytes heading each piece: its index and the frame's count of pieces (u16 LE).
pub const PIECE_HEAD: usize = 4;

/// `frame` as the messages that carry it (one, for most frames).
pub fn pieces(frame: &[u8]) -> Vec<Vec<u8>> {
    let chunks: Vec<&[u8]> = if frame.is_empty() {
        vec![frame]
    } else {
        frame.chunks(PIECE).collect()
    };
    let count = chunks.len() as u16;
    chunks
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let mut m = Vec::with_capacity(PIECE_HEAD + c.len());
            m.extend_from_slice(&(i as u16).to_le_bytes());
            m.extend_from_slice(&count.to_le_bytes());
            m.extend_from_slice(c);
            m
        })
        .collect()
}

/// Frames being put together, by the key their pieces come on: at most one
/// per key, of at most the pieces of [`crate::frame::MAX_FRAME`] bytes (a
/// count beyond that is refused at its first piece, before anything is kept).
#[derive(Debug, Default)]
pub struct Reassembly {
    partial: std::collections::HashMap<String, (u16, u16, Vec<u8>)>,
}

/// The most pieces a frame can take.
pub const MAX_PIECES: usize = crate::frame::MAX_FRAME.div_ceil(PIECE);

impl Reassembly {
    /// Takes one message that came on `key`: the frame, once its last piece is in.
    pub fn take(&mut self, key: &str, message: &[u8]) -> Result<Option<Vec<u8>>, LinkError> {
        let bad = |why: String| LinkError::Receive(format!("a message on {key}: {why}"));
        let (head, body) = message.split_at_checked(PIECE_HEAD).ok_or_else(|| {
            bad(format!(
                "{} bytes, shorter than a piece's head",
                message.len()
            ))
        })?;
        let index = u16::from_le_bytes([head[0], head[1]]);
        let count = u16::from_le_bytes([head[2], head[3]]);
        if count == 0 || index >= count || body.len() > PIECE || usize::from(count) > MAX_PIECES {
            return Err(bad(format!(
                "piece {index} of {count} with {} bytes",
                body.len()
            )));
        }
        if count == 1 {
            if self.partial.remove(key).is_some() {
                return Err(bad("a whole frame where a piece was due".into()));
            }
            return Ok(Some(body.to_vec()));
        }
        let due = self.partial.get(key).map_or(0, |p| p.0);
        if index != due || self.partial.get(key).is_some_and(|p| p.1 != count) {
            self.partial.remove(key);
            return Err(bad(format!(
                "piece {index} of {count} where piece {due} was due"
            )));
        }
        let entry = self
            .partial
            .entry(key.to_string())
            .or_insert((0, count, Vec::new()));
        entry.0 += 1;
        entry.2.extend_from_slice(body);
        if entry.0 == count {
            Ok(self.partial.remove(key).map(|p| p.2))
        } else {
            Ok(None)
        }
    }
}

/// Why the network failed.
#[derive(Debug, Error)]
pub enum LinkError {
    /// Occurs when the session cannot be configured or opened.
    #[error("opening the zenoh session on {endpoint}: {why}")]
    Open {
        /// Where it was to listen.
        endpoint: String,
        /// zenoh's reason.
        why: String,
    },
    /// Occurs when a frame cannot be sent.
    #[error("sending to host {host:?}: {why}")]
    Send {
        /// The host.
        host: String,
        /// zenoh's reason.
        why: String,
    },
    /// Occurs when the session is closed under the receiver.
    #[error("receiving: {0}")]
    Receive(String),
}

/// Frames and bytes a link has carried each way.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Frames sent.
    pub frames_sent: u64,
    /// Their bytes.
    pub bytes_sent: u64,
    /// Frames received.
    pub frames_received: u64,
    /// Their bytes.
    pub bytes_received: u64,
}

/// What a bridge's role needs of the network.
pub trait Link {
    /// Sends `bytes` to host `to` (the hub sends to each host; a host sends
    /// only to the hub).
    fn send(&self, to: usize, bytes: &[u8]) -> Result<(), LinkError>;
    /// The next frame that arrived, waiting at most `timeout`.
    fn recv(&self, timeout: Duration) -> Result<Option<Vec<u8>>, LinkError>;
    /// What it has carried so far.
    fn counts(&self) -> Counts;
}

/// TLS with mutual certificates: the files of one host's credentials.
#[derive(Debug, Clone)]
pub struct Tls {
    /// The certificate authority every host's certificate is signed by.
    pub ca: std::path::PathBuf,
    /// This host's certificate.
    pub certificate: std::path::PathBuf,
    /// Its private key.
    pub key: std::path::PathBuf,
}

/// A bridge's zenoh session: publishers to the hosts it sends to, one
/// subscriber for what is sent to it.
pub struct Zenoh {
    // Dropped after the publishers and the subscriber (declaration order).
    publishers: Vec<Option<Publisher<'static>>>,
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    names: Vec<String>,
    /// The keys frames come on: the other hosts' `up` (the hub), this
    /// host's `down` (any other).
    inbound: Vec<String>,
    counts: std::cell::Cell<Counts>,
    reassembly: std::cell::RefCell<Reassembly>,
    _session: zenoh::Session,
}

/// The key host `host` of swarm `swarm` receives on (`down`) or sends on (`up`).
pub fn key(swarm: &str, direction: &str, host: &str) -> String {
    format!("gs/{KEY_VERSION}/{swarm}/{direction}/{host}")
}

impl Zenoh {
    /// Opens host `me`'s session of `layout` for swarm `swarm`: it listens on
    /// its endpoint; a host other than the hub connects to the hub's.
    pub fn open(
        layout: &Layout,
        me: usize,
        swarm: &str,
        tls: Option<&Tls>,
    ) -> Result<Zenoh, LinkError> {
        let host = &layout.hosts[me];
        let fail = |why: String| LinkError::Open {
            endpoint: host.endpoint.to_string(),
            why,
        };
        let hub = layout.coordinator;
        let mut config = zenoh::Config::default();
        let mut set = |key: &str, value: String| {
            config
                .insert_json5(key, &value)
                .map_err(|e| fail(format!("{key}: {e}")))
        };
        let json = |s: &str| serde_json_string(s);
        set("mode", json("peer"))?;
        set(
            "listen/endpoints",
            format!("[{}]", json(&host.endpoint.to_string())),
        )?;
        let connect = if me == hub {
            Vec::new()
        } else {
            vec![json(&layout.hosts[hub].endpoint.to_string())]
        };
        set("connect/endpoints", format!("[{}]", connect.join(",")))?;
        // Keep trying the hub while it is not up yet.
        set("connect/timeout_ms", "-1".into())?;
        set("scouting/multicast/enabled", "false".into())?;
        set("scouting/gossip/enabled", "false".into())?;
        // No admin space, no timestamps: nothing but our keys on the wire.
        set("adminspace/enabled", "false".into())?;
        // One frame per host and direction per step, each awaited: zenoh's
        // low-latency transport (no batching, no priority queues) suits it.
        set("transport/unicast/lowlatency", "true".into())?;
        set("transport/unicast/qos/enabled", "false".into())?;
        if let Some(t) = tls {
            let path = |p: &std::path::Path| json(&p.display().to_string());
            set("transport/link/tls/root_ca_certificate", path(&t.ca))?;
            set(
                "transport/link/tls/listen_certificate",
                path(&t.certificate),
            )?;
            set("transport/link/tls/listen_private_key", path(&t.key))?;
            set(
                "transport/link/tls/connect_certificate",
                path(&t.certificate),
            )?;
            set("transport/link/tls/connect_private_key", path(&t.key))?;
            set("transport/link/tls/enable_mtls", "true".into())?;
            // Hosts are named by IP address in the hosts file, not by DNS.
            set("transport/link/tls/verify_name_on_connect", "false".into())?;
            // A tls host takes tls links only.
            set("transport/link/protocols", format!("[{}]", json("tls")))?;
        }
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| fail(e.to_string()))?;
        let names: Vec<String> = layout.hosts.iter().map(|h| h.name.clone()).collect();
        let mut publishers = Vec::with_capacity(layout.hosts.len());
        for (h, other) in layout.hosts.iter().enumerate() {
            let to = if me == hub && h != hub {
                Some(key(swarm, "down", &other.name))
            } else if me != hub && h == hub {
                Some(key(swarm, "up", &host.name))
            } else {
                None
            };
            publishers.push(match to {
                Some(k) => Some(
                    session
                        .declare_publisher(k)
                        .congestion_control(CongestionControl::Block)
                        .express(true)
                        .wait()
                        .map_err(|e| fail(e.to_string()))?,
                ),
                None => None,
            });
        }
        let listen = if me == hub {
            key(swarm, "up", "*")
        } else {
            key(swarm, "down", &host.name)
        };
        let subscriber = session
            .declare_subscriber(listen)
            .wait()
            .map_err(|e| fail(e.to_string()))?;
        let inbound = if me == hub {
            (layout.hosts.iter().enumerate())
                .filter(|(h, _)| *h != hub)
                .map(|(_, other)| key(swarm, "up", &other.name))
                .collect()
        } else {
            vec![key(swarm, "down", &host.name)]
        };
        Ok(Zenoh {
            publishers,
            subscriber,
            names,
            inbound,
            counts: std::cell::Cell::default(),
            reassembly: std::cell::RefCell::default(),
            _session: session,
        })
    }
}

fn serde_json_string(s: &str) -> String {
    // JSON5 accepts a JSON string; the endpoints and paths here hold no
    // control characters, but quotes and backslashes are escaped all the same.
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

impl Link for Zenoh {
    fn send(&self, to: usize, bytes: &[u8]) -> Result<(), LinkError> {
        let name = || self.names.get(to).cloned().unwrap_or_default();
        let Some(Some(p)) = self.publishers.get(to) else {
            return Err(LinkError::Send {
                host: name(),
                why: "no route to that host from this one (the hub is the star's centre)".into(),
            });
        };
        let mut c = self.counts.get();
        for piece in pieces(bytes) {
            c.bytes_sent += piece.len() as u64;
            p.put(piece).wait().map_err(|e| LinkError::Send {
                host: name(),
                why: e.to_string(),
            })?;
        }
        c.frames_sent += 1;
        self.counts.set(c);
        Ok(())
    }

    fn recv(&self, timeout: Duration) -> Result<Option<Vec<u8>>, LinkError> {
        let until = std::time::Instant::now() + timeout;
        loop {
            let left = until.saturating_duration_since(std::time::Instant::now());
            let sample = if left.is_zero() {
                self.subscriber.try_recv()
            } else {
                self.subscriber.recv_timeout(left)
            }
            .map_err(|e| LinkError::Receive(e.to_string()))?;
            let Some(sample) = sample else {
                return Ok(None);
            };
            let message = sample.payload().to_bytes();
            let mut c = self.counts.get();
            c.bytes_received += message.len() as u64;
            let on = sample.key_expr().as_str();
            if !self.inbound.iter().any(|k| k == on) {
                // `up/*` matches any name: no host of this swarm sends there,
                // and nothing of it is kept.
                tracing::warn!(
                    key = on,
                    bytes = message.len(),
                    "a message on a key no host sends on, ignored"
                );
                self.counts.set(c);
                continue;
            }
            let frame = self.reassembly.borrow_mut().take(on, &message)?;
            if frame.is_some() {
                c.frames_received += 1;
            }
            self.counts.set(c);
            if frame.is_some() {
                return Ok(frame);
            }
        }
    }

    fn counts(&self) -> Counts {
        self.counts.get()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(len: usize) -> Vec<u8> {
        (0..len).map(|i| (i * 7 % 251) as u8).collect()
    }

    #[test]
    fn a_frame_goes_in_pieces_no_longer_than_a_piece_and_comes_back_whole() {
        for len in [0, 1, PIECE - 1, PIECE, PIECE + 1, 3 * PIECE + 17] {
            let f = frame(len);
            let ps = pieces(&f);
            assert_eq!(ps.len(), len.div_ceil(PIECE).max(1), "{len}");
            assert!(ps.iter().all(|p| p.len() <= PIECE_HEAD + PIECE));
            let mut r = Reassembly::default();
            let mut got = None;
            for (i, p) in ps.iter().enumerate() {
                let out = r.take("k", p).expect("a piece in order");
                assert_eq!(out.is_some(), i + 1 == ps.len(), "{len}: piece {i}");
                got = got.or(out);
            }
            assert_eq!(got, Some(f), "{len}");
        }
    }

    #[test]
    fn pieces_of_two_keys_interleave_and_pieces_out_of_order_are_refused() {
        let (a, b) = (frame(2 * PIECE + 5), frame(PIECE + 9));
        let (pa, pb) = (pieces(&a), pieces(&b));
        let mut r = Reassembly::default();
        assert_eq!(r.take("a", &pa[0]).expect("a0"), None);
        assert_eq!(r.take("b", &pb[0]).expect("b0"), None);
        assert_eq!(r.take("a", &pa[1]).expect("a1"), None);
        assert_eq!(r.take("b", &pb[1]).expect("b1"), Some(b));
        assert_eq!(r.take("a", &pa[2]).expect("a2"), Some(a.clone()));
        // Out of order, short, or a whole frame where a piece was due.
        let mut r = Reassembly::default();
        let e = r.take("a", &pa[1]).expect_err("piece 1 first").to_string();
        assert!(e.contains("piece 1 of 3 where piece 0 was due"), "{e}");
        let e = r.take("a", &[1, 0]).expect_err("short").to_string();
        assert!(e.contains("shorter than a piece's head"), "{e}");
        let e = r.take("a", &[3, 0, 2, 0]).expect_err("index").to_string();
        assert!(e.contains("piece 3 of 2"), "{e}");
        // More pieces than the largest frame takes: refused at the first,
        // nothing kept (a peer cannot make the bridge hold gigabytes).
        let count = (MAX_PIECES + 1) as u16;
        let mut first = vec![0, 0];
        first.extend_from_slice(&count.to_le_bytes());
        first.extend_from_slice(&[7; PIECE]);
        let e = r.take("z", &first).expect_err("too many").to_string();
        assert!(e.contains(&format!("piece 0 of {count}")), "{e}");
        assert!(r.partial.is_empty(), "nothing kept of it");
        r.take("a", &pa[0]).expect("a0");
        let e = r
            .take("a", &pieces(&[1, 2])[0])
            .expect_err("whole")
            .to_string();
        assert!(e.contains("a whole frame where a piece was due"), "{e}");
    }
}

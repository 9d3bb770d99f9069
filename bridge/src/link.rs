//! The network between hosts: one zenoh session per bridge, in peer mode, with
//! the endpoints of the hosts file only — no multicast or gossip scouting, so
//! a bridge talks to the hosts it was told of and listens on its own address
//! alone. The coordinator's host is the hub of a star: every other host
//! connects to it, publishes its frames on `gs/v1/<swarm>/up/<host>` and
//! takes the hub's on `gs/v1/<swarm>/down/<host>`.
//!
//! [`Link`] is what the bridge's roles need of it (send to a host, receive the
//! next frame), so the exchange does not name zenoh.

use rundir::hosts::Layout;
use std::time::Duration;
use thiserror::Error;
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;

/// The version of the key space: a bridge of another never hears this one.
pub const KEY_VERSION: &str = "v1";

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

/// What a bridge's role needs of the network.
pub trait Link {
    /// Sends `bytes` to host `to` (the hub sends to each host; a host sends
    /// only to the hub).
    fn send(&self, to: usize, bytes: &[u8]) -> Result<(), LinkError>;
    /// The next frame that arrived, waiting at most `timeout`.
    fn recv(&self, timeout: Duration) -> Result<Option<Vec<u8>>, LinkError>;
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
        Ok(Zenoh {
            publishers,
            subscriber,
            names,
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
        p.put(bytes.to_vec()).wait().map_err(|e| LinkError::Send {
            host: name(),
            why: e.to_string(),
        })
    }

    fn recv(&self, timeout: Duration) -> Result<Option<Vec<u8>>, LinkError> {
        let sample = if timeout.is_zero() {
            self.subscriber.try_recv()
        } else {
            self.subscriber.recv_timeout(timeout)
        }
        .map_err(|e| LinkError::Receive(e.to_string()))?;
        Ok(sample.map(|s| s.payload().to_bytes().into_owned()))
    }
}

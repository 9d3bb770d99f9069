//! The hosts file: which agents run on which host and how the hosts reach each
//! other. The scenario itself does not change; the same file is given to the
//! coordinator (`--hosts`) and to every bridge, and its [`Layout::hash`] is in
//! every frame, so hosts started with different files refuse each other.
//!
//! ```toml
//! insecure = true                  # tcp/ endpoints: only where nobody else reaches the network
//! [[host]]
//! name = "a"                       # holds the coordinator (the first, unless one says coordinator = true)
//! agents = "0-9"
//! endpoint = "tcp/10.0.0.1:7447"
//!
//! [[host]]
//! name = "b"
//! agents = "10-19"
//! endpoint = "tcp/10.0.0.2:7447"
//! ```

use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use thiserror::Error;

/// Most hosts one swarm spans.
pub const MAX_HOSTS: usize = 64;
/// Longest host name.
pub const MAX_HOST_NAME: usize = 32;

/// What one bridge did over a run's steps, from its first step to the run's
/// end (`bridge --stats FILE` writes it as JSON; `coordinator bench --hosts`
/// reads its own bridge's): the frames and bytes it exchanged with the other
/// hosts and the CPU its process took, every thread counted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BridgeStats {
    /// The host it serves.
    pub host: String,
    /// Steps it went through.
    pub steps: u64,
    /// Seconds from its first step to the end.
    pub seconds: f64,
    /// CPU seconds its process took meanwhile.
    pub cpu_s: f64,
    /// Frames it sent.
    pub frames_sent: u64,
    /// Their bytes.
    pub bytes_sent: u64,
    /// Frames it received.
    pub frames_received: u64,
    /// Their bytes.
    pub bytes_received: u64,
    /// Mean µs a step waited on the other side: at the hub, from a step's
    /// tick sent to the last host's states received (the network both ways
    /// and the other hosts' agents); at another host, from the tick received
    /// to its agents' states sent (its agents' step and its own waking).
    pub answer_mean_us: f64,
}

/// What is wrong with a hosts file, named.
#[derive(Debug, Error, PartialEq)]
pub enum HostsError {
    /// Occurs when the text is not TOML of the hosts file's shape.
    #[error("hosts file: {0}")]
    Syntax(String),
    /// Occurs when a host's field is out of range or malformed.
    #[error("hosts file: host {host:?}: {why}")]
    Host {
        /// The host's name (or its index when the name is the fault).
        host: String,
        /// What is wrong.
        why: String,
    },
    /// Occurs when the hosts do not split the swarm's agents exactly.
    #[error("hosts file: {0}")]
    Layout(String),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    /// tcp/ endpoints: the swarm unauthenticated, for a network nobody else
    /// reaches (the emulated hosts of one machine).
    #[serde(default)]
    insecure: bool,
    host: Vec<HostSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct HostSpec {
    name: String,
    agents: String,
    endpoint: String,
    #[serde(default)]
    coordinator: bool,
}

/// How a host is reached: zenoh's endpoint syntax, `tcp/IP:PORT` or `tls/IP:PORT`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    /// `tcp` or `tls`.
    pub protocol: String,
    /// Address and port (an IP address: no name lookup at run time).
    pub addr: SocketAddr,
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.protocol, self.addr)
    }
}

fn endpoint(text: &str) -> Result<Endpoint, String> {
    let (protocol, addr) = text
        .split_once('/')
        .ok_or_else(|| format!("endpoint {text:?}: write tcp/IP:PORT or tls/IP:PORT"))?;
    if protocol != "tcp" && protocol != "tls" {
        return Err(format!(
            "endpoint {text:?}: the protocol is tcp or tls, not {protocol:?}"
        ));
    }
    let addr: SocketAddr = addr
        .parse()
        .map_err(|_| format!("endpoint {text:?}: {addr:?} is not IP:PORT"))?;
    if addr.port() == 0 {
        return Err(format!(
            "endpoint {text:?}: port 0 is not a port to listen on"
        ));
    }
    Ok(Endpoint {
        protocol: protocol.to_string(),
        addr,
    })
}

/// Agent ids written as ranges, `"0-9,12,14-15"`, ascending and disjoint.
fn agent_ranges(text: &str, n: usize) -> Result<Vec<usize>, String> {
    let mut ids = Vec::new();
    for part in text.split(',').map(str::trim) {
        let bad = || format!("agents {text:?}: {part:?} is not an id or a range a-b");
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (
                a.trim().parse().map_err(|_| bad())?,
                b.trim().parse().map_err(|_| bad())?,
            ),
            None => {
                let v: usize = part.parse().map_err(|_| bad())?;
                (v, v)
            }
        };
        if lo > hi {
            return Err(format!(
                "agents {text:?}: the range {part:?} runs backwards"
            ));
        }
        if hi >= n {
            return Err(format!(
                "agents {text:?}: agent {hi} is not in a swarm of {n}"
            ));
        }
        if ids.last().is_some_and(|&last| lo <= last) {
            return Err(format!(
                "agents {text:?}: {part:?} is not above the ids before it (write them ascending, once each)"
            ));
        }
        ids.extend(lo..=hi);
    }
    Ok(ids)
}

/// One host of the layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Host {
    /// Its name (`[A-Za-z0-9_-]`, at most [`MAX_HOST_NAME`]).
    pub name: String,
    /// The agents it runs, ascending.
    pub agents: Vec<usize>,
    /// Where its bridge listens.
    pub endpoint: Endpoint,
}

/// Which agents run where: every agent on exactly one host, one host holding
/// the coordinator.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// The hosts, in the file's order.
    pub hosts: Vec<Host>,
    /// Index of the coordinator's host.
    pub coordinator: usize,
    /// N.
    pub n: usize,
    /// Whether the hosts talk unauthenticated (tcp/ endpoints).
    pub insecure: bool,
}

impl Layout {
    /// Parses and checks a hosts file for a swarm of `n` agents.
    pub fn parse(text: &str, n: usize) -> Result<Layout, HostsError> {
        let file: File =
            toml::from_str(text).map_err(|e| HostsError::Syntax(e.message().to_string()))?;
        if file.host.is_empty() {
            return Err(HostsError::Layout("no [[host]]".into()));
        }
        if file.host.len() > MAX_HOSTS {
            return Err(HostsError::Layout(format!(
                "{} hosts; at most {MAX_HOSTS}",
                file.host.len()
            )));
        }
        let mut owner: Vec<Option<usize>> = vec![None; n];
        let mut hosts = Vec::with_capacity(file.host.len());
        for (h, spec) in file.host.iter().enumerate() {
            let fail = |why: String| HostsError::Host {
                host: if spec.name.is_empty() {
                    format!("#{h}")
                } else {
                    spec.name.clone()
                },
                why,
            };
            let name_ok = !spec.name.is_empty()
                && spec.name.len() <= MAX_HOST_NAME
                && spec
                    .name
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
            if !name_ok {
                return Err(fail(format!(
                    "the name is 1 to {MAX_HOST_NAME} characters from A-Z a-z 0-9 _ -"
                )));
            }
            if let Some(other) = hosts.iter().position(|x: &Host| x.name == spec.name) {
                return Err(fail(format!("the name is host #{other}'s too")));
            }
            let agents = agent_ranges(&spec.agents, n).map_err(fail)?;
            if agents.is_empty() {
                return Err(fail("runs no agent".into()));
            }
            for &a in &agents {
                if let Some(o) = owner[a].replace(h) {
                    return Err(fail(format!(
                        "agent {a} is on host {:?} too",
                        file.host[o].name
                    )));
                }
            }
            let endpoint = endpoint(&spec.endpoint).map_err(fail)?;
            if let Some(other) = hosts.iter().find(|x: &&Host| x.endpoint == endpoint) {
                return Err(fail(format!(
                    "endpoint {endpoint} is host {:?}'s too",
                    other.name
                )));
            }
            hosts.push(Host {
                name: spec.name.clone(),
                agents,
                endpoint,
            });
        }
        if let Some(a) = owner.iter().position(Option::is_none) {
            return Err(HostsError::Layout(format!(
                "agent {a} of {n} is on no host (every agent runs on exactly one)"
            )));
        }
        // Peers authenticate unless the file says they need not.
        let tls = hosts
            .iter()
            .filter(|h| h.endpoint.protocol == "tls")
            .count();
        if tls != 0 && tls != hosts.len() {
            return Err(HostsError::Layout(
                "the endpoints mix tcp/ and tls/: every host uses one protocol".into(),
            ));
        }
        if tls == 0 && !file.insecure {
            return Err(HostsError::Layout(
                "tcp/ endpoints carry the swarm unauthenticated: use tls/ endpoints with mutual \
                 certificates (scripts/tls-credentials.sh makes them), or say insecure = true \
                 above the [[host]] tables for a network nobody else reaches"
                    .into(),
            ));
        }
        if tls != 0 && file.insecure {
            return Err(HostsError::Layout(
                "insecure = true with tls/ endpoints: insecure is for tcp/ ones".into(),
            ));
        }
        let named: Vec<usize> = file
            .host
            .iter()
            .enumerate()
            .filter(|(_, s)| s.coordinator)
            .map(|(i, _)| i)
            .collect();
        let coordinator = match named.as_slice() {
            [] => 0,
            [one] => *one,
            _ => {
                return Err(HostsError::Layout(format!(
                    "{} hosts say coordinator = true; one holds it",
                    named.len()
                )));
            }
        };
        Ok(Layout {
            hosts,
            coordinator,
            n,
            insecure: file.insecure,
        })
    }

    /// The host that runs agent `a`.
    pub fn host_of(&self, a: usize) -> Option<usize> {
        self.hosts
            .iter()
            .position(|h| h.agents.binary_search(&a).is_ok())
    }

    /// The host called `name`.
    pub fn host(&self, name: &str) -> Option<usize> {
        self.hosts.iter().position(|h| h.name == name)
    }

    /// A 64-bit FNV-1a hash of everything the hosts must agree on — N, every
    /// host's name, agents and endpoint in order, the coordinator's host —
    /// combined with `scenario`, the text of the scenario file every host was
    /// given: frames carry it, so a host started with another hosts file or
    /// scenario is refused by name. (The plan itself travels as the bytes the
    /// coordinator built, never re-derived.)
    pub fn hash(&self, scenario: &[u8]) -> u64 {
        let mut h = Fnv::new();
        h.write(&(self.n as u64).to_le_bytes());
        h.write(&(self.coordinator as u64).to_le_bytes());
        h.write(&[u8::from(self.insecure)]);
        for host in &self.hosts {
            h.write(&(host.name.len() as u64).to_le_bytes());
            h.write(host.name.as_bytes());
            h.write(&(host.agents.len() as u64).to_le_bytes());
            for &a in &host.agents {
                h.write(&(a as u64).to_le_bytes());
            }
            h.write(host.endpoint.to_string().as_bytes());
            h.write(&[0]);
        }
        h.write(&(scenario.len() as u64).to_le_bytes());
        h.write(scenario);
        h.0
    }
}

/// FNV-1a, 64 bits: stable across machines and versions (std's hasher is not).
struct Fnv(u64);

impl Fnv {
    fn new() -> Fnv {
        Fnv(0xcbf2_9ce4_8422_2325)
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = "insecure = true\n[[host]]\nname = \"a\"\nagents = \"0-9\"\nendpoint = \"tcp/10.201.0.1:7447\"\n\
                       [[host]]\nname = \"b\"\nagents = \"10-19\"\nendpoint = \"tcp/10.201.0.2:7447\"\n";

    #[test]
    fn a_two_host_layout_reads_and_hashes_stably() {
        let l = Layout::parse(TWO, 20).expect("layout");
        assert_eq!(l.hosts.len(), 2);
        assert_eq!(l.coordinator, 0);
        assert_eq!(l.host_of(9), Some(0));
        assert_eq!(l.host_of(10), Some(1));
        assert_eq!(l.host("b"), Some(1));
        assert_eq!(l.hosts[1].endpoint.to_string(), "tcp/10.201.0.2:7447");
        // The hash is pinned: it is part of the wire format.
        assert_eq!(
            l.hash(b"plan"),
            Layout::parse(TWO, 20).expect("again").hash(b"plan")
        );
        assert_eq!(
            l.hash(b"plan"),
            0x717f_d3fa_5071_0fdf,
            "{:#x}",
            l.hash(b"plan")
        );
        // FNV-1a itself, against its published test vector.
        let mut f = Fnv::new();
        f.write(b"a");
        assert_eq!(f.0, 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn anything_the_hosts_must_agree_on_changes_the_hash() {
        let base = Layout::parse(TWO, 20).expect("layout").hash(b"plan");
        let moved = TWO.replace("0-9", "0-8").replace("10-19", "9-19");
        let renamed = TWO.replace("\"b\"", "\"c\"");
        let other_port = TWO.replace("7447\"\n[[host]]", "7448\"\n[[host]]");
        let coordinator_b = TWO.replace(
            "agents = \"10-19\"",
            "agents = \"10-19\"\ncoordinator = true",
        );
        for text in [&moved, &renamed, &other_port, &coordinator_b] {
            let h = Layout::parse(text, 20).expect("layout").hash(b"plan");
            assert_ne!(h, base, "{text}");
        }
        let l = Layout::parse(TWO, 20).expect("layout");
        assert_ne!(l.hash(b"plan"), l.hash(b"plan2"), "another plan");
    }

    #[test]
    fn every_fault_of_a_hosts_file_is_named() {
        let cases = [
            (
                TWO.replace("10-19", "10-18"),
                "agent 19 of 20 is on no host",
            ),
            (TWO.replace("10-19", "9-19"), "agent 9 is on host \"a\" too"),
            (
                TWO.replace("10-19", "10-20"),
                "agent 20 is not in a swarm of 20",
            ),
            (TWO.replace("10-19", "19-10"), "runs backwards"),
            (
                TWO.replace("10-19", "15-19,10-14"),
                "not above the ids before it",
            ),
            (
                TWO.replace("10-19", "ten"),
                "\"ten\" is not an id or a range",
            ),
            (TWO.replace("\"b\"", "\"a\""), "the name is host #0's too"),
            (
                TWO.replace("\"b\"", "\"b c\""),
                "the name is 1 to 32 characters",
            ),
            (
                TWO.replace("tcp/10.201.0.2", "udp/10.201.0.2"),
                "the protocol is tcp or tls",
            ),
            (
                TWO.replace("10.201.0.2:7447", "host-b:7447"),
                "is not IP:PORT",
            ),
            (
                TWO.replace("10.201.0.2:7447", "10.201.0.1:7447"),
                "is host \"a\"'s too",
            ),
            (TWO.replace("10.201.0.2:7447", "10.201.0.2:0"), "port 0"),
            (
                TWO.replace("name = \"b\"", "name = \"b\"\nweight = 1"),
                "unknown field",
            ),
            (
                TWO.replace("agents = \"0-9\"", "agents = \"0-9\"\ncoordinator = true")
                    .replace(
                        "agents = \"10-19\"",
                        "agents = \"10-19\"\ncoordinator = true",
                    ),
                "2 hosts say coordinator = true",
            ),
            ("".to_string(), "missing field"),
            (
                TWO.replace("insecure = true\n", ""),
                "tcp/ endpoints carry the swarm unauthenticated",
            ),
            (
                TWO.replace("tcp/10.201.0.2", "tls/10.201.0.2"),
                "the endpoints mix tcp/ and tls/",
            ),
            (
                TWO.replace("tcp/", "tls/"),
                "insecure = true with tls/ endpoints",
            ),
        ];
        for (text, says) in cases {
            let e = Layout::parse(&text, 20).expect_err(says).to_string();
            assert!(e.contains(says), "{says}: {e}");
        }
    }
}

//! A zenoh peer without the swarm's credentials that tries to take part: it
//! connects to a bridge's endpoint and publishes forged frames — states and
//! an attack order for the hub, a tick for a host — on the swarm's keys for a few seconds, then
//! says how many peers it ever had. `scripts/hosts.sh --tls --intruder` runs it
//! against a swarm with TLS and mutual certificates: it must have none, and
//! the swarm must end bit-equal to the reference.
//!
//! `intruder SWARM HOST ENDPOINT SECONDS [CA]`: with CA it trusts the swarm's
//! certificate authority (it knows whom it talks to) but has no certificate of
//! its own to show.

use bridge::frame::{Frame, Kind, encode};
use bridge::link::key;
use std::time::{Duration, Instant};
use zenoh::Wait;

fn main() -> zenoh::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let (swarm, host, endpoint, seconds, ca) = match args.as_slice() {
        [_, s, h, e, t] => (s, h, e, t, None),
        [_, s, h, e, t, ca] => (s, h, e, t, Some(ca)),
        _ => return Err("usage: intruder SWARM HOST ENDPOINT SECONDS [CA]".into()),
    };
    let seconds: f64 = seconds.parse()?;
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", "\"peer\"")?;
    config.insert_json5("listen/endpoints", "[]")?;
    config.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))?;
    config.insert_json5("connect/timeout_ms", "-1")?;
    config.insert_json5("scouting/multicast/enabled", "false")?;
    // A TLS client with no certificate of its own.
    config.insert_json5("transport/link/tls/verify_name_on_connect", "false")?;
    if let Some(ca) = ca {
        config.insert_json5(
            "transport/link/tls/root_ca_certificate",
            &format!("\"{ca}\""),
        )?;
    }
    let session = zenoh::open(config).wait()?;
    let forged = |kind: Kind, step: u64| {
        let f = Frame {
            kind,
            swarm: swarm.clone(),
            // Any hash: the intruder does not know the layout's.
            layout: 0,
            step,
            host: 1,
            dim: 2,
            records: match kind {
                // Agent 0 frozen at 1e6 from step 1.
                Kind::Orders => {
                    let mut d = agent::protocol::Delivered::NONE;
                    d.sequence = 0;
                    d.order.kind = agent::protocol::AttackOrder::FREEZE;
                    d.order.targets[0] = 1;
                    d.order.at = 1;
                    d.order.c = [1e6; law::MAX_DIM];
                    d.order.flags = 1;
                    bridge::frame::order_records(&[d])
                }
                _ => Vec::new(),
            },
            states: match kind {
                Kind::Orders => Vec::new(),
                _ => (0..20).map(|i| (i, [1e6; law::MAX_DIM])).collect(),
            },
        };
        let mut bytes = Vec::new();
        encode(&f, &mut bytes);
        bytes
    };
    let start = Instant::now();
    let (mut sent, mut peers) = (0u64, 0usize);
    while start.elapsed().as_secs_f64() < seconds {
        let step = sent;
        session
            .put(key(swarm, "up", host), forged(Kind::States, step))
            .wait()?;
        session
            .put(key(swarm, "up", host), forged(Kind::Orders, step))
            .wait()?;
        session
            .put(key(swarm, "down", host), forged(Kind::Tick, step))
            .wait()?;
        sent += 3;
        peers = peers.max(session.info().peers_zid().wait().count());
        std::thread::sleep(Duration::from_millis(10));
    }
    println!("intruder: {sent} forged frames published, {peers} peers reached");
    Ok(())
}

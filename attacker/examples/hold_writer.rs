//! A fault for the tests: an attacker that takes the attack port's one writer
//! and holds it until it is killed — the window in which a killed attacker
//! leaves the writer behind, held open for as long as a test needs.
//! `hold_writer SWARM` prints "holding" once it holds it.

use agent::protocol;
use std::io::Write;
use std::time::Duration;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let swarm = std::env::args().nth(1).ok_or("usage: hold_writer SWARM")?;
    let cfg = protocol::swarm_config(&swarm)?;
    let node = protocol::swarm_node(&cfg, &protocol::attacker_node_name(std::process::id()))?;
    let service = node
        .service_builder(&protocol::attack_service(&swarm)?)
        .blackboard_opener::<u64>()
        .max_readers(1)
        .max_nodes(1)
        .open()?;
    let _writer = service.writer_builder().create()?;
    println!("holding");
    std::io::stdout().flush()?;
    loop {
        std::thread::sleep(Duration::from_secs(1));
    }
}

//! One swarm across emulated hosts: `scripts/hosts.sh` runs the real binaries
//! in network namespaces with private `/dev/shm` (so the only path between
//! hosts is the network), and the run must equal the in-process reference bit
//! for bit — the section 6.2 network over two hosts and over three, and the
//! section 6.3 story over two and over three, with the attacked agent on one
//! host and the agents the defender grounds on another, and the noisy story
//! over two. And the faults, each on host b of two: its bridge
//! SIGKILLed mid-run, its link cut, a host that never joins, a host started
//! with another scenario — the coordinator exits 1 within 5 s naming the host
//! (and the step), host b's agents are gone within 5 s, and the next run of
//! the same name on the same hosts (their /dev/shm kept) starts clean and
//! ends bit-equal with nothing left. Needs root for the namespaces: elsewhere
//! it says why it did not run, and under CI (`CI=true`) it fails instead.
//! With TLS and mutual certificates, a zenoh peer without a certificate
//! reaches no host and injects nothing (the run stays bit-equal), and the
//! hub's log shows it refused. Agents started by hand on their hosts join
//! through their bridges (`--join`). Every namespace is gone afterwards.

use grounding_swarm::workspace_bin;
use std::process::Command;

/// Whether namespaces can be made here; under CI they must be.
fn emulation_possible() -> bool {
    grounding_swarm::runs_as_root(
        "the emulated hosts need root (network namespaces, private /dev/shm)",
    )
}

/// Runs `scripts/hosts.sh` with `args` on the test build's binaries; returns
/// its output after checking it passed, bit-equal, and left no namespace.
fn emulate(scenario: &str, args: &[&str]) -> String {
    let bin = workspace_bin("coordinator");
    for other in ["agent", "attacker", "bridge"] {
        workspace_bin(other);
    }
    let bin_dir = bin.parent().expect("the binaries' directory");
    let tag = args
        .join("")
        .replace(|c: char| !c.is_ascii_alphanumeric(), "");
    let out =
        std::env::temp_dir().join(format!("gs-hosts-{}-{scenario}-{tag}", std::process::id()));
    let run = Command::new("bash")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/hosts.sh"))
        .arg(format!(
            "{}/scenarios/{scenario}.toml",
            env!("CARGO_MANIFEST_DIR")
        ))
        .args(args)
        .arg("--out")
        .arg(out.join("run"))
        .env("GROUNDING_SWARM_BIN_DIR", bin_dir)
        .env("RUST_LOG", "warn")
        .output()
        .expect("running scripts/hosts.sh");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    let _ = std::fs::remove_dir_all(&out);
    assert!(run.status.success(), "{scenario} {args:?}:\n{text}");
    assert!(
        text.contains("equal the in-process reference bit for bit"),
        "{text}"
    );
    // The namespaces the script made, named on its first line, are gone.
    let made: Vec<&str> = text
        .lines()
        .find_map(|l| l.split("(namespaces ").nth(1))
        .and_then(|rest| rest.split(')').next())
        .map(|names| names.split_whitespace().collect())
        .unwrap_or_default();
    assert!(!made.is_empty(), "the script names its namespaces: {text}");
    let left = Command::new("ip")
        .args(["netns", "list"])
        .output()
        .expect("ip netns list");
    let left = String::from_utf8_lossy(&left.stdout);
    for ns in made {
        assert!(
            !left.split_whitespace().any(|w| w == ns),
            "namespace {ns} left behind"
        );
    }
    text
}

#[test]
fn the_section_6_2_network_across_two_hosts_equals_the_reference() {
    if !emulation_possible() {
        return;
    }
    let text = emulate("section-6-2", &["--hosts", "2"]);
    // The grounding on host a is seen, and consensus is lost as on one host.
    assert!(text.contains("identified  node 0"), "{text}");
    assert!(text.contains("diverging"), "{text}");
}

#[test]
fn the_section_6_2_network_across_three_hosts_equals_the_reference() {
    if !emulation_possible() {
        return;
    }
    // Split evenly in order: the grounded node 0 on host a, its neighbours on
    // all three hosts.
    let text = emulate("section-6-2", &["--hosts", "3"]);
    assert!(text.contains("identified  node 0"), "{text}");
    assert!(text.contains("diverging"), "{text}");
}

#[test]
fn the_section_6_3_story_across_two_hosts_equals_the_reference() {
    if !emulation_possible() {
        return;
    }
    // Node 0 (attacked) on host b; nodes 6 and 7 (grounded by the defender)
    // on host a, with the coordinator.
    let text = emulate(
        "section-6-3-two-more",
        &["--hosts", "2", "--split", "1-9;0,10-19"],
    );
    assert!(text.contains("grounded [7, 6]"), "{text}");
    assert!(text.contains("recovered   yes"), "{text}");
}

#[test]
fn the_noisy_section_6_3_story_across_two_hosts_equals_the_reference() {
    if !emulation_possible() {
        return;
    }
    // Every agent draws its noise from (seed, id, step) in pure Rust math, so
    // host b's agents publish the bits the reference computes; the detector
    // on host a reads only what crossed the network. Node 0 (attacked) on
    // host b, node 7 (grounded by the defender) on host a.
    let text = emulate(
        "section-6-3-noisy",
        &["--hosts", "2", "--split", "1-9;0,10-19"],
    );
    assert!(text.contains("identified  node 0"), "{text}");
    assert!(text.contains("grounded [7]"), "{text}");
    assert!(text.contains("at the noise floor"), "{text}");
}

#[test]
fn the_section_6_3_story_across_three_hosts_equals_the_reference() {
    if !emulation_possible() {
        return;
    }
    // Node 0 (attacked) on host b, nodes 6 and 7 (grounded by the defender) on
    // host c, the coordinator's host a between them.
    let text = emulate(
        "section-6-3-two-more",
        &["--hosts", "3", "--split", "1-5,8-13;0,14-19;6-7"],
    );
    assert!(text.contains("grounded [7, 6]"), "{text}");
    assert!(text.contains("recovered   yes"), "{text}");
}

#[test]
fn agents_started_by_hand_on_the_other_hosts_join_through_their_bridges() {
    if !emulation_possible() {
        return;
    }
    // `bridge --join`: hosts b and c start no agent; the script starts each
    // by hand on its host (`agent --swarm NAME --id I`), and each must exit 0.
    let text = emulate(
        "section-6-3-two-more",
        &["--hosts", "3", "--split", "1-5,8-13;0,14-19;6-7", "--join"],
    );
    assert!(text.contains("grounded [7, 6]"), "{text}");
    assert!(!text.contains("started by hand exited"), "{text}");
}

#[test]
fn an_attacker_on_another_host_grounds_that_hosts_agents_through_its_port() {
    if !emulation_possible() {
        return;
    }
    // The script runs two attackers on host b during a paced run: one freezes
    // b's first agent (10) at step 200 (or later, on a machine so loaded that
    // the order comes late), one names agent 0 on host a. The first applies
    // and the run equals the scenario with that attack at the step it applied;
    // the second is refused; attacks.jsonl records both as host b's.
    let text = emulate("network", &["--hosts", "2", "--attack-on-b"]);
    assert!(
        text.contains("host b's port: node 10 frozen from step "),
        "{text}"
    );
    assert!(
        text.contains("the order for host a's agent refused"),
        "{text}"
    );
    assert!(text.contains("identified  node 10"), "{text}");
}

/// A fault on host b of the section 6.2 network over two hosts; the script
/// checks the exit, its time, the names and the clean next run; returns the
/// line that reports the coordinator's exit.
fn fault(kind: &str) -> String {
    let text = emulate("section-6-2", &["--hosts", "2", "--fault", kind]);
    let line = text
        .lines()
        .find(|l| l.contains(&format!("fault {kind}: the coordinator exited 1")))
        .unwrap_or_else(|| panic!("no report of the fault: {text}"))
        .to_string();
    assert!(text.contains("the next run of the same name"), "{text}");
    line
}

#[test]
fn a_bridge_killed_mid_run_ends_the_run_naming_its_host_and_step() {
    if !emulation_possible() {
        return;
    }
    let line = fault("kill-bridge");
    assert!(line.contains("host \"b\" is silent since step"), "{line}");
}

#[test]
fn a_link_cut_mid_run_ends_the_run_naming_the_host_and_step() {
    if !emulation_possible() {
        return;
    }
    let line = fault("link-down");
    assert!(line.contains("host \"b\" is silent since step"), "{line}");
}

#[test]
fn a_host_that_never_joins_is_named_by_the_join_timeout() {
    if !emulation_possible() {
        return;
    }
    let line = fault("no-join");
    assert!(line.contains("(host \"b\") did not join within"), "{line}");
}

#[test]
fn a_host_started_with_another_scenario_is_refused_by_name() {
    if !emulation_possible() {
        return;
    }
    let line = fault("other-scenario");
    assert!(
        line.contains("a frame from host b: layout hash")
            && line.contains("another hosts file or scenario"),
        "{line}"
    );
}

#[test]
fn with_tls_a_peer_without_a_certificate_injects_nothing_and_is_logged() {
    if !emulation_possible() {
        return;
    }
    // Mutual certificates between the hosts; from host b's network a zenoh
    // peer that trusts the swarm's CA but has no certificate publishes forged
    // states and ticks on the swarm's keys throughout the run.
    let text = emulate("section-6-2", &["--hosts", "2", "--tls", "--intruder"]);
    assert!(text.contains(", 0 peers reached"), "{text}");
    assert!(text.contains("the hub refused"), "{text}");
}

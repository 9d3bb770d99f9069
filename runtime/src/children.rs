//! The processes a swarm's owner starts and stops: agents (each in its own
//! process group), their reaping after a grace period, killing a process
//! group, and the CPU time a process took.

use std::os::unix::process::CommandExt;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

/// Grace period for agents to exit after STOP before they are killed.
pub const STOP_GRACE: Duration = Duration::from_secs(3);
/// How long a scenario attack's attacker process may take.
pub const ATTACKER_DEADLINE: Duration = Duration::from_secs(10);

/// Kills process group `pgid` (an attacker process and whatever it started);
/// `kill(1)` does it, as this workspace has no unsafe code for `kill(2)`.
pub fn kill_group(pgid: u32) {
    let _ = std::process::Command::new("kill")
        .args(["-KILL", "--", &format!("-{pgid}")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
}

/// CPU seconds process `pid` took, every thread of it counted (a thread that
/// ended is no longer counted: for processes whose threads live as long as
/// they do, as a bridge's).
pub fn process_cpu_seconds(pid: u32) -> Option<f64> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).ok()?;
    let mut ns = 0.0;
    for t in tasks.flatten() {
        let text = std::fs::read_to_string(t.path().join("schedstat")).unwrap_or_default();
        ns += text
            .split_whitespace()
            .next()
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0);
    }
    Some(ns * 1e-9)
}

/// CPU seconds process `pid`'s main thread took (an agent's: it has no other).
pub fn cpu_seconds(pid: u32) -> Option<f64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/schedstat")).ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Waits until `deadline` for `child` (told to stop) to exit, kills it if it
/// has not, and reaps it.
pub fn reap_by(child: &mut Child, deadline: Instant) {
    loop {
        match child.try_wait() {
            Ok(Some(_)) | Err(_) => return,
            Ok(None) if Instant::now() >= deadline => {
                let _ = child.kill();
                let _ = child.wait();
                return;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

/// Waits up to [`STOP_GRACE`] for every child (told to stop) to exit, kills
/// those that have not, and reaps them all.
pub fn reap(children: &mut Vec<(usize, Child)>) {
    let deadline = Instant::now() + STOP_GRACE;
    for (_, child) in children.iter_mut() {
        reap_by(child, deadline);
    }
    children.clear();
}

/// Starts agent `id` of swarm `swarm` from `bin`, in its own process group (a
/// terminal's Ctrl-C reaches the owner of the host's boards, which stops the
/// agents in order), with stdout closed and stderr shared.
pub fn spawn_agent(
    bin: &std::path::Path,
    swarm: &str,
    id: usize,
    join_timeout: Duration,
) -> std::io::Result<Child> {
    std::process::Command::new(bin)
        .args([
            "--swarm",
            swarm,
            "--id",
            &id.to_string(),
            "--join-timeout",
            &join_timeout.as_secs_f64().to_string(),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .process_group(0)
        .spawn()
}

//! The floor under a paced swarm's CPU on this machine: N processes that do
//! nothing but wake up once per step, in the runtime's two-level tree
//! ([`wake_groups`]: a driver wakes the leaders, each leader its members), over
//! the runtime's own wake channel ([`agent::wake`]: one `recv` per wake-up, one
//! `send` per notification), and no state, no iceoryx2, no barrier. A paced
//! swarm with one OS process per agent must wake every agent once per step, so
//! it cannot use less CPU than this: it tells which `--rate` aims a machine can
//! meet at all.
//!
//! ```text
//! cargo run --release -p runtime --example wake_floor -- [--n 200] [--rate 50] [--secs 3] [--pin auto|packed|group|none]
//! ```
//!
//! Prints the CPU the agents and the driver use, in % of one core and µs per
//! agent-step, read from `/proc/<pid>/schedstat` after a warm-up. `--pin auto`
//! (the default) places the processes as `coordinator run --rate` would place a
//! swarm of that size.

use agent::protocol::{self, wake_groups};
use agent::wake::{WakeListener, WakeNotifier, Woken};
use runtime::pace::placement;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode};
use std::time::{Duration, Instant};

const WARM_UP: Duration = Duration::from_millis(500);
/// A child whose driver went quiet this long checks whether it still has one.
const QUIET: Duration = Duration::from_secs(1);

struct Args {
    n: usize,
    rate: f64,
    secs: f64,
    pin: Option<u64>,
    child: Option<(usize, PathBuf)>,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        n: 200,
        rate: 50.0,
        secs: 3.0,
        pin: None,
        child: None,
    };
    let mut it = std::env::args().skip(1);
    let mut dir = None;
    let mut id = None;
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--n" => a.n = value()?.parse().map_err(|e| format!("--n: {e}"))?,
            "--rate" => a.rate = value()?.parse().map_err(|e| format!("--rate: {e}"))?,
            "--secs" => a.secs = value()?.parse().map_err(|e| format!("--secs: {e}"))?,
            "--pin" => {
                a.pin = match value()?.as_str() {
                    "auto" => None,
                    "packed" => Some(protocol::PIN_PACKED),
                    "group" => Some(protocol::PIN_BY_GROUP),
                    "none" => Some(protocol::PIN_NONE),
                    other => {
                        return Err(format!(
                            "--pin: {other:?} is not auto, packed, group or none"
                        ));
                    }
                }
            }
            "--child" => id = Some(value()?.parse().map_err(|e| format!("--child: {e}"))?),
            "--dir" => dir = Some(PathBuf::from(value()?)),
            other => return Err(format!("unknown flag {other:?}")),
        }
    }
    if !(1..=protocol::MAX_AGENTS).contains(&a.n) {
        return Err(format!("--n must be within 1..={}", protocol::MAX_AGENTS));
    }
    if !(a.rate.is_finite() && a.rate > 0.0 && a.secs.is_finite() && a.secs > 0.0) {
        return Err("--rate and --secs must be positive".into());
    }
    if let (Some(id), Some(dir)) = (id, dir) {
        a.child = Some((id, dir));
    }
    Ok(a)
}

impl Args {
    fn pin(&self) -> u64 {
        self.pin
            .unwrap_or_else(|| placement(true, Some(self.rate), self.n))
    }
}

fn socket(dir: &Path, id: usize) -> PathBuf {
    dir.join(id.to_string())
}

/// Waits until every one of `ids` has bound its socket.
fn wait_bound(dir: &Path, ids: std::ops::Range<usize>) -> Result<(), String> {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !ids.clone().all(|i| socket(dir, i).exists()) {
        if Instant::now() >= deadline {
            return Err("the children did not bind their sockets within 10 s".into());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(())
}

/// One agent: wait, relay (a leader), until killed or the driver is gone.
fn child(n: usize, id: usize, dir: &Path, pin: u64) -> std::io::Result<()> {
    let groups = wake_groups(n);
    let g = groups.iter().position(|r| r.contains(&id)).unwrap_or(0);
    agent::process::pin_self(pin, g as u64);
    let me = WakeListener::bind(socket(dir, id), QUIET)?;
    let mut members = (groups[g].start == id)
        .then(|| WakeNotifier::new(groups[g].clone().skip(1).map(|m| socket(dir, m))));
    loop {
        match me.wait()? {
            Woken::Notified => {
                if let Some(m) = &mut members {
                    m.notify(|_| true);
                }
            }
            Woken::TimedOut if std::os::unix::process::parent_id() == 1 => return Ok(()),
            Woken::TimedOut | Woken::Interrupted => {}
        }
    }
}

fn cpu_ns(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/schedstat"))
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

struct Swarm {
    children: Vec<Child>,
    dir: PathBuf,
}

impl Drop for Swarm {
    fn drop(&mut self) {
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn err(what: &'static str) -> impl Fn(std::io::Error) -> String {
    move |e| format!("{what}: {e}")
}

fn drive(a: &Args) -> Result<(), String> {
    let dir = std::env::temp_dir().join(format!("gs-wake-floor-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(err("creating the socket directory"))?;
    let mut swarm = Swarm {
        children: Vec::new(),
        dir: dir.clone(),
    };
    let pin = a.pin();
    let exe = std::env::current_exe().map_err(err("finding this program"))?;
    for id in 0..a.n {
        let mut cmd = Command::new(&exe);
        cmd.args(["--child", &id.to_string(), "--n", &a.n.to_string()])
            .arg("--dir")
            .arg(&dir)
            .args(["--pin", pin_name(pin)]);
        swarm
            .children
            .push(cmd.spawn().map_err(err("spawning a child"))?);
    }
    agent::process::pin_self(pin, 0);
    // Every member binds before its leader could relay to it.
    wait_bound(&dir, 0..a.n)?;
    let mut leaders =
        WakeNotifier::new(wake_groups(a.n).into_iter().map(|g| socket(&dir, g.start)));
    let pids: Vec<u32> = swarm.children.iter().map(Child::id).collect();
    let period = Duration::from_secs_f64(1.0 / a.rate);
    let mut tick = |k: u64, t0: Instant| {
        if let Some(wait) = (t0 + period.mul_f64(k as f64)).checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        leaders.notify(|_| true);
    };
    let t_warm = Instant::now();
    let mut k = 0;
    while t_warm.elapsed() < WARM_UP {
        tick(k, t_warm);
        k += 1;
    }
    let agents_cpu = || pids.iter().map(|&p| cpu_ns(p)).sum::<u64>();
    let (c0, d0) = (agents_cpu(), cpu_ns(std::process::id()));
    let t0 = Instant::now();
    let mut steps = 0u64;
    while t0.elapsed().as_secs_f64() < a.secs {
        tick(steps, t0);
        steps += 1;
    }
    let wall = t0.elapsed().as_secs_f64();
    let agents = agents_cpu().saturating_sub(c0) as f64 * 1e-9;
    let driver = cpu_ns(std::process::id()).saturating_sub(d0) as f64 * 1e-9;
    println!(
        "N {:>5}  --rate {:<6} {:<8}  agents {:>6.2} % of a core ({:>5.1} µs per agent-step)  driver {:>5.2} %",
        a.n,
        a.rate,
        pin_name(pin),
        100.0 * agents / wall,
        1e6 * agents / (steps * a.n as u64) as f64,
        100.0 * driver / wall,
    );
    // Dropping the swarm kills and reaps the children and removes the sockets.
    drop(swarm);
    Ok(())
}

fn pin_name(pin: u64) -> &'static str {
    match pin {
        protocol::PIN_PACKED => "packed",
        protocol::PIN_BY_GROUP => "group",
        _ => "none",
    }
}

fn main() -> ExitCode {
    let a = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("wake_floor: error: {e}");
            return ExitCode::from(2);
        }
    };
    let result = match &a.child {
        Some((id, dir)) => child(a.n, *id, dir, a.pin()).map_err(|e| e.to_string()),
        None => drive(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("wake_floor: error: {e}");
            ExitCode::from(1)
        }
    }
}

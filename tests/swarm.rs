//! The swarm runtime through its real binaries: lockstep bit-equality with the
//! in-process reference, and every fault the issue lists. Every test uses its own
//! swarm name, bounds every wait, and cleans up (processes and shared memory) even
//! when it fails.

use grounding_swarm::{KillOnDrop, wait_bounded, workspace_bin};
use rundir::scenario::Policy;
use rundir::summary::{AppliedAttack, Event, OrderSource, Outcome, RateAfter, Summary, Verdict};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// A test's swarm: a unique name, a scratch directory, and a guard that kills any
/// process of the swarm and removes its files on drop.
struct TestSwarm {
    name: String,
    dir: PathBuf,
}

impl TestSwarm {
    fn new(tag: &str) -> TestSwarm {
        let name = format!("t{}-{tag}", std::process::id());
        let dir = std::env::temp_dir().join(format!("gs-test-{name}"));
        std::fs::create_dir_all(&dir).expect("mkdir");
        TestSwarm { name, dir }
    }

    /// Writes a scenario for this swarm and returns its path.
    fn scenario(&self, n: usize, d: usize, steps: u64, extra: &str) -> PathBuf {
        let text = format!(
            "name = \"{}\"\nsteps = {steps}\n[graph]\nn = {n}\nd = {d}\nseed = 1051\n\
             [dynamics]\na = [[1.07, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\n{extra}\n\
             [initial]\nseed = 7\nscale = 5.0\n",
            self.name
        );
        let p = self.dir.join("scenario.toml");
        std::fs::write(&p, text).expect("write scenario");
        p
    }

    fn out(&self, sub: &str) -> PathBuf {
        self.dir.join(sub)
    }

    fn coordinator(&self, args: &[&str]) -> Command {
        let mut c = Command::new(workspace_bin("coordinator"));
        c.args(args).env("RUST_LOG", "warn");
        c
    }

    /// Pids of every live process of this swarm (agents carry `--swarm NAME`,
    /// coordinators their scenario path inside our scratch directory).
    fn processes(&self) -> Vec<u32> {
        let marker_agent = format!("--swarm\0{}\0", self.name);
        let marker_dir = self.dir.to_string_lossy().into_owned();
        let mut pids = Vec::new();
        for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
                continue;
            };
            let cmd = String::from_utf8_lossy(&cmd);
            let zombie = std::fs::read_to_string(format!("/proc/{pid}/stat"))
                .map(|s| {
                    s.rsplit(')')
                        .next()
                        .is_some_and(|r| r.trim_start().starts_with('Z'))
                })
                .unwrap_or(true);
            if !zombie
                && (cmd.contains(&marker_agent) || cmd.contains(&marker_dir))
                && pid != std::process::id()
            {
                pids.push(pid);
            }
        }
        pids
    }

    /// Pid of agent `id`.
    fn agent_pid(&self, id: usize) -> Option<u32> {
        let marker = format!("--swarm\0{}\0--id\0{id}\0", self.name);
        self.processes().into_iter().find(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .map(|c| String::from_utf8_lossy(&c).contains(&marker))
                .unwrap_or(false)
        })
    }

    /// Files of this swarm left in shared memory.
    fn shm_leftovers(&self) -> Vec<String> {
        let mut left = Vec::new();
        let root = agent::protocol::swarm_root(&self.name);
        if Path::new(&root).exists() {
            left.push(root);
        }
        let prefix = agent::protocol::swarm_prefix(&self.name);
        for e in std::fs::read_dir(agent::protocol::shm_base())
            .into_iter()
            .flatten()
            .flatten()
        {
            let f = e.file_name().to_string_lossy().into_owned();
            if f.starts_with(&prefix) {
                left.push(f);
            }
        }
        left
    }

    /// Waits (bounded) until no process of the swarm is left.
    fn wait_no_processes(&self, within: Duration) -> Vec<u32> {
        let t = Instant::now();
        loop {
            let p = self.processes();
            if p.is_empty() || t.elapsed() >= within {
                return p;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn assert_clean(&self) {
        let p = self.wait_no_processes(Duration::from_secs(5));
        assert!(p.is_empty(), "processes left: {p:?}");
        let f = self.shm_leftovers();
        assert!(f.is_empty(), "shared memory left: {f:?}");
    }
}

impl Drop for TestSwarm {
    fn drop(&mut self) {
        for pid in self.processes() {
            let _ = Command::new("kill")
                .args(["-KILL", &pid.to_string()])
                .status();
        }
        std::thread::sleep(Duration::from_millis(100));
        let _ = std::fs::remove_dir_all(agent::protocol::swarm_root(&self.name));
        let prefix = agent::protocol::swarm_prefix(&self.name);
        for e in std::fs::read_dir(agent::protocol::shm_base())
            .into_iter()
            .flatten()
            .flatten()
        {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = std::fs::remove_file(e.path());
            }
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn run_to_end(ts: &TestSwarm, scenario: &Path, out: &Path, extra: &[&str]) -> (ExitStatus, String) {
    let mut args = vec![
        "run",
        scenario.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ];
    args.extend_from_slice(extra);
    let mut child = ts
        .coordinator(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn coordinator");
    let status = wait_bounded(&mut child, Duration::from_secs(120));
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut err);
    }
    (status, err)
}

fn simulate(ts: &TestSwarm, scenario: &Path, out: &Path) {
    let o = ts
        .coordinator(&[
            "simulate",
            scenario.to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
        ])
        .output()
        .expect("simulate");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Compares two trajectories.csv: shortest round-trip decimals, so equal text ⇔ equal bits.
fn assert_bit_equal(a: &Path, b: &Path) {
    let ta = std::fs::read_to_string(a.join("trajectories.csv")).expect("read run");
    let tb = std::fs::read_to_string(b.join("trajectories.csv")).expect("read reference");
    assert!(!ta.is_empty());
    if ta != tb {
        let (la, lb): (Vec<_>, Vec<_>) = (ta.lines().collect(), tb.lines().collect());
        let first = la.iter().zip(&lb).position(|(x, y)| x != y);
        panic!(
            "trajectories differ ({} vs {} lines); first difference at line {first:?}: {:?} vs {:?}",
            la.len(),
            lb.len(),
            first.map(|i| la[i]),
            first.map(|i| lb[i])
        );
    }
    // Also by value: parse every field and compare the bits.
    for (x, y) in ta.lines().skip(1).zip(tb.lines().skip(1)).take(500) {
        for (u, v) in x.split(',').skip(2).zip(y.split(',').skip(2)) {
            let (u, v): (f64, f64) = (u.parse().expect("float"), v.parse().expect("float"));
            assert_eq!(u.to_bits(), v.to_bits());
        }
    }
    // The same orders applied at the same steps (the swarm's carry the
    // attacker processes' pids, which the reference has not).
    assert_eq!(applied_attacks(a, false), applied_attacks(b, false));
}

/// The records of `attacks.jsonl`, through `rundir`'s reader, with or without
/// the senders' pids.
fn applied_attacks(dir: &Path, with_pid: bool) -> Vec<AppliedAttack> {
    let mut recorded = rundir::files::read_attacks(dir).expect("attacks.jsonl");
    if !with_pid {
        for a in &mut recorded {
            a.pid = None;
        }
    }
    recorded
}

/// A run directory's `events.jsonl`, through `rundir`'s reader.
fn events(dir: &Path) -> Vec<Event> {
    rundir::files::read_events(dir).expect("events.jsonl")
}

/// A run directory's `summary.json`, through `rundir`'s reader.
fn summary(out: &Path) -> Summary {
    rundir::files::read_summary(out).expect("summary.json")
}

/// The agents a summary identified, with the step each was first seen.
fn identified(s: &Summary) -> Vec<(usize, u64)> {
    s.identified.iter().map(|n| (n.node, n.step)).collect()
}

/// The (predicted, measured) rate of the first regime `after` an event.
fn rate_after(s: &Summary, after: RateAfter) -> (f64, f64) {
    let rate = s
        .rates
        .iter()
        .find(|r| r.after == after)
        .unwrap_or_else(|| panic!("no {after:?} regime: {:?}", s.rates));
    (rate.predicted, rate.measured.expect("measured"))
}

/// Asserts the run's regime after `after` decayed (`decays`) or grew, and was
/// measured within `tol` of the predicted rate: the check every defended run
/// makes.
fn assert_rate(s: &Summary, after: RateAfter, decays: bool, tol: f64, tag: &str) {
    let (p, m) = rate_after(s, after);
    assert_eq!(p < 1.0, decays, "{tag}: predicted {p}, measured {m}");
    assert!((p - m).abs() < tol, "{tag}: predicted {p}, measured {m}");
}

/// Runs scenario `sc` as a swarm into `run/` and in-process into `ref/`, and
/// asserts the swarm completed and equals the reference bit for bit.
fn run_against_reference(ts: &TestSwarm, sc: &Path) {
    let (status, err) = run_to_end(ts, sc, &ts.out("run"), &[]);
    assert!(status.success(), "{}: {err}", sc.display());
    simulate(ts, sc, &ts.out("ref"));
    assert_bit_equal(&ts.out("run"), &ts.out("ref"));
}

fn bit_equal_case(tag: &str, n: usize, steps: u64) {
    let ts = TestSwarm::new(tag);
    let sc = ts.scenario(n, 6, steps, "");
    let (run, reference) = (ts.out("run"), ts.out("ref"));
    let (status, err) = run_to_end(&ts, &sc, &run, &[]);
    assert!(status.success(), "{err}");
    simulate(&ts, &sc, &reference);
    assert_bit_equal(&run, &reference);
    let s = summary(&run);
    assert_eq!(s.outcome, Outcome::Completed);
    assert_eq!(s.steps_completed, steps);
    assert_eq!(s.n_agents, n);
    // Nominal run: the defender raised nothing.
    let events = events(&run);
    assert!(events.is_empty(), "false alarm: {events:?}");
    ts.assert_clean();
}

#[test]
fn bit_equal_to_the_reference_n20() {
    bit_equal_case("be20", 20, 300);
}

#[test]
fn bit_equal_to_the_reference_n50() {
    bit_equal_case("be50", 50, 300);
}

#[test]
fn bit_equal_to_the_reference_n200() {
    bit_equal_case("be200", 200, 60);
}

#[test]
fn blocking_and_paced_modes_are_bit_equal_too() {
    let ts = TestSwarm::new("modes");
    let sc = ts.scenario(20, 6, 40, "");
    simulate(&ts, &sc, &ts.out("ref"));
    let (status, err) = run_to_end(&ts, &sc, &ts.out("blocking"), &["--blocking"]);
    assert!(status.success(), "{err}");
    assert_bit_equal(&ts.out("blocking"), &ts.out("ref"));
    let t = Instant::now();
    let (status, err) = run_to_end(&ts, &sc, &ts.out("paced"), &["--rate", "100"]);
    assert!(status.success(), "{err}");
    assert!(
        t.elapsed() >= Duration::from_millis(350),
        "40 steps at 100 Hz took {:?}",
        t.elapsed()
    );
    assert_bit_equal(&ts.out("paced"), &ts.out("ref"));
    ts.assert_clean();
}

#[test]
fn two_swarms_at_once_are_each_bit_equal() {
    let a = TestSwarm::new("twoa");
    let b = TestSwarm::new("twob");
    let (sa, sb) = (a.scenario(20, 6, 200, ""), b.scenario(30, 4, 200, ""));
    let spawn = |ts: &TestSwarm, sc: &Path| {
        ts.coordinator(&[
            "run",
            sc.to_str().expect("utf-8"),
            "--out",
            ts.out("run").to_str().expect("utf-8"),
        ])
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn")
    };
    let (mut ca, mut cb) = (spawn(&a, &sa), spawn(&b, &sb));
    assert!(wait_bounded(&mut ca, Duration::from_secs(120)).success());
    assert!(wait_bounded(&mut cb, Duration::from_secs(120)).success());
    simulate(&a, &sa, &a.out("ref"));
    simulate(&b, &sb, &b.out("ref"));
    assert_bit_equal(&a.out("run"), &a.out("ref"));
    assert_bit_equal(&b.out("run"), &b.out("ref"));
    a.assert_clean();
    b.assert_clean();
}

/// Starts a coordinator in join mode (quiet) for the scenario `sc`.
fn spawn_join_coordinator(ts: &TestSwarm, sc: &Path, join_timeout: &str) -> Child {
    ts.coordinator(&[
        "run",
        sc.to_str().expect("utf-8"),
        "--out",
        ts.out("run").to_str().expect("utf-8"),
        "--join",
        "--join-timeout",
        join_timeout,
    ])
    .stdout(Stdio::null())
    .stderr(Stdio::null())
    .spawn()
    .expect("spawn coordinator")
}

/// Starts a long, paced run and waits until all agents are up.
fn start_long_run(ts: &TestSwarm, n: usize) -> Child {
    start_long_run_with(ts, n, &[])
}

fn start_long_run_with(ts: &TestSwarm, n: usize, extra: &[&str]) -> Child {
    let sc = ts.scenario(n, 6, 100_000, "k = [0.0476, 0.2036]");
    let out = ts.out("run");
    let mut args = vec![
        "run",
        sc.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
        "--rate",
        "200",
    ];
    args.extend_from_slice(extra);
    let child = ts
        .coordinator(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn coordinator");
    let t = Instant::now();
    while ts.agent_pid(n - 1).is_none() || !ts.out("run").join("disagreement.csv").exists() {
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "swarm did not come up"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // Let it run some steps.
    std::thread::sleep(Duration::from_millis(500));
    child
}

fn stderr_of(child: &mut Child) -> String {
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut err);
    }
    err
}

#[test]
fn killed_agent_is_named_and_everything_is_cleaned() {
    let ts = TestSwarm::new("killagent");
    let mut coord = start_long_run(&ts, 20);
    let victim = 7;
    let pid = ts.agent_pid(victim).expect("agent 7 running");
    assert!(
        Command::new("kill")
            .args(["-KILL", &pid.to_string()])
            .status()
            .expect("kill")
            .success()
    );
    let t = Instant::now();
    let status = wait_bounded(&mut coord, Duration::from_secs(15));
    let noticed = t.elapsed();
    let err = stderr_of(&mut coord);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        noticed < Duration::from_secs(5) + Duration::from_secs(3),
        "took {noticed:?}"
    );
    assert!(err.contains("agent 7") && err.contains("step"), "{err}");
    let s = summary(&ts.out("run"));
    assert_eq!(s.outcome, Outcome::Failed);
    ts.assert_clean();
}

#[test]
fn killed_coordinator_agents_exit_and_the_next_run_cleans_up() {
    let ts = TestSwarm::new("killcoord");
    let mut coord = start_long_run(&ts, 20);
    assert!(
        Command::new("kill")
            .args(["-KILL", &coord.id().to_string()])
            .status()
            .expect("kill")
            .success()
    );
    let _ = wait_bounded(&mut coord, Duration::from_secs(5));
    let left = ts.wait_no_processes(Duration::from_secs(5));
    assert!(
        left.is_empty(),
        "agents still alive 5 s after the coordinator died: {left:?}"
    );
    // The crash left stale resources; the next run with the same name cleans them.
    let sc = ts.scenario(20, 6, 50, "");
    let (status, err) = run_to_end(&ts, &sc, &ts.out("again"), &[]);
    assert!(status.success(), "{err}");
    simulate(&ts, &sc, &ts.out("ref"));
    assert_bit_equal(&ts.out("again"), &ts.out("ref"));
    ts.assert_clean();
}

fn signal_case(tag: &str, signal: &str, code: i32) {
    let ts = TestSwarm::new(tag);
    let mut coord = start_long_run(&ts, 10);
    assert!(
        Command::new("kill")
            .args([signal, &coord.id().to_string()])
            .status()
            .expect("kill")
            .success()
    );
    let status = wait_bounded(&mut coord, Duration::from_secs(10));
    let err = stderr_of(&mut coord);
    assert_eq!(status.code(), Some(code), "{err}");
    let s = summary(&ts.out("run"));
    assert_eq!(s.outcome, Outcome::Interrupted);
    let done = s.steps_completed;
    assert!(done > 0);
    // The recording so far is complete and valid: every step 0..=done, every agent.
    let traj = std::fs::read_to_string(ts.out("run").join("trajectories.csv")).expect("read");
    let rows: Vec<&str> = traj.lines().skip(1).collect();
    assert_eq!(rows.len() as u64, (done + 1) * 10);
    let last = rows.last().expect("rows");
    assert!(last.starts_with(&format!("{done},9,")), "{last}");
    ts.assert_clean();
}

#[test]
fn sigterm_stops_in_order() {
    signal_case("term", "-TERM", 143);
}

#[test]
fn sigint_stops_in_order() {
    signal_case("int", "-INT", 130);
}

/// Starts agent processes `ids` of the swarm by hand (join mode).
fn start_agents(ts: &TestSwarm, ids: impl Iterator<Item = usize>) -> Vec<Child> {
    ids.map(|id| {
        Command::new(workspace_bin("agent"))
            .args([
                "--swarm",
                &ts.name,
                "--id",
                &id.to_string(),
                "--join-timeout",
                "20",
            ])
            .spawn()
            .expect("spawn agent")
    })
    .collect()
}

#[test]
fn join_mode_with_agents_started_separately() {
    let ts = TestSwarm::new("join");
    let sc = ts.scenario(8, 3, 100, "");
    let mut coord = spawn_join_coordinator(&ts, &sc, "30");
    let mut agents = start_agents(&ts, (0..8).rev());
    assert!(wait_bounded(&mut coord, Duration::from_secs(60)).success());
    for a in &mut agents {
        assert!(wait_bounded(a, Duration::from_secs(10)).success());
    }
    simulate(&ts, &sc, &ts.out("ref"));
    assert_bit_equal(&ts.out("run"), &ts.out("ref"));
    // The run is over and its swarm gone: a late agent is told so, by name, and
    // leaves nothing behind. (An id out of range while the swarm is up:
    // `join_mode_rejects_an_out_of_range_id`.)
    let o = Command::new(workspace_bin("agent"))
        .args(["--swarm", &ts.name, "--id", "3", "--join-timeout", "0.2"])
        .output()
        .expect("agent");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!("swarm \"{}\" does not exist", ts.name)),
        "{err}"
    );
    ts.assert_clean();
}

#[test]
fn join_mode_rejects_an_out_of_range_id() {
    let ts = TestSwarm::new("joinid");
    let sc = ts.scenario(4, 3, 10, "");
    let mut coord = spawn_join_coordinator(&ts, &sc, "5");
    let t = Instant::now();
    let o = loop {
        let o = Command::new(workspace_bin("agent"))
            .args(["--swarm", &ts.name, "--id", "9", "--join-timeout", "5"])
            .output()
            .expect("agent");
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        if err.contains("out of range") || t.elapsed() > Duration::from_secs(10) {
            break (o.status.code(), err);
        }
    };
    assert_eq!(o.0, Some(2), "{}", o.1);
    assert!(
        o.1.contains("agent id 9 is out of range") && o.1.contains("4 agents"),
        "{}",
        o.1
    );
    // Nobody joined: the coordinator gives up by itself, naming the missing ids.
    let status = wait_bounded(&mut coord, Duration::from_secs(20));
    assert_eq!(status.code(), Some(1));
    ts.assert_clean();
}

#[test]
fn output_piped_into_head_leaves_no_orphans() {
    let ts = TestSwarm::new("head");
    let sc = ts.scenario(10, 3, 200, "");
    let cmd = format!(
        "'{}' run '{}' --out '{}' | head -c 1",
        workspace_bin("coordinator").display(),
        sc.display(),
        ts.out("run").display()
    );
    let mut sh = Command::new("sh")
        .args(["-c", &cmd])
        .stdout(Stdio::null())
        .spawn()
        .expect("sh");
    assert!(wait_bounded(&mut sh, Duration::from_secs(60)).success());
    ts.assert_clean();
}

#[test]
fn swarm_sh_launches_a_join_mode_swarm() {
    let ts = TestSwarm::new("script");
    let sc = ts.scenario(12, 3, 80, "");
    let bin_dir = workspace_bin("coordinator")
        .parent()
        .expect("bin dir")
        .to_path_buf();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/swarm.sh");
    let mut sh = Command::new("bash")
        .arg(&script)
        .arg(&sc)
        .args(["--out", ts.out("run").to_str().expect("utf-8")])
        .env("GROUNDING_SWARM_BIN_DIR", &bin_dir)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()
        .expect("swarm.sh");
    assert!(wait_bounded(&mut sh, Duration::from_secs(60)).success());
    simulate(&ts, &sc, &ts.out("ref"));
    assert_bit_equal(&ts.out("run"), &ts.out("ref"));
    ts.assert_clean();
    // A bad scenario starts nothing and exits 2.
    let bad = ts.dir.join("bad.toml");
    std::fs::write(&bad, "name = \"x\"\nsteps = 0\n").expect("write");
    let o = Command::new("bash")
        .arg(&script)
        .arg(&bad)
        .env("GROUNDING_SWARM_BIN_DIR", &bin_dir)
        .output()
        .expect("swarm.sh");
    assert_eq!(o.status.code(), Some(2));
}

/// The step a running swarm has issued, as a valid attacker is told it (a
/// release at a step the run never reaches: it changes nothing).
fn swarm_step(ts: &TestSwarm) -> u64 {
    let o = Command::new(workspace_bin("attacker"))
        .args([
            "--swarm",
            &ts.name,
            "--node",
            "0",
            "--at",
            "1000000000",
            "release",
        ])
        .output()
        .expect("attacker");
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    text.split("the swarm is at step ")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no step in {text:?}"))
}

fn disagreement_series(out: &Path) -> Vec<f64> {
    std::fs::read_to_string(out.join("disagreement.csv"))
        .expect("disagreement.csv")
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).expect("column").parse().expect("float"))
        .collect()
}

#[test]
fn every_grounding_mode_through_the_attacker_is_bit_equal_to_the_reference() {
    let modes = [
        ("freeze", "mode = \"freeze\""),
        ("cut", "mode = \"cut-input\""),
        (
            "hijack",
            "mode = \"hijack\"\nk1 = [0.0448, 0.2045]\nc1 = 1.0",
        ),
    ];
    for (tag, mode) in modes {
        let ts = TestSwarm::new(&format!("mode{tag}"));
        let attack = format!("\n[[attack]]\nnode = 6\nat = 40\n{mode}\n");
        let sc = ts.scenario(20, 6, 320, "");
        let text = std::fs::read_to_string(&sc).expect("read") + &attack;
        std::fs::write(&sc, text).expect("write");
        run_against_reference(&ts, &sc);
        let d = disagreement_series(&ts.out("run"));
        assert!(d[40] < 1e-2 * d[0], "{tag}: no consensus before the attack");
        assert!(d[200] > d[60], "{tag}: D did not grow after the attack");
        // Policy none: D grows at the grounded loop's spectral radius (cut-input
        // after consensus grows from ~1e-3 and is seeded by round-off growing as
        // 1.07^k, so only its direction is asserted).
        // (A hijack's first deviation reads as an added input: its grounded
        // regime begins one step later.)
        let s = summary(&ts.out("run"));
        let (p, m) = rate_after(&s, RateAfter::Grounded);
        assert!(p > 1.0 && m > 1.0, "{tag}: predicted {p}, measured {m}");
        if tag != "cut" {
            assert_rate(&s, RateAfter::Grounded, false, 5e-3, tag);
        }
        // The defender, told nothing, names node 6 from its first deviating state
        // and raises the consensus-loss alarm after the attack.
        assert_eq!(identified(&s), [(6, 41)], "{tag}");
        let det = s
            .detection_step
            .unwrap_or_else(|| panic!("{tag}: not detected"));
        assert!((41..=80).contains(&det), "{tag}: detected at {det}");
        assert_eq!(
            summary(&ts.out("ref")).detection_step,
            Some(det),
            "{tag}: reference disagrees"
        );
        ts.assert_clean();
    }
}

#[test]
fn a_noisy_swarm_is_bit_equal_to_the_reference_and_finds_its_frozen_agent() {
    // Every agent draws its noise from (seed, id, step): the processes and the
    // reference publish the same bits, and the χ² detector names node 6.
    let ts = TestSwarm::new("noisy");
    let sc = ts.scenario(20, 6, 200, "");
    let text = std::fs::read_to_string(&sc).expect("read")
        + "\n[noise]\nprocess = 1e-3\nmeasurement = 1e-3\nseed = 4\n\
           [detector]\nfalse_alarm_rate = 1e-6\n\
           [[attack]]\nnode = 6\nat = 40\nmode = \"freeze\"\n";
    std::fs::write(&sc, text).expect("write");
    run_against_reference(&ts, &sc);
    assert_eq!(identified(&summary(&ts.out("run"))), [(6, 41)]);
    ts.assert_clean();
}

#[test]
fn a_noisy_bench_runs_and_a_bad_sigma_is_refused() {
    let run = |sigma: &str| {
        Command::new(workspace_bin("coordinator"))
            .args(["bench", "--n", "20", "--steps", "100", "--json"])
            .arg(format!("--noise={sigma}"))
            .env("RUST_LOG", "warn")
            .output()
            .expect("coordinator bench")
    };
    let ok = run("1e-3");
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let rows: serde_json::Value = serde_json::from_slice(&ok.stdout).expect("json");
    assert_eq!(
        (rows[0]["n"].as_u64(), rows[0]["steps"].as_u64()),
        (Some(20), Some(100))
    );
    let bad = run("-1");
    assert_eq!(bad.status.code(), Some(2));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("--noise -1: σ is a positive"), "{err}");
    // A σ the flag lets through is still checked as a scenario's is.
    let tiny = run("1e-170");
    assert_eq!(tiny.status.code(), Some(2));
    let err = String::from_utf8_lossy(&tiny.stderr);
    assert!(err.contains("noise.process"), "{err}");
}

#[test]
fn attacker_bad_input_is_exit_2_and_leaves_the_swarm_unharmed() {
    let ts = TestSwarm::new("badattack");
    let mut coord = start_long_run(&ts, 10);
    let attacker = |args: &[&str]| {
        Command::new(workspace_bin("attacker"))
            .args(args)
            .output()
            .expect("attacker")
    };
    let name = ts.name.clone();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["--swarm", &name, "--node", "3", "--at", "9999999", "melt"],
            "melt",
        ),
        (
            vec![
                "--swarm", &name, "--node", "3", "--at", "9999999", "freeze", "--value", "1,2,3",
            ],
            "has 3 entries",
        ),
        (
            vec![
                "--swarm", &name, "--node", "3", "--at", "9999999", "hijack", "--k1", "1,NaN",
                "--c1", "1",
            ],
            "NaN",
        ),
        (
            vec![
                "--swarm", &name, "--node", "10", "--at", "9999999", "release",
            ],
            "node 10 does not exist",
        ),
        (
            vec![
                "--swarm", &name, "--node", "3", "--at", "9999999", "freeze", "--value", "1e300,0",
            ],
            "--value is too large",
        ),
        (
            vec![
                "--swarm", &name, "--node", "3", "--at", "9999999", "disturb", "--input", "-1e200",
                "--until", "99999999",
            ],
            "--input is too large",
        ),
        (
            vec!["--swarm", &name, "--node", "x", "--at", "5", "release"],
            "not a node id",
        ),
    ];
    for (args, want) in cases {
        let o = attacker(&args);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
    // A swarm of which nothing exists is refused at once, not after the
    // 5 s join timeout (the bound is half of it: a wide margin on a busy machine).
    let t = Instant::now();
    let o = attacker(&[
        "--swarm",
        "nosuchswarm",
        "--node",
        "1",
        "--at",
        "5",
        "release",
    ]);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("not running (nothing of it exists"), "{err}");
    assert!(
        t.elapsed() < Duration::from_millis(2500),
        "took {:?}",
        t.elapsed()
    );
    // The swarm kept running through all of it.
    assert!(
        coord.try_wait().expect("try_wait").is_none(),
        "the coordinator stopped"
    );
    // …and is still stepping: its clock moves (read through the attack port, as
    // a valid attacker sees it; a release far in the future changes nothing).
    let before = swarm_step(&ts);
    std::thread::sleep(Duration::from_millis(300));
    let after = swarm_step(&ts);
    assert!(after > before, "the swarm stalled at step {before}");
    terminate(&mut coord);
    ts.assert_clean();
}

#[test]
fn two_attackers_at_once_both_take_effect() {
    // Both attackers inject at once into a swarm that is set up but has no agent
    // yet (join mode), so both orders are in the ring before step 0 whatever the
    // machine's speed: the one-writer-at-a-time port must keep both.
    let ts = TestSwarm::new("twoatt");
    let sc = ts.scenario(12, 3, 60, "");
    let mut coord = spawn_join_coordinator(&ts, &sc, "30");
    let spawn = |node: &str| {
        Command::new(workspace_bin("attacker"))
            .args([
                "--swarm",
                &ts.name,
                "--node",
                node,
                "--at",
                "20",
                "freeze",
                "--join-timeout",
                "10",
                "--wait-for-swarm",
                "10",
            ])
            .stdout(Stdio::null())
            .spawn()
            .expect("attacker")
    };
    let (mut a, mut b) = (spawn("1"), spawn("2,3"));
    assert!(wait_bounded(&mut a, Duration::from_secs(20)).success());
    assert!(wait_bounded(&mut b, Duration::from_secs(20)).success());
    let mut agents = start_agents(&ts, 0..12);
    assert!(wait_bounded(&mut coord, Duration::from_secs(60)).success());
    for agent in &mut agents {
        assert!(wait_bounded(agent, Duration::from_secs(10)).success());
    }
    let traj = std::fs::read_to_string(ts.out("run").join("trajectories.csv")).expect("read");
    for node in [1, 2, 3] {
        let at = |k: u64| {
            traj.lines()
                .find(|l| l.starts_with(&format!("{k},{node},")))
                .map(|l| l.split_once(',').map(|(_, r)| r.to_string()))
                .expect("row")
        };
        assert_eq!(at(21), at(60), "node {node} not frozen");
        assert_ne!(at(19), at(20), "node {node} frozen too early");
    }
    ts.assert_clean();
}

#[test]
fn redesign_recovers_a_grounded_double_integrator_at_the_predicted_rate() {
    // The grounded loop converges under the leaderless K too (slowly), so no
    // consensus is lost and no alarm goes up: the redesign is scripted (at = 60).
    let ts = TestSwarm::new("redesign");
    let text = format!(
        "name = \"{}\"\nsteps = 650\n[graph]\nn = 20\nd = 6\nseed = 1\n[dynamics]\n\
         a = [[1.0, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\nk = [0.0157, 0.1826]\n[initial]\nseed = 1\nscale = 5.0\n\
         [defence]\npolicy = \"redesign\"\nat = 60\n[[attack]]\nnode = 6\nmode = \"hijack\"\nat = 40\nk1 = [0.0157, 0.1826]\nc1 = 1.0\n",
        ts.name
    );
    let sc = ts.dir.join("redesign.toml");
    std::fs::write(&sc, text).expect("write");
    run_against_reference(&ts, &sc);
    let s = summary(&ts.out("run"));
    assert_eq!(identified(&s), [(6, 41)]);
    assert_eq!(s.countermeasure_steps.len(), 1);
    assert_eq!(s.recovered, Some(true));
    assert_rate(&s, RateAfter::Countermeasure, true, 5e-3, "redesign");
    let events = events(&ts.out("run"));
    assert!(
        events
            .iter()
            .any(|e| matches!(e, Event::Countermeasure { policy: Policy::Redesign, k_new, .. } if !k_new.is_empty())),
        "{events:?}"
    );
    ts.assert_clean();
}

#[test]
fn ground_more_regains_consensus_after_each_grounding_mode() {
    // Section 6.3 decided by the coordinator itself: the section 6.2 network,
    // node 6 grounded at step 50; the defender detects, identifies node 6, grounds
    // the best extra node (δ̄ > M(A) = 1.07 again) and D settles at the rate the
    // topology crate predicts — bit-equal to the reference.
    // Grounded to 0 (a state A fixes), followed with its own dynamics (cut
    // input), or hijacked: in each the whole network agrees again by the end.
    let modes = [
        ("freeze", "mode = \"freeze\"\nvalue = [0.0, 0.0]"),
        ("cut", "mode = \"cut-input\""),
        (
            "hijack",
            "mode = \"hijack\"\nk1 = [0.0448, 0.2045]\nc1 = 1.0",
        ),
    ];
    for (tag, mode) in modes {
        let ts = TestSwarm::new(&format!("gm{tag}"));
        let sc = ts.scenario(20, 6, 1500, "");
        let text = std::fs::read_to_string(&sc).expect("read")
            + &format!(
                "\n[defence]\npolicy = \"ground-more\"\n[[attack]]\nnode = 6\nat = 50\n{mode}\n"
            );
        std::fs::write(&sc, text).expect("write");
        run_against_reference(&ts, &sc);
        let s = summary(&ts.out("run"));
        assert_eq!(identified(&s), [(6, 51)], "{tag}");
        assert_eq!(s.recovered, Some(true), "{tag}: {s:?}");
        assert!(
            matches!(s.verdict, Some(Verdict::Consensus { .. })),
            "{tag}: {s:?}"
        );
        assert_rate(&s, RateAfter::Countermeasure, true, 5e-3, tag);
        let events = events(&ts.out("run"));
        assert!(
            events.iter().any(|e| matches!(e, Event::Countermeasure { policy: Policy::GroundMore, added, .. } if !added.is_empty())),
            "{tag}: {events:?}"
        );
        ts.assert_clean();
    }
}

#[test]
fn a_defence_outliving_its_attack_is_undone_bit_equal_to_the_reference() {
    // Node 6's input cut during steps 40–100 costs consensusability; ground-more
    // grounds another node to follow it, and releases it when node 6 follows the
    // law again — at one step, in the swarm as in the reference.
    let ts = TestSwarm::new("undo");
    let sc = ts.scenario(20, 6, 400, "");
    let text = std::fs::read_to_string(&sc).expect("read")
        + "\n[defence]\npolicy = \"ground-more\"\n[[attack]]\nnode = 6\nat = 40\n\
           mode = \"cut-input\"\n[[attack]]\nnode = 6\nat = 100\nmode = \"release\"\n";
    std::fs::write(&sc, text).expect("write");
    run_against_reference(&ts, &sc);
    let run_events = events(&ts.out("run"));
    assert!(
        run_events
            .iter()
            .any(|e| matches!(e, Event::CountermeasureUndone { .. })),
        "{run_events:?}"
    );
    assert_eq!(events(&ts.out("ref")), run_events);
    let s = summary(&ts.out("run"));
    let last = s.rates.last().expect("rates");
    assert_eq!(last.after, RateAfter::Rejoined);
    // The relay is exact from its first step, so at the rejoin the deviation
    // may already sit at round-off beside the grown ‖x‖: no fit then, and the
    // note says why.
    let floor = last
        .note
        .as_deref()
        .is_some_and(|n| n.contains("round-off floor") || n.contains("no graph mode stayed above"));
    assert!(last.measured.is_some_and(|m| m < 1.0) || floor, "{last:?}");
    assert!(
        matches!(s.verdict, Some(Verdict::Consensus { .. })),
        "{:?}",
        s.verdict
    );
    ts.assert_clean();
}

#[test]
fn robust_gain_survives_a_grounding_unchanged_or_is_refused() {
    let ts = TestSwarm::new("robust");
    let text = format!(
        "name = \"{}\"\nsteps = 600\n[graph]\nn = 16\nd = 6\nseed = 4\n[dynamics]\n\
         a = [[1.0, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\n[initial]\nseed = 1\nscale = 5.0\n\
         [defence]\npolicy = \"robust\"\n[[attack]]\nnode = 6\nmode = \"hijack\"\nat = 40\nk1 = [0.0157, 0.1826]\nc1 = 1.0\n",
        ts.name
    );
    let sc = ts.dir.join("robust.toml");
    std::fs::write(&sc, &text).expect("write");
    run_against_reference(&ts, &sc);
    let s = summary(&ts.out("run"));
    assert!(
        s.countermeasure_steps.is_empty(),
        "the passive K needs no action"
    );
    // The hijack reads as an added input at its first deviation, as a leader
    // from the next: the grounded regime is the one measured.
    assert_rate(&s, RateAfter::Grounded, true, 5e-3, "robust");
    // On the section 6.2 network no robust K exists: refused with both numbers,
    // nothing started.
    let refused = text
        .replace("a = [[1.0, 1.0]", "a = [[1.07, 1.0]")
        .replace("n = 16\nd = 6\nseed = 4", "n = 20\nd = 6\nseed = 1051");
    std::fs::write(&sc, refused).expect("write");
    let (status, err) = run_to_end(&ts, &sc, &ts.out("refused"), &[]);
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(
        err.contains("robust") && err.contains("M(A) = 1.07") && err.contains("δ = "),
        "{err}"
    );
    assert!(!ts.out("refused").exists());
    ts.assert_clean();
}

#[test]
fn a_countermeasure_longer_than_the_agents_patience_keeps_them_alive() {
    // Ground-more of exactly 4 more nodes on a 300-agent network: the greedy
    // search computes a grounded spectrum per candidate and addition, seconds on
    // two cores — longer than the 2 s of silence after which an agent gives up on
    // its coordinator. The coordinator runs it off its clock thread and keeps the
    // heartbeat going, so every agent waits, and the decision lands at the same
    // step as in the reference: still bit-equal.
    let ts = TestSwarm::new("slowcm");
    let sc = ts.scenario(
        300,
        6,
        120,
        "[defence]\npolicy = \"ground-more\"\nadd = 4\n\
         [[attack]]\nnode = 0\nat = 30\nmode = \"freeze\"",
    );
    let out = ts.out("run");
    let mut child = ts
        .coordinator(&[
            "run",
            sc.to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
        ])
        // The analysis's duration is logged at info, into run.log.
        .env("RUST_LOG", "warn,runtime::swarm=info")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn coordinator");
    let status = wait_bounded(&mut child, Duration::from_secs(180));
    assert!(
        status.success(),
        "{}",
        std::fs::read_to_string(out.join("run.log")).unwrap_or_default()
    );
    // The precondition: the analysis did outlast the agents' patience.
    let log = std::fs::read_to_string(out.join("run.log")).expect("run.log");
    let longest = log
        .lines()
        .filter(|l| l.contains("defender's analysis"))
        .filter_map(|l| {
            l.split("ms=")
                .nth(1)?
                .split_whitespace()
                .next()?
                .parse::<u64>()
                .ok()
        })
        .max()
        .expect("the analysis is logged");
    assert!(
        longest > agent::protocol::COORDINATOR_SILENCE_MS,
        "the countermeasure took only {longest} ms here: raise `add` so it outlasts {} ms",
        agent::protocol::COORDINATOR_SILENCE_MS
    );
    let s = summary(&out);
    assert_eq!(s.outcome, Outcome::Completed);
    assert!(
        matches!(s.countermeasures.first(), Some(Event::Countermeasure { added, .. }) if added.len() == 4),
        "{s:?}"
    );
    simulate(&ts, &sc, &ts.out("ref"));
    assert_bit_equal(&out, &ts.out("ref"));
    ts.assert_clean();
}

#[test]
fn a_second_coordinator_of_a_running_swarm_is_refused_and_harms_nothing() {
    let ts = TestSwarm::new("second");
    let mut coord = start_long_run(&ts, 10);
    let run = ts.out("run");
    let files = ["plan.json", "graph.json", "scenario.toml"];
    let before: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(run.join(f)).expect("live file"))
        .collect();
    let log_before = std::fs::metadata(run.join("run.log"))
        .expect("run.log")
        .len();
    // The same swarm name into the same directory, for another N.
    let sc = ts.scenario(12, 3, 50, "");
    let o = ts
        .coordinator(&[
            "run",
            sc.to_str().expect("utf-8"),
            "--out",
            run.to_str().expect("utf-8"),
        ])
        .output()
        .expect("second coordinator");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("is already running"), "{err}");
    // The live run's files are as they were, and it goes on.
    for (f, b) in files.iter().zip(&before) {
        assert_eq!(
            &std::fs::read(run.join(f)).expect("read"),
            b,
            "{f} was rewritten"
        );
    }
    assert!(
        std::fs::metadata(run.join("run.log"))
            .expect("run.log")
            .len()
            >= log_before
    );
    assert!(
        !std::fs::read(run.join("summary.json")).is_ok_and(|s| !s.is_empty()),
        "a summary appeared"
    );
    let step = swarm_step(&ts);
    std::thread::sleep(Duration::from_millis(200));
    assert!(swarm_step(&ts) > step, "the live run stalled");
    terminate(&mut coord);
    let traj = std::fs::read(run.join("trajectories.csv")).expect("trajectories");
    assert!(
        !traj.contains(&0u8),
        "NUL bytes in the live run's trajectories"
    );
    ts.assert_clean();
}

/// SIGTERM to a running coordinator: it stops in order, exit 143.
fn terminate(coord: &mut Child) {
    signal_pid("-TERM", coord.id());
    assert_eq!(
        wait_bounded(coord, Duration::from_secs(10)).code(),
        Some(143)
    );
}

fn signal_pid(sig: &str, pid: u32) {
    assert!(
        Command::new("kill")
            .args([sig, &pid.to_string()])
            .status()
            .expect("kill")
            .success()
    );
}

#[test]
fn a_stopped_agent_is_the_one_the_step_timeout_names() {
    let ts = TestSwarm::new("stopped");
    let mut coord = start_long_run_with(&ts, 20, &["--step-timeout", "1"]);
    let pid = ts.agent_pid(0).expect("agent 0");
    signal_pid("-STOP", pid);
    let status = wait_bounded(&mut coord, Duration::from_secs(20));
    let err = stderr_of(&mut coord);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("agents 0 did not deliver step"),
        "not exactly agent 0: {err}"
    );
    // A stopped process is still killed and reaped.
    let _ = Command::new("kill")
        .args(["-CONT", &pid.to_string()])
        .status();
    assert!(ts.wait_no_processes(Duration::from_secs(10)).is_empty());
    ts.assert_clean();
}

#[test]
fn a_stalled_coordinator_says_so_instead_of_blaming_an_agent() {
    let ts = TestSwarm::new("stallco");
    let mut coord = start_long_run(&ts, 10);
    // Stopped for longer than the agents' patience: they give up on it.
    signal_pid("-STOP", coord.id());
    std::thread::sleep(Duration::from_millis(
        agent::protocol::COORDINATOR_SILENCE_MS + 1_500,
    ));
    signal_pid("-CONT", coord.id());
    let status = wait_bounded(&mut coord, Duration::from_secs(20));
    let err = stderr_of(&mut coord);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("the coordinator itself was stalled"), "{err}");
    assert!(!err.contains("died"), "an agent was blamed: {err}");
    ts.assert_clean();
}

#[test]
fn simulate_stops_on_a_signal_and_says_so() {
    let ts = TestSwarm::new("simsig");
    // The double integrator: states stay finite however long it runs (an
    // unstable A would leave f64 within the 300 ms and end the run by itself).
    let sc = ts.dir.join("long.toml");
    std::fs::write(
        &sc,
        format!(
            "name = \"{}\"\nsteps = 50000000\n[graph]\nn = 20\nd = 6\nseed = 1\n[dynamics]\n\
             a = [[1.0, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\nk = [0.0157, 0.1826]\n\
             [initial]\nseed = 1\nscale = 5.0\n",
            ts.name
        ),
    )
    .expect("write");
    let out = ts.out("ref");
    let mut child = ts
        .coordinator(&[
            "simulate",
            sc.to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("simulate");
    let t = Instant::now();
    while !out.join("trajectories.csv").exists() {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "simulate did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    signal_pid("-TERM", child.id());
    let status = wait_bounded(&mut child, Duration::from_secs(10));
    let err = stderr_of(&mut child);
    assert_eq!(status.code(), Some(143), "{err}");
    assert!(err.contains("interrupted by signal 15"), "{err}");
    let s = summary(&out);
    assert_eq!(s.outcome, Outcome::Interrupted, "{s:?}");
    let done = s.steps_completed;
    assert!(done > 0 && done < 50_000_000, "{s:?}");
    // What was recorded is whole: D(k) for every step up to the last.
    assert_eq!(disagreement_series(&out).len() as u64, done + 1);
}

#[test]
fn a_closed_terminal_stops_the_run_in_order() {
    // SIGHUP is what a closed terminal sends: the run stops as on SIGTERM.
    let ts = TestSwarm::new("hup");
    let mut coord = start_long_run(&ts, 10);
    signal_pid("-HUP", coord.id());
    let status = wait_bounded(&mut coord, Duration::from_secs(10));
    assert_eq!(status.code(), Some(129), "{}", stderr_of(&mut coord));
    assert_eq!(summary(&ts.out("run")).outcome, Outcome::Interrupted);
    ts.assert_clean();
}

#[test]
fn a_swarm_of_the_largest_size_starts_runs_and_equals_the_reference() {
    // MAX_AGENTS processes on two cores: spawning them takes seconds, longer
    // than an agent waits for a silent coordinator — the heartbeat goes on
    // while they are spawned.
    let ts = TestSwarm::new("max");
    let sc = ts.scenario(agent::protocol::MAX_AGENTS, 6, 20, "k = [0.0476, 0.2036]");
    run_against_reference(&ts, &sc);
    assert_eq!(
        summary(&ts.out("run")).n_agents,
        agent::protocol::MAX_AGENTS
    );
    ts.assert_clean();
}

#[test]
fn the_recording_reaches_the_disk_while_the_run_goes_on() {
    // At most a second of a run waits in memory: a crash loses no more.
    let ts = TestSwarm::new("flush");
    let mut coord = start_long_run(&ts, 10);
    std::thread::sleep(Duration::from_millis(2_000));
    let traj = std::fs::read_to_string(ts.out("run").join("trajectories.csv")).expect("read");
    let lines: Vec<&str> = traj.lines().collect();
    // 10 agents at 200 steps/s for over a second: well over 100 steps on disk.
    assert!(lines.len() > 1_000, "{} lines on disk mid-run", lines.len());
    let whole = traj.ends_with('\n') && lines[1..].iter().all(|l| l.split(',').count() == 4);
    assert!(whole, "a partial line on disk");
    terminate(&mut coord);
    ts.assert_clean();
}

#[test]
fn agents_started_by_hand_exit_non_zero_after_a_failed_run() {
    // A join-mode run that fails (one agent stopped: the step times out) ends
    // its agents with ABORT, not STOP: a launcher script sees the failure in
    // every agent's exit status, not only the coordinator's.
    let ts = TestSwarm::new("abort");
    let sc = ts.scenario(4, 3, 1_000_000, "k = [0.0476, 0.2036]");
    let mut coord = ts
        .coordinator(&[
            "run",
            sc.to_str().expect("utf-8"),
            "--out",
            ts.out("run").to_str().expect("utf-8"),
            "--join",
            "--rate",
            "200",
            "--step-timeout",
            "1",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("coordinator");
    let mut agents: Vec<Child> = (0..4)
        .map(|id| {
            Command::new(workspace_bin("agent"))
                .args(["--swarm", &ts.name, "--id", &id.to_string()])
                .stderr(Stdio::piped())
                .spawn()
                .expect("agent")
        })
        .collect();
    let t = Instant::now();
    while !ts.out("run").join("trajectories.csv").exists() {
        assert!(t.elapsed() < Duration::from_secs(20), "no run");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    signal_pid("-STOP", agents[3].id());
    // The step times out after 1 s and the others are told ABORT; agent 3
    // resumes as soon as agent 0 has gone, within the coordinator's grace
    // period for hand-started agents, so it too sees the ABORT and the
    // coordinator can remove everything.
    let t = Instant::now();
    while agents[0].try_wait().expect("try_wait").is_none() {
        assert!(t.elapsed() < Duration::from_secs(20), "agent 0 never ended");
        std::thread::sleep(Duration::from_millis(10));
    }
    signal_pid("-CONT", agents[3].id());
    assert_eq!(
        wait_bounded(&mut coord, Duration::from_secs(20)).code(),
        Some(1)
    );
    for (id, a) in agents.iter_mut().enumerate() {
        let status = wait_bounded(a, Duration::from_secs(10));
        let err = stderr_of(a);
        assert!(
            !status.success(),
            "agent {id} exited 0 after a failed run: {err}"
        );
        if id < 3 {
            assert!(
                err.contains("ended the run before its end"),
                "agent {id}: {err}"
            );
        }
    }
    ts.assert_clean();
}

#[test]
fn a_swarm_under_another_shm_base_leaves_nothing_in_dev_shm() {
    // iceoryx2 puts some files in /dev/shm whatever the root: with
    // GROUNDING_SWARM_SHM set they must go too.
    let ts = TestSwarm::new("shmbase");
    let base = ts.dir.join("shm");
    std::fs::create_dir_all(&base).expect("mkdir");
    let sc = ts.scenario(6, 3, 20, "");
    let o = ts
        .coordinator(&[
            "run",
            sc.to_str().expect("utf-8"),
            "--out",
            ts.out("run").to_str().expect("utf-8"),
        ])
        .env("GROUNDING_SWARM_SHM", &base)
        .output()
        .expect("coordinator");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let prefix = agent::protocol::swarm_prefix(&ts.name);
    for dir in [Path::new("/dev/shm"), base.as_path()] {
        let left: Vec<String> = std::fs::read_dir(dir)
            .expect("read shm")
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|f| f.starts_with(&prefix))
            .collect();
        assert!(left.is_empty(), "left in {}: {left:?}", dir.display());
    }
    assert!(!base.join("grounding-swarm").join(&ts.name).exists());
    ts.assert_clean();
}

#[test]
fn a_state_that_leaves_f64_ends_the_run_with_the_step_named() {
    // A = [[10, 1], [0, 10]], K = 0: every state grows tenfold a step and leaves f64
    // near step 308 — in the swarm and the reference alike, at the same step,
    // with the same recording up to it; no flood of identifications.
    let ts = TestSwarm::new("overflow");
    let text = format!(
        "name = \"{}\"\nsteps = 1000\n[graph]\nn = 8\nd = 3\nseed = 1\n[dynamics]\n\
         a = [[10.0, 1.0], [0.0, 10.0]]\nb = [0.0, 1.0]\nk = [0.0, 0.0]\n[initial]\nseed = 1\nscale = 5.0\n",
        ts.name
    );
    let sc = ts.dir.join("overflow.toml");
    std::fs::write(&sc, text).expect("write");
    let (status, err) = run_to_end(&ts, &sc, &ts.out("run"), &[]);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("overflow at step"), "{err}");
    let o = ts
        .coordinator(&[
            "simulate",
            sc.to_str().expect("utf-8"),
            "--out",
            ts.out("ref").to_str().expect("utf-8"),
        ])
        .output()
        .expect("simulate");
    let ref_err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{ref_err}");
    let step = |e: &str| {
        e.split("overflow at step ")
            .nth(1)
            .and_then(|r| r.split(':').next())
            .map(String::from)
    };
    assert_eq!(step(&err), step(&ref_err), "{err} / {ref_err}");
    assert_bit_equal(&ts.out("run"), &ts.out("ref"));
    for dir in ["run", "ref"] {
        let s = summary(&ts.out(dir));
        assert_eq!(s.outcome, Outcome::Failed, "{s:?}");
        assert!(s.identified.is_empty(), "{s:?}");
    }
    ts.assert_clean();
}

/// Starts `attacker --swarm NAME ARGS…` and returns its output.
fn attack(ts: &TestSwarm, args: &[&str]) -> std::process::Output {
    Command::new(workspace_bin("attacker"))
        .args(["--swarm", &ts.name])
        .args(args)
        .output()
        .expect("attacker")
}

/// State rows of `node` in a run's trajectories, by step.
fn node_rows(out: &Path, node: usize) -> Vec<String> {
    std::fs::read_to_string(out.join("trajectories.csv"))
        .expect("trajectories.csv")
        .lines()
        .skip(1)
        .filter_map(|l| {
            let mut f = l.splitn(3, ',');
            let (_, agent, x) = (f.next()?, f.next()?, f.next()?);
            (agent.parse::<usize>().ok()? == node).then(|| x.to_string())
        })
        .collect()
}

#[test]
fn a_late_order_for_several_nodes_applies_at_one_step_on_all_and_is_recorded() {
    let ts = TestSwarm::new("latemulti");
    let mut coord = start_long_run(&ts, 12);
    // Step 1 has long passed: the order is late, and all three targets must
    // apply it at the one step the coordinator stamps on it.
    let o = attack(&ts, &["--node", "2,5,9", "--at", "1", "freeze"]);
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let applied: usize = out
        .split("every target applies it from step ")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no late step in {out:?}"));
    std::thread::sleep(Duration::from_millis(300));
    terminate(&mut coord);
    let run = ts.out("run");
    for node in [2, 5, 9] {
        let rows = node_rows(&run, node);
        assert!(rows.len() > applied + 20, "too few steps recorded");
        // Frozen at x(applied): x(applied + 1) = x(applied) = … to the end.
        assert_ne!(
            rows[applied - 1],
            rows[applied],
            "node {node} frozen too early"
        );
        assert!(
            rows[applied..].iter().all(|r| *r == rows[applied]),
            "node {node} not frozen from step {applied}"
        );
    }
    // The ground truth, in attacks.jsonl and the summary alike.
    let recorded = applied_attacks(&run, true);
    assert_eq!(recorded.len(), 1, "{recorded:?}");
    let r = &recorded[0];
    assert_eq!(r.attack.nodes, [2, 5, 9]);
    assert_eq!(r.attack.at, 1);
    assert_eq!(r.attack.mode.name(), "freeze");
    assert_eq!(r.applied, Some(applied as u64));
    assert_eq!(r.source, OrderSource::Attacker);
    assert!(r.pid.is_some_and(|p| p > 0));
    assert_eq!(summary(&run).applied_attacks, recorded);
    ts.assert_clean();
}

#[test]
fn no_accepted_order_is_lost_and_a_full_port_is_refused() {
    // A swarm set up with no agent yet (join mode): nothing reads the orders,
    // so the coordinator delivers one ring of them, the port holds one more
    // ring, and the next attacker is refused with exit 1.
    let ts = TestSwarm::new("ring");
    let slots = agent::protocol::ATTACK_SLOTS;
    let sc = ts.scenario(6, 3, 60, "");
    let mut coord = spawn_join_coordinator(&ts, &sc, "60");
    let t = Instant::now();
    while !Path::new(&agent::protocol::swarm_root(&ts.name)).exists() {
        assert!(t.elapsed() < Duration::from_secs(20), "swarm not set up");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Two rings of orders, in batches of 4 attackers at a time (the swarm's
    // services take a few attached processes beyond the agents). Every order
    // but one is a release far in the future (no effect); order 100, which
    // waits on the port until agents run, freezes node 4 from step 30.
    let order = |i: usize| -> Vec<String> {
        let base = ["--join-timeout", "0.5"].map(String::from).to_vec();
        let what: Vec<&str> = if i == 100 {
            vec!["--node", "4", "--at", "30", "freeze"]
        } else {
            vec!["--node", "1", "--at", "1000000", "release"]
        };
        base.into_iter()
            .chain(what.into_iter().map(String::from))
            .collect()
    };
    for batch in (0..2 * slots).collect::<Vec<_>>().chunks(4) {
        let children: Vec<(usize, Child)> = batch
            .iter()
            .map(|&i| {
                let c = Command::new(workspace_bin("attacker"))
                    .args(["--swarm", &ts.name])
                    .args(order(i))
                    .stdout(Stdio::piped())
                    .stderr(Stdio::piped())
                    .spawn()
                    .expect("attacker");
                (i, c)
            })
            .collect();
        for (i, c) in children {
            let o = c.wait_with_output().expect("attacker");
            assert!(
                o.status.success(),
                "order {i}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
    }
    let o = attack(
        &ts,
        &[
            "--join-timeout",
            "0.5",
            "--node",
            "1",
            "--at",
            "5",
            "release",
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("the attack port is full"), "{err}");
    // Agents come: every accepted order is delivered, none overwritten.
    let mut agents = start_agents(&ts, 0..6);
    assert!(wait_bounded(&mut coord, Duration::from_secs(60)).success());
    for a in &mut agents {
        assert!(wait_bounded(a, Duration::from_secs(10)).success());
    }
    let run = ts.out("run");
    let recorded = applied_attacks(&run, true);
    assert_eq!(recorded.len(), 2 * slots);
    for (i, r) in recorded.iter().enumerate() {
        assert_eq!(r.sequence, i as u64);
        assert_eq!(r.applied, Some(r.attack.at), "order {i}: {r:?}");
    }
    let frozen = recorded
        .iter()
        .filter(|r| r.attack.mode.name() == "freeze")
        .count();
    assert_eq!(frozen, 1);
    let rows = node_rows(&run, 4);
    assert_ne!(rows[29], rows[30], "node 4 frozen too early");
    assert!(
        rows[30..].iter().all(|r| *r == rows[30]),
        "node 4 not frozen from 30"
    );
    ts.assert_clean();
}

/// Starts the `hold_writer` example on the swarm and waits until it holds the
/// attack port's writer.
fn hold_writer(ts: &TestSwarm) -> KillOnDrop {
    let mut holder = KillOnDrop(
        Command::new(grounding_swarm::workspace_example("hold_writer"))
            .arg(&ts.name)
            .stdout(Stdio::piped())
            .spawn()
            .expect("hold_writer"),
    );
    let mut line = String::new();
    use std::io::BufRead;
    std::io::BufReader::new(holder.0.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("read");
    assert_eq!(line.trim(), "holding");
    holder
}

#[test]
fn a_killed_attacker_holding_the_port_does_not_disable_it() {
    let ts = TestSwarm::new("deadwriter");
    let mut coord = start_long_run(&ts, 8);
    // An attacker that took the port's one writer, killed while holding it.
    let mut holder = hold_writer(&ts);
    // While it lives, an attacker waits for its turn, and says so at the end.
    let o = attack(
        &ts,
        &[
            "--join-timeout",
            "0.5",
            "--node",
            "3",
            "--at",
            "1000000",
            "release",
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    signal_pid("-KILL", holder.0.id());
    let _ = holder.0.wait();
    // Dead, its writer is reclaimed: the next attacker gets through.
    let o = attack(&ts, &["--node", "3", "--at", "1000000", "release"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    terminate(&mut coord);
    assert_eq!(applied_attacks(&ts.out("run"), true).len(), 1);
    ts.assert_clean();
}

#[test]
fn an_attached_attacker_does_not_stop_the_clean_up() {
    let ts = TestSwarm::new("attached");
    let mut coord = start_long_run(&ts, 8);
    let mut holder = hold_writer(&ts);
    terminate(&mut coord);
    // Still attached, and yet nothing of the swarm is left.
    assert!(holder.0.try_wait().expect("try_wait").is_none());
    let f = ts.shm_leftovers();
    assert!(f.is_empty(), "shared memory left: {f:?}");
    drop(holder);
    ts.assert_clean();
}

#[test]
fn a_forking_attacker_bin_cannot_hold_the_coordinator() {
    // An attacker binary that leaves a descendant holding its stderr: the
    // coordinator used to wait for the pipe to close (here 60 s).
    let ts = TestSwarm::new("forking");
    let script = ts.dir.join("attacker.sh");
    std::fs::write(
        &script,
        format!(
            "#!/bin/sh\nsleep 61.25 &\nexec {} \"$@\"\n",
            workspace_bin("attacker").display()
        ),
    )
    .expect("write");
    assert!(
        Command::new("chmod")
            .args(["+x", script.to_str().expect("utf-8")])
            .status()
            .expect("chmod")
            .success()
    );
    let sc = ts.scenario(8, 3, 80, "k = [0.0476, 0.2036]");
    let text = std::fs::read_to_string(&sc).expect("read")
        + "\n[[attack]]\nnode = 2\nat = 20\nmode = \"freeze\"\n";
    std::fs::write(&sc, text).expect("write");
    let t = Instant::now();
    let (status, err) = run_to_end(
        &ts,
        &sc,
        &ts.out("run"),
        &["--attacker-bin", script.to_str().expect("utf-8")],
    );
    assert!(status.success(), "{err}");
    assert!(
        t.elapsed() < Duration::from_secs(30),
        "took {:?}",
        t.elapsed()
    );
    simulate(&ts, &sc, &ts.out("ref"));
    assert_bit_equal(&ts.out("run"), &ts.out("ref"));
    let rec = applied_attacks(&ts.out("run"), true);
    assert_eq!(rec[0].source, OrderSource::Scenario { index: 0 });
    // …and its descendant is gone with its process group.
    let left: Vec<String> = std::fs::read_dir("/proc")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| std::fs::read(e.path().join("cmdline")).ok())
        .map(|c| String::from_utf8_lossy(&c).into_owned())
        .filter(|c| c.contains("61.25"))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    ts.assert_clean();
}

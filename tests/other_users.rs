//! Other users on the same machine: an unprivileged user can neither read,
//! join, attack, rename nor block root's swarm, and root's swarm of the same
//! name does not block theirs. Needs root (to create the user); it says so and
//! passes elsewhere, but fails under CI (`CI=true`). The user, its processes, the private shm base and
//! every file are removed at the end, pass or fail.

use grounding_swarm::{KillOnDrop, wait_bounded, workspace_bin};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A test user and a scratch directory, removed on drop.
struct World {
    user: String,
    dir: PathBuf,
    /// The binaries, copied where the user may run them (the checkout may not
    /// be readable by others).
    bin: PathBuf,
    /// A private shm base (sticky, like /dev/shm), for both users.
    base: PathBuf,
}

impl World {
    fn new() -> World {
        let user = format!("gsu{}", std::process::id() % 1_000_000);
        let dir = PathBuf::from(format!("/tmp/gs-users-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("mkdir");
        let w = World {
            bin: dir.join("bin"),
            base: dir.join("shm"),
            user,
            dir,
        };
        let ok = Command::new("useradd")
            .args([
                "--no-create-home",
                "--shell",
                "/usr/sbin/nologin",
                "--user-group",
                &w.user,
            ])
            .status()
            .expect("useradd");
        assert!(ok.success(), "useradd {}", w.user);
        for d in [&w.dir, &w.bin] {
            std::fs::create_dir_all(d).expect("mkdir");
            std::fs::set_permissions(d, std::fs::Permissions::from_mode(0o755)).expect("chmod");
        }
        std::fs::create_dir_all(&w.base).expect("mkdir");
        std::fs::set_permissions(&w.base, std::fs::Permissions::from_mode(0o1777)).expect("chmod");
        for b in ["coordinator", "agent", "attacker"] {
            std::fs::copy(workspace_bin(b), w.bin.join(b)).expect("copy binary");
        }
        w
    }

    /// A command of ours (`coordinator`, `agent`, `attacker`) run as root.
    fn as_root(&self, bin: &str) -> Command {
        let mut c = Command::new(self.bin.join(bin));
        c.env("GROUNDING_SWARM_SHM", &self.base)
            .env("RUST_LOG", "warn");
        c
    }

    /// Any command run as the test user.
    fn as_user(&self, program: &str) -> Command {
        let mut c = Command::new("setpriv");
        c.args([
            &format!("--reuid={}", self.user),
            &format!("--regid={}", self.user),
            "--clear-groups",
            "--",
            program,
        ])
        .env("GROUNDING_SWARM_SHM", &self.base)
        .env("RUST_LOG", "warn")
        .current_dir(&self.dir);
        c
    }

    /// A scenario file everyone may read.
    fn scenario(&self, file: &str, name: &str, steps: u64) -> PathBuf {
        let p = self.dir.join(file);
        std::fs::write(
            &p,
            format!(
                "name = \"{name}\"\nsteps = {steps}\n[graph]\nn = 8\nd = 3\nseed = 1051\n\
                 [dynamics]\na = [[1.0, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\nk = [0.0476, 0.2036]\n\
                 [initial]\nseed = 7\nscale = 5.0\n"
            ),
        )
        .expect("write scenario");
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o644)).expect("chmod");
        p
    }

    fn uid(&self) -> u32 {
        let o = Command::new("id")
            .args(["-u", &self.user])
            .output()
            .expect("id");
        String::from_utf8_lossy(&o.stdout)
            .trim()
            .parse()
            .expect("uid")
    }
}

impl Drop for World {
    fn drop(&mut self) {
        use std::os::unix::fs::MetadataExt;
        let uid = Command::new("id")
            .args(["-u", &self.user])
            .output()
            .ok()
            .and_then(|o| {
                String::from_utf8_lossy(&o.stdout)
                    .trim()
                    .parse::<u32>()
                    .ok()
            });
        let _ = Command::new("pkill")
            .args(["-KILL", "-u", &self.user])
            .status();
        std::thread::sleep(Duration::from_millis(100));
        // Whatever the user's processes left in /dev/shm (root's swarm cleans its own).
        if let Some(uid) = uid {
            for e in std::fs::read_dir("/dev/shm")
                .into_iter()
                .flatten()
                .flatten()
            {
                if e.metadata().is_ok_and(|m| m.uid() == uid) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        let _ = Command::new("userdel").arg(&self.user).status();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn output(mut c: impl std::borrow::BorrowMut<Command>) -> Output {
    c.borrow_mut().stdin(Stdio::null()).output().expect("spawn")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn another_user_can_neither_reach_nor_block_roots_swarm_nor_be_blocked() {
    if !grounding_swarm::runs_as_root("creating a test user needs root") {
        return;
    }
    let w = World::new();
    let uid = w.uid();
    let swarm = format!("shared{}", std::process::id());
    let base = w.base.to_str().expect("utf-8").to_string();

    // Root's swarm, running.
    let sc = w.scenario("root.toml", &swarm, 100_000);
    let root_out = w.dir.join("root-run");
    let mut coord = KillOnDrop(
        w.as_root("coordinator")
            .args(["run", sc.to_str().expect("utf-8"), "--rate", "100", "--out"])
            .arg(&root_out)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("coordinator"),
    );
    let root_root = format!("{base}/grounding-swarm-0");
    let t = Instant::now();
    while !root_out.join("disagreement.csv").exists() {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "root's swarm did not start"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(300));

    // Read: neither its root nor its shared memory.
    let o = output(w.as_user("ls").arg(&root_root));
    assert!(
        !o.status.success(),
        "the user listed root's root: {}",
        text(&o)
    );
    let data: Vec<PathBuf> = std::fs::read_dir("/dev/shm")
        .expect("/dev/shm")
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|f| f.to_string_lossy().starts_with(&format!("gs.0.{swarm}.")))
        })
        .collect();
    assert!(!data.is_empty(), "root's swarm has no shared memory?");
    // None of it is open to others — iceoryx2's management segment included,
    // which it creates writable by all.
    for f in &data {
        use std::os::unix::fs::MetadataExt;
        let mode = std::fs::metadata(f).map(|m| m.mode() & 0o777).unwrap_or(0);
        assert_eq!(mode, 0o600, "{} has mode {mode:o}", f.display());
    }
    let o = output(w.as_user("cat").arg(&data[0]));
    assert!(!o.status.success(), "the user read {}", data[0].display());

    // Attack or join: the user's tools look in the user's own root, where this
    // swarm does not exist.
    let attacker = w.bin.join("attacker");
    let o = output(
        w.as_user(attacker.to_str().expect("utf-8"))
            .args(["--swarm", &swarm, "--node", "1", "--at", "5", "freeze"]),
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("not running"), "{}", text(&o));
    let agent = w.bin.join("agent");
    let o = output(w.as_user(agent.to_str().expect("utf-8")).args([
        "--swarm",
        &swarm,
        "--id",
        "3",
        "--join-timeout",
        "0.5",
    ]));
    assert!(!o.status.success(), "the user's agent joined: {}", text(&o));

    // Rename: the base is sticky, the root root's.
    let o = output(
        w.as_user("mv")
            .args([&root_root, &format!("{base}/stolen")]),
    );
    assert!(!o.status.success(), "the user renamed root's root");

    // Not blocked by root: the user's own swarm of the very same name runs.
    let user_out = w.dir.join("user-run");
    std::fs::create_dir_all(&user_out).expect("mkdir");
    let o = output(Command::new("chown").args([&w.user, user_out.to_str().expect("utf-8")]));
    assert!(o.status.success());
    let short = w.scenario("user.toml", &swarm, 50);
    let o = output(
        w.as_user(w.bin.join("coordinator").to_str().expect("utf-8"))
            .args(["run", short.to_str().expect("utf-8"), "--force", "--out"])
            .arg(&user_out),
    );
    assert!(o.status.success(), "the user's swarm failed: {}", text(&o));

    // Root's swarm was never touched: still running, no order received.
    assert!(
        coord.0.try_wait().expect("try_wait").is_none(),
        "root's swarm stopped"
    );
    std::thread::sleep(Duration::from_millis(200));
    let o = output(Command::new("kill").args(["-TERM", &coord.0.id().to_string()]));
    assert!(o.status.success());
    assert_eq!(
        wait_bounded(&mut coord.0, Duration::from_secs(10)).code(),
        Some(143)
    );
    let attacks = std::fs::read_to_string(root_out.join("attacks.jsonl")).expect("attacks.jsonl");
    assert!(attacks.is_empty(), "{attacks}");
    assert!(
        !Path::new(&root_root).join(&swarm).exists(),
        "root's swarm left its root"
    );

    // Block: a user who creates root's directory first does not get root's
    // swarms — root refuses it, naming the owner.
    let base2 = w.dir.join("shm2");
    std::fs::create_dir_all(&base2).expect("mkdir");
    std::fs::set_permissions(&base2, std::fs::Permissions::from_mode(0o1777)).expect("chmod");
    let planted = base2.join("grounding-swarm-0");
    let o = output(w.as_user("mkdir").args(["-m", "0777"]).arg(&planted));
    assert!(o.status.success(), "{}", text(&o));
    let mut c = w.as_root("coordinator");
    c.env("GROUNDING_SWARM_SHM", &base2)
        .args(["run", short.to_str().expect("utf-8"), "--out"])
        .arg(w.dir.join("root-run-2"));
    let o = output(c);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains(&format!("owned by uid {uid}, not by this user")),
        "{}",
        text(&o)
    );
    // Nothing of root's was made in it.
    assert_eq!(std::fs::read_dir(&planted).expect("read").count(), 0);
}

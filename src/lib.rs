//! grounding-swarm: the workspace root. Its `tests/` spawn the workspace's real
//! binaries; this library only helps them find those binaries and wait for them.

use std::path::PathBuf;

/// Path of a workspace binary built into the same target directory as the running
/// test (`cargo test --workspace --release` builds every member's binaries first).
pub fn workspace_bin(name: &str) -> PathBuf {
    built(name, "")
}

/// Path of a workspace example (`cargo test --workspace --release` builds them too).
pub fn workspace_example(name: &str) -> PathBuf {
    built(name, "examples")
}

fn built(name: &str, sub: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> → target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("test executable lives in target/<profile>/deps");
    let bin = dir
        .join(sub)
        .join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} not built: run the tests with `cargo test --workspace --release`",
        bin.display()
    );
    bin
}

/// Waits for `child` at most `within`, then kills it and fails the test.
pub fn wait_bounded(
    child: &mut std::process::Child,
    within: std::time::Duration,
) -> std::process::ExitStatus {
    let t = std::time::Instant::now();
    loop {
        if let Some(s) = child.try_wait().expect("try_wait") {
            return s;
        }
        if t.elapsed() >= within {
            let _ = child.kill();
            let _ = child.wait();
            panic!("process did not finish within {within:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// A child killed when dropped (a test's helper process, gone even when the
/// test fails).
pub struct KillOnDrop(pub std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Whether this test runs as root, which `why` needs. A test that cannot run
/// otherwise says so and passes on a developer's machine, but fails under CI
/// (`CI=true`), which runs as root: a guard skipped there would hide the test.
pub fn runs_as_root(why: &str) -> bool {
    let root = std::process::Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    if !root {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "{why}: CI runs as root"
        );
        eprintln!("not run: {why}");
    }
    root
}

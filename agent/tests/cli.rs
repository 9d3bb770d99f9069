//! The `agent` binary on its own: it never hangs and never litters.

use std::process::Command;
use std::time::{Duration, Instant};

fn agent(args: &[&str]) -> (Option<i32>, String, Duration) {
    let t = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_agent"))
        .args(args)
        .output()
        .expect("spawn agent");
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
        t.elapsed(),
    )
}

#[test]
fn a_missing_swarm_is_a_bounded_wait_and_a_clear_error() {
    let name = format!("nosuch-{}", std::process::id());
    let (code, err, took) = agent(&["--swarm", &name, "--id", "3", "--join-timeout", "0.5"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("does not exist"), "{err}");
    assert!(took < Duration::from_secs(5), "took {took:?}");
    let root = agent::protocol::swarm_root(&name);
    assert!(!std::path::Path::new(&root).exists(), "{root} left behind");
}

#[test]
fn bad_arguments_exit_2() {
    let (code, err, _) = agent(&["--swarm", "a/b", "--id", "0", "--join-timeout", "0"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("invalid swarm name"), "{err}");
    let (code, _, _) = agent(&["--swarm", "x", "--id", "-1"]);
    assert_eq!(code, Some(2));
    for bad in ["nan", "1e300", "inf"] {
        let (code, err, _) = agent(&["--swarm", "x", "--id", "0", "--join-timeout", bad]);
        assert_eq!(code, Some(2), "{bad}: {err}");
        assert!(
            err.contains("--join-timeout") && !err.contains("panicked"),
            "{err}"
        );
    }
}

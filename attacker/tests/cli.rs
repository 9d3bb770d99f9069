//! The `attacker` binary on its own: bad input is exit 2 with one clear line.

use std::process::Command;
use std::time::{Duration, Instant};

fn attacker(args: &[&str]) -> (Option<i32>, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_attacker"))
        .args(args)
        .output()
        .expect("spawn attacker");
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn no_such_swarm_is_a_bounded_wait_and_exit_2() {
    let name = format!("nosuch-att-{}", std::process::id());
    let t = Instant::now();
    let (code, err) = attacker(&[
        "--swarm",
        &name,
        "--node",
        "1",
        "--at",
        "5",
        "freeze",
        "--join-timeout",
        "0.3",
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("is not running"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(t.elapsed() < Duration::from_secs(5));
    assert!(!std::path::Path::new(&agent::protocol::swarm_root(&name)).exists());
}

#[test]
fn malformed_arguments_exit_2() {
    for args in [
        vec!["--swarm", "x", "--node", "1", "--at", "5", "melt"],
        vec!["--swarm", "x", "--node", "1,a", "--at", "5", "release"],
        vec!["--swarm", "x", "--node", "1", "--at", "-5", "release"],
        vec![
            "--swarm",
            "x/y",
            "--node",
            "1",
            "--at",
            "5",
            "release",
            "--join-timeout",
            "0",
        ],
        vec![
            "--swarm", "x", "--node", "1", "--at", "5", "hijack", "--k1", "1,2",
        ],
        vec![
            "--swarm", "x", "--node", "1", "--at", "5", "freeze", "--value", "1,zz",
        ],
    ] {
        let (code, err) = attacker(&args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
    }
}

#[test]
fn an_out_of_bounds_duration_is_exit_2_naming_the_flag() {
    for bad in ["1e300", "nan"] {
        let (code, err) = attacker(&[
            "--swarm",
            "x",
            "--node",
            "1",
            "--at",
            "5",
            "release",
            "--join-timeout",
            bad,
        ]);
        assert_eq!(code, Some(2), "{bad}: {err}");
        assert!(
            err.contains("--join-timeout") && !err.contains("panicked"),
            "{err}"
        );
    }
}

//! Every command's `--help` ends with an example, and the examples work: the
//! analysis and coordinator ones are run as written, in order, in a scratch
//! directory; the attacker's and the agent's (which need a running swarm) are
//! run against none and must get past the flags to "not running".

use grounding_swarm::workspace_bin;
use std::path::{Path, PathBuf};
use std::process::Command;

struct Scratch(PathBuf);
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn help(bin: &str, sub: &[&str]) -> String {
    let o = Command::new(workspace_bin(bin))
        .args(sub)
        .arg("--help")
        .output()
        .expect("help");
    assert!(o.status.success(), "{bin} {sub:?} --help");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The subcommands `--help` lists (none for a command without them).
fn subcommands(text: &str) -> Vec<String> {
    text.split("Commands:\n")
        .nth(1)
        .map(|rest| {
            rest.lines()
                .take_while(|l| l.starts_with("  "))
                .filter_map(|l| l.split_whitespace().next())
                .filter(|c| *c != "help")
                .map(String::from)
                .collect()
        })
        .unwrap_or_default()
}

/// The example lines at the end of a help text.
fn examples(bin: &str, text: &str) -> Vec<String> {
    let ex: Vec<String> = text
        .split("Example:\n")
        .nth(1)
        .unwrap_or_else(|| panic!("{bin}: no example in\n{text}"))
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(String::from)
        .collect();
    assert!(!ex.is_empty(), "{bin}: empty example");
    for e in &ex {
        assert!(e.starts_with(&format!("{bin} ")), "{bin}: example {e:?}");
    }
    ex
}

/// Runs an example line as a shell would, with the workspace's binaries first
/// on PATH, in `dir`.
fn run(line: &str, dir: &Path, extra: &str) -> std::process::Output {
    let bin_dir = workspace_bin("coordinator")
        .parent()
        .expect("bin dir")
        .to_path_buf();
    let path = format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    Command::new("sh")
        .arg("-c")
        .arg(format!("{line}{extra}"))
        .current_dir(dir)
        .env("PATH", path)
        .env("RUST_LOG", "error")
        .output()
        .expect("sh")
}

#[test]
fn every_help_ends_with_an_example_that_works() {
    let dir = Scratch(std::env::temp_dir().join(format!("gs-help-{}", std::process::id())));
    std::fs::create_dir_all(dir.0.join("scenarios")).expect("mkdir");
    // The examples name the network scenario; its swarm name is made unique.
    let scenario = rundir::scenario::NETWORK_SCENARIO.replace(
        "name = \"demo\"",
        &format!("name = \"help{}\"", std::process::id()),
    );
    assert_ne!(scenario, rundir::scenario::NETWORK_SCENARIO);
    std::fs::write(dir.0.join("scenarios/network.toml"), scenario).expect("write");
    // `detect` and `campaign` run in process (no swarm), so the shipped
    // scenarios they name are copied as they are.
    std::fs::create_dir_all(dir.0.join("campaigns")).expect("mkdir");
    for shipped in [
        "scenarios/section-6-3-noisy.toml",
        "campaigns/policies.toml",
        "scenarios/section-6-3.toml",
    ] {
        std::fs::copy(
            Path::new(env!("CARGO_MANIFEST_DIR")).join(shipped),
            dir.0.join(shipped),
        )
        .unwrap_or_else(|e| panic!("copy {shipped}: {e}"));
    }

    for bin in ["topology", "coordinator"] {
        let top = help(bin, &[]);
        examples(bin, &top);
        // Generate (topology) and check/simulate (coordinator) come first: the
        // later examples read what they write.
        let mut subs = subcommands(&top);
        assert!(subs.len() >= 6, "{bin}: {subs:?}");
        let first = |s: &String| match s.as_str() {
            "generate" | "check" => 0,
            "simulate" => 1,
            "plot" | "metrics" => 2,
            _ => 3,
        };
        subs.sort_by_key(first);
        for sub in subs {
            for line in examples(bin, &help(bin, &[&sub])) {
                let o = run(&line, &dir.0, "");
                assert!(
                    o.status.success(),
                    "{line}: {}",
                    String::from_utf8_lossy(&o.stderr)
                );
            }
        }
    }

    // The attacker's and the agent's need a swarm: against none, each gets past
    // its flags to say so.
    let attacker = help("attacker", &[]);
    let mut lines = examples("attacker", &attacker);
    for mode in subcommands(&attacker) {
        let text = help(
            "attacker",
            &["--swarm", "x", "--node", "0", "--at", "0", &mode],
        );
        lines.extend(examples("attacker", &text));
    }
    assert!(lines.len() >= 6, "{lines:?}");
    for line in lines {
        let o = run(&line, &dir.0, "");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{line}: {err}");
        assert!(err.contains("is not running"), "{line}: {err}");
    }
    for line in examples("agent", &help("agent", &[])) {
        let o = run(&line, &dir.0, " --join-timeout 0.2");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{line}");
        assert!(err.contains("demo"), "{line}: {err}");
        assert!(!err.contains("Usage:"), "{line}: {err}");
    }
}

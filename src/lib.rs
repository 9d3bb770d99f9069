//! grounding-swarm: the workspace root. Its `tests/` spawn the workspace's real
//! binaries; this library only helps them find those binaries.

use std::path::PathBuf;

/// Path of a workspace binary built into the same target directory as the running
/// test (`cargo test --workspace` builds every member's binaries first).
pub fn workspace_bin(name: &str) -> PathBuf {
    built(name, "")
}

/// Path of a workspace example (`cargo test --workspace` builds them too).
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
        "{} not built: run the tests with `cargo test --workspace`",
        bin.display()
    );
    bin
}

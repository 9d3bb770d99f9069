//! The bridge binary at its edge: bad input is refused by name with exit 2
//! before any network or shared memory is touched.

use std::process::Command;

fn bridge(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_bridge"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("running the bridge");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_input_is_refused_by_name_with_exit_2() {
    let dir = std::env::temp_dir().join(format!("gs-bridge-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("mkdir");
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/section-6-2.toml");
    let hosts = dir.join("hosts.toml");
    std::fs::write(
        &hosts,
        "insecure = true\n[[host]]\nname = \"a\"\nagents = \"0-9\"\nendpoint = \"tcp/127.0.0.1:17447\"\n\
         [[host]]\nname = \"b\"\nagents = \"10-19\"\nendpoint = \"tcp/127.0.0.1:17448\"\n",
    )
    .expect("write");
    let h = hosts.to_str().expect("utf-8 path");
    let (code, err) = bridge(&[scenario, "--hosts", h, "--host", "c"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no host \"c\" (its hosts: a, b)"), "{err}");
    let (code, err) = bridge(&[scenario, "--hosts", "/nonexistent.toml", "--host", "a"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("/nonexistent.toml"), "{err}");
    // Agents 10-19 on no host: the layout is checked against the scenario's N.
    std::fs::write(
        &hosts,
        "insecure = true\n[[host]]\nname = \"a\"\nagents = \"0-9\"\nendpoint = \"tcp/127.0.0.1:17447\"\n",
    )
    .expect("write");
    let (code, err) = bridge(&[scenario, "--hosts", h, "--host", "a"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("agent 10 of 20 is on no host"), "{err}");
    // Unauthenticated unless the file says so.
    std::fs::write(
        &hosts,
        "[[host]]\nname = \"a\"\nagents = \"0-19\"\nendpoint = \"tcp/127.0.0.1:17447\"\n",
    )
    .expect("write");
    let (code, err) = bridge(&[scenario, "--hosts", h, "--host", "a"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("unauthenticated"), "{err}");
    let (code, err) = bridge(&["/nonexistent-scenario.toml", "--hosts", h, "--host", "a"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("nonexistent-scenario.toml"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

//! Small pieces every binary of the project shares: the stop signals, stderr
//! logging and checked durations from the command line.

use std::time::Duration;

/// The signals that stop a run in order — SIGINT, SIGTERM and SIGHUP (a
/// closed terminal) — each stored in the flag returned when it comes.
pub fn stop_signals() -> Result<std::sync::Arc<std::sync::atomic::AtomicUsize>, String> {
    let signal = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    for sig in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        signal_hook::flag::register_usize(sig, std::sync::Arc::clone(&signal), sig as usize)
            .map_err(|e| format!("installing the signal handler: {e}"))?;
    }
    Ok(signal)
}

/// Logs to stderr through `tracing`, filtered by `RUST_LOG` (default: warnings).
pub fn init_stderr_logging() {
    init_stderr_logging_with("warn");
}

/// [`init_stderr_logging`] with another filter when `RUST_LOG` is unset.
pub fn init_stderr_logging_with(default: &str) {
    use std::io::IsTerminal;
    // Colour only for a person at a terminal: not into a file or a pipe.
    tracing_subscriber::fmt()
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default)),
        )
        .init();
}

/// The longest wait any flag may ask for: a day. Longer is a typo (and past
/// what a `Duration` of f64 seconds holds, a panic).
pub const MAX_SECONDS: f64 = 86_400.0;

/// A number of seconds given for `flag`: finite, within 0..=[`MAX_SECONDS`].
pub fn seconds(flag: &str, v: f64) -> Result<Duration, String> {
    if v.is_finite() && (0.0..=MAX_SECONDS).contains(&v) {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(format!(
            "{flag} must be a number of seconds within 0..={MAX_SECONDS}, not {v}"
        ))
    }
}

/// A pace given for `flag`, in steps per second: a step at most every
/// [`MAX_SECONDS`], at least every microsecond.
pub fn rate(flag: &str, v: f64) -> Result<f64, String> {
    if v.is_finite() && (1.0 / MAX_SECONDS..=1e6).contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "{flag} must be a number of steps per second within {:e}..=1e6, not {v}",
            1.0 / MAX_SECONDS
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_are_checked() {
        assert_eq!(seconds("--t", 1.5), Ok(Duration::from_millis(1500)));
        assert!(seconds("--t", -1.0).is_err());
        assert!(seconds("--t", f64::NAN).unwrap_err().contains("--t"));
        assert!(seconds("--t", 1e300).unwrap_err().contains("--t"));
        assert_eq!(seconds("--t", MAX_SECONDS), Ok(Duration::from_secs(86_400)));
        assert_eq!(rate("--r", 50.0), Ok(50.0));
        for bad in [1e-300, 0.0, -1.0, f64::INFINITY, 1e7] {
            assert!(rate("--r", bad).unwrap_err().contains("--r"), "{bad}");
        }
    }
}

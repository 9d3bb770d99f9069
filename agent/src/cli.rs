//! Small pieces every binary of the project shares: stderr logging and checked
//! durations from the command line.

use std::time::Duration;

/// Logs to stderr through `tracing`, filtered by `RUST_LOG` (default: warnings).
pub fn init_stderr_logging() {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .init();
}

/// A non-negative, finite number of seconds given for `flag`.
pub fn seconds(flag: &str, v: f64) -> Result<Duration, String> {
    if v.is_finite() && v >= 0.0 {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(format!(
            "{flag} must be a non-negative number of seconds, not {v}"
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
    }
}

//! Why a figure or a report could not be made ([`PlotError`]): below the
//! reader of run directories and the figures, which both return it.

use std::path::Path;
use thiserror::Error;

/// A figure could not be made.
#[derive(Debug, Error)]
pub enum PlotError {
    /// A run directory or data file is missing or malformed.
    #[error("{path}: {why}")]
    Input {
        /// The file.
        path: String,
        /// What is wrong.
        why: String,
    },
    /// The drawing backend failed (e.g. the output directory is not writable).
    #[error("drawing {path}: {why}")]
    Draw {
        /// The output file.
        path: String,
        /// The backend's message.
        why: String,
    },
    /// The bundled font did not load.
    #[error("the bundled font does not load")]
    Font,
}

impl From<rundir::files::RunDirError> for PlotError {
    fn from(e: rundir::files::RunDirError) -> PlotError {
        PlotError::input(&e.path, e.why)
    }
}

impl PlotError {
    /// A missing or malformed input file, and what is wrong with it.
    pub fn input(path: &Path, why: impl Into<String>) -> PlotError {
        PlotError::Input {
            path: path.display().to_string(),
            why: why.into(),
        }
    }
}

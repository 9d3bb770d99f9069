//! `coordinator plot` and `coordinator metrics` as library functions. The binary
//! only parses flags and maps outcomes to exit codes.

use crate::error::PlotError;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a viewer command failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ViewError {
    /// Occurs when an output directory cannot be created.
    #[error("run directory {dir}: {err}")]
    Output {
        /// The directory.
        dir: String,
        /// The error.
        err: std::io::Error,
    },
    /// Occurs when a figure or report cannot be made (or a run directory read).
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// Occurs for a combination of arguments that does not make sense.
    #[error("{0}")]
    Usage(String),
}

/// The studies `coordinator plot` draws beside run directories (each needs
/// `--out`).
#[derive(Debug, Clone, Copy, Default)]
pub struct Studies<'a> {
    /// A `topology sweep -o` file: figure 5.
    pub sweep: Option<&'a Path>,
    /// A directory of `coordinator detect --json` studies: the noise figure.
    pub noise: Option<&'a Path>,
    /// A `topology selection -o` file: the selection figure.
    pub selection: Option<&'a Path>,
}

/// `coordinator plot`: each run directory's figures and report, then the
/// side-by-side figure (and the studies' figures) when `out` is given.
/// Returns the files written.
pub fn plot(
    runs: &[PathBuf],
    out: Option<&Path>,
    labels: &[String],
    component: usize,
    title: Option<&str>,
    studies: Studies<'_>,
) -> Result<Vec<PathBuf>, ViewError> {
    let Studies {
        sweep,
        noise,
        selection,
    } = studies;
    if runs.is_empty() && sweep.is_none() && noise.is_none() && selection.is_none() {
        return Err(ViewError::Usage(
            "plot needs run directories, --sweep FILE, --noise DIR or --selection FILE".into(),
        ));
    }
    if noise.is_some() && out.is_none() {
        return Err(ViewError::Usage("--noise needs --out STEM".into()));
    }
    if selection.is_some() && out.is_none() {
        return Err(ViewError::Usage("--selection needs --out STEM".into()));
    }
    if !labels.is_empty() && labels.len() != runs.len() {
        return Err(ViewError::Usage(format!(
            "{} --label given for {} run directories",
            labels.len(),
            runs.len()
        )));
    }
    if component == 0 {
        return Err(ViewError::Usage("--component counts from 1".into()));
    }
    if sweep.is_some() && out.is_none() {
        return Err(ViewError::Usage("--sweep needs --out STEM".into()));
    }
    // Each directory is read once, for its figures, its report and the comparison.
    let data: Vec<crate::rundata::RunData> = runs
        .iter()
        .map(|d| crate::rundata::RunData::load(d))
        .collect::<Result<_, _>>()?;
    let mut files = Vec::new();
    for run in &data {
        files.extend(crate::plot::plot_run(run)?);
        files.push(crate::report::write(run)?);
    }
    if let Some(stem) = out {
        if let Some(parent) = stem.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|err| ViewError::Output {
                dir: parent.display().to_string(),
                err,
            })?;
        }
        if let Some(sweep) = sweep {
            files.extend(crate::plot::plot_eigenratio(sweep, stem)?);
        }
        if let Some(dir) = noise {
            files.extend(crate::plot::plot_noise(dir, stem, NOISE_ROC_WITHIN)?);
        }
        if let Some(file) = selection {
            files.extend(crate::plot::plot_selection(file, stem)?);
        }
        if !runs.is_empty() {
            let named: Vec<(&crate::rundata::RunData, String)> = data
                .iter()
                .zip(runs)
                .enumerate()
                .map(|(i, (run, d))| {
                    let label = labels.get(i).cloned().unwrap_or_else(|| {
                        d.file_name()
                            .map_or_else(|| d.display().to_string(), |f| f.to_string_lossy().into())
                    });
                    (run, label)
                })
                .collect();
            let title = title.map_or_else(
                || format!("state x{component}, each panel's deviation as its axis says"),
                str::to_string,
            );
            files.extend(crate::plot::plot_compare(
                &named,
                component - 1,
                &title,
                stem,
            )?);
        }
    }
    Ok(files)
}

/// The ROC panel's horizon: an attack counts as found when its first alarm
/// comes within this many steps (what `coordinator detect --within` defaults to).
pub const NOISE_ROC_WITHIN: u64 = 10;

/// A run directory's figures (see [`crate::report::metrics`]); with a
/// `threshold` ε, also the steps until D stays below ε and below ε·D at the
/// countermeasure ([`crate::report::threshold_metrics`]).
pub fn metrics(
    dir: &Path,
    threshold: Option<f64>,
) -> Result<Vec<(String, serde_json::Value)>, ViewError> {
    if let Some(eps) = threshold
        && !(eps.is_finite() && eps > 0.0)
    {
        return Err(ViewError::Usage(format!(
            "--threshold {eps}: ε is a positive finite number"
        )));
    }
    let run = crate::rundata::RunData::load(dir)?;
    let a = crate::report::analyse(&run)?;
    let mut m = crate::report::metrics(&run, &a);
    if let Some(eps) = threshold {
        m.extend(crate::report::threshold_metrics(&run, eps));
    }
    Ok(m)
}

/// One metric as a single shell word: numbers as JSON prints them, lists joined
/// by commas ("" when empty), null as "-".
pub fn metric_text(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Null => "-".into(),
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Array(a) => a.iter().map(metric_text).collect::<Vec<_>>().join(","),
        other => other.to_string(),
    }
}

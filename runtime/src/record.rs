//! The recorder: the [`Witness`] that writes a run directory through
//! [`rundir::files::RunWriter`] (the file formats are that crate's): the static
//! files when it is created, then each step's states and D(k), each event, each
//! attack order the agents received, and at the end `summary.json`. It does not
//! know the defender; [`crate::observers::Observers`] hands both every step.

use crate::observe::{Step, StepObserver, Witness};
use crate::plan::Plan;
use rundir::files::RunWriter;
use rundir::summary::{AppliedAttack, Event, Summary};
use std::path::Path;

/// Streams a run to its directory.
pub struct Recorder {
    files: RunWriter,
}

impl Recorder {
    /// Creates the directory (and parents) and writes the static files.
    pub fn create(dir: &Path, plan: &Plan, scenario_text: &str) -> std::io::Result<Recorder> {
        let files = RunWriter::create(dir, scenario_text, &plan.graph.to_json(), &plan.facts())?;
        Ok(Recorder { files })
    }
}

impl StepObserver for Recorder {
    fn step(&mut self, step: &Step<'_>, _noticed: &mut Vec<Event>) -> std::io::Result<()> {
        self.files.step(step.k, step.states, step.disagreement)
    }

    /// What the defender noticed, into `events.jsonl`.
    fn event(&mut self, event: &Event) -> std::io::Result<()> {
        self.files.event(event)
    }

    fn end(&mut self, summary: &Summary) -> std::io::Result<()> {
        self.files.summary(summary)
    }
}

impl Witness for Recorder {
    /// Into `attacks.jsonl`: the ground truth, which the defender is not handed.
    fn attack(&mut self, order: &AppliedAttack) -> std::io::Result<()> {
        self.files.attack(order)
    }
}

//! The in-process reference simulator: the same plan, the same step function
//! ([`agent::dynamics::step`]), one process. The multi-process run must equal it bit
//! for bit.

use crate::plan::Plan;
use crate::record::Recorder;
use agent::dynamics::{self, State};

/// Runs the plan in-process, handing every step's states to `record`.
pub fn simulate(
    plan: &Plan,
    record: &mut dyn FnMut(u64, &[State]) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let n = plan.n();
    let mut x: Vec<State> = plan.x0.clone();
    let mut next = x.clone();
    record(0, &x)?;
    for k in 1..=plan.steps {
        for i in 0..n {
            let nb = plan
                .graph
                .neighbors(i)
                .iter()
                .map(|&j| (&x[j], &plan.offsets[j]));
            next[i] = dynamics::step(&plan.law, &x[i], &plan.offsets[i], nb);
        }
        std::mem::swap(&mut x, &mut next);
        record(k, &x)?;
    }
    Ok(())
}

/// Runs the plan in-process into a recorder.
pub fn simulate_into(plan: &Plan, rec: &mut Recorder) -> std::io::Result<()> {
    simulate(plan, &mut |k, xs| rec.record(k, xs))
}

//! What a bridge costs: the frames and bytes it exchanged and the CPU it
//! took (every thread of its process, zenoh's included) over the run's steps,
//! from its first step to the end — not the join, whose plan frame would
//! swamp a per-step figure. `bridge --stats FILE` writes it; `coordinator
//! bench --hosts` reads its own bridge's ([`rundir::hosts::BridgeStats`]).

use crate::link::{Counts, Link};
use rundir::hosts::BridgeStats;
use std::time::Instant;

/// The counters at the run's first step.
pub struct Meter {
    host: String,
    start: Option<(Instant, Counts, f64)>,
    steps: u64,
    asked: Option<Instant>,
    answers: (u64, f64),
}

impl Meter {
    /// A meter for host `host`, not started.
    pub fn new(host: &str) -> Meter {
        Meter {
            host: host.to_string(),
            start: None,
            steps: 0,
            asked: None,
            answers: (0, 0.0),
        }
    }

    /// A step went by: the first starts the meter.
    pub fn step(&mut self, link: &impl Link) {
        if self.start.is_none() {
            self.start = Some((Instant::now(), link.counts(), cpu()));
        } else {
            self.steps += 1;
        }
    }

    /// The other side was asked for a step's answer (the hub sent its tick;
    /// a host received it).
    pub fn asked(&mut self) {
        self.asked = Some(Instant::now());
    }

    /// The answer came (the hub has every host's states; a host sent its own).
    pub fn answered(&mut self) {
        if let Some(t) = self.asked.take()
            && self.start.is_some()
        {
            self.answers.0 += 1;
            self.answers.1 += t.elapsed().as_secs_f64() * 1e6;
        }
    }

    /// What the bridge did since the first step.
    pub fn read(&self, link: &impl Link) -> BridgeStats {
        let now = link.counts();
        let (seconds, from, cpu0) = match &self.start {
            Some((t, c, cpu0)) => (t.elapsed().as_secs_f64(), *c, *cpu0),
            None => (0.0, now, cpu()),
        };
        BridgeStats {
            host: self.host.clone(),
            steps: self.steps,
            seconds,
            cpu_s: (cpu() - cpu0).max(0.0),
            frames_sent: now.frames_sent.saturating_sub(from.frames_sent),
            bytes_sent: now.bytes_sent.saturating_sub(from.bytes_sent),
            frames_received: now.frames_received.saturating_sub(from.frames_received),
            bytes_received: now.bytes_received.saturating_sub(from.bytes_received),
            answer_mean_us: if self.answers.0 == 0 {
                0.0
            } else {
                self.answers.1 / self.answers.0 as f64
            },
        }
    }
}

fn cpu() -> f64 {
    runtime::children::process_cpu_seconds(std::process::id()).unwrap_or(0.0)
}

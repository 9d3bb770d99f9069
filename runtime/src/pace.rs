//! Pacing: how the processes of a swarm wait and where they run — the spin
//! budget of every wait ([`default_spin_us`]), the naps after it
//! ([`next_nap`], the first of a paced wait from a [`StepClock`]), and the CPUs
//! agents pin themselves to ([`placement`]). One rule for the coordinator, a
//! host's bridge and the hub.

use agent::protocol;
use std::time::Duration;

/// What one agent-step of a paced swarm costs at most, all processes counted, for
/// [`placement`]'s purposes: a margin over what `scripts/bench-idle.sh` measured
/// at `--rate 50` on a 2-core virtual machine (nearly all of it waking a process
/// that slept).
pub const PACKED_AGENT_STEP: Duration = Duration::from_micros(50);

/// Where the agents of a swarm of `n` run ([`protocol::pin_cpu`]): unpinned when
/// `pin` is off; all on one CPU with the coordinator when the clock is paced and
/// the steps, at [`PACKED_AGENT_STEP`] per agent, fill at most half the period
/// (the swarm then idles in bursts, and a burst is cheapest on one warm CPU); by
/// wake group otherwise.
pub fn placement(pin: bool, rate_hz: Option<f64>, n: usize) -> u64 {
    let packed = rate_hz.is_some_and(|r| PACKED_AGENT_STEP.as_secs_f64() * n as f64 <= 0.5 / r);
    match (pin, packed) {
        (false, _) => protocol::PIN_NONE,
        (true, true) => protocol::PIN_PACKED,
        (true, false) => protocol::PIN_BY_GROUP,
    }
}

/// Spin budget per agent (µs) of the default: about one running step's CPU per
/// agent, so a wait of one step's length catches the next state without the
/// wake-up a block costs (chosen with `coordinator bench` against fixed
/// budgets; docs/speed.md).
pub const SPIN_US_PER_AGENT: u64 = 5;
/// Bounds of the default spin budget (µs).
pub const SPIN_US_RANGE: (u64, u64) = (200, 1_000);
/// What a step across hosts adds to every wait (µs): a network round trip and
/// the far host's turn (`scripts/bench-hosts.sh` measures the hub waiting
/// 300–400 µs for host b at N = 20 to 100, against a 30–180 µs step on one host).
pub const SPIN_US_ACROSS_HOSTS: u64 = 400;

/// The default spin budget of a swarm of `n` agents (µs): about one step's time,
/// within [`SPIN_US_RANGE`]; across hosts (`across`) the step is longer by
/// [`SPIN_US_ACROSS_HOSTS`], and a budget of one host's step would block, and
/// pay a wake-up, at nearly every step. Spinning yields the core at every turn,
/// and a swarm that waits longer blocks.
pub fn default_spin_us(n: usize, across: bool) -> u64 {
    let hosts = if across { SPIN_US_ACROSS_HOSTS } else { 0 };
    (SPIN_US_PER_AGENT * n as u64 + hosts).clamp(SPIN_US_RANGE.0, SPIN_US_RANGE.1)
}
const MIN_NAP: Duration = Duration::from_micros(20);
const MAX_NAP: Duration = Duration::from_millis(5);
const NAP_DIVISOR: u32 = 8;
/// Steps the [`StepClock`] remembers.
const STEP_WINDOW: usize = 8;

/// The durations of the last [`STEP_WINDOW`] steps (tick to the last state), from
/// which a paced swarm's wait takes its first nap (the coordinator's for states,
/// a bridge's for the next tick).
#[derive(Debug, Default)]
pub struct StepClock {
    recent: [Duration; STEP_WINDOW],
    next: usize,
    filled: usize,
}

impl StepClock {
    /// One more wait, of `d`.
    pub fn push(&mut self, d: Duration) {
        self.recent[self.next] = d;
        self.next = (self.next + 1) % STEP_WINDOW;
        self.filled = (self.filled + 1).min(STEP_WINDOW);
    }

    /// 7/8 of the shortest recent step (zero before the first): a step as fast as
    /// the fastest of late is seen one nap after it ends, and a faster one, late by
    /// at most that nap.
    pub fn first_nap(&self) -> Duration {
        self.recent[..self.filled]
            .iter()
            .min()
            .map_or(Duration::ZERO, |d| (*d * 7 / 8).min(MAX_NAP))
    }
}

/// How long a wait that has lasted `waited` sleeps next: up to `first`, then 1/8
/// of the time waited, within [`MIN_NAP`]..[`MAX_NAP`].
pub fn next_nap(waited: Duration, first: Duration) -> Duration {
    if waited < first {
        first - waited
    } else {
        (waited / NAP_DIVISOR).clamp(MIN_NAP, MAX_NAP)
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_paced_swarm_is_packed_onto_one_cpu_while_its_steps_fit() {
        use protocol::{PIN_BY_GROUP, PIN_NONE, PIN_PACKED};
        assert_eq!(placement(true, None, 20), PIN_BY_GROUP);
        assert_eq!(placement(true, Some(50.0), 20), PIN_PACKED);
        // 200 agents at 50 µs fill 10 ms, half of 50 Hz's period; 201 do not.
        assert_eq!(placement(true, Some(50.0), 200), PIN_PACKED);
        assert_eq!(placement(true, Some(50.0), 201), PIN_BY_GROUP);
        assert_eq!(placement(true, Some(1000.0), 20), PIN_BY_GROUP);
        assert_eq!(placement(false, Some(50.0), 20), PIN_NONE);
        assert_eq!(placement(false, None, 20), PIN_NONE);
    }

    #[test]
    fn a_wait_first_sleeps_most_of_the_fastest_recent_step_then_backs_off() {
        let mut clock = StepClock::default();
        assert_eq!(clock.first_nap(), Duration::ZERO, "nothing known yet");
        for us in [900, 800, 1000] {
            clock.push(Duration::from_micros(us));
        }
        assert_eq!(clock.first_nap(), Duration::from_micros(700));
        // The window forgets: eight slow steps later the fast one is gone.
        for _ in 0..STEP_WINDOW {
            clock.push(Duration::from_millis(2));
        }
        assert_eq!(clock.first_nap(), Duration::from_micros(1750));
        // A stalled swarm never makes the first nap longer than the longest nap.
        for _ in 0..STEP_WINDOW {
            clock.push(Duration::from_secs(1));
        }
        assert_eq!(clock.first_nap(), MAX_NAP);

        let first = Duration::from_micros(700);
        assert_eq!(next_nap(Duration::ZERO, first), first);
        assert_eq!(
            next_nap(Duration::from_micros(300), first),
            Duration::from_micros(400)
        );
        assert_eq!(
            next_nap(Duration::from_micros(800), first),
            Duration::from_micros(100)
        );
        assert_eq!(next_nap(Duration::from_micros(10), Duration::ZERO), MIN_NAP);
        assert_eq!(next_nap(Duration::from_secs(10), first), MAX_NAP);
    }

    #[test]
    fn the_default_spin_is_about_one_step_and_bounded() {
        assert_eq!(default_spin_us(2, false), SPIN_US_RANGE.0);
        assert_eq!(default_spin_us(100, false), 500);
        assert_eq!(default_spin_us(200, false), SPIN_US_RANGE.1);
        assert_eq!(
            default_spin_us(protocol::MAX_AGENTS, false),
            SPIN_US_RANGE.1
        );
        // Across hosts a step is longer by a round trip and the far host's turn.
        assert_eq!(default_spin_us(20, true), 500);
        assert_eq!(default_spin_us(100, true), 900);
        assert_eq!(default_spin_us(200, true), SPIN_US_RANGE.1);
        for across in [false, true] {
            assert!(
                (1..=protocol::MAX_AGENTS)
                    .all(|n| default_spin_us(n, across) <= default_spin_us(n + 1, across))
            );
        }
        assert!(
            (1..=protocol::MAX_AGENTS)
                .all(|n| default_spin_us(n, false) <= default_spin_us(n, true))
        );
    }
}

//! The wake channel: how a process that wrote a new tick wakes the processes that
//! block waiting for it. One Unix datagram socket per listener, bound by the
//! listener in its swarm's root ([`protocol::wake_socket`]); a notifier holds one
//! connected, non-blocking socket per target and sends each a byte.
//!
//! Why not an iceoryx2 event: its socket listener costs seven system calls per
//! wake-up (set the timeout, receive, then switch the socket to non-blocking and
//! back around a draining receive); here a wake-up is one `recv` and a
//! notification one `send`. That is what a blocked swarm pays per agent-step
//! (docs/speed.md has the two measured against each other).
//!
//! Only sleepers are sent anything. Before it blocks for the tick of step k an
//! agent writes k into its state board's [`ARMED_KEY`] entry, fences ([`arm`]),
//! and reads the tick once more; a notifier writes the tick (the coordinator) or
//! reads it (a relaying leader), fences, and sends only to the targets armed for
//! k ([`WakeNotifier::notify`]). With a
//! sequentially consistent fence on each side, one of them sees the other's
//! write: the agent sees the tick and does not block, or the notifier sees the
//! agent armed and sends — a wake-up is never lost, and a spinning swarm makes no
//! system call to step (an iceoryx2 event gets the same from shared state it
//! keeps per listener).
//!
//! A datagram carries nothing: it only says "look at the tick". A waiter always
//! re-reads the tick after waking, so a datagram left over (sent to an agent that
//! saw the tick in its last look) costs one early return, never a wrong step; the
//! socket queue is short (`net.unix.max_dgram_qlen`), and a full queue makes
//! `send` fail with "would block", which the notifier ignores: that target has
//! wake-ups pending already.
//!
//! [`protocol::wake_socket`]: crate::protocol::wake_socket
//! [`ARMED_KEY`]: crate::protocol::ARMED_KEY

use std::io::{self, ErrorKind};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::sync::atomic::{Ordering, fence};
use std::time::Duration;

/// The sleeper's half of the handshake: `announce` publishes "armed for step k",
/// then a fence orders it before the sleeper's next look at the tick.
pub fn arm(announce: impl FnOnce()) {
    announce();
    fence(Ordering::SeqCst);
}

/// How a wait ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Woken {
    /// A notification arrived (possibly one left over).
    Notified,
    /// The timeout passed.
    TimedOut,
    /// A signal interrupted the wait.
    Interrupted,
}

/// The receiving end, owned by the one process that waits on it. Its socket file
/// is removed when it is dropped.
#[derive(Debug)]
pub struct WakeListener {
    sock: UnixDatagram,
    path: PathBuf,
}

impl WakeListener {
    /// Binds the socket at `path`, replacing a file a dead process left there (the
    /// caller owns the name: it holds the id's state writer), with every wait
    /// bounded by `timeout`.
    pub fn bind(path: impl Into<PathBuf>, timeout: Duration) -> io::Result<Self> {
        let path = path.into();
        match std::fs::remove_file(&path) {
            Ok(()) => {}
            Err(e) if e.kind() == ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
        let sock = UnixDatagram::bind(&path)?;
        // Set once: a receive with SO_RCVTIMEO is also never restarted after a
        // signal handler ran, so SIGINT/SIGTERM end the wait at once.
        sock.set_read_timeout(Some(timeout))?;
        Ok(Self { sock, path })
    }

    /// Blocks until a notification, the timeout, or a signal: one system call.
    pub fn wait(&self) -> io::Result<Woken> {
        let mut buf = [0u8; 8];
        match self.sock.recv(&mut buf) {
            Ok(_) => Ok(Woken::Notified),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                Ok(Woken::TimedOut)
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => Ok(Woken::Interrupted),
            Err(e) => Err(e),
        }
    }
}

impl Drop for WakeListener {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// The sending end: one socket per target, connected on first use (a target binds
/// its socket when it joins, which may be after the notifier exists).
#[derive(Debug)]
pub struct WakeNotifier {
    targets: Vec<(PathBuf, Option<UnixDatagram>)>,
}

impl WakeNotifier {
    /// A notifier for the listeners at `paths`.
    pub fn new(paths: impl IntoIterator<Item = PathBuf>) -> Self {
        Self {
            targets: paths.into_iter().map(|p| (p, None)).collect(),
        }
    }

    /// The waker's half of the handshake, called once the tick is written (or,
    /// relaying, read): a fence, then a wake-up for the targets (by index, in the
    /// order given to [`WakeNotifier::new`]) that `asleep` finds armed for it.
    /// Returns how many could be reached (a target that has not bound its socket
    /// yet, or has gone, is skipped and retried next time).
    pub fn notify(&mut self, mut asleep: impl FnMut(usize) -> bool) -> usize {
        fence(Ordering::SeqCst);
        let mut reached = 0;
        for (t, (path, conn)) in self.targets.iter_mut().enumerate() {
            if !asleep(t) {
                continue;
            }
            if conn.is_none() {
                *conn = connect(path).ok();
            }
            let Some(sock) = conn else { continue };
            match sock.send(&[1]) {
                Ok(_) => reached += 1,
                // A full queue: the target has wake-ups pending already.
                Err(e) if e.kind() == ErrorKind::WouldBlock => reached += 1,
                // Gone (or replaced): reconnect next time.
                Err(_) => *conn = None,
            }
        }
        reached
    }
}

fn connect(path: &Path) -> io::Result<UnixDatagram> {
    let sock = UnixDatagram::unbound()?;
    sock.connect(path)?;
    sock.set_nonblocking(true)?;
    Ok(sock)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("gs-wake-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("temp dir");
        d
    }

    #[test]
    fn a_notification_wakes_and_a_silent_wait_times_out() {
        let d = dir("basic");
        let l = WakeListener::bind(d.join("0"), Duration::from_millis(30)).expect("bind");
        let mut n = WakeNotifier::new([d.join("0")]);
        assert_eq!(n.notify(|_| false), 0, "nobody asleep, nothing sent");
        assert_eq!(l.wait().expect("wait"), Woken::TimedOut);
        assert_eq!(n.notify(|t| t == 0), 1);
        assert_eq!(l.wait().expect("wait"), Woken::Notified);
        assert_eq!(l.wait().expect("wait"), Woken::TimedOut);
        drop(l);
        assert!(
            !d.join("0").exists(),
            "the socket file goes with its listener"
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn every_armed_sleeper_is_woken_through_arm_and_notify() {
        use std::sync::Arc;
        use std::sync::atomic::AtomicU64;
        // The handshake end to end, through `arm` and `notify`: a ticker advances
        // the tick and wakes the sleeper if armed for it; the sleeper spins a
        // little, arms, looks once more, and sleeps, thousands of times with the
        // moments shifted. A sleeper not armed, not re-checking, or not woken shows
        // as a wait that times out. (The nanosecond window the fences close is too
        // narrow to hit from here: that part rests on the argument in the module
        // docs.)
        const ROUNDS: u64 = 3_000;
        let d = dir("race");
        let l = WakeListener::bind(d.join("0"), Duration::from_secs(2)).expect("bind");
        let tick = Arc::new(AtomicU64::new(0));
        let armed = Arc::new(AtomicU64::new(u64::MAX));
        let seen = Arc::new(AtomicU64::new(0));
        let ticker = {
            let (tick, armed, seen) = (tick.clone(), armed.clone(), seen.clone());
            let path = d.join("0");
            std::thread::spawn(move || {
                let mut n = WakeNotifier::new([path]);
                for k in 1..=ROUNDS {
                    // Vary the moment of the write across the sleeper's arming.
                    let until = std::time::Instant::now() + Duration::from_micros(k % 40);
                    while std::time::Instant::now() < until {}
                    tick.store(k, Ordering::Relaxed);
                    n.notify(|_| armed.load(Ordering::Relaxed) == k);
                    while seen.load(Ordering::Relaxed) < k {
                        std::thread::yield_now();
                    }
                }
            })
        };
        for k in 1..=ROUNDS {
            let spin_until = std::time::Instant::now() + Duration::from_micros(k % 23);
            let mut armed_for = u64::MAX;
            while tick.load(Ordering::Relaxed) < k {
                if std::time::Instant::now() < spin_until {
                    continue;
                }
                if armed_for != k {
                    arm(|| armed.store(k, Ordering::Relaxed));
                    armed_for = k;
                    continue;
                }
                // A lost wake-up fails at once (the ticker is left behind).
                assert_ne!(l.wait().expect("wait"), Woken::TimedOut, "wake-up {k} lost");
            }
            seen.store(k, Ordering::Relaxed);
        }
        ticker.join().expect("ticker");
        drop(l);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_missing_target_is_retried_and_a_full_queue_is_not_an_error() {
        let d = dir("late");
        let mut n = WakeNotifier::new([d.join("1")]);
        assert_eq!(n.notify(|_| true), 0, "nobody listens yet");
        // A stale file of a dead listener is replaced.
        std::fs::write(d.join("1"), b"stale").expect("stale file");
        let l = WakeListener::bind(d.join("1"), Duration::from_millis(30)).expect("bind");
        for _ in 0..1000 {
            assert_eq!(n.notify(|_| true), 1);
        }
        assert_eq!(l.wait().expect("wait"), Woken::Notified);
        drop(l);
        assert_eq!(n.notify(|_| true), 0, "the listener is gone");
        let _ = std::fs::remove_dir_all(&d);
    }
}

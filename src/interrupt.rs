//! Cooperative interruption of long core calls (Ctrl-C in Python), with no Python in it.
//!
//! A caller that can be interrupted runs its work inside [`watched`], giving a `poll`
//! function that says whether to stop (the binding's asks Python for pending signals).
//! Long loops of the core call [`checkpoint`]: on the watched thread it calls `poll` at
//! most every [`POLL_PERIOD`]; when `poll` says stop, the checkpoint unwinds with an
//! [`Interrupted`] payload (`resume_unwind`, so no panic hook runs and nothing is printed),
//! which the caller catches. Off the watched thread (no [`watched`] around the call) a
//! checkpoint only reads a thread-local and returns.
//!
//! Parallel sections hand the watch on: [`parallel`] runs its work on the rayon pool while
//! the watched thread keeps polling, and [`Token::enter`] installs the stop flag (without
//! `poll`) in each job, so checkpoints on worker threads stop too. Unwinding leaves the
//! state the loop was changing half-updated: callers document what must be reset.

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How often a watched thread polls (the Ctrl-C latency of a checkpointed loop).
pub const POLL_PERIOD: Duration = Duration::from_millis(50);

/// The unwinding payload of an interrupted call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Interrupted;

struct Watch {
    stop: Arc<AtomicBool>,
    /// Only on the thread that called [`watched`].
    poll: Option<fn() -> bool>,
    next: Instant,
}

thread_local! {
    static WATCH: RefCell<Option<Watch>> = const { RefCell::new(None) };
}

/// Puts back the previous watch of this thread, also when the work unwinds.
struct Restore(Option<Watch>);
impl Drop for Restore {
    fn drop(&mut self) {
        let prev = self.0.take();
        WATCH.with_borrow_mut(|w| *w = prev);
    }
}

fn install(w: Watch) -> Restore {
    Restore(WATCH.with_borrow_mut(|cur| cur.replace(w)))
}

/// Run `f` with this thread watched: its checkpoints call `poll` every [`POLL_PERIOD`] and
/// unwind with [`Interrupted`] once it returns true.
pub fn watched<T>(poll: fn() -> bool, f: impl FnOnce() -> T) -> T {
    let _restore =
        install(Watch { stop: Arc::new(AtomicBool::new(false)), poll: Some(poll), next: Instant::now() + POLL_PERIOD });
    f()
}

/// True when the current watch (if any) has been told to stop; polls when it is due.
fn should_stop() -> bool {
    let due = WATCH.with_borrow_mut(|w| {
        let w = w.as_mut()?;
        if w.stop.load(Ordering::Relaxed) {
            return Some(None);
        }
        let poll = w.poll?;
        let now = Instant::now();
        if now < w.next {
            return None;
        }
        w.next = now + POLL_PERIOD;
        Some(Some((poll, w.stop.clone())))
    });
    match due {
        None => false,
        Some(None) => true,
        // `poll` may run arbitrary code (a Python signal handler): no borrow is held.
        Some(Some((poll, stop))) => {
            let s = poll();
            if s {
                stop.store(true, Ordering::Relaxed);
            }
            s
        }
    }
}

/// Unwind with [`Interrupted`] if the watch of this thread says stop; else return.
pub fn checkpoint() {
    if should_stop() {
        std::panic::resume_unwind(Box::new(Interrupted));
    }
}

/// The stop flag of this thread's watch, to hand to parallel jobs.
#[derive(Clone, Default)]
pub struct Token(Option<Arc<AtomicBool>>);

/// This thread's token (empty when not watched).
pub fn token() -> Token {
    Token(WATCH.with_borrow(|w| w.as_ref().map(|w| w.stop.clone())))
}

impl Token {
    /// Run `f` with checkpoints that stop when the token's watch is stopped.
    pub fn enter<T>(&self, f: impl FnOnce() -> T) -> T {
        match &self.0 {
            None => f(),
            Some(stop) => {
                let _restore = install(Watch { stop: stop.clone(), poll: None, next: Instant::now() });
                f()
            }
        }
    }
}

/// Run `f` (a parallel section) so that the watched thread keeps polling meanwhile: `f`
/// runs as a job of the rayon pool while this thread waits, polling every
/// [`POLL_PERIOD`]; `f`'s jobs must [`Token::enter`] the token to see a stop. Off a
/// watched thread, `f` just runs.
pub fn parallel<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    let polls = WATCH.with_borrow(|w| w.as_ref().is_some_and(|w| w.poll.is_some()));
    if !polls {
        return f();
    }
    let tok = token();
    let done = AtomicBool::new(false);
    let waiter = std::thread::current();
    let mut out = None;
    rayon::in_place_scope(|s| {
        s.spawn(|_| {
            // Set `done` even when `f` unwinds, so the waiter stops waiting; the scope
            // then re-raises the job's panic here.
            struct Done<'a>(&'a AtomicBool, &'a std::thread::Thread);
            impl Drop for Done<'_> {
                fn drop(&mut self) {
                    self.0.store(true, Ordering::Release);
                    self.1.unpark();
                }
            }
            let _done = Done(&done, &waiter);
            out = Some(tok.enter(f));
        });
        while !done.load(Ordering::Acquire) {
            std::thread::park_timeout(POLL_PERIOD);
            if !done.load(Ordering::Acquire) && should_stop() {
                // The jobs see the flag at their next checkpoint; wait for them to end.
                while !done.load(Ordering::Acquire) {
                    std::thread::park_timeout(POLL_PERIOD);
                }
            }
        }
    });
    out.unwrap_or_else(|| std::panic::resume_unwind(Box::new(Interrupted)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    static POLLS: AtomicUsize = AtomicUsize::new(0);
    fn stop_at_third_poll() -> bool {
        POLLS.fetch_add(1, Ordering::Relaxed) >= 2
    }

    #[test]
    fn unwatched_checkpoints_never_stop() {
        for _ in 0..1000 {
            checkpoint();
        }
        assert!(token().0.is_none());
    }

    #[test]
    fn a_watched_loop_stops_once_poll_says_so() {
        let t0 = Instant::now();
        let r = std::panic::catch_unwind(|| {
            watched(stop_at_third_poll, || loop {
                checkpoint();
            })
        });
        let p = r.expect_err("the loop must be interrupted");
        assert_eq!(p.downcast_ref::<Interrupted>(), Some(&Interrupted));
        let dt = t0.elapsed();
        assert!(dt >= POLL_PERIOD * 3 && dt < POLL_PERIOD * 20, "stopped after {dt:?}");
        // The watch is gone after the call.
        assert!(token().0.is_none());
    }

    fn stop_now() -> bool {
        true
    }

    #[test]
    fn parallel_jobs_stop_with_the_watch() {
        use rayon::prelude::*;
        let r = std::panic::catch_unwind(|| {
            watched(stop_now, || {
                parallel(|| {
                    let tok = token();
                    (0..4).into_par_iter().for_each(|_| {
                        tok.enter(|| loop {
                            checkpoint();
                        })
                    });
                })
            })
        });
        let p = r.expect_err("the jobs must be interrupted");
        assert_eq!(p.downcast_ref::<Interrupted>(), Some(&Interrupted));
    }
}

//! Progress of a long experiment, reported to an observer the caller installs: no IO here, the `scangen` CLI
//! draws the bar.
//!
//! The experiments call [`begin`] when a phase of known size starts (the offsets of `errmap`, the currents of
//! `crlb`, the runs of a velocity sweep ...) and [`advance`] as its units finish. Without an observer both are
//! no-ops. The observer is installed for the current thread by [`observed`], so the experiments' `run(&cfg)`
//! signatures stay as they are and a run that is not observed costs nothing.

use std::cell::RefCell;

/// What an experiment reports while it runs.
pub trait Progress {
    /// A phase of `total` work units called `phase` starts (units done: 0).
    fn begin(&mut self, phase: &str, total: u64);
    /// `done` units of the current phase have finished (monotonic within a phase).
    fn advance(&mut self, done: u64);
}

thread_local! {
    static SINK: RefCell<Option<Box<dyn Progress>>> = const { RefCell::new(None) };
}

/// Run `f` with `observer` receiving this thread's progress reports; the previous observer (if any) is put back
/// afterwards, also when `f` panics.
pub fn observed<R>(observer: Box<dyn Progress>, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<Box<dyn Progress>>);
    impl Drop for Restore {
        fn drop(&mut self) {
            let prev = self.0.take();
            SINK.with(|s| *s.borrow_mut() = prev);
        }
    }
    let _restore = Restore(SINK.with(|s| s.replace(Some(observer))));
    f()
}

/// Report the start of a phase of `total` units.
pub fn begin(phase: &str, total: u64) {
    SINK.with(|s| {
        if let Some(p) = s.borrow_mut().as_mut() {
            p.begin(phase, total)
        }
    })
}

/// Report `done` units of the current phase finished.
pub fn advance(done: u64) {
    SINK.with(|s| {
        if let Some(p) = s.borrow_mut().as_mut() {
            p.advance(done)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    struct Log(Arc<Mutex<Vec<String>>>);
    impl Progress for Log {
        fn begin(&mut self, phase: &str, total: u64) {
            self.0.lock().unwrap().push(format!("{phase}/{total}"));
        }
        fn advance(&mut self, done: u64) {
            self.0.lock().unwrap().push(done.to_string());
        }
    }

    #[test]
    fn reports_reach_the_observer_only_inside_observed() {
        let log = Arc::new(Mutex::new(Vec::new()));
        begin("before", 9);
        let r = observed(Box::new(Log(log.clone())), || {
            begin("offsets", 2);
            advance(1);
            advance(2);
            7
        });
        advance(3);
        assert_eq!(r, 7);
        assert_eq!(*log.lock().unwrap(), ["offsets/2", "1", "2"]);
    }

    #[test]
    fn the_previous_observer_is_restored_after_a_panic() {
        let outer = Arc::new(Mutex::new(Vec::new()));
        let inner = Arc::new(Mutex::new(Vec::new()));
        observed(Box::new(Log(outer.clone())), || {
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                observed(Box::new(Log(inner.clone())), || {
                    advance(1);
                    panic!("inside");
                })
            }));
            assert!(r.is_err());
            advance(5);
        });
        assert_eq!(*inner.lock().unwrap(), ["1"]);
        assert_eq!(*outer.lock().unwrap(), ["5"]);
    }
}

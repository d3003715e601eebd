//! Ordered parallel map: scenes are worked on by several threads while one consumer takes
//! the results strictly in input order, with at most `ahead` results waiting. Unlike
//! chunked `par_iter` there is no barrier between chunks, so the workers stay busy while
//! the consumer writes; memory stays bounded by `ahead` results.

use std::collections::BTreeMap;
use std::sync::{Condvar, Mutex};

struct State<T> {
    next: usize,
    consumed: usize,
    ready: BTreeMap<usize, T>,
    stop: bool,
}

/// Sets `stop` when a worker unwinds, so that the consumer does not wait for it forever.
struct StopOnPanic<'a, T> {
    state: &'a Mutex<State<T>>,
    cond: &'a Condvar,
}

impl<T> Drop for StopOnPanic<'_, T> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            if let Ok(mut s) = self.state.lock() {
                s.stop = true;
            }
            self.cond.notify_all();
        }
    }
}

/// Runs `work(i)` for i in 0..n on `threads` threads and `consume`s the results in order of
/// i, on the calling thread. Stops at the first error of `consume` and returns it.
pub fn ordered_map<T, E>(
    n: usize,
    threads: usize,
    ahead: usize,
    work: impl Fn(usize) -> T + Sync,
    mut consume: impl FnMut(T) -> Result<(), E>,
) -> Result<(), E>
where
    T: Send,
{
    let ahead = ahead.max(1);
    let state = Mutex::new(State {
        next: 0,
        consumed: 0,
        ready: BTreeMap::new(),
        stop: false,
    });
    let cond = Condvar::new();
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                let _guard = StopOnPanic {
                    state: &state,
                    cond: &cond,
                };
                loop {
                    let i = {
                        let mut s = state.lock().expect("no poisoned lock");
                        while !s.stop && s.next < n && s.next >= s.consumed + ahead {
                            s = cond.wait(s).expect("no poisoned lock");
                        }
                        if s.stop || s.next >= n {
                            return;
                        }
                        s.next += 1;
                        s.next - 1
                    };
                    let t = work(i);
                    state.lock().expect("no poisoned lock").ready.insert(i, t);
                    cond.notify_all();
                }
            });
        }
        let result = (|| {
            for i in 0..n {
                let t = {
                    let mut s = state.lock().expect("no poisoned lock");
                    loop {
                        if let Some(t) = s.ready.remove(&i) {
                            s.consumed = i + 1;
                            break t;
                        }
                        if s.stop {
                            // A worker panicked; leaving the scope re-raises its panic.
                            return Ok(());
                        }
                        s = cond.wait(s).expect("no poisoned lock");
                    }
                };
                cond.notify_all();
                consume(t)?;
            }
            Ok(())
        })();
        if let Ok(mut s) = state.lock() {
            s.stop = true;
        }
        cond.notify_all();
        result
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_arrive_in_order_whatever_the_threads() {
        for threads in [1, 2, 5] {
            let mut got = Vec::new();
            ordered_map(
                100,
                threads,
                3,
                |i| {
                    // Uneven work so that later items often finish first.
                    std::thread::sleep(std::time::Duration::from_micros(((i * 7) % 5) as u64 * 50));
                    i * i
                },
                |v| {
                    got.push(v);
                    Ok::<(), ()>(())
                },
            )
            .unwrap();
            assert_eq!(got, (0..100).map(|i| i * i).collect::<Vec<_>>());
        }
    }

    #[test]
    fn a_consumer_error_stops_the_run() {
        let mut seen = 0;
        let r = ordered_map(
            1000,
            2,
            4,
            |i| i,
            |i| {
                seen += 1;
                if i == 10 {
                    Err(format!("stop at {i}"))
                } else {
                    Ok(())
                }
            },
        );
        assert_eq!(r.unwrap_err(), "stop at 10");
        assert_eq!(seen, 11);
    }

    #[test]
    fn nothing_to_do() {
        ordered_map(0, 2, 2, |i| i, |_| Err::<(), _>("never called")).unwrap();
    }
}

//! A counting gate for the requests that compute (the overlay's segmentation): at most `slots`
//! run at once, at most `queue` more wait their turn for a while, and the rest are told at once
//! that the server is busy (waiting requests hold connection slots that cheap requests, such as
//! thumbnails, need).
//!
//! Why: every connection has its own thread (`conn`), so 64 overlay requests would otherwise
//! segment at once on a machine with a few cores: no faster in total, and each holds its own
//! buffers (measured with `scripts/load_prompt_server.sh`: 718 MB peak at 50 clients without the
//! gate). The gate keeps the working set to `slots` requests' worth.

use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

pub struct Gate {
    slots: usize,
    queue: usize,
    /// (running, waiting).
    used: Mutex<(usize, usize)>,
    freed: Condvar,
}

/// A held slot; dropping it lets the next request in.
pub struct Pass<'a>(&'a Gate);

impl Drop for Pass<'_> {
    fn drop(&mut self) {
        if let Ok(mut used) = self.0.used.lock() {
            used.0 -= 1;
        }
        self.0.freed.notify_one();
    }
}

impl Gate {
    pub fn new(slots: usize, queue: usize) -> Self {
        Self {
            slots: slots.max(1),
            queue,
            used: Mutex::new((0, 0)),
            freed: Condvar::new(),
        }
    }

    /// How many may run at once.
    pub fn slots(&self) -> usize {
        self.slots
    }

    /// Waits up to `patience` for a slot; `None` when the queue is full or no slot came free
    /// (the caller answers 503).
    pub fn enter(&self, patience: Duration) -> Option<Pass<'_>> {
        let until = Instant::now() + patience;
        // A poisoned lock only means a holder panicked; the counts themselves are still right.
        let mut used = self.used.lock().unwrap_or_else(|e| e.into_inner());
        if used.0 >= self.slots {
            if used.1 >= self.queue {
                return None;
            }
            used.1 += 1;
            while used.0 >= self.slots {
                let left = until.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    used.1 -= 1;
                    return None;
                }
                used = self
                    .freed
                    .wait_timeout(used, left)
                    .unwrap_or_else(|e| e.into_inner())
                    .0;
            }
            used.1 -= 1;
        }
        used.0 += 1;
        Some(Pass(self))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_most_slots_enter_and_a_freed_slot_lets_the_next_in() {
        let gate = Gate::new(2, 1);
        let a = gate.enter(Duration::ZERO).unwrap();
        let _b = gate.enter(Duration::ZERO).unwrap();
        assert!(gate.enter(Duration::from_millis(20)).is_none());
        std::thread::scope(|s| {
            let waiter = s.spawn(|| gate.enter(Duration::from_secs(10)).is_some());
            std::thread::sleep(Duration::from_millis(50));
            // The one queue place is taken: the next is refused at once.
            let t = Instant::now();
            assert!(gate.enter(Duration::from_secs(10)).is_none());
            assert!(t.elapsed() < Duration::from_secs(1));
            drop(a);
            assert!(waiter.join().unwrap());
        });
    }
}

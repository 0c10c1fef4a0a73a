//! The one job slot: propagation or removal, one at a time per server, run off the request
//! threads. A request that finds the slot taken is told what is running (409 "busy"); the page
//! polls the slot's status for progress. Why one slot for both kinds: either job keeps both of
//! the machine's cores busy, and the removal propagates masks itself.

use std::sync::Mutex;
use std::time::Instant;

use serde::Serialize;

/// What a job is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JobKind {
    Propagate,
    Remove,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    Idle,
    Running,
    Done,
    Failed,
}

/// The slot's status as `/api/job` reports it.
#[derive(Clone, Debug, Serialize)]
pub struct JobStatus {
    /// Increases with every job started (0: none yet).
    pub id: u64,
    pub kind: Option<JobKind>,
    pub state: JobState,
    /// What the job is doing now, in words.
    pub phase: String,
    /// Steps done and known in all (0/0 when the phase has no count).
    pub done: u64,
    pub total: u64,
    pub elapsed_s: f64,
    pub error: Option<String>,
    /// The finished job's summary (kind-specific JSON).
    pub result: Option<serde_json::Value>,
}

struct Slot {
    status: JobStatus,
    started: Option<Instant>,
}

pub struct Jobs {
    slot: Mutex<Slot>,
}

/// Returned when the slot is taken.
#[derive(Debug)]
pub struct Busy {
    pub kind: JobKind,
    pub elapsed_s: f64,
}

impl Jobs {
    pub fn new() -> Self {
        Self {
            slot: Mutex::new(Slot {
                status: JobStatus {
                    id: 0,
                    kind: None,
                    state: JobState::Idle,
                    phase: String::new(),
                    done: 0,
                    total: 0,
                    elapsed_s: 0.0,
                    error: None,
                    result: None,
                },
                started: None,
            }),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Slot> {
        // A panic while holding this lock cannot leave the status half-written in a way that
        // matters (it is plain data), so a poisoned lock is taken over.
        self.slot.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Takes the slot for a new job of `kind`, or says what holds it.
    pub fn try_start(&self, kind: JobKind) -> Result<JobProgress<'_>, Busy> {
        let mut slot = self.lock();
        if slot.status.state == JobState::Running {
            return Err(Busy {
                kind: slot.status.kind.unwrap_or(kind),
                elapsed_s: slot.started.map_or(0.0, |t| t.elapsed().as_secs_f64()),
            });
        }
        let id = slot.status.id + 1;
        slot.started = Some(Instant::now());
        slot.status = JobStatus {
            id,
            kind: Some(kind),
            state: JobState::Running,
            phase: "queued".into(),
            done: 0,
            total: 0,
            elapsed_s: 0.0,
            error: None,
            result: None,
        };
        Ok(JobProgress {
            jobs: self,
            id,
            finished: false.into(),
        })
    }

    pub fn status(&self) -> JobStatus {
        let slot = self.lock();
        let mut s = slot.status.clone();
        if s.state == JobState::Running {
            s.elapsed_s = slot.started.map_or(0.0, |t| t.elapsed().as_secs_f64());
        }
        s
    }

    fn update(&self, id: u64, f: impl FnOnce(&mut JobStatus, Option<Instant>)) {
        let mut slot = self.lock();
        if slot.status.id == id && slot.status.state == JobState::Running {
            let started = slot.started;
            f(&mut slot.status, started);
        }
    }
}

/// A running job's handle: it reports progress and, at the end, the outcome. Dropped without
/// an outcome (an error path that forgot, a panic), the job is marked failed, so the slot is
/// never stuck "running".
pub struct JobProgress<'a> {
    jobs: &'a Jobs,
    id: u64,
    finished: std::sync::atomic::AtomicBool,
}

impl JobProgress<'_> {
    pub fn id(&self) -> u64 {
        self.id
    }

    /// Names what the job is doing now; resets the step count.
    pub fn phase(&self, phase: &str) {
        tracing::info!("job {}: {phase}", self.id);
        self.jobs.update(self.id, |s, _| {
            s.phase = phase.to_string();
            s.done = 0;
            s.total = 0;
        });
    }

    /// Steps of the current phase done, out of `total`.
    pub fn steps(&self, done: u64, total: u64) {
        self.jobs.update(self.id, |s, _| {
            s.done = done;
            s.total = total;
        });
    }

    pub fn succeed(&self, result: serde_json::Value) {
        self.end(JobState::Done, None, Some(result));
    }

    pub fn fail(&self, error: String) {
        tracing::warn!("job {} failed: {error}", self.id);
        self.end(JobState::Failed, Some(error), None);
    }

    fn end(&self, state: JobState, error: Option<String>, result: Option<serde_json::Value>) {
        self.finished
            .store(true, std::sync::atomic::Ordering::Relaxed);
        self.jobs.update(self.id, |s, started| {
            s.state = state;
            s.phase = match state {
                JobState::Done => "done".into(),
                _ => "failed".into(),
            };
            s.elapsed_s = started.map_or(0.0, |t| t.elapsed().as_secs_f64());
            s.error = error;
            s.result = result;
        });
    }
}

impl Drop for JobProgress<'_> {
    fn drop(&mut self) {
        if !self.finished.load(std::sync::atomic::Ordering::Relaxed) {
            self.fail("the job ended without a result (see the server's log)".into());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_job_at_a_time_and_a_dropped_job_fails() {
        let jobs = Jobs::new();
        assert_eq!(jobs.status().state, JobState::Idle);
        let first = jobs.try_start(JobKind::Remove).unwrap();
        first.phase("masks");
        first.steps(2, 5);
        let Err(busy) = jobs.try_start(JobKind::Propagate) else {
            panic!("a second job started while one runs");
        };
        assert_eq!(busy.kind, JobKind::Remove);
        let s = jobs.status();
        assert_eq!(
            (s.state, s.phase.as_str(), s.done, s.total),
            (JobState::Running, "masks", 2, 5)
        );
        drop(first);
        let s = jobs.status();
        assert_eq!(s.state, JobState::Failed);
        assert!(s.error.unwrap().contains("without a result"));
        let second = jobs.try_start(JobKind::Propagate).unwrap();
        assert_eq!(second.id(), 2);
        second.succeed(serde_json::json!({"views": 3}));
        drop(second);
        let s = jobs.status();
        assert_eq!(s.state, JobState::Done);
        assert_eq!(s.result.unwrap()["views"], 3);
    }
}

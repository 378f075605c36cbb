//! A persistent pool of threads that runs `f(0), ..., f(n - 1)` in parallel, the calling
//! thread included: what [`crate::VecEnv`] steps its envs on.
//!
//! Each participant claims the next index from a shared counter until none is left, so a
//! thread that is slow (or descheduled) takes fewer envs. The caller steps envs too, instead
//! of sleeping until pool threads are done, so a step wakes only the helpers and never waits
//! for the caller to be woken; nor does it wait for a helper that wakes only after the caller
//! has claimed every index. Helpers that find no work block at once (no spinning), which
//! leaves their core to other work, such as the critic's steps of an overlapped iteration.

use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

/// The pool: `threads - 1` helpers plus the caller of [`StepPool::run`].
pub(crate) struct StepPool {
    shared: Arc<Shared>,
    helpers: Vec<JoinHandle<()>>,
}

struct Shared {
    state: Mutex<State>,
    /// Helpers wait here for a new job.
    job_posted: Condvar,
    /// The caller waits here for the helpers to leave a job.
    job_left: Condvar,
}

#[derive(Default)]
struct State {
    /// Counts the jobs posted; a helper runs each generation once.
    generation: u64,
    /// The current job while it is open: a helper may enter it. The caller closes it once it
    /// finds no index left, then waits for the helpers inside to leave.
    job: Option<Job>,
    /// Helpers inside the current job.
    inside: usize,
    /// What a helper's `f` panicked with in the current job, if it did.
    panicked: Option<Box<dyn std::any::Any + Send>>,
    shutdown: bool,
}

/// The claiming loop of the job under way, on the caller's stack. The caller does not return
/// from [`StepPool::run`] before every helper has left the job, so the pointer stays valid
/// while a helper can use it.
#[derive(Clone, Copy)]
struct Job(*const (dyn Fn() + Sync));

// SAFETY: the closure behind the pointer is `Sync`, and it outlives every use (see `Job`).
unsafe impl Send for Job {}

impl StepPool {
    /// A pool of `threads` threads in all (at least 2), named `NAME-1`, `NAME-2`, ...
    pub(crate) fn new(threads: usize, name: &str) -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            state: Mutex::new(State::default()),
            job_posted: Condvar::new(),
            job_left: Condvar::new(),
        });
        let mut pool = Self {
            shared,
            helpers: Vec::new(),
        };
        for i in 1..threads.max(2) {
            let shared = pool.shared.clone();
            let helper = std::thread::Builder::new()
                .name(format!("{name}-{i}"))
                .spawn(move || {
                    yield_to_others();
                    help(&shared)
                })?;
            // On an error, dropping `pool` stops the helpers started so far.
            pool.helpers.push(helper);
        }
        Ok(pool)
    }

    /// Threads in all, the caller's included.
    pub(crate) fn threads(&self) -> usize {
        self.helpers.len() + 1
    }

    /// Runs `f(i)` once for each `i` in `0..n`, spread over the pool and the calling thread;
    /// returns when all have returned. A panic in `f` is raised here, after every thread has
    /// left the job.
    pub(crate) fn run(&self, n: usize, f: impl Fn(usize) + Sync) {
        let next = AtomicUsize::new(0);
        let claim = || {
            loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n {
                    break;
                }
                f(i);
            }
        };
        let claim: &(dyn Fn() + Sync) = &claim;
        // SAFETY: only the lifetime is erased; see `Job`.
        let job = Job(unsafe {
            std::mem::transmute::<*const (dyn Fn() + Sync + '_), *const (dyn Fn() + Sync)>(claim)
        });
        {
            let mut state = self.lock();
            state.generation += 1;
            state.job = Some(job);
            state.panicked = None;
        }
        self.shared.job_posted.notify_all();
        let mine = catch_unwind(AssertUnwindSafe(claim));
        // Close the job, and wait for the helpers inside it to leave before `claim` goes out
        // of scope.
        let mut state = self.lock();
        state.job = None;
        while state.inside > 0 {
            state = self
                .shared
                .job_left
                .wait(state)
                .unwrap_or_else(|e| e.into_inner());
        }
        let helper_panic = state.panicked.take();
        drop(state);
        if let Some(panic) = mine.err().or(helper_panic) {
            resume_unwind(panic);
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.shared.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// Lowers the calling thread's priority to the lowest nice level (19), on Linux; elsewhere, or
/// if refused, nothing happens.
///
/// For the helpers: on a core that has other work, such as the critic's steps of an overlapped
/// iteration, a helper runs only where that work leaves time (the caller, at the default level,
/// steps the envs that no helper claims), and takes the whole core where there is none. On the
/// 2-core reference machine this made VPG-50 on Hopper 10% faster than helpers at the default
/// level, which took time from the critic's steps and so lengthened the iteration. Only the
/// speed changes.
fn yield_to_others() {
    #[cfg(target_os = "linux")]
    // SAFETY: a plain system call on the calling thread's own id.
    unsafe {
        libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, 19);
    }
}

/// A helper's life: wait for each new job, claim indices, leave.
fn help(shared: &Shared) {
    let mut seen = 0;
    loop {
        let job = {
            let mut state = shared.state.lock().unwrap_or_else(|e| e.into_inner());
            while state.generation == seen && !state.shutdown {
                state = shared
                    .job_posted
                    .wait(state)
                    .unwrap_or_else(|e| e.into_inner());
            }
            if state.shutdown {
                return;
            }
            seen = state.generation;
            // A job closed already has no index left.
            let Some(job) = state.job else { continue };
            state.inside += 1;
            job
        };
        // SAFETY: the caller keeps the job alive until `inside` drops to 0 below.
        let result = catch_unwind(AssertUnwindSafe(|| unsafe { (*job.0)() }));
        let mut state = shared.state.lock().unwrap_or_else(|e| e.into_inner());
        if let Err(panic) = result {
            state.panicked.get_or_insert(panic);
        }
        state.inside -= 1;
        if state.inside == 0 {
            shared.job_left.notify_one();
        }
    }
}

impl Drop for StepPool {
    fn drop(&mut self) {
        self.lock().shutdown = true;
        self.shared.job_posted.notify_all();
        for helper in self.helpers.drain(..) {
            let _ = helper.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;

    #[test]
    fn every_index_runs_once_for_any_thread_count() {
        for threads in [2, 3, 5] {
            let pool = StepPool::new(threads, "test").unwrap();
            assert_eq!(pool.threads(), threads);
            for n in [0, 1, 2, 7, 64] {
                let counts: Vec<AtomicU64> = (0..n).map(|_| AtomicU64::new(0)).collect();
                pool.run(n, |i| {
                    counts[i].fetch_add(1, Ordering::Relaxed);
                });
                assert!(counts.iter().all(|c| c.load(Ordering::Relaxed) == 1));
            }
        }
    }

    #[test]
    fn a_panic_on_any_thread_reaches_the_caller_and_the_pool_goes_on() {
        let pool = StepPool::new(2, "test").unwrap();
        for _ in 0..20 {
            let hit = std::panic::catch_unwind(AssertUnwindSafe(|| {
                pool.run(8, |i| {
                    if i == 5 {
                        panic!("env 5");
                    }
                    std::thread::sleep(std::time::Duration::from_micros(50));
                })
            }));
            // The panic's own message, from whichever thread stepped env 5.
            let payload = hit.expect_err("a panic");
            assert_eq!(payload.downcast_ref::<&str>(), Some(&"env 5"));
        }
        let done = AtomicU64::new(0);
        pool.run(4, |_| {
            done.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(done.load(Ordering::Relaxed), 4);
    }
}

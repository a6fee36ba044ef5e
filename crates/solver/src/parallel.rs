//! Lock-step parallel loops: every thread of the rayon pool runs the same sequence of
//! phases, separated by a spinning barrier.
//!
//! A Gauss-Seidel sweep over colours (XPBD) is a long chain of short parallel phases:
//! one per colour, a dozen per sweep, hundreds per frame, each a fraction of a
//! millisecond. A rayon fork-join per phase puts the idle workers to sleep and wakes
//! them again (a futex call each way); profiled on a 2-core machine, that was a third of
//! the XPBD frame. [`lockstep`] instead starts one job on every worker thread
//! (`rayon::broadcast`) for the whole chain and separates the phases with a
//! [`SpinBarrier`], which costs a few hundred nanoseconds when the threads are running.
//!
//! Every worker of the pool takes part: `rayon::broadcast` runs the job once on each,
//! on distinct threads, so a barrier sized to the pool is always reached (a task-based
//! scope could queue two tasks on one thread and spin forever). A barrier that has
//! spun for a while yields the core, so an oversubscribed machine slows down instead of
//! stalling. The price: `rayon::broadcast` allocates its per-thread job list (one small
//! allocation a call), where a fork-join allocates nothing.
//!
//! [`with_pair`] is the fork-join form of the same idea for code that is mostly serial
//! with a few two-way splits per step (the projective-dynamics iteration: a parallel
//! local step, then triangular sweeps that split where the elimination tree forks):
//! the caller's closure runs on one thread while a second thread spins, ready to take
//! the other half of each [`Pair::join`].

#![allow(unsafe_code)]

use std::cell::UnsafeCell;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// A reusable barrier for a fixed number of threads that spins (then yields) instead of
/// sleeping: sense reversal through a generation counter.
#[derive(Debug)]
pub(crate) struct SpinBarrier {
    threads: usize,
    arrived: AtomicUsize,
    generation: AtomicUsize,
    /// Set when a participant panicked: the others would wait for it forever.
    poisoned: AtomicBool,
}

/// Spins before the barrier starts yielding the core (about 10-50 microseconds).
const SPINS_BEFORE_YIELD: u32 = 1 << 14;

impl SpinBarrier {
    /// A barrier for `threads` participants (at least one).
    pub(crate) fn new(threads: usize) -> Self {
        SpinBarrier {
            threads: threads.max(1),
            arrived: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
            poisoned: AtomicBool::new(false),
        }
    }

    /// Blocks until all participants have called `wait` for this generation. Writes made
    /// before `wait` by any participant are visible to every participant after it
    /// (release on arrival, acquire on departure).
    ///
    /// Panics if another participant panicked ([`SpinBarrier::poison`]), so that a
    /// lock-step job fails as a whole instead of waiting forever.
    pub(crate) fn wait(&self) {
        let generation = self.generation.load(Ordering::Acquire);
        if self.arrived.fetch_add(1, Ordering::AcqRel) + 1 == self.threads {
            self.arrived.store(0, Ordering::Relaxed);
            self.generation.fetch_add(1, Ordering::Release);
            return;
        }
        let mut spins = 0u32;
        while self.generation.load(Ordering::Acquire) == generation {
            if self.poisoned.load(Ordering::Relaxed) {
                panic!("another thread of the lock-step job panicked");
            }
            if spins < SPINS_BEFORE_YIELD {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
    }

    /// Marks the barrier as broken: every waiting and later `wait` panics.
    fn poison(&self) {
        self.poisoned.store(true, Ordering::Relaxed);
    }
}

/// Runs `job(thread, threads, barrier)` once on every thread of the current rayon pool
/// and returns when all have finished. A panic in any thread's job reaches the caller
/// (the barrier is poisoned so the other threads stop waiting). `thread` is in `0..threads`; the job separates
/// its phases with `barrier.wait()`, which every thread must call equally often.
pub(crate) fn lockstep(job: impl Fn(usize, usize, &SpinBarrier) + Sync) {
    let threads = rayon::current_num_threads();
    let barrier = SpinBarrier::new(threads);
    rayon::broadcast(|ctx| {
        debug_assert_eq!(ctx.num_threads(), threads);
        let run = catch_unwind(AssertUnwindSafe(|| job(ctx.index(), threads, &barrier)));
        if let Err(payload) = run {
            // The others would wait at the next barrier forever: make them panic too,
            // and let `broadcast` carry a panic to the caller.
            barrier.poison();
            resume_unwind(payload);
        }
    });
}

/// The part of `range` that thread `thread` of `threads` takes: contiguous, disjoint,
/// covering `range`, balanced to within one element.
pub(crate) fn share(
    range: std::ops::Range<usize>,
    thread: usize,
    threads: usize,
) -> std::ops::Range<usize> {
    let len = range.end - range.start;
    let lo = range.start + len * thread / threads;
    let hi = range.start + len * (thread + 1) / threads;
    lo..hi
}

/// A two-way fork-join: `(a(), b())`, possibly on two threads.
pub(crate) trait Join {
    /// Runs both closures and returns both results.
    fn join<A, B, RA, RB>(&self, a: A, b: B) -> (RA, RB)
    where
        A: FnOnce() -> RA + Send,
        B: FnOnce() -> RB + Send,
        RA: Send,
        RB: Send;
}

/// [`Join`] through `rayon::join`: the right choice for an isolated split, whose
/// second half may wake a sleeping worker.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct RayonJoin;

impl Join for RayonJoin {
    fn join<A, B, RA, RB>(&self, a: A, b: B) -> (RA, RB)
    where
        A: FnOnce() -> RA + Send,
        B: FnOnce() -> RB + Send,
        RA: Send,
        RB: Send,
    {
        rayon::join(a, b)
    }
}

/// The job slot of a [`Pair`] is empty.
const IDLE: usize = 0;
/// A job is posted and not yet taken.
const POSTED: usize = 1;
/// The helper runs the job.
const TAKEN: usize = 2;
/// The helper has finished the job.
const DONE: usize = 3;

/// The erased second half of one [`Pair::join`].
type Job = *mut (dyn FnMut() + Send);

/// A caller thread and one spinning helper thread (see [`with_pair`]).
///
/// [`Pair::join`] posts its second closure in a one-job slot, runs the first itself,
/// then either takes the second back (the helper had not started it: run inline) or
/// waits until the helper has finished it. Claiming the slot is one compare-and-swap
/// on each side, so the job runs exactly once, and a helper that never starts (its
/// rayon task not stolen, a one-thread pool) only means everything runs inline.
pub(crate) struct Pair {
    state: AtomicUsize,
    job: UnsafeCell<Option<Job>>,
    /// A panic of the helper's job, resumed on the caller's thread.
    panic: Mutex<Option<Box<dyn std::any::Any + Send>>>,
    closed: AtomicBool,
}

// SAFETY: `job` is written only by the caller while the slot is IDLE and read only by
// the side that won the compare-and-swap out of POSTED (release/acquire on `state`
// orders the accesses); the job itself is `Send`.
unsafe impl Sync for Pair {}

impl Pair {
    fn new() -> Self {
        Pair {
            state: AtomicUsize::new(IDLE),
            job: UnsafeCell::new(None),
            panic: Mutex::new(None),
            closed: AtomicBool::new(false),
        }
    }

    /// The helper's loop: run posted jobs until the caller closes the pair.
    fn serve(&self) {
        let mut spins = 0u32;
        while !self.closed.load(Ordering::Acquire) {
            if self.state.load(Ordering::Relaxed) == POSTED
                && self
                    .state
                    .compare_exchange(POSTED, TAKEN, Ordering::Acquire, Ordering::Relaxed)
                    .is_ok()
            {
                // SAFETY: winning POSTED -> TAKEN gives this thread the job; the caller
                // does not return from `join` (nor touch the slot) before DONE.
                let job = unsafe { (*self.job.get()).take() };
                if let Some(job) = job {
                    // SAFETY: the closure lives on the caller's stack until DONE.
                    let job = unsafe { &mut *job };
                    if let Err(payload) = catch_unwind(AssertUnwindSafe(job)) {
                        *self.panic.lock().unwrap_or_else(|e| e.into_inner()) = Some(payload);
                    }
                }
                self.state.store(DONE, Ordering::Release);
                spins = 0;
            } else if spins < SPINS_BEFORE_YIELD {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
    }

    /// Waits for a taken job to finish and empties the slot; true when the helper ran
    /// it, false when it was still posted and is reclaimed (the caller runs it).
    fn settle(&self) -> bool {
        if self
            .state
            .compare_exchange(POSTED, IDLE, Ordering::Acquire, Ordering::Relaxed)
            .is_ok()
        {
            // SAFETY: reclaimed before the helper saw it; only this thread touches it.
            unsafe { *self.job.get() = None };
            return false;
        }
        let mut spins = 0u32;
        while self.state.load(Ordering::Acquire) != DONE {
            if spins < SPINS_BEFORE_YIELD {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        self.state.store(IDLE, Ordering::Relaxed);
        true
    }
}

/// Call only from the thread that runs [`with_pair`]'s closure: the pair has one job
/// slot, and the helper's half must not post into it.
impl Join for Pair {
    fn join<A, B, RA, RB>(&self, a: A, b: B) -> (RA, RB)
    where
        A: FnOnce() -> RA + Send,
        B: FnOnce() -> RB + Send,
        RA: Send,
        RB: Send,
    {
        let mut b = Some(b);
        let mut result_b = None;
        let mut second = || {
            if let Some(b) = b.take() {
                result_b = Some(b());
            }
        };
        let erased: &mut (dyn FnMut() + Send) = &mut second;
        // SAFETY: only the lifetime is erased; the slot is emptied (reclaimed or run to
        // completion) before this frame is left, also when `a` panics (`Settle`).
        let erased: Job = unsafe { std::mem::transmute(erased as *mut (dyn FnMut() + Send + '_)) };
        // SAFETY: the slot is IDLE (every join settles before returning), so the helper
        // does not read it until the release store below.
        unsafe { *self.job.get() = Some(erased) };
        self.state.store(POSTED, Ordering::Release);

        /// Settles the slot if `a` unwinds, so the helper never outlives the job.
        struct Settle<'p>(&'p Pair, bool);
        impl Drop for Settle<'_> {
            fn drop(&mut self) {
                if self.1 {
                    self.0.settle();
                }
            }
        }
        let mut guard = Settle(self, true);
        let result_a = a();
        guard.1 = false;
        if !self.settle() {
            second();
        } else if let Some(payload) = self.panic.lock().unwrap_or_else(|e| e.into_inner()).take() {
            resume_unwind(payload);
        }
        let result_b = result_b.expect("the second half of a join ran");
        (result_a, result_b)
    }
}

/// Runs `main` with a [`Pair`] whose helper is a second rayon worker that spins for the
/// whole call: a [`Pair::join`] then costs a few hundred nanoseconds instead of the
/// tens of microseconds of waking a sleeping worker. With a one-thread pool (the
/// browser) or when no worker is free, the joins run inline.
pub(crate) fn with_pair<R: Send>(main: impl FnOnce(&Pair) -> R + Send) -> R {
    let pair = Pair::new();
    if rayon::current_num_threads() < 2 {
        pair.closed.store(true, Ordering::Release);
        return main(&pair);
    }
    /// Closes the pair when `main` returns or unwinds, so the helper stops.
    struct Close<'p>(&'p Pair);
    impl Drop for Close<'_> {
        fn drop(&mut self) {
            self.0.closed.store(true, Ordering::Release);
        }
    }
    let (result, ()) = rayon::join(
        || {
            let _close = Close(&pair);
            main(&pair)
        },
        || pair.serve(),
    );
    result
}

/// A slice that the threads of a [`lockstep`] job write in disjoint parts.
#[derive(Clone, Copy)]
pub(crate) struct SharedSlice<T> {
    ptr: *mut T,
    len: usize,
}

// SAFETY: the threads that share a `SharedSlice` only ever take disjoint ranges of it
// through `part` (see its contract), and the slice it was made from is borrowed
// mutably for as long as any copy is used.
unsafe impl<T: Send> Send for SharedSlice<T> {}
// SAFETY: as for `Send`.
unsafe impl<T: Send> Sync for SharedSlice<T> {}

impl<T> SharedSlice<T> {
    /// Shares `slice` (borrowed mutably by the caller for the whole parallel loop).
    pub(crate) fn new(slice: &mut [T]) -> Self {
        SharedSlice {
            ptr: slice.as_mut_ptr(),
            len: slice.len(),
        }
    }

    /// Number of elements.
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// Element `i`.
    ///
    /// # Safety
    /// No other thread may write element `i` during the read, and the shared slice must
    /// still be borrowed by its creator.
    #[inline(always)]
    pub(crate) unsafe fn read(&self, i: usize) -> T
    where
        T: Copy,
    {
        assert!(i < self.len, "shared slice index out of bounds");
        // SAFETY: in bounds (asserted); no concurrent write by the caller's contract.
        unsafe { *self.ptr.add(i) }
    }

    /// Writes element `i`.
    ///
    /// # Safety
    /// No other thread may access element `i` during the write, and the shared slice
    /// must still be borrowed by its creator.
    #[inline(always)]
    pub(crate) unsafe fn write(&self, i: usize, value: T) {
        assert!(i < self.len, "shared slice index out of bounds");
        // SAFETY: in bounds (asserted); exclusive by the caller's contract.
        unsafe { *self.ptr.add(i) = value }
    }

    /// The whole slice, shared.
    ///
    /// # Safety
    /// No thread may write any element while the returned slice lives, and the shared
    /// slice must still be borrowed by its creator.
    pub(crate) unsafe fn view(&self) -> &[T] {
        // SAFETY: the pointer and length come from a live slice; no writes by the
        // caller's contract.
        unsafe { std::slice::from_raw_parts(self.ptr, self.len) }
    }

    /// The elements `range`, mutably.
    ///
    /// # Safety
    /// No other thread may access any element of `range` while the returned slice
    /// lives, and the shared slice must still be borrowed by its creator.
    // The exclusivity that `&mut` promises comes from the contract above, not from
    // the borrow checker: that is what makes this `unsafe`.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn part(&self, range: std::ops::Range<usize>) -> &mut [T] {
        assert!(
            range.start <= range.end && range.end <= self.len,
            "shared slice range out of bounds"
        );
        // SAFETY: in bounds (asserted); exclusive by the caller's contract.
        unsafe {
            std::slice::from_raw_parts_mut(self.ptr.add(range.start), range.end - range.start)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;

    #[test]
    fn shares_cover_the_range_disjointly() {
        for threads in 1..6 {
            for len in [0, 1, 5, 17, 100] {
                let mut next = 3;
                for t in 0..threads {
                    let part = share(3..3 + len, t, threads);
                    assert_eq!(part.start, next);
                    assert!(part.len() <= len / threads + 1);
                    next = part.end;
                }
                assert_eq!(next, 3 + len);
            }
        }
    }

    #[test]
    fn pair_joins_run_both_halves_once() {
        let runs = AtomicUsize::new(0);
        let total = with_pair(|pair| {
            let mut total = 0u64;
            for k in 0..2000u64 {
                let (a, b) = pair.join(
                    || {
                        runs.fetch_add(1, Ordering::Relaxed);
                        k
                    },
                    || {
                        runs.fetch_add(1, Ordering::Relaxed);
                        2 * k
                    },
                );
                total += a + b;
            }
            total
        });
        assert_eq!(runs.load(Ordering::Relaxed), 4000);
        assert_eq!(total, 3 * (0..2000u64).sum::<u64>());
    }

    #[test]
    fn pair_joins_write_disjoint_halves() {
        let mut data = vec![0u32; 1000];
        with_pair(|pair| {
            for round in 1..=50u32 {
                let (left, right) = data.split_at_mut(400);
                pair.join(
                    || left.iter_mut().for_each(|v| *v += round),
                    || right.iter_mut().for_each(|v| *v += round),
                );
            }
        });
        assert!(data.iter().all(|&v| v == (1..=50).sum::<u32>()));
    }

    #[test]
    fn a_panic_in_the_second_half_reaches_the_caller() {
        let result = std::panic::catch_unwind(|| {
            with_pair(|pair| {
                pair.join(|| 1, || -> u32 { panic!("second half") });
            })
        });
        assert!(result.is_err());
    }

    #[test]
    fn a_panic_in_one_lockstep_thread_reaches_the_caller() {
        if rayon::current_num_threads() < 2 {
            eprintln!("skipped: one rayon thread");
            return;
        }
        let result = std::panic::catch_unwind(|| {
            lockstep(|thread, _, barrier| {
                for _ in 0..10 {
                    assert!(thread != 1, "thread 1 fails");
                    barrier.wait();
                }
            })
        });
        assert!(result.is_err());
    }

    #[test]
    fn phases_are_separated_by_the_barrier() {
        // Phase p writes counter[p]; after the barrier every thread must see all writes
        // of phase p, or the check below fails.
        const PHASES: usize = 200;
        let counters: Vec<AtomicU64> = (0..PHASES).map(|_| AtomicU64::new(0)).collect();
        let seen_short = AtomicUsize::new(0);
        lockstep(|_, threads, barrier| {
            for p in 0..PHASES {
                counters[p].fetch_add(1, Ordering::Relaxed);
                barrier.wait();
                if counters[p].load(Ordering::Relaxed) != threads as u64 {
                    seen_short.fetch_add(1, Ordering::Relaxed);
                }
                barrier.wait();
            }
        });
        let threads = rayon::current_num_threads() as u64;
        assert!(
            counters
                .iter()
                .all(|c| c.load(Ordering::Relaxed) == threads)
        );
        assert_eq!(seen_short.load(Ordering::Relaxed), 0);
    }
}

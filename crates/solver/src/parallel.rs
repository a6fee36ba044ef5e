//! Lock-step parallel loops: every thread of the rayon pool runs the same sequence of
//! phases, separated by a spinning barrier.
//!
//! A Gauss-Seidel sweep over colours (XPBD) is a long chain of short parallel phases:
//! one per colour, a dozen per sweep, hundreds per frame, each a fraction of a
//! millisecond. A rayon fork-join per phase puts the idle workers to sleep and wakes
//! them again (a futex call each way); profiled on a 2-core machine, that was a third of
//! the XPBD frame. [`lockstep_with`] instead starts one job on each of its worker
//! threads (`rayon::broadcast`) for the whole chain and separates the phases with a
//! [`SpinBarrier`], which costs a few hundred nanoseconds when the threads are running.
//!
//! The participants of a lock-step job are the pool's threads, capped by the work
//! ([`lockstep_with`]): `rayon::broadcast` runs the job once on each, on distinct
//! threads, so a barrier sized to them is always reached (a task-based scope could
//! queue two tasks on one thread and spin forever). The price: `rayon::broadcast`
//! allocates its per-thread job list (one small allocation a call), where a fork-join
//! allocates nothing.
//!
//! [`with_pair`] is the fork-join form of the same idea for code that is mostly serial
//! with a few two-way splits per step (the projective-dynamics iteration: a parallel
//! local step, then triangular sweeps that split where the elimination tree forks):
//! the caller's closure runs on one thread while a second thread spins, ready to take
//! the other half of each [`Pair::join`].
//!
//! # When they spin
//!
//! Spinning only pays while every spinning thread has a core to itself, and it must
//! never cost a machine with more cores than work. So:
//!
//! - a one-thread pool, or work too small to split ([`with_pair_if`], a
//!   [`lockstep_with`] cap of one), runs inline: nothing waits;
//! - the participants are capped by the work, so the rest of a large pool stays asleep;
//! - a waiter spins for some microseconds, then yields, then sleeps on a condition
//!   variable until it is woken ([`Backoff`]), so an idle spinner gives its core back;
//! - where the pool has more threads than the process has cores (an oversubscribed
//!   pool, a narrow `taskset`), nothing spins ([`spin_allowed`]): the pair's joins are
//!   `rayon::join` and the barrier sleeps as an idle rayon worker does.
//!
//! The measurements behind these rules: `examples/threads.rs` of the facade crate,
//! which switches between the paths with the hidden [`set_strategy`].
//!
//! # Partitioned writes
//!
//! [`PartitionedMut`] lets the threads of a parallel pass write disjoint parts of one
//! slice without `unsafe` at the call site: the partition is validated once, each part
//! is claimed by one thread at a time (an atomic claim bit), and the whole slice can be
//! viewed for reading between the write phases.
//!
//! Writes that are disjoint only by a graph colouring (the XPBD colour sweeps: a
//! colour's constraints move particles anywhere in the cloth, no two constraints of a
//! colour the same one) go through [`ColourScatter`]: its items (constraint blocks) and
//! their particles are validated once when it is built, it owns them read-only
//! afterwards, and its [`ColourScatter::sweeps`] runs the colours in lock step with the
//! barrier between colours built in, handing each thread a [`ColourShare`] through
//! which it reads and writes exactly the particles of its own items.
//!
//! All `unsafe` of the crate's thread code lives in this module.

#![allow(unsafe_code)]

use std::cell::UnsafeCell;
use std::marker::PhantomData;
use std::ops::Range;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex, MutexGuard, OnceLock};
use std::time::Duration;

// ---------------------------------------------------------------------------------------
// Strategy: when the spinning paths run, and the switch the measurements use.
// ---------------------------------------------------------------------------------------

/// How [`lockstep_with`] and [`with_pair`] wait for each other's threads.
///
/// Not part of the supported API: the thread measurements (`examples/threads.rs` of the
/// facade crate) use it to time the spinning paths against plain rayon on the same work.
#[doc(hidden)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Strategy {
    /// The rule: spin when the pool has at least two threads, the work is large enough
    /// to split and the pool has no more threads than the process has cores; otherwise
    /// the plain path (see [`spin_allowed`]).
    Auto = 0,
    /// Always the spinning paths (where the pool has two threads or more).
    Spin = 1,
    /// Never spin: [`with_pair`]'s joins are `rayon::join`, and [`lockstep_with`]'s barrier
    /// waits as an idle rayon worker does (a few yields, then it sleeps until woken), so
    /// every phase costs what a rayon fork-join on sleeping workers costs.
    Rayon = 2,
}

static STRATEGY: AtomicU8 = AtomicU8::new(Strategy::Auto as u8);

/// Sets the process-wide [`Strategy`] (for measurements; the default is `Auto`).
#[doc(hidden)]
pub fn set_strategy(strategy: Strategy) {
    STRATEGY.store(strategy as u8, Ordering::Relaxed);
}

/// The process-wide [`Strategy`].
#[doc(hidden)]
pub fn strategy() -> Strategy {
    match STRATEGY.load(Ordering::Relaxed) {
        1 => Strategy::Spin,
        2 => Strategy::Rayon,
        _ => Strategy::Auto,
    }
}

/// The cores this process may run on (its affinity mask and CPU quota; read once).
#[doc(hidden)]
pub fn cores() -> usize {
    static CORES: OnceLock<usize> = OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Whether `threads` threads may spin waiting for each other. A spinner only pays when
/// every spinning thread has a core of its own: with more threads than cores (an
/// oversubscribed pool, a `taskset` narrower than the pool) the spinner takes the core
/// from the thread it waits for, so the plain path runs instead.
pub(crate) fn spin_allowed(threads: usize) -> bool {
    spin_rule(strategy(), threads, cores())
}

/// [`spin_allowed`] for a given strategy and core count.
fn spin_rule(strategy: Strategy, threads: usize, cores: usize) -> bool {
    threads >= 2
        && match strategy {
            Strategy::Spin => true,
            Strategy::Rayon => false,
            Strategy::Auto => threads <= cores,
        }
}

/// Busy-wait iterations before a waiter starts yielding its core (about 10-50 us).
const SPINS_BEFORE_YIELD: u32 = 1 << 14;
/// `yield_now` calls before a waiter goes to sleep on a condition variable.
const YIELDS_BEFORE_SLEEP: u32 = 64;
/// Yields of a waiter that does not spin ([`Strategy::Rayon`]): the idle rounds of a
/// rayon worker before it sleeps.
const RAYON_YIELDS: u32 = 32;
/// A sleeping waiter re-checks at least this often (a safety net: every state change it
/// waits for also notifies it).
const SLEEP_SLICE: Duration = Duration::from_millis(1);

/// Spin, then yield, then tell the caller to sleep.
struct Backoff {
    spins: u32,
    yields: u32,
}

impl Backoff {
    fn new(spin: bool) -> Self {
        if spin {
            Backoff {
                spins: SPINS_BEFORE_YIELD,
                yields: YIELDS_BEFORE_SLEEP,
            }
        } else {
            Backoff {
                spins: 0,
                yields: RAYON_YIELDS,
            }
        }
    }

    /// Waits a little; false once the waiter should sleep instead.
    #[inline]
    fn snooze(&mut self) -> bool {
        if self.spins > 0 {
            self.spins -= 1;
            std::hint::spin_loop();
            true
        } else if self.yields > 0 {
            self.yields -= 1;
            std::thread::yield_now();
            true
        } else {
            false
        }
    }
}

/// Where waiters sleep once their backoff is spent: a mutex, a condition variable and
/// the number of sleepers (so that a waker without sleepers takes no lock).
#[derive(Debug, Default)]
struct Sleep {
    lock: Mutex<()>,
    wake: Condvar,
    sleepers: AtomicUsize,
}

impl Sleep {
    /// Sleeps until `done()` holds. `done` must become true through a store that is
    /// followed by [`Sleep::notify`] (both sequentially consistent), so that no wake-up
    /// is lost: either this thread sees the store, or the waker sees it sleeping.
    fn until(&self, done: impl Fn() -> bool) {
        let mut guard = self.guard();
        self.sleepers.fetch_add(1, Ordering::SeqCst);
        while !done() {
            guard = self
                .wake
                .wait_timeout(guard, SLEEP_SLICE)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        self.sleepers.fetch_sub(1, Ordering::SeqCst);
    }

    /// Wakes every sleeper (after the state change it waits for).
    fn notify(&self) {
        if self.sleepers.load(Ordering::SeqCst) > 0 {
            let _guard = self.guard();
            self.wake.notify_all();
        }
    }

    fn guard(&self) -> MutexGuard<'_, ()> {
        self.lock.lock().unwrap_or_else(|e| e.into_inner())
    }
}

// ---------------------------------------------------------------------------------------
// The lock-step loop and its barrier.
// ---------------------------------------------------------------------------------------

/// A reusable barrier for a fixed number of threads: sense reversal through a
/// generation counter. A waiter spins, then yields, then sleeps until the last thread
/// arrives; one that may not spin ([`spin_allowed`]) only yields a few times before it
/// sleeps.
#[derive(Debug)]
pub(crate) struct SpinBarrier {
    threads: usize,
    spin: bool,
    arrived: AtomicUsize,
    generation: AtomicUsize,
    /// Set when a participant panicked: the others would wait for it forever.
    poisoned: AtomicBool,
    sleep: Sleep,
}

impl SpinBarrier {
    /// A barrier for `threads` participants (at least one); `spin` as [`spin_allowed`]
    /// decides it.
    fn with_spin(threads: usize, spin: bool) -> Self {
        SpinBarrier {
            threads: threads.max(1),
            spin,
            arrived: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
            poisoned: AtomicBool::new(false),
            sleep: Sleep::default(),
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
            self.generation.fetch_add(1, Ordering::SeqCst);
            self.sleep.notify();
            return;
        }
        let passed = || {
            self.generation.load(Ordering::SeqCst) != generation
                || self.poisoned.load(Ordering::SeqCst)
        };
        let mut backoff = Backoff::new(self.spin);
        while !passed() {
            if !backoff.snooze() {
                self.sleep.until(passed);
            }
        }
        if self.generation.load(Ordering::Acquire) == generation {
            panic!("another thread of the lock-step job panicked");
        }
    }

    /// Marks the barrier as broken: every waiting and later `wait` panics.
    fn poison(&self) {
        self.poisoned.store(true, Ordering::SeqCst);
        self.sleep.notify();
    }
}

/// The number of threads a [`lockstep_with`] job of at most `max_threads` participants
/// runs on: the pool size, capped by the work.
pub(crate) fn participants(max_threads: usize) -> usize {
    rayon::current_num_threads().min(max_threads).max(1)
}

/// Runs `job(thread, threads, barrier)` on `threads = participants(max_threads)`
/// threads of the current rayon pool and returns when all have finished. A caller caps
/// `max_threads` by its work (items over the smallest chunk worth a thread), so that
/// a small job does not keep the whole pool waiting at its barriers. One participant
/// runs the job inline (no barrier wait ever blocks); more run it through
/// `rayon::broadcast`, which starts it on distinct threads (so a barrier sized to the
/// participants is always reached; the pool's other threads return at once).
///
/// A panic in any thread's job reaches the caller (the barrier is poisoned so the other
/// threads stop waiting). `thread` is in `0..threads`; the job separates its phases with
/// `barrier.wait()`, which every participant must call equally often.
pub(crate) fn lockstep_with(max_threads: usize, job: impl Fn(usize, usize, &SpinBarrier) + Sync) {
    let threads = participants(max_threads);
    run_lockstep(threads, spin_allowed(threads), job)
}

/// [`lockstep_with`] on `threads` participants (at most the pool's), spinning or not.
fn run_lockstep(threads: usize, spin: bool, job: impl Fn(usize, usize, &SpinBarrier) + Sync) {
    debug_assert!(threads <= rayon::current_num_threads());
    let barrier = SpinBarrier::with_spin(threads, spin);
    if threads == 1 {
        return job(0, 1, &barrier);
    }
    rayon::broadcast(|ctx| {
        if ctx.index() >= threads {
            return;
        }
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
pub(crate) fn share(range: Range<usize>, thread: usize, threads: usize) -> Range<usize> {
    let len = range.end - range.start;
    let lo = range.start + len * thread / threads;
    let hi = range.start + len * (thread + 1) / threads;
    lo..hi
}

// ---------------------------------------------------------------------------------------
// Two-way joins.
// ---------------------------------------------------------------------------------------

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

/// How a [`Pair`] runs the second half of a join.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum PairMode {
    /// After the first, on the caller's thread: a one-thread pool or work too small.
    Inline,
    /// Through `rayon::join`: spinning is not allowed ([`spin_allowed`]).
    Rayon,
    /// Posted to the helper thread.
    Helper,
}

/// A caller thread and one spinning helper thread (see [`with_pair`]).
///
/// [`Pair::join`] posts its second closure in a one-job slot, runs the first itself,
/// then either takes the second back (the helper had not started it: run inline) or
/// waits until the helper has finished it. Claiming the slot is one compare-and-swap
/// on each side, so the job runs exactly once, and a helper that never starts (its
/// rayon task not stolen) only means everything runs inline. An idle helper spins,
/// yields, then sleeps until the next post (so a long serial stretch of the caller
/// does not hold a core).
pub(crate) struct Pair {
    mode: PairMode,
    state: AtomicUsize,
    job: UnsafeCell<Option<Job>>,
    /// A panic of the helper's job, resumed on the caller's thread.
    panic: Mutex<Option<Box<dyn std::any::Any + Send>>>,
    closed: AtomicBool,
    /// The helper sleeps here waiting for a post, the caller waiting for DONE.
    sleep: Sleep,
}

// SAFETY: `job` is written only by the caller while the slot is IDLE and read only by
// the side that won the compare-and-swap out of POSTED (release/acquire on `state`
// orders the accesses); the job itself is `Send`.
unsafe impl Sync for Pair {}

impl Pair {
    fn new(mode: PairMode) -> Self {
        Pair {
            mode,
            state: AtomicUsize::new(IDLE),
            job: UnsafeCell::new(None),
            panic: Mutex::new(None),
            closed: AtomicBool::new(false),
            sleep: Sleep::default(),
        }
    }

    /// The helper's loop: run posted jobs until the caller closes the pair.
    fn serve(&self) {
        let ready =
            || self.closed.load(Ordering::SeqCst) || self.state.load(Ordering::SeqCst) == POSTED;
        let mut backoff = Backoff::new(true);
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
                self.state.store(DONE, Ordering::SeqCst);
                self.sleep.notify();
                backoff = Backoff::new(true);
            } else if !backoff.snooze() {
                self.sleep.until(ready);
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
        let done = || self.state.load(Ordering::SeqCst) == DONE;
        let mut backoff = Backoff::new(true);
        while self.state.load(Ordering::Acquire) != DONE {
            if !backoff.snooze() {
                self.sleep.until(done);
            }
        }
        self.state.store(IDLE, Ordering::Relaxed);
        true
    }

    /// Stops the helper.
    fn close(&self) {
        self.closed.store(true, Ordering::SeqCst);
        self.sleep.notify();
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
        match self.mode {
            PairMode::Inline => return (a(), b()),
            PairMode::Rayon => return rayon::join(a, b),
            PairMode::Helper => {}
        }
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
        // does not read it until the store below.
        unsafe { *self.job.get() = Some(erased) };
        self.state.store(POSTED, Ordering::SeqCst);
        self.sleep.notify();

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
/// browser) or when no worker is free, the joins run inline; where spinning is not
/// allowed ([`spin_allowed`]: an oversubscribed pool) they are `rayon::join`.
pub(crate) fn with_pair<R: Send>(main: impl FnOnce(&Pair) -> R + Send) -> R {
    with_pair_if(true, main)
}

/// [`with_pair`] where `split` says the work is large enough to split; otherwise the
/// joins run inline and no helper is started (a split shorter than a few microseconds
/// saves less than a join costs, and its helper would only spin).
pub(crate) fn with_pair_if<R: Send>(split: bool, main: impl FnOnce(&Pair) -> R + Send) -> R {
    let mode = if rayon::current_num_threads() < 2 || !split {
        PairMode::Inline
    } else if spin_allowed(2) {
        PairMode::Helper
    } else {
        PairMode::Rayon
    };
    pair_in(mode, main)
}

/// [`with_pair_if`] in a given mode.
fn pair_in<R: Send>(mode: PairMode, main: impl FnOnce(&Pair) -> R + Send) -> R {
    let pair = Pair::new(mode);
    if mode != PairMode::Helper {
        pair.close();
        return main(&pair);
    }
    /// Closes the pair when `main` returns or unwinds, so the helper stops.
    struct Close<'p>(&'p Pair);
    impl Drop for Close<'_> {
        fn drop(&mut self) {
            self.0.close();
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

// ---------------------------------------------------------------------------------------
// Partitioned writes.
// ---------------------------------------------------------------------------------------

/// How a [`PartitionedMut`] is cut into parts.
#[derive(Clone, Copy, Debug)]
enum Layout<'a> {
    /// Part `k` of `parts`: the elements of chunks `share(0..chunks, k, parts)`, chunks
    /// of `chunk` elements (the last one shorter).
    Even { chunk: usize },
    /// Part `k`: `bounds[k]..bounds[k + 1]`.
    Bounds(&'a [usize]),
    /// Groups of elements, group `g` owned by part `owner[g]`: the element `g` when
    /// `bounds` is `None`, else `bounds[stride g]..bounds[stride (g + 1)]`.
    Owned {
        bounds: Option<(&'a [usize], usize)>,
        owner: &'a [u32],
    },
}

/// One claim bit per part: inline up to 64 parts (no allocation), then spilled.
#[derive(Debug)]
struct Claims {
    inline: AtomicU64,
    spill: Vec<AtomicU64>,
}

impl Claims {
    fn new(parts: usize) -> Self {
        Claims {
            inline: AtomicU64::new(0),
            spill: (0..parts.saturating_sub(1) / 64)
                .map(|_| AtomicU64::new(0))
                .collect(),
        }
    }

    fn word(&self, k: usize) -> (&AtomicU64, u64) {
        let word = if k < 64 {
            &self.inline
        } else {
            &self.spill[k / 64 - 1]
        };
        (word, 1 << (k % 64))
    }
}

/// A mutable slice cut into parts that threads write concurrently, each part through
/// one [`PartMut`] at a time, without `unsafe` at the call site.
///
/// Built from `&'a mut [T]` and a partition that is validated once at construction
/// (contiguous parts: monotone bounds covering the slice; owned groups: disjoint ranges,
/// owners in range). [`PartitionedMut::claim`] hands out part `k` to one holder at a
/// time (an atomic claim bit per part; a second claim panics), and
/// [`PartitionedMut::view`] the whole slice for reading while no part is claimed (a
/// claim during a view, or a view during a claim, panics). A lock-step job alternates
/// the two across barriers: every thread reads the view, waits, writes its part, waits.
/// Each claim and view is a few atomic operations; the accesses through them are plain.
pub(crate) struct PartitionedMut<'a, T> {
    ptr: *mut T,
    len: usize,
    parts: usize,
    layout: Layout<'a>,
    claims: Claims,
    claimed: AtomicUsize,
    readers: AtomicUsize,
    _slice: PhantomData<&'a mut [T]>,
}

// SAFETY: the elements are reached only through a `PartMut` (one holder per part,
// parts disjoint by the validated layout) or a `View` (while no part is claimed), so
// threads sharing the `PartitionedMut` never access an element concurrently unless
// all of them only read it; `T: Send` lets the elements be written from other threads,
// `T: Sync` lets the views read them there.
unsafe impl<T: Send + Sync> Sync for PartitionedMut<'_, T> {}
// SAFETY: it stands for `&mut [T]`, which is `Send` for `T: Send`.
unsafe impl<T: Send> Send for PartitionedMut<'_, T> {}

impl<'a, T> PartitionedMut<'a, T> {
    fn with_layout(slice: &'a mut [T], parts: usize, layout: Layout<'a>) -> Self {
        PartitionedMut {
            ptr: slice.as_mut_ptr(),
            len: slice.len(),
            parts,
            layout,
            claims: Claims::new(parts),
            claimed: AtomicUsize::new(0),
            readers: AtomicUsize::new(0),
            _slice: PhantomData,
        }
    }

    /// `parts` (at least one) contiguous parts of about equal length, cut at multiples
    /// of `chunk` (at least one): part `k` holds the chunks `share(0..chunks, k, parts)`.
    pub(crate) fn even(slice: &'a mut [T], parts: usize, chunk: usize) -> Self {
        assert!(
            parts >= 1 && chunk >= 1,
            "a partition needs a part and a chunk"
        );
        Self::with_layout(slice, parts, Layout::Even { chunk })
    }

    /// Contiguous parts `bounds[k]..bounds[k + 1]`; `bounds` must start at 0, be
    /// non-decreasing and end at the slice's length (panics otherwise).
    pub(crate) fn ranges(slice: &'a mut [T], bounds: &'a [usize]) -> Self {
        check_bounds(bounds.iter().copied(), slice.len());
        Self::with_layout(slice, bounds.len() - 1, Layout::Bounds(bounds))
    }

    /// Element `i` belongs to part `owner[i]` (one owner per element, each below
    /// `parts`; panics otherwise).
    pub(crate) fn owned(slice: &'a mut [T], owner: &'a [u32], parts: usize) -> Self {
        assert_eq!(owner.len(), slice.len(), "one owner per element");
        check_owners(owner, parts);
        Self::with_layout(
            slice,
            parts,
            Layout::Owned {
                bounds: None,
                owner,
            },
        )
    }

    /// Group `g` (the elements `bounds[stride g]..bounds[stride (g + 1)]`, for `g` in
    /// `0..owner.len()`) belongs to part `owner[g]`. Those bounds must start at 0, be
    /// non-decreasing and end at the slice's length, and the owners be below `parts`
    /// (panics otherwise). `stride` lets CSR row offsets serve as the bounds of blocks
    /// of `stride` rows.
    pub(crate) fn owned_groups(
        slice: &'a mut [T],
        bounds: &'a [usize],
        stride: usize,
        owner: &'a [u32],
        parts: usize,
    ) -> Self {
        assert!(stride >= 1, "a group stride of at least one");
        assert!(
            bounds.len() > stride * owner.len(),
            "group bounds shorter than the groups"
        );
        check_bounds((0..=owner.len()).map(|g| bounds[stride * g]), slice.len());
        check_owners(owner, parts);
        let bounds = Some((bounds, stride));
        Self::with_layout(slice, parts, Layout::Owned { bounds, owner })
    }

    /// Number of parts.
    pub(crate) fn parts(&self) -> usize {
        self.parts
    }

    /// The elements of contiguous part `k`, or `None` for owned groups.
    fn part_range(&self, k: usize) -> Option<Range<usize>> {
        match self.layout {
            Layout::Even { chunk } => {
                let chunks = share(0..self.len.div_ceil(chunk), k, self.parts);
                Some((chunks.start * chunk).min(self.len)..(chunks.end * chunk).min(self.len))
            }
            Layout::Bounds(bounds) => Some(bounds[k]..bounds[k + 1]),
            Layout::Owned { .. } => None,
        }
    }

    /// Part `k` for writing, until the returned handle is dropped.
    ///
    /// Panics if `k` is out of range, part `k` is claimed already, or a view is live.
    pub(crate) fn claim(&self, k: usize) -> PartMut<'_, 'a, T> {
        assert!(k < self.parts, "part {k} of {} claimed", self.parts);
        let (word, bit) = self.claims.word(k);
        if word.fetch_or(bit, Ordering::AcqRel) & bit != 0 {
            panic!("part {k} claimed twice");
        }
        self.claimed.fetch_add(1, Ordering::SeqCst);
        if self.readers.load(Ordering::SeqCst) != 0 {
            self.release(k);
            panic!("part {k} claimed while the slice is viewed");
        }
        PartMut {
            whole: self,
            part: k,
            range: self.part_range(k),
        }
    }

    fn release(&self, k: usize) {
        self.claimed.fetch_sub(1, Ordering::SeqCst);
        let (word, bit) = self.claims.word(k);
        word.fetch_and(!bit, Ordering::AcqRel);
    }

    /// The whole slice for reading, until the returned handle is dropped.
    ///
    /// Panics if a part is claimed.
    pub(crate) fn view(&self) -> View<'_, T> {
        self.readers.fetch_add(1, Ordering::SeqCst);
        if self.claimed.load(Ordering::SeqCst) != 0 {
            self.readers.fetch_sub(1, Ordering::SeqCst);
            panic!("slice viewed while a part is claimed");
        }
        // SAFETY: the pointer and length come from the `&'a mut [T]` this value
        // borrows; no part is claimed (checked above, after announcing the reader, so a
        // concurrent claim sees the reader and backs off), so nothing writes while the
        // view lives.
        let slice = unsafe { std::slice::from_raw_parts(self.ptr, self.len) };
        View {
            slice,
            readers: &self.readers,
        }
    }
}

/// Panics unless `bounds` starts at 0, does not decrease and ends at `len`.
fn check_bounds(mut bounds: impl Iterator<Item = usize>, len: usize) {
    let mut last = bounds.next().expect("partition bounds are empty");
    assert_eq!(last, 0, "partition bounds start at 0");
    for b in bounds {
        assert!(b >= last, "partition bounds decrease");
        last = b;
    }
    assert_eq!(last, len, "partition bounds end at the slice length");
}

/// Panics unless every owner is below `parts`.
fn check_owners(owner: &[u32], parts: usize) {
    assert!(
        owner.iter().all(|&t| (t as usize) < parts),
        "an owner out of 0..{parts}"
    );
}

/// Part `part` of a [`PartitionedMut`], for writing.
pub(crate) struct PartMut<'p, 'a, T> {
    whole: &'p PartitionedMut<'a, T>,
    part: usize,
    /// The part's elements where the parts are contiguous.
    range: Option<Range<usize>>,
}

impl<T> PartMut<'_, '_, T> {
    /// The elements of a contiguous part (`even`, `ranges`), in the whole slice's
    /// numbering. Panics for owned groups.
    pub(crate) fn range(&self) -> Range<usize> {
        self.range
            .clone()
            .expect("owned groups are not one contiguous range")
    }

    /// The elements of a contiguous part. Panics for owned groups.
    pub(crate) fn slice(&mut self) -> &mut [T] {
        let range = self.range();
        // SAFETY: the range lies in the slice (validated layout) and belongs to this
        // part alone, which this handle holds exclusively (claim bit); `&mut self`
        // keeps the returned borrow unique.
        unsafe { self.raw(range) }
    }

    /// Whether this part owns group `g` (always false past the groups).
    pub(crate) fn owns(&self, g: usize) -> bool {
        match self.whole.layout {
            Layout::Owned { owner, .. } => owner.get(g).is_some_and(|&t| t as usize == self.part),
            _ => self.range.as_ref().is_some_and(|r| r.contains(&g)),
        }
    }

    /// Group `g` of owned groups, or element `g` of a contiguous part (a one-element
    /// slice). Panics unless this part owns it.
    pub(crate) fn group(&mut self, g: usize) -> &mut [T] {
        assert!(self.owns(g), "part {} does not own {g}", self.part);
        let range = match self.whole.layout {
            Layout::Owned {
                bounds: Some((bounds, stride)),
                ..
            } => bounds[stride * g]..bounds[stride * (g + 1)],
            _ => g..g + 1,
        };
        // SAFETY: `owns` checked that the group (or element) belongs to this part, which
        // this handle holds exclusively; groups are disjoint and in bounds (validated at
        // construction).
        unsafe { self.raw(range) }
    }

    /// Element `i` (an owned element, or one of a contiguous part). Panics unless this
    /// part owns it; for owned groups of several elements use [`PartMut::group`].
    pub(crate) fn get(&mut self, i: usize) -> &mut T {
        assert!(
            !matches!(
                self.whole.layout,
                Layout::Owned {
                    bounds: Some(_),
                    ..
                }
            ),
            "elements of owned groups are reached through `group`"
        );
        &mut self.group(i)[0]
    }

    /// # Safety
    /// `range` must lie in the slice and belong to this part.
    unsafe fn raw(&mut self, range: Range<usize>) -> &mut [T] {
        debug_assert!(range.start <= range.end && range.end <= self.whole.len);
        // SAFETY: by the contract, in bounds and exclusive to this part's handle.
        unsafe {
            std::slice::from_raw_parts_mut(self.whole.ptr.add(range.start), range.end - range.start)
        }
    }
}

impl<T> Drop for PartMut<'_, '_, T> {
    fn drop(&mut self) {
        self.whole.release(self.part);
    }
}

/// The whole slice of a [`PartitionedMut`], for reading while no part is claimed.
pub(crate) struct View<'p, T> {
    slice: &'p [T],
    readers: &'p AtomicUsize,
}

impl<T> std::ops::Deref for View<'_, T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        self.slice
    }
}

impl<T> Drop for View<'_, T> {
    fn drop(&mut self) {
        self.readers.fetch_sub(1, Ordering::SeqCst);
    }
}

// ---------------------------------------------------------------------------------------
// Colour sweeps: scattered writes, disjoint by a colouring.
// ---------------------------------------------------------------------------------------

/// Why a [`ColourScatterBuilder`] refused an item.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub(crate) enum ColouringError {
    /// Two items of one colour (or one item twice: `first == second`) touch a particle.
    #[error("colour {colour} touches particle {particle} twice (items {first} and {second})")]
    SharedParticle {
        /// The colour.
        colour: usize,
        /// The particle both touch.
        particle: usize,
        /// The earlier item (global index).
        first: usize,
        /// The item refused.
        second: usize,
    },
    /// An item names a particle past the end of the data.
    #[error("item {item} touches particle {particle}, past the {particles} particles")]
    OutOfRange {
        /// The item refused.
        item: usize,
        /// The particle it names.
        particle: usize,
        /// The number of particles.
        particles: usize,
    },
    /// An item has no ends, or more than fit.
    #[error("item {item} has {ends} ends; an item has 1 to {max}")]
    Ends {
        /// The item refused.
        item: usize,
        /// How many ends it has.
        ends: usize,
        /// The most an item holds.
        max: usize,
    },
}

/// One item of a [`ColourScatter`]: the `K` particles it reads and writes (its ends)
/// and its own data `P` (reached through `Deref`). An item with fewer ends is padded
/// by repeating its first end, so every slot names one of its own particles.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub(crate) struct ScatterItem<P, const K: usize> {
    ends: [u32; K],
    data: P,
}

impl<P, const K: usize> ScatterItem<P, K> {
    /// The item's particles, slot by slot (padding slots repeat slot 0).
    #[inline(always)]
    pub(crate) fn ends(&self) -> &[u32; K] {
        &self.ends
    }
}

impl<P, const K: usize> std::ops::Deref for ScatterItem<P, K> {
    type Target = P;
    #[inline(always)]
    fn deref(&self) -> &P {
        &self.data
    }
}

/// Builds a [`ColourScatter`] colour by colour, checking each item as it comes.
#[derive(Debug)]
pub(crate) struct ColourScatterBuilder<P, const K: usize> {
    particles: usize,
    items: Vec<ScatterItem<P, K>>,
    bounds: Vec<usize>,
    /// Per particle, the last item that touched it (`usize::MAX`: none yet).
    stamp: Vec<usize>,
}

impl<P, const K: usize> ColourScatterBuilder<P, K> {
    /// A builder for items over `particles` particles; the first colour is open.
    pub(crate) fn new(particles: usize) -> Self {
        ColourScatterBuilder {
            particles,
            items: Vec::new(),
            bounds: vec![0],
            stamp: vec![usize::MAX; particles],
        }
    }

    /// Appends an item with `ends` (1 to `K` particles) and `data` to the open colour.
    ///
    /// Refused (and not appended) when an end is out of range, repeats an end of the
    /// same item, or is an end of an earlier item of the same colour: within a colour
    /// every particle belongs to one item at most, the invariant that makes the threads
    /// of a [`ColourScatter::sweeps`] colour write disjoint particles.
    pub(crate) fn push(&mut self, ends: &[u32], data: P) -> Result<(), ColouringError> {
        let item = self.items.len();
        if ends.is_empty() || ends.len() > K {
            return Err(ColouringError::Ends {
                item,
                ends: ends.len(),
                max: K,
            });
        }
        let colour = self.bounds.len() - 1;
        let colour_start = self.bounds[colour];
        for (k, &e) in ends.iter().enumerate() {
            let p = e as usize;
            if p >= self.particles {
                return Err(ColouringError::OutOfRange {
                    item,
                    particle: p,
                    particles: self.particles,
                });
            }
            let earlier = self.stamp[p];
            let first = if ends[..k].contains(&e) {
                Some(item)
            } else if earlier != usize::MAX && earlier >= colour_start {
                Some(earlier)
            } else {
                None
            };
            if let Some(first) = first {
                return Err(ColouringError::SharedParticle {
                    colour,
                    particle: p,
                    first,
                    second: item,
                });
            }
        }
        // Only an accepted item leaves stamps.
        for &e in ends {
            self.stamp[e as usize] = item;
        }
        let mut slots = [ends[0]; K];
        slots[..ends.len()].copy_from_slice(ends);
        self.items.push(ScatterItem { ends: slots, data });
        Ok(())
    }

    /// Closes the open colour (it may be empty) and opens the next.
    pub(crate) fn end_colour(&mut self) {
        self.bounds.push(self.items.len());
    }

    /// The scatter: the closed colours, and the open one if it holds items.
    pub(crate) fn finish(mut self) -> ColourScatter<P, K> {
        if self.bounds.last() != Some(&self.items.len()) {
            self.end_colour();
        }
        ColourScatter {
            particles: self.particles,
            items: self.items,
            bounds: self.bounds,
        }
    }
}

/// Items that read and write scattered particles, grouped in colours whose items touch
/// pairwise distinct particles (validated once, by [`ColourScatterBuilder`]), and the
/// lock-step Gauss-Seidel sweep over them ([`ColourScatter::sweeps`]).
///
/// A colour's items write particles anywhere in the data, disjoint only by the
/// colouring, so no contiguous partition describes them. The scatter owns the items
/// (read-only after the build: it derefs to `[ScatterItem]`, never mutably), so their
/// validated ends cannot change, and the threads reach the data only through a
/// [`ColourShare`] of their own items, slot by slot: a thread can read and write
/// exactly the particles of its own items, without a check per access.
///
/// The contract of a sweep: colour `c` is cut into one share per thread
/// ([`ColourScatter::share`]); every thread works on its share, then all wait at a
/// barrier before colour `c + 1` (which reads what `c` wrote). The barrier is part of
/// [`ColourScatter::sweeps`], not of the caller's code.
#[derive(Clone, Debug)]
pub(crate) struct ColourScatter<P, const K: usize> {
    particles: usize,
    items: Vec<ScatterItem<P, K>>,
    /// Colour `c` holds the items `bounds[c]..bounds[c + 1]`.
    bounds: Vec<usize>,
}

impl<P, const K: usize> std::ops::Deref for ColourScatter<P, K> {
    type Target = [ScatterItem<P, K>];
    fn deref(&self) -> &[ScatterItem<P, K>] {
        &self.items
    }
}

/// The data pointer of a sweep, shared by its threads (see the safety argument of
/// [`ColourScatter::sweeps`]).
struct SweepData<T>(*mut T);

// SAFETY: the threads of one sweep reach the elements only through their own
// `ColourShare`s, whose elements are disjoint within a colour and separated by a barrier
// between colours (see `ColourScatter::sweeps`); `T: Send + Sync` lets elements be
// written and read on other threads.
unsafe impl<T: Send + Sync> Sync for SweepData<T> {}

impl<P, const K: usize> ColourScatter<P, K> {
    /// Number of colours.
    pub(crate) fn colours(&self) -> usize {
        self.bounds.len() - 1
    }

    /// The items of colour `c`.
    pub(crate) fn colour(&self, c: usize) -> Range<usize> {
        self.bounds[c]..self.bounds[c + 1]
    }

    /// The items of the largest colour.
    pub(crate) fn largest_colour(&self) -> usize {
        (0..self.colours())
            .map(|c| self.colour(c).len())
            .max()
            .unwrap_or(0)
    }

    /// The threads a sweep with `min_split` items per thread runs on: the pool, capped
    /// by the largest colour (`largest / min_split`, at least one), so a short colour
    /// does not keep the whole pool at its barriers.
    pub(crate) fn sweep_threads(&self, min_split: usize) -> usize {
        participants(self.largest_colour() / min_split.max(1))
    }

    /// The items of colour `c` that thread `thread` of `threads` takes: a colour of at
    /// least `min_split` items per thread is cut evenly ([`share`]); a smaller one goes
    /// to thread 0 whole (the others get an empty range at its end). The shares of a
    /// colour are disjoint and cover it; in the order (colour, thread) they tile all
    /// items.
    pub(crate) fn share(
        &self,
        c: usize,
        thread: usize,
        threads: usize,
        min_split: usize,
    ) -> Range<usize> {
        let colour = self.colour(c);
        if colour.len() >= min_split.max(1) * threads {
            share(colour, thread, threads)
        } else if thread == 0 {
            colour
        } else {
            colour.end..colour.end
        }
    }

    /// Writes the bounds of every share into `bounds` (cleared first): share `t` of
    /// colour `c` is `bounds[c threads + t]..bounds[c threads + t + 1]`, the range of
    /// [`ColourScatter::share`]; `colours threads + 1` entries, from 0 to the item count.
    /// Per-item data laid out like the items (an XPBD multiplier per constraint block)
    /// maps onto [`PartitionedMut::owned_groups`] with these bounds, group
    /// `c threads + t` owned by thread `t` ([`ColourShare::index`]).
    pub(crate) fn share_bounds(&self, threads: usize, min_split: usize, bounds: &mut Vec<usize>) {
        bounds.clear();
        for c in 0..self.colours() {
            for t in 0..threads {
                bounds.push(self.share(c, t, threads, min_split).start);
            }
        }
        bounds.push(self.items.len());
    }

    /// `passes` Gauss-Seidel sweeps over the colours of `data` (one element per
    /// particle) in one [`lockstep_with`] job of at most `threads` participants:
    /// `state = setup(thread, threads)` once per thread, then for every pass and
    /// colour `project(&mut state, share)` with the thread's [`ColourShare`] (skipped
    /// when it is empty), and a barrier before the next colour. One participant runs
    /// everything inline, without barriers.
    ///
    /// Panics if `data` does not hold one element per particle.
    ///
    /// Safety argument (why the shares may write without locks): every end of every item
    /// is below `particles == data.len()` (validated by the builder, checked here);
    /// within a colour, the threads' shares hold disjoint items, and distinct items of a
    /// colour have disjoint ends (validated), so no element is reached by two threads in
    /// one colour; the shares of a colour are dropped before the barrier, and the next
    /// colour's are made after it (release on arrival, acquire on departure), so the
    /// colours' accesses are ordered; `data` is borrowed mutably for the whole job and
    /// `ColourShare` lends out no reference to an element, only copies.
    pub(crate) fn sweeps<T, S>(
        &self,
        data: &mut [T],
        passes: usize,
        threads: usize,
        min_split: usize,
        setup: impl Fn(usize, usize) -> S + Sync,
        project: impl Fn(&mut S, &mut ColourShare<'_, P, T, K>) + Sync,
    ) where
        T: Copy + Send + Sync,
        P: Sync,
    {
        assert_eq!(
            data.len(),
            self.particles,
            "a colour sweep needs one element per particle"
        );
        let len = data.len();
        let shared = SweepData(data.as_mut_ptr());
        let colours = self.colours();
        lockstep_with(threads, |thread, threads, barrier| {
            let shared = &shared;
            let mut state = setup(thread, threads);
            for pass in 0..passes {
                for c in 0..colours {
                    let mine = self.share(c, thread, threads, min_split);
                    if !mine.is_empty() {
                        let mut share = ColourShare {
                            items: &self.items[mine.clone()],
                            first: mine.start,
                            colour: c,
                            index: c * threads + thread,
                            data: shared.0,
                            len,
                            _data: PhantomData,
                        };
                        project(&mut state, &mut share);
                    }
                    let last = pass + 1 == passes && c + 1 == colours;
                    if threads > 1 && !last {
                        barrier.wait();
                    }
                }
            }
        });
    }
}

/// One thread's share of one colour in a [`ColourScatter::sweeps`]: its items, and the
/// data elements of their ends, for reading and writing (by slot, see
/// [`ColourShare::item`]).
pub(crate) struct ColourShare<'s, P, T, const K: usize> {
    items: &'s [ScatterItem<P, K>],
    first: usize,
    colour: usize,
    index: usize,
    data: *mut T,
    len: usize,
    _data: PhantomData<&'s mut [T]>,
}

impl<'s, P, T: Copy, const K: usize> ColourShare<'s, P, T, K> {
    /// The colour.
    pub(crate) fn colour(&self) -> usize {
        self.colour
    }

    /// The share's items, in the scatter's numbering.
    pub(crate) fn range(&self) -> Range<usize> {
        self.first..self.first + self.items.len()
    }

    /// The share's number `colour threads + thread`, the group of
    /// [`ColourScatter::share_bounds`] it covers.
    pub(crate) fn index(&self) -> usize {
        self.index
    }

    /// The share's items (`range()` of the scatter).
    pub(crate) fn items(&self) -> &'s [ScatterItem<P, K>] {
        self.items
    }

    /// The data of the ends of item `b` of the share (`items()[b]`). Panics if `b` is
    /// past the share.
    ///
    /// The handle holds a copy of the item's ends, so the compiler knows that the
    /// writes through it do not change them (no reload of an index after each write).
    #[inline(always)]
    pub(crate) fn item(&mut self, b: usize) -> ItemMut<'_, T, K> {
        ItemMut {
            ends: self.items[b].ends,
            data: self.data,
            len: self.len,
            _data: PhantomData,
        }
    }
}

/// The data elements of one item's ends, slot by slot (see [`ColourShare::item`]).
pub(crate) struct ItemMut<'a, T, const K: usize> {
    ends: [u32; K],
    data: *mut T,
    len: usize,
    _data: PhantomData<&'a mut T>,
}

impl<T: Copy, const K: usize> ItemMut<'_, T, K> {
    /// The particle of slot `slot`.
    #[inline(always)]
    pub(crate) fn index(&self, slot: usize) -> usize {
        self.ends[slot] as usize
    }

    /// The element of slot `slot`'s particle.
    #[inline(always)]
    pub(crate) fn get(&self, slot: usize) -> T {
        let i = self.index(slot);
        debug_assert!(i < self.len, "a validated end is in range");
        // SAFETY: `i` is an end of this share's item, below the data's length, and no
        // other thread reaches it during this colour (`ColourScatter::sweeps`).
        unsafe { *self.data.add(i) }
    }

    /// Writes the element of slot `slot`'s particle.
    #[inline(always)]
    pub(crate) fn set(&mut self, slot: usize, value: T) {
        let i = self.index(slot);
        debug_assert!(i < self.len, "a validated end is in range");
        // SAFETY: as for `get`.
        unsafe { *self.data.add(i) = value }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
            lockstep_with(usize::MAX, |thread, _, barrier| {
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
        lockstep_with(usize::MAX, |_, threads, barrier| {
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

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a thread pool")
    }

    /// A colour-sweep-like chain of phases: in phase p every thread adds to its share of
    /// `data` the sum of the previous phase's values (read after the barrier), so a
    /// missing barrier or a lost write changes the result.
    fn chain(threads: usize, spin: bool) -> Vec<u64> {
        const PHASES: usize = 50;
        let mut data = vec![1u64; 37];
        {
            let parts = PartitionedMut::even(&mut data, threads, 4);
            run_lockstep(threads, spin, |thread, n, barrier| {
                assert_eq!(n, threads);
                for _ in 0..PHASES {
                    let total: u64 = parts.view().iter().sum();
                    barrier.wait();
                    let mut mine = parts.claim(thread);
                    for v in mine.slice() {
                        *v = (*v + total) % 1_000_003;
                    }
                    drop(mine);
                    barrier.wait();
                }
            });
        }
        data
    }

    #[test]
    fn lockstep_gives_the_same_result_on_1_2_and_4_threads() {
        let reference = pool(1).install(|| chain(1, false));
        for threads in [1, 2, 4] {
            for spin in [false, true] {
                let got = pool(threads).install(|| chain(threads, spin));
                assert_eq!(got, reference, "{threads} threads, spin {spin}");
            }
        }
    }

    #[test]
    fn lockstep_participants_are_capped_by_the_work() {
        let p = pool(4);
        p.install(|| {
            assert_eq!(participants(usize::MAX), 4);
            assert_eq!(participants(2), 2);
            assert_eq!(participants(0), 1);
            for cap in [1, 2, 3] {
                let runs = AtomicUsize::new(0);
                lockstep_with(cap, |thread, threads, barrier| {
                    assert_eq!(threads, cap);
                    assert!(thread < cap);
                    runs.fetch_add(1, Ordering::Relaxed);
                    barrier.wait();
                    barrier.wait();
                });
                assert_eq!(runs.load(Ordering::Relaxed), cap);
            }
        });
    }

    #[test]
    fn a_one_thread_lockstep_runs_inline() {
        let caller = std::thread::current().id();
        pool(3).install(|| {
            let inside = std::thread::current().id();
            assert_ne!(inside, caller);
            lockstep_with(1, |thread, threads, barrier| {
                assert_eq!((thread, threads), (0, 1));
                assert_eq!(std::thread::current().id(), inside);
                barrier.wait();
            });
        });
    }

    #[test]
    fn a_panicking_participant_does_not_deadlock_the_others() {
        for threads in [2, 4] {
            for spin in [false, true] {
                let result = std::panic::catch_unwind(|| {
                    pool(threads).install(|| {
                        run_lockstep(threads, spin, |thread, _, barrier| {
                            for round in 0..10 {
                                // Thread 1 fails late, after the others went to sleep.
                                if thread == 1 && round == 3 {
                                    std::thread::sleep(Duration::from_millis(20));
                                    panic!("thread 1 fails");
                                }
                                barrier.wait();
                            }
                        })
                    })
                });
                assert!(result.is_err(), "{threads} threads, spin {spin}");
            }
        }
    }

    #[test]
    fn sleeping_waiters_are_woken() {
        // A slow participant makes the others spend their backoff and sleep.
        for spin in [false, true] {
            let count = AtomicUsize::new(0);
            pool(3).install(|| {
                run_lockstep(3, spin, |thread, _, barrier| {
                    for _ in 0..3 {
                        if thread == 0 {
                            std::thread::sleep(Duration::from_millis(15));
                        }
                        count.fetch_add(1, Ordering::Relaxed);
                        barrier.wait();
                    }
                })
            });
            assert_eq!(count.load(Ordering::Relaxed), 9);
        }
    }

    #[test]
    fn pairs_join_correctly_in_every_mode_and_pool() {
        for threads in [1, 2, 4] {
            for mode in [PairMode::Inline, PairMode::Rayon, PairMode::Helper] {
                let total = pool(threads).install(|| {
                    pair_in(mode, |pair| {
                        let mut total = 0u64;
                        for k in 0..500u64 {
                            if k % 100 == 0 {
                                // Long enough for an idle helper to fall asleep.
                                std::thread::sleep(Duration::from_millis(2));
                            }
                            let (a, b) = pair.join(|| k, || 2 * k);
                            total += a + b;
                        }
                        total
                    })
                });
                assert_eq!(total, 3 * (0..500u64).sum::<u64>(), "{threads} {mode:?}");
            }
        }
    }

    #[test]
    fn a_panic_in_the_first_half_settles_the_second() {
        let ran = AtomicUsize::new(0);
        let result = std::panic::catch_unwind(AssertUnwindSafe(|| {
            pool(2).install(|| {
                pair_in(PairMode::Helper, |pair| {
                    pair.join(
                        || -> u32 { panic!("first half") },
                        || ran.fetch_add(1, Ordering::Relaxed),
                    );
                })
            })
        }));
        assert!(result.is_err());
        assert!(ran.load(Ordering::Relaxed) <= 1);
    }

    #[test]
    fn small_work_joins_inline() {
        let caller = AtomicUsize::new(0);
        pool(2).install(|| {
            with_pair_if(false, |pair| {
                assert_eq!(pair.mode, PairMode::Inline);
                let here = std::thread::current().id();
                pair.join(
                    || (),
                    || {
                        assert_eq!(std::thread::current().id(), here);
                        caller.fetch_add(1, Ordering::Relaxed);
                    },
                );
            })
        });
        assert_eq!(caller.load(Ordering::Relaxed), 1);
    }

    #[test]
    fn the_spin_rule() {
        use Strategy::*;
        assert!(!spin_rule(Auto, 1, 16));
        assert!(spin_rule(Auto, 2, 2));
        assert!(!spin_rule(Auto, 2, 1), "oversubscribed");
        assert!(!spin_rule(Auto, 4, 2), "oversubscribed");
        assert!(spin_rule(Auto, 8, 16));
        assert!(spin_rule(Spin, 4, 2));
        assert!(!spin_rule(Spin, 1, 2));
        assert!(!spin_rule(Rayon, 2, 16));
        assert!(cores() >= 1);
    }

    #[test]
    fn even_parts_cover_the_slice_in_chunks() {
        for len in [0, 1, 7, 64, 100] {
            for parts in [1, 2, 3, 5] {
                for chunk in [1, 4, 64] {
                    let mut data = vec![0usize; len];
                    let p = PartitionedMut::even(&mut data, parts, chunk);
                    assert_eq!(p.parts(), parts);
                    let mut next = 0;
                    for k in 0..parts {
                        let mut part = p.claim(k);
                        let r = part.range();
                        assert_eq!(r.start, next);
                        assert!(r.start == len || r.start.is_multiple_of(chunk));
                        next = r.end;
                        part.slice().iter_mut().for_each(|v| *v = k + 1);
                    }
                    assert_eq!(next, len);
                    drop(p);
                    assert!(data.iter().all(|&v| v >= 1));
                }
            }
        }
    }

    #[test]
    fn owned_parts_write_only_their_groups() {
        // Groups of 3 elements bounded by every third entry of CSR-like offsets.
        let offsets: Vec<usize> = (0..=12).map(|r| 2 * r).collect(); // 4 groups of 3 rows
        let owner = [1u32, 0, 1, 0];
        let mut values = vec![0u32; 24];
        {
            let p = PartitionedMut::owned_groups(&mut values, &offsets, 3, &owner, 2);
            pool(2).install(|| {
                run_lockstep(2, true, |thread, _, _| {
                    let mut mine = p.claim(thread);
                    for g in 0..4 {
                        if mine.owns(g) {
                            mine.group(g).fill(10 + g as u32);
                        }
                    }
                })
            });
        }
        for g in 0..4 {
            assert!(values[6 * g..6 * g + 6].iter().all(|&v| v == 10 + g as u32));
        }
        let mut single = vec![0u8; 4];
        let p = PartitionedMut::owned(&mut single, &owner, 2);
        *p.claim(0).get(1) = 5;
        *p.claim(1).get(2) = 6;
        drop(p);
        assert_eq!(single, [0, 5, 6, 0]);
    }

    fn panics(f: impl FnOnce()) -> bool {
        std::panic::catch_unwind(AssertUnwindSafe(f)).is_err()
    }

    #[test]
    fn partition_misuse_panics() {
        let mut data = vec![0u8; 10];
        assert!(panics(|| drop(PartitionedMut::ranges(
            &mut data,
            &[0, 5, 4, 10]
        ))));
        assert!(panics(|| drop(PartitionedMut::ranges(
            &mut data,
            &[0, 5, 9]
        ))));
        assert!(panics(|| drop(PartitionedMut::ranges(&mut data, &[1, 10]))));
        assert!(panics(|| drop(PartitionedMut::owned(
            &mut data, &[0; 10], 0
        ))));
        assert!(panics(|| drop(PartitionedMut::owned(
            &mut data, &[0; 9], 1
        ))));
        let p = PartitionedMut::ranges(&mut data, &[0, 5, 10]);
        let first = p.claim(0);
        assert!(panics(|| drop(p.claim(0))), "claimed twice");
        assert!(panics(|| drop(p.view())), "viewed while claimed");
        assert!(panics(|| drop(p.claim(2))), "no such part");
        let mut second = p.claim(1);
        assert!(
            panics(|| {
                let _ = second.group(2);
            }),
            "not its element"
        );
        second.group(7)[0] = 1;
        drop((first, second));
        let view = p.view();
        assert!(panics(|| drop(p.claim(1))), "claimed while viewed");
        assert_eq!(view[7], 1);
        let again = p.view();
        assert_eq!(again.len(), 10);
        drop((view, again));
        drop(p.claim(1));
        let q = PartitionedMut::owned(&mut data, &[0, 1, 0, 1, 0, 1, 0, 1, 0, 1], 2);
        assert!(
            panics(|| {
                let _ = q.claim(0).range();
            }),
            "owned parts have no range"
        );
    }

    #[test]
    fn many_parts_spill_their_claim_bits() {
        let mut data = vec![0u16; 200];
        let p = PartitionedMut::even(&mut data, 130, 1);
        let claims: Vec<_> = (0..130).map(|k| p.claim(k)).collect();
        assert!(panics(|| drop(p.claim(129))));
        assert!(panics(|| drop(p.claim(64))));
        drop(claims);
        for k in 0..130 {
            p.claim(k).slice().iter_mut().for_each(|v| *v = k as u16);
        }
        drop(p);
        assert_eq!(data[199], 129);
    }

    /// A scatter over `particles` particles from colours of items given by their ends;
    /// each item's data is its own index.
    fn scatter<const K: usize>(
        particles: usize,
        colours: &[&[&[u32]]],
    ) -> Result<ColourScatter<usize, K>, ColouringError> {
        let mut b = ColourScatterBuilder::new(particles);
        let mut item = 0;
        for colour in colours {
            for ends in *colour {
                b.push(ends, item)?;
                item += 1;
            }
            b.end_colour();
        }
        Ok(b.finish())
    }

    #[test]
    fn a_bad_colouring_is_refused() {
        // Two items of colour 1 share particle 3.
        let err = scatter::<2>(6, &[&[&[0, 1], &[2, 3]], &[&[1, 2], &[3, 4], &[5, 3]]]);
        assert_eq!(
            err.unwrap_err(),
            ColouringError::SharedParticle {
                colour: 1,
                particle: 3,
                first: 3,
                second: 4
            }
        );
        // One item naming a particle twice.
        let err = scatter::<4>(6, &[&[&[0, 1, 2, 1]]]).unwrap_err();
        assert!(matches!(
            err,
            ColouringError::SharedParticle {
                particle: 1,
                first: 0,
                second: 0,
                ..
            }
        ));
        assert!(matches!(
            scatter::<2>(4, &[&[&[0, 4]]]).unwrap_err(),
            ColouringError::OutOfRange { particle: 4, .. }
        ));
        assert!(matches!(
            scatter::<2>(4, &[&[&[0, 1, 2]]]).unwrap_err(),
            ColouringError::Ends {
                ends: 3,
                max: 2,
                ..
            }
        ));
        assert!(matches!(
            scatter::<2>(4, &[&[&[]]]).unwrap_err(),
            ColouringError::Ends { ends: 0, .. }
        ));
        // A refused item leaves nothing behind: the builder goes on as if never pushed.
        let mut b = ColourScatterBuilder::<(), 2>::new(4);
        b.push(&[0, 1], ()).unwrap();
        assert!(b.push(&[2, 1], ()).is_err());
        b.push(&[2, 3], ()).unwrap();
        assert_eq!(b.finish().len(), 2);
        // The same particle in different colours, and an empty colour, are fine.
        let ok = scatter::<2>(3, &[&[&[0, 1]], &[], &[&[1, 2], &[0]]]).unwrap();
        assert_eq!(ok.colours(), 3);
        assert_eq!(ok.colour(1), 1..1);
        assert_eq!(ok.colour(2), 1..3);
        // Padding slots repeat the first end.
        assert_eq!(ok[2].ends(), &[0, 0]);
        assert_eq!(*ok[2], 2);
    }

    /// A colouring of a ring of `n` particles: colour 0 joins (2k, 2k + 1), colour 1
    /// joins (2k + 1, 2k + 2 mod n), so every particle is in one item of each colour and
    /// colour 1 reads what colour 0 wrote.
    fn ring(n: usize) -> ColourScatter<usize, 2> {
        let mut b = ColourScatterBuilder::new(n);
        let mut item = 0;
        for colour in 0..2 {
            for k in 0..n / 2 {
                let a = 2 * k + colour;
                b.push(&[a as u32, ((a + 1) % n) as u32], item).unwrap();
                item += 1;
            }
            b.end_colour();
        }
        b.finish()
    }

    /// The update of one ring item: a mix of both ends that depends on their order, so
    /// a missing barrier, a lost write or a second writer changes the result.
    fn mix(a: u64, b: u64, item: usize) -> (u64, u64) {
        let s = (a.wrapping_mul(31) ^ b.wrapping_add(item as u64)) % 1_000_003;
        (s, (s + 7 * a) % 1_000_003)
    }

    #[test]
    fn colour_sweeps_equal_a_serial_sweep_on_any_pool() {
        const N: usize = 200;
        const PASSES: usize = 30;
        let ring = ring(N);
        let mut serial: Vec<u64> = (0..N as u64).collect();
        for _ in 0..PASSES {
            for item in ring.iter() {
                let [i, j] = item.ends().map(|e| e as usize);
                (serial[i], serial[j]) = mix(serial[i], serial[j], **item);
            }
        }
        for threads in [1, 2, 3, 4] {
            for min_split in [1, 7, 1000] {
                let mut data: Vec<u64> = (0..N as u64).collect();
                // Which thread took each item, per pass: every item exactly once.
                let taken: Vec<AtomicUsize> =
                    (0..ring.len()).map(|_| AtomicUsize::new(0)).collect();
                let used = pool(threads).install(|| {
                    let used = ring.sweep_threads(min_split);
                    ring.sweeps(
                        &mut data,
                        PASSES,
                        used,
                        min_split,
                        |t, _| t,
                        |&mut t, share| {
                            assert_eq!(
                                share.range(),
                                ring.share(share.colour(), t, used, min_split)
                            );
                            for b in 0..share.items().len() {
                                let item = **share.items().get(b).expect("an item");
                                let mut ends = share.item(b);
                                let (x, y) = mix(ends.get(0), ends.get(1), item);
                                ends.set(0, x);
                                ends.set(1, y);
                                taken[item].fetch_add(1, Ordering::Relaxed);
                            }
                        },
                    );
                    used
                });
                assert_eq!(data, serial, "{threads} threads, split at {min_split}");
                assert!(taken.iter().all(|t| t.load(Ordering::Relaxed) == PASSES));
                let expected = threads.min((N / 2 / min_split).max(1));
                assert_eq!(used, expected, "{threads} threads, split at {min_split}");
            }
        }
    }

    #[test]
    fn two_threads_of_a_colour_write_only_their_particles() {
        // Record, per colour and particle, which thread wrote it: each particle of a
        // colour is written by the one thread whose share holds its item, and the
        // shares of a colour cover the colour and are disjoint.
        const N: usize = 64;
        let ring = ring(N);
        let mut data = vec![usize::MAX; N];
        let writers: Vec<Vec<AtomicUsize>> = (0..2)
            .map(|_| (0..N).map(|_| AtomicUsize::new(usize::MAX)).collect())
            .collect();
        pool(2).install(|| {
            ring.sweeps(
                &mut data,
                1,
                2,
                1,
                |t, _| t,
                |&mut t, share| {
                    let c = share.colour();
                    for b in 0..share.items().len() {
                        let mut ends = share.item(b);
                        for slot in 0..2 {
                            ends.set(slot, t);
                            let p = ends.index(slot);
                            let before = writers[c][p].swap(t, Ordering::Relaxed);
                            assert_eq!(before, usize::MAX, "particle {p} written twice");
                        }
                    }
                },
            )
        });
        for c in 0..2 {
            let items = ring.colour(c);
            for t in 0..2 {
                for k in ring.share(c, t, 2, 1) {
                    assert!(items.contains(&k));
                    for &p in ring[k].ends() {
                        assert_eq!(writers[c][p as usize].load(Ordering::Relaxed), t);
                    }
                }
            }
        }
        // Colour 1 ran last: its writers are in the data.
        let last: Vec<usize> = (0..N)
            .map(|p| writers[1][p].load(Ordering::Relaxed))
            .collect();
        assert_eq!(data, last);
        assert!(last.contains(&0) && last.contains(&1));
    }

    #[test]
    fn share_bounds_cut_per_item_data_like_the_shares() {
        let ring = ring(40);
        for threads in [1, 2, 3] {
            for min_split in [1, 4, 100] {
                let mut bounds = vec![99];
                ring.share_bounds(threads, min_split, &mut bounds);
                assert_eq!(bounds.len(), ring.colours() * threads + 1);
                assert_eq!(bounds[bounds.len() - 1], ring.len());
                for c in 0..ring.colours() {
                    for t in 0..threads {
                        let g = c * threads + t;
                        let share = ring.share(c, t, threads, min_split);
                        assert_eq!(bounds[g]..bounds[g + 1], share, "{threads} {min_split}");
                    }
                }
                // Per-item data through `owned_groups`: each thread writes its groups.
                let owner: Vec<u32> = (0..ring.colours() * threads)
                    .map(|g| (g % threads) as u32)
                    .collect();
                let mut per_item = vec![0usize; ring.len()];
                {
                    let p =
                        PartitionedMut::owned_groups(&mut per_item, &bounds, 1, &owner, threads);
                    pool(threads).install(|| {
                        ring.sweeps(
                            &mut [0u8; 40],
                            1,
                            threads,
                            min_split,
                            |t, _| p.claim(t),
                            |mine, share| {
                                let first = share.range().start;
                                for (k, v) in mine.group(share.index()).iter_mut().enumerate() {
                                    *v = first + k + 1;
                                }
                            },
                        )
                    });
                }
                assert_eq!(per_item, (1..=ring.len()).collect::<Vec<_>>());
            }
        }
    }

    #[test]
    fn a_sweep_refuses_data_of_another_length() {
        let ring = ring(8);
        assert!(panics(|| ring.sweeps(
            &mut [0u8; 7],
            1,
            1,
            1,
            |_, _| (),
            |_, _| ()
        )));
    }
}

//! Distribution of tasks: a dynamic master/worker over MPI. Rank 0 hands out tasks one at a time
//! to whichever worker reports back, longest expected task first; each worker holds at most
//! [`PREFETCH`] = 2 (the one it runs and the next), so it never idles waiting for the master
//! between tasks. Workers write each task's rows to the shared file themselves (independent
//! MPI-IO) and report back a small message. Rank 0 also runs
//! tasks on a local worker thread (that thread only computes; rank 0's main thread does all MPI
//! and HDF5 calls, so MPI_THREAD_FUNNELED suffices). With one rank (a singleton, no mpirun) the
//! same code path runs with no remote workers.
//!
//! Waiting never spins a core for long: Open MPI's blocking calls busy-poll, so every wait here
//! is a non-blocking probe, repeated in a tight loop for 1 ms after the master's last message
//! (more are usually microseconds away), then between sleeps that back off from 50 µs to 1 ms:
//! an idle master wakes about a thousand times a second (≈1 % of a core), a busy one hands out
//! far more than 2,000 tasks per second (`memsweep bench`). A worker waiting for the master's
//! reply (which comes at once unless the master is asleep: ≤ 1 ms) polls for up to 20 ms before
//! it sleeps (back-off up to 5 ms); a shorter window than the master's sleep plus its overshoot
//! lets both sides fall asleep on each other, measured at ~100 tasks/s instead of 10⁵–10⁶.
//!
//! Stopping (SIGTERM/SIGINT, `term` flag): the master hands out nothing more and RECALLs queued
//! tasks (handed back unstarted); after the grace period it sends ABORT to busy workers (and
//! aborts its local task), which stop at their next step and report `Interrupted`; then every
//! worker gets STOP and all ranks close the file.

use mpi::point_to_point::{Destination, MatchedReceiveVec, Source};
use mpi::topology::{Communicator, SimpleCommunicator};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

const TAG_READY: i32 = 1;
const TAG_RESULT: i32 = 2;
const TAG_TASK: i32 = 10;
const TAG_STOP: i32 = 11;
const TAG_ABORT: i32 = 12;
const TAG_RECALL: i32 = 13;

/// Tasks a remote worker holds at once: the one it runs plus queued ones, so that it never waits
/// for the master between tasks (throughput then does not hang on the round-trip latency).
pub const PREFETCH: usize = 2;

/// Yield-then-sleep waiting between non-blocking probes (module docs).
struct Waiter {
    last_active: Instant,
    backoff: Duration,
    spin: Duration,
    min: Duration,
    max: Duration,
}

impl Waiter {
    fn master() -> Waiter {
        Self::new(
            Duration::from_millis(1),
            Duration::from_micros(50),
            Duration::from_millis(1),
        )
    }
    fn worker() -> Waiter {
        Self::new(
            Duration::from_millis(20),
            Duration::from_micros(50),
            Duration::from_millis(5),
        )
    }
    fn new(spin: Duration, min: Duration, max: Duration) -> Waiter {
        Waiter {
            last_active: Instant::now(),
            backoff: min,
            spin,
            min,
            max,
        }
    }
    fn active(&mut self) {
        self.last_active = Instant::now();
        self.backoff = self.min;
    }
    fn wait(&mut self) {
        if self.last_active.elapsed() < self.spin {
            // Not yield_now: on a busy node sched_yield hands the core to any runnable process
            // for a whole time slice (milliseconds), which measured 130 tasks/s instead of 10⁵.
            std::hint::spin_loop();
        } else {
            std::thread::sleep(self.backoff);
            self.backoff = (self.backoff * 2).min(self.max);
        }
    }
}

/// How one task ended, as reported to the master.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Outcome {
    /// The task finished and its result is stored.
    Done,
    /// The task failed (its error is recorded in the file); the sweep goes on.
    Failed(String),
    /// Stopped by a stop request; the task stays unfinished.
    Interrupted,
    /// The rank could not store its result (I/O): the sweep must stop.
    Fatal(String),
    /// The rank could not store its result for want of disk space: the sweep must stop, and
    /// can resume once there is room.
    NoSpace(String),
    /// A queued task handed back unstarted (stop request); it stays pending.
    NotStarted,
}

/// A worker's report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The task's row in the file.
    pub row: usize,
    /// How it ended.
    pub outcome: Outcome,
    /// Wall time of its computation, in seconds (0 for a task handed back unstarted).
    pub wall_seconds: f64,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct Assignment {
    row: usize,
    attempt: u32,
}

/// The pure part of a task: runs on any thread. `check` is called regularly (every step) on the
/// computing thread; `abort` set means stop as soon as possible.
pub trait Compute: Sync + Send {
    /// What a computed task hands to [`Store::store`].
    type Output: Send + 'static;
    /// Computes the task of `row`, calling `check` regularly; stops early once `abort` is set.
    fn compute(&self, row: usize, abort: &AtomicBool, check: &dyn Fn()) -> Self::Output;
}

/// Storing results: only ever called on a rank's main thread.
pub trait Store<O> {
    /// Called before a task starts on this rank.
    fn start(&mut self, row: usize, attempt: u32);
    /// Stores the output and says how the task ended.
    fn store(&mut self, row: usize, attempt: u32, output: O, wall_seconds: f64) -> Outcome;
}

/// What the master knows about the work.
pub struct Plan {
    /// Rows to run, in hand-out order (longest first).
    pub queue: Vec<usize>,
    /// Attempt number to use for each row (indexed by row).
    pub attempt: Vec<u32>,
}

/// Master-side options.
pub struct MasterOptions<'a> {
    /// Run tasks on rank 0 too (a local worker thread).
    pub master_computes: bool,
    /// Stop request (signal).
    pub term: &'a AtomicBool,
    /// Seconds in-flight tasks may continue after a stop request before they are aborted.
    pub grace: Duration,
    /// Called for every finished report.
    pub on_report: &'a mut dyn FnMut(&Report),
    /// Called when draining begins on a stop request (not after a fatal error, which the
    /// caller reports from the tally).
    pub on_drain: &'a mut dyn FnMut(usize),
}

/// The master's tally.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tally {
    /// Tasks finished and stored.
    pub done: usize,
    /// Tasks that failed (their error recorded).
    pub failed: usize,
    /// Tasks stopped by a stop request (left unfinished).
    pub interrupted: usize,
    /// Rows never handed out (left in the queue by a stop).
    pub not_started: usize,
    /// The error of a rank that could not store a result (the latest), which stops the sweep.
    pub fatal: Option<String>,
    /// The fatal error was a full disk.
    pub no_space: bool,
    /// The sweep stopped on a stop request (not on a fatal error).
    pub stopped_by_request: bool,
}

struct LocalWorker<O> {
    tx: mpsc::Sender<Assignment>,
    rx: mpsc::Receiver<(Assignment, O, f64)>,
    abort: Arc<AtomicBool>,
    busy: Option<Assignment>,
    handle: Option<std::thread::JoinHandle<()>>,
}

fn spawn_local<C: Compute + 'static>(compute: Arc<C>) -> LocalWorker<C::Output> {
    let (tx, task_rx) = mpsc::channel::<Assignment>();
    let (res_tx, rx) = mpsc::channel();
    let abort = Arc::new(AtomicBool::new(false));
    let ab = Arc::clone(&abort);
    let handle = std::thread::Builder::new()
        .name("memsweep-local-worker".into())
        .spawn(move || {
            for a in task_rx {
                let t0 = Instant::now();
                let out = compute.compute(a.row, &ab, &|| {});
                if res_tx.send((a, out, t0.elapsed().as_secs_f64())).is_err() {
                    break;
                }
            }
        })
        .expect("spawn the local worker thread");
    LocalWorker {
        tx,
        rx,
        abort,
        busy: None,
        handle: Some(handle),
    }
}

fn encode<T: Serialize>(v: &T) -> Vec<u8> {
    postcard::to_allocvec(v).expect("scheduler messages serialize")
}

fn decode<'a, T: Deserialize<'a>>(b: &'a [u8]) -> T {
    postcard::from_bytes(b).expect("scheduler messages from memsweep ranks decode")
}

/// Runs the master on rank 0. Returns when every rank has been told to stop.
pub fn master<C: Compute + 'static, S: Store<C::Output>>(
    world: &SimpleCommunicator,
    plan: Plan,
    compute: Arc<C>,
    store: &mut S,
    opts: MasterOptions<'_>,
) -> Tally {
    let mut m = Master::new(world, plan, compute, store, opts);
    let mut waiter = Waiter::master();
    loop {
        m.start_drain_on_stop();
        m.abort_after_grace();
        let mut active = m.serve_remote();
        active |= m.serve_local();
        if m.all_stopped() {
            break;
        }
        if active {
            waiter.active();
        } else {
            waiter.wait();
        }
    }
    m.finish()
}

/// The rows still to hand out, in order, with each row's attempt number.
struct Queue {
    rows: VecDeque<usize>,
    attempt: Vec<u32>,
}

impl Queue {
    /// The next assignment, unless stopping (`stop`) or the queue is empty.
    fn next(&mut self, stop: bool) -> Option<Assignment> {
        if stop {
            None
        } else {
            self.rows.pop_front().map(|row| Assignment {
                row,
                attempt: self.attempt[row],
            })
        }
    }
}

/// The master's state, one [`master`] loop iteration at a time.
struct Master<'a, 'o, O, S> {
    world: &'a SimpleCommunicator,
    size: usize,
    queue: Queue,
    /// Per remote rank: the assignments it holds (running first), and whether it got STOP.
    held: Vec<VecDeque<Assignment>>,
    stopped: Vec<bool>,
    remote_stopped: usize,
    tally: Tally,
    local: Option<LocalWorker<O>>,
    draining: bool,
    drain_started: Instant,
    abort_sent: bool,
    store: &'a mut S,
    opts: MasterOptions<'o>,
}

impl<'a, 'o, O, S: Store<O>> Master<'a, 'o, O, S> {
    /// The state before the first message: nothing handed out; rank 0's local worker thread
    /// started if it computes (or is the only rank).
    fn new<C: Compute<Output = O> + 'static>(
        world: &'a SimpleCommunicator,
        plan: Plan,
        compute: Arc<C>,
        store: &'a mut S,
        opts: MasterOptions<'o>,
    ) -> Self {
        let size = world.size() as usize;
        let queue: VecDeque<usize> = plan.queue.into_iter().collect();
        let held: Vec<VecDeque<Assignment>> = vec![VecDeque::new(); size];
        let mut stopped = vec![false; size];
        stopped[0] = true;
        let local = if opts.master_computes || size == 1 {
            Some(spawn_local(compute))
        } else {
            None
        };
        Master {
            world,
            size,
            queue: Queue {
                rows: queue,
                attempt: plan.attempt,
            },
            held,
            stopped,
            remote_stopped: 0,
            tally: Tally::default(),
            local,
            draining: false,
            drain_started: Instant::now(),
            abort_sent: false,
            store,
            opts,
        }
    }

    /// Counts a finished report and passes it on (`on_report`).
    fn record(&mut self, rep: &Report) {
        match &rep.outcome {
            Outcome::Done => self.tally.done += 1,
            Outcome::Failed(_) => self.tally.failed += 1,
            Outcome::Interrupted => self.tally.interrupted += 1,
            Outcome::NotStarted => self.tally.not_started += 1,
            Outcome::Fatal(m) => self.tally.fatal = Some(m.clone()),
            Outcome::NoSpace(m) => {
                self.tally.fatal = Some(m.clone());
                self.tally.no_space = true;
            }
        }
        (self.opts.on_report)(rep);
    }

    /// Whether to hand out nothing more: draining, a stop request, or a fatal error.
    fn stopping(&self) -> bool {
        self.draining || self.opts.term.load(Ordering::Relaxed) || self.tally.fatal.is_some()
    }

    /// On a stop request or a fatal error: starts draining and RECALLs the queued (unstarted)
    /// tasks of every remote worker.
    fn start_drain_on_stop(&mut self) {
        let stop_now = self.opts.term.load(Ordering::Relaxed) || self.tally.fatal.is_some();
        if stop_now && !self.draining {
            self.draining = true;
            self.drain_started = Instant::now();
            self.tally.stopped_by_request = self.tally.fatal.is_none();
            // Queued (unstarted) tasks come back at once; running ones get the grace period.
            for (r, h) in self.held.iter().enumerate() {
                if h.len() > 1 {
                    self.world
                        .process_at_rank(r as i32)
                        .send_with_tag(&[0u8][..], TAG_RECALL);
                }
            }
            if self.tally.stopped_by_request {
                (self.opts.on_drain)(
                    self.held.iter().filter(|h| !h.is_empty()).count()
                        + self.local.as_ref().map_or(0, |l| l.busy.is_some() as usize),
                );
            }
        }
    }

    /// Once the grace period is over (at once after a fatal error): ABORT to every busy remote
    /// worker and to the local task.
    fn abort_after_grace(&mut self) {
        if self.draining
            && !self.abort_sent
            && (self.drain_started.elapsed() >= self.opts.grace || self.tally.fatal.is_some())
        {
            for (r, h) in self.held.iter().enumerate() {
                if !h.is_empty() {
                    self.world
                        .process_at_rank(r as i32)
                        .send_with_tag(&[0u8][..], TAG_ABORT);
                }
            }
            if let Some(l) = &self.local {
                l.abort.store(true, Ordering::Relaxed);
            }
            self.abort_sent = true;
        }
    }

    /// Handles every pending remote message: READY, or RESULT (which also means ready for
    /// more). Returns whether there was any.
    fn serve_remote(&mut self) -> bool {
        let mut active = false;
        while let Some((msg, status)) = self.world.any_process().immediate_matched_probe() {
            active = true;
            let src = status.source_rank() as usize;
            let (bytes, _) = (msg, status).matched_receive_vec::<u8>();
            if status.tag() == TAG_RESULT {
                self.take_result(src, decode(&bytes));
            }
            self.refill(src);
        }
        active
    }

    /// A remote worker's report: the row is no longer held there; counted and passed on.
    fn take_result(&mut self, src: usize, rep: Report) {
        if let Some(k) = self.held[src].iter().position(|a| a.row == rep.row) {
            self.held[src].remove(k);
        }
        if rep.outcome == Outcome::Interrupted && !self.draining {
            // A worker stopped on its own signal: stop the whole sweep.
            self.opts.term.store(true, Ordering::Relaxed);
        }
        self.record(&rep);
    }

    /// Tops remote rank `src` up to [`PREFETCH`] tasks; sends STOP once it holds none and none
    /// are left to give it.
    fn refill(&mut self, src: usize) {
        let stop = self.stopping();
        while self.held[src].len() < PREFETCH {
            match self.queue.next(stop) {
                Some(a) => {
                    self.world
                        .process_at_rank(src as i32)
                        .send_with_tag(&encode(&a)[..], TAG_TASK);
                    self.held[src].push_back(a);
                }
                None => break,
            }
        }
        if self.held[src].is_empty() && !self.stopped[src] {
            self.world
                .process_at_rank(src as i32)
                .send_with_tag(&[0u8][..], TAG_STOP);
            self.stopped[src] = true;
            self.remote_stopped += 1;
        }
    }

    /// The local worker: stores its finished task, then hands it the next one. Returns whether
    /// anything happened.
    fn serve_local(&mut self) -> bool {
        let mut active = false;
        let Some(l) = self.local.as_mut() else {
            return false;
        };
        if let Ok((a, out, wall)) = l.rx.try_recv() {
            active = true;
            l.busy = None;
            let outcome = self.store.store(a.row, a.attempt, out, wall);
            if outcome == Outcome::Interrupted && !self.draining {
                self.opts.term.store(true, Ordering::Relaxed);
            }
            self.record(&Report {
                row: a.row,
                outcome,
                wall_seconds: wall,
            });
        }
        let stop = self.stopping();
        let l = self.local.as_mut().expect("the local worker exists");
        if l.busy.is_none() {
            if let Some(a) = self.queue.next(stop) {
                self.store.start(a.row, a.attempt);
                l.busy = Some(a);
                l.tx.send(a).expect("local worker alive");
                active = true;
            }
        }
        active
    }

    /// Whether the loop is over: every remote rank got STOP, the local worker is idle, and
    /// nothing is left to hand out (or draining).
    fn all_stopped(&self) -> bool {
        let local_idle = self.local.as_ref().is_none_or(|l| l.busy.is_none());
        let nothing_left = self.queue.rows.is_empty() || self.draining;
        self.remote_stopped == self.size - 1 && local_idle && nothing_left
    }

    /// Joins the local worker thread; the rows never handed out count as not started.
    fn finish(mut self) -> Tally {
        if let Some(mut l) = self.local.take() {
            drop(l.tx);
            if let Some(h) = l.handle.take() {
                let _ = h.join();
            }
        }
        self.tally.not_started += self.queue.rows.len();
        self.tally
    }
}

/// Runs a worker (rank ≥ 1) until the master says STOP. It holds up to [`PREFETCH`] tasks and
/// runs them in order; a RECALL (stop request) or ABORT hands the queued ones back unstarted.
pub fn worker<C: Compute, S: Store<C::Output>>(
    world: &SimpleCommunicator,
    compute: &C,
    store: &mut S,
    term: &AtomicBool,
    grace: Duration,
) {
    let master = world.process_at_rank(0);
    master.send_with_tag(&[0u8][..], TAG_READY);
    let abort = AtomicBool::new(false);
    let mut waiter = Waiter::worker();
    let mut inbox: VecDeque<Assignment> = VecDeque::new();
    let mut stop = false;
    let give_back = |inbox: &mut VecDeque<Assignment>| {
        for a in inbox.drain(..) {
            let rep = Report {
                row: a.row,
                outcome: Outcome::NotStarted,
                wall_seconds: 0.0,
            };
            master.send_with_tag(&encode(&rep)[..], TAG_RESULT);
        }
    };
    loop {
        while let Some((msg, status)) = master.immediate_matched_probe() {
            let (bytes, _) = (msg, status).matched_receive_vec::<u8>();
            match status.tag() {
                TAG_TASK => inbox.push_back(decode(&bytes)),
                TAG_RECALL | TAG_ABORT => give_back(&mut inbox),
                TAG_STOP => stop = true,
                _ => {}
            }
        }
        let Some(a) = inbox.pop_front() else {
            if stop {
                return;
            }
            waiter.wait();
            continue;
        };
        abort.store(false, Ordering::Relaxed);
        store.start(a.row, a.attempt);
        let t0 = Instant::now();
        let check = || {
            if master.immediate_probe_with_tag(TAG_ABORT).is_some() {
                abort.store(true, Ordering::Relaxed);
            }
        };
        // Own signal: abort after the grace period (the master, told by mpirun/srun too,
        // normally sends ABORT itself).
        let wrapped = TermWatch {
            term,
            grace,
            abort: &abort,
            since: std::cell::Cell::new(None),
        };
        let out = compute.compute(a.row, &abort, &|| {
            check();
            wrapped.poll();
        });
        let wall = t0.elapsed().as_secs_f64();
        let outcome = store.store(a.row, a.attempt, out, wall);
        let interrupted = outcome == Outcome::Interrupted;
        master.send_with_tag(
            &encode(&Report {
                row: a.row,
                outcome,
                wall_seconds: wall,
            })[..],
            TAG_RESULT,
        );
        if interrupted {
            // Stopping: the queued tasks go back unstarted.
            give_back(&mut inbox);
        }
        // A reply (more work or STOP) is on its way: poll closely.
        waiter.active();
    }
}

/// Turns a local stop request into an abort after the grace period.
struct TermWatch<'a> {
    term: &'a AtomicBool,
    grace: Duration,
    abort: &'a AtomicBool,
    since: std::cell::Cell<Option<Instant>>,
}

impl TermWatch<'_> {
    fn poll(&self) {
        if self.term.load(Ordering::Relaxed) {
            let since = self.since.get().unwrap_or_else(Instant::now);
            self.since.set(Some(since));
            if since.elapsed() >= self.grace {
                self.abort.store(true, Ordering::Relaxed);
            }
        }
    }
}

/// A task that does nothing (scheduler throughput).
struct Noop;

impl Compute for Noop {
    type Output = ();
    fn compute(&self, _row: usize, _abort: &AtomicBool, check: &dyn Fn()) {
        check();
    }
}

struct NoStore;

impl Store<()> for NoStore {
    fn start(&mut self, _row: usize, _attempt: u32) {}
    fn store(&mut self, _row: usize, _attempt: u32, _output: (), _wall: f64) -> Outcome {
        Outcome::Done
    }
}

/// Master throughput with trivial tasks on the current MPI world (run under mpirun for remote
/// workers; rank 0 then only schedules). Returns tasks per second on rank 0 (0 elsewhere).
pub fn throughput_on(world: &SimpleCommunicator, tasks: usize) -> f64 {
    let term = AtomicBool::new(false);
    let plan = Plan {
        queue: (0..tasks).collect(),
        attempt: vec![1; tasks],
    };
    if world.rank() == 0 {
        let t0 = Instant::now();
        let mut on_report = |_: &Report| {};
        let mut on_drain = |_: usize| {};
        let tally = master(
            world,
            plan,
            Arc::new(Noop),
            &mut NoStore,
            MasterOptions {
                master_computes: world.size() == 1,
                term: &term,
                grace: Duration::ZERO,
                on_report: &mut on_report,
                on_drain: &mut on_drain,
            },
        );
        assert_eq!(tally.done, tasks, "every trivial task reported");
        tasks as f64 / t0.elapsed().as_secs_f64()
    } else {
        worker(world, &Noop, &mut NoStore, &term, Duration::ZERO);
        0.0
    }
}

/// [`throughput_on`] in this process (initializes MPI as a singleton).
pub fn throughput(tasks: usize, _dir: &std::path::Path) -> f64 {
    match mpi::initialize_with_threading(mpi::Threading::Funneled) {
        Some((universe, _)) => throughput_on(&universe.world(), tasks),
        None => f64::NAN,
    }
}

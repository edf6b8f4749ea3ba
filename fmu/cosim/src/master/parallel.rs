//! Parallel Jacobi: components split into groups of about equal step cost, one thread a group,
//! two barriers a step (inputs from the store, then steps and outputs into each group's own
//! ranges of the store).
use super::runtime::{termination, Failure, Runtime};
use super::stepper::{set_inputs, step};
use super::{Looping, Stop, Store};
use crate::error::Error;
use crate::import::CallError;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

/// Sync cost of one parallel Jacobi step (two barrier crossings), a conservative estimate.
const PARALLEL_SYNC_COST: Duration = Duration::from_micros(20);

/// Groups for `threads` threads (0: one per core), from the doStep costs measured so far, if
/// threads were asked for or are estimated to save a fifth of the step time.
pub(super) fn groups_if_it_pays(
    runtimes: &[Runtime],
    looping: &Looping,
    threads: usize,
) -> Option<Vec<Vec<usize>>> {
    let available = std::thread::available_parallelism().map_or(1, |n| n.get());
    let groups = if threads > 1 { threads } else { available }.min(runtimes.len());
    let seconds_per_tick = looping.seconds_per_tick();
    let costs: Vec<Duration> = runtimes
        .iter()
        .map(|r| {
            Duration::from_secs_f64(r.step_ticks as f64 * seconds_per_tick)
                / (looping.completed.max(1) as u32)
        })
        .collect();
    let groups = partition(&costs, groups);
    let serial: Duration = costs.iter().sum();
    let parallel_estimate = groups
        .iter()
        .map(|g| g.iter().map(|&i| costs[i]).sum::<Duration>())
        .max()
        .unwrap_or_default()
        + PARALLEL_SYNC_COST;
    let pays = threads > 1 || parallel_estimate * 5 < serial * 4;
    (pays && groups.len() > 1).then_some(groups)
}

/// Steps the rest of the run on one thread per group; the calling thread steps the first group
/// and records.
pub(super) fn run(
    runtimes: &mut [Runtime],
    store: &mut Store,
    looping: &mut Looping,
    groups: &[Vec<usize>],
) -> Result<(), Stop> {
    let shared = SharedStore {
        reals: store.reals.as_mut_ptr(),
        reals_len: store.reals.len(),
        ints: store.ints.as_mut_ptr(),
        ints_len: store.ints.len(),
    };
    let barrier = StepBarrier::new(groups.len());
    let stop = AtomicBool::new(false);
    let failure: Mutex<Option<Failure>> = Mutex::new(None);
    let mut assigned: Vec<Vec<&mut Runtime>> = (0..groups.len()).map(|_| Vec::new()).collect();
    for (i, rt) in runtimes.iter_mut().enumerate() {
        let g = groups
            .iter()
            .position(|g| g.contains(&i))
            .expect("every component is in a group");
        assigned[g].push(rt);
    }
    let mut main_group = assigned.remove(0);
    let (first, steps, grid, clock) = (
        looping.completed,
        looping.grid.steps,
        looping.grid,
        looping.clock,
    );
    // One step of a group: inputs from the store, barrier, steps and outputs into the group's
    // own ranges, barrier. False once any thread failed or a component ended the run.
    let work = |group: &mut Vec<&mut Runtime>, k: u64| -> bool {
        // A panic below must not leave the other threads waiting at a barrier forever.
        let _poison = PoisonOnPanic(&barrier);
        let (t, dt) = grid.step(k);
        // SAFETY: phase 1, every thread only reads the store.
        let (r, n) = unsafe { shared.read() };
        let mut result = set_inputs(group.iter_mut().map(|rt| &mut **rt), r, n, t);
        if !barrier.wait() {
            return false;
        }
        if result.is_ok() && !stop.load(Ordering::Acquire) {
            result = step(group.iter_mut().map(|rt| &mut **rt), clock, (t, dt), |rt| {
                // SAFETY: phase 2: each thread writes only the ranges of its own components
                // and nobody reads until the next barrier.
                let read = unsafe { shared.write_outputs(rt) };
                if rt.terminated_at.is_some() {
                    stop.store(true, Ordering::Release);
                }
                read
            });
        }
        if let Err(f) = result {
            let mut slot = failure.lock().unwrap_or_else(|p| p.into_inner());
            if slot.is_none() {
                *slot = Some(f);
            }
            stop.store(true, Ordering::Release);
        }
        barrier.wait() && !stop.load(Ordering::Acquire)
    };
    let mut record_error: Option<Error> = None;
    let scoped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        std::thread::scope(|scope| {
            for mut group in assigned {
                let work = &work;
                scope.spawn(move || {
                    for k in first..steps {
                        if !work(&mut group, k) {
                            break;
                        }
                    }
                });
            }
            for k in first..steps {
                if !work(&mut main_group, k) {
                    break;
                }
                // SAFETY: between the second barrier and the next step's first barrier the
                // other threads only read the store.
                let (r, n) = unsafe { shared.read() };
                let result = looping.recorder.record(grid.time(k + 1), r, n, &[]);
                looping.completed = k + 1;
                if let Err(e) = result {
                    record_error = Some(e);
                    stop.store(true, Ordering::Release);
                    // Let the others see `stop` at their next barrier pair.
                    if k + 1 < steps {
                        work(&mut main_group, k + 1);
                    }
                    break;
                }
                looping.progress.update(looping.completed);
            }
        });
    }));
    if let Err(panic) = scoped {
        let what = panic
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic".into());
        return Err(Stop::Error(Error(format!(
            "internal error in cosim's parallel stepping after t = {} s ({what}); the {} \
             completed steps are in the results",
            grid.time(looping.completed),
            looping.completed
        ))));
    }
    if let Some(e) = record_error {
        return Err(Stop::Error(e));
    }
    if let Some(f) = failure.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(Stop::Call(f));
    }
    if let Some((_, time)) = termination(runtimes) {
        // The step that ended the run was read into the store but not yet recorded.
        looping
            .recorder
            .record(time, &store.reals, &store.ints, &store.strings)?;
        looping.completed += 1;
    }
    Ok(())
}

/// Splits components into `groups` sets with about equal step cost (longest first).
pub(super) fn partition(costs: &[Duration], groups: usize) -> Vec<Vec<usize>> {
    let mut order: Vec<usize> = (0..costs.len()).collect();
    order.sort_by(|&a, &b| costs[b].cmp(&costs[a]));
    let mut sets = vec![Vec::new(); groups];
    let mut load = vec![Duration::ZERO; groups];
    for i in order {
        // Ties (e.g. no timings yet) go to the group with fewer components.
        let g = (0..groups)
            .min_by_key(|&g| (load[g], sets[g].len()))
            .unwrap_or(0);
        sets[g].push(i);
        load[g] += costs[i];
    }
    sets.retain(|s| !s.is_empty());
    for s in &mut sets {
        s.sort_unstable();
    }
    sets
}

/// Shared store for the parallel Jacobi loop; phases separated by barriers make access safe.
pub(super) struct SharedStore {
    reals: *mut f64,
    reals_len: usize,
    ints: *mut i32,
    ints_len: usize,
}
// SAFETY: access is coordinated by barriers (see `run`).
unsafe impl Sync for SharedStore {}

impl SharedStore {
    /// SAFETY: no thread may write the store while the returned slices live.
    unsafe fn read(&self) -> (&[f64], &[i32]) {
        (
            std::slice::from_raw_parts(self.reals, self.reals_len),
            std::slice::from_raw_parts(self.ints, self.ints_len),
        )
    }
    /// Reads a component's outputs into its own ranges of the store. Each thread makes mutable
    /// slices of only the ranges of the components it owns, which are disjoint, so no two
    /// threads ever hold overlapping references.
    ///
    /// SAFETY: `rt` is owned by the calling thread, its ranges lie within the store (as `build`
    /// lays them out), and no thread reads the store meanwhile (phase 2 of a parallel step).
    unsafe fn write_outputs(&self, rt: &mut Runtime) -> std::result::Result<(), CallError> {
        let (real_range, int_range, bool_range) = (
            rt.real_range.clone(),
            rt.int_range.clone(),
            rt.bool_range.clone(),
        );
        debug_assert!(real_range.end <= self.reals_len);
        debug_assert!(int_range.end <= self.ints_len && bool_range.end <= self.ints_len);
        let reals =
            std::slice::from_raw_parts_mut(self.reals.add(real_range.start), real_range.len());
        let ints = std::slice::from_raw_parts_mut(self.ints.add(int_range.start), int_range.len());
        let bools =
            std::slice::from_raw_parts_mut(self.ints.add(bool_range.start), bool_range.len());
        rt.get_outputs_into(reals, ints, bools)
    }
}

/// A barrier for the parallel Jacobi step that a panicking thread poisons: the threads waiting
/// at it then return `false` instead of waiting forever (std's `Barrier` cannot be poisoned).
struct StepBarrier {
    threads: usize,
    state: Mutex<BarrierState>,
    released: Condvar,
}

struct BarrierState {
    arrived: usize,
    generation: u64,
    poisoned: bool,
}

impl StepBarrier {
    fn new(threads: usize) -> Self {
        Self {
            threads,
            state: Mutex::new(BarrierState {
                arrived: 0,
                generation: 0,
                poisoned: false,
            }),
            released: Condvar::new(),
        }
    }

    /// Blocks until all threads arrived; `false` if the barrier is poisoned.
    fn wait(&self) -> bool {
        let mut state = self.state.lock().unwrap_or_else(|p| p.into_inner());
        if state.poisoned {
            return false;
        }
        let generation = state.generation;
        state.arrived += 1;
        if state.arrived == self.threads {
            state.arrived = 0;
            state.generation += 1;
            self.released.notify_all();
            return true;
        }
        while state.generation == generation && !state.poisoned {
            state = self.released.wait(state).unwrap_or_else(|p| p.into_inner());
        }
        !state.poisoned
    }

    fn poison(&self) {
        let mut state = self.state.lock().unwrap_or_else(|p| p.into_inner());
        state.poisoned = true;
        self.released.notify_all();
    }
}

/// Poisons its barrier when dropped during a panic.
struct PoisonOnPanic<'a>(&'a StepBarrier);

impl Drop for PoisonOnPanic<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.poison();
        }
    }
}

#[cfg(test)]
mod barrier_tests {
    use super::*;

    #[test]
    fn a_panicking_thread_releases_the_others() {
        let barrier = StepBarrier::new(3);
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            std::thread::scope(|scope| {
                for _ in 0..2 {
                    scope.spawn(|| {
                        let mut rounds = 0;
                        while barrier.wait() {
                            rounds += 1;
                        }
                        rounds
                    });
                }
                let _poison = PoisonOnPanic(&barrier);
                assert!(barrier.wait());
                assert!(barrier.wait());
                panic!("a bug in a stepping thread");
            })
        }));
        assert!(
            result.is_err(),
            "the panic reaches the caller instead of a hang"
        );
        assert!(!barrier.wait());
    }
}

//! One stepper per algorithm behind one interface, and the Jacobi kernel that the sequential and
//! parallel Jacobi steppers (and Gauss-Seidel, one component at a time) share:
//! phase 1 sets a group's inputs from the store, phase 2 steps each component of the group and
//! reads its outputs.
use super::clock::StepClock;
use super::runtime::{termination, Failure, Runtime};
use super::{parallel, Algorithm, Looping, Settings, Stop, Store};
use crate::import::CallError;
use crate::system::System;

/// Steps a run from `looping.completed` to the grid's end, or until a component ends it.
pub(super) trait Stepper {
    /// Returns the number of threads it stepped with.
    fn run(
        &self,
        runtimes: &mut [Runtime],
        store: &mut Store,
        looping: &mut Looping,
    ) -> Result<usize, Stop>;
}

/// The stepper of the run's algorithm.
pub(super) fn for_run<'a>(
    system: &'a System,
    settings: &Settings,
    components: usize,
    strings: usize,
) -> Box<dyn Stepper + 'a> {
    match settings.algorithm {
        Algorithm::GaussSeidel => Box::new(GaussSeidel {
            order: &system.gauss_seidel_order,
        }),
        Algorithm::Jacobi => {
            let available = std::thread::available_parallelism().map_or(1, |n| n.get());
            // String outputs are read only by the sequential loops.
            let parallel = components > 1
                && strings == 0
                && (settings.threads > 1 || (settings.threads == 0 && available > 1));
            Box::new(Jacobi {
                threads: settings.threads,
                parallel,
            })
        }
    }
}

/// Phase 1 of a Jacobi step at t: each component of `group` takes its inputs from the store.
#[inline]
pub(super) fn set_inputs<'r>(
    group: impl Iterator<Item = &'r mut Runtime>,
    reals: &[f64],
    ints: &[i32],
    t: f64,
) -> Result<(), Failure> {
    for rt in group {
        if let Err(error) = rt.set_inputs(reals, ints, t, true) {
            return Err(Failure {
                component: rt.index,
                time: t,
                phase: "setting inputs",
                error,
            });
        }
    }
    Ok(())
}

/// Phase 2: each component of `group` steps from t by dt, then `read` takes its outputs.
#[inline]
pub(super) fn step<'r>(
    group: impl Iterator<Item = &'r mut Runtime>,
    clock: StepClock,
    (t, dt): (f64, f64),
    mut read: impl FnMut(&mut Runtime) -> Result<(), CallError>,
) -> Result<(), Failure> {
    for rt in group {
        if let Err(error) = rt.timed_step(clock, t, dt) {
            return Err(Failure {
                component: rt.index,
                time: t,
                phase: "fmi2DoStep",
                error,
            });
        }
        if let Err(error) = read(rt) {
            return Err(Failure {
                component: rt.index,
                time: t + dt,
                phase: "reading outputs",
                error,
            });
        }
    }
    Ok(())
}

/// Both phases for `group` at (t, dt) through the store: its inputs from the store, then each
/// component's step with its outputs (strings too) into the store.
fn set_inputs_and_step(
    group: &mut [Runtime],
    store: &mut Store,
    clock: StepClock,
    (t, dt): (f64, f64),
) -> Result<(), Failure> {
    set_inputs(group.iter_mut(), &store.reals, &store.ints, t)?;
    let Store {
        reals,
        ints,
        strings,
    } = store;
    step(group.iter_mut(), clock, (t, dt), |rt| {
        rt.get_outputs(reals, ints, strings)
    })
}

/// Components one after another in the connection graph's order, each from the newest outputs.
struct GaussSeidel<'a> {
    order: &'a [usize],
}

impl Stepper for GaussSeidel<'_> {
    fn run(
        &self,
        runtimes: &mut [Runtime],
        store: &mut Store,
        looping: &mut Looping,
    ) -> Result<usize, Stop> {
        for k in looping.completed..looping.grid.steps {
            let (t, dt) = looping.grid.step(k);
            for &i in self.order {
                set_inputs_and_step(
                    std::slice::from_mut(&mut runtimes[i]),
                    store,
                    looping.clock,
                    (t, dt),
                )?;
            }
            if !looping.after_step(k, runtimes, store)? {
                break;
            }
        }
        Ok(1)
    }
}

/// Steps measured sequentially before parallel Jacobi decides whether it pays.
const PROBE_STEPS: u64 = 20;

/// Every component from the outputs of the previous communication point (libcosim's semantics);
/// in parallel threads when that pays (or is asked for).
struct Jacobi {
    /// 0: decide from the measured step costs; 1: sequential; N: N threads.
    threads: usize,
    /// Whether threads may be used at all.
    parallel: bool,
}

impl Jacobi {
    fn sequential(
        runtimes: &mut [Runtime],
        store: &mut Store,
        looping: &mut Looping,
        until: u64,
    ) -> Result<(), Stop> {
        for k in looping.completed..until {
            let (t, dt) = looping.grid.step(k);
            set_inputs_and_step(runtimes, store, looping.clock, (t, dt))?;
            if !looping.after_step(k, runtimes, store)? {
                break;
            }
        }
        Ok(())
    }
}

impl Stepper for Jacobi {
    fn run(
        &self,
        runtimes: &mut [Runtime],
        store: &mut Store,
        looping: &mut Looping,
    ) -> Result<usize, Stop> {
        let steps = looping.grid.steps;
        if !self.parallel {
            Self::sequential(runtimes, store, looping, steps)?;
            return Ok(1);
        }
        let probe = if self.threads == 0 { PROBE_STEPS } else { 0 };
        Self::sequential(runtimes, store, looping, probe.min(steps))?;
        if looping.completed == steps || termination(runtimes).is_some() {
            return Ok(1);
        }
        match parallel::groups_if_it_pays(runtimes, looping, self.threads) {
            Some(groups) => {
                let threads = groups.len();
                parallel::run(runtimes, store, looping, &groups)?;
                Ok(threads)
            }
            None => {
                Self::sequential(runtimes, store, looping, steps)?;
                Ok(1)
            }
        }
    }
}

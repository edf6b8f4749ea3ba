//! The fixed-step master: a run is built (`layout`), initialized (`init`), stepped by one
//! stepper per algorithm (`stepper`, with the parallel machinery in `parallel`), recorded
//! (`record`) and summed up (`summary`); `clock` holds the communication grid and the doStep
//! clock, `runtime` one component's tables and calls.
//!
//! Values travel through one flat store: each component's outputs that are connected or recorded
//! own a contiguous range of `reals` (or `ints`, for Integer and Boolean; `strings` for recorded
//! Strings), filled by one batched fmi2GetReal/GetInteger/GetBoolean per component; each
//! component's connected inputs are a list of (store slot, scale, offset) gathered into a scratch
//! buffer and set with one batched fmi2SetX. All tables are built before the first step, so the
//! step loop does not allocate.
mod clock;
mod init;
mod layout;
mod parallel;
mod record;
mod runtime;
mod stepper;
mod summary;

pub use clock::Grid;
pub use summary::{ComponentTiming, Summary};

use crate::error::{Error, Result};
use crate::input_file::InputFile;
use crate::system::System;
use record::Recorder;
use runtime::{describe_failure, termination, Failure, Runtime};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Algorithm {
    /// All components step from the outputs of the previous communication point (like libcosim).
    Jacobi,
    /// Components step one after another in connection order, each using the newest outputs.
    GaussSeidel,
}

impl Algorithm {
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Jacobi => "jacobi",
            Algorithm::GaussSeidel => "gauss-seidel",
        }
    }
}

/// How to run, apart from the experiment's times.
#[derive(Debug, Clone)]
pub struct Settings {
    pub algorithm: Algorithm,
    /// `Component.variable` names (a single FMU's own names); empty records every output.
    pub record: Vec<String>,
    /// Time-varying inputs (see [`crate::input_file`]).
    pub input_file: Option<Arc<InputFile>>,
    pub output: Option<PathBuf>,
    /// Keep recorded values in memory (for plotting and the Python package).
    pub keep_results: bool,
    /// 0: decide from measured step costs; 1: sequential; N: N threads (Jacobi only).
    pub threads: usize,
    pub fmu_logging: bool,
    pub progress: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            algorithm: Algorithm::Jacobi,
            record: Vec::new(),
            input_file: None,
            output: None,
            keep_results: false,
            threads: 0,
            fmu_logging: false,
            progress: false,
        }
    }
}

pub struct RunOptions {
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
    pub settings: Settings,
}

/// What ends a step loop early: a failed FMU call, or an error of cosim's own (writing results).
enum Stop {
    Call(Failure),
    Error(Error),
}

impl From<Error> for Stop {
    fn from(e: Error) -> Self {
        Stop::Error(e)
    }
}

impl From<Failure> for Stop {
    fn from(f: Failure) -> Self {
        Stop::Call(f)
    }
}

/// The progress bar, shown once a run has taken a second.
struct Progress {
    bar: indicatif::ProgressBar,
    enabled: bool,
    shown: bool,
    begin: Instant,
}

impl Progress {
    fn new(steps: u64, enabled: bool) -> Self {
        Progress {
            bar: indicatif::ProgressBar::with_draw_target(
                Some(steps),
                indicatif::ProgressDrawTarget::hidden(),
            ),
            enabled,
            shown: false,
            begin: Instant::now(),
        }
    }

    #[inline]
    fn update(&mut self, completed: u64) {
        if completed & 1023 == 0 && self.enabled {
            if !self.shown && self.begin.elapsed() > Duration::from_secs(1) {
                self.bar
                    .set_draw_target(indicatif::ProgressDrawTarget::stderr());
                self.shown = true;
            }
            self.bar.set_position(completed);
        }
    }
}

/// The flat value store (see the module docs).
struct Store {
    reals: Vec<f64>,
    ints: Vec<i32>,
    strings: Vec<String>,
}

/// What the steppers share besides the runtimes and the store: the grid, the clock, recording
/// and progress.
struct Looping {
    grid: Grid,
    clock: clock::StepClock,
    recorder: Recorder,
    progress: Progress,
    /// Steps done and recorded.
    completed: u64,
    /// When the step loop began, by `Instant` and by `clock`.
    begin: Instant,
    begin_ticks: u64,
}

impl Looping {
    /// Marks the step loop's beginning.
    fn start(&mut self) {
        self.begin = Instant::now();
        self.begin_ticks = self.clock.ticks();
    }

    /// Seconds per tick of `clock`, measured over the step loop so far.
    fn seconds_per_tick(&self) -> f64 {
        self.clock.calibrate(
            self.clock.ticks().wrapping_sub(self.begin_ticks),
            self.begin.elapsed(),
        )
    }

    /// Records the row after step k (at the time a component that asked to end the run reached,
    /// if one did); false when the run ends there.
    #[inline]
    fn after_step(&mut self, k: u64, runtimes: &[Runtime], store: &Store) -> Result<bool> {
        let end = termination(runtimes);
        let time = end.map_or_else(|| self.grid.time(k + 1), |(_, t)| t);
        self.recorder
            .record(time, &store.reals, &store.ints, &store.strings)?;
        self.completed = k + 1;
        self.progress.update(self.completed);
        Ok(end.is_none())
    }
}

pub fn run(system: &System, options: &RunOptions) -> Result<Summary> {
    let wall_begin = Instant::now();
    let grid = Grid::for_system(system, options)?;
    let built = layout::build(system, options)?;
    let mut runtimes = built.runtimes;
    let mut store = Store {
        reals: vec![0.0; built.sizes[0]],
        ints: vec![0; built.sizes[1]],
        strings: vec![String::new(); built.sizes[2]],
    };
    let recorder = Recorder::new(built.columns, built.names, &options.settings, grid.steps)?;
    let clock = clock::StepClock::new();
    let mut looping = Looping {
        grid,
        clock,
        recorder,
        progress: Progress::new(grid.steps, options.settings.progress),
        completed: 0,
        begin: Instant::now(),
        begin_ticks: clock.ticks(),
    };
    let fail = |runtimes: &[Runtime], f: Failure| Error(describe_failure(system, runtimes, &f));
    let stepper = stepper::for_run(
        system,
        &options.settings,
        runtimes.len(),
        store.strings.len(),
    );
    let outcome = init::initialize(system, options, &mut runtimes, &mut store).and_then(|()| {
        looping
            .recorder
            .record(grid.time(0), &store.reals, &store.ints, &store.strings)?;
        looping.start();
        looping.progress.begin = looping.begin;
        stepper.run(&mut runtimes, &mut store, &mut looping)
    });
    let loop_wall = looping.begin.elapsed();
    let seconds_per_tick = looping.seconds_per_tick();
    looping.progress.bar.finish_and_clear();
    let threads = match outcome {
        Ok(threads) => threads,
        Err(Stop::Call(f)) => {
            looping.recorder.finish()?;
            return Err(fail(&runtimes, f));
        }
        Err(Stop::Error(e)) => {
            looping.recorder.finish()?;
            return Err(e);
        }
    };
    looping.recorder.finish()?;
    Ok(Summary::new(
        system,
        options,
        &runtimes,
        &store,
        looping,
        threads,
        (wall_begin, loop_wall, seconds_per_tick),
    ))
}

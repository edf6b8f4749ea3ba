//! Time in the master: the communication grid (fmpy's points) and the cheap clock that times
//! each component's fmi2DoStep.
use super::RunOptions;
use crate::error::Result;
use crate::system::System;
use std::time::{Duration, Instant};

/// The clock for per-component doStep times: read twice per component and step, so it must be
/// cheap. On x86_64 with an invariant TSC (constant rate, not stopped in idle states: the
/// CPU's own guarantee, CPUID 0x80000007 EDX bit 8) it is the time-stamp counter, about a
/// third of the cost of `Instant::now` here; elsewhere it is nanoseconds from an `Instant`.
/// Ticks become time by the rate measured over the step loop against `Instant`
/// ([`StepClock::calibrate`]), so the summary's times are the measured ones, not estimates.
#[derive(Clone, Copy)]
pub(super) enum StepClock {
    #[cfg(target_arch = "x86_64")]
    Tsc,
    Instant(Instant),
}

impl StepClock {
    pub(super) fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            // Leaf 0x80000007 is valid when the maximum extended leaf reaches it.
            use std::arch::x86_64::__cpuid;
            let invariant_tsc =
                __cpuid(0x8000_0000).eax >= 0x8000_0007 && __cpuid(0x8000_0007).edx & (1 << 8) != 0;
            if invariant_tsc {
                return StepClock::Tsc;
            }
        }
        StepClock::Instant(Instant::now())
    }

    #[inline(always)]
    pub(super) fn ticks(self) -> u64 {
        match self {
            // SAFETY: rdtsc has no preconditions on x86_64.
            #[cfg(target_arch = "x86_64")]
            StepClock::Tsc => unsafe { std::arch::x86_64::_rdtsc() },
            StepClock::Instant(base) => base.elapsed().as_nanos() as u64,
        }
    }

    /// Seconds per tick, from `ticks` counted while `Instant` measured `elapsed`.
    pub(super) fn calibrate(self, ticks: u64, elapsed: Duration) -> f64 {
        match self {
            #[cfg(target_arch = "x86_64")]
            StepClock::Tsc if ticks > 0 => elapsed.as_secs_f64() / ticks as f64,
            _ => 1e-9,
        }
    }
}

/// The communication points: t_k = t0 + k h, as fmpy computes them, each doStep from t_k to
/// t_(k+1) (so the step passed is t_(k+1) - t_k, which can differ from h in its last bits).
/// A stop time off the grid ends with a shorter last step when every FMU can handle a variable
/// communication step size.
#[derive(Debug, Clone, Copy)]
pub struct Grid {
    t0: f64,
    h: f64,
    stop: f64,
    pub steps: u64,
    /// Whether the last step ends at `stop` rather than on the grid.
    shortened_last: bool,
}

impl Grid {
    /// The grid of a run of `system`: a stop time off the grid is allowed when every component
    /// can shorten its last step.
    pub fn for_system(system: &System, options: &RunOptions) -> Result<Grid> {
        let fixed_step_fmu = system
            .components
            .iter()
            .find(|c| !c.model().can_handle_variable_step)
            .map(|c| format!("component '{}'", c.name));
        Grid::new(
            options.start_time,
            options.stop_time,
            options.step_size,
            fixed_step_fmu.as_deref(),
        )
    }

    /// `fixed_step_fmu` names an FMU that cannot handle a variable step, if any.
    pub fn new(start: f64, stop: f64, step: f64, fixed_step_fmu: Option<&str>) -> Result<Grid> {
        if step.is_nan() || step <= 0.0 || !step.is_finite() {
            bail!("step size {step} must be a positive number");
        }
        if !start.is_finite() || stop.is_nan() || stop <= start || !stop.is_finite() {
            bail!("stop time {stop} must be a finite time after start time {start}");
        }
        let ratio = (stop - start) / step;
        let n = ratio.round();
        if (ratio - n).abs() <= 1e-6 * n.max(1.0) {
            return Ok(Grid {
                t0: start,
                h: step,
                stop,
                steps: n as u64,
                shortened_last: false,
            });
        }
        if let Some(fmu) = fixed_step_fmu {
            bail!(
                "stop time {stop} is not a whole number of steps of {step} from start time {start} ({ratio} steps), and {fmu} cannot shorten its last step (canHandleVariableCommunicationStepSize is false)"
            );
        }
        Ok(Grid {
            t0: start,
            h: step,
            stop,
            steps: ratio.ceil() as u64,
            shortened_last: true,
        })
    }

    /// The communication point k (0 ..= steps).
    #[inline]
    pub fn time(&self, k: u64) -> f64 {
        if self.shortened_last && k == self.steps {
            self.stop
        } else {
            self.t0 + k as f64 * self.h
        }
    }

    /// Step k: its start time and its size.
    #[inline]
    pub fn step(&self, k: u64) -> (f64, f64) {
        let t = self.time(k);
        (t, self.time(k + 1) - t)
    }
}

#[cfg(test)]
mod grid_tests {
    use super::Grid;

    #[test]
    fn points_are_fmpys_and_an_off_grid_stop_shortens_the_last_step() {
        let g = Grid::new(0.0, 3.0, 0.1, None).unwrap();
        assert_eq!(g.steps, 30);
        assert_eq!(g.time(30), 30.0 * 0.1);
        let (t, dt) = g.step(2);
        assert_eq!((t, dt), (2.0 * 0.1, 3.0 * 0.1 - 2.0 * 0.1));
        let g = Grid::new(0.0, 1.0, 0.3, None).unwrap();
        assert_eq!(g.steps, 4);
        assert_eq!(g.step(3), (3.0 * 0.3, 1.0 - 3.0 * 0.3));
        let e = Grid::new(0.0, 1.0, 0.3, Some("component 'a'")).unwrap_err();
        assert!(
            e.0.contains("component 'a' cannot shorten its last step"),
            "{e}"
        );
        assert!(Grid::new(0.0, 1.0, 0.0, None).is_err());
        assert!(Grid::new(1.0, 1.0, 0.1, None).is_err());
        assert!(Grid::new(0.0, f64::INFINITY, 0.1, None).is_err());
    }
}

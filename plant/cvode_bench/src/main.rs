//! ElbowPlant's doStep with this project's diffsol BDF against SUNDIALS CVODE on the same
//! right-hand side: 2000 communication steps of 1 ms, excitations changing at every step,
//! median wall time per step, at the same tolerances and at equal accuracy (max angle error
//! against a tight reference). See the library docs for the two CVODE formulations.
//!
//! `cargo run --release -p cvode-bench` (PLANT_BENCH_RTOL, PLANT_BENCH_ATOL: the tolerances,
//! default 1e-6 and 1e-8 as in `cargo bench -p plant --bench elbow`; CVODE_BENCH_REPEATS: runs
//! per configuration, default 5).

#[cfg(no_sundials)]
fn main() {
    println!("SUNDIALS CVODE not found: install libsundials-dev (apt) to run this benchmark");
}

#[cfg(not(no_sundials))]
fn main() {
    if let Err(e) = bench::main() {
        eprintln!("cvode-bench: {e}");
        std::process::exit(1);
    }
}

#[cfg(not(no_sundials))]
mod bench {
    use cvode_bench::cvode::{CvodeFull, CvodeMechanical};
    use cvode_bench::{
        excitations, max_difference, run, DiffsolBdf, Stepper, Work, START_ANGLE, STEP, STEPS,
    };
    use plant::simulation::Integrator;

    /// The sweep of tolerances: rtol = scale * rtol0, atol = scale * atol0.
    const SCALES: [f64; 9] = [100.0, 30.0, 10.0, 3.0, 1.0, 0.3, 0.1, 0.03, 0.01];
    const REFERENCE_RTOL: f64 = 1e-12;
    const REFERENCE_ATOL: f64 = 1e-14;

    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    enum Solver {
        Diffsol,
        DiffsolEsdirk,
        Cvode6,
        Cvode8,
        Cvode8Restart,
    }

    impl Solver {
        const ALL: [Solver; 5] = [
            Solver::Diffsol,
            Solver::DiffsolEsdirk,
            Solver::Cvode6,
            Solver::Cvode8,
            Solver::Cvode8Restart,
        ];

        fn name(self) -> &'static str {
            match self {
                Solver::Diffsol => "diffsol BDF (ours)",
                Solver::DiffsolEsdirk => "diffsol ESDIRK34",
                Solver::Cvode6 => "CVODE, 6 states",
                Solver::Cvode8 => "CVODE, 8 states",
                Solver::Cvode8Restart => "CVODE, 8, ReInit",
            }
        }

        fn stepper(self, rtol: f64, atol: f64) -> Result<Box<dyn Stepper>, String> {
            Ok(match self {
                Solver::Diffsol => Box::new(DiffsolBdf::new(rtol, atol)?),
                Solver::DiffsolEsdirk => Box::new(DiffsolBdf::with_integrator(
                    Integrator::Esdirk34,
                    rtol,
                    atol,
                )?),
                Solver::Cvode6 => Box::new(CvodeMechanical::new(rtol, atol)?),
                Solver::Cvode8 => Box::new(CvodeFull::new(rtol, atol, false)?),
                Solver::Cvode8Restart => Box::new(CvodeFull::new(rtol, atol, true)?),
            })
        }
    }

    struct Config {
        solver: Solver,
        scale: f64,
        rtol: f64,
        atol: f64,
        /// Seconds per doStep, every step of every repeat.
        times: Vec<f64>,
        angles: Vec<f64>,
        work: Work,
        /// ElbowSimulation's own counters (diffsol only), or CVODE's, formatted.
        raw_statistics: String,
        error: f64,
    }

    impl Config {
        fn median_us(&self) -> f64 {
            let mut t = self.times.clone();
            t.sort_by(|a, b| a.total_cmp(b));
            t[t.len() / 2] * 1e6
        }
    }

    fn env_or(name: &str, default: f64) -> f64 {
        std::env::var(name)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    }

    fn run_config(c: &mut Config, inputs: &[[f64; 2]], first: bool) -> Result<(), String> {
        let mut stepper = c.solver.stepper(c.rtol, c.atol)?;
        let times = &mut c.times;
        let angles = run(stepper.as_mut(), inputs, |_, s| times.push(s))
            .map_err(|e| format!("{} at rtol {:e}: {e}", c.solver.name(), c.rtol))?;
        if first {
            c.angles = angles;
            c.work = stepper.work();
        }
        Ok(())
    }

    fn raw_statistics(solver: Solver, rtol: f64, atol: f64, inputs: &[[f64; 2]]) -> String {
        let result = match solver {
            Solver::Diffsol | Solver::DiffsolEsdirk => {
                let integrator = if solver == Solver::Diffsol {
                    Integrator::Bdf
                } else {
                    Integrator::Esdirk34
                };
                DiffsolBdf::with_integrator(integrator, rtol, atol).and_then(|mut s| {
                    run(&mut s, inputs, |_, _| {})?;
                    Ok(format!("{:?}", s.0.statistics()))
                })
            }
            Solver::Cvode6 => CvodeMechanical::new(rtol, atol).and_then(|mut s| {
                run(&mut s, inputs, |_, _| {})?;
                Ok(format!("{:?}", s.statistics()))
            }),
            Solver::Cvode8 | Solver::Cvode8Restart => {
                CvodeFull::new(rtol, atol, solver == Solver::Cvode8Restart).and_then(|mut s| {
                    run(&mut s, inputs, |_, _| {})?;
                    Ok(format!("{:?}", s.statistics()))
                })
            }
        };
        result.unwrap_or_else(|e| format!("failed: {e}"))
    }

    /// The median time at error `target`, interpolated linearly in log(time) against
    /// log(error) between the two sweep points of `solver` (adjacent in tolerance) whose
    /// errors bracket it.
    fn interpolate(configs: &[&Config], target: f64) -> Option<(f64, f64, f64)> {
        for w in configs.windows(2) {
            let (loose, tight) = (w[0], w[1]);
            if tight.error <= target && target <= loose.error && tight.error < loose.error {
                let f = (target.ln() - tight.error.ln()) / (loose.error.ln() - tight.error.ln());
                let t = (tight.median_us().ln()
                    + f * (loose.median_us().ln() - tight.median_us().ln()))
                .exp();
                return Some((t, loose.scale, tight.scale));
            }
        }
        None
    }

    /// The sweep point of `sweep` with the largest error at most `target`: the loosest one as
    /// accurate as it.
    fn as_accurate_as<'a>(sweep: &[&'a Config], target: f64) -> Option<&'a Config> {
        sweep
            .iter()
            .copied()
            .filter(|c| c.error <= target)
            .max_by(|a, b| a.error.total_cmp(&b.error))
    }

    fn print_header() {
        println!(
            "ElbowPlant doStep: {STEPS} communication steps of {} ms, excitations changing every \
             step, from rest at α = {START_ANGLE} rad; one integrator kept across all steps",
            STEP * 1e3
        );
        println!(
            "  SUNDIALS linked from {}",
            env!("CVODE_BENCH_SUNDIALS_LIB")
        );
        println!(
            "  CVODE 6.4 (BDF, Newton, dense LU, exact Jacobian, CVodeSetStopTime + CV_NORMAL \
             to each communication point) calls the plant's Rust functions:"
        );
        println!(
            "  'CVODE, 6 states' integrates what diffsol integrates (α, ω, l_T, v_T with q(t) \
             exact over each step); 'CVODE, 8 states' the plain x' = f(x, u), q included,"
        );
        println!(
            "  with its history kept across input changes ('8 states') or restarted by \
             CVodeReInit at each one with the step size kept ('8, ReInit')"
        );
    }

    /// The reference angles, after printing how much two other tight integrations differ
    /// from them.
    fn reference(inputs: &[[f64; 2]]) -> Result<Vec<f64>, String> {
        let reference = run(
            &mut CvodeMechanical::new(REFERENCE_RTOL, REFERENCE_ATOL)?,
            inputs,
            |_, _| {},
        )?;
        println!(
            "reference: CVODE, 6 states, rtol {REFERENCE_RTOL:e}, atol {REFERENCE_ATOL:e}; α \
             range {:.3} .. {:.3} rad",
            reference.iter().copied().fold(f64::MAX, f64::min),
            reference.iter().copied().fold(f64::MIN, f64::max)
        );
        let full = run(
            &mut CvodeFull::new(REFERENCE_RTOL, REFERENCE_ATOL, true)?,
            inputs,
            |_, _| {},
        )?;
        println!(
            "  check: CVODE, 8 states, ReInit at every input change, same tolerances, differs by max |Δα| = {:.1e} rad",
            max_difference(&full, &reference)
        );
        match DiffsolBdf::new(1e-11, 1e-13).and_then(|mut s| run(&mut s, inputs, |_, _| {})) {
            Ok(a) => println!(
                "  check: diffsol BDF at rtol 1e-11, atol 1e-13 differs by max |Δα| = {:.1e} rad",
                max_difference(&a, &reference)
            ),
            Err(e) => println!("  check: diffsol BDF at rtol 1e-11 failed: {e}"),
        }
        Ok(reference)
    }

    /// Every solver at every scale of (rtol0, atol0), run `repeats` times, with its error
    /// against `reference`.
    fn sweep(
        rtol0: f64,
        atol0: f64,
        repeats: usize,
        inputs: &[[f64; 2]],
        reference: &[f64],
    ) -> Result<Vec<Config>, String> {
        let mut configs: Vec<Config> = Solver::ALL
            .iter()
            .flat_map(|&solver| {
                SCALES.iter().map(move |&scale| Config {
                    solver,
                    scale,
                    rtol: rtol0 * scale,
                    atol: atol0 * scale,
                    times: Vec::with_capacity(STEPS * repeats),
                    angles: Vec::new(),
                    work: Work::default(),
                    raw_statistics: String::new(),
                    error: f64::NAN,
                })
            })
            .collect();
        // Interleaved, so that a change in the machine's load hits every configuration alike.
        for r in 0..repeats {
            let n = configs.len();
            for i in 0..n {
                let c = &mut configs[(i + r) % n];
                run_config(c, inputs, r == 0)?;
            }
        }
        for c in &mut configs {
            c.error = max_difference(&c.angles, reference);
            if c.scale == 1.0 {
                c.raw_statistics = raw_statistics(c.solver, c.rtol, c.atol, inputs);
            }
        }
        Ok(configs)
    }

    fn print_work_precision(configs: &[Config], rtol0: f64, atol0: f64, repeats: usize) {
        println!(
            "\nwork-precision, rtol = s * {rtol0:e}, atol = s * {atol0:e} (v_T: x10), median \
             over {repeats} x {STEPS} steps; error = max |α - α_ref| over the communication points"
        );
        println!(
            "{:20} {:>6} {:>8} {:>10} {:>10} {:>7} {:>7} {:>6} {:>6} {:>7} {:>5}",
            "solver", "s", "rtol", "µs/step", "error", "steps", "rhs", "jac", "LU", "newton", "etf"
        );
        for c in configs {
            println!(
                "{:20} {:>6} {:>8.0e} {:>10.2} {:>10.2e} {:>7} {:>7} {:>6} {:>6} {:>7} {:>5}",
                c.solver.name(),
                c.scale,
                c.rtol,
                c.median_us(),
                c.error,
                c.work.steps,
                c.work.rhs_evaluations,
                c.work.jacobian_evaluations,
                c.work.linear_solver_setups,
                c.work.newton_iterations,
                c.work.error_test_failures,
            );
        }
        println!(
            "  (diffsol 'jac' = Jacobian-vector products / 6, the JVPs one dense Jacobian \
             takes; 'LU' = linear solver setups, 'etf' = error test failures)"
        );
    }

    /// `solver` against ours (median `t_ours` µs, error `e_ours`): at the same tolerances
    /// and at equal accuracy, from its sweep point and interpolated.
    fn print_cvode_comparison(configs: &[Config], solver: Solver, t_ours: f64, e_ours: f64) {
        let sweep: Vec<&Config> = configs.iter().filter(|c| c.solver == solver).collect();
        let same = sweep.iter().find(|c| c.scale == 1.0).expect("configured");
        println!(
            "  {:24}  median {:7.2} µs per step, max angle error {:.2e} rad at the same \
             tolerances: ours / CVODE = {:.2}",
            solver.name(),
            same.median_us(),
            same.error,
            t_ours / same.median_us()
        );
        println!("        statistics {}", same.raw_statistics);
        match as_accurate_as(&sweep, e_ours) {
            Some(c) => println!(
                "        equal accuracy (the sweep point with the largest error <= ours): \
                 s = {}, error {:.2e}, median {:.2} µs: ours / CVODE = {:.2}",
                c.scale,
                c.error,
                c.median_us(),
                t_ours / c.median_us()
            ),
            None => println!(
                "        equal accuracy: no sweep point is as accurate as ours (error <= \
                 {e_ours:.2e})"
            ),
        }
        match interpolate(&sweep, e_ours) {
            Some((t, loose, tight)) => println!(
                "        equal accuracy, interpolated (log time vs log error between s = \
                 {loose} and s = {tight}) at error {e_ours:.2e}: {t:.2} µs: ours / CVODE = \
                 {:.2}",
                t_ours / t
            ),
            None => println!(
                "        equal accuracy, interpolated: our error {e_ours:.2e} is not \
                 bracketed by two adjacent sweep points"
            ),
        }
    }

    fn print_summary(configs: &[Config], rtol0: f64, atol0: f64) {
        let ours = configs
            .iter()
            .find(|c| c.solver == Solver::Diffsol && c.scale == 1.0)
            .expect("configured");
        let (t_ours, e_ours) = (ours.median_us(), ours.error);
        println!("\nsummary (rtol {rtol0:e}, atol {atol0:e}):");
        println!(
            "  ours: diffsol BDF         median {t_ours:7.2} µs per step, max angle error \
             {e_ours:.2e} rad"
        );
        println!("        statistics {}", ours.raw_statistics);
        let sweep: Vec<&Config> = configs
            .iter()
            .filter(|c| c.solver == Solver::DiffsolEsdirk)
            .collect();
        match as_accurate_as(&sweep, e_ours) {
            Some(c) => println!(
                "  diffsol ESDIRK34 (the ElbowPlant FMU's default) at BDF's accuracy: s = {}, rtol \
                 {:e}, error {:.2e}, median {:.2} µs per step",
                c.scale,
                c.rtol,
                c.error,
                c.median_us()
            ),
            None => println!("  diffsol ESDIRK34: no sweep point is as accurate as BDF"),
        }
        let cvode6: Vec<&Config> = configs
            .iter()
            .filter(|c| c.solver == Solver::Cvode6)
            .collect();
        if let (Some((t, loose, tight)), Some((t6, _, _))) =
            (interpolate(&sweep, e_ours), interpolate(&cvode6, e_ours))
        {
            println!(
                "        interpolated between s = {loose} and s = {tight} at error {e_ours:.2e}: \
                 {t:.2} µs; ESDIRK34 / CVODE (6 states, interpolated likewise) = {:.2}",
                t / t6
            );
        }
        for solver in [Solver::Cvode6, Solver::Cvode8, Solver::Cvode8Restart] {
            print_cvode_comparison(configs, solver, t_ours, e_ours);
        }
    }

    pub fn main() -> Result<(), String> {
        let rtol0 = env_or("PLANT_BENCH_RTOL", 1e-6);
        let atol0 = env_or("PLANT_BENCH_ATOL", 1e-8);
        let repeats = env_or("CVODE_BENCH_REPEATS", 5.0).max(1.0) as usize;
        let inputs = excitations(STEPS);
        print_header();
        let reference = reference(&inputs)?;
        let configs = sweep(rtol0, atol0, repeats, &inputs, &reference)?;
        print_work_precision(&configs, rtol0, atol0, repeats);
        print_summary(&configs, rtol0, atol0);
        Ok(())
    }
}

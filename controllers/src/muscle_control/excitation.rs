//! The excitation that makes one muscle deliver a force at the end of a horizon T.
//!
//! Over [t, t + T] the excitation u is held and the muscle-tendon length follows the predicted
//! motion, l_mt(s) = l_mt(t) + l̇_mt s + ½ l̈_mt s². The muscle's own states (activation a and
//! fibre length l_m) are integrated with the plant's equations,
//!
//! ```text
//! ȧ   = g(u, a)                  activation dynamics
//! l̇_m = v(a, l_m, l_mt(s))       fibre velocity
//! ```
//!
//! by linearly implicit Euler steps (the 2 x 2 Jacobian is lower triangular, so each step is two
//! divisions and stays stable on the stiff fibre dynamics). The predicted tendon force
//! F(u) = f_T(a(T), l_m(T), l_mt(T)) grows with u: F(0) and F(1) are the forces the muscle can
//! reach at t + T, and the excitation for a force between them is the root of F(u) = f, found
//! by Newton's method on the prediction's sensitivity dF/du, kept inside [0, 1] by the Illinois
//! variant of regula falsi. Its first guess is the cubic Hermite interpolant through F(0), F(1)
//! and their slopes taken in a(T) rather than u: F(u) has a kink at u = a, where the activation
//! switches between activating and deactivating, which F(a(T)) does not have; the excitation
//! reaching that a(T) then comes from the activation steps alone. A force outside
//! [F(0), F(1)] gets the nearest end, reported as unreachable. A rigid tendon (Millard's
//! `ignore_tendon_compliance`) has no fibre state to integrate: its force at t + T follows a(T)
//! and the path's length and lengthening speed then.

use plant::models::arm_plant::ArmMuscle;
use plant::muscle::thelen::FiberDynamics;

/// The longest implicit Euler step of the prediction [s].
const MAX_SUBSTEP: f64 = 2e-3;
/// The most implicit Euler steps of one prediction: a horizon longer than 0.1 s (an importer's
/// long communication step) takes longer steps, which, L-stable, settle where the muscle does,
/// so that one instant's cost stays bounded.
const MAX_SUBSTEPS: usize = 50;
/// Force tolerance of the root, relative to F0 (0.01 N for a 1 kN muscle, far below what the
/// tracking resolves; at 1e-4 arm26's closed loop tracks within 2.19e-3 to 2.59e-3 rad, with
/// the root's path, against 2.42e-3 here, for 1.3 % fewer instructions with the first guess of
/// [`ForcePrediction::excitation_for`]).
const FORCE_TOLERANCE: f64 = 1e-5;
/// Illinois iterations before the bracket's best point is taken.
const MAX_ITERATIONS: usize = 40;
/// Iterations on the activation steps alone for the first guess's a(T).
const ACTIVATION_ITERATIONS: usize = 8;

/// One muscle's state and path at the start of the horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MuscleStart {
    /// a.
    pub activation: f64,
    /// l_m [m].
    pub fiber_length: f64,
    /// l_mt [m].
    pub length: f64,
    /// l̇_mt [m/s].
    pub lengthening_speed: f64,
    /// l̈_mt [m/s²].
    pub lengthening_acceleration: f64,
}

/// The muscle's prediction over one horizon: the forces it can reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReachableForces {
    /// F(0) [N]: with no excitation.
    pub min: f64,
    /// F(1) [N]: with full excitation.
    pub max: f64,
    /// dF/du at u = 0 and 1 [N] where the prediction gives them (NaN otherwise): they shape
    /// the first guess of the excitation.
    pub slopes: [f64; 2],
    /// a(T) and ∂a(T)/∂u at u = 0 and 1 where the prediction gives them (NaN otherwise), for
    /// the same guess.
    pub activations: [(f64, f64); 2],
}

/// The excitation chosen for a requested force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Excitation {
    /// u in [0, 1].
    pub excitation: f64,
    /// F(u) [N]: the force predicted at t + T.
    pub predicted_force: f64,
    /// Whether the requested force lies within [F(0), F(1)].
    pub reachable: bool,
}

/// The force prediction of one muscle from one start over one horizon.
#[derive(Debug, Clone, Copy)]
pub struct ForcePrediction<'a> {
    muscle: &'a ArmMuscle,
    start: MuscleStart,
    /// The fibre at the start, the same for every excitation.
    start_fiber: FiberDynamics,
    substeps: usize,
    substep: f64,
}

impl<'a> ForcePrediction<'a> {
    /// The prediction of `muscle` from `start` over `horizon` > 0 seconds.
    pub fn new(muscle: &'a ArmMuscle, start: MuscleStart, horizon: f64) -> Self {
        let substeps = (horizon / MAX_SUBSTEP)
            .ceil()
            .clamp(1.0, MAX_SUBSTEPS as f64) as usize;
        Self {
            muscle,
            start_fiber: muscle.fiber_dynamics(start.activation, start.fiber_length, start.length),
            start,
            substeps,
            substep: horizon / substeps as f64,
        }
    }

    /// F(u) [N]: the tendon force at the end of the horizon with excitation u held.
    pub fn force(&self, excitation: f64) -> f64 {
        self.force_and_slope(excitation).0
    }

    /// F(u) and an approximation of dF/du (the sensitivities carried through the same steps,
    /// the steps' denominators held), for Newton's method.
    pub fn force_and_slope(&self, excitation: f64) -> (f64, f64) {
        let (force, slope, _) = self.predict(excitation);
        (force, slope)
    }

    /// [`Self::force_and_slope`], and a(T) with its sensitivity ∂a(T)/∂u.
    fn predict(&self, excitation: f64) -> (f64, f64, (f64, f64)) {
        if self.muscle.is_rigid_tendon() {
            return self.rigid_force_and_slope(excitation);
        }
        let s = &self.start;
        let h = self.substep;
        let (mut a, mut l_m) = (s.activation, s.fiber_length);
        // ∂a/∂u and ∂l_m/∂u.
        let (mut sa, mut sl) = (0.0, 0.0);
        let length_at = |time: f64| {
            s.length + time * (s.lengthening_speed + 0.5 * time * s.lengthening_acceleration)
        };
        for k in 0..self.substeps {
            let end = (k + 1) as f64 * h;
            let (da, dsa) = self.activation_step(excitation, a, sa);
            let fiber = if k == 0 {
                self.start_fiber
            } else {
                self.muscle.fiber_dynamics(a, l_m, length_at(end - h))
            };
            let d_length = length_at(end) - length_at(end - h);
            let fiber_scale = h / (1.0 - h * fiber.d_velocity_d_fiber_length);
            let dl = fiber_scale
                * (fiber.fiber_velocity
                    + fiber.d_velocity_d_activation * da
                    + fiber.d_velocity_d_mt_length * d_length);
            let dsl = fiber_scale
                * (fiber.d_velocity_d_activation * (sa + dsa)
                    + fiber.d_velocity_d_fiber_length * sl);
            a += da;
            sa += dsa;
            if l_m + dl > self.muscle.minimum_fiber_length() {
                l_m += dl;
                sl += dsl;
            } else {
                l_m = self.muscle.minimum_fiber_length();
                sl = 0.0;
            }
        }
        let (force, d_force) = self
            .muscle
            .tendon_force(l_m, length_at(self.substeps as f64 * h));
        (force, d_force * sl, (a, sa))
    }

    /// [`Self::force_and_slope`] for a rigid tendon: the force follows the activation and the
    /// path (its length and lengthening speed at the horizon's end), not a fibre state.
    fn rigid_force_and_slope(&self, excitation: f64) -> (f64, f64, (f64, f64)) {
        let s = &self.start;
        let (a, sa) = self.activation_at_end(excitation);
        let end = self.substeps as f64 * self.substep;
        let length =
            s.length + end * (s.lengthening_speed + 0.5 * end * s.lengthening_acceleration);
        let speed = s.lengthening_speed + end * s.lengthening_acceleration;
        let d = self
            .muscle
            .muscle_dynamics(a, s.fiber_length, length, speed);
        (
            d.fiber.tendon_force,
            d.direct.d_force_d_activation * sa,
            (a, sa),
        )
    }

    /// One linearly implicit Euler step of the activation from a with u held, and the change of
    /// its sensitivity ∂a/∂u from `sensitivity` (∂ȧ/∂u = 1/τ of the branch u is on).
    fn activation_step(&self, excitation: f64, activation: f64, sensitivity: f64) -> (f64, f64) {
        let r = self.muscle.activation_rate_partials(excitation, activation);
        let scale = self.substep / (1.0 - self.substep * r.d_activation);
        (
            scale * r.rate,
            scale * (r.d_excitation + r.d_activation * sensitivity),
        )
    }

    /// F(0) and F(1).
    pub fn reachable(&self) -> ReachableForces {
        let (min, low, at_low) = self.predict(0.0);
        let (max, high, at_high) = self.predict(1.0);
        ReachableForces {
            min,
            max,
            slopes: [low, high],
            activations: [at_low, at_high],
        }
    }

    /// The excitation whose F(u) is `force`, given the ends `reach` of [`Self::reachable`].
    pub fn excitation_for(&self, force: f64, reach: ReachableForces) -> Excitation {
        let tolerance = FORCE_TOLERANCE * self.muscle.max_isometric_force();
        let guess = || self.guess_by_activation(force, reach);
        solve_increasing(|u| self.force_and_slope(u), force, reach, tolerance, guess)
    }

    /// a(T) with u held, and ∂a(T)/∂u: the activation part of [`Self::force_and_slope`]'s
    /// steps.
    fn activation_at_end(&self, excitation: f64) -> (f64, f64) {
        let (mut a, mut sa) = (self.start.activation, 0.0);
        for _ in 0..self.substeps {
            let (da, dsa) = self.activation_step(excitation, a, sa);
            a += da;
            sa += dsa;
        }
        (a, sa)
    }

    /// The first guess of the excitation for `force`: F as a function of a(T) is smooth where
    /// F(u) has a kink (at u = a, where the activation dynamics switch between activating and
    /// deactivating), so the cubic Hermite interpolant is taken in a(T), through F(0), F(1) and
    /// their slopes divided by ∂a(T)/∂u, and the excitation reaching that a(T) is found on the
    /// activation steps alone. The Hermite guess in u where a(T) does not grow with u.
    fn guess_by_activation(&self, force: f64, reach: ReachableForces) -> f64 {
        let [(low, d_low), (high, d_high)] = reach.activations;
        let width = high - low;
        if !(width > 0.0 && d_low > 0.0 && d_high > 0.0) {
            return first_guess(force, reach);
        }
        let in_activation = ReachableForces {
            slopes: [
                reach.slopes[0] / d_low * width,
                reach.slopes[1] / d_high * width,
            ],
            ..reach
        };
        let target = low + first_guess(force, in_activation) * width;
        // u = a holds the activation (ȧ = 0): a third point of a(T), where its kink is, so
        // that Newton's method runs on one smooth branch.
        let now = self.start.activation;
        let held = self.muscle.activation_rate(now, now).0 == 0.0;
        let (lo, hi) = if !(held && 0.0 < now && now < 1.0 && low < now && now < high) {
            ((0.0, low), (1.0, high))
        } else if target < now {
            ((0.0, low), (now, now))
        } else {
            ((now, now), (1.0, high))
        };
        self.excitation_reaching(target, lo, hi)
    }

    /// The u in [0, 1] whose a(T) is `target`, between the ends `lo` and `hi` (u, a(T)):
    /// Newton's method inside the bracket, bisection where its step leaves it.
    fn excitation_reaching(&self, target: f64, mut lo: (f64, f64), mut hi: (f64, f64)) -> f64 {
        let tolerance = 1e-5 * (hi.1 - lo.1);
        let mut u = lo.0 + (target - lo.1) / (hi.1 - lo.1) * (hi.0 - lo.0);
        for _ in 0..ACTIVATION_ITERATIONS {
            let (a, slope) = self.activation_at_end(u);
            let r = a - target;
            if r.abs() <= tolerance || !r.is_finite() {
                break;
            }
            if r < 0.0 {
                lo = (u, a);
            } else {
                hi = (u, a);
            }
            let newton = u - r / slope;
            u = if slope > 0.0 && newton > lo.0 && newton < hi.0 {
                newton
            } else {
                0.5 * (lo.0 + hi.0)
            };
        }
        u
    }
}

/// The static force of a muscle at rest: the tendon force with the fibre in equilibrium at
/// activation a and path length l_mt (ȧ = 0 needs u = a).
pub fn resting_force(muscle: &ArmMuscle, activation: f64, length: f64) -> Result<f64, String> {
    let fiber = muscle.equilibrium_fiber_length(activation, length)?;
    Ok(muscle
        .fiber_dynamics(activation, fiber, length)
        .tendon_force)
}

/// The activation (= excitation) whose resting force at `length` is `force`.
pub fn resting_activation(
    muscle: &ArmMuscle,
    force: f64,
    length: f64,
) -> Result<Excitation, String> {
    let reach = ReachableForces {
        min: resting_force(muscle, 0.0, length)?,
        max: resting_force(muscle, 1.0, length)?,
        slopes: [f64::NAN; 2],
        activations: [(f64::NAN, f64::NAN); 2],
    };
    let tolerance = FORCE_TOLERANCE * muscle.max_isometric_force();
    // The equilibrium exists for every a in [0, 1] once it does at both ends.
    let at = |a: f64| {
        (
            resting_force(muscle, a, length).unwrap_or(f64::NAN),
            f64::NAN,
        )
    };
    let guess = || first_guess(force, reach);
    Ok(solve_increasing(at, force, reach, tolerance, guess))
}

/// Where the cubic Hermite interpolant of F(0), F(1) and their slopes meets `force` (Newton on
/// the cubic from the linear guess), or the linear guess where the slopes are unknown or the
/// cubic is not increasing.
fn first_guess(force: f64, reach: ReachableForces) -> f64 {
    let (f0, f1) = (reach.min, reach.max);
    let linear = (force - f0) / (f1 - f0);
    let [d0, d1] = reach.slopes;
    if !(d0 > 0.0 && d1 > 0.0) {
        return linear;
    }
    // p(u) = f0 + d0 u + c u² + d u³ with p(1) = f1, p'(1) = d1.
    let c = 3.0 * (f1 - f0) - 2.0 * d0 - d1;
    let d = d0 + d1 - 2.0 * (f1 - f0);
    let mut u = linear;
    for _ in 0..4 {
        let slope = d0 + u * (2.0 * c + 3.0 * d * u);
        if slope <= 0.0 {
            return linear;
        }
        u -= (f0 + u * (d0 + u * (c + d * u)) - force) / slope;
    }
    if u > 0.0 && u < 1.0 {
        u
    } else {
        linear
    }
}

/// The u in [0, 1] with F(u) = `force` for an increasing F with F(0), F(1) = `reach`, from
/// `guess()`: Newton's method where `f` gives a slope (u ↦ (F, dF/du), a NaN slope for none)
/// and its step stays inside the bracket, else the Illinois variant of regula falsi; a force
/// outside the reach gets the nearest end, reported.
fn solve_increasing(
    f: impl Fn(f64) -> (f64, f64),
    force: f64,
    reach: ReachableForces,
    tolerance: f64,
    guess: impl FnOnce() -> f64,
) -> Excitation {
    let end = |excitation, predicted_force, reachable| Excitation {
        excitation,
        predicted_force,
        reachable,
    };
    if force <= reach.min || reach.max <= reach.min {
        return end(0.0, reach.min, force >= reach.min - tolerance);
    }
    if force >= reach.max {
        return end(1.0, reach.max, force <= reach.max + tolerance);
    }
    let (mut lo, mut hi) = ((0.0, reach.min - force), (1.0, reach.max - force));
    let mut last_side = 0i8;
    let mut u = guess().clamp(0.0, 1.0);
    for _ in 0..MAX_ITERATIONS {
        let (value, slope) = f(u);
        let r = value - force;
        if !r.is_finite() {
            break;
        }
        if r.abs() <= tolerance || hi.0 - lo.0 <= f64::EPSILON {
            return end(u, value, true);
        }
        // Illinois: halve the kept end's residual when the same end stays twice.
        if r < 0.0 {
            lo = (u, r);
            if last_side < 0 {
                hi.1 *= 0.5;
            }
            last_side = -1;
        } else {
            hi = (u, r);
            if last_side > 0 {
                lo.1 *= 0.5;
            }
            last_side = 1;
        }
        let newton = u - r / slope;
        u = if slope > 0.0 && newton > lo.0 && newton < hi.0 {
            newton
        } else {
            (lo.0 * hi.1 - hi.0 * lo.1) / (hi.1 - lo.1)
        };
    }
    let u = 0.5 * (lo.0 + hi.0);
    end(u, f(u).0, true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use plant::muscle::thelen::{ThelenMuscle, ThelenParameters};

    fn muscle() -> ArmMuscle {
        let p = ThelenParameters::with_defaults(500.0, 0.1, 0.2, 0.0);
        ArmMuscle::Thelen(ThelenMuscle::new(p).unwrap())
    }

    fn start(m: &ArmMuscle, a: f64) -> MuscleStart {
        let length = 0.3;
        MuscleStart {
            activation: a,
            fiber_length: m.equilibrium_fiber_length(a, length).unwrap(),
            length,
            lengthening_speed: -0.05,
            lengthening_acceleration: 0.2,
        }
    }

    #[test]
    fn the_reachable_forces_grow_with_excitation_and_bracket_the_current_force() {
        let m = muscle();
        let s = start(&m, 0.3);
        let p = ForcePrediction::new(&m, s, 0.01);
        let reach = p.reachable();
        let now = m
            .fiber_dynamics(s.activation, s.fiber_length, s.length)
            .tendon_force;
        assert!(reach.min < now && now < reach.max, "{reach:?} around {now}");
        let mut last = reach.min;
        for k in 1..=10 {
            let f = p.force(k as f64 / 10.0);
            assert!(f > last, "F({}) = {f} after {last}", k as f64 / 10.0);
            last = f;
        }
    }

    /// A long horizon (an importer's long step) makes a bounded number of steps, which settle
    /// where the muscle does: on a path at rest, the forces 1e4 s and 1e5 s ahead agree, and
    /// the excitation for a force between them is found.
    #[test]
    fn a_long_horizon_takes_bounded_steps_that_settle() {
        let m = muscle();
        let resting = MuscleStart {
            lengthening_speed: 0.0,
            lengthening_acceleration: 0.0,
            ..start(&m, 0.2)
        };
        let p = ForcePrediction::new(&m, resting, 1.0e5);
        let reach = p.reachable();
        assert!(reach.min.is_finite() && reach.min < reach.max, "{reach:?}");
        let sooner = ForcePrediction::new(&m, resting, 1.0e4).reachable();
        assert!(
            (sooner.max - reach.max).abs() <= 1e-6 * reach.max,
            "{sooner:?} {reach:?}"
        );
        let e = p.excitation_for(0.5 * (reach.min + reach.max), reach);
        assert!(e.reachable && (0.0..=1.0).contains(&e.excitation));
    }

    #[test]
    fn the_excitation_delivers_the_requested_force_within_the_tolerance() {
        let m = muscle();
        let p = ForcePrediction::new(&m, start(&m, 0.2), 0.01);
        let reach = p.reachable();
        for fraction in [0.01, 0.3, 0.5, 0.99] {
            let target = reach.min + fraction * (reach.max - reach.min);
            let e = p.excitation_for(target, reach);
            assert!(e.reachable && (0.0..=1.0).contains(&e.excitation));
            assert!(
                (p.force(e.excitation) - target).abs() <= FORCE_TOLERANCE * 500.0,
                "{e:?}"
            );
        }
    }

    /// The first guess, made in a(T), meets the force within a few tolerances on either side
    /// of the kink at u = a (so a root takes one or two predictions), where a guess in u
    /// through the same ends and slopes misses by much more.
    #[test]
    fn the_first_guess_lands_near_the_root_on_both_branches() {
        let m = muscle();
        let p = ForcePrediction::new(&m, start(&m, 0.3), 0.005);
        let reach = p.reachable();
        let tolerance = FORCE_TOLERANCE * 500.0;
        let mut worst_in_u: f64 = 0.0;
        for u in [0.05, 0.15, 0.25, 0.35, 0.5, 0.8] {
            let target = p.force(u);
            let guess = p.guess_by_activation(target, reach);
            let miss = (p.force(guess) - target).abs();
            assert!(
                miss <= 20.0 * tolerance,
                "u = {u}: F(guess) misses by {miss} N"
            );
            worst_in_u = worst_in_u.max((p.force(first_guess(target, reach)) - target).abs());
        }
        assert!(worst_in_u > 100.0 * tolerance, "{worst_in_u}");
    }

    /// A start activation where u = a does not hold it (below the minimum activation, at or
    /// beyond the ends) gives no third point: the guess stays inside [0, 1].
    #[test]
    fn the_first_guess_stays_inside_the_excitations_range() {
        let m = muscle();
        for a in [-0.03, 0.0, 0.005, 1.0, 1.04] {
            let s = MuscleStart {
                activation: a,
                ..start(&m, 0.3)
            };
            let p = ForcePrediction::new(&m, s, 0.005);
            let reach = p.reachable();
            let fractions = (0..=100).map(|k| 0.01 * k as f64);
            for fraction in fractions.chain((1..20).map(|k| 2e-4 * k as f64)) {
                let force = reach.min + fraction * (reach.max - reach.min);
                let guess = p.guess_by_activation(force, reach);
                assert!((0.0..=1.0).contains(&guess), "a = {a}: guess {guess}");
            }
        }
    }

    #[test]
    fn the_slope_approximates_the_force_s_derivative() {
        // Within 15 %: the steps' denominators are held, enough for Newton to converge fast.
        let m = muscle();
        let p = ForcePrediction::new(&m, start(&m, 0.2), 0.01);
        for u in [0.05, 0.4, 0.9] {
            let (_, slope) = p.force_and_slope(u);
            let difference = (p.force(u + 1e-6) - p.force(u - 1e-6)) / 2e-6;
            assert!(
                (slope - difference).abs() <= 0.15 * difference.abs(),
                "{u}: {slope} vs {difference}"
            );
        }
    }

    #[test]
    fn a_rigid_tendon_s_force_follows_its_activation_and_path() {
        use plant::muscle::millard::{MillardMuscle, MillardParameters};
        let mut p = MillardParameters::with_defaults(500.0, 0.1, 0.2, 0.0);
        p.ignore_tendon_compliance = true;
        let m = ArmMuscle::Millard(Box::new(MillardMuscle::new(p).unwrap()));
        let start = MuscleStart {
            activation: 0.2,
            fiber_length: 0.1,
            length: 0.3,
            lengthening_speed: -0.05,
            lengthening_acceleration: 0.2,
        };
        let prediction = ForcePrediction::new(&m, start, 0.01);
        let reach = prediction.reachable();
        assert!(reach.min < reach.max, "{reach:?}");
        let target = 0.5 * (reach.min + reach.max);
        let e = prediction.excitation_for(target, reach);
        assert!(
            e.reachable
                && (prediction.force(e.excitation) - target).abs() <= FORCE_TOLERANCE * 500.0
        );
        let (_, slope) = prediction.force_and_slope(0.5);
        let difference = (prediction.force(0.5 + 1e-6) - prediction.force(0.5 - 1e-6)) / 2e-6;
        assert!(
            (slope - difference).abs() <= 0.15 * difference.abs(),
            "{slope} {difference}"
        );
    }

    #[test]
    fn an_unreachable_force_gets_the_nearest_end_and_is_reported() {
        let m = muscle();
        let p = ForcePrediction::new(&m, start(&m, 0.2), 0.01);
        let reach = p.reachable();
        let high = p.excitation_for(reach.max + 50.0, reach);
        assert_eq!((high.excitation, high.reachable), (1.0, false));
        let low = p.excitation_for(reach.min - 50.0, reach);
        assert_eq!((low.excitation, low.reachable), (0.0, false));
    }
}

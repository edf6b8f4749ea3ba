//! Step 3's controlled ratios and section IV of the allocator (controllers::allocation): the
//! feasible set (19), the assist torque (20) and the nearest feasible ratios.

mod common;

use common::{allocator, elbow_model, reachable_torque, synthetic, Rng};
use controllers::allocation::feasibility::{actuator_torque, NominalBound};
use controllers::allocation::{assist_torque, FeasibleSet, Frame, SolverChoice};
use nalgebra::DVector;

#[test]
fn step_three_lands_near_the_requested_ratio() {
    // The paper's example: two muscles at 0.5, the others unchanged. With l = 2 coordinates
    // only two ratios are free (rank A_u ≤ l), so a raw request is met approximately; the
    // nearest feasible request (section IV) is met exactly.
    let model = elbow_model();
    let mut alloc = allocator(&model, SolverChoice::DualNewtonWithFallback);
    let mut rng = Rng(42);
    // Muscles 0 and 4 both flex coordinate 0 (synergists, like the paper's brachialis and
    // brachioradialis).
    let controlled = [0usize, 4];
    let ratios = DVector::from_fn(6, |j, _| if controlled.contains(&j) { 0.5 } else { 1.0 });
    let mut checked = 0;
    for _ in 0..20 {
        let tau = reachable_torque(&model, &mut rng);
        let frame = Frame {
            muscle_moment_arms: &model.a,
            actuator_moment_arms: &model.e,
            torque: &tau,
        };
        let Ok(raw) = alloc.allocate(&frame, &ratios) else {
            continue;
        };
        let nominal = raw.nominal.clone();
        let set = FeasibleSet::new(&model.a, &tau, alloc.muscle_program(), &nominal).unwrap();
        let answer = set
            .nearest_feasible_ratio(&ratios, Some((&model.e, &model.actuators)))
            .unwrap();
        let exact = alloc.allocate(&frame, &answer.nearest_ratios).unwrap();
        for j in 0..6 {
            if let Some(r) = exact.achieved_ratio(j, 1.0) {
                assert!(
                    (r - answer.nearest_ratios[j]).abs() <= 1e-6,
                    "muscle {j}: Step 3 ratio {r}, nearest feasible {}",
                    answer.nearest_ratios[j]
                );
            }
        }
        for &j in &controlled {
            if let Some(r) = raw.achieved_ratio(j, 1.0) {
                // The raw request moves the controlled muscles towards 0.5.
                assert!(r < 1.0 - 1e-9, "muscle {j} ratio {r}");
                println!(
                    "muscle {j}: requested 0.5, Step 3 gives {r:.3} (nearest feasible {:.3})",
                    answer.nearest_ratios[j]
                );
            }
        }
        checked += 1;
    }
    assert!(checked >= 10, "only {checked} frames were feasible");
}

#[test]
fn feasible_set_and_assist_torque() {
    let model = synthetic(4, 16, 51);
    let mut alloc = allocator(&model, SolverChoice::DualNewtonWithFallback);
    let mut rng = Rng(52);
    let tau = reachable_torque(&model, &mut rng);
    let nominal = alloc.nominal_forces(&model.a, &tau).unwrap();
    let set = FeasibleSet::new(&model.a, &tau, alloc.muscle_program(), &nominal).unwrap();

    // A small β: (19) gives f_d, which is in the set, and Step 3 reproduces it when the
    // actuators exert the assist of (20).
    // β is shrunk until the bound multipliers keep their signs and f_d stays in its bounds.
    let direction = DVector::from_vec(vec![0.05, -0.03, 0.02, -0.04]);
    let mut beta = direction * nominal.equality_multipliers.amax();
    let program = alloc.muscle_program().clone();
    let admissible = |beta: &DVector<f64>| {
        let f = set.desired_forces(beta).unwrap();
        set.multiplier_violation(beta) == 0.0
            && (0..16).all(|j| f[j] >= program.lower[j] && f[j] <= program.upper[j])
    };
    while !admissible(&beta) {
        beta *= 0.5;
    }
    let f_d = set.desired_forces(&beta).unwrap();
    assert!((&f_d - &nominal.x).amax() > 1e-3, "beta shrank to nothing");
    let membership = set.contains(&f_d, 1e-6).unwrap();
    assert!(membership.contained, "{membership:?}");

    let frame = Frame {
        muscle_moment_arms: &model.a,
        actuator_moment_arms: &model.e,
        torque: &tau,
    };
    let p = alloc.actuator_forces(&frame, &f_d).unwrap();
    let tau_a = assist_torque(&model.a, &f_d, &tau).unwrap();
    // Eq. (1): the actuators produce E p_d = τ0 − A f_d = −τ_a.
    assert!((&model.e * &p.x + &tau_a).amax() <= 1e-9 * tau.amax().max(1.0));
    assert_eq!(actuator_torque(&model.a, &f_d, &tau).unwrap(), -&tau_a);
    let controlled = alloc.controlled_forces(&frame, &p.x).unwrap();
    let d = (&controlled.x - &f_d).amax();
    assert!(d <= 1e-6, "Step 3 misses f_d of (19) by {d} N");

    // A vector outside the set: one free muscle changed alone.
    let free = set
        .classes()
        .iter()
        .position(|c| *c == NominalBound::Free)
        .unwrap();
    let mut outside = nominal.x.clone();
    outside[free] *= 0.5;
    assert!(!set.contains(&outside, 1e-6).unwrap().contained);

    // Feasibility of ratios: the ratios of a point of (19) are feasible (distance ~ 0); a
    // single-muscle request is not, and its nearest feasible ratios are.
    let ratios_in = DVector::from_fn(16, |j, _| {
        if nominal.x[j] > 1e-9 {
            f_d[j] / nominal.x[j]
        } else {
            1.0
        }
    });
    let answer = set.nearest_feasible_ratio(&ratios_in, None).unwrap();
    assert!(answer.feasible, "distance {}", answer.distance);
    let mut single = DVector::from_element(16, 1.0);
    single[free] = 0.5;
    let answer = set.nearest_feasible_ratio(&single, None).unwrap();
    assert!(!answer.feasible && answer.distance > 1e-3);
    assert!(
        set.contains(&answer.desired_forces, 1e-6)
            .unwrap()
            .contained
    );
    let again = set
        .nearest_feasible_ratio(&answer.nearest_ratios, None)
        .unwrap();
    assert!(again.feasible, "distance {}", again.distance);
}

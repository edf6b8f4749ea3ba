//! OpenSim's kinematics of a model: the body frames at a posture, each muscle's path over its
//! points and wrap objects (`path`, with the wrap algorithms in [`wrap`]), its length,
//! and moment arms.
//!
//! Moment arms follow OpenSim's `MomentArmSolver`: r = -dl/dq for each independent coordinate
//! asked for, with dependent coordinates moved through their couplings. They are computed as
//! OpenSim's virtual-work method does: the path found at the posture is held (its points fixed
//! on their bodies, moving path points moving with their coordinate), and the rate of its length
//! is the sum over straight segments of the unit direction dotted with the relative velocity of
//! the segment ends, the body point velocities from central differences of the (smooth)
//! kinematics with h = 1e-6 (each shifted pose composes again only the joints the shifted
//! coordinate moves). No derivative is taken through a wrap algorithm's branches. As in OpenSim's
//! `GeometryPath::addInEquivalentForces`, a segment with both ends on one body contributes
//! nothing, even when an end is a moving path point (so OpenSim's moment arm, and this one, can
//! differ from the length derivative where a moving point's neighbour is on its own body).
//! Where a moving path point's function has a kink (a PiecewiseLinearFunction knot) at the
//! posture, the moment arm jumps; the central difference gives the mean of the two one-sided
//! values, where OpenSim gives one of them. OpenSim 4's `PiecewiseLinearFunction::calcDerivative`
//! returns the slope of the segment its binary search stops at, the first one visited with
//! x_k <= q <= x_{k+1}: just off a knot the side q is on; exactly on an interior knot the
//! right-hand segment for some knots and the left-hand one for others (of three knots, the middle
//! one: right; of five, the fourth: left). So OpenSim's value at a knot follows the sign of the
//! round-off its assembler leaves in the coordinate, which is not a function of the posture: for
//! MoBL's BIClong and BICshort about pro_sup at pro_sup = 0 (one-sided values up to 1.6 mm apart),
//! OpenSim 4.6 gives the left value at some frames and the right at others depending on how the
//! state was assembled (see `plant/tests/opensim.rs`), so no one-sided rule here would reproduce
//! it; the mean is within half the jump of either.
mod path;
pub mod wrap;

use nalgebra::{DMatrix, Matrix3, Rotation3, Unit, Vector3};

use super::model::{
    GeometryPath, Joint, JointMotion, OsimModel, PointKind, Transform, TransformAxis,
};
use super::OsimError;
use path::{Node, PathState};

/// Body frames in ground at a posture (index 0 = ground).
struct Pose {
    /// Every coordinate's value, dependent ones included.
    coordinates: Vec<f64>,
    bodies: Vec<Transform>,
    /// Per coordinate: whether it differs from the pose's this one was composed from
    /// ([`OsimModel::pose_from`]); all true for a pose composed afresh.
    changed: Vec<bool>,
    /// Per body: whether its frame was composed again from that pose's; all true for a pose
    /// composed afresh.
    moved: Vec<bool>,
}

/// The coordinate step of the central differences that give the body point velocities.
const DERIVATIVE_STEP: f64 = 1e-6;

impl OsimModel {
    fn pose(&self, coordinates: Vec<f64>) -> Pose {
        let mut bodies = vec![Transform::identity(); self.bodies.len()];
        for joint in &self.joints {
            bodies[joint.child.body] = Self::child_frame(joint, &coordinates, &bodies);
        }
        Pose {
            changed: vec![true; coordinates.len()],
            moved: vec![true; bodies.len()],
            coordinates,
            bodies,
        }
    }

    /// The pose at `coordinates` from `base`, the pose at coordinates that differ from them in
    /// few places: only the joints that read a changed coordinate, or whose parent moved, are
    /// composed again; the others keep `base`'s frames, which are what [`Self::pose`] would
    /// compose from the same values. So this is [`Self::pose`] to the bit.
    fn pose_from(&self, base: &Pose, coordinates: Vec<f64>) -> Pose {
        let changed: Vec<bool> = coordinates
            .iter()
            .zip(&base.coordinates)
            .map(|(a, b)| a.to_bits() != b.to_bits())
            .collect();
        let mut moved = vec![false; self.bodies.len()];
        let mut bodies = base.bodies.clone();
        for joint in &self.joints {
            let reads_changed = match &joint.motion {
                JointMotion::Weld => false,
                JointMotion::Pin(c) => changed[*c],
                JointMotion::Custom(axes) => axes
                    .iter()
                    .any(|a| a.coordinate.is_some_and(|c| changed[c])),
            };
            if reads_changed || moved[joint.parent.body] {
                bodies[joint.child.body] = Self::child_frame(joint, &coordinates, &bodies);
                moved[joint.child.body] = true;
            }
        }
        Pose {
            coordinates,
            bodies,
            changed,
            moved,
        }
    }

    /// Whether `node` of a path found at `base` is where it was in `pose`, a pose composed
    /// from `base`: its body did not move and, for a moving path point, none of the
    /// coordinates of its location changed. Its location in `pose` is then its location in
    /// `base` to the bit.
    fn node_still(&self, path: &GeometryPath, node: Node, pose: &Pose) -> bool {
        if pose.moved[self.node_body(path, node)] {
            return false;
        }
        match node {
            Node::Point(i) => match &path.points[i].kind {
                PointKind::Moving { location } => location
                    .iter()
                    .all(|(_, c)| c.is_none_or(|c| !pose.changed[c])),
                PointKind::Fixed | PointKind::Conditional { .. } => true,
            },
            Node::Tangent { .. } => true,
        }
    }

    /// A joint's child body frame in ground, from its parent's in `bodies`.
    fn child_frame(joint: &Joint, coordinates: &[f64], bodies: &[Transform]) -> Transform {
        let motion = match &joint.motion {
            JointMotion::Weld => Transform::identity(),
            JointMotion::Pin(c) => Transform {
                rotation: *Rotation3::from_axis_angle(&Vector3::z_axis(), coordinates[*c]).matrix(),
                translation: Vector3::zeros(),
            },
            JointMotion::Custom(axes) => {
                let value = |a: &TransformAxis| {
                    a.function
                        .value(a.coordinate.map_or(0.0, |c| coordinates[c]))
                };
                let mut rotation = Matrix3::identity();
                for a in &axes[..3] {
                    let angle = value(a);
                    if angle != 0.0 {
                        rotation *=
                            *Rotation3::from_axis_angle(&Unit::new_normalize(a.axis), angle)
                                .matrix();
                    }
                }
                let mut translation = Vector3::zeros();
                for a in &axes[3..] {
                    translation += value(a) * a.axis;
                }
                Transform {
                    rotation,
                    translation,
                }
            }
        };
        bodies[joint.parent.body]
            .compose(&joint.parent.offset)
            .compose(&motion)
            .compose(&joint.child.offset.inverse())
    }

    pub fn muscle_lengths(&self, q_independent: &[f64]) -> Result<Vec<f64>, OsimError> {
        let pose = self.pose(self.all_coordinates(q_independent)?);
        Ok(self
            .paths
            .iter()
            .map(|path| {
                let state = self.compute_path(path, &pose);
                self.path_length(path, &state, &pose)
            })
            .collect())
    }

    /// The path of muscle `muscle` at a posture: each active point and wrap tangent point
    /// (named `<wrap object>/1` and `/2`) with its location in ground.
    pub fn path_in_ground(
        &self,
        q_independent: &[f64],
        muscle: usize,
    ) -> Result<Vec<(String, Vector3<f64>)>, OsimError> {
        let pose = self.pose(self.all_coordinates(q_independent)?);
        let path = &self.paths[muscle];
        let state = self.compute_path(path, &pose);
        Ok(state
            .nodes
            .iter()
            .map(|&n| {
                let name = match n {
                    Node::Point(i) => path.points[i].name.clone(),
                    Node::Tangent { wrap, second } => format!(
                        "{}/{}",
                        self.wrap_names[path.wraps[wrap].wrap_object],
                        if second { 2 } else { 1 }
                    ),
                };
                (name, self.node_reported(path, &state, n, &pose))
            })
            .collect())
    }

    /// Moment arms at a posture: n_independent x n_muscles, OpenSim's sign (r = -dl/dq).
    pub fn moment_arms(&self, q_independent: &[f64]) -> Result<DMatrix<f64>, OsimError> {
        Ok(self.lengths_and_moment_arms(q_independent)?.1)
    }

    /// Muscle-tendon lengths and moment arms at a posture from one path computation per
    /// muscle: what [`OsimModel::muscle_lengths`] and [`OsimModel::moment_arms`] give.
    pub fn lengths_and_moment_arms(
        &self,
        q_independent: &[f64],
    ) -> Result<(Vec<f64>, DMatrix<f64>), OsimError> {
        let all: Vec<usize> = (0..self.paths.len()).collect();
        let every: Vec<usize> = (0..self.independent.len()).collect();
        self.lengths_and_moment_arms_about(q_independent, &all, &every, false)
    }

    /// Per muscle, the number of pieces [`OsimModel::piece_lengths_and_moment_arms`] cuts its
    /// path into: one more than its interior points that are always on the path (fixed and
    /// moving points, not conditional ones).
    pub fn path_pieces(&self) -> Vec<usize> {
        self.paths.iter().map(GeometryPath::pieces).collect()
    }

    /// [`OsimModel::lengths_and_moment_arms`] of each piece of the paths of `muscles`
    /// (columns: the first muscle's pieces from its origin, then the next one's, ...; see
    /// [`OsimModel::path_pieces`]): a muscle's length and moment arms are the sums of its
    /// pieces'. A path is cut at its interior points that are always on it, so that each wrap
    /// tangent point, which lies between two path points, falls in one piece. A piece ending on
    /// bodies that fewer coordinates move between depends on fewer coordinates than its muscle.
    ///
    /// # Panics
    /// If a muscle index is not one of the model's.
    pub fn piece_lengths_and_moment_arms(
        &self,
        q_independent: &[f64],
        muscles: &[usize],
    ) -> Result<(Vec<f64>, DMatrix<f64>), OsimError> {
        let every: Vec<usize> = (0..self.independent.len()).collect();
        self.lengths_and_moment_arms_about(q_independent, muscles, &every, true)
    }

    /// Lengths and moment arms of the paths of `muscles` (whole, or per piece where `split`,
    /// as [`OsimModel::piece_lengths_and_moment_arms`] gives them) about the independent
    /// coordinates `coordinates` only (indices into the posture, one row each, in that order):
    /// the rows [`OsimModel::lengths_and_moment_arms`] gives for them, to the bit, without the
    /// poses of the others' differences.
    ///
    /// # Panics
    /// If a muscle or coordinate index is not one of the model's.
    pub fn lengths_and_moment_arms_about(
        &self,
        q_independent: &[f64],
        muscles: &[usize],
        coordinates: &[usize],
        split: bool,
    ) -> Result<(Vec<f64>, DMatrix<f64>), OsimError> {
        assert!(
            coordinates.iter().all(|&j| j < self.independent.len()),
            "a coordinate index beyond the posture"
        );
        let paths: Vec<&GeometryPath> = muscles.iter().map(|&m| &self.paths[m]).collect();
        let pose = self.pose(self.all_coordinates(q_independent)?);
        let states: Vec<PathState> = paths.iter().map(|p| self.compute_path(p, &pose)).collect();
        // Per muscle: its columns and, where split, the piece of each segment (pair of nodes);
        // unsplit, every segment is in the muscle's one column.
        let widths: Vec<usize> = paths
            .iter()
            .map(|p| if split { p.pieces() } else { 1 })
            .collect();
        let first: Vec<usize> = widths
            .iter()
            .scan(0, |next, &w| Some(std::mem::replace(next, *next + w)))
            .collect();
        let columns = widths.iter().sum();
        let segment_pieces: Vec<Vec<usize>> = if split {
            paths
                .iter()
                .zip(&states)
                .map(|(path, state)| path.segment_pieces(state))
                .collect()
        } else {
            Vec::new()
        };
        let piece = |m: usize, s: usize| if split { segment_pieces[m][s] } else { 0 };
        let mut lengths = vec![0.0; columns];
        for (m, (path, state)) in paths.iter().zip(&states).enumerate() {
            let out = &mut lengths[first[m]..];
            self.add_segment_lengths(path, state, &pose, |s| piece(m, s), out);
        }
        let directions: Vec<Vec<Option<Vector3<f64>>>> = paths
            .iter()
            .zip(&states)
            .map(|(path, state)| self.working_directions(path, state, &pose))
            .collect();
        let mut arms = DMatrix::zeros(coordinates.len(), columns);
        let (mut rates, mut velocities) = (Vec::new(), Vec::new());
        for (row, &j) in coordinates.iter().enumerate() {
            let shifted = |delta: f64| {
                let q =
                    self.all_coordinates_shifted(&pose.coordinates, j, q_independent[j] + delta);
                self.pose_from(&pose, q)
            };
            let plus = shifted(DERIVATIVE_STEP);
            let minus = shifted(-DERIVATIVE_STEP);
            for (m, (path, state)) in paths.iter().zip(&states).enumerate() {
                let working = &directions[m];
                self.node_velocities(
                    path,
                    state,
                    working,
                    [&pose, &plus, &minus],
                    &mut velocities,
                );
                rates.clear();
                rates.resize(widths[m], 0.0);
                for (s, direction) in working.iter().enumerate() {
                    if let Some(direction) = direction {
                        rates[piece(m, s)] += direction.dot(&(velocities[s + 1] - velocities[s]));
                    }
                }
                for (p, rate) in rates.iter().enumerate() {
                    arms[(row, first[m] + p)] = -rate;
                }
            }
        }
        Ok((lengths, arms))
    }

    /// Per segment of a path found at `pose`, the unit direction along which its tension acts
    /// on its ends, from the reported locations as in OpenSim's
    /// `GeometryPath::addInEquivalentForces`; `None` for a segment that does no work: over a
    /// wrap's surface, or with both ends on one body (even when an end is a moving path point).
    fn working_directions(
        &self,
        path: &GeometryPath,
        state: &PathState,
        pose: &Pose,
    ) -> Vec<Option<Vector3<f64>>> {
        state
            .nodes
            .windows(2)
            .map(|pair| {
                let (a, b) = (pair[0], pair[1]);
                if let (Node::Tangent { wrap: wa, .. }, Node::Tangent { wrap: wb, .. }) = (a, b) {
                    if wa == wb {
                        return None;
                    }
                }
                if self.node_body(path, a) == self.node_body(path, b) {
                    return None;
                }
                Some(
                    (self.node_reported(path, state, b, pose)
                        - self.node_reported(path, state, a, pose))
                    .normalize(),
                )
            })
            .collect()
    }

    /// Each node's velocity per unit of the shifted coordinate, by the central difference of
    /// its locations in `plus` and `minus` (poses composed from `base`, the one the path was
    /// found at), held where the force acts: a tangent point at its current location on its
    /// body. Zero for a node that ends no working segment (`working`, per segment).
    fn node_velocities(
        &self,
        path: &GeometryPath,
        state: &PathState,
        working: &[Option<Vector3<f64>>],
        [base, plus, minus]: [&Pose; 3],
        velocities: &mut Vec<Vector3<f64>>,
    ) {
        let at = |n: Node, shifted: &Pose| {
            if self.node_still(path, n, shifted) {
                self.node_at_posture(path, state, n, base)
            } else {
                self.node_ground(path, state, n, shifted)
            }
        };
        velocities.clear();
        velocities.extend(state.nodes.iter().enumerate().map(|(k, &n)| {
            let works =
                |s: Option<usize>| s.is_some_and(|s| working.get(s).is_some_and(Option::is_some));
            if works(k.checked_sub(1)) || works(Some(k)) {
                (at(n, plus) - at(n, minus)) / (2.0 * DERIVATIVE_STEP)
            } else {
                Vector3::zeros()
            }
        }));
    }
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;

    use super::*;

    /// Every body frame of `a` and `b`, as bits.
    fn bits(pose: &Pose) -> Vec<u64> {
        pose.bodies
            .iter()
            .flat_map(|t| t.rotation.iter().chain(t.translation.iter()))
            .map(|v| v.to_bits())
            .collect()
    }

    /// A pose composed again from a nearby one is the whole pose to the bit, for each
    /// independent coordinate shifted by the moment arms' ±h and by a large step (the MoBL
    /// forearm's wrist coordinates drive coupled ones; arm26 has pin joints), and so are the
    /// coordinates its couplers give.
    #[test]
    fn a_pose_from_another_is_the_whole_pose() {
        let shared =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/models/opensim");
        for name in ["arm26.osim", "reference/MOBL_ARMS_41_forearm.osim"] {
            let path = shared.join(name);
            if !path.exists() {
                println!(
                    "skipped: {} is absent (../shared is not in this checkout)",
                    path.display()
                );
                continue;
            }
            let model = OsimModel::from_file(&path).unwrap();
            let q: Vec<f64> = model
                .independent_coordinates()
                .iter()
                .map(|c| c.default_value + 0.1)
                .collect();
            let base = model.pose(model.all_coordinates(&q).unwrap());
            for j in 0..q.len() {
                for delta in [DERIVATIVE_STEP, -DERIVATIVE_STEP, 0.3] {
                    let mut shifted = q.clone();
                    shifted[j] += delta;
                    let coordinates = model.all_coordinates(&shifted).unwrap();
                    let from_base = model.all_coordinates_shifted(&base.coordinates, j, shifted[j]);
                    assert_eq!(
                        from_base.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        coordinates.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        "{name}: the couplers' coordinates with coordinate {j} by {delta}"
                    );
                    let whole = model.pose(coordinates.clone());
                    let from = model.pose_from(&base, coordinates);
                    assert_eq!(
                        bits(&from),
                        bits(&whole),
                        "{name}: coordinate {j} by {delta}"
                    );
                }
            }
        }
    }

    /// The models with many wrap objects in ../shared (the full MoBL model, its forearm, arm26),
    /// each loaded, with its name; none, with a message, without ../shared.
    fn wrapping_models() -> Vec<(&'static str, OsimModel)> {
        let shared =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/models/opensim");
        let names = [
            "MOBL_ARMS_41.osim",
            "reference/MOBL_ARMS_41_forearm.osim",
            "arm26.osim",
        ];
        names
            .into_iter()
            .filter_map(|name| {
                let path = shared.join(name);
                if !path.exists() {
                    println!(
                        "skipped: {} is absent (../shared is not in this checkout)",
                        path.display()
                    );
                    return None;
                }
                Some((name, OsimModel::from_file(&path).unwrap()))
            })
            .collect()
    }

    /// A posture drawn uniformly over the independent coordinates' ranges (within ±3).
    fn random_posture(
        model: &OsimModel,
        rng: &mut crate::models::path_surrogate::SplitMix,
    ) -> Vec<f64> {
        model
            .independent_coordinates()
            .iter()
            .map(|c| {
                let (lo, hi) = (c.range.0.max(-3.0), c.range.1.min(3.0));
                if hi > lo {
                    lo + (hi - lo) * rng.uniform()
                } else {
                    lo
                }
            })
            .collect()
    }

    /// Passing over the wrapped segments whose length change is bound to exceed the least one
    /// found changes no bit of any length or moment arm: the full MoBL model (cylinders, tori,
    /// spheres and ellipsoids over the shoulder, elbow and wrist), its forearm and arm26 at
    /// random postures over their ranges, against deciding and solving every segment on every
    /// pass in the path's order and keeping the first least change. Skipped without
    /// ../shared.
    #[test]
    fn passing_over_bounded_wraps_changes_no_bit() {
        use crate::models::path_surrogate::SplitMix;
        use path::segment_tests::{IN_PATH_ORDER, PASSED_OVER};
        let mut rng = SplitMix(11);
        for (name, model) in wrapping_models() {
            let passed_before = PASSED_OVER.with(Cell::get);
            for _ in 0..40 {
                let q = random_posture(&model, &mut rng);
                let bits = |(lengths, arms): (Vec<f64>, DMatrix<f64>)| -> Vec<u64> {
                    lengths
                        .iter()
                        .chain(arms.iter())
                        .map(|v| v.to_bits())
                        .collect()
                };
                let passing = bits(model.lengths_and_moment_arms(&q).unwrap());
                IN_PATH_ORDER.with(|f| f.set(true));
                let every = bits(model.lengths_and_moment_arms(&q).unwrap());
                IN_PATH_ORDER.with(|f| f.set(false));
                assert_eq!(passing, every, "{name} at {q:?}");
            }
            if name.starts_with("MOBL") {
                assert!(
                    PASSED_OVER.with(Cell::get) > passed_before,
                    "{name}: no candidate was ever passed over"
                );
            }
        }
    }

    /// Each node's velocity, where a working segment ends on it, is the central difference of
    /// its locations composed afresh in the shifted poses, to the bit (a node left where it was
    /// takes its base location; a shifted pose recomposes only what moved): the MoBL models and
    /// arm26 at random postures, every muscle, every coordinate. Skipped without ../shared.
    #[test]
    fn node_velocities_are_the_central_differences_of_fresh_poses() {
        use crate::models::path_surrogate::SplitMix;
        let mut rng = SplitMix(5);
        for (name, model) in wrapping_models() {
            let mut velocities = Vec::new();
            for _ in 0..10 {
                let q = random_posture(&model, &mut rng);
                let pose = model.pose(model.all_coordinates(&q).unwrap());
                for j in 0..q.len() {
                    let fresh = |delta: f64| {
                        let mut shifted = q.clone();
                        shifted[j] += delta;
                        model.pose(model.all_coordinates(&shifted).unwrap())
                    };
                    let composed = |delta: f64| {
                        let c = model.all_coordinates_shifted(&pose.coordinates, j, q[j] + delta);
                        model.pose_from(&pose, c)
                    };
                    let (plus, minus) = (composed(DERIVATIVE_STEP), composed(-DERIVATIVE_STEP));
                    let (fresh_plus, fresh_minus) =
                        (fresh(DERIVATIVE_STEP), fresh(-DERIVATIVE_STEP));
                    for path in &model.paths {
                        let state = model.compute_path(path, &pose);
                        let working = model.working_directions(path, &state, &pose);
                        model.node_velocities(
                            path,
                            &state,
                            &working,
                            [&pose, &plus, &minus],
                            &mut velocities,
                        );
                        for (k, &node) in state.nodes.iter().enumerate() {
                            let ends_working = (k > 0 && working[k - 1].is_some())
                                || working.get(k).is_some_and(Option::is_some);
                            if !ends_working {
                                continue;
                            }
                            let expected = (model.node_ground(path, &state, node, &fresh_plus)
                                - model.node_ground(path, &state, node, &fresh_minus))
                                / (2.0 * DERIVATIVE_STEP);
                            assert_eq!(
                                velocities[k].map(f64::to_bits),
                                expected.map(f64::to_bits),
                                "{name}: node {k} of a path about coordinate {j} at {q:?}"
                            );
                        }
                    }
                }
            }
        }
    }
}

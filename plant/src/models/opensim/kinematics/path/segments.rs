//! The wrap solutions of one path computation's segments: the solutions kept per PathWrap and
//! segment ends, a segment's wrap decided up to its surface path, and the choice of the wrapped
//! segment whose length grows least, which runs the surface paths (nearly all of a wrap's
//! cost) only of the segments that a lower bound does not already rule out.

use nalgebra::Vector3;

use super::super::wrap::{self, CylinderWrap, TorusWrap, WrapOutcome, WrapStatus};
use crate::models::opensim::model::{Transform, WrapObject};

/// The wrap solutions of one path computation, by PathWrap and segment ends (their bits): a
/// later pass that offers a PathWrap the same segment again (both ends fixed points, or tangent
/// points that did not move) takes the solution it got, decided or finished, which is a
/// function of those alone at one posture, instead of solving it again.
pub(super) struct SolvedSegments(Vec<(usize, [u64; 6], Pending)>);

impl SolvedSegments {
    pub(super) fn with_capacity(segments: usize) -> Self {
        Self(Vec::with_capacity(segments))
    }

    fn key(a: &Vector3<f64>, b: &Vector3<f64>) -> [u64; 6] {
        [a.x, a.y, a.z, b.x, b.y, b.z].map(f64::to_bits)
    }

    fn slot(&self, w: usize, key: &[u64; 6]) -> Option<usize> {
        self.0.iter().position(|(v, k, _)| *v == w && k == key)
    }

    /// PathWrap `w`'s wrap of the segment a..b as kept, or as `decide` gives it (then kept).
    pub(super) fn get_or_decide(
        &mut self,
        w: usize,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
        decide: impl FnOnce() -> Pending,
    ) -> Pending {
        #[cfg(test)]
        if tests::IN_PATH_ORDER.with(std::cell::Cell::get) {
            return decide();
        }
        let key = Self::key(a, b);
        if let Some(i) = self.slot(w, &key) {
            return self.0[i].2;
        }
        let pending = decide();
        self.0.push((w, key, pending));
        pending
    }

    /// `pending`, PathWrap `w`'s wrap of the segment a..b, finished (in the wrap object's body
    /// frame); a helix it runs is kept in place of the decision [`Self::get_or_decide`] kept.
    pub(super) fn finish(
        &mut self,
        w: usize,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
        pending: Pending,
        object: &WrapObject,
    ) -> WrapOutcome {
        if let Pending::Done(outcome) = pending {
            return outcome;
        }
        let outcome = pending.finish(object);
        let key = Self::key(a, b);
        match self.slot(w, &key) {
            Some(i) => self.0[i].2 = Pending::Done(outcome),
            None => self.0.push((w, key, Pending::Done(outcome))),
        }
        outcome
    }
}

/// A segment's wrap decided up to its surface path: finished (in the wrap object's body
/// frame), or a cylinder's or torus' helix still to run.
#[derive(Debug, Clone, Copy)]
pub(super) enum Pending {
    Done(WrapOutcome),
    Cylinder(CylinderWrap),
    Torus(TorusWrap),
}

/// A wrapped segment of a PathWrap's range: its ends as the wrap algorithm takes them and as
/// the length change reads them (the tangent points' first reported locations).
pub(super) struct Candidate {
    pub(super) segment: usize,
    pub(super) ends: (Vector3<f64>, Vector3<f64>),
    pub(super) reported: (Vector3<f64>, Vector3<f64>),
    pub(super) pending: Pending,
    /// The lower bound of its length change ([`Pending::added_length_bound`]).
    pub(super) bound: f64,
}

/// What the lower bound of a candidate's length change is allowed to exceed the least change
/// by before the candidate is passed over (m): far above the round-off of either.
const BOUND_MARGIN: f64 = 1e-9;

impl Pending {
    pub(super) fn status(&self) -> WrapStatus {
        match self {
            Pending::Done(outcome) => outcome.status,
            Pending::Cylinder(cylinder) => cylinder.status(),
            Pending::Torus(_) => WrapStatus::Wrapped,
        }
    }

    /// An outcome in the wrap object's frame moved into its body's.
    pub(super) fn in_body(object: &WrapObject, mut outcome: WrapOutcome) -> WrapOutcome {
        outcome.r1 = object.pose.apply(&outcome.r1);
        outcome.r2 = object.pose.apply(&outcome.r2);
        outcome
    }

    fn finish(self, object: &WrapObject) -> WrapOutcome {
        match self {
            Pending::Done(outcome) => outcome,
            Pending::Cylinder(cylinder) => Self::in_body(object, cylinder.finish()),
            Pending::Torus(torus) => Self::in_body(object, torus.finish()),
        }
    }

    /// A lower bound on how much the wrap lengthens the straight segment between the reported
    /// ends ra, rb (ground), where `body` is the wrap object's body frame in ground
    /// ([`wrap::lengthening_bound`] on the cylinder that holds a cylinder's or torus' tangent
    /// points); 0 for the other shapes.
    pub(super) fn added_length_bound(
        &self,
        object: &WrapObject,
        body: &Transform,
        (ra, rb): (Vector3<f64>, Vector3<f64>),
    ) -> f64 {
        let (point, axis, radius) = match self {
            Pending::Done(_) => return 0.0,
            Pending::Cylinder(cylinder) => cylinder.cylinder(),
            Pending::Torus(torus) => torus.cylinder(),
        };
        let point = body.apply(&object.pose.apply(&point));
        let axis = body.rotation * (object.pose.rotation * axis);
        wrap::lengthening_bound(&point, &axis, radius, &ra, &rb)
    }
}

/// How much `outcome` (in the wrap object's `body` frame) lengthens the straight segment
/// between the reported ends ra, rb (ground).
fn length_change(
    body: &Transform,
    (ra, rb): (Vector3<f64>, Vector3<f64>),
    outcome: &WrapOutcome,
) -> f64 {
    (ra - body.apply(&outcome.r1)).norm()
        + outcome.surface_length
        + (rb - body.apply(&outcome.r2)).norm()
        - (ra - rb).norm()
}

/// Of the wrapped segments, the one whose length the wrap grows least (the first of equals,
/// as a pass over them in order finds it), finishing only those whose lower bound
/// ([`Pending::added_length_bound`]) does not already exceed the least change found.
pub(super) fn least_change(
    object: &WrapObject,
    body: &Transform,
    mut wrapped: Vec<Candidate>,
    w: usize,
    solved: &mut SolvedSegments,
) -> Option<(usize, WrapOutcome)> {
    #[cfg(test)]
    if tests::IN_PATH_ORDER.with(std::cell::Cell::get) {
        return tests::least_change_in_path_order(object, body, wrapped, w, solved);
    }
    // Stable: candidates of equal bounds stay in the path's order.
    wrapped.sort_by(|x, y| x.bound.total_cmp(&y.bound));
    let mut best: Option<(usize, f64, WrapOutcome)> = None;
    for c in wrapped {
        if best.is_some_and(|(_, least, _)| c.bound > least + BOUND_MARGIN) {
            #[cfg(test)]
            tests::PASSED_OVER.with(|n| n.set(n.get() + 1));
            break;
        }
        let outcome = solved.finish(w, &c.ends.0, &c.ends.1, c.pending, object);
        let change = length_change(body, c.reported, &outcome);
        let better = match best {
            None => change < f64::INFINITY,
            Some((segment, least, _)) => change < least || (change == least && c.segment < segment),
        };
        if better {
            best = Some((c.segment, change, outcome));
        }
    }
    best.map(|(segment, _, outcome)| (segment, outcome))
}

#[cfg(test)]
pub(in crate::models::opensim::kinematics) mod tests {
    use std::cell::Cell;

    use super::*;
    use crate::models::opensim::model::Shape;
    use crate::models::opensim::wrap::{CylinderTangents, Quadrant};

    thread_local! {
        /// Makes every segment decided afresh ([`SolvedSegments::get_or_decide`] keeps none)
        /// and [`least_change`] solve every candidate in the path's order and keep the first of
        /// the least changes: solving each segment in turn, on every pass.
        pub static IN_PATH_ORDER: Cell<bool> = const { Cell::new(false) };
        /// How many of [`least_change`]'s calls passed over candidates.
        pub static PASSED_OVER: Cell<usize> = const { Cell::new(0) };
    }

    /// The bound in ground holds for wrap objects posed in their bodies and bodies posed in
    /// ground, with reported ends off the ends the wrap was solved for (a tangent point first
    /// reported before a later pass moved it): a candidate passed over cannot have grown less.
    #[test]
    fn the_bound_in_ground_holds_for_posed_wraps_and_moved_ends() {
        use nalgebra::Rotation3;

        use crate::models::path_surrogate::SplitMix;
        let mut rng = SplitMix(3);
        let mut vector = |scale: f64| {
            Vector3::new(
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
            ) * scale
        };
        let transform = |v: &mut dyn FnMut(f64) -> Vector3<f64>| Transform {
            rotation: *Rotation3::from_scaled_axis(v(6.0)).matrix(),
            translation: v(0.5),
        };
        let (mut checked, mut positive) = (0, 0);
        for k in 0..20_000 {
            let object = WrapObject {
                body: 0,
                pose: transform(&mut vector),
                active: true,
                quadrant: None,
                shape: if k % 2 == 0 {
                    Shape::Cylinder {
                        radius: 0.01,
                        length: 0.3,
                    }
                } else {
                    Shape::Torus {
                        inner_radius: 0.008,
                        outer_radius: 0.016,
                    }
                },
            };
            let body = transform(&mut vector);
            let centre = body.apply(&object.pose.apply(&Vector3::zeros()));
            let (ga, gb) = (centre + vector(0.2), centre + vector(0.2));
            let (p1, p2) = (
                object.pose.apply_inverse(&body.apply_inverse(&ga)),
                object.pose.apply_inverse(&body.apply_inverse(&gb)),
            );
            let quadrant = Some(Quadrant {
                axis: k % 3,
                sign: 1.0,
            });
            let pending = match object.shape {
                Shape::Cylinder { radius, length } => {
                    match wrap::prepare_cylinder(
                        &p1,
                        &p2,
                        radius,
                        length,
                        quadrant,
                        CylinderTangents::Refined,
                    ) {
                        Ok(c) => Pending::Cylinder(c),
                        Err(_) => continue,
                    }
                }
                Shape::Torus {
                    inner_radius,
                    outer_radius,
                } => match wrap::prepare_torus(&p1, &p2, inner_radius, outer_radius, None) {
                    Some(t) => Pending::Torus(t),
                    None => continue,
                },
                _ => unreachable!(),
            };
            let reported = if k % 3 == 0 {
                (ga, gb)
            } else {
                (ga + vector(0.01), gb + vector(0.01))
            };
            let bound = pending.added_length_bound(&object, &body, reported);
            let outcome = pending.finish(&object);
            let change = length_change(&body, reported, &outcome);
            assert!(
                bound <= change + 1e-12,
                "bound {bound} above the change {change}"
            );
            checked += 1;
            positive += usize::from(bound > 1e-3);
        }
        assert!(
            checked > 2000 && positive > checked / 20,
            "{checked} {positive}"
        );
    }

    /// The wrapped segment whose length grows least, every candidate solved in turn.
    pub(super) fn least_change_in_path_order(
        object: &WrapObject,
        body: &Transform,
        wrapped: Vec<Candidate>,
        w: usize,
        solved: &mut SolvedSegments,
    ) -> Option<(usize, WrapOutcome)> {
        let mut best = None;
        let mut smallest_change = f64::INFINITY;
        for c in wrapped {
            let outcome = solved.finish(w, &c.ends.0, &c.ends.1, c.pending, object);
            let change = length_change(body, c.reported, &outcome);
            if change < smallest_change {
                best = Some((c.segment, outcome));
                smallest_change = change;
            }
        }
        best
    }
}

//! OpenSim's wrap algorithms, one straight segment `p1 -> p2` over one obstacle, in the
//! obstacle's own frame (OpenSim 4.6 `WrapCylinder`, `WrapEllipsoid`, `WrapSphere`,
//! `WrapTorus::wrapLine`, re-implemented from their documented behaviour):
//!
//! - cylinder (axis z, centred, finite `length`): preliminary tangent points from the circle
//!   tangents in the plane of each end point, chosen by quadrant or by the shortest arc, slid along
//!   the axis onto the plane through both end points and the apex; the surface path is a helix,
//!   whose tangent points are then slid until both straight parts are tangent to it within 0.1°
//!   (OpenSim skips that last refinement for a path with a single wrap object when no visualizer
//!   is running, which is how its moment-arm tools run; [`CylinderTangents`] says which);
//! - ellipsoid: wraps only when the segment pierces it; the wrap plane passes through both end
//!   points and a point `c1` on the surface (the "hybrid" blend of the axis-aligned cross-section
//!   and the fan of closest points, "midpoint" or "axial" as the PathWrap asks); tangent points in
//!   that plane, the surface path along the plane's cross-section ellipse;
//! - sphere: wraps when the segment pierces it (or on the constrained side), along the great
//!   circle through both tangent points;
//! - torus: the path threads the hole; a cylinder of the tube radius is placed tangent to the
//!   torus' centre circle at the point OpenSim's circle search finds, and the cylinder wrap runs
//!   there, restricted to its +x side (the hole's side), as OpenSim's cylinder is.
mod cylinder;
mod ellipsoid;
mod sphere;
mod torus;

use nalgebra::Vector3;

pub use cylinder::wrap_cylinder;
pub(crate) use cylinder::{prepare_cylinder, CylinderWrap};
pub use ellipsoid::wrap_ellipsoid;
pub use sphere::wrap_sphere;
pub use torus::wrap_torus;
pub(crate) use torus::{prepare_torus, TorusWrap};

/// OpenSim's wrap outcomes (`WrapObject::WrapAction`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WrapStatus {
    /// An end point lies inside the obstacle.
    InsideRadius,
    /// No wrapping.
    NoWrap,
    /// Wrapped; other segments may wrap with a smaller length change.
    Wrapped,
    /// The straight segment pierces the obstacle: this segment must wrap.
    Mandatory,
}

/// Tangent points (obstacle frame) and the length over the surface.
#[derive(Debug, Clone, Copy)]
pub struct WrapOutcome {
    pub status: WrapStatus,
    pub r1: Vector3<f64>,
    pub r2: Vector3<f64>,
    pub surface_length: f64,
    /// False when OpenSim produces no surface points (the wrap is then discarded).
    pub has_surface_points: bool,
}

impl WrapOutcome {
    pub(super) fn none(status: WrapStatus) -> Self {
        Self {
            status,
            r1: Vector3::zeros(),
            r2: Vector3::zeros(),
            surface_length: 0.0,
            has_surface_points: false,
        }
    }
}

/// The half of the obstacle a wrap is restricted to: axis (0, 1, 2) and sign (+1, -1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quadrant {
    pub axis: usize,
    pub sign: f64,
}

/// How the ellipsoid's wrap plane is chosen (`PathWrap::method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EllipsoidMethod {
    Hybrid,
    Midpoint,
    Axial,
}

/// Whether the cylinder's tangent points are refined to tangency with the helix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CylinderTangents {
    /// Slide the tangent points until tangent within 0.1° (OpenSim with several wrap objects).
    Refined,
    /// Keep the preliminary tangent points (OpenSim, single wrap object, no visualizer).
    Preliminary,
}

pub(super) fn dsign(v: f64) -> f64 {
    if v >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

pub(super) fn normalize_or_zero(v: Vector3<f64>) -> Vector3<f64> {
    let n = v.norm();
    if n < 1e-300 {
        Vector3::zeros()
    } else {
        v / n
    }
}

/// Closest point on the line through `line_point` with direction `direction` to `point`, and the
/// parameter along the (non-normalized) direction.
pub(super) fn closest_on_line(
    point: &Vector3<f64>,
    line_point: &Vector3<f64>,
    direction: &Vector3<f64>,
) -> (Vector3<f64>, f64) {
    let d2 = direction.norm_squared();
    if d2 < 1e-300 {
        return (*line_point, 0.0);
    }
    let t = (point - line_point).dot(direction) / d2;
    (line_point + t * direction, t)
}

/// Closest points of the lines p1p2 and p3p4 and their parameters (0..1 on each segment).
pub(super) fn intersect_lines(
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    p3: &Vector3<f64>,
    p4: &Vector3<f64>,
) -> (Vector3<f64>, f64, Vector3<f64>, f64) {
    let d1 = p2 - p1;
    let d2 = p4 - p3;
    let cross = d1.cross(&d2);
    let denominator = cross.norm_squared();
    if denominator < 1e-300 {
        return (*p1, 0.0, *p3, 0.0);
    }
    let w = p3 - p1;
    let s = w.cross(&d2).dot(&cross) / denominator;
    let t = w.cross(&d1).dot(&cross) / denominator;
    (p1 + s * d1, s, p3 + t * d2, t)
}

/// A lower bound on how much a path from `a` to `b` that touches the lateral surface of a
/// cylinder (axis through `point` along the unit `axis`, `radius`, whose sign the wrap
/// algorithms ignore) is longer than the segment a..b; 0 where the segment comes within the
/// radius of the axis.
///
/// A cylinder's and a torus' wrap keeps its tangent points R1, R2 on such a cylinder (they
/// only slide along its axis) and its surface path is at least the chord R1R2, so the
/// wrapped length is at least |a - R1| + |R1 - b| (triangle inequality). For a point X at
/// distance at least e from the segment, of length L, that sum is at least sqrt(L² + 4e²):
/// with equality on the perpendicular bisector at distance e; beyond an end the angle there is
/// obtuse, so the far end is at least sqrt(L² + e²) away. And e is the distance between the
/// axis and the segment less the radius.
pub(crate) fn lengthening_bound(
    point: &Vector3<f64>,
    axis: &Vector3<f64>,
    radius: f64,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
) -> f64 {
    let across = |v: Vector3<f64>| v - v.dot(axis) * axis;
    let start = across(a - point);
    let direction = across(b - a);
    let along = direction.norm_squared();
    let s = if along > 0.0 {
        (-start.dot(&direction) / along).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let e = ((start + s * direction).norm() - radius.abs()).max(0.0);
    let length = (b - a).norm();
    // sqrt(L² + 4e²) - L without the cancellation; NaN (a degenerate segment) gives 0.
    (4.0 * e * e / ((length * length + 4.0 * e * e).sqrt() + length)).max(0.0)
}

/// Which tangent point candidates to pair, (index into `n1`, index into `n2`): the pair whose
/// unit directions are closest (the largest dot product), ties resolved in OpenSim's order.
pub(super) fn closest_directions(n1: [Vector3<f64>; 2], n2: [Vector3<f64>; 2]) -> (usize, usize) {
    let dot1 = n1[0].dot(&n2[0]);
    let dot2 = n1[0].dot(&n2[1]);
    let dot3 = n1[1].dot(&n2[0]);
    let dot4 = n1[1].dot(&n2[1]);
    if dot1 > dot2 && dot1 > dot3 && dot1 > dot4 {
        (0, 0)
    } else if dot2 > dot3 && dot2 > dot4 {
        (0, 1)
    } else if dot3 > dot4 {
        (1, 0)
    } else {
        (1, 1)
    }
}

/// The status of a wrap restricted to `quadrant`, as OpenSim decides it when an end point is on
/// the quadrant's side: mandatory when the segment pierces the obstacle, wrapped when its ends
/// lie on both sides and its point nearest the obstacle is off the quadrant, else no wrap
/// (`None`). With neither end on the quadrant's side, `status` stands. `nearest` gives whether
/// the segment pierces the obstacle and its nearest point; it is called only when needed.
pub(super) fn quadrant_status(
    Quadrant { axis, sign }: Quadrant,
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    status: WrapStatus,
    nearest: impl FnOnce() -> (bool, Vector3<f64>),
) -> Option<WrapStatus> {
    if dsign(p1[axis]) != sign && dsign(p2[axis]) != sign {
        return Some(status);
    }
    let (pierces, nearest) = nearest();
    if pierces {
        Some(WrapStatus::Mandatory)
    } else if dsign(p1[axis]) != dsign(p2[axis]) && dsign(nearest[axis]) != sign {
        Some(WrapStatus::Wrapped)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::path_surrogate::SplitMix;

    /// The length a wrap adds to the straight segment p1..p2 (the wrap's frame).
    fn added_length(p1: &Vector3<f64>, p2: &Vector3<f64>, w: &WrapOutcome) -> f64 {
        (p1 - w.r1).norm() + w.surface_length + (w.r2 - p2).norm() - (p1 - p2).norm()
    }

    /// The bound that lets a path pass over wrapped segments without their helices holds for
    /// cylinder wraps (every quadrant and none, refined and preliminary tangent points) and
    /// torus wraps of random segments, and is not vacuous for either.
    #[test]
    fn the_lengthening_bound_holds_for_cylinder_and_torus_wraps() {
        let mut rng = SplitMix(7);
        let mut point = |scale: f64| {
            Vector3::new(
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
            ) * scale
        };
        let (mut checked, mut positive) = ([0; 2], [0; 2]);
        for k in 0..40_000 {
            let (p1, p2) = (point(0.2), point(0.2));
            let quadrant = (k % 7 != 0).then(|| Quadrant {
                axis: (k / 2) % 3,
                sign: if (k / 6) % 2 == 0 { 1.0 } else { -1.0 },
            });
            let tangents = if k % 5 == 0 {
                CylinderTangents::Preliminary
            } else {
                CylinderTangents::Refined
            };
            let shape = k % 2;
            let (outcome, axis_point, axis, radius) = if shape == 0 {
                let Ok(wrap) = prepare_cylinder(&p1, &p2, 0.01, 0.3, quadrant, tangents) else {
                    continue;
                };
                let (axis_point, axis, radius) = wrap.cylinder();
                (wrap.finish(), axis_point, axis, radius)
            } else {
                let Some(wrap) = prepare_torus(&p1, &p2, 0.008, 0.016, quadrant) else {
                    continue;
                };
                let (axis_point, axis, radius) = wrap.cylinder();
                (wrap.finish(), axis_point, axis, radius)
            };
            let bound = lengthening_bound(&axis_point, &axis, radius, &p1, &p2);
            let added = added_length(&p1, &p2, &outcome);
            assert!(
                bound <= added + 1e-12,
                "bound {bound} above the added length {added} ({p1:?} {p2:?})"
            );
            checked[shape] += 1;
            positive[shape] += usize::from(bound > 1e-3);
        }
        for shape in 0..2 {
            assert!(
                checked[shape] > 1000 && positive[shape] > checked[shape] / 20,
                "shape {shape}: {checked:?} {positive:?}"
            );
        }
    }
}

//! OpenSim's `WrapCylinder::wrapLine`: the cylinder wrap (axis z, centred, finite length) with
//! its preliminary tangent points, their slide onto the plane through both end points and the
//! apex, and the helix over the surface, refined to tangency when asked.

use nalgebra::{Rotation3, Unit, Vector3};

use super::{
    closest_directions, closest_on_line, dsign, intersect_lines, normalize_or_zero,
    quadrant_status, CylinderTangents, Quadrant, WrapOutcome, WrapStatus,
};

fn distance_squared_to_z_axis(p: &Vector3<f64>) -> f64 {
    p.x * p.x + p.y * p.y
}

/// Intersection of segment a..b with the plane n.x + d = 0.
fn intersect_segment_plane(
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    n: &Vector3<f64>,
    d: f64,
) -> Option<Vector3<f64>> {
    let direction = b - a;
    let denominator = n.dot(&direction);
    if denominator.abs() < 1e-300 {
        return None;
    }
    let t = -(n.dot(a) + d) / denominator;
    if !(0.0..=1.0).contains(&t) {
        return None;
    }
    Some(a + t * direction)
}

/// The cylinder wrap (axis z, radius, length centred on z = 0).
pub fn wrap_cylinder(
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    radius: f64,
    length: f64,
    quadrant: Option<Quadrant>,
    tangents: CylinderTangents,
) -> WrapOutcome {
    match prepare_cylinder(p1, p2, radius, length, quadrant, tangents) {
        Ok(wrap) => wrap.finish(),
        Err(outcome) => outcome,
    }
}

/// A cylinder wrap decided up to its surface path: its status (wrapped or mandatory) and the
/// tangent points before the helix refines them. [`CylinderWrap::finish`] completes it as
/// [`wrap_cylinder`] does; the refinement is nearly all of a wrap's cost, and the tangent
/// points stay on the cylinder's lateral surface through it (they slide along the axis).
#[derive(Debug, Clone, Copy)]
pub(crate) struct CylinderWrap {
    status: WrapStatus,
    p1: Vector3<f64>,
    p2: Vector3<f64>,
    r1: Vector3<f64>,
    r2: Vector3<f64>,
    radius: f64,
    long_wrap: bool,
    tangents: CylinderTangents,
}

impl CylinderWrap {
    pub(crate) fn status(&self) -> WrapStatus {
        self.status
    }

    /// The cylinder's axis (a point and the unit direction) and its radius: the tangent
    /// points lie on its lateral surface.
    pub(crate) fn cylinder(&self) -> (Vector3<f64>, Vector3<f64>, f64) {
        (Vector3::zeros(), Vector3::z(), self.radius)
    }

    /// The helix over the surface (refined to tangency when asked): the wrap's outcome.
    pub(crate) fn finish(mut self) -> WrapOutcome {
        let surface_length = spiral_path(
            &self.p1,
            &self.p2,
            &mut self.r1,
            &mut self.r2,
            self.radius,
            self.long_wrap,
            self.tangents,
        );
        WrapOutcome {
            status: self.status,
            r1: self.r1,
            r2: self.r2,
            surface_length,
            has_surface_points: true,
        }
    }
}

/// [`wrap_cylinder`] up to the helix: the wrap to finish, or the outcome of a segment that
/// does not wrap.
pub(crate) fn prepare_cylinder(
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    radius: f64,
    length: f64,
    quadrant: Option<Quadrant>,
    tangents: CylinderTangents,
) -> Result<CylinderWrap, WrapOutcome> {
    let dn = Vector3::z();
    let origin = Vector3::new(0.0, 0.0, -1.0);
    let r2_radius = radius * radius;
    if distance_squared_to_z_axis(p1) < r2_radius || distance_squared_to_z_axis(p2) < r2_radius {
        return Err(WrapOutcome::none(WrapStatus::InsideRadius));
    }
    let cyl_start = Vector3::new(0.0, 0.0, -0.5 * length);
    let cyl_end = Vector3::new(0.0, 0.0, 0.5 * length);
    let (near12, t12, near00, _) = intersect_lines(p1, p2, &cyl_start, &cyl_end);
    let pierces = (near12 - near00).norm_squared() < r2_radius && t12 > 0.0 && t12 < 1.0;
    let mut status = WrapStatus::Wrapped;
    if quadrant.is_none() {
        if pierces {
            status = WrapStatus::Mandatory;
        } else {
            return Err(WrapOutcome::none(WrapStatus::NoWrap));
        }
    }
    let (p11, _) = closest_on_line(p1, &origin, &dn);
    let (p22, _) = closest_on_line(p2, &origin, &dn);
    let candidates = |p: &Vector3<f64>, axis_point: &Vector3<f64>| {
        let v = p - axis_point;
        let distance = v.norm();
        let v = normalize_or_zero(v);
        let sin_theta = radius / distance;
        let along = radius * sin_theta;
        let foot = axis_point + along * v;
        let across = (r2_radius - along * along).sqrt();
        let u = dn.cross(&v);
        (foot + across * u, foot - across * u, distance)
    };
    let (r1a, r1b, p11_dist) = candidates(p1, &p11);
    let (r2a, r2b, p22_dist) = candidates(p2, &p22);
    let (mut r1, mut r2, far_side, long_wrap) = match quadrant {
        Some(quadrant) => {
            let nearest = || (pierces, near12);
            let Some(quadrant_status) = quadrant_status(quadrant, p1, p2, status, nearest) else {
                return Err(WrapOutcome::none(WrapStatus::NoWrap));
            };
            status = quadrant_status;
            tangents_in_quadrant(quadrant, p1, p2, [r1a, r1b], &p11, [r2a, r2b], &p22)
        }
        None => {
            let n1 = [r1a - p11, r1b - p11].map(normalize_or_zero);
            let n2 = [r2a - p22, r2b - p22].map(normalize_or_zero);
            let (k1, k2) = closest_directions(n1, n2);
            ([r1a, r1b][k1], [r2a, r2b][k2], false, false)
        }
    };
    let apex = apex(p1, p2, p11_dist / (p11_dist + p22_dist), radius, far_side);
    slide_onto_plane(p1, p2, &apex, &p11, &p22, &mut r1, &mut r2);
    let half = 0.5 * length;
    if (r1.z < -half || r1.z > half) && (r2.z < -half || r2.z > half) {
        return Err(WrapOutcome::none(WrapStatus::NoWrap));
    }
    Ok(CylinderWrap {
        status,
        p1: *p1,
        p2: *p2,
        r1,
        r2,
        radius,
        long_wrap,
        tangents,
    })
}

/// The tangent points of a wrap restricted to `quadrant`, from the candidates `r1` (about
/// `p11`, the foot of `p1` on the axis) and `r2` (about `p22`), as OpenSim orders the choices;
/// with whether the path goes round the far side and whether it is the long wrap.
fn tangents_in_quadrant(
    Quadrant { axis, sign }: Quadrant,
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    [r1a, r1b]: [Vector3<f64>; 2],
    p11: &Vector3<f64>,
    [r2a, r2b]: [Vector3<f64>; 2],
    p22: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>, bool, bool) {
    let angle = |a: Vector3<f64>, b: Vector3<f64>| (a.dot(&b) / (a.norm() * b.norm())).acos();
    let alpha = angle(r1a - p11, r2b - p22);
    let beta = angle(r1b - p11, r2a - p22);
    let on = |r: &Vector3<f64>| dsign(r[axis]) == sign;
    // (r1, r2, far side) choices as OpenSim orders them.
    let a_b = (r1a, r2b, alpha > beta);
    let b_a = (r1b, r2a, alpha <= beta);
    let (r1, r2, far_side) = match (on(&r1a), on(&r1b)) {
        (true, true) => {
            if on(&r2a) {
                b_a
            } else {
                a_b
            }
        }
        (true, false) => a_b,
        (false, true) => b_a,
        (false, false) => {
            if on(&r2a) {
                b_a
            } else if on(&r2b) {
                a_b
            } else if alpha > beta {
                (r1a, r2b, true)
            } else {
                (r1b, r2a, true)
            }
        }
    };
    let sum_musc = (r1 - p1) + (r2 - p2);
    let sum_r = (r1 - p11) + (r2 - p22);
    let long_wrap = sum_r.dot(&sum_musc) < 0.0;
    (r1, r2, far_side, long_wrap)
}

/// The apex: the cylinder edge facing the segment's point at `t` between the two end points,
/// on the far side if asked.
fn apex(p1: &Vector3<f64>, p2: &Vector3<f64>, t: f64, radius: f64, far_side: bool) -> Vector3<f64> {
    let dn = Vector3::z();
    let origin = Vector3::new(0.0, 0.0, -1.0);
    let mpt = p1 + t * (p2 - p1);
    let (axispt, _) = closest_on_line(&mpt, &origin, &dn);
    let l1 = normalize_or_zero(p1 - axispt);
    let l2 = normalize_or_zero(p2 - axispt);
    let plane_normal = normalize_or_zero(l1.cross(&l2));
    let vert1 = normalize_or_zero(dn.cross(&plane_normal));
    let vert2 = normalize_or_zero(plane_normal.cross(&dn));
    let apex1 = axispt + radius * vert1;
    let apex2 = axispt + radius * vert2;
    let dist1 = (mpt - apex1).norm_squared();
    let dist2 = (mpt - apex2).norm_squared();
    if far_side == (dist1 < dist2) {
        apex2
    } else {
        apex1
    }
}

/// Slides r1 and r2 along the axis onto the plane through p1, p2 and the apex, each only where
/// it then still lies on its own side of the axis points `p11`, `p22`.
fn slide_onto_plane(
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    apex: &Vector3<f64>,
    p11: &Vector3<f64>,
    p22: &Vector3<f64>,
    r1: &mut Vector3<f64>,
    r2: &mut Vector3<f64>,
) {
    let dn = Vector3::z();
    let u = normalize_or_zero(p1 - apex);
    let v = normalize_or_zero(p2 - apex);
    let plane = normalize_or_zero(u.cross(&v));
    let d = -p1.dot(&plane);
    if let Some(r1p) = intersect_segment_plane(&(*r1 - 10.0 * dn), &(*r1 + 10.0 * dn), &plane, d) {
        let (foot, _) = closest_on_line(&r1p, p11, &(p22 - p11));
        if (foot - p22).norm_squared() < (p11 - p22).norm_squared() {
            *r1 = r1p;
        }
    }
    if let Some(r2p) = intersect_segment_plane(&(*r2 - 10.0 * dn), &(*r2 + 10.0 * dn), &plane, d) {
        let (foot, _) = closest_on_line(&r2p, p11, &(p22 - p11));
        if (foot - p11).norm_squared() < (p22 - p11).norm_squared() {
            *r2 = r2p;
        }
    }
}

const TANGENCY_THRESHOLD: f64 = 0.1 * std::f64::consts::PI / 180.0;
const MAX_SPIRAL_ITERATIONS: usize = 100;

/// The helix from r1 to r2 over the cylinder; slides r1, r2 to tangency when refining; returns
/// its length.
fn spiral_path(
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    r1: &mut Vector3<f64>,
    r2: &mut Vector3<f64>,
    radius: f64,
    far_side: bool,
    tangents: CylinderTangents,
) -> f64 {
    let dn = Vector3::z();
    let origin = Vector3::new(0.0, 0.0, -1.0);
    let sense = if far_side { -1.0 } else { 1.0 };
    let mut iterations = 0;
    loop {
        let (r1a, _) = closest_on_line(r1, &origin, &dn);
        let (r2a, _) = closest_on_line(r2, &origin, &dn);
        let axial = r2a - r1a;
        let uu = (*r1 - r1a) / radius;
        let vv = (*r2 - r2a) / radius;
        let mut theta = (uu.dot(&vv) / (uu.norm() * vv.norm()))
            .clamp(-1.0, 1.0)
            .acos();
        if far_side {
            theta = 2.0 * std::f64::consts::PI - theta;
        }
        let arc = radius * theta;
        let length = (arc * arc + axial.norm_squared()).sqrt();
        if tangents == CylinderTangents::Preliminary {
            return length;
        }
        let segments = ((length / 0.002) as usize).max(1);
        if segments < 2 || iterations >= MAX_SPIRAL_ITERATIONS {
            return length;
        }
        let ax = normalize_or_zero(uu.cross(&vv));
        let point_at = |t: f64| {
            let rotation = Rotation3::from_axis_angle(&Unit::new_unchecked(ax), sense * t * theta);
            r1a + radius * (rotation * uu) + t * axial
        };
        let t = 1.0 / segments as f64;
        let w1 = point_at(t);
        let w2 = point_at(1.0 - t);
        let adjusted1 = adjust_tangent_point(p1, r1, &w1);
        let adjusted2 = adjust_tangent_point(p2, r2, &w2);
        if !(adjusted1 || adjusted2) {
            return length;
        }
        iterations += 1;
    }
}

/// Slides `r` along the axis when the line p..r and the helix start r..w differ in their angle
/// to the axis by more than the tangency threshold.
fn adjust_tangent_point(p: &Vector3<f64>, r: &mut Vector3<f64>, w: &Vector3<f64>) -> bool {
    let dn = Vector3::z();
    let pr = normalize_or_zero(*r - p);
    let rw = normalize_or_zero(w - *r);
    let alpha = pr.dot(&dn).clamp(-1.0, 1.0).acos();
    let omega = rw.dot(&dn).clamp(-1.0, 1.0).acos();
    if (alpha - omega).abs() <= TANGENCY_THRESHOLD {
        return false;
    }
    let (p1a, _) = closest_on_line(p, r, &dn);
    let (w1a, _) = closest_on_line(w, r, &dn);
    let (_, _, on_axis_line, _) = intersect_lines(p, w, &p1a, &w1a);
    *r += 1.5 * (on_axis_line - *r);
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cylinder_wrap_of_a_planar_segment_is_the_shortest_tangent_arc_tangent_path() {
        let p1 = Vector3::new(-0.1, 0.01, 0.0);
        let p2 = Vector3::new(0.08, 0.005, 0.0);
        let radius = 0.02;
        let w = wrap_cylinder(&p1, &p2, radius, 1.0, None, CylinderTangents::Refined);
        assert_eq!(w.status, WrapStatus::Mandatory);
        let total = (w.r1 - p1).norm() + w.surface_length + (p2 - w.r2).norm();
        let tangents = |p: &Vector3<f64>| {
            let d = p.norm();
            let phi = p.y.atan2(p.x);
            let spread = (radius / d).acos();
            (
                [phi + spread, phi - spread],
                (d * d - radius * radius).sqrt(),
            )
        };
        let (angles1, t1) = tangents(&p1);
        let (angles2, t2) = tangents(&p2);
        let mut exact = f64::INFINITY;
        for a1 in angles1 {
            for a2 in angles2 {
                let mut arc = (a1 - a2).rem_euclid(2.0 * std::f64::consts::PI);
                arc = arc.min(2.0 * std::f64::consts::PI - arc);
                exact = exact.min(t1 + t2 + radius * arc);
            }
        }
        assert!((total - exact).abs() < 1e-9, "{total} {exact}");
        assert!(w.r1.y > 0.0 && w.r2.y > 0.0);
    }
}

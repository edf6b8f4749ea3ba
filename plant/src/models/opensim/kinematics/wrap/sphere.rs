//! OpenSim's `WrapSphere::wrapLine`: the sphere wrap along the great circle through both
//! tangent points.

use nalgebra::Vector3;

use super::{
    closest_directions, closest_on_line, dsign, normalize_or_zero, quadrant_status, Quadrant,
    WrapOutcome, WrapStatus,
};

/// The sphere wrap (centre at the origin).
pub fn wrap_sphere(
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    radius: f64,
    quadrant: Option<Quadrant>,
) -> WrapOutcome {
    let origin = Vector3::zeros();
    if p1.norm() < radius || p2.norm() < radius {
        return WrapOutcome::none(WrapStatus::InsideRadius);
    }
    let ri = p1 - p2;
    let mp = origin - p2;
    let a = ri.dot(&ri);
    let b = -2.0 * mp.dot(&ri);
    let c = mp.dot(&mp) - radius * radius;
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return WrapOutcome::none(WrapStatus::NoWrap);
    }
    let l1 = (-b + disc.sqrt()) / (2.0 * a);
    let l2 = (-b - disc.sqrt()) / (2.0 * a);
    if !(0.0 < l1 && l1 < 1.0 && 0.0 < l2 && l2 < 1.0) || l1 < l2 {
        return WrapOutcome::none(WrapStatus::NoWrap);
    }
    let p1p2 = normalize_or_zero(p1 - p2);
    let np2 = normalize_or_zero(*p2);
    let hp2 = p1p2.cross(&np2);
    if hp2.norm() < 1e-5 {
        // The segment passes through the centre: OpenSim keeps its previous tangent points.
        return WrapOutcome::none(WrapStatus::NoWrap);
    }
    let n = normalize_or_zero(hp2);
    let tangent_pair = |p: &Vector3<f64>| {
        let y = normalize_or_zero(origin - p);
        let z = n.cross(&y);
        let distance = p.norm();
        let angle = (radius / distance).asin();
        let reach = distance * angle.cos();
        (
            p + (y * angle.cos() + z * angle.sin()) * reach,
            p + (y * angle.cos() - z * angle.sin()) * reach,
        )
    };
    let (r1a, r1b) = tangent_pair(p1);
    let (r2a, r2b) = tangent_pair(p2);
    let [n1a, n1b] = [r1a, r1b].map(normalize_or_zero);
    let [n2a, n2b] = [r2a, r2b].map(normalize_or_zero);
    let (k1, k2) = closest_directions([n1a, n1b], [n2a, n2b]);
    let (mut r1, mut r2) = ([r1a, r1b][k1], [r2a, r2b][k2]);
    let mut status = WrapStatus::Wrapped;
    let mut far_side = false;
    if let Some(quadrant @ Quadrant { axis, sign }) = quadrant {
        let nearest = || {
            let (mm, t) = closest_on_line(&origin, p1, &p1p2);
            let tt = -t;
            (
                mm.norm_squared() < radius * radius && tt > 0.0 && tt < 1.0,
                mm,
            )
        };
        let Some(quadrant_status) = quadrant_status(quadrant, p1, p2, status, nearest) else {
            return WrapOutcome::none(WrapStatus::NoWrap);
        };
        status = quadrant_status;
        if dsign(p1[axis]) != sign || dsign(p2[axis]) != sign {
            let mut wrap_axis = Vector3::zeros();
            wrap_axis[axis] = sign;
            let toward = normalize_or_zero((origin - p1) + (origin - p2));
            let (mut other1, mut other2);
            if n1a.dot(&toward) > n1b.dot(&toward) {
                r1 = r1a;
                other1 = r1b;
            } else {
                r1 = r1b;
                other1 = r1a;
            }
            if n2a.dot(&toward) > n2b.dot(&toward) {
                r2 = r2a;
                other2 = r2b;
            } else {
                r2 = r2b;
                other2 = r2a;
            }
            let sum_musc = normalize_or_zero((r1 - p1) + (r2 - p2));
            if sum_musc.dot(&wrap_axis) < 0.0 {
                std::mem::swap(&mut r1, &mut other1);
                std::mem::swap(&mut r2, &mut other2);
            }
            let sum_musc = (r1 - p1) + (r2 - p2);
            let sum_r = r1 + r2;
            if sum_r.dot(&sum_musc) < 0.0 {
                far_side = true;
            }
        }
    }
    let mut angle = (normalize_or_zero(r1).dot(&normalize_or_zero(r2)))
        .clamp(-1.0, 1.0)
        .acos();
    if far_side {
        // OpenSim's sign convention for the long way round (a negative surface length).
        angle = -(2.0 * std::f64::consts::PI - angle);
    }
    WrapOutcome {
        status,
        r1,
        r2,
        surface_length: radius * angle,
        has_surface_points: true,
    }
}

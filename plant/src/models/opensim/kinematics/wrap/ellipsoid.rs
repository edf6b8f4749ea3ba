//! OpenSim's `WrapEllipsoid::wrapLine`: the ellipsoid wrap in the plane through both end
//! points and a surface point c1, with OpenSim's tangent point search and surface sampling.

use nalgebra::{Matrix4, Vector3, Vector4};

use super::{dsign, normalize_or_zero, EllipsoidMethod, Quadrant, WrapOutcome, WrapStatus};

const MU_BLEND_MIN: f64 = 0.7073;
const MU_BLEND_MAX: f64 = 0.9;
const NUM_FAN_SAMPLES: usize = 300;
const SV_BOUNDARY_BLEND: f64 = 0.3;
const ROUNDOFF: f64 = 2e-13;

/// Closest point on the ellipse (x/a)^2 + (y/b)^2 = 1 to (u, v) (Eberly's Newton iteration,
/// with the axis special cases).
fn closest_point_to_ellipse(a: f64, b: f64, u: f64, v: f64) -> (f64, f64) {
    let (a2, b2) = (a * a, b * b);
    let (a2u2, b2v2) = (a2 * u * u, b2 * v * v);
    let near_x = u.abs() <= ROUNDOFF;
    let near_y = v.abs() <= ROUNDOFF;
    if near_x && near_y {
        return if a < b {
            (if u < 0.0 { -a } else { a }, v)
        } else {
            (u, if v < 0.0 { -b } else { b })
        };
    }
    if near_x {
        if a >= b || v.abs() >= b - a2 / b {
            return (u, if v >= 0.0 { b } else { -b });
        }
        let y = b2 * v / (b2 - a2);
        let ydb = y / b;
        return (a * (1.0 - ydb * ydb).abs().sqrt(), y);
    }
    if near_y {
        if b >= a || u.abs() >= a - b2 / a {
            return (if u >= 0.0 { a } else { -a }, v);
        }
        let x = a2 * u / (a2 - b2);
        let xda = x / a;
        return (x, b * (1.0 - xda * xda).abs().sqrt());
    }
    let mut t = if (u / a).powi(2) + (v / b).powi(2) < 1.0 {
        0.0
    } else {
        a.max(b) * (u * u + v * v).sqrt()
    };
    let (mut p, mut q) = (t + a2, t + b2);
    for _ in 0..64 {
        p = t + a2;
        q = t + b2;
        let f = p * p * q * q - a2u2 * q * q - b2v2 * p * p;
        if f.abs() < 1e-9 {
            break;
        }
        let fp = 2.0 * (p * q * (p + q) - a2u2 * q - b2v2 * p);
        t -= f / fp;
    }
    (a2 * u / p, b2 * v / q)
}

/// Closest point on the ellipsoid with radii `radii` to `point`; `special_axis` forces the
/// cross-section in the plane where that coordinate is zero; `dims` (the unscaled radii) pick the
/// cross-section for points on a coordinate plane.
fn ellipsoid_closest_point(
    radii: &Vector3<f64>,
    dims: &Vector3<f64>,
    point: &Vector3<f64>,
    special_axis: Option<usize>,
) -> Vector3<f64> {
    let (a, b, c) = (radii.x, radii.y, radii.z);
    let (u, v, w) = (point.x, point.y, point.z);
    let mut axis = special_axis;
    if axis.is_none() {
        let mut smallest = f64::INFINITY;
        for i in 0..3 {
            if point[i].abs() <= ROUNDOFF {
                let sum: f64 = (0..3).filter(|&j| j != i).map(|j| dims[j]).sum();
                if smallest > sum {
                    axis = Some(i);
                    smallest = sum;
                }
            }
        }
    }
    match axis {
        Some(0) => {
            let (y, z) = closest_point_to_ellipse(b, c, v, w);
            return Vector3::new(u, y, z);
        }
        Some(1) => {
            let (z, x) = closest_point_to_ellipse(c, a, w, u);
            return Vector3::new(x, v, z);
        }
        Some(2) => {
            let (x, y) = closest_point_to_ellipse(a, b, u, v);
            return Vector3::new(x, y, w);
        }
        _ => {}
    }
    let (a2, b2, c2) = (a * a, b * b, c * c);
    let (a2u2, b2v2, c2w2) = (a2 * u * u, b2 * v * v, c2 * w * w);
    let mut t = if (u / a).powi(2) + (v / b).powi(2) + (w / c).powi(2) < 1.0 {
        0.0
    } else {
        a.max(b).max(c) * point.norm()
    };
    let mut last = *point;
    for _ in 0..64 {
        let (p, q, r) = (t + a2, t + b2, t + c2);
        let (p2, q2, r2) = (p * p, q * q, r * r);
        let f = p2 * q2 * r2 - a2u2 * q2 * r2 - b2v2 * p2 * r2 - c2w2 * p2 * q2;
        last = Vector3::new(a2 * u / p, b2 * v / q, c2 * w / r);
        if f.abs() < 1e-9 {
            return last;
        }
        let (pq, pr, qr) = (p * q, p * r, q * r);
        let pqr = p * q * r;
        let fp = 2.0
            * (pqr * (qr + pr + pq)
                - a2u2 * qr * (q + r)
                - b2v2 * pr * (p + r)
                - c2w2 * pq * (p + q));
        t -= f / fp;
    }
    last
}

/// The ellipsoid wrap (centre at the origin, semi-axes `dims` along x, y, z).
pub fn wrap_ellipsoid(
    point1: &Vector3<f64>,
    point2: &Vector3<f64>,
    dims: &Vector3<f64>,
    quadrant: Option<Quadrant>,
    method: EllipsoidMethod,
) -> WrapOutcome {
    // Work in coordinates scaled so the radii are near 1, as OpenSim does.
    let factor = 3.0 / (dims.x + dims.y + dims.z);
    let p1 = point1 * factor;
    let p2 = point2 * factor;
    let a = dims * factor;
    let m = Vector3::zeros();
    let level = |p: &Vector3<f64>| -1.0 + (p - m).component_div(&a).norm_squared();
    let p1e = level(&p1);
    let p2e = level(&p2);
    if p1e < -0.0001 || p2e < -0.0001 {
        return WrapOutcome::none(WrapStatus::InsideRadius);
    }
    let p1p2 = p1 - p2;
    let ppm = normalize_or_zero(p1 - m).dot(&normalize_or_zero(p2 - m)) - 1.0;
    if ppm.abs() < 0.0001 {
        return WrapOutcome::none(WrapStatus::NoWrap);
    }
    let f1 = p1p2.component_div(&a);
    let f2 = (p2 - m).component_div(&a);
    let aa = f1.dot(&f1);
    let bb = 2.0 * f1.dot(&f2);
    let cc = f2.dot(&f2) - 1.0;
    let disc = bb * bb - 4.0 * aa * cc;
    if disc < 0.0 {
        return WrapOutcome::none(WrapStatus::NoWrap);
    }
    let l1 = (-bb + disc.sqrt()) / (2.0 * aa);
    let l2 = (-bb - disc.sqrt()) / (2.0 * aa);
    if !(0.0 < l1 && l1 < 1.0 && 0.0 < l2 && l2 < 1.0) {
        return WrapOutcome::none(WrapStatus::NoWrap);
    }
    // Entry and exit points of the segment.
    let e1 = p2 + l1 * p1p2;
    let e2 = p2 + l2 * p1p2;
    let closest =
        |p: &Vector3<f64>, axis: Option<usize>| ellipsoid_closest_point(&a, dims, p, axis);
    let PlanePoint {
        mut c1,
        mut fan_weight,
        mu,
        t,
    } = plane_point(&e1, &e2, &p1p2, &a, dims, method);
    // The tangent points are searched from c1 (or, axially, from the entry and exit points when
    // the axial cross-section misses the chord); a c1 flipped to the quadrant's side replaces
    // that start as soon as it is mirrored, before it is blended and put back on the surface.
    let mut start = if method == EllipsoidMethod::Axial && !(t > 0.0 && t < 1.0) {
        (e1, e2)
    } else {
        (c1, c1)
    };
    if let Some(Quadrant { axis, sign }) = quadrant {
        if dsign(c1[axis] - m[axis]) != sign {
            let original = c1;
            c1[axis] = -c1[axis];
            start = (c1, c1);
            if fan_weight == f64::NEG_INFINITY {
                fan_weight = 1.0 - (mu - MU_BLEND_MIN) / (MU_BLEND_MAX - MU_BLEND_MIN);
            }
            fan_weight = fan_weight.min(1.0);
            if fan_weight > 0.0 {
                let bisection = (original[axis] + c1[axis]) / 2.0;
                c1[axis] += fan_weight * (bisection - c1[axis]);
                c1 = closest(&c1, None);
            }
        }
    }
    // Wrap plane through p1, p2 and c1.
    let vs = normalize_or_zero(p1p2.cross(&(p1 - c1)));
    let vs4 = -vs.dot(&c1);
    let r1 = ellipsoid_tangent_point(p1e, &p1, &start.0, &a, &vs, vs4);
    let r2 = ellipsoid_tangent_point(p2e, &p2, &start.1, &a, &vs, vs4);
    let mut far_side = false;
    let mut path = ellipsoid_surface_path(&r1, &r2, &a, &vs, vs4, far_side, factor);
    if quadrant.is_some() && path.len() > 2 {
        let w1 = path[1];
        let w2 = path[path.len() - 2];
        let wrong_way = normalize_or_zero(p1 - r1).dot(&normalize_or_zero(w1 - r1)) > 0.0
            || normalize_or_zero(p2 - r2).dot(&normalize_or_zero(w2 - r2)) > 0.0;
        if wrong_way {
            far_side = true;
            path = ellipsoid_surface_path(&r1, &r2, &a, &vs, vs4, far_side, factor);
        }
    }
    let length: f64 = path.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    WrapOutcome {
        status: WrapStatus::Mandatory,
        r1: r1 / factor,
        r2: r2 / factor,
        surface_length: length / factor,
        has_surface_points: true,
    }
}

/// The surface point c1 that fixes the wrap plane with the two end points, and what the
/// quadrant's correction of it needs.
struct PlanePoint {
    c1: Vector3<f64>,
    /// The weight of the fan of closest points in c1 (-∞ when no fan was computed).
    fan_weight: f64,
    /// The chord's largest alignment with an axis, after the hybrid method's blending.
    mu: f64,
    /// Where along the chord (0 at e1, 1 at e2) it crosses the plane normal to that axis.
    t: f64,
}

/// c1 as the PathWrap's `method` chooses it, from the entry and exit points `e1`, `e2` of the
/// segment `p1p2` through the ellipsoid of radii `a` (scaled; `dims` unscaled): the closest
/// point of the axis-aligned cross-section the chord is most aligned with ("axial"), the
/// closest point to the chord's midpoint ("midpoint"), or ("hybrid") the axial one where the
/// chord is nearly aligned with an axis, the fan of closest points along the chord where it is
/// not, and a blend of the two in between.
fn plane_point(
    e1: &Vector3<f64>,
    e2: &Vector3<f64>,
    p1p2: &Vector3<f64>,
    a: &Vector3<f64>,
    dims: &Vector3<f64>,
    method: EllipsoidMethod,
) -> PlanePoint {
    let r1r2 = e2 - e1;
    let closest = |p: &Vector3<f64>, axis: Option<usize>| ellipsoid_closest_point(a, dims, p, axis);
    let m = Vector3::<f64>::zeros();
    // Axis-aligned cross-sections ("Frans" technique).
    let mut mu = normalize_or_zero(*p1p2).abs();
    let mut t = Vector3::zeros();
    let mut t_sv = [Vector3::zeros(); 3];
    let mut t_c1 = [Vector3::zeros(); 3];
    for i in 0..3 {
        t[i] = (m[i] - e1[i]) / r1r2[i];
        t_sv[i] = e1 + t[i] * r1r2;
        t_c1[i] = closest(&t_sv[i], Some(i));
    }
    let mut best = 0;
    for i in 1..3 {
        if mu[i] > mu[best] {
            best = i;
        }
    }
    let mut c1 = Vector3::zeros();
    let mut fan_weight = f64::NEG_INFINITY;
    match method {
        EllipsoidMethod::Hybrid | EllipsoidMethod::Axial => {
            if method == EllipsoidMethod::Hybrid && mu[best] > MU_BLEND_MIN {
                let tb = t[best];
                let s = if !(0.0..=1.0).contains(&tb) {
                    0.0
                } else if tb < SV_BOUNDARY_BLEND {
                    tb / SV_BOUNDARY_BLEND
                } else if tb > 1.0 - SV_BOUNDARY_BLEND {
                    (1.0 - tb) / SV_BOUNDARY_BLEND
                } else {
                    1.0
                };
                if s < 1.0 {
                    mu[best] = MU_BLEND_MIN + s * (mu[best] - MU_BLEND_MIN);
                }
            }
            if method == EllipsoidMethod::Axial || mu[best] > MU_BLEND_MIN {
                c1 = t_c1[best];
            }
            if method == EllipsoidMethod::Hybrid && mu[best] < MU_BLEND_MAX {
                // Fan of closest points along the chord.
                let middle = e1 + 0.5 * r1r2;
                let mut sum = Vector3::zeros();
                for i in 1..NUM_FAN_SAMPLES - 1 {
                    let tt = i as f64 / NUM_FAN_SAMPLES as f64;
                    let sv = e1 + tt * r1r2;
                    sum += normalize_or_zero(closest(&sv, None) - sv);
                }
                let fan_point = middle + normalize_or_zero(sum);
                if mu[best] <= MU_BLEND_MIN {
                    c1 = closest(&fan_point, None);
                    fan_weight = 1.0;
                } else {
                    let tt = (mu[best] - MU_BLEND_MIN) / (MU_BLEND_MAX - MU_BLEND_MIN);
                    let fan_c1 = closest(&fan_point, None);
                    let blended = tt * c1 + (1.0 - tt) * fan_c1;
                    c1 = closest(&blended, None);
                    fan_weight = 1.0 - tt;
                }
            }
        }
        EllipsoidMethod::Midpoint => {
            let sv = e1 + 0.5 * (e2 - e1);
            c1 = closest(&sv, None);
        }
    }
    PlanePoint {
        c1,
        fan_weight,
        mu: mu[best],
        t: t[best],
    }
}

/// Convergence threshold of the tangent point search (sum of squared residuals).
const TANGENT_TOLERANCE: f64 = 1e-8;
const TANGENT_MAX_ITERATIONS: usize = 50;
const TANGENT_MAX_INNER: usize = 1000;

/// A point of the ellipse (wrap plane ∩ ellipsoid) where the line from `p` is tangent, found as
/// OpenSim's `calcTangentPoint` finds it: a damped Gauss-Newton (Levenberg-Marquardt) search
/// from `start` over the point and the offset `d` of the tangent plane n(r).x + d = 0
/// (n = 2 r / a²), for four residuals: r in the wrap plane, r on the surface, r on its tangent
/// plane, and p on it. Steps are scaled by 1/16 (and by 1 - cos^100 when p, r and the centre
/// are nearly aligned), damped until the residual falls, then doubled while it keeps falling;
/// at most 50 rounds, stopping at a squared residual of 1e-8. It is reproduced rather than
/// replaced by the closed-form tangent points so that the tangent point it reaches (of the two)
/// and its residual are OpenSim's. `p` itself when it is on the surface.
fn ellipsoid_tangent_point(
    level: f64,
    p: &Vector3<f64>,
    start: &Vector3<f64>,
    a: &Vector3<f64>,
    vs: &Vector3<f64>,
    vs4: f64,
) -> Vector3<f64> {
    if level.abs() < 0.0001 {
        return *p;
    }
    let a2 = a.component_mul(a);
    let normal = |r: &Vector3<f64>| 2.0 * r.component_div(&a2);
    let residuals = |r: &Vector3<f64>, d: f64| {
        let n = normal(r);
        Vector4::new(
            vs.dot(r) + vs4,
            r.component_div(a).norm_squared() - 1.0,
            n.dot(r) + d,
            n.dot(p) + d,
        )
    };
    let mut r = *start;
    let mut d = -normal(&r).dot(&r);
    let mut e = residuals(&r, d);
    let mut ssq = e.norm_squared();
    let mut ssq_old = ssq;
    let mut damping = 0.01;
    let mut round = 0;
    while ssq > TANGENT_TOLERANCE && round < TANGENT_MAX_ITERATIONS {
        round += 1;
        // Rows: unknowns (r.x, r.y, r.z, d); columns: residuals.
        let mut jacobian = Matrix4::zeros();
        for i in 0..3 {
            jacobian[(i, 0)] = vs[i];
            jacobian[(i, 1)] = 2.0 * r[i] / a2[i];
            jacobian[(i, 2)] = 4.0 * r[i] / a2[i];
            jacobian[(i, 3)] = 2.0 * p[i] / a2[i];
        }
        jacobian[(3, 2)] = 1.0;
        jacobian[(3, 3)] = 1.0;
        let cos = normalize_or_zero(p - r).dot(&normalize_or_zero(*p));
        let scale = if cos > 0.1 { 1.0 - cos.powi(100) } else { 1.0 };
        let gradient = -(jacobian * e);
        let normal_matrix = jacobian * jacobian.transpose();
        let diagonal = normal_matrix.diagonal();
        let mut step = Vector4::zeros();
        // Damp (accumulating the trial steps) until the residual no longer grows.
        let mut inner = 0;
        while ssq >= ssq_old && inner < TANGENT_MAX_INNER {
            let mut damped = normal_matrix;
            for i in 0..4 {
                damped[(i, i)] = diagonal[i] * (1.0 + damping);
            }
            let Some(inverse) = damped.try_inverse() else {
                return r;
            };
            step = inverse * gradient * (scale / 16.0);
            r += step.fixed_rows::<3>(0);
            d += step[3];
            e = residuals(&r, d);
            ssq_old = ssq;
            ssq = e.norm_squared();
            damping *= 4.0;
            inner += 1;
        }
        damping /= 8.0;
        // Then take doubling steps while the residual falls, and undo the last one.
        let mut factor = 0.5;
        inner = 0;
        while ssq <= ssq_old && inner < TANGENT_MAX_INNER {
            factor *= 2.0;
            r += step.fixed_rows::<3>(0) * factor;
            d += step[3] * factor;
            e = residuals(&r, d);
            ssq_old = ssq;
            ssq = e.norm_squared();
            inner += 1;
        }
        r -= step.fixed_rows::<3>(0) * factor;
        d -= step[3] * factor;
        e = residuals(&r, d);
        ssq = e.norm_squared();
        ssq_old = ssq;
    }
    r
}

/// Points along the wrap plane's cross-section from r1 to r2 (scaled coordinates), spaced about
/// 1 mm (unscaled) apart as OpenSim samples them.
fn ellipsoid_surface_path(
    r1: &Vector3<f64>,
    r2: &Vector3<f64>,
    a: &Vector3<f64>,
    vs: &Vector3<f64>,
    vs4: f64,
    far_side: bool,
    factor: f64,
) -> Vec<Vector3<f64>> {
    let desired = 0.001;
    let chord = (r1 - r2).norm() / factor;
    if chord < desired {
        return vec![*r1, *r2];
    }
    let segments = ((chord / desired) as usize).clamp(1, 499);
    let mut imax = 0;
    for i in 1..3 {
        if vs[i].abs() > vs[imax].abs() {
            imax = i;
        }
    }
    let mut u = Vector3::zeros();
    u[imax] = 1.0;
    let mu = (-vs4) / vs.dot(&u);
    let a0 = mu * u;
    let ar1 = normalize_or_zero(r1 - a0);
    let ar2 = normalize_or_zero(r2 - a0);
    let phi0 = ar1.dot(&ar2).clamp(-1.0, 1.0).acos();
    let dphi = if far_side {
        -(2.0 * std::f64::consts::PI - phi0) / segments as f64
    } else {
        phi0 / segments as f64
    };
    let vsz = normalize_or_zero(ar1.cross(&ar2));
    let vsy = vsz.cross(&ar1);
    let mut points = Vec::with_capacity(segments + 1);
    points.push(*r1);
    for i in 0..segments - 1 {
        let phi = (i + 1) as f64 * dphi;
        let ray = ar1 * phi.cos() + vsy * phi.sin();
        let f1 = ray.component_div(a);
        let f2 = a0.component_div(a);
        let qa = f1.dot(&f1);
        let qb = 2.0 * f1.dot(&f2);
        let qc = f2.dot(&f2) - 1.0;
        let s = (-qb + (qb * qb - 4.0 * qa * qc).max(0.0).sqrt()) / (2.0 * qa);
        points.push(a0 + s * ray);
    }
    points.push(*r2);
    points
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::opensim::wrap::wrap_sphere;

    #[test]
    fn ellipsoid_that_is_a_sphere_wraps_like_the_sphere() {
        let p1 = Vector3::new(-0.1, 0.005, 0.0);
        let p2 = Vector3::new(0.08, 0.004, 0.01);
        let r = 0.03;
        let e = wrap_ellipsoid(
            &p1,
            &p2,
            &Vector3::new(r, r, r),
            None,
            EllipsoidMethod::Hybrid,
        );
        let s = wrap_sphere(&p1, &p2, r, None);
        let le = (e.r1 - p1).norm() + e.surface_length + (p2 - e.r2).norm();
        let ls = (s.r1 - p1).norm() + s.surface_length + (p2 - s.r2).norm();
        assert!((le - ls).abs() < 1e-5, "{le} {ls}");
        assert!((e.r1 - s.r1).norm() < 1e-6 && (e.r2 - s.r2).norm() < 1e-6);
    }
}

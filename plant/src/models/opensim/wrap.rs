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
use nalgebra::{Matrix3, Matrix4, Rotation3, Unit, Vector3, Vector4};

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
    fn none(status: WrapStatus) -> Self {
        Self {
            status,
            r1: Vector3::zeros(),
            r2: Vector3::zeros(),
            surface_length: 0.0,
            has_surface_points: false,
        }
    }

    /// True when the segment is wrapped (wrapped or mandatory, with surface points).
    pub fn wraps(&self) -> bool {
        matches!(self.status, WrapStatus::Wrapped | WrapStatus::Mandatory)
            && self.has_surface_points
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

fn dsign(v: f64) -> f64 {
    if v >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

fn normalize_or_zero(v: Vector3<f64>) -> Vector3<f64> {
    let n = v.norm();
    if n < 1e-300 {
        Vector3::zeros()
    } else {
        v / n
    }
}

/// Closest point on the line through `line_point` with direction `direction` to `point`, and the
/// parameter along the (non-normalized) direction.
fn closest_on_line(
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
fn intersect_lines(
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
    let dn = Vector3::z();
    let origin = Vector3::new(0.0, 0.0, -1.0);
    let r2_radius = radius * radius;
    if distance_squared_to_z_axis(p1) < r2_radius || distance_squared_to_z_axis(p2) < r2_radius {
        return WrapOutcome::none(WrapStatus::InsideRadius);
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
            return WrapOutcome::none(WrapStatus::NoWrap);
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
    let mut far_side = false;
    let mut long_wrap = false;
    let (mut r1, mut r2);
    if let Some(Quadrant { axis, sign }) = quadrant {
        if dsign(p1[axis]) == sign || dsign(p2[axis]) == sign {
            if pierces {
                status = WrapStatus::Mandatory;
            } else if dsign(p1[axis]) != dsign(p2[axis]) && dsign(near12[axis]) != sign {
                status = WrapStatus::Wrapped;
            } else {
                return WrapOutcome::none(WrapStatus::NoWrap);
            }
        }
        let angle = |a: Vector3<f64>, b: Vector3<f64>| (a.dot(&b) / (a.norm() * b.norm())).acos();
        let alpha = angle(r1a - p11, r2b - p22);
        let beta = angle(r1b - p11, r2a - p22);
        let on = |r: &Vector3<f64>| dsign(r[axis]) == sign;
        // (r1, r2, far side) choices as OpenSim orders them.
        let a_b = (r1a, r2b, alpha > beta);
        let b_a = (r1b, r2a, alpha <= beta);
        let choice = match (on(&r1a), on(&r1b)) {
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
        r1 = choice.0;
        r2 = choice.1;
        far_side = choice.2;
        let sum_musc = (r1 - p1) + (r2 - p2);
        let sum_r = (r1 - p11) + (r2 - p22);
        if sum_r.dot(&sum_musc) < 0.0 {
            long_wrap = true;
        }
    } else {
        let n1a = normalize_or_zero(r1a - p11);
        let n1b = normalize_or_zero(r1b - p11);
        let n2a = normalize_or_zero(r2a - p22);
        let n2b = normalize_or_zero(r2b - p22);
        let dot1 = n1a.dot(&n2a);
        let dot2 = n1a.dot(&n2b);
        let dot3 = n1b.dot(&n2a);
        let dot4 = n1b.dot(&n2b);
        if dot1 > dot2 && dot1 > dot3 && dot1 > dot4 {
            r1 = r1a;
            r2 = r2a;
        } else if dot2 > dot3 && dot2 > dot4 {
            r1 = r1a;
            r2 = r2b;
        } else if dot3 > dot4 {
            r1 = r1b;
            r2 = r2a;
        } else {
            r1 = r1b;
            r2 = r2b;
        }
    }
    // Apex: the cylinder edge facing the segment's point between the two end points.
    let t = p11_dist / (p11_dist + p22_dist);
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
    let apex = if far_side == (dist1 < dist2) {
        apex2
    } else {
        apex1
    };
    // Slide r1, r2 along the axis onto the plane through p1, p2 and the apex.
    let u = normalize_or_zero(p1 - apex);
    let v = normalize_or_zero(p2 - apex);
    let plane = normalize_or_zero(u.cross(&v));
    let d = -p1.dot(&plane);
    if let Some(r1p) = intersect_segment_plane(&(r1 - 10.0 * dn), &(r1 + 10.0 * dn), &plane, d) {
        let (foot, _) = closest_on_line(&r1p, &p11, &(p22 - p11));
        if (foot - p22).norm_squared() < (p11 - p22).norm_squared() {
            r1 = r1p;
        }
    }
    if let Some(r2p) = intersect_segment_plane(&(r2 - 10.0 * dn), &(r2 + 10.0 * dn), &plane, d) {
        let (foot, _) = closest_on_line(&r2p, &p11, &(p22 - p11));
        if (foot - p11).norm_squared() < (p22 - p11).norm_squared() {
            r2 = r2p;
        }
    }
    let half = 0.5 * length;
    if (r1.z < -half || r1.z > half) && (r2.z < -half || r2.z > half) {
        return WrapOutcome::none(WrapStatus::NoWrap);
    }
    let surface_length = spiral_path(p1, p2, &mut r1, &mut r2, radius, long_wrap, tangents);
    WrapOutcome {
        status,
        r1,
        r2,
        surface_length,
        has_surface_points: true,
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
    let n1a = normalize_or_zero(r1a);
    let n1b = normalize_or_zero(r1b);
    let n2a = normalize_or_zero(r2a);
    let n2b = normalize_or_zero(r2b);
    let j1 = n1a.dot(&n2a);
    let j2 = n1a.dot(&n2b);
    let j3 = n1b.dot(&n2a);
    let j4 = n1b.dot(&n2b);
    let (mut r1, mut r2) = if j1 > j2 && j1 > j3 && j1 > j4 {
        (r1a, r2a)
    } else if j2 > j3 && j2 > j4 {
        (r1a, r2b)
    } else if j3 > j4 {
        (r1b, r2a)
    } else {
        (r1b, r2b)
    };
    let mut status = WrapStatus::Wrapped;
    let mut far_side = false;
    if let Some(Quadrant { axis, sign }) = quadrant {
        if dsign(p1[axis]) == sign || dsign(p2[axis]) == sign {
            let (mm, t) = closest_on_line(&origin, p1, &p1p2);
            let tt = -t;
            if mm.norm_squared() < radius * radius && tt > 0.0 && tt < 1.0 {
                status = WrapStatus::Mandatory;
            } else if dsign(p1[axis]) != dsign(p2[axis]) && dsign(mm[axis]) != sign {
                status = WrapStatus::Wrapped;
            } else {
                return WrapOutcome::none(WrapStatus::NoWrap);
            }
        }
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

/// The torus wrap: torus in the z = 0 plane, centre circle `outer_radius`, tube `inner_radius`.
pub fn wrap_torus(
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    inner_radius: f64,
    outer_radius: f64,
    quadrant: Option<Quadrant>,
) -> WrapOutcome {
    let Some(closest) = torus_circle_point(outer_radius, p1, p2, quadrant) else {
        return WrapOutcome::none(WrapStatus::NoWrap);
    };
    // Cylinder frame: x towards the torus centre, y = -z of the torus, z along the circle.
    let x_axis = normalize_or_zero(-closest);
    let y_axis = Vector3::new(0.0, 0.0, -1.0);
    let z_axis = x_axis.cross(&y_axis);
    let rows = Matrix3::from_rows(&[x_axis.transpose(), y_axis.transpose(), z_axis.transpose()]);
    let shift = rows * (-closest);
    let to_cylinder = |p: &Vector3<f64>| rows * p + shift;
    let from_cylinder = |p: &Vector3<f64>| rows.transpose() * (p - shift);
    let outcome = wrap_cylinder(
        &to_cylinder(p1),
        &to_cylinder(p2),
        inner_radius,
        10000.0,
        Some(Quadrant { axis: 0, sign: 1.0 }),
        CylinderTangents::Refined,
    );
    if !outcome.wraps() {
        return WrapOutcome::none(WrapStatus::NoWrap);
    }
    WrapOutcome {
        status: WrapStatus::Wrapped,
        r1: from_cylinder(&outcome.r1),
        r2: from_cylinder(&outcome.r2),
        surface_length: outcome.surface_length,
        has_surface_points: true,
    }
}

/// OpenSim's search for the point of the torus' centre circle nearest the line p1p2: a root of
/// its residual along the line from each end, the better of the two (by quadrant, then by
/// distance), projected onto the circle.
fn torus_circle_point(
    radius: f64,
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    quadrant: Option<Quadrant>,
) -> Option<Vector3<f64>> {
    let pass = |a: &Vector3<f64>, b: &Vector3<f64>| {
        let n = normalize_or_zero(b - a);
        let c2 = 2.0 * a.dot(&n);
        let c3 = a.x * n.x + a.y * n.y;
        let c4 = n.x * n.x + n.y * n.y;
        let c5 = a.x * a.x + a.y * a.y;
        let residual = |u: f64| {
            c2 + 2.0 * u
                - 2.0 * radius * (2.0 * c4 * u + 2.0 * c3) / (u * u * c4 + 2.0 * c3 * u + c5).sqrt()
        };
        let u = solve_residual(residual);
        let point = a + u * n;
        let rho = (point.x * point.x + point.y * point.y).sqrt();
        let distance = (point.norm_squared() + radius * radius - 2.0 * radius * rho)
            .max(0.0)
            .sqrt();
        (point, distance)
    };
    let (a1, d1) = pass(p1, p2);
    let (a2, d2) = pass(p2, p1);
    let pick_first = match quadrant {
        Some(Quadrant { axis, sign }) => {
            let on1 = dsign(a1[axis]) == sign;
            let on2 = dsign(a2[axis]) == sign;
            match (on1, on2) {
                (true, true) => d1 < d2,
                (true, false) => true,
                (false, true) => false,
                (false, false) => return None,
            }
        }
        None => d1 < d2,
    };
    let a = if pick_first { a1 } else { a2 };
    let rho = (a.x * a.x + a.y * a.y).sqrt();
    Some(Vector3::new(a.x * radius / rho, a.y * radius / rho, 0.0))
}

/// A root of `f` near u = 0 (damped Newton with a numerical slope, as a least-squares
/// minimiser started at 0 would find).
fn solve_residual(f: impl Fn(f64) -> f64) -> f64 {
    let mut u = 0.0;
    let mut value = f(u);
    for _ in 0..200 {
        let h = 1e-7 * (1.0 + u.abs());
        let slope = (f(u + h) - f(u - h)) / (2.0 * h);
        if slope == 0.0 || !slope.is_finite() {
            break;
        }
        let mut step = -value / slope;
        let mut accepted = false;
        for _ in 0..40 {
            let candidate = f(u + step);
            if candidate.is_finite() && candidate.abs() < value.abs() {
                u += step;
                value = candidate;
                accepted = true;
                break;
            }
            step *= 0.5;
        }
        if !accepted || value.abs() < 1e-14 || step.abs() < 1e-14 * (1.0 + u.abs()) {
            break;
        }
    }
    u
}

// ---------------------------------------------------------------------------------------------
// Ellipsoid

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
    let r1r2 = e2 - e1;
    let closest =
        |p: &Vector3<f64>, axis: Option<usize>| ellipsoid_closest_point(&a, dims, p, axis);
    // Axis-aligned cross-sections ("Frans" technique).
    let mut mu = normalize_or_zero(p1p2).abs();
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
    // The tangent points are searched from c1 (or, axially, from the entry and exit points when
    // the axial cross-section misses the chord); a c1 flipped to the quadrant's side replaces
    // that start as soon as it is mirrored, before it is blended and put back on the surface.
    let mut start = if method == EllipsoidMethod::Axial && !(t[best] > 0.0 && t[best] < 1.0) {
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
                fan_weight = 1.0 - (mu[best] - MU_BLEND_MIN) / (MU_BLEND_MAX - MU_BLEND_MIN);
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

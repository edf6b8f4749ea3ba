//! OpenSim's `WrapTorus::wrapLine`: the path threads the hole; a cylinder of the tube radius is
//! placed tangent to the torus' centre circle at the point OpenSim's circle search finds, and
//! the cylinder wrap runs there, restricted to its +x side (the hole's side).

use nalgebra::{Matrix3, Vector3};

use super::cylinder::{prepare_cylinder, CylinderWrap};
use super::{dsign, normalize_or_zero, CylinderTangents, Quadrant, WrapOutcome, WrapStatus};

/// The torus wrap: torus in the z = 0 plane, centre circle `outer_radius`, tube `inner_radius`.
pub fn wrap_torus(
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    inner_radius: f64,
    outer_radius: f64,
    quadrant: Option<Quadrant>,
) -> WrapOutcome {
    match prepare_torus(p1, p2, inner_radius, outer_radius, quadrant) {
        Some(wrap) => wrap.finish(),
        None => WrapOutcome::none(WrapStatus::NoWrap),
    }
}

/// A torus wrap decided up to its surface path: the cylinder wrap placed at the centre
/// circle's point, and that cylinder's frame. [`TorusWrap::finish`] completes it as
/// [`wrap_torus`] does.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TorusWrap {
    cylinder: CylinderWrap,
    /// Torus frame to cylinder frame: p_cylinder = rows p + shift.
    rows: Matrix3<f64>,
    shift: Vector3<f64>,
}

impl TorusWrap {
    /// The cylinder's axis in the torus frame (a point and the unit direction) and its radius:
    /// the tangent points lie on that cylinder's lateral surface.
    pub(crate) fn cylinder(&self) -> (Vector3<f64>, Vector3<f64>, f64) {
        let axis = self.rows.row(2).transpose();
        let (_, _, radius) = self.cylinder.cylinder();
        (self.torus_point(&Vector3::zeros()), axis, radius)
    }

    fn torus_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rows.transpose() * (p - self.shift)
    }

    /// The cylinder's helix, back in the torus frame: the wrap's outcome.
    pub(crate) fn finish(self) -> WrapOutcome {
        let outcome = self.cylinder.finish();
        WrapOutcome {
            status: WrapStatus::Wrapped,
            r1: self.torus_point(&outcome.r1),
            r2: self.torus_point(&outcome.r2),
            surface_length: outcome.surface_length,
            has_surface_points: true,
        }
    }
}

/// [`wrap_torus`] up to the helix: the wrap to finish, or `None` where the segment does not
/// wrap.
pub(crate) fn prepare_torus(
    p1: &Vector3<f64>,
    p2: &Vector3<f64>,
    inner_radius: f64,
    outer_radius: f64,
    quadrant: Option<Quadrant>,
) -> Option<TorusWrap> {
    let closest = torus_circle_point(outer_radius, p1, p2, quadrant)?;
    // Cylinder frame: x towards the torus centre, y = -z of the torus, z along the circle.
    let x_axis = normalize_or_zero(-closest);
    let y_axis = Vector3::new(0.0, 0.0, -1.0);
    let z_axis = x_axis.cross(&y_axis);
    let rows = Matrix3::from_rows(&[x_axis.transpose(), y_axis.transpose(), z_axis.transpose()]);
    let shift = rows * (-closest);
    let to_cylinder = |p: &Vector3<f64>| rows * p + shift;
    let cylinder = prepare_cylinder(
        &to_cylinder(p1),
        &to_cylinder(p2),
        inner_radius,
        10000.0,
        Some(Quadrant { axis: 0, sign: 1.0 }),
        CylinderTangents::Refined,
    )
    .ok()?;
    Some(TorusWrap {
        cylinder,
        rows,
        shift,
    })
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

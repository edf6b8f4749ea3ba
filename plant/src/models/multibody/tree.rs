//! The tree of primitive motions the dynamics runs over: each [`Node`] is a frame placed by a
//! fixed transform in its parent node's frame and then moved by one [`Primitive`] (a rotation
//! about, or a translation along, a fixed axis) by a displacement that a [`Drive`] gives as a
//! function of one free coordinate; rigid bodies are attached to nodes as [`BodyInertia`].

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

use super::spatial::parallel_axis;
use crate::models::opensim::function::Function;

/// A rigid transform: a point `p` of the moved frame is `rotation p + translation` in the frame
/// it is placed in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Placement {
    pub(super) rotation: Matrix3<f64>,
    pub(super) translation: Vector3<f64>,
}

impl Placement {
    pub(super) fn identity() -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// `self` then `inner`: the placement of a frame placed by `inner` in the frame `self` places.
    pub(super) fn then(&self, inner: &Placement) -> Placement {
        Placement {
            rotation: self.rotation * inner.rotation,
            translation: self.rotation * inner.translation + self.translation,
        }
    }

    pub(super) fn inverse(&self) -> Placement {
        let rt = self.rotation.transpose();
        Placement {
            rotation: rt,
            translation: -(rt * self.translation),
        }
    }

    pub(super) fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }
}

/// How a primitive moves its frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum MotionKind {
    /// About the (unit) axis through the frame's origin, by the displacement in rad.
    Rotation,
    /// Along the axis, by the displacement times the axis (which need not be a unit vector).
    Translation,
}

/// A one-axis motion: `kind` along or about `axis` (in the node's placed frame) by `drive`'s
/// displacement.
#[derive(Debug, Clone)]
pub(super) struct Primitive {
    pub(super) kind: MotionKind,
    pub(super) axis: Vector3<f64>,
    pub(super) drive: Drive,
}

/// The rotation by `angle` about the unit vector `axis`.
pub(super) fn rotation_about(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Unit::new_unchecked(*axis), angle).matrix()
}

/// A displacement θ as a function of one free coordinate `q`: the composition, in order, of
/// `u ↦ scale f(u)` for each of `maps` (a coordinate coupler's `s g`, then a joint axis's
/// function), starting from `u = q`; no maps is θ = q.
#[derive(Debug, Clone)]
pub(super) struct Drive {
    /// Index of the free coordinate.
    pub(super) coordinate: usize,
    pub(super) maps: Vec<(f64, Function)>,
}

impl Drive {
    /// The free coordinate itself.
    pub(super) fn identity(coordinate: usize) -> Self {
        Self {
            coordinate,
            maps: Vec::new(),
        }
    }

    /// `self` followed by `u ↦ scale f(u)`; a map that is the identity is left out.
    pub(super) fn then(&self, scale: f64, function: &Function) -> Self {
        let mut maps = self.maps.clone();
        let identity = matches!(
            function,
            Function::Linear { slope, intercept } if *slope == 1.0 && *intercept == 0.0
        );
        if !(identity && scale == 1.0) {
            maps.push((scale, function.clone()));
        }
        Self {
            coordinate: self.coordinate,
            maps,
        }
    }

    /// [θ, dθ/dq, d²θ/dq²] at the free coordinate's value `q`, by the chain rule:
    /// `(u, u', u'') ↦ (s f(u), s f'(u) u', s (f''(u) u'² + f'(u) u''))`.
    pub(super) fn evaluate(&self, q: f64) -> [f64; 3] {
        let mut u = [q, 1.0, 0.0];
        for (scale, function) in &self.maps {
            let [f, f1, f2] = function.derivatives(u[0]);
            u = [
                scale * f,
                scale * f1 * u[1],
                scale * (f2 * u[1] * u[1] + f1 * u[2]),
            ];
        }
        u
    }
}

/// Mass, centre of mass and inertia about it of what is attached to a node, in its frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct BodyInertia {
    /// m [kg]
    pub(super) mass: f64,
    /// c [m], in the node's frame.
    pub(super) centre_of_mass: Vector3<f64>,
    /// I_c [kg m²] about the centre of mass, in the node's frame.
    pub(super) about_centre: Matrix3<f64>,
}

impl BodyInertia {
    /// From the `[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]` of OpenSim and the project's models (products
    /// as the matrix's off-diagonal entries), the body's frame placed in the node's by `placement`.
    pub(super) fn from_body(
        mass: f64,
        centre_of_mass: Vector3<f64>,
        inertia: [f64; 6],
        placement: &Placement,
    ) -> Self {
        let [ixx, iyy, izz, ixy, ixz, iyz] = inertia;
        let local = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
        let r = placement.rotation;
        Self {
            mass,
            centre_of_mass: placement.apply(&centre_of_mass),
            about_centre: r * local * r.transpose(),
        }
    }

    /// The two bodies as one (parallel-axis theorem about the joint centre of mass).
    pub(super) fn combined(&self, other: &BodyInertia) -> BodyInertia {
        let mass = self.mass + other.mass;
        if mass == 0.0 {
            return *self;
        }
        let c = (self.centre_of_mass * self.mass + other.centre_of_mass * other.mass) / mass;
        BodyInertia {
            mass,
            centre_of_mass: c,
            about_centre: self.about_centre
                + other.about_centre
                + parallel_axis(self.mass, &(self.centre_of_mass - c))
                + parallel_axis(other.mass, &(other.centre_of_mass - c)),
        }
    }
}

/// A frame of the tree: placed by `offset` in its parent node's frame (the ground's for `None`),
/// then moved by `primitive`; what is attached to it has `inertia`. Made by [`Node::new`], which
/// derives `turn` from `offset` and `primitive`: those two are not changed afterwards (only
/// `parent` is renumbered and `inertia` attached).
#[derive(Debug, Clone)]
pub(super) struct Node {
    /// The parent node, earlier in the list; `None` for the ground.
    pub(super) parent: Option<usize>,
    pub(super) offset: Placement,
    pub(super) primitive: Primitive,
    pub(super) inertia: Option<BodyInertia>,
    /// `offset` and `primitive` combined, for the kinematics pass.
    pub(super) turn: Turn,
}

impl Node {
    pub(super) fn new(
        parent: Option<usize>,
        offset: Placement,
        primitive: Primitive,
        inertia: Option<BodyInertia>,
    ) -> Self {
        Self {
            turn: Turn::of(&offset, &primitive),
            parent,
            offset,
            primitive,
            inertia,
        }
    }
}

/// A node's offset rotation `E` and primitive axis `a` combined, so that a pose costs one
/// product with the parent's orientation: by Rodrigues' formula
/// `E Rot(a, θ) = E a aᵀ + cos θ (E - E a aᵀ) + sin θ E [a]×` for a rotation (`E` alone for a
/// translation), and the axis in the parent's frame is `E a`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Turn {
    /// `E a`
    pub(super) direction: Vector3<f64>,
    /// `E a aᵀ`
    pub(super) along: Matrix3<f64>,
    /// `E - E a aᵀ`
    pub(super) across: Matrix3<f64>,
    /// `E [a]×`
    pub(super) cross: Matrix3<f64>,
}

impl Turn {
    fn of(offset: &Placement, primitive: &Primitive) -> Self {
        let (e, a) = (offset.rotation, primitive.axis);
        let direction = e * a;
        let along = direction * a.transpose();
        Self {
            direction,
            along,
            across: e - along,
            cross: e * a.cross_matrix(),
        }
    }

    /// `E Rot(a, θ)`, for a rotation primitive.
    pub(super) fn rotation(&self, theta: f64) -> Matrix3<f64> {
        let (sin, cos) = theta.sin_cos();
        self.along + self.across * cos + self.cross * sin
    }
}

/// Adds `body` to a node's inertia.
pub(super) fn attach(inertia: &mut Option<BodyInertia>, body: BodyInertia) {
    *inertia = Some(match inertia {
        Some(existing) => existing.combined(&body),
        None => body,
    });
}

/// The nodes without inertia anywhere in their subtree dropped (they add nothing to the
/// dynamics), the parents renumbered.
pub(super) fn without_massless_leaves(nodes: Vec<Node>) -> Vec<Node> {
    let mut carries_mass: Vec<bool> = nodes
        .iter()
        .map(|n| {
            n.inertia
                .is_some_and(|i| i.mass != 0.0 || i.about_centre != Matrix3::zeros())
        })
        .collect();
    for i in (0..nodes.len()).rev() {
        if let (true, Some(p)) = (carries_mass[i], nodes[i].parent) {
            carries_mass[p] = true;
        }
    }
    let mut renumbered = vec![None; nodes.len()];
    let mut kept = Vec::new();
    for (i, mut node) in nodes.into_iter().enumerate() {
        if carries_mass[i] {
            node.parent = node
                .parent
                .map(|p| renumbered[p].expect("a parent before its child"));
            renumbered[i] = Some(kept.len());
            kept.push(node);
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::opensim::function::{CubicSpline, SplineEnds};

    /// The combined offset and rotation is the product it replaces, to rounding.
    #[test]
    fn a_turn_is_the_offset_times_the_rotation() {
        let offset = Placement {
            rotation: rotation_about(&Vector3::new(0.36, 0.48, 0.8), 0.7),
            translation: Vector3::new(0.1, -0.2, 0.3),
        };
        let axis = Vector3::new(-0.3, 0.5, 0.7).normalize();
        let primitive = Primitive {
            kind: MotionKind::Rotation,
            axis,
            drive: Drive::identity(0),
        };
        let turn = Node::new(None, offset, primitive, None).turn;
        assert!((turn.direction - offset.rotation * axis).norm() < 1e-15);
        for theta in [-2.5, -0.3, 0.0, 0.4, 3.0] {
            let product = offset.rotation * rotation_about(&axis, theta);
            let error = (turn.rotation(theta) - product).abs().max();
            assert!(error < 1e-15, "θ = {theta}: {error:e}");
        }
    }

    #[test]
    fn drive_derivatives_follow_the_chain_rule() {
        let coupler = Function::Spline(CubicSpline::new(
            vec![-0.5, 0.0, 0.4, 1.0],
            vec![-0.7, 0.0, 0.3, 0.5],
            SplineEnds::Simm,
        ));
        let axis = Function::Polynomial(vec![0.3, -0.2, 1.1, 0.05]);
        let drive = Drive::identity(0).then(0.8, &coupler).then(1.0, &axis);
        assert_eq!(drive.maps.len(), 2);
        let h = 1e-5;
        for q in [-0.3, 0.1, 0.7] {
            let [v, d1, d2] = drive.evaluate(q);
            let value = |q: f64| drive.evaluate(q)[0];
            assert_eq!(v, axis.value(0.8 * coupler.value(q)));
            let fd1 = (value(q + h) - value(q - h)) / (2.0 * h);
            let fd2 = (value(q + h) - 2.0 * v + value(q - h)) / (h * h);
            assert!((d1 - fd1).abs() < 1e-8, "{d1} {fd1}");
            assert!((d2 - fd2).abs() < 1e-4, "{d2} {fd2}");
        }
        let identity = Function::Linear {
            slope: 1.0,
            intercept: 0.0,
        };
        assert!(Drive::identity(2).then(1.0, &identity).maps.is_empty());
    }

    #[test]
    fn combined_inertia_is_the_parallel_axis_sum() {
        let a = BodyInertia {
            mass: 1.0,
            centre_of_mass: Vector3::new(0.1, 0.0, 0.0),
            about_centre: Matrix3::from_diagonal(&Vector3::new(1e-3, 2e-3, 3e-3)),
        };
        let b = BodyInertia {
            mass: 3.0,
            centre_of_mass: Vector3::new(-0.1, 0.2, 0.0),
            about_centre: Matrix3::from_diagonal(&Vector3::new(4e-3, 1e-3, 2e-3)),
        };
        let ab = a.combined(&b);
        // The inertia about the origin is the same whichever way it is summed.
        let about_origin =
            |i: &BodyInertia| i.about_centre + parallel_axis(i.mass, &i.centre_of_mass);
        let expected = about_origin(&a) + about_origin(&b);
        assert!((about_origin(&ab) - expected).norm() < 1e-15);
        assert_eq!(ab.mass, 4.0);
    }
}

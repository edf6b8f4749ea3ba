//! Reader for the part of the OpenSim 4 model format (`.osim`) that limb models use, with
//! OpenSim's path geometry: muscle lengths and moment arms at a posture.
//!
//! Supported: bodies (mass, centre of mass, inertia); `WeldJoint`, `PinJoint` and `CustomJoint`
//! (SpatialTransform: three rotations about their axes in order, each about the axis in the frame
//! the previous rotations give, then three translations along their axes in the joint's parent
//! frame), each transform axis a function of one coordinate; parent and child
//! `PhysicalOffsetFrame`s; coordinates with ranges, locks and defaults;
//! `CoordinateCouplerConstraint` (a dependent coordinate as a function of one independent one);
//! functions `Constant`, `LinearFunction`, `PolynomialFunction`, `SimmSpline`,
//! `NaturalCubicSpline`, `PiecewiseLinearFunction`, `MultiplierFunction`; muscles
//! `Thelen2003Muscle`, `Millard2012EquilibriumMuscle`, `Schutte1993Muscle_Deprecated`,
//! `DeGrooteFregly2016Muscle` with their `GeometryPath` (`PathPoint`, `ConditionalPathPoint`,
//! `MovingPathPoint`, `PathWrap` with range and method) and wrap objects `WrapCylinder`,
//! `WrapEllipsoid`, `WrapSphere`, `WrapTorus` with quadrants. Every other element that carries
//! model content (other joints, constraints, forces, wrap objects, functions) is listed in
//! [`OsimModel::unsupported`] by element, name and path; an unsupported element that a supported
//! one needs (a joint function, a muscle's path point) is an error.
//!
//! Moment arms follow OpenSim's `MomentArmSolver`: r = -dl/dq for each independent coordinate,
//! with dependent coordinates moved through their couplings. They are computed as OpenSim's
//! virtual-work method does: the path found at the posture is held (its points fixed on their
//! bodies, moving path points moving with their coordinate), and the rate of its length is the sum
//! over straight segments of the unit direction dotted with the relative velocity of the segment
//! ends, the body point velocities from central differences of the (smooth) kinematics with
//! h = 1e-6. No derivative is taken through a wrap algorithm's branches. As in OpenSim's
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
//!
//! Tangent points are placed as OpenSim places them, including its caching of their ground
//! locations per posture (see `compute_path`), which makes the path of a muscle over several
//! wrap objects depend on the pass in which each tangent point was first placed.
mod dom;
pub mod function;
pub mod wrap;

use std::collections::HashMap;
use std::fmt;
use std::path::Path;

use nalgebra::{DMatrix, Matrix3, Rotation3, Unit, Vector3};

use dom::Element;
use function::{CubicSpline, Function, SplineEnds};
use wrap::{CylinderTangents, EllipsoidMethod, Quadrant, WrapOutcome, WrapStatus};

/// What went wrong reading a model.
#[derive(Debug, Clone, PartialEq)]
pub enum OsimError {
    /// The file could not be read.
    Io { file: String, message: String },
    /// The XML is malformed.
    Xml {
        file: String,
        line: usize,
        message: String,
    },
    /// An element is missing, malformed or refers to something absent.
    Invalid {
        file: String,
        element: String,
        name: String,
        line: usize,
        message: String,
    },
    /// A posture of the wrong size.
    Posture { expected: usize, got: usize },
}

impl fmt::Display for OsimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OsimError::Io { file, message } => write!(f, "{file}: cannot read: {message}"),
            OsimError::Xml {
                file,
                line,
                message,
            } => write!(f, "{file}:{line}: malformed XML: {message}"),
            OsimError::Invalid {
                file,
                element,
                name,
                line,
                message,
            } => write!(f, "{file}:{line}: <{element} name=\"{name}\">: {message}"),
            OsimError::Posture { expected, got } => write!(
                f,
                "posture has {got} values; the model has {expected} independent coordinates"
            ),
        }
    }
}

impl std::error::Error for OsimError {}

/// One element of the file that this reader does not model.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnsupportedElement {
    /// The element's tag (`CoordinateLimitForce`, `BallJoint`, ...).
    pub element: String,
    /// Its `name` attribute.
    pub name: String,
    /// Where it is in the model (`/forceset/ECU_limit`).
    pub path: String,
    /// What is not imported.
    pub reason: String,
}

/// Everything of the file that is not imported, by element.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct UnsupportedReport {
    pub elements: Vec<UnsupportedElement>,
}

impl UnsupportedReport {
    /// True when everything was imported.
    pub fn is_empty(&self) -> bool {
        self.elements.is_empty()
    }
}

impl fmt::Display for UnsupportedReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for e in &self.elements {
            writeln!(f, "{} <{}> {:?}: {}", e.path, e.element, e.name, e.reason)?;
        }
        Ok(())
    }
}

/// A body's inertial properties (body frame).
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    pub name: String,
    /// kg
    pub mass: f64,
    /// m, in the body frame
    pub mass_center: Vector3<f64>,
    /// Ixx Iyy Izz Ixy Ixz Iyz about the centre of mass (kg m²)
    pub inertia: [f64; 6],
}

/// A generalized coordinate.
#[derive(Debug, Clone, PartialEq)]
pub struct Coordinate {
    pub name: String,
    /// The joint that owns it.
    pub joint: String,
    /// [min, max] (rad or m)
    pub range: (f64, f64),
    pub locked: bool,
    pub clamped: bool,
    pub default_value: f64,
    /// Set by a CoordinateCouplerConstraint: the name of that constraint.
    pub coupler: Option<String>,
}

impl Coordinate {
    /// True when a coupler constraint sets this coordinate.
    pub fn is_dependent(&self) -> bool {
        self.coupler.is_some()
    }
}

/// The Hill muscle model a muscle names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MuscleModel {
    Thelen2003,
    Millard2012Equilibrium,
    Schutte1993,
    DeGrooteFregly2016,
}

impl MuscleModel {
    fn from_tag(tag: &str) -> Option<Self> {
        Some(match tag {
            "Thelen2003Muscle" => MuscleModel::Thelen2003,
            "Millard2012EquilibriumMuscle" | "Millard2012AccelerationMuscle" => {
                MuscleModel::Millard2012Equilibrium
            }
            "Schutte1993Muscle_Deprecated" | "Schutte1993Muscle" => MuscleModel::Schutte1993,
            "DeGrooteFregly2016Muscle" => MuscleModel::DeGrooteFregly2016,
            _ => return None,
        })
    }
}

/// A muscle's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Muscle {
    pub name: String,
    pub model: MuscleModel,
    /// F0 (N)
    pub max_isometric_force: f64,
    /// l_opt (m)
    pub optimal_fiber_length: f64,
    /// l_slack (m)
    pub tendon_slack_length: f64,
    /// rad
    pub pennation_angle_at_optimal: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Transform {
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
}

impl Transform {
    fn identity() -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }
    fn from_xyz_body_fixed(angles: &Vector3<f64>, translation: Vector3<f64>) -> Self {
        let rotation = Rotation3::from_axis_angle(&Vector3::x_axis(), angles.x)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), angles.y)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), angles.z);
        Self {
            rotation: *rotation.matrix(),
            translation,
        }
    }
    fn compose(&self, other: &Transform) -> Transform {
        Transform {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }
    fn inverse(&self) -> Transform {
        let rt = self.rotation.transpose();
        Transform {
            rotation: rt,
            translation: -(rt * self.translation),
        }
    }
    fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }
    fn apply_inverse(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.transpose() * (p - self.translation)
    }
}

/// A frame fixed on a body (0 = ground).
#[derive(Debug, Clone, Copy)]
struct FrameOnBody {
    body: usize,
    offset: Transform,
}

#[derive(Debug, Clone)]
struct TransformAxis {
    axis: Vector3<f64>,
    coordinate: Option<usize>,
    function: Function,
}

#[derive(Debug, Clone)]
enum JointMotion {
    Weld,
    Pin(usize),
    Custom(Vec<TransformAxis>),
}

#[derive(Debug, Clone)]
struct Joint {
    parent: FrameOnBody,
    child: FrameOnBody,
    motion: JointMotion,
}

#[derive(Debug, Clone)]
struct Coupler {
    dependent: usize,
    independent: usize,
    function: Function,
    scale: f64,
}

#[derive(Debug, Clone)]
enum PointKind {
    Fixed,
    Conditional {
        coordinate: usize,
        range: (f64, f64),
    },
    Moving {
        location: Box<[(Function, Option<usize>); 3]>,
    },
}

#[derive(Debug, Clone)]
struct PathPoint {
    name: String,
    frame: FrameOnBody,
    location: Vector3<f64>,
    kind: PointKind,
}

#[derive(Debug, Clone)]
enum Shape {
    Cylinder {
        radius: f64,
        length: f64,
    },
    Ellipsoid {
        dimensions: Vector3<f64>,
    },
    Sphere {
        radius: f64,
    },
    Torus {
        inner_radius: f64,
        outer_radius: f64,
    },
}

#[derive(Debug, Clone)]
struct WrapObject {
    body: usize,
    /// Wrap frame in the body frame (offset frame included).
    pose: Transform,
    active: bool,
    quadrant: Option<Quadrant>,
    shape: Shape,
}

#[derive(Debug, Clone)]
struct PathWrap {
    wrap_object: usize,
    method: EllipsoidMethod,
    /// 1-based path point indices; < 1 means the first (last) point.
    range: (i64, i64),
}

#[derive(Debug, Clone)]
struct GeometryPath {
    points: Vec<PathPoint>,
    wraps: Vec<PathWrap>,
}

/// An imported OpenSim model.
#[derive(Debug, Clone)]
pub struct OsimModel {
    name: String,
    bodies: Vec<Body>,
    coordinates: Vec<Coordinate>,
    independent: Vec<usize>,
    joints: Vec<Joint>,
    couplers: Vec<Coupler>,
    wrap_objects: Vec<WrapObject>,
    wrap_names: Vec<String>,
    muscles: Vec<Muscle>,
    paths: Vec<GeometryPath>,
    unsupported: UnsupportedReport,
}

/// A node of a path at a posture: a path point, or one of a PathWrap's two tangent points.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Node {
    Point(usize),
    Tangent { wrap: usize, second: bool },
}

/// A PathWrap's tangent points (wrap object's body frame) and its surface length.
type Tangents = (Vector3<f64>, Vector3<f64>, f64);

/// A path found at a posture.
#[derive(Debug, Clone)]
struct PathState {
    nodes: Vec<Node>,
    /// Per PathWrap: tangent points in the wrap object's body frame and the surface length.
    tangents: Vec<Option<Tangents>>,
    /// Per PathWrap: the ground locations of its two tangent points as first asked for at this
    /// posture (see [`OsimModel::compute_path`]).
    frozen: Vec<[Option<Vector3<f64>>; 2]>,
}

/// Body frames in ground at a posture (index 0 = ground).
struct Pose {
    coordinates: Vec<f64>,
    bodies: Vec<Transform>,
}

const DERIVATIVE_STEP: f64 = 1e-6;

impl OsimModel {
    /// Reads a `.osim` file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, OsimError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| OsimError::Io {
            file: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_str_named(&text, &path.display().to_string())
    }

    /// Reads a model from the text of a `.osim` file.
    #[allow(clippy::should_implement_trait)]
    pub fn from_str(text: &str) -> Result<Self, OsimError> {
        Self::from_str_named(text, "<string>")
    }

    /// Reads a model from `text`, naming `file` in errors.
    pub fn from_str_named(text: &str, file: &str) -> Result<Self, OsimError> {
        let root = dom::parse(text, file)?;
        Reader::new(file).read(&root)
    }

    /// The model's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Bodies, ground first.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// All coordinates in the order the joints list them.
    pub fn coordinates(&self) -> &[Coordinate] {
        &self.coordinates
    }

    /// The coordinates not set by a coupler, in model order: the posture's entries.
    pub fn independent_coordinates(&self) -> Vec<&Coordinate> {
        self.independent
            .iter()
            .map(|&i| &self.coordinates[i])
            .collect()
    }

    /// Default values of the independent coordinates.
    pub fn default_posture(&self) -> Vec<f64> {
        self.independent
            .iter()
            .map(|&i| self.coordinates[i].default_value)
            .collect()
    }

    /// Muscles in ForceSet order.
    pub fn muscles(&self) -> &[Muscle] {
        &self.muscles
    }

    /// What the reader did not import.
    pub fn unsupported(&self) -> &UnsupportedReport {
        &self.unsupported
    }

    /// All coordinate values (dependent ones from their couplers) for a posture.
    pub fn all_coordinates(&self, q_independent: &[f64]) -> Result<Vec<f64>, OsimError> {
        if q_independent.len() != self.independent.len() {
            return Err(OsimError::Posture {
                expected: self.independent.len(),
                got: q_independent.len(),
            });
        }
        let mut q: Vec<f64> = self.coordinates.iter().map(|c| c.default_value).collect();
        for (&i, &v) in self.independent.iter().zip(q_independent) {
            q[i] = v;
        }
        for c in &self.couplers {
            q[c.dependent] = c.scale * c.function.value(q[c.independent]);
        }
        Ok(q)
    }

    fn pose(&self, coordinates: Vec<f64>) -> Pose {
        let mut bodies = vec![Transform::identity(); self.bodies.len()];
        for joint in &self.joints {
            let motion = match &joint.motion {
                JointMotion::Weld => Transform::identity(),
                JointMotion::Pin(c) => Transform {
                    rotation: *Rotation3::from_axis_angle(&Vector3::z_axis(), coordinates[*c])
                        .matrix(),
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
            let parent = bodies[joint.parent.body].compose(&joint.parent.offset);
            bodies[joint.child.body] = parent
                .compose(&motion)
                .compose(&joint.child.offset.inverse());
        }
        Pose {
            coordinates,
            bodies,
        }
    }

    /// Location of a path point in its body frame.
    fn point_location(point: &PathPoint, coordinates: &[f64]) -> Vector3<f64> {
        let local = match &point.kind {
            PointKind::Moving { location } => Vector3::new(
                location[0]
                    .0
                    .value(location[0].1.map_or(0.0, |c| coordinates[c])),
                location[1]
                    .0
                    .value(location[1].1.map_or(0.0, |c| coordinates[c])),
                location[2]
                    .0
                    .value(location[2].1.map_or(0.0, |c| coordinates[c])),
            ),
            _ => point.location,
        };
        point.frame.offset.apply(&local)
    }

    fn point_active(point: &PathPoint, coordinates: &[f64]) -> bool {
        match &point.kind {
            PointKind::Conditional { coordinate, range } => {
                let v = coordinates[*coordinate];
                v >= range.0 && v <= range.1
            }
            _ => true,
        }
    }

    fn node_body(&self, path: &GeometryPath, node: Node) -> usize {
        match node {
            Node::Point(i) => path.points[i].frame.body,
            Node::Tangent { wrap, .. } => self.wrap_objects[path.wraps[wrap].wrap_object].body,
        }
    }

    fn node_ground(
        &self,
        path: &GeometryPath,
        state: &PathState,
        node: Node,
        pose: &Pose,
    ) -> Vector3<f64> {
        match node {
            Node::Point(i) => {
                let p = &path.points[i];
                pose.bodies[p.frame.body].apply(&Self::point_location(p, &pose.coordinates))
            }
            Node::Tangent { wrap, second } => {
                let (r1, r2, _) = state.tangents[wrap].expect("tangent node of a wrapped PathWrap");
                let body = self.wrap_objects[path.wraps[wrap].wrap_object].body;
                pose.bodies[body].apply(if second { &r2 } else { &r1 })
            }
        }
    }

    /// A node's location in ground as OpenSim reports it (`Point::getLocationInGround`): a
    /// tangent point's location as first asked for at this posture, if it has been.
    fn node_reported(
        &self,
        path: &GeometryPath,
        state: &PathState,
        node: Node,
        pose: &Pose,
    ) -> Vector3<f64> {
        if let Node::Tangent { wrap, second } = node {
            if let Some(g) = state.frozen[wrap][usize::from(second)] {
                return g;
            }
        }
        self.node_ground(path, state, node, pose)
    }

    /// [`Self::node_reported`], freezing a tangent point's location on the first request.
    fn node_reported_freezing(
        &self,
        path: &GeometryPath,
        state: &mut PathState,
        node: Node,
        pose: &Pose,
    ) -> Vector3<f64> {
        let g = self.node_reported(path, state, node, pose);
        if let Node::Tangent { wrap, second } = node {
            state.frozen[wrap][usize::from(second)] = Some(g);
        }
        g
    }

    /// OpenSim's `GeometryPath::computePath`: the active points, then the wrap objects applied
    /// in turn (up to 8 passes when there are several, until the length settles).
    ///
    /// OpenSim caches a point's ground location per posture (`Point::getLocationInGround`
    /// fills a Position-stage cache entry on first use), and a PathWrap's two tangent points
    /// are the same point objects on every pass. So the first time a tangent point's ground
    /// location is asked for (the path length after the pass that placed it, or a length
    /// change of a "wrapped" segment ending on it), that location stays for the rest of the
    /// posture, while later passes move the point in its body (`setLocation`). The wrap
    /// algorithms read the moved location (`getLocation`, converted to the wrap frame); the
    /// path length, the segment length changes, the reported path and the segment directions
    /// of the moment arm read the first one. Passes converge on the latter's length. Where a
    /// later pass moves a tangent point far (arm26's TRIlong over TRIlonghh and TRIlongglen at
    /// high shoulder elevation), OpenSim's path is then not the converged one; it is reproduced
    /// here as OpenSim computes it.
    fn compute_path(&self, path: &GeometryPath, pose: &Pose) -> PathState {
        let mut state = PathState {
            nodes: (0..path.points.len())
                .filter(|&i| Self::point_active(&path.points[i], &pose.coordinates))
                .map(Node::Point)
                .collect(),
            tangents: vec![None; path.wraps.len()],
            frozen: vec![[None, None]; path.wraps.len()],
        };
        if path.wraps.is_empty() {
            return state;
        }
        let single = path.wraps.len() == 1;
        let mut order: Vec<usize> = (0..path.wraps.len()).collect();
        let mut results = vec![WrapStatus::NoWrap; path.wraps.len()];
        let passes = if single { 1 } else { 8 };
        let mut last_length = f64::INFINITY;
        for pass in 0..passes {
            for slot in 0..order.len() {
                let w = order[slot];
                results[slot] = WrapStatus::NoWrap;
                state
                    .nodes
                    .retain(|n| !matches!(n, Node::Tangent { wrap, .. } if *wrap == w));
                state.tangents[w] = None;
                let pw = &path.wraps[w];
                let object = &self.wrap_objects[pw.wrap_object];
                if !object.active {
                    continue;
                }
                let n_points = path.points.len() as i64;
                let first = if pw.range.0 < 1 { 0 } else { pw.range.0 - 1 };
                let last = if pw.range.1 < 1 {
                    n_points - 1
                } else {
                    pw.range.1 - 1
                };
                let active =
                    |i: i64| Self::point_active(&path.points[i as usize], &pose.coordinates);
                let Some(start_point) = (first..=last).find(|&i| active(i)) else {
                    break;
                };
                let Some(end_point) = (first..=last).rev().find(|&i| active(i)) else {
                    break;
                };
                let find = |p: i64| {
                    state
                        .nodes
                        .iter()
                        .position(|n| *n == Node::Point(p as usize))
                };
                let (Some(start), Some(end)) = (find(start_point), find(end_point)) else {
                    break;
                };
                let mut best: Option<(usize, WrapOutcome)> = None;
                let mut smallest_change = f64::INFINITY;
                for segment in start..end {
                    let (a, b) = (state.nodes[segment], state.nodes[segment + 1]);
                    if let (Node::Tangent { wrap: wa, .. }, Node::Tangent { wrap: wb, .. }) = (a, b)
                    {
                        if path.wraps[wa].wrap_object == path.wraps[wb].wrap_object {
                            continue;
                        }
                    }
                    let ga = self.node_ground(path, &state, a, pose);
                    let gb = self.node_ground(path, &state, b, pose);
                    let outcome = self.wrap_segment(object, pw, &ga, &gb, pose, single);
                    results[slot] = outcome.status;
                    match outcome.status {
                        WrapStatus::Mandatory => {
                            best = Some((segment, outcome));
                            break;
                        }
                        WrapStatus::Wrapped => {
                            let body = &pose.bodies[object.body];
                            let ra = self.node_reported_freezing(path, &mut state, a, pose);
                            let rb = self.node_reported_freezing(path, &mut state, b, pose);
                            let change = (ra - body.apply(&outcome.r1)).norm()
                                + outcome.surface_length
                                + (rb - body.apply(&outcome.r2)).norm()
                                - (ra - rb).norm();
                            if change < smallest_change {
                                best = Some((segment, outcome));
                                smallest_change = change;
                            }
                        }
                        _ => {}
                    }
                }
                if let Some((segment, outcome)) = best {
                    if outcome.has_surface_points {
                        state.tangents[w] = Some((outcome.r1, outcome.r2, outcome.surface_length));
                        state.nodes.insert(
                            segment + 1,
                            Node::Tangent {
                                wrap: w,
                                second: false,
                            },
                        );
                        state.nodes.insert(
                            segment + 2,
                            Node::Tangent {
                                wrap: w,
                                second: true,
                            },
                        );
                    }
                }
            }
            for k in 0..state.nodes.len() {
                let node = state.nodes[k];
                self.node_reported_freezing(path, &mut state, node, pose);
            }
            let length = self.path_length(path, &state, pose);
            if (length - last_length).abs() < 0.0005 {
                break;
            }
            last_length = length;
            if pass == 0
                && !single
                && results[0] == WrapStatus::NoWrap
                && results[1] == WrapStatus::InsideRadius
            {
                order.swap(0, 1);
                let w0 = 0;
                state
                    .nodes
                    .retain(|n| !matches!(n, Node::Tangent { wrap, .. } if *wrap == w0));
                state.tangents[w0] = None;
            }
        }
        state
    }

    fn wrap_segment(
        &self,
        object: &WrapObject,
        pw: &PathWrap,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
        pose: &Pose,
        single_wrap: bool,
    ) -> WrapOutcome {
        let in_body = |p: &Vector3<f64>| pose.bodies[object.body].apply_inverse(p);
        let p1 = object.pose.apply_inverse(&in_body(a));
        let p2 = object.pose.apply_inverse(&in_body(b));
        let mut outcome = match &object.shape {
            Shape::Cylinder { radius, length } => wrap::wrap_cylinder(
                &p1,
                &p2,
                *radius,
                *length,
                object.quadrant,
                if single_wrap {
                    CylinderTangents::Preliminary
                } else {
                    CylinderTangents::Refined
                },
            ),
            Shape::Ellipsoid { dimensions } => {
                wrap::wrap_ellipsoid(&p1, &p2, dimensions, object.quadrant, pw.method)
            }
            Shape::Sphere { radius } => wrap::wrap_sphere(&p1, &p2, *radius, object.quadrant),
            Shape::Torus {
                inner_radius,
                outer_radius,
            } => wrap::wrap_torus(&p1, &p2, *inner_radius, *outer_radius, object.quadrant),
        };
        outcome.r1 = object.pose.apply(&outcome.r1);
        outcome.r2 = object.pose.apply(&outcome.r2);
        outcome
    }

    fn path_length(&self, path: &GeometryPath, state: &PathState, pose: &Pose) -> f64 {
        let mut length = 0.0;
        for pair in state.nodes.windows(2) {
            if let (
                Node::Tangent { wrap: wa, .. },
                Node::Tangent {
                    wrap: wb,
                    second: true,
                },
            ) = (pair[0], pair[1])
            {
                if path.wraps[wa].wrap_object == path.wraps[wb].wrap_object {
                    length += state.tangents[wb].map_or(0.0, |t| t.2);
                    continue;
                }
            }
            length += (self.node_reported(path, state, pair[1], pose)
                - self.node_reported(path, state, pair[0], pose))
            .norm();
        }
        length
    }

    /// Muscle-tendon (path) lengths at a posture of the independent coordinates (m).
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
        let pose = self.pose(self.all_coordinates(q_independent)?);
        let states: Vec<PathState> = self
            .paths
            .iter()
            .map(|p| self.compute_path(p, &pose))
            .collect();
        let mut arms = DMatrix::zeros(self.independent.len(), self.paths.len());
        for j in 0..self.independent.len() {
            let shifted = |delta: f64| -> Result<Pose, OsimError> {
                let mut q = q_independent.to_vec();
                q[j] += delta;
                Ok(self.pose(self.all_coordinates(&q)?))
            };
            let plus = shifted(DERIVATIVE_STEP)?;
            let minus = shifted(-DERIVATIVE_STEP)?;
            for (m, (path, state)) in self.paths.iter().zip(&states).enumerate() {
                let mut rate = 0.0;
                for pair in state.nodes.windows(2) {
                    let (a, b) = (pair[0], pair[1]);
                    if let (Node::Tangent { wrap: wa, .. }, Node::Tangent { wrap: wb, .. }) = (a, b)
                    {
                        if wa == wb {
                            continue;
                        }
                    }
                    // As OpenSim's GeometryPath::addInEquivalentForces: a segment whose ends
                    // are on one body does no work, even when an end is a moving path point.
                    if self.node_body(path, a) == self.node_body(path, b) {
                        continue;
                    }
                    // The direction from the reported locations, the velocities at the points
                    // where the force acts (the tangent points' current locations), as in
                    // OpenSim's GeometryPath::addInEquivalentForces.
                    let direction = (self.node_reported(path, state, b, &pose)
                        - self.node_reported(path, state, a, &pose))
                    .normalize();
                    let velocity = |n: Node| {
                        (self.node_ground(path, state, n, &plus)
                            - self.node_ground(path, state, n, &minus))
                            / (2.0 * DERIVATIVE_STEP)
                    };
                    rate += direction.dot(&(velocity(b) - velocity(a)));
                }
                arms[(j, m)] = -rate;
            }
        }
        Ok(arms)
    }
}

// ---------------------------------------------------------------------------------------------
// Reading

struct Reader<'f> {
    file: &'f str,
    unsupported: UnsupportedReport,
}

/// Elements that only draw things or configure tools: skipped without a report.
const PRESENTATION: &[&str] = &[
    "FrameGeometry",
    "attached_geometry",
    "Appearance",
    "Mesh",
    "components",
    "MarkerSet",
    "ProbeSet",
    "ControllerSet",
    "ContactGeometrySet",
    "ComponentSet",
    "credits",
    "publications",
    "length_units",
    "force_units",
    "gravity",
    "defaults",
];

impl<'f> Reader<'f> {
    fn new(file: &'f str) -> Self {
        Self {
            file,
            unsupported: UnsupportedReport::default(),
        }
    }

    fn invalid(&self, e: &Element, message: impl Into<String>) -> OsimError {
        OsimError::Invalid {
            file: self.file.to_string(),
            element: e.tag.clone(),
            name: e.name.clone(),
            line: e.line,
            message: message.into(),
        }
    }

    fn report(&mut self, e: &Element, path: String, reason: impl Into<String>) {
        self.unsupported.elements.push(UnsupportedElement {
            element: e.tag.clone(),
            name: e.name.clone(),
            path,
            reason: reason.into(),
        });
    }

    fn numbers(&self, e: &Element, tag: &str) -> Result<Vec<f64>, OsimError> {
        let text = e
            .child_text(tag)
            .ok_or_else(|| self.invalid(e, format!("missing <{tag}>")))?;
        text.split_whitespace()
            .map(|t| {
                t.parse::<f64>()
                    .map_err(|_| self.invalid(e, format!("<{tag}> holds {t:?}, not a number")))
            })
            .collect()
    }

    fn number(&self, e: &Element, tag: &str) -> Result<f64, OsimError> {
        let v = self.numbers(e, tag)?;
        if v.len() != 1 {
            return Err(self.invalid(
                e,
                format!("<{tag}> should hold one number, holds {}", v.len()),
            ));
        }
        Ok(v[0])
    }

    fn number_or(&self, e: &Element, tag: &str, default: f64) -> Result<f64, OsimError> {
        if e.child(tag).is_some() {
            self.number(e, tag)
        } else {
            Ok(default)
        }
    }

    fn vec3(&self, e: &Element, tag: &str) -> Result<Vector3<f64>, OsimError> {
        let v = self.numbers(e, tag)?;
        if v.len() != 3 {
            return Err(self.invalid(
                e,
                format!("<{tag}> should hold 3 numbers, holds {}", v.len()),
            ));
        }
        Ok(Vector3::new(v[0], v[1], v[2]))
    }

    fn vec3_or(
        &self,
        e: &Element,
        tag: &str,
        default: Vector3<f64>,
    ) -> Result<Vector3<f64>, OsimError> {
        if e.child(tag).is_some() {
            self.vec3(e, tag)
        } else {
            Ok(default)
        }
    }

    fn boolean(&self, e: &Element, tag: &str) -> Result<bool, OsimError> {
        match e.child_text(tag) {
            None => Ok(false),
            Some("true") | Some("1") => Ok(true),
            Some("false") | Some("0") => Ok(false),
            Some(other) => Err(self.invalid(e, format!("<{tag}> holds {other:?}, not true/false"))),
        }
    }

    /// A function element (the child of a property element such as `<x_location>`).
    fn function(&self, e: &Element) -> Result<Function, OsimError> {
        let knots = |reader: &Self| -> Result<(Vec<f64>, Vec<f64>), OsimError> {
            let x = reader.numbers(e, "x")?;
            let y = reader.numbers(e, "y")?;
            if x.len() != y.len() || x.is_empty() {
                return Err(
                    reader.invalid(e, format!("{} x values, {} y values", x.len(), y.len()))
                );
            }
            if x.windows(2).any(|w| w[1] <= w[0]) {
                return Err(reader.invalid(e, "x values are not increasing"));
            }
            Ok((x, y))
        };
        Ok(match e.tag.as_str() {
            "Constant" => Function::Constant(self.number(e, "value")?),
            "LinearFunction" => {
                let c = self.numbers(e, "coefficients")?;
                if c.len() != 2 {
                    return Err(self.invalid(e, "LinearFunction needs 2 coefficients"));
                }
                Function::Linear {
                    slope: c[0],
                    intercept: c[1],
                }
            }
            "PolynomialFunction" => Function::Polynomial(self.numbers(e, "coefficients")?),
            "SimmSpline" | "NaturalCubicSpline" => {
                let (x, y) = knots(self)?;
                if x.len() < 2 {
                    return Err(self.invalid(e, "a spline needs at least 2 knots"));
                }
                let ends = if e.tag == "SimmSpline" {
                    SplineEnds::Simm
                } else {
                    SplineEnds::Natural
                };
                Function::Spline(CubicSpline::new(x, y, ends))
            }
            "PiecewiseLinearFunction" => {
                let (x, y) = knots(self)?;
                Function::PiecewiseLinear { x, y }
            }
            "MultiplierFunction" => {
                let scale = self.number_or(e, "scale", 1.0)?;
                let inner = e
                    .child("function")
                    .and_then(|f| f.children.first())
                    .or_else(|| e.children.iter().find(|c| c.tag != "scale"))
                    .ok_or_else(|| self.invalid(e, "MultiplierFunction without a function"))?;
                Function::Multiplier {
                    scale,
                    inner: Box::new(self.function(inner)?),
                }
            }
            other => return Err(self.invalid(e, format!("function type {other} is not supported"))),
        })
    }

    /// The function held in property element `e` (its only child).
    fn function_in(&self, e: &Element) -> Result<Function, OsimError> {
        let inner = e
            .children
            .first()
            .ok_or_else(|| self.invalid(e, "no function given"))?;
        self.function(inner)
    }

    fn read(mut self, root: &Element) -> Result<OsimModel, OsimError> {
        let model = if root.tag == "Model" {
            root
        } else {
            root.child("Model")
                .ok_or_else(|| self.invalid(root, "no <Model> element"))?
        };
        // Bodies: ground first.
        let mut bodies = vec![Body {
            name: "ground".into(),
            mass: 0.0,
            mass_center: Vector3::zeros(),
            inertia: [0.0; 6],
        }];
        let body_elements = model.set_objects("BodySet");
        if body_elements.is_empty() && model.child("BodySet").is_none() {
            return Err(self.invalid(model, "no <BodySet>"));
        }
        for b in &body_elements {
            if b.tag != "Body" {
                self.report(
                    b,
                    format!("/bodyset/{}", b.name),
                    "not a Body: not imported",
                );
                continue;
            }
            if b.child("Joint").is_some() {
                return Err(self.invalid(b, "joints inside bodies (OpenSim 3 format) are not supported; open and save the model in OpenSim 4"));
            }
            let inertia = self.numbers(b, "inertia").unwrap_or_else(|_| vec![0.0; 6]);
            let mut i6 = [0.0; 6];
            for (k, v) in inertia.iter().take(6).enumerate() {
                i6[k] = *v;
            }
            bodies.push(Body {
                name: b.name.clone(),
                mass: self.number_or(b, "mass", 0.0)?,
                mass_center: self.vec3_or(b, "mass_center", Vector3::zeros())?,
                inertia: i6,
            });
        }
        let body_index: HashMap<String, usize> = bodies
            .iter()
            .enumerate()
            .map(|(i, b)| (b.name.clone(), i))
            .collect();

        // Offset frames: joint-owned ones (by joint and name) and model/body components.
        let joint_elements = model.set_objects("JointSet");
        let mut frames: HashMap<String, (String, Transform, String)> = HashMap::new();
        for j in &joint_elements {
            if let Some(list) = j.child("frames") {
                for f in &list.children {
                    if f.tag != "PhysicalOffsetFrame" {
                        self.report(
                            f,
                            format!("/jointset/{}/{}", j.name, f.name),
                            "frame type not supported",
                        );
                        continue;
                    }
                    let parent = f
                        .child_text("socket_parent")
                        .ok_or_else(|| self.invalid(f, "missing <socket_parent>"))?
                        .to_string();
                    let offset = Transform::from_xyz_body_fixed(
                        &self.vec3_or(f, "orientation", Vector3::zeros())?,
                        self.vec3_or(f, "translation", Vector3::zeros())?,
                    );
                    frames.insert(
                        format!("/jointset/{}/{}", j.name, f.name),
                        (parent, offset, j.name.clone()),
                    );
                }
            }
        }
        let resolve = |reader: &Self,
                       e: &Element,
                       path: &str,
                       joint: Option<&str>|
         -> Result<FrameOnBody, OsimError> {
            let mut offset = Transform::identity();
            let mut current = path.to_string();
            let mut owner = joint.map(str::to_string);
            for _ in 0..32 {
                let trimmed = current.trim_start_matches("../").trim_start_matches("./");
                let name = trimmed.trim_start_matches('/');
                if name == "ground" {
                    return Ok(FrameOnBody { body: 0, offset });
                }
                if let Some(b) = name.strip_prefix("bodyset/") {
                    if let Some(&i) = body_index.get(b) {
                        return Ok(FrameOnBody { body: i, offset });
                    }
                }
                let key = if trimmed.starts_with('/') {
                    trimmed.to_string()
                } else if let Some(j) = &owner {
                    format!("/jointset/{j}/{name}")
                } else {
                    String::new()
                };
                if let Some((parent, o, j)) = frames.get(&key) {
                    offset = o.compose(&offset);
                    current = parent.clone();
                    owner = Some(j.clone());
                    continue;
                }
                if let Some(&i) = body_index.get(name) {
                    return Ok(FrameOnBody { body: i, offset });
                }
                return Err(reader.invalid(e, format!("frame {path:?} not found")));
            }
            Err(reader.invalid(e, format!("frame {path:?}: offset frames nest too deep")))
        };

        // Coordinates (joint order) and joints.
        let mut coordinates: Vec<Coordinate> = Vec::new();
        for j in &joint_elements {
            if let Some(list) = j.child("coordinates") {
                for c in list.children_tagged("Coordinate") {
                    let range = self
                        .numbers(c, "range")
                        .unwrap_or_else(|_| vec![-f64::MAX, f64::MAX]);
                    if range.len() != 2 {
                        return Err(self.invalid(c, "<range> should hold 2 numbers"));
                    }
                    if c.child("prescribed_function")
                        .is_some_and(|p| !p.children.is_empty())
                        && self.boolean(c, "prescribed")?
                    {
                        self.report(
                            c,
                            format!("/jointset/{}/{}", j.name, c.name),
                            "prescribed function not imported",
                        );
                    }
                    coordinates.push(Coordinate {
                        name: c.name.clone(),
                        joint: j.name.clone(),
                        range: (range[0], range[1]),
                        locked: self.boolean(c, "locked")?,
                        clamped: self.boolean(c, "clamped")?,
                        default_value: self.number_or(c, "default_value", 0.0)?,
                        coupler: None,
                    });
                }
            }
        }
        let coordinate_index: HashMap<String, usize> = coordinates
            .iter()
            .enumerate()
            .map(|(i, c)| (c.name.clone(), i))
            .collect();
        let coordinate_by_path =
            |reader: &Self, e: &Element, path: &str| -> Result<usize, OsimError> {
                let name = path.rsplit('/').next().unwrap_or(path);
                coordinate_index
                    .get(name)
                    .copied()
                    .ok_or_else(|| reader.invalid(e, format!("coordinate {path:?} not found")))
            };

        let mut joints_unordered: Vec<Joint> = Vec::new();
        for j in &joint_elements {
            let own: Vec<usize> = j
                .child("coordinates")
                .map(|l| {
                    l.children_tagged("Coordinate")
                        .map(|c| coordinate_index[&c.name])
                        .collect()
                })
                .unwrap_or_default();
            let motion = match j.tag.as_str() {
                "WeldJoint" => JointMotion::Weld,
                "PinJoint" => {
                    let c = *own
                        .first()
                        .ok_or_else(|| self.invalid(j, "PinJoint without a coordinate"))?;
                    JointMotion::Pin(c)
                }
                "CustomJoint" => {
                    let st = j
                        .child("SpatialTransform")
                        .ok_or_else(|| self.invalid(j, "CustomJoint without a SpatialTransform"))?;
                    let mut axes = Vec::new();
                    for name in [
                        "rotation1",
                        "rotation2",
                        "rotation3",
                        "translation1",
                        "translation2",
                        "translation3",
                    ] {
                        let axis = st.children_tagged("TransformAxis").find(|a| a.name == name);
                        let Some(axis) = axis else {
                            axes.push(TransformAxis {
                                axis: Vector3::x(),
                                coordinate: None,
                                function: Function::Constant(0.0),
                            });
                            continue;
                        };
                        let names: Vec<&str> = axis
                            .child_text("coordinates")
                            .unwrap_or("")
                            .split_whitespace()
                            .collect();
                        if names.len() > 1 {
                            return Err(self.invalid(
                                axis,
                                format!(
                                    "transform axis of {} coordinates: only one is supported",
                                    names.len()
                                ),
                            ));
                        }
                        let coordinate = match names.first() {
                            Some(n) => Some(coordinate_by_path(&self, axis, n)?),
                            None => None,
                        };
                        let function = match axis
                            .children
                            .iter()
                            .find(|c| c.tag != "coordinates" && c.tag != "axis")
                        {
                            Some(f) => self.function(f)?,
                            None if coordinate.is_some() => Function::Linear {
                                slope: 1.0,
                                intercept: 0.0,
                            },
                            None => Function::Constant(0.0),
                        };
                        axes.push(TransformAxis {
                            axis: self.vec3(axis, "axis")?,
                            coordinate,
                            function,
                        });
                    }
                    JointMotion::Custom(axes)
                }
                other => {
                    return Err(self.invalid(j, format!("joint type {other} is not supported (WeldJoint, PinJoint and CustomJoint are)")));
                }
            };
            let parent_path = j
                .child_text("socket_parent_frame")
                .ok_or_else(|| self.invalid(j, "missing <socket_parent_frame>"))?;
            let child_path = j
                .child_text("socket_child_frame")
                .ok_or_else(|| self.invalid(j, "missing <socket_child_frame>"))?;
            let parent = resolve(&self, j, parent_path, Some(&j.name))?;
            let child = resolve(&self, j, child_path, Some(&j.name))?;
            if child.body == 0 {
                return Err(self.invalid(j, "the child frame is ground"));
            }
            joints_unordered.push(Joint {
                parent,
                child,
                motion,
            });
        }
        // Order the joints from ground out.
        let mut placed = vec![false; bodies.len()];
        placed[0] = true;
        let mut joints = Vec::new();
        let mut remaining = joints_unordered;
        while !remaining.is_empty() {
            let before = remaining.len();
            let mut rest = Vec::new();
            for joint in remaining {
                if placed[joint.parent.body] {
                    if placed[joint.child.body] {
                        return Err(self.invalid(
                            model,
                            format!(
                                "body {} has two parent joints (closed loop): not supported",
                                bodies[joint.child.body].name
                            ),
                        ));
                    }
                    placed[joint.child.body] = true;
                    joints.push(joint);
                } else {
                    rest.push(joint);
                }
            }
            if rest.len() == before {
                return Err(self.invalid(model, "joints do not connect to ground"));
            }
            remaining = rest;
        }

        // Constraints.
        let mut couplers = Vec::new();
        for c in model.set_objects("ConstraintSet") {
            if c.tag != "CoordinateCouplerConstraint" {
                self.report(
                    c,
                    format!("/constraintset/{}", c.name),
                    "constraint type not supported: not enforced",
                );
                continue;
            }
            if c.child_text("isEnforced") == Some("false") {
                self.report(
                    c,
                    format!("/constraintset/{}", c.name),
                    "not enforced in the file: ignored",
                );
                continue;
            }
            let independent: Vec<&str> = c
                .child_text("independent_coordinate_names")
                .unwrap_or("")
                .split_whitespace()
                .collect();
            if independent.len() != 1 {
                return Err(self.invalid(
                    c,
                    format!(
                        "{} independent coordinates: exactly one is supported",
                        independent.len()
                    ),
                ));
            }
            let dependent_name = c
                .child_text("dependent_coordinate_name")
                .ok_or_else(|| self.invalid(c, "missing <dependent_coordinate_name>"))?;
            let dependent = coordinate_by_path(&self, c, dependent_name)?;
            let independent = coordinate_by_path(&self, c, independent[0])?;
            let function = self.function_in(
                c.child("coupled_coordinates_function")
                    .ok_or_else(|| self.invalid(c, "missing <coupled_coordinates_function>"))?,
            )?;
            if coordinates[dependent].coupler.is_some() {
                return Err(self.invalid(
                    c,
                    format!("coordinate {dependent_name} is already dependent"),
                ));
            }
            coordinates[dependent].coupler = Some(c.name.clone());
            couplers.push(Coupler {
                dependent,
                independent,
                function,
                scale: self.number_or(c, "scale_factor", 1.0)?,
            });
        }
        // Order couplers so a coupler's independent coordinate is final before it is used.
        let mut ordered = Vec::new();
        let mut done: Vec<bool> = coordinates.iter().map(|c| c.coupler.is_none()).collect();
        while !couplers.is_empty() {
            let before = couplers.len();
            let (ready, rest): (Vec<Coupler>, Vec<Coupler>) =
                couplers.into_iter().partition(|c| done[c.independent]);
            for c in ready {
                done[c.dependent] = true;
                ordered.push(c);
            }
            couplers = rest;
            if couplers.len() == before {
                return Err(self.invalid(model, "coordinate couplers form a cycle"));
            }
        }
        let independent: Vec<usize> = (0..coordinates.len())
            .filter(|&i| coordinates[i].coupler.is_none())
            .collect();

        // Wrap objects (on bodies and ground).
        let mut wrap_objects = Vec::new();
        let mut wrap_index: HashMap<String, usize> = HashMap::new();
        let mut wrap_names = Vec::new();
        let mut wrap_holders: Vec<(usize, &Element)> = body_elements
            .iter()
            .filter(|b| b.tag == "Body")
            .map(|b| (body_index[&b.name], *b))
            .collect();
        if let Some(g) = model.child("Ground") {
            wrap_holders.push((0, g));
        }
        for (body, holder) in wrap_holders {
            for w in holder.set_objects("WrapObjectSet") {
                let shape = match w.tag.as_str() {
                    "WrapCylinder" => Shape::Cylinder {
                        radius: self.number(w, "radius")?,
                        length: self.number(w, "length")?,
                    },
                    "WrapEllipsoid" => Shape::Ellipsoid {
                        dimensions: self.vec3(w, "dimensions")?,
                    },
                    "WrapSphere" => Shape::Sphere {
                        radius: self.number(w, "radius")?,
                    },
                    "WrapTorus" => Shape::Torus {
                        inner_radius: self.number(w, "inner_radius")?,
                        outer_radius: self.number(w, "outer_radius")?,
                    },
                    _ => {
                        self.report(
                            w,
                            format!("/bodyset/{}/{}", bodies[body].name, w.name),
                            "wrap object type not supported: paths over it are not wrapped",
                        );
                        continue;
                    }
                };
                let quadrant = match w.child_text("quadrant").unwrap_or("all") {
                    "all" | "ALL" | "All" | "Unassigned" | "" => None,
                    q => {
                        let (sign, axis) = match q.strip_prefix('-') {
                            Some(a) => (-1.0, a),
                            None => (1.0, q.trim_start_matches('+')),
                        };
                        let axis = match axis {
                            "x" | "X" => 0,
                            "y" | "Y" => 1,
                            "z" | "Z" => 2,
                            _ => {
                                return Err(self.invalid(w, format!("quadrant {q:?} is not valid")))
                            }
                        };
                        Some(Quadrant { axis, sign })
                    }
                };
                let pose = Transform::from_xyz_body_fixed(
                    &self.vec3_or(w, "xyz_body_rotation", Vector3::zeros())?,
                    self.vec3_or(w, "translation", Vector3::zeros())?,
                );
                let active = w.child_text("active") != Some("false");
                wrap_index.insert(w.name.clone(), wrap_objects.len());
                wrap_names.push(w.name.clone());
                wrap_objects.push(WrapObject {
                    body,
                    pose,
                    active,
                    quadrant,
                    shape,
                });
            }
        }

        // Forces.
        let mut muscles = Vec::new();
        let mut paths = Vec::new();
        for f in model.set_objects("ForceSet") {
            let Some(kind) = MuscleModel::from_tag(&f.tag) else {
                self.report(
                    f,
                    format!("/forceset/{}", f.name),
                    "force type not imported (only muscles are)",
                );
                continue;
            };
            let gp = f
                .child("GeometryPath")
                .ok_or_else(|| self.invalid(f, "muscle without a GeometryPath"))?;
            let mut points = Vec::new();
            for p in gp.set_objects("PathPointSet") {
                let frame_path = p
                    .child_text("socket_parent_frame")
                    .ok_or_else(|| self.invalid(p, "missing <socket_parent_frame>"))?;
                let frame = resolve(&self, p, frame_path, None)?;
                let kind = match p.tag.as_str() {
                    "PathPoint" => PointKind::Fixed,
                    "ConditionalPathPoint" => {
                        let c = p
                            .child_text("socket_coordinate")
                            .ok_or_else(|| self.invalid(p, "missing <socket_coordinate>"))?;
                        let range = self.numbers(p, "range")?;
                        if range.len() != 2 {
                            return Err(self.invalid(p, "<range> should hold 2 numbers"));
                        }
                        PointKind::Conditional {
                            coordinate: coordinate_by_path(&self, p, c)?,
                            range: (range[0], range[1]),
                        }
                    }
                    "MovingPathPoint" => {
                        let mut location = Vec::new();
                        for axis in ["x", "y", "z"] {
                            let function = match p.child(&format!("{axis}_location")) {
                                Some(e) => self.function_in(e)?,
                                None => Function::Constant(0.0),
                            };
                            let coordinate = match p
                                .child_text(&format!("socket_{axis}_coordinate"))
                            {
                                Some(c) if !c.is_empty() => Some(coordinate_by_path(&self, p, c)?),
                                _ => None,
                            };
                            if coordinate.is_none() && !function.is_constant() {
                                return Err(self.invalid(
                                    p,
                                    format!("{axis}_location varies but names no coordinate"),
                                ));
                            }
                            location.push((function, coordinate));
                        }
                        let location: Box<[(Function, Option<usize>); 3]> =
                            Box::new(location.try_into().expect("three axes"));
                        PointKind::Moving { location }
                    }
                    other => {
                        return Err(
                            self.invalid(p, format!("path point type {other} is not supported"))
                        );
                    }
                };
                let location = match kind {
                    PointKind::Moving { .. } => Vector3::zeros(),
                    _ => self.vec3(p, "location")?,
                };
                points.push(PathPoint {
                    name: p.name.clone(),
                    frame,
                    location,
                    kind,
                });
            }
            if points.len() < 2 {
                return Err(self.invalid(f, "a muscle path needs at least 2 points"));
            }
            let mut wraps = Vec::new();
            for w in gp.set_objects("PathWrapSet") {
                let object_name = w
                    .child_text("wrap_object")
                    .ok_or_else(|| self.invalid(w, "missing <wrap_object>"))?;
                let Some(&wrap_object) = wrap_index.get(object_name) else {
                    if self
                        .unsupported
                        .elements
                        .iter()
                        .any(|u| u.name == object_name)
                    {
                        self.report(
                            w,
                            format!("/forceset/{}/path/{}", f.name, w.name),
                            format!("wraps over unsupported {object_name}: ignored"),
                        );
                        continue;
                    }
                    return Err(self.invalid(w, format!("wrap object {object_name:?} not found")));
                };
                let method = match w.child_text("method").unwrap_or("hybrid") {
                    "hybrid" | "Hybrid" => EllipsoidMethod::Hybrid,
                    "midpoint" | "Midpoint" => EllipsoidMethod::Midpoint,
                    "axial" | "Axial" => EllipsoidMethod::Axial,
                    other => {
                        return Err(self.invalid(w, format!("wrap method {other:?} is not valid")))
                    }
                };
                let range = if w.child("range").is_some() {
                    let r = self.numbers(w, "range")?;
                    if r.len() != 2 {
                        return Err(self.invalid(w, "<range> should hold 2 numbers"));
                    }
                    (r[0] as i64, r[1] as i64)
                } else {
                    (-1, -1)
                };
                wraps.push(PathWrap {
                    wrap_object,
                    method,
                    range,
                });
            }
            muscles.push(Muscle {
                name: f.name.clone(),
                model: kind,
                max_isometric_force: self.number(f, "max_isometric_force")?,
                optimal_fiber_length: self.number(f, "optimal_fiber_length")?,
                tendon_slack_length: self.number(f, "tendon_slack_length")?,
                pennation_angle_at_optimal: self.number_or(f, "pennation_angle_at_optimal", 0.0)?,
            });
            paths.push(GeometryPath { points, wraps });
        }
        // Model-level content that is neither imported nor presentation.
        for child in &model.children {
            let known = ["Ground", "BodySet", "JointSet", "ConstraintSet", "ForceSet"];
            if known.contains(&child.tag.as_str()) || PRESENTATION.contains(&child.tag.as_str()) {
                continue;
            }
            let has_objects = child
                .child("objects")
                .is_some_and(|o| !o.children.is_empty());
            if has_objects {
                for o in child
                    .child("objects")
                    .map(|o| o.children.as_slice())
                    .unwrap_or(&[])
                {
                    self.report(
                        o,
                        format!("/{}/{}", child.tag.to_lowercase(), o.name),
                        "not imported",
                    );
                }
            }
        }
        Ok(OsimModel {
            name: model.name.clone(),
            bodies,
            coordinates,
            independent,
            joints,
            couplers: ordered,
            wrap_objects,
            wrap_names,
            muscles,
            paths,
            unsupported: self.unsupported,
        })
    }
}

//! The model an OpenSim file describes, as this crate builds it: bodies, coordinates (with the
//! couplers that make some of them dependent), joints ordered from ground out, muscles with
//! their geometry paths, and wrap objects; with what the reader did not import.

use std::fmt;
use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Vector3};

use super::function::Function;
use super::reader;
use super::wrap::{EllipsoidMethod, Quadrant};
use super::OsimError;
use crate::muscle::millard::MillardParameters;
use crate::muscle::thelen::ThelenParameters;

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
    pub(super) fn from_tag(tag: &str) -> Option<Self> {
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
    /// For a `Thelen2003Muscle`, all its properties: the file's values where it gives them,
    /// OpenSim 4.6's defaults otherwise (`ThelenParameters::with_defaults`); `None` for the
    /// other muscle models.
    pub thelen: Option<ThelenParameters>,
    /// For a `Millard2012EquilibriumMuscle`, all its properties (with the curves' sub-objects):
    /// the file's values where it gives them, OpenSim 4.6's defaults otherwise
    /// (`MillardParameters::with_defaults`); `None` for the other muscle models (including
    /// `Millard2012AccelerationMuscle`).
    pub millard: Option<MillardParameters>,
}

/// An imported OpenSim model.
#[derive(Debug, Clone)]
pub struct OsimModel {
    pub(super) name: String,
    /// The gravitational acceleration in ground (m/s²): `<gravity>`, OpenSim's default without.
    pub(super) gravity: Vector3<f64>,
    pub(super) bodies: Vec<Body>,
    pub(super) coordinates: Vec<Coordinate>,
    pub(super) independent: Vec<usize>,
    pub(super) joints: Vec<Joint>,
    pub(super) couplers: Vec<Coupler>,
    pub(super) wrap_objects: Vec<WrapObject>,
    pub(super) wrap_names: Vec<String>,
    pub(super) muscles: Vec<Muscle>,
    pub(super) paths: Vec<GeometryPath>,
    pub(super) unsupported: UnsupportedReport,
}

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
        reader::read(text, file)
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

    /// [`OsimModel::all_coordinates`] of the posture whose independent coordinate `j` is
    /// `value` and whose others are those `all` (all coordinate values) was found from: only
    /// the couplers that read a changed coordinate are evaluated again, in their order. The
    /// reader gives each dependent coordinate one coupler and orders the couplers so that each
    /// reads coordinates final before it, so this is `all_coordinates` to the bit.
    pub(super) fn all_coordinates_shifted(&self, all: &[f64], j: usize, value: f64) -> Vec<f64> {
        let mut q = all.to_vec();
        let mut changed = vec![false; q.len()];
        q[self.independent[j]] = value;
        changed[self.independent[j]] = true;
        for c in &self.couplers {
            if changed[c.independent] {
                q[c.dependent] = c.scale * c.function.value(q[c.independent]);
                changed[c.dependent] = true;
            }
        }
        q
    }
}

/// The model's mechanism for the multibody dynamics (`crate::models::multibody`), in terms that
/// do not need this module's types named: gravity, the couplers, and each joint as its frames and
/// its motion's axes in the order they apply.
impl OsimModel {
    /// The gravitational acceleration in ground (m/s²).
    pub(crate) fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }

    /// The indices into [`OsimModel::coordinates`] of the independent coordinates, in posture
    /// order.
    pub(crate) fn independent_indices(&self) -> &[usize] {
        &self.independent
    }

    /// The couplers in an order in which each one's independent coordinate is final before it is
    /// used: `q[dependent] = scale * function(q[independent])`.
    pub(crate) fn coupler_relations(&self) -> impl Iterator<Item = CouplerRelation<'_>> {
        self.couplers.iter().map(|c| CouplerRelation {
            dependent: c.dependent,
            independent: c.independent,
            scale: c.scale,
            function: &c.function,
        })
    }

    /// The joints from ground out, each as its frames and its motion's axes (see
    /// [`JointMechanism`]), moving its child exactly as [`OsimModel::muscle_lengths`]' pose does.
    pub(crate) fn joint_mechanisms(&self) -> impl Iterator<Item = JointMechanism<'_>> {
        self.joints.iter().map(|joint| {
            let axes = match &joint.motion {
                JointMotion::Weld => Vec::new(),
                JointMotion::Pin(c) => vec![JointAxis {
                    rotation: true,
                    axis: Vector3::z(),
                    coordinate: Some(*c),
                    function: &IDENTITY,
                }],
                JointMotion::Custom(axes) => {
                    fn axis(a: &TransformAxis, rotation: bool) -> JointAxis<'_> {
                        JointAxis {
                            rotation,
                            axis: a.axis,
                            coordinate: a.coordinate,
                            function: &a.function,
                        }
                    }
                    // The translations (along their axes in the joint's parent frame), then the
                    // rotations, each about its axis in the frame the previous ones give.
                    let translations = axes[3..].iter().map(|a| axis(a, false));
                    let rotations = axes[..3].iter().map(|a| axis(a, true));
                    translations.chain(rotations).collect()
                }
            };
            JointMechanism {
                parent_body: joint.parent.body,
                parent_frame: (
                    joint.parent.offset.rotation,
                    joint.parent.offset.translation,
                ),
                child_body: joint.child.body,
                child_frame: (joint.child.offset.rotation, joint.child.offset.translation),
                axes,
            }
        })
    }
}

/// `q`, the function of a Pin joint's rotation.
static IDENTITY: Function = Function::Linear {
    slope: 1.0,
    intercept: 0.0,
};

/// A coupler as [`OsimModel::coupler_relations`] gives it.
pub(crate) struct CouplerRelation<'a> {
    pub(crate) dependent: usize,
    pub(crate) independent: usize,
    pub(crate) scale: f64,
    pub(crate) function: &'a Function,
}

/// A joint as [`OsimModel::joint_mechanisms`] gives it. A frame is `(R, t)`, a point `p` in it
/// being `R p + t` in its body's frame. The child's joint frame is the parent's joint frame
/// moved by the axes in order.
pub(crate) struct JointMechanism<'a> {
    pub(crate) parent_body: usize,
    pub(crate) parent_frame: (Matrix3<f64>, Vector3<f64>),
    pub(crate) child_body: usize,
    pub(crate) child_frame: (Matrix3<f64>, Vector3<f64>),
    pub(crate) axes: Vec<JointAxis<'a>>,
}

/// One motion of a joint: a rotation about (the normalized) `axis` by, or a translation along
/// (the unnormalized) `axis` times, `function` of `coordinate` (of 0 without one), `axis` in the
/// frame the previous axes of the joint give.
pub(crate) struct JointAxis<'a> {
    pub(crate) rotation: bool,
    pub(crate) axis: Vector3<f64>,
    pub(crate) coordinate: Option<usize>,
    pub(crate) function: &'a Function,
}

/// A rigid transform: p -> rotation p + translation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Transform {
    pub(super) rotation: Matrix3<f64>,
    pub(super) translation: Vector3<f64>,
}

impl Transform {
    pub(super) fn identity() -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }
    pub(super) fn from_xyz_body_fixed(angles: &Vector3<f64>, translation: Vector3<f64>) -> Self {
        let rotation = Rotation3::from_axis_angle(&Vector3::x_axis(), angles.x)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), angles.y)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), angles.z);
        Self {
            rotation: *rotation.matrix(),
            translation,
        }
    }
    pub(super) fn compose(&self, other: &Transform) -> Transform {
        Transform {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }
    pub(super) fn inverse(&self) -> Transform {
        let rt = self.rotation.transpose();
        Transform {
            rotation: rt,
            translation: -(rt * self.translation),
        }
    }
    pub(super) fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }
    pub(super) fn apply_inverse(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.transpose() * (p - self.translation)
    }
}

/// A frame fixed on a body (0 = ground).
#[derive(Debug, Clone, Copy)]
pub(super) struct FrameOnBody {
    pub(super) body: usize,
    pub(super) offset: Transform,
}

/// One axis of a CustomJoint's SpatialTransform: a rotation about, or a translation along,
/// `axis` by `function` of `coordinate` (of 0 when there is none).
#[derive(Debug, Clone)]
pub(super) struct TransformAxis {
    pub(super) axis: Vector3<f64>,
    pub(super) coordinate: Option<usize>,
    pub(super) function: Function,
}

/// How a joint moves its child frame in its parent frame.
#[derive(Debug, Clone)]
pub(super) enum JointMotion {
    /// Not at all.
    Weld,
    /// About z by the coordinate with this index.
    Pin(usize),
    /// Three rotations, each about its axis in the frame the previous ones give, then three
    /// translations along their axes in the parent frame.
    Custom(Vec<TransformAxis>),
}

/// A joint between a frame on its parent body and a frame on its child body.
#[derive(Debug, Clone)]
pub(super) struct Joint {
    pub(super) parent: FrameOnBody,
    pub(super) child: FrameOnBody,
    pub(super) motion: JointMotion,
}

/// A CoordinateCouplerConstraint: `q[dependent] = scale * function(q[independent])`.
#[derive(Debug, Clone)]
pub(super) struct Coupler {
    pub(super) dependent: usize,
    pub(super) independent: usize,
    pub(super) function: Function,
    pub(super) scale: f64,
}

/// How a path point sits on its frame.
#[derive(Debug, Clone)]
pub(super) enum PointKind {
    /// At its location.
    Fixed,
    /// At its location, and part of the path only while `coordinate` is within `range`.
    Conditional {
        coordinate: usize,
        range: (f64, f64),
    },
    /// At x, y and z each a function of a coordinate.
    Moving { location: MovingLocation },
}

/// A MovingPathPoint's x, y and z: each a function of the coordinate it names, if any.
pub(super) type MovingLocation = Box<[(Function, Option<usize>); 3]>;

/// A point of a muscle's geometry path, in its frame.
#[derive(Debug, Clone)]
pub(super) struct PathPoint {
    pub(super) name: String,
    pub(super) frame: FrameOnBody,
    pub(super) location: Vector3<f64>,
    pub(super) kind: PointKind,
}

/// A wrap object's surface, in its own frame (centred on its origin).
#[derive(Debug, Clone)]
pub(super) enum Shape {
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

/// A wrap object on a body (0 = ground).
#[derive(Debug, Clone)]
pub(super) struct WrapObject {
    pub(super) body: usize,
    /// Wrap frame in the body frame (offset frame included).
    pub(super) pose: Transform,
    pub(super) active: bool,
    pub(super) quadrant: Option<Quadrant>,
    pub(super) shape: Shape,
}

/// A muscle path's use of a wrap object (index into the model's wrap objects).
#[derive(Debug, Clone)]
pub(super) struct PathWrap {
    pub(super) wrap_object: usize,
    pub(super) method: EllipsoidMethod,
    /// 1-based path point indices; < 1 means the first (last) point.
    pub(super) range: (i64, i64),
}

/// A muscle's path: its points in order and the wrap objects it may wrap over, in order.
#[derive(Debug, Clone)]
pub(super) struct GeometryPath {
    pub(super) points: Vec<PathPoint>,
    pub(super) wraps: Vec<PathWrap>,
}

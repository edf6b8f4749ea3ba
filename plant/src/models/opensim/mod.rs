//! The part of the OpenSim 4 model format (`.osim`) that limb models use, with OpenSim's path
//! geometry: muscle lengths and moment arms at a posture. `reader` turns a file into the
//! model (`model`: bodies, coordinates, joints, couplers, muscles, paths, wrap objects);
//! `kinematics` poses it, finds each muscle's path over its wrap objects ([`wrap`]) and gives
//! lengths and moment arms as OpenSim computes them.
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
mod error;
pub mod function;
mod kinematics;
mod model;
mod reader;

pub use error::OsimError;
pub use kinematics::wrap;
pub use model::{
    Body, Coordinate, Muscle, MuscleModel, OsimModel, UnsupportedElement, UnsupportedReport,
};

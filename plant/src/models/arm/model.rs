//! The model file: segments, revolute joints, muscles and actuators as wires, read from TOML.
//!
//! A model is a tree of rigid segments. The first segment is the ground (the humerus in the
//! forearm model: the shoulder is locked) and has no joint; every other segment names its
//! `parent`, which must come earlier in the file, and hangs on one revolute joint with one
//! generalized coordinate. Coordinates are numbered in the order of the segments, so the
//! coordinate vector `q` has one entry per non-ground segment.
//!
//! Every point (joint origin, centre of mass, wire point) is given in its segment's frame, in
//! metres. A segment frame's origin is its joint origin and, at `q = 0`, all frames are parallel
//! to the ground frame. Units: kg, m, kg m², N, Pa, rad.
//!
//! Muscles and actuators are massless wires (Ueda et al., section II): an ordered list of points,
//! origin, via points, insertion, each fixed in a segment. There is no wrapping: the path is the
//! polyline through the points, so a via point stands for the bone or retinaculum the real
//! muscle slides over.

use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};

/// Why a model file was refused: names the file (when read from one), the element and field.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmModelError {
    /// The file the model came from, if any.
    pub file: Option<String>,
    /// What is wrong, naming the element (`muscle BIClong`, `segment radius`) and field.
    pub message: String,
}

impl fmt::Display for ArmModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.file {
            Some(file) => write!(f, "{file}: {}", self.message),
            None => write!(f, "{}", self.message),
        }
    }
}

impl std::error::Error for ArmModelError {}

fn invalid(message: String) -> ArmModelError {
    ArmModelError {
        file: None,
        message,
    }
}

/// A revolute joint: the segment turns about `axis` through `origin` by its coordinate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RevoluteJoint {
    /// Name of the generalized coordinate, e.g. `elbow_flexion`.
    pub coordinate: String,
    /// Joint origin in the parent's frame [m]; also the origin of this segment's frame.
    pub origin: [f64; 3],
    /// Rotation axis in the parent's frame (normalized on load); positive `q` turns the
    /// segment counter-clockwise about it (right-hand rule).
    pub axis: [f64; 3],
    /// Admissible range [min, max] of the coordinate [rad].
    pub range: [f64; 2],
}

/// A rigid segment with its inertia and the joint that connects it to its parent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    pub name: String,
    /// Parent segment; absent only for the ground (the first segment).
    #[serde(default)]
    pub parent: Option<String>,
    /// Mass [kg].
    #[serde(default)]
    pub mass: f64,
    /// Centre of mass in the segment frame [m].
    #[serde(default)]
    pub center_of_mass: [f64; 3],
    /// Inertia about the centre of mass in the segment frame [kg m²]:
    /// `[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`.
    #[serde(default)]
    pub inertia: [f64; 6],
    /// The joint to the parent; absent only for the ground.
    #[serde(default)]
    pub joint: Option<RevoluteJoint>,
    /// Where the values come from.
    #[serde(default)]
    pub source: String,
}

/// One point of a wire path, fixed in a segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathPoint {
    pub segment: String,
    /// Position in the segment frame [m].
    pub position: [f64; 3],
}

/// A muscle as a massless wire with the architecture the allocator needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Muscle {
    /// Short name as in the literature (e.g. `BIClong`, `ECRL`).
    pub name: String,
    /// Full anatomical name.
    #[serde(default)]
    pub description: String,
    /// PCSA_j [m²]: physiological cross-sectional area, eq. (2) of Ueda et al.
    pub pcsa: f64,
    /// Optimal fibre length [m], where published.
    #[serde(default)]
    pub optimal_fiber_length: Option<f64>,
    /// Tendon slack length [m], where published.
    #[serde(default)]
    pub tendon_slack_length: Option<f64>,
    /// Origin, via points and insertion, proximal to distal.
    pub path: Vec<PathPoint>,
    /// Source of each value (`pcsa`, `geometry`, ...).
    #[serde(default)]
    pub source: std::collections::BTreeMap<String, String>,
}

/// A pneumatic actuator of the exoskeleton as a massless wire between its attachments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Actuator {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// C_j [m²]: cross-sectional area of the actuator, eq. (2) of Ueda et al.
    pub cross_section_area: f64,
    /// p_jmax [N]: largest driving force, Step 2 of Ueda et al.
    pub max_force: f64,
    /// Largest gauge pressure [Pa].
    pub max_pressure: f64,
    /// L0 [m]: rest length of the McKibben actuator (zero contraction), see [`crate::models::pneumatic`].
    pub rest_length: f64,
    /// Contraction at which the actuator pulls `max_force` at `max_pressure`; fixes the braid
    /// angle through [`crate::models::pneumatic::McKibben::from_rated_force`].
    pub rated_contraction: f64,
    /// Attachment points (and any guide on a cuff), proximal to distal.
    pub path: Vec<PathPoint>,
    #[serde(default)]
    pub source: std::collections::BTreeMap<String, String>,
}

/// A musculoskeletal-exoskeletal model (Ueda et al., section II): segments, joints, muscles and
/// the exoskeleton's actuators. Read it with [`ArmModel::from_toml_str`] or
/// [`ArmModel::from_file`]; both validate it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmModel {
    pub name: String,
    /// Gravitational acceleration in the ground frame [m/s²].
    pub gravity: [f64; 3],
    /// ε [N/m²]: maximal muscle stress, f_jmax = ε PCSA_j (Step 1 of Ueda et al.).
    pub max_muscle_stress: f64,
    pub segments: Vec<Segment>,
    #[serde(default)]
    pub muscles: Vec<Muscle>,
    #[serde(default)]
    pub actuators: Vec<Actuator>,
    /// Sources of the model-level values.
    #[serde(default)]
    pub source: std::collections::BTreeMap<String, String>,
    #[serde(skip)]
    pub(crate) resolved: Resolved,
}

/// Indices resolved from names on load.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Resolved {
    /// Parent segment index (None for the ground).
    pub parent: Vec<Option<usize>>,
    /// Coordinate of each segment's joint (None for the ground).
    pub coordinate_of_segment: Vec<Option<usize>>,
    /// Segment moved by each coordinate.
    pub segment_of_coordinate: Vec<usize>,
    /// For each segment, the coordinates on its path to the ground.
    pub ancestors: Vec<Vec<usize>>,
    /// Muscle and actuator paths as (segment index, position).
    pub muscle_paths: Vec<Vec<(usize, [f64; 3])>>,
    pub actuator_paths: Vec<Vec<(usize, [f64; 3])>>,
}

/// The default right-forearm model shipped in `plant/models/forearm.toml`.
pub const FOREARM_TOML: &str = include_str!("../../../models/forearm.toml");

impl ArmModel {
    /// Parses and validates a model from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, ArmModelError> {
        let mut model: ArmModel =
            toml::from_str(text).map_err(|e| invalid(format!("cannot parse model: {e}")))?;
        model.validate()?;
        Ok(model)
    }

    /// Reads, parses and validates a model file; errors name the file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, ArmModelError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ArmModelError {
            file: Some(name.clone()),
            message: format!("cannot read: {e}"),
        })?;
        Self::from_toml_str(&text).map_err(|mut e| {
            e.file = Some(name);
            e
        })
    }

    /// The shipped right-forearm model (elbow flexion, pronation, wrist flexion and deviation;
    /// 18 muscles; 8 exoskeleton actuators).
    pub fn default_forearm() -> Self {
        Self::from_toml_str(FOREARM_TOML)
            .unwrap_or_else(|e| panic!("plant/models/forearm.toml is invalid: {e}"))
    }

    /// Number of generalized coordinates `l` (joints of eq. (1)).
    pub fn n_coordinates(&self) -> usize {
        self.resolved.segment_of_coordinate.len()
    }
    /// Number of muscles `m`.
    pub fn n_muscles(&self) -> usize {
        self.muscles.len()
    }
    /// Number of actuators `n`.
    pub fn n_actuators(&self) -> usize {
        self.actuators.len()
    }
    /// Coordinate names, in the order of `q`.
    pub fn coordinate_names(&self) -> Vec<&str> {
        self.joints().map(|j| j.coordinate.as_str()).collect()
    }
    /// Coordinate ranges [min, max] [rad], in the order of `q`.
    pub fn coordinate_ranges(&self) -> Vec<[f64; 2]> {
        self.joints().map(|j| j.range).collect()
    }
    /// Index of a coordinate by name.
    pub fn coordinate_index(&self, name: &str) -> Option<usize> {
        self.joints().position(|j| j.coordinate == name)
    }
    /// Muscle names, in the order of the columns of A.
    pub fn muscle_names(&self) -> Vec<&str> {
        self.muscles.iter().map(|m| m.name.as_str()).collect()
    }
    /// Index of a muscle by name.
    pub fn muscle_index(&self, name: &str) -> Option<usize> {
        self.muscles.iter().position(|m| m.name == name)
    }
    /// Actuator names, in the order of the columns of E.
    pub fn actuator_names(&self) -> Vec<&str> {
        self.actuators.iter().map(|a| a.name.as_str()).collect()
    }
    /// PCSA_j [m²] of every muscle.
    pub fn pcsa(&self) -> nalgebra::DVector<f64> {
        nalgebra::DVector::from_iterator(self.muscles.len(), self.muscles.iter().map(|m| m.pcsa))
    }
    /// f_jmax = ε PCSA_j [N] of every muscle (Step 1 of Ueda et al.).
    pub fn max_muscle_forces(&self) -> nalgebra::DVector<f64> {
        self.pcsa() * self.max_muscle_stress
    }
    /// C_j [m²] of every actuator.
    pub fn actuator_cross_sections(&self) -> nalgebra::DVector<f64> {
        nalgebra::DVector::from_iterator(
            self.actuators.len(),
            self.actuators.iter().map(|a| a.cross_section_area),
        )
    }
    /// p_jmax [N] of every actuator.
    pub fn max_actuator_forces(&self) -> nalgebra::DVector<f64> {
        nalgebra::DVector::from_iterator(
            self.actuators.len(),
            self.actuators.iter().map(|a| a.max_force),
        )
    }

    /// The McKibben model of actuator `j` (its C, p_max, P_max, L0 and rated contraction).
    pub fn mckibben(&self, actuator: usize) -> crate::models::pneumatic::McKibben {
        let a = &self.actuators[actuator];
        crate::models::pneumatic::McKibben::from_rated_force(
            a.cross_section_area,
            a.max_pressure,
            a.max_force,
            a.rated_contraction,
            a.rest_length,
        )
    }

    fn joints(&self) -> impl Iterator<Item = &RevoluteJoint> {
        self.segments.iter().filter_map(|s| s.joint.as_ref())
    }

    /// Checks names, references, finiteness and signs, normalizes the joint axes and resolves
    /// the names to indices.
    pub fn validate(&mut self) -> Result<(), ArmModelError> {
        check_finite("gravity", &self.gravity)?;
        if !(self.max_muscle_stress > 0.0 && self.max_muscle_stress.is_finite()) {
            return Err(invalid(format!(
                "max_muscle_stress = {}: expected > 0 N/m²",
                self.max_muscle_stress
            )));
        }
        if self.segments.is_empty() {
            return Err(invalid("the model has no segments".into()));
        }
        let mut r = resolve_segments(&mut self.segments)?;
        let names: Vec<&str> = self.segments.iter().map(|s| s.name.as_str()).collect();
        let mut seen: Vec<&str> = Vec::new();
        for m in &self.muscles {
            let what = format!("muscle {}", m.name);
            if seen.contains(&m.name.as_str()) {
                return Err(invalid(format!("{what}: duplicate muscle name")));
            }
            seen.push(&m.name);
            check_muscle(m, &what)?;
            r.muscle_paths.push(resolve_path(&names, &what, &m.path)?);
        }
        let mut seen: Vec<&str> = Vec::new();
        for a in &self.actuators {
            let what = format!("actuator {}", a.name);
            if seen.contains(&a.name.as_str()) {
                return Err(invalid(format!("{what}: duplicate actuator name")));
            }
            seen.push(&a.name);
            check_actuator(a, &what)?;
            r.actuator_paths.push(resolve_path(&names, &what, &a.path)?);
        }
        self.resolved = r;
        Ok(())
    }
}

/// Every value of `v` is finite, or the error naming `what`.
fn check_finite(what: &str, v: &[f64]) -> Result<(), ArmModelError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(invalid(format!("{what} has a non-finite value: {v:?}")))
    }
}

/// Checks the segments in file order (each parent before its children), normalizes their joint
/// axes and resolves parents, coordinates and ancestors; the wire paths are left empty.
fn resolve_segments(segments: &mut [Segment]) -> Result<Resolved, ArmModelError> {
    let mut r = Resolved::default();
    let mut names: Vec<&str> = Vec::new();
    let mut coordinates: Vec<String> = Vec::new();
    for (i, seg) in segments.iter_mut().enumerate() {
        let what = format!("segment {}", seg.name);
        if names.contains(&seg.name.as_str()) {
            return Err(invalid(format!("{what}: duplicate segment name")));
        }
        check_inertia(seg, &what)?;
        if i == 0 {
            if seg.parent.is_some() || seg.joint.is_some() {
                return Err(invalid(format!(
                    "{what}: the first segment is the ground and has no parent or joint"
                )));
            }
            r.parent.push(None);
            r.coordinate_of_segment.push(None);
            r.ancestors.push(Vec::new());
        } else {
            let parent_name = seg.parent.as_deref().ok_or_else(|| {
                invalid(format!(
                    "{what}: missing field parent (only the first segment is ground)"
                ))
            })?;
            let parent = names
                .iter()
                .position(|n| *n == parent_name)
                .ok_or_else(|| {
                    invalid(format!(
                        "{what}.parent = {parent_name}: no earlier segment has that name"
                    ))
                })?;
            let joint = seg
                .joint
                .as_mut()
                .ok_or_else(|| invalid(format!("{what}: missing table joint")))?;
            normalize_joint(joint, &what)?;
            if coordinates.contains(&joint.coordinate) {
                return Err(invalid(format!(
                    "{what}.joint.coordinate = {}: duplicate coordinate name",
                    joint.coordinate
                )));
            }
            let c = coordinates.len();
            coordinates.push(joint.coordinate.clone());
            r.parent.push(Some(parent));
            r.coordinate_of_segment.push(Some(c));
            r.segment_of_coordinate.push(i);
            let mut anc = r.ancestors[parent].clone();
            anc.push(c);
            r.ancestors.push(anc);
        }
        names.push(seg.name.as_str());
    }
    Ok(r)
}

/// A segment's centre of mass, mass and inertia: finite, mass and principal moments >= 0.
fn check_inertia(seg: &Segment, what: &str) -> Result<(), ArmModelError> {
    check_finite(&format!("{what}.center_of_mass"), &seg.center_of_mass)?;
    check_finite(&format!("{what}.inertia"), &seg.inertia)?;
    if seg.mass < 0.0 || !seg.mass.is_finite() {
        return Err(invalid(format!(
            "{what}.mass = {}: expected >= 0 kg",
            seg.mass
        )));
    }
    let [ixx, iyy, izz, ..] = seg.inertia;
    if ixx < 0.0 || iyy < 0.0 || izz < 0.0 {
        return Err(invalid(format!(
            "{what}.inertia {:?}: principal moments must be >= 0",
            seg.inertia
        )));
    }
    Ok(())
}

/// Checks a joint's origin, axis and range, and normalizes its axis.
fn normalize_joint(joint: &mut RevoluteJoint, what: &str) -> Result<(), ArmModelError> {
    check_finite(&format!("{what}.joint.origin"), &joint.origin)?;
    check_finite(&format!("{what}.joint.axis"), &joint.axis)?;
    let norm = joint.axis.iter().map(|a| a * a).sum::<f64>().sqrt();
    if norm < 1e-12 {
        return Err(invalid(format!("{what}.joint.axis is zero")));
    }
    joint.axis = joint.axis.map(|a| a / norm);
    let [lo, hi] = joint.range;
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(invalid(format!(
            "{what}.joint.range = {:?}: expected finite [min, max] with min < max",
            joint.range
        )));
    }
    Ok(())
}

/// A muscle's PCSA and, where given, its fibre and tendon slack lengths: finite and > 0.
fn check_muscle(m: &Muscle, what: &str) -> Result<(), ArmModelError> {
    if !(m.pcsa > 0.0 && m.pcsa.is_finite()) {
        return Err(invalid(format!(
            "{what}.pcsa = {}: expected > 0 m²",
            m.pcsa
        )));
    }
    for (field, v) in [
        ("optimal_fiber_length", m.optimal_fiber_length),
        ("tendon_slack_length", m.tendon_slack_length),
    ] {
        if let Some(v) = v {
            if !(v > 0.0 && v.is_finite()) {
                return Err(invalid(format!("{what}.{field} = {v}: expected > 0 m")));
            }
        }
    }
    Ok(())
}

/// An actuator's sizes, force and pressure (finite, > 0) and rated contraction (in [0, 0.5)).
fn check_actuator(a: &Actuator, what: &str) -> Result<(), ArmModelError> {
    for (field, v, unit) in [
        ("cross_section_area", a.cross_section_area, "m²"),
        ("max_force", a.max_force, "N"),
        ("max_pressure", a.max_pressure, "Pa"),
        ("rest_length", a.rest_length, "m"),
    ] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(invalid(format!(
                "{what}.{field} = {v}: expected > 0 {unit}"
            )));
        }
    }
    if !(0.0..0.5).contains(&a.rated_contraction) {
        return Err(invalid(format!(
            "{what}.rated_contraction = {}: expected in [0, 0.5)",
            a.rated_contraction
        )));
    }
    Ok(())
}

/// A wire path as (segment index, position), its segments named in `segments`.
fn resolve_path(
    segments: &[&str],
    what: &str,
    path: &[PathPoint],
) -> Result<Vec<(usize, [f64; 3])>, ArmModelError> {
    if path.len() < 2 {
        return Err(invalid(format!(
            "{what}.path has {} points: expected at least origin and insertion",
            path.len()
        )));
    }
    path.iter()
        .enumerate()
        .map(|(k, p)| {
            let s = segments
                .iter()
                .position(|n| *n == p.segment)
                .ok_or_else(|| {
                    invalid(format!(
                        "{what}.path[{k}].segment = {}: no such segment",
                        p.segment
                    ))
                })?;
            check_finite(&format!("{what}.path[{k}].position"), &p.position)?;
            Ok((s, p.position))
        })
        .collect()
}

//! The tree of primitives from the two model sources: the project's TOML models (one revolute
//! primitive per segment) and OpenSim models (each joint's axes as primitives, with couplers
//! folded into their drives and locked coordinates into fixed placements).

use nalgebra::Vector3;

use super::tree::{
    attach, rotation_about, without_massless_leaves, BodyInertia, Drive, MotionKind, Node,
    Placement, Primitive,
};
use super::{Multibody, MultibodyError};
use crate::models::arm::ArmModel;
use crate::models::opensim::OsimModel;

impl Multibody {
    /// The dynamics of a project model: every coordinate is free (the format has no locking).
    /// A segment's node is placed at its joint origin in its parent segment's frame (parallel to
    /// it) and turns about the joint axis by the coordinate; the ground segment's mass is not
    /// part of the dynamics. Default coordinates are 0 clamped into each range.
    pub fn from_arm(model: &ArmModel) -> Self {
        let mut nodes: Vec<Node> = Vec::new();
        // The node of each segment (None for the ground).
        let mut node_of_segment: Vec<Option<usize>> = vec![None; model.segments.len()];
        // Coordinates are numbered in the order of the segments (the ground has none).
        for (coordinate, (i, segment)) in model.segments.iter().enumerate().skip(1).enumerate() {
            let joint = segment
                .joint
                .as_ref()
                .expect("a validated model's segment has a joint");
            let parent = segment
                .parent
                .as_ref()
                .expect("a validated model's segment has a parent");
            let p = model
                .segments
                .iter()
                .position(|s| &s.name == parent)
                .expect("a validated model's parent exists");
            let body = BodyInertia::from_body(
                segment.mass,
                Vector3::from(segment.center_of_mass),
                segment.inertia,
                &Placement::identity(),
            );
            node_of_segment[i] = Some(nodes.len());
            nodes.push(Node::new(
                node_of_segment[p],
                Placement {
                    rotation: nalgebra::Matrix3::identity(),
                    translation: Vector3::from(joint.origin),
                },
                Primitive {
                    kind: MotionKind::Rotation,
                    axis: Vector3::from(joint.axis).normalize(),
                    drive: Drive::identity(coordinate),
                },
                (segment.mass > 0.0 || segment.inertia.iter().any(|&i| i != 0.0)).then_some(body),
            ));
        }
        let names: Vec<String> = model
            .coordinate_names()
            .iter()
            .map(|s| s.to_string())
            .collect();
        let ranges: Vec<(f64, f64)> = model
            .coordinate_ranges()
            .iter()
            .map(|r| (r[0], r[1]))
            .collect();
        let defaults: Vec<f64> = ranges.iter().map(|r| 0.0f64.clamp(r.0, r.1)).collect();
        Multibody {
            name: model.name.clone(),
            nodes: without_massless_leaves(nodes),
            gravity: Vector3::from(model.gravity),
            posture_index: (0..names.len()).collect(),
            default_posture: defaults.clone(),
            coordinate_names: names,
            coordinate_ranges: ranges,
            default_coordinates: defaults,
        }
    }

    /// The dynamics of an OpenSim model. Its free coordinates are the independent (not
    /// coupler-driven) coordinates locked neither in the file nor by `lock`, in model order;
    /// locked ones are held at their default values. A dependent coordinate follows its coupler
    /// (`q_dep = s g(q_indep)`, through chains of couplers), so its joint axes are driven by the
    /// free coordinate at the chain's root, or are fixed when that is locked. As in OpenSim, a
    /// body without mass has no inertia either.
    ///
    /// `lock`: names of extra coordinates to hold at their default values; an unknown or
    /// dependent name is an error, as is a joint's moving rotation about a zero axis.
    pub fn from_osim(model: &OsimModel, lock: &[String]) -> Result<Self, MultibodyError> {
        let name = model.name().to_string();
        let error = |message: String| MultibodyError {
            message: format!("{name}: {message}"),
        };
        let coordinates = model.coordinates();
        for l in lock {
            match coordinates.iter().find(|c| &c.name == l) {
                None => return Err(error(format!("cannot lock {l:?}: no such coordinate"))),
                Some(c) if c.is_dependent() => {
                    return Err(error(format!(
                        "cannot lock {l:?}: it is dependent (set by coupler {}); lock its \
                         independent coordinate instead",
                        c.coupler.as_deref().unwrap_or("?")
                    )))
                }
                Some(_) => {}
            }
        }
        let independent = model.independent_indices();
        let default_posture = model.default_posture();
        let mut sources: Vec<Source> = coordinates
            .iter()
            .map(|c| Source::Fixed(c.default_value))
            .collect();
        let (mut names, mut ranges, mut defaults, mut posture_index) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (k, &i) in independent.iter().enumerate() {
            let c = &coordinates[i];
            if !c.locked && !lock.contains(&c.name) {
                sources[i] = Source::Free(Drive::identity(names.len()));
                names.push(c.name.clone());
                ranges.push(c.range);
                defaults.push(c.default_value);
                posture_index.push(k);
            }
        }
        for coupler in model.coupler_relations() {
            sources[coupler.dependent] = match &sources[coupler.independent] {
                Source::Fixed(v) => Source::Fixed(coupler.scale * coupler.function.value(*v)),
                Source::Free(drive) => Source::Free(drive.then(coupler.scale, coupler.function)),
            };
        }

        let bodies = model.bodies();
        // Where each body is: the node it is fixed on (None: the ground) and its frame there.
        let mut places: Vec<Option<(Option<usize>, Placement)>> = vec![None; bodies.len()];
        places[0] = Some((None, Placement::identity()));
        let mut nodes: Vec<Node> = Vec::new();
        for joint in model.joint_mechanisms() {
            let (mut node, parent_body) =
                places[joint.parent_body].expect("OpenSim joints are ordered from ground out");
            let mut pending = parent_body.then(&frame(joint.parent_frame));
            for axis in &joint.axes {
                let kind = if axis.rotation {
                    MotionKind::Rotation
                } else {
                    MotionKind::Translation
                };
                let source = match axis.coordinate {
                    _ if axis.function.is_constant() => Source::Fixed(0.0),
                    None => Source::Fixed(0.0),
                    Some(c) => sources[c].clone(),
                };
                match source {
                    Source::Fixed(u) => {
                        let displacement = axis.function.value(u);
                        // As the pose: a rotation by exactly 0 is skipped.
                        if kind == MotionKind::Translation || displacement != 0.0 {
                            let axis = match kind {
                                MotionKind::Rotation => axis.axis.normalize(),
                                MotionKind::Translation => axis.axis,
                            };
                            pending = pending.then(&fixed_motion(kind, &axis, displacement));
                        }
                    }
                    Source::Free(drive) => {
                        let direction = match kind {
                            MotionKind::Rotation => {
                                let norm = axis.axis.norm();
                                if !(norm > 0.0 && norm.is_finite()) {
                                    return Err(error(format!(
                                        "the joint moving body {} has a rotation axis {:?} of \
                                         length {norm} driven by coordinate {}",
                                        bodies[joint.child_body].name,
                                        axis.axis.as_slice(),
                                        coordinates[axis.coordinate.unwrap_or_default()].name
                                    )));
                                }
                                axis.axis / norm
                            }
                            MotionKind::Translation => axis.axis,
                        };
                        nodes.push(Node::new(
                            node,
                            pending,
                            Primitive {
                                kind,
                                axis: direction,
                                drive: drive.then(1.0, axis.function),
                            },
                            None,
                        ));
                        node = Some(nodes.len() - 1);
                        pending = Placement::identity();
                    }
                }
            }
            places[joint.child_body] =
                Some((node, pending.then(&frame(joint.child_frame).inverse())));
        }
        for (b, body) in bodies.iter().enumerate().skip(1) {
            let Some((Some(node), placement)) = places[b] else {
                continue; // on the ground, or on no joint
            };
            if body.mass > 0.0 {
                let inertia =
                    BodyInertia::from_body(body.mass, body.mass_center, body.inertia, &placement);
                attach(&mut nodes[node].inertia, inertia);
            }
        }
        Ok(Multibody {
            name,
            nodes: without_massless_leaves(nodes),
            gravity: model.gravity(),
            coordinate_names: names,
            coordinate_ranges: ranges,
            default_coordinates: defaults,
            default_posture,
            posture_index,
        })
    }
}

/// What a coordinate's value is: fixed at a value, or driven by a free coordinate.
#[derive(Debug, Clone)]
enum Source {
    Fixed(f64),
    Free(Drive),
}

/// An OpenSim frame `(R, t)` as a placement.
fn frame((rotation, translation): (nalgebra::Matrix3<f64>, Vector3<f64>)) -> Placement {
    Placement {
        rotation,
        translation,
    }
}

/// The placement of a primitive of `kind` along or about `axis` fixed at `displacement`.
fn fixed_motion(kind: MotionKind, axis: &Vector3<f64>, displacement: f64) -> Placement {
    match kind {
        MotionKind::Rotation => Placement {
            rotation: rotation_about(axis, displacement),
            translation: Vector3::zeros(),
        },
        MotionKind::Translation => Placement {
            rotation: nalgebra::Matrix3::identity(),
            translation: axis * displacement,
        },
    }
}

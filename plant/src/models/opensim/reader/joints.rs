//! The JointSet: each joint's coordinates (ranges, locks, defaults), its motion (`WeldJoint`,
//! `PinJoint`, `SliderJoint`, `CustomJoint` with its SpatialTransform) and its parent and child frames; then
//! the joints ordered from ground out.

use nalgebra::Vector3;

use super::dom::Element;
use super::frames::Frames;
use super::{Index, OsimError, Reader};
use crate::models::opensim::function::Function;
use crate::models::opensim::model::{Body, Coordinate, Joint, JointMotion, TransformAxis};

/// The SpatialTransform's axes in the order they apply.
const TRANSFORM_AXES: [&str; 6] = [
    "rotation1",
    "rotation2",
    "rotation3",
    "translation1",
    "translation2",
    "translation3",
];

impl Reader<'_> {
    /// Every joint's coordinates, in joint order.
    pub(super) fn coordinates(
        &mut self,
        joint_elements: &[&Element],
    ) -> Result<Vec<Coordinate>, OsimError> {
        let mut coordinates: Vec<Coordinate> = Vec::new();
        for j in joint_elements {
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
        Ok(coordinates)
    }

    /// The coordinate a path (`/jointset/r_elbow/r_elbow_flex`, or just its name) names.
    pub(super) fn coordinate(
        &self,
        coordinates: &Index,
        e: &Element,
        path: &str,
    ) -> Result<usize, OsimError> {
        let name = path.rsplit('/').next().unwrap_or(path);
        coordinates
            .get(name)
            .copied()
            .ok_or_else(|| self.invalid(e, format!("coordinate {path:?} not found")))
    }

    /// The joints in file order.
    pub(super) fn joints(
        &self,
        joint_elements: &[&Element],
        frames: &Frames,
        coordinates: &Index,
    ) -> Result<Vec<Joint>, OsimError> {
        let mut joints = Vec::new();
        for j in joint_elements {
            let own: Vec<usize> = j
                .child("coordinates")
                .map(|l| {
                    l.children_tagged("Coordinate")
                        .map(|c| coordinates[&c.name])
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
                "CustomJoint" => JointMotion::Custom(self.spatial_transform(j, coordinates)?),
                "SliderJoint" => {
                    let c = *own
                        .first()
                        .ok_or_else(|| self.invalid(j, "SliderJoint without a coordinate"))?;
                    JointMotion::Custom(slider_axes(c))
                }
                other => {
                    return Err(self.invalid(j, format!("joint type {other} is not supported (WeldJoint, PinJoint, SliderJoint and CustomJoint are)")));
                }
            };
            let parent_path = j
                .child_text("socket_parent_frame")
                .ok_or_else(|| self.invalid(j, "missing <socket_parent_frame>"))?;
            let child_path = j
                .child_text("socket_child_frame")
                .ok_or_else(|| self.invalid(j, "missing <socket_child_frame>"))?;
            let parent = frames.resolve(self, j, parent_path, Some(&j.name))?;
            let child = frames.resolve(self, j, child_path, Some(&j.name))?;
            if child.body == 0 {
                return Err(self.invalid(j, "the child frame is ground"));
            }
            joints.push(Joint {
                parent,
                child,
                motion,
            });
        }
        Ok(joints)
    }

    /// A CustomJoint's six transform axes; an absent one does not move.
    ///
    /// (A `SliderJoint` is the CustomJoint whose one translation is along its frame's x axis by
    /// the coordinate: [`slider_axes`].)
    fn spatial_transform(
        &self,
        j: &Element,
        coordinates: &Index,
    ) -> Result<Vec<TransformAxis>, OsimError> {
        let st = j
            .child("SpatialTransform")
            .ok_or_else(|| self.invalid(j, "CustomJoint without a SpatialTransform"))?;
        let mut axes = Vec::new();
        for name in TRANSFORM_AXES {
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
                Some(n) => Some(self.coordinate(coordinates, axis, n)?),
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
        Ok(axes)
    }

    /// The joints ordered from ground out, so that a joint's parent body is placed before it;
    /// a body with two parent joints (a closed loop) or a joint off the tree is an error.
    pub(super) fn order_joints(
        &self,
        model: &Element,
        joints: Vec<Joint>,
        bodies: &[Body],
    ) -> Result<Vec<Joint>, OsimError> {
        let mut placed = vec![false; bodies.len()];
        placed[0] = true;
        let mut ordered = Vec::new();
        let mut remaining = joints;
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
                    ordered.push(joint);
                } else {
                    rest.push(joint);
                }
            }
            if rest.len() == before {
                return Err(self.invalid(model, "joints do not connect to ground"));
            }
            remaining = rest;
        }
        Ok(ordered)
    }
}

/// A SliderJoint as CustomJoint axes: no rotation, a translation along x by the coordinate
/// (OpenSim's `SliderJoint`: the child frame slides along the parent frame's x axis).
fn slider_axes(coordinate: usize) -> Vec<TransformAxis> {
    let still = || TransformAxis {
        axis: Vector3::x(),
        coordinate: None,
        function: Function::Constant(0.0),
    };
    let mut axes: Vec<TransformAxis> = (0..6).map(|_| still()).collect();
    axes[3] = TransformAxis {
        axis: Vector3::x(),
        coordinate: Some(coordinate),
        function: Function::Linear {
            slope: 1.0,
            intercept: 0.0,
        },
    };
    axes
}

//! Bodies and frames: the BodySet (ground first), the joints' `PhysicalOffsetFrame`s, and the
//! resolution of a frame path (`/bodyset/r_humerus`, `r_humerus_offset`, `../ground`) to a body
//! and the offset from its frame.

use std::collections::HashMap;

use nalgebra::Vector3;

use super::dom::Element;
use super::{Index, OsimError, Reader};
use crate::models::opensim::model::{Body, FrameOnBody, Transform};

/// An offset frame: its parent frame's path, its offset from that frame, and the joint that
/// owns it.
type OffsetFrame = (String, Transform, String);

/// What frame paths resolve against: the bodies by name and the joints' offset frames by
/// their full path (`/jointset/<joint>/<frame>`).
pub(super) struct Frames<'a> {
    pub(super) bodies: &'a Index,
    pub(super) offsets: HashMap<String, OffsetFrame>,
}

impl Frames<'_> {
    /// The body that frame `path` is fixed on, and the frame's offset from the body's frame;
    /// a relative path is looked up among the offset frames of `joint`, if given.
    pub(super) fn resolve(
        &self,
        reader: &Reader,
        e: &Element,
        path: &str,
        joint: Option<&str>,
    ) -> Result<FrameOnBody, OsimError> {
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
                if let Some(&i) = self.bodies.get(b) {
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
            if let Some((parent, o, j)) = self.offsets.get(&key) {
                offset = o.compose(&offset);
                current = parent.clone();
                owner = Some(j.clone());
                continue;
            }
            if let Some(&i) = self.bodies.get(name) {
                return Ok(FrameOnBody { body: i, offset });
            }
            return Err(reader.invalid(e, format!("frame {path:?} not found")));
        }
        Err(reader.invalid(e, format!("frame {path:?}: offset frames nest too deep")))
    }
}

impl Reader<'_> {
    /// The bodies of the BodySet, after the ground.
    pub(super) fn bodies(&mut self, body_elements: &[&Element]) -> Result<Vec<Body>, OsimError> {
        let mut bodies = vec![Body {
            name: "ground".into(),
            mass: 0.0,
            mass_center: Vector3::zeros(),
            inertia: [0.0; 6],
        }];
        for b in body_elements {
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
        Ok(bodies)
    }

    /// The joints' own offset frames, by their full path.
    pub(super) fn offset_frames(
        &mut self,
        joint_elements: &[&Element],
    ) -> Result<HashMap<String, OffsetFrame>, OsimError> {
        let mut frames = HashMap::new();
        for j in joint_elements {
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
        Ok(frames)
    }
}

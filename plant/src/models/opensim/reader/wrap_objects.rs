//! The wrap objects of the bodies' and the ground's WrapObjectSets (`WrapCylinder`,
//! `WrapEllipsoid`, `WrapSphere`, `WrapTorus`) with their frames, quadrants and activity.

use nalgebra::Vector3;

use super::dom::Element;
use super::{Index, OsimError, Reader};
use crate::models::opensim::model::{Body, Shape, Transform, WrapObject};
use crate::models::opensim::wrap::Quadrant;

/// The wrap objects read, with their names, in the same order, and their positions by name.
pub(super) struct WrapObjects {
    pub(super) objects: Vec<WrapObject>,
    pub(super) names: Vec<String>,
    pub(super) index: Index,
}

impl Reader<'_> {
    /// The supported wrap objects of every body, then of the ground; other types are reported.
    pub(super) fn wrap_objects(
        &mut self,
        model: &Element,
        body_elements: &[&Element],
        body_index: &Index,
        bodies: &[Body],
    ) -> Result<WrapObjects, OsimError> {
        let mut wraps = WrapObjects {
            objects: Vec::new(),
            names: Vec::new(),
            index: Index::new(),
        };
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
                let Some(shape) = self.shape(w)? else {
                    self.report(
                        w,
                        format!("/bodyset/{}/{}", bodies[body].name, w.name),
                        "wrap object type not supported: paths over it are not wrapped",
                    );
                    continue;
                };
                let quadrant = self.quadrant(w)?;
                let pose = Transform::from_xyz_body_fixed(
                    &self.vec3_or(w, "xyz_body_rotation", Vector3::zeros())?,
                    self.vec3_or(w, "translation", Vector3::zeros())?,
                );
                let active = w.child_text("active") != Some("false");
                wraps.index.insert(w.name.clone(), wraps.objects.len());
                wraps.names.push(w.name.clone());
                wraps.objects.push(WrapObject {
                    body,
                    pose,
                    active,
                    quadrant,
                    shape,
                });
            }
        }
        Ok(wraps)
    }

    /// The shape of wrap object `w`, `None` for a type this reader does not wrap over.
    fn shape(&self, w: &Element) -> Result<Option<Shape>, OsimError> {
        Ok(Some(match w.tag.as_str() {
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
            _ => return Ok(None),
        }))
    }

    /// The half of the object a wrap is restricted to (`+x`, `-y`, ...), `None` for all of it.
    fn quadrant(&self, w: &Element) -> Result<Option<Quadrant>, OsimError> {
        Ok(match w.child_text("quadrant").unwrap_or("all") {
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
                    _ => return Err(self.invalid(w, format!("quadrant {q:?} is not valid"))),
                };
                Some(Quadrant { axis, sign })
            }
        })
    }
}

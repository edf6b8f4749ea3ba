//! Reading a `.osim` file into an [`OsimModel`]: the XML as an element tree (`dom`), then the
//! model's parts in named steps, each in its own file: bodies and offset frames (`frames`),
//! coordinates and joints (`joints`), coordinate couplers (`couplers`), wrap objects
//! (`wrap_objects`), muscles with their geometry paths (`muscles`) and the functions they use
//! (`functions`). What the file holds that is not imported is reported by element, name and
//! path; a missing or malformed element that the model needs is an error naming the file, line
//! and element.
mod couplers;
mod dom;
mod frames;
mod functions;
mod joints;
mod muscles;
mod wrap_objects;

use std::collections::HashMap;

use nalgebra::Vector3;

use super::model::{OsimModel, UnsupportedElement, UnsupportedReport};
use super::OsimError;
use dom::Element;
use frames::Frames;

/// Reads the model in `text`, naming `file` in errors.
pub(super) fn read(text: &str, file: &str) -> Result<OsimModel, OsimError> {
    let root = dom::parse(text, file)?;
    Reader::new(file).read(&root)
}

/// The file being read and what of it is not imported so far.
struct Reader<'f> {
    file: &'f str,
    unsupported: UnsupportedReport,
}

/// Positions by name (of bodies, coordinates or wrap objects).
type Index = HashMap<String, usize>;

/// The position of each name in `names`.
fn index_by_name<'a>(names: impl Iterator<Item = &'a String>) -> Index {
    names.enumerate().map(|(i, n)| (n.clone(), i)).collect()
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

/// OpenSim's gravity when a model gives none (m/s², in ground).
const OPENSIM_DEFAULT_GRAVITY: Vector3<f64> = Vector3::new(0.0, -9.80665, 0.0);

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

    /// The model in `root` (a `<Model>` or a document holding one), step by step.
    fn read(mut self, root: &Element) -> Result<OsimModel, OsimError> {
        let model = if root.tag == "Model" {
            root
        } else {
            root.child("Model")
                .ok_or_else(|| self.invalid(root, "no <Model> element"))?
        };
        let body_elements = model.set_objects("BodySet");
        if body_elements.is_empty() && model.child("BodySet").is_none() {
            return Err(self.invalid(model, "no <BodySet>"));
        }
        let bodies = self.bodies(&body_elements)?;
        let body_index = index_by_name(bodies.iter().map(|b| &b.name));
        let joint_elements = model.set_objects("JointSet");
        let frames = Frames {
            bodies: &body_index,
            offsets: self.offset_frames(&joint_elements)?,
        };
        let mut coordinates = self.coordinates(&joint_elements)?;
        let coordinate_index = index_by_name(coordinates.iter().map(|c| &c.name));
        let joints = self.joints(&joint_elements, &frames, &coordinate_index)?;
        let joints = self.order_joints(model, joints, &bodies)?;
        let couplers = self.couplers(model, &mut coordinates, &coordinate_index)?;
        let couplers = self.order_couplers(model, couplers, &coordinates)?;
        let independent: Vec<usize> = (0..coordinates.len())
            .filter(|&i| coordinates[i].coupler.is_none())
            .collect();
        let wraps = self.wrap_objects(model, &body_elements, &body_index, &bodies)?;
        let (muscles, paths) = self.muscles(model, &frames, &coordinate_index, &wraps)?;
        self.report_model_content(model);
        let gravity = self.vec3_or(model, "gravity", OPENSIM_DEFAULT_GRAVITY)?;
        Ok(OsimModel {
            name: model.name.clone(),
            gravity,
            bodies,
            coordinates,
            independent,
            joints,
            couplers,
            wrap_objects: wraps.objects,
            wrap_names: wraps.names,
            muscles,
            paths,
            unsupported: self.unsupported,
        })
    }

    /// Reports the objects of model-level sets that are neither imported nor presentation.
    fn report_model_content(&mut self, model: &Element) {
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
    }
}

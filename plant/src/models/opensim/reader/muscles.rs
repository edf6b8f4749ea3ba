//! The ForceSet's muscles (`Thelen2003Muscle`, `Millard2012EquilibriumMuscle`,
//! `Schutte1993Muscle_Deprecated`, `DeGrooteFregly2016Muscle`) with their parameters (for
//! `Thelen2003Muscle` and `Millard2012EquilibriumMuscle` all of them, OpenSim's defaults filling
//! what the file omits) and their
//! `GeometryPath`s: path points (`PathPoint`, `ConditionalPathPoint`, `MovingPathPoint`) and the
//! PathWraps over the wrap objects. Other forces are reported.

use nalgebra::Vector3;

use super::dom::Element;
use super::frames::Frames;
use super::wrap_objects::WrapObjects;
use super::{Index, OsimError, Reader};
use crate::models::opensim::function::Function;
use crate::models::opensim::model::{
    GeometryPath, MovingLocation, Muscle, MuscleModel, PathPoint, PathWrap, PointKind,
};
use crate::models::opensim::wrap::EllipsoidMethod;
use crate::muscle::millard::MillardParameters;
use crate::muscle::thelen::ThelenParameters;

/// `(tag, &mut field)` of the properties of OpenSim's `Muscle` base class beyond the four every
/// muscle here reads (v_max, the two time constants, a_min and α_max), on a parameter struct `$p`
/// that holds them under OpenSim's names: Thelen's and Millard's read them alike. A macro
/// because the two structs share these fields by name, not by a type.
macro_rules! muscle_base_properties {
    ($p:expr) => {
        [
            ("max_contraction_velocity", &mut $p.max_contraction_velocity),
            ("activation_time_constant", &mut $p.activation_time_constant),
            (
                "deactivation_time_constant",
                &mut $p.deactivation_time_constant,
            ),
            ("minimum_activation", &mut $p.minimum_activation),
            ("maximum_pennation_angle", &mut $p.maximum_pennation_angle),
        ]
    };
}

impl Reader<'_> {
    /// The muscles in ForceSet order, with their paths in the same order.
    pub(super) fn muscles(
        &mut self,
        model: &Element,
        frames: &Frames,
        coordinates: &Index,
        wraps: &WrapObjects,
    ) -> Result<(Vec<Muscle>, Vec<GeometryPath>), OsimError> {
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
            let points = gp
                .set_objects("PathPointSet")
                .into_iter()
                .map(|p| self.path_point(p, frames, coordinates))
                .collect::<Result<Vec<_>, _>>()?;
            if points.len() < 2 {
                return Err(self.invalid(f, "a muscle path needs at least 2 points"));
            }
            let mut path_wraps = Vec::new();
            for w in gp.set_objects("PathWrapSet") {
                if let Some(path_wrap) = self.path_wrap(f, w, wraps)? {
                    path_wraps.push(path_wrap);
                }
            }
            let max_isometric_force = self.number(f, "max_isometric_force")?;
            let optimal_fiber_length = self.number(f, "optimal_fiber_length")?;
            let tendon_slack_length = self.number(f, "tendon_slack_length")?;
            let pennation_angle_at_optimal =
                self.number_or(f, "pennation_angle_at_optimal", 0.0)?;
            let thelen = match kind {
                MuscleModel::Thelen2003 => Some(self.thelen_parameters(
                    f,
                    ThelenParameters::with_defaults(
                        max_isometric_force,
                        optimal_fiber_length,
                        tendon_slack_length,
                        pennation_angle_at_optimal,
                    ),
                )?),
                _ => None,
            };
            let millard = if f.tag == "Millard2012EquilibriumMuscle" {
                Some(self.millard_parameters(
                    f,
                    MillardParameters::with_defaults(
                        max_isometric_force,
                        optimal_fiber_length,
                        tendon_slack_length,
                        pennation_angle_at_optimal,
                    ),
                )?)
            } else {
                None
            };
            muscles.push(Muscle {
                name: f.name.clone(),
                model: kind,
                max_isometric_force,
                optimal_fiber_length,
                tendon_slack_length,
                pennation_angle_at_optimal,
                thelen,
                millard,
            });
            paths.push(GeometryPath {
                points,
                wraps: path_wraps,
            });
        }
        Ok((muscles, paths))
    }

    /// A `Thelen2003Muscle`'s other properties, each the file's value where it gives one and
    /// `defaults`' (OpenSim 4.6's) otherwise. arm26 gives `max_contraction_velocity`,
    /// `FmaxTendonStrain`, `FmaxMuscleStrain`, `KshapeActive`, `KshapePassive`, `Af`, `Flen` and
    /// the two time constants, and leaves `fv_linear_extrap_threshold`, `minimum_activation` and
    /// `maximum_pennation_angle` at their defaults.
    fn thelen_parameters(
        &self,
        f: &Element,
        defaults: ThelenParameters,
    ) -> Result<ThelenParameters, OsimError> {
        let mut p = defaults;
        self.numbers_or(f, &mut muscle_base_properties!(p))?;
        self.numbers_or(
            f,
            &mut [
                ("FmaxTendonStrain", &mut p.fmax_tendon_strain),
                ("FmaxMuscleStrain", &mut p.fmax_muscle_strain),
                ("KshapeActive", &mut p.kshape_active),
                ("KshapePassive", &mut p.kshape_passive),
                ("Af", &mut p.af),
                ("Flen", &mut p.flen),
                (
                    "fv_linear_extrap_threshold",
                    &mut p.fv_linear_extrap_threshold,
                ),
            ],
        )?;
        Ok(p)
    }

    /// A `Millard2012EquilibriumMuscle`'s other properties and its four curves' (each curve's
    /// sub-object where the file has one), each the file's value where it gives one and
    /// `defaults`' (OpenSim 4.6's) otherwise; the curves' optional properties are `None` where
    /// absent or empty (OpenSim then fits them).
    fn millard_parameters(
        &self,
        f: &Element,
        defaults: MillardParameters,
    ) -> Result<MillardParameters, OsimError> {
        let mut p = defaults;
        self.numbers_or(f, &mut muscle_base_properties!(p))?;
        p.fiber_damping = self.number_or(f, "fiber_damping", p.fiber_damping)?;
        if let Some(t) = f.child_text("ignore_tendon_compliance") {
            p.ignore_tendon_compliance = match t.trim() {
                "true" => true,
                "false" | "" => false,
                other => {
                    return Err(self.invalid(
                        f,
                        format!("<ignore_tendon_compliance> {other:?} is not a boolean"),
                    ))
                }
            };
        }
        self.millard_curves(f, &mut p)?;
        Ok(p)
    }

    /// The four curves' properties of a `Millard2012EquilibriumMuscle` into `p`, from each
    /// curve's sub-object where the file has one.
    fn millard_curves(&self, f: &Element, p: &mut MillardParameters) -> Result<(), OsimError> {
        let q = &mut p.active_force_length;
        self.curve_numbers(
            f,
            "ActiveForceLengthCurve",
            &mut [
                (
                    "min_norm_active_fiber_length",
                    &mut q.min_norm_active_fiber_length,
                ),
                (
                    "transition_norm_fiber_length",
                    &mut q.transition_norm_fiber_length,
                ),
                (
                    "max_norm_active_fiber_length",
                    &mut q.max_norm_active_fiber_length,
                ),
                ("shallow_ascending_slope", &mut q.shallow_ascending_slope),
                ("minimum_value", &mut q.minimum_value),
            ],
            &mut [],
        )?;
        let q = &mut p.force_velocity;
        self.curve_numbers(
            f,
            "ForceVelocityCurve",
            &mut [
                ("concentric_slope_at_vmax", &mut q.concentric_slope_at_vmax),
                (
                    "concentric_slope_near_vmax",
                    &mut q.concentric_slope_near_vmax,
                ),
                ("isometric_slope", &mut q.isometric_slope),
                ("eccentric_slope_at_vmax", &mut q.eccentric_slope_at_vmax),
                (
                    "eccentric_slope_near_vmax",
                    &mut q.eccentric_slope_near_vmax,
                ),
                (
                    "max_eccentric_velocity_force_multiplier",
                    &mut q.max_eccentric_velocity_force_multiplier,
                ),
                ("concentric_curviness", &mut q.concentric_curviness),
                ("eccentric_curviness", &mut q.eccentric_curviness),
            ],
            &mut [],
        )?;
        let q = &mut p.fiber_force_length;
        self.curve_numbers(
            f,
            "FiberForceLengthCurve",
            &mut [
                ("strain_at_zero_force", &mut q.strain_at_zero_force),
                ("strain_at_one_norm_force", &mut q.strain_at_one_norm_force),
            ],
            &mut [
                ("stiffness_at_low_force", &mut q.stiffness_at_low_force),
                (
                    "stiffness_at_one_norm_force",
                    &mut q.stiffness_at_one_norm_force,
                ),
                ("curviness", &mut q.curviness),
            ],
        )?;
        let q = &mut p.tendon_force_length;
        self.curve_numbers(
            f,
            "TendonForceLengthCurve",
            &mut [("strain_at_one_norm_force", &mut q.strain_at_one_norm_force)],
            &mut [
                (
                    "stiffness_at_one_norm_force",
                    &mut q.stiffness_at_one_norm_force,
                ),
                ("norm_force_at_toe_end", &mut q.norm_force_at_toe_end),
                ("curviness", &mut q.curviness),
            ],
        )
    }

    /// One curve's properties from its sub-object `<curve>` of `f` where the file has one (else
    /// all are kept): `numbers` as [`Self::numbers_or`] reads them, then `optional` as
    /// [`Self::optional_numbers`] does.
    fn curve_numbers(
        &self,
        f: &Element,
        curve: &str,
        numbers: &mut [(&str, &mut f64)],
        optional: &mut [(&str, &mut Option<f64>)],
    ) -> Result<(), OsimError> {
        if let Some(c) = f.child(curve) {
            self.numbers_or(c, numbers)?;
            self.optional_numbers(c, optional)?;
        }
        Ok(())
    }

    /// Each (tag, value) in turn: the file's number at `<tag>` where `e` has one, else the
    /// value kept.
    fn numbers_or(&self, e: &Element, fields: &mut [(&str, &mut f64)]) -> Result<(), OsimError> {
        for (tag, value) in fields.iter_mut() {
            **value = self.number_or(e, tag, **value)?;
        }
        Ok(())
    }

    /// Each (tag, value) in turn: [`Self::optional_number`] of `<tag>`.
    fn optional_numbers(
        &self,
        e: &Element,
        fields: &mut [(&str, &mut Option<f64>)],
    ) -> Result<(), OsimError> {
        for (tag, value) in fields.iter_mut() {
            **value = self.optional_number(e, tag)?;
        }
        Ok(())
    }

    /// An optional property: `None` when `<tag>` is absent or empty, else its one number.
    fn optional_number(&self, e: &Element, tag: &str) -> Result<Option<f64>, OsimError> {
        match e.child_text(tag) {
            Some(t) if !t.is_empty() => Ok(Some(self.number(e, tag)?)),
            _ => Ok(None),
        }
    }

    /// One point of a path, on the frame it names.
    fn path_point(
        &self,
        p: &Element,
        frames: &Frames,
        coordinates: &Index,
    ) -> Result<PathPoint, OsimError> {
        let frame_path = p
            .child_text("socket_parent_frame")
            .ok_or_else(|| self.invalid(p, "missing <socket_parent_frame>"))?;
        let frame = frames.resolve(self, p, frame_path, None)?;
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
                    coordinate: self.coordinate(coordinates, p, c)?,
                    range: (range[0], range[1]),
                }
            }
            "MovingPathPoint" => PointKind::Moving {
                location: self.moving_location(p, coordinates)?,
            },
            other => {
                return Err(self.invalid(p, format!("path point type {other} is not supported")));
            }
        };
        let location = match kind {
            PointKind::Moving { .. } => Vector3::zeros(),
            _ => self.vec3(p, "location")?,
        };
        Ok(PathPoint {
            name: p.name.clone(),
            frame,
            location,
            kind,
        })
    }

    /// A MovingPathPoint's x, y and z, each a function of the coordinate it names (or constant).
    fn moving_location(
        &self,
        p: &Element,
        coordinates: &Index,
    ) -> Result<MovingLocation, OsimError> {
        let mut location = Vec::new();
        for axis in ["x", "y", "z"] {
            let function = match p.child(&format!("{axis}_location")) {
                Some(e) => self.function_in(e)?,
                None => Function::Constant(0.0),
            };
            let coordinate = match p.child_text(&format!("socket_{axis}_coordinate")) {
                Some(c) if !c.is_empty() => Some(self.coordinate(coordinates, p, c)?),
                _ => None,
            };
            if coordinate.is_none() && !function.is_constant() {
                return Err(
                    self.invalid(p, format!("{axis}_location varies but names no coordinate"))
                );
            }
            location.push((function, coordinate));
        }
        Ok(Box::new(location.try_into().expect("three axes")))
    }

    /// Muscle `f`'s PathWrap `w`, or `None` (reported) when it wraps over a wrap object of an
    /// unsupported type.
    fn path_wrap(
        &mut self,
        f: &Element,
        w: &Element,
        wraps: &WrapObjects,
    ) -> Result<Option<PathWrap>, OsimError> {
        let object_name = w
            .child_text("wrap_object")
            .ok_or_else(|| self.invalid(w, "missing <wrap_object>"))?;
        let Some(&wrap_object) = wraps.index.get(object_name) else {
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
                return Ok(None);
            }
            return Err(self.invalid(w, format!("wrap object {object_name:?} not found")));
        };
        let method = match w.child_text("method").unwrap_or("hybrid") {
            "hybrid" | "Hybrid" => EllipsoidMethod::Hybrid,
            "midpoint" | "Midpoint" => EllipsoidMethod::Midpoint,
            "axial" | "Axial" => EllipsoidMethod::Axial,
            other => return Err(self.invalid(w, format!("wrap method {other:?} is not valid"))),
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
        Ok(Some(PathWrap {
            wrap_object,
            method,
            range,
        }))
    }
}

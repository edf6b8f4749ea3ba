//! The ConstraintSet's `CoordinateCouplerConstraint`s (a dependent coordinate as a function of
//! one independent one), marking their coordinates dependent, in an order in which each
//! coupler's independent coordinate is final before it is used.

use super::dom::Element;
use super::{Index, OsimError, Reader};
use crate::models::opensim::model::{Coordinate, Coupler};

impl Reader<'_> {
    /// The enforced couplers in file order; every other constraint is reported.
    pub(super) fn couplers(
        &mut self,
        model: &Element,
        coordinates: &mut [Coordinate],
        coordinate_index: &Index,
    ) -> Result<Vec<Coupler>, OsimError> {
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
            let dependent = self.coordinate(coordinate_index, c, dependent_name)?;
            let independent = self.coordinate(coordinate_index, c, independent[0])?;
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
        Ok(couplers)
    }

    /// The couplers ordered so that a coupler's independent coordinate is final (independent,
    /// or set by an earlier coupler) before it is used; a cycle is an error.
    pub(super) fn order_couplers(
        &self,
        model: &Element,
        mut couplers: Vec<Coupler>,
        coordinates: &[Coordinate],
    ) -> Result<Vec<Coupler>, OsimError> {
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
        Ok(ordered)
    }
}

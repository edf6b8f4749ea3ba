//! A body model as the allocator and the arm plant see it, whichever file it came from: the
//! project's TOML format ([`ArmModel`]) or an OpenSim model ([`OsimModel`]) with some of its
//! coordinates locked. Both give named free coordinates, muscles, muscle lengths and the moment
//! arms A(q) about the free coordinates; the project's models also have exoskeleton actuators.
//!
//! The free coordinates of an OpenSim model are its independent (not coupler-driven)
//! coordinates that are neither locked in the file nor in the caller's lock list, in model
//! order; locked ones are held at their default values. A TOML model's coordinates are all free
//! (its format has no locking).

use std::path::Path;

use nalgebra::{DMatrix, DVector};

use super::arm::ArmModel;
use super::opensim::OsimModel;

/// Which file format a model came from, with the model.
#[derive(Debug, Clone)]
pub enum BodySource {
    /// This project's TOML format (`plant/models/forearm.toml`).
    Arm(Box<ArmModel>),
    /// An OpenSim 4 `.osim` model.
    OpenSim(Box<OsimModel>),
}

/// A free coordinate: its name, range, default value and whether the range bounds it.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeCoordinate {
    pub name: String,
    /// [min, max] (rad, or m for a translation).
    pub range: [f64; 2],
    /// The value it starts at: the model's default (OpenSim), or 0 clamped into the range.
    pub default: f64,
    /// True where the range bounds the coordinate: the project's models always, OpenSim models
    /// where the coordinate is `clamped` (an unclamped OpenSim range is a hint).
    pub bounded: bool,
}

/// A model with its free coordinates chosen (see the module docs).
#[derive(Debug, Clone)]
pub struct Musculoskeletal {
    source: BodySource,
    /// Indices into the model's posture vector of the free coordinates.
    free: Vec<usize>,
    /// The model's posture with every coordinate at its default.
    default_posture: Vec<f64>,
    /// The coordinates the caller locked.
    locked: Vec<String>,
}

impl Musculoskeletal {
    /// Reads `path` (`.osim`: OpenSim; anything else: the project's TOML) and locks the
    /// coordinates named in `locked` (OpenSim models only). Errors name the file and the
    /// coordinate.
    pub fn load(path: &Path, locked: &[String]) -> Result<Self, String> {
        let is_osim = path.extension().is_some_and(|e| e == "osim");
        if is_osim {
            let model = OsimModel::from_file(path).map_err(|e| e.to_string())?;
            Self::from_osim(model, locked).map_err(|e| format!("{}: {e}", path.display()))
        } else {
            let model = ArmModel::from_file(path).map_err(|e| e.to_string())?;
            if !locked.is_empty() {
                return Err(format!(
                    "{}: locking coordinates is supported for OpenSim models only",
                    path.display()
                ));
            }
            Ok(Self::from_arm(model))
        }
    }

    /// The shipped right forearm (`plant/models/forearm.toml`).
    pub fn forearm() -> Self {
        Self::from_arm(ArmModel::default_forearm())
    }

    /// A TOML model: every coordinate free, starting at 0 clamped into its range.
    pub fn from_arm(model: ArmModel) -> Self {
        let n = model.n_coordinates();
        let default_posture = model
            .coordinate_ranges()
            .iter()
            .map(|r| 0.0f64.clamp(r[0], r[1]))
            .collect();
        Self {
            source: BodySource::Arm(Box::new(model)),
            free: (0..n).collect(),
            default_posture,
            locked: Vec::new(),
        }
    }

    /// An OpenSim model with `locked` coordinates held at their defaults besides those the file
    /// locks. A name that is not an independent coordinate is an error.
    pub fn from_osim(model: OsimModel, locked: &[String]) -> Result<Self, String> {
        let independent = model.independent_coordinates();
        for name in locked {
            if !independent.iter().any(|c| &c.name == name) {
                let why = if model.coordinates().iter().any(|c| &c.name == name) {
                    "is set by a coupler constraint, so it cannot be locked"
                } else {
                    "is not a coordinate of the model"
                };
                return Err(format!("locked coordinate '{name}' {why}"));
            }
        }
        let free = independent
            .iter()
            .enumerate()
            .filter(|(_, c)| !c.locked && !locked.contains(&c.name))
            .map(|(i, _)| i)
            .collect();
        let default_posture = model.default_posture();
        Ok(Self {
            source: BodySource::OpenSim(Box::new(model)),
            free,
            default_posture,
            locked: locked.to_vec(),
        })
    }

    /// The model and its format.
    pub fn source(&self) -> &BodySource {
        &self.source
    }

    /// The TOML model, if the model is one.
    pub fn arm(&self) -> Option<&ArmModel> {
        match &self.source {
            BodySource::Arm(m) => Some(m),
            BodySource::OpenSim(_) => None,
        }
    }

    /// The OpenSim model, if the model is one.
    pub fn osim(&self) -> Option<&OsimModel> {
        match &self.source {
            BodySource::OpenSim(m) => Some(m),
            BodySource::Arm(_) => None,
        }
    }

    /// The coordinates the caller locked.
    pub fn locked(&self) -> &[String] {
        &self.locked
    }

    /// Every coordinate a caller may name (free or lockable): the independent ones.
    pub fn all_coordinate_names(&self) -> Vec<String> {
        match &self.source {
            BodySource::Arm(m) => m.coordinate_names().iter().map(|s| s.to_string()).collect(),
            BodySource::OpenSim(m) => m
                .independent_coordinates()
                .iter()
                .map(|c| c.name.clone())
                .collect(),
        }
    }

    /// Number of free coordinates.
    pub fn n_coordinates(&self) -> usize {
        self.free.len()
    }

    /// The free coordinates, in the order of `q`.
    pub fn free_coordinates(&self) -> Vec<FreeCoordinate> {
        match &self.source {
            BodySource::Arm(m) => m
                .coordinate_names()
                .iter()
                .zip(m.coordinate_ranges())
                .zip(&self.default_posture)
                .map(|((n, range), &default)| FreeCoordinate {
                    name: n.to_string(),
                    range,
                    default,
                    bounded: true,
                })
                .collect(),
            BodySource::OpenSim(m) => {
                let independent = m.independent_coordinates();
                self.free
                    .iter()
                    .map(|&i| {
                        let c = independent[i];
                        FreeCoordinate {
                            name: c.name.clone(),
                            range: [c.range.0, c.range.1],
                            default: self.default_posture[i],
                            bounded: c.clamped,
                        }
                    })
                    .collect()
            }
        }
    }

    /// Muscle names, in the order of A's columns.
    pub fn muscle_names(&self) -> Vec<String> {
        match &self.source {
            BodySource::Arm(m) => m.muscle_names().iter().map(|s| s.to_string()).collect(),
            BodySource::OpenSim(m) => m.muscles().iter().map(|m| m.name.clone()).collect(),
        }
    }

    /// The number of muscles (of [`Musculoskeletal::muscle_names`], without building them).
    pub fn n_muscles(&self) -> usize {
        match &self.source {
            BodySource::Arm(m) => m.n_muscles(),
            BodySource::OpenSim(m) => m.muscles().len(),
        }
    }

    /// Exoskeleton actuator names, in the order of E's columns (none in OpenSim models).
    pub fn actuator_names(&self) -> Vec<String> {
        match &self.source {
            BodySource::Arm(m) => m.actuator_names().iter().map(|s| s.to_string()).collect(),
            BodySource::OpenSim(_) => Vec::new(),
        }
    }

    /// Every muscle's largest force [N]: ε PCSA (TOML) or the max isometric force F0 (OpenSim).
    pub fn max_muscle_forces(&self) -> DVector<f64> {
        match &self.source {
            BodySource::Arm(m) => m.max_muscle_forces(),
            BodySource::OpenSim(m) => DVector::from_iterator(
                m.muscles().len(),
                m.muscles().iter().map(|m| m.max_isometric_force),
            ),
        }
    }

    /// The model's posture (its own coordinate vector) at free coordinates `q`, locked ones at
    /// their defaults.
    pub fn posture(&self, q: &[f64]) -> Vec<f64> {
        let mut full = self.default_posture.clone();
        for (&i, &x) in self.free.iter().zip(q) {
            full[i] = x;
        }
        full
    }

    /// Muscle-tendon lengths l_mt(q) [m] at free coordinates `q`.
    pub fn muscle_lengths(&self, q: &[f64]) -> Result<DVector<f64>, String> {
        self.check_posture(q)?;
        match &self.source {
            BodySource::Arm(m) => Ok(m.muscle_lengths(q)),
            BodySource::OpenSim(m) => m
                .muscle_lengths(&self.posture(q))
                .map(DVector::from_vec)
                .map_err(|e| e.to_string()),
        }
    }

    /// A (free coordinates x muscles) and E (free coordinates x actuators) [m] at free
    /// coordinates `q`, OpenSim's sign: r = -dl/dq.
    pub fn moment_arms(&self, q: &[f64]) -> Result<(DMatrix<f64>, DMatrix<f64>), String> {
        self.check_posture(q)?;
        match &self.source {
            BodySource::Arm(m) => Ok((m.moment_arms(q), m.actuator_moment_arms(q))),
            BodySource::OpenSim(_) => {
                let (_, arms) = self.muscle_geometry(q)?;
                Ok((arms, DMatrix::zeros(self.free.len(), 0)))
            }
        }
    }

    /// Muscle-tendon lengths l_mt(q) [m] and the muscles' moment arms A(q) (free coordinates x
    /// muscles) [m] together, from one path computation per muscle.
    pub fn muscle_geometry(&self, q: &[f64]) -> Result<(DVector<f64>, DMatrix<f64>), String> {
        let (mut lengths, mut moment_arms) = (DVector::zeros(0), DMatrix::zeros(0, 0));
        self.muscle_geometry_into(q, &mut lengths, &mut moment_arms)?;
        Ok((lengths, moment_arms))
    }

    /// [`Musculoskeletal::muscle_geometry`] into `lengths` and `moment_arms`, reusing their
    /// storage where they have this body's shapes (a project model's paths then allocate
    /// nothing).
    pub fn muscle_geometry_into(
        &self,
        q: &[f64],
        lengths: &mut DVector<f64>,
        moment_arms: &mut DMatrix<f64>,
    ) -> Result<(), String> {
        self.check_posture(q)?;
        match &self.source {
            BodySource::Arm(m) => {
                let (n, k) = (m.n_coordinates(), m.n_muscles());
                if lengths.len() != k || moment_arms.shape() != (n, k) {
                    *lengths = DVector::zeros(k);
                    *moment_arms = DMatrix::zeros(n, k);
                }
                m.muscle_geometry_into(q, lengths.as_mut_slice(), moment_arms);
            }
            BodySource::OpenSim(m) => {
                let all: Vec<usize> = (0..m.muscles().len()).collect();
                let (all_lengths, arms) = m
                    .lengths_and_moment_arms_about(&self.posture(q), &all, &self.free, false)
                    .map_err(|e| e.to_string())?;
                *moment_arms = arms;
                *lengths = DVector::from_vec(all_lengths);
            }
        }
        Ok(())
    }

    /// [`Musculoskeletal::muscle_geometry`] of `muscles` only (columns in their order): the
    /// same values; an OpenSim model computes those muscles' paths alone, a project model all
    /// of them (one pose) and keeps these.
    pub fn muscle_geometry_of(
        &self,
        q: &[f64],
        muscles: &[usize],
    ) -> Result<(DVector<f64>, DMatrix<f64>), String> {
        self.geometry_of(q, muscles, false)
    }

    /// Per muscle, the number of pieces [`Musculoskeletal::piece_geometry`] gives for it: an
    /// OpenSim path's (see [`OsimModel::path_pieces`]); one for a project model's muscle.
    pub fn path_pieces(&self) -> Vec<usize> {
        match &self.source {
            BodySource::Arm(m) => vec![1; m.n_muscles()],
            BodySource::OpenSim(m) => m.path_pieces(),
        }
    }

    /// [`Musculoskeletal::muscle_geometry`] per piece of the paths of `muscles` (columns: the
    /// first muscle's pieces, then the next one's, ...): a muscle's length and moment arms are
    /// the sums of its pieces'.
    pub fn piece_geometry(
        &self,
        q: &[f64],
        muscles: &[usize],
    ) -> Result<(DVector<f64>, DMatrix<f64>), String> {
        self.geometry_of(q, muscles, true)
    }

    /// The geometry of `muscles`' paths, whole or per piece where `split` (a project model's
    /// muscle is one piece).
    fn geometry_of(
        &self,
        q: &[f64],
        muscles: &[usize],
        split: bool,
    ) -> Result<(DVector<f64>, DMatrix<f64>), String> {
        self.check_posture(q)?;
        let n_muscles = self.n_muscles();
        if let Some(m) = muscles.iter().find(|&&m| m >= n_muscles) {
            return Err(format!("muscle {m} asked for; the body has {n_muscles}"));
        }
        match &self.source {
            BodySource::Arm(_) => {
                let (lengths, arms) = self.muscle_geometry(q)?;
                let lengths = DVector::from_fn(muscles.len(), |i, _| lengths[muscles[i]]);
                Ok((lengths, arms.select_columns(muscles)))
            }
            BodySource::OpenSim(m) => {
                let (lengths, arms) = m
                    .lengths_and_moment_arms_about(&self.posture(q), muscles, &self.free, split)
                    .map_err(|e| e.to_string())?;
                Ok((DVector::from_vec(lengths), arms))
            }
        }
    }

    fn check_posture(&self, q: &[f64]) -> Result<(), String> {
        if q.len() != self.free.len() {
            return Err(format!(
                "a posture needs {} free coordinates, got {}",
                self.free.len(),
                q.len()
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_forearm_has_every_coordinate_free() {
        let m = Musculoskeletal::forearm();
        assert_eq!(m.n_coordinates(), 4);
        assert_eq!(m.muscle_names().len(), 18);
        let q = [0.5, 0.2, 0.1, -0.1];
        let (a, e) = m.moment_arms(&q).unwrap();
        let arm = m.arm().unwrap();
        assert_eq!(a, arm.moment_arms(&q));
        assert_eq!(e, arm.actuator_moment_arms(&q));
        assert!(m.moment_arms(&q[..3]).unwrap_err().contains("needs 4"));
    }

    #[test]
    fn a_toml_model_cannot_lock() {
        let dir = std::env::temp_dir().join("musculoskeletal_lock_test.toml");
        std::fs::write(&dir, crate::models::arm::model::FOREARM_TOML).unwrap();
        let err = Musculoskeletal::load(&dir, &["elbow_flexion".into()]).unwrap_err();
        assert!(err.contains("OpenSim models only"), "{err}");
        std::fs::remove_file(dir).ok();
    }
}

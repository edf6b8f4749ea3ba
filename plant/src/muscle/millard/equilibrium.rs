//! The equilibrium fibre length (`Millard::computeFiberEquilibrium`, `estimateMuscleFiberState`).
//!
//! With the path at rest: ṽ = 0, f_V = 1, and the damped Newton iteration on
//! F0 (â f_L + f_PE) cos α - F0 f_T = 0 over l_m from l_t = 1.01 l_s, at most 200 steps, force
//! tolerance max(1e-8 F0, 10 SignificantReal) — the same iteration as Thelen's, repeated step for
//! step. It ends converged, at l_min (OpenSim warns), or fails.

use super::{MillardMuscle, SQRT_EPS};
use crate::muscle::opensim_muscle::{clamp, sign, significant_real};

impl MillardMuscle {
    /// OpenSim's `computeFiberEquilibrium` with the path at rest
    /// (`Millard2012EquilibriumMuscle::estimateMuscleFiberState` with a static solution): the
    /// fibre length `equilibrateMuscles` leaves, by the same damped Newton iteration step for
    /// step. At the minimum fibre length without convergence that length is returned (OpenSim
    /// warns); other failures are errors, as OpenSim's exception.
    ///
    /// With a rigid tendon there is nothing to solve (OpenSim's `computeFiberEquilibrium`
    /// returns at once): the fibre length is [`MillardMuscle::rigid_tendon_fiber_length`].
    pub fn equilibrium_fiber_length(
        &self,
        activation: f64,
        muscle_tendon_length: f64,
    ) -> Result<f64, String> {
        if !activation.is_finite() || !muscle_tendon_length.is_finite() {
            return Err(format!(
                "cannot equilibrate at activation {activation}, muscle-tendon length \
                 {muscle_tendon_length} m"
            ));
        }
        if self.rigid {
            return Ok(self.rigid_tendon_fiber_length(muscle_tendon_length).0);
        }
        let ma = clamp(self.minimum_activation, activation, 1.0);
        let ml = muscle_tendon_length;
        let (ofl, tsl, fiso, _) = self.scales();
        let beta = self.damping;
        let significant = significant_real();
        let tolerance = (1e-8 * fiso).max(significant * 10.0);
        const MAX_ITERATIONS: usize = 200;
        let lmin = self.min_fiber_length;

        let mut tl = tsl * 1.01;
        // MuscleFixedWidthPennationModel::calcFiberLength, then clampFiberLength.
        let along = ml - tl;
        let mut lce = if along >= self.pennation_min_along_tendon {
            (self.height * self.height + along * along).sqrt()
        } else {
            self.pennation_min_fiber_length
        }
        .max(lmin);
        let (mut phi, mut cosphi, mut sinphi);
        let (mut lce_n, mut tl_n);
        let (mut fal, mut fpe, mut fse);
        let fv = 1.0;
        let dlce_n = 0.0;
        let mut fm;
        let mut ferr;
        let mut d_fmat_dlce;
        let mut d_ft_dlce;

        macro_rules! position {
            () => {
                phi = self.pennation(lce).angle();
                cosphi = phi.cos();
                sinphi = phi.sin();
                tl = ml - lce * cosphi;
                lce_n = lce / ofl;
                tl_n = tl / tsl;
            };
        }
        macro_rules! multipliers {
            () => {
                fal = self.active_force_length.value(lce_n);
                fpe = self.fiber_force_length.value(lce_n);
                fse = self.tendon_force_length.value(tl_n);
            };
        }
        macro_rules! fiber_force {
            () => {
                fiso * (ma * fal * fv) + (fiso * fpe + fiso * beta * dlce_n)
            };
        }
        macro_rules! force_error {
            () => {
                fm = fiber_force!();
                ferr = fm * cosphi - fse * fiso;
            };
        }
        macro_rules! partials {
            () => {
                let dfpe = self.fiber_force_length.eval(lce_n).1;
                let dfal = self.active_force_length.eval(lce_n).1;
                let dl = 1.0 / ofl;
                let d_fm_dlce = fiso * (ma * (dfal * dl) * fv + dfpe * dl);
                let dphi = self.d_pennation(lce);
                let dcos = -sinphi * dphi;
                d_fmat_dlce = d_fm_dlce * cosphi + fm * dcos;
                let d_ft_dtl = self.tendon_force_length.eval(tl_n).1 * fiso / tsl;
                let dtl_dlce = lce * sinphi * dphi - cosphi;
                d_ft_dlce = d_ft_dtl * dtl_dlce;
            };
        }

        position!();
        multipliers!();
        // (OpenSim computes the partials here once more before the force error; with the
        // velocity estimate idle they are overwritten unread.)
        force_error!();
        partials!();
        let mut ferr_prev = ferr;
        let mut lce_prev = lce;
        let mut iter = 0;
        while ferr.abs() > tolerance && iter < MAX_ITERATIONS {
            let dferr_dlce = d_fmat_dlce - d_ft_dlce;
            let mut h = 1.0;
            while ferr.abs() >= ferr_prev.abs() {
                let delta = -h * ferr_prev / dferr_dlce;
                if delta.abs() > significant {
                    lce = lce_prev + delta;
                } else {
                    lce = lce_prev - sign(delta) * SQRT_EPS;
                    h = 0.0;
                }
                if lce < lmin {
                    lce = lmin;
                }
                position!();
                multipliers!();
                force_error!();
                if h <= SQRT_EPS {
                    break;
                }
                h *= 0.5;
            }
            ferr_prev = ferr;
            lce_prev = lce;
            partials!();
            iter += 1;
        }
        if ferr.abs() < tolerance {
            Ok(lce.max(lmin))
        } else if lce <= lmin {
            Ok(lmin)
        } else {
            Err(format!(
                "the muscle cannot equilibrate: solution error {} N exceeds the tolerance {} N \
                 after {iter} Newton iterations (activation {ma}, fibre length {lce} m, \
                 muscle-tendon length {ml} m)",
                ferr.abs(),
                tolerance
            ))
        }
    }
}

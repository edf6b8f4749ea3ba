//! The equilibrium fibre length of [`ThelenMuscle`]
//! (`Thelen2003Muscle::computeInitialFiberEquilibrium`, `initMuscleState`).
//!
//! OpenSim solves F0 (â f_l f_v + f_pe) cos α - F0 f_se = 0 for l_m by a damped Newton iteration
//! (at most 20 steps; the step is halved while |error| does not decrease; fibre lengths below l_min
//! are moved to l_min) from l_t = 1.01 l_s, to a force tolerance max(1e-8 F0, 10 SignificantReal).
//! With the path at rest (v_mt = 0) its velocity heuristic gives ṽ = 0, and `calcfvInv` then
//! returns f_v = 1 exactly, so the iteration is that of the isometric force balance. It ends
//! converged, at l_min (OpenSim warns and keeps l_min), or fails. This module repeats the same
//! iteration step for step, so its result is OpenSim's, not merely a root near it.

use super::{ThelenMuscle, SQRT_EPS};
use crate::muscle::opensim_muscle::{clamp, sign, significant_real};

impl ThelenMuscle {
    /// OpenSim's `computeInitialFiberEquilibrium` (`Thelen2003Muscle::initMuscleState`): the
    /// fibre length at which the muscle is in equilibrium at (activation, l_mt) with the path
    /// not moving (v_mt = 0), as OpenSim's `equilibrateMuscles` leaves it: the same damped Newton
    /// iteration, step for step. When the iteration ends at the minimum fibre length without
    /// converging, that length is returned (OpenSim logs a warning); when it does not converge
    /// otherwise, the error reports it as OpenSim's exception does.
    pub fn equilibrium_fiber_length(
        &self,
        activation: f64,
        muscle_tendon_length: f64,
    ) -> Result<f64, String> {
        let p = &self.parameters;
        // getActivation returns the clamped activation.
        let ma = clamp(p.minimum_activation, activation, 1.0);
        let ml = muscle_tendon_length;
        if !ml.is_finite() || !activation.is_finite() {
            return Err(format!(
                "cannot equilibrate at activation {activation}, muscle-tendon length {ml} m"
            ));
        }
        let f0 = p.max_isometric_force;
        let tolerance = (1e-8 * f0).max(significant_real() * 10.0);
        const MAX_ITERATIONS: usize = 20;
        let mut s = Equilibrium::start(self, ma, ml, tolerance)?;
        let mut ferr_prev = s.ferr;
        let mut lce_prev = s.lce;
        let mut iterations = 0;
        let significant = significant_real();
        while s.ferr.abs() > tolerance && iterations < MAX_ITERATIONS {
            let dferr_dlce = s.d_fm_at_dlce - s.d_ft_dlce;
            let mut h = 1.0;
            while s.ferr.abs() >= ferr_prev.abs() {
                let delta = -h * ferr_prev / dferr_dlce;
                if delta.abs() > significant {
                    s.lce = lce_prev + delta;
                } else {
                    // Stagnated: approach from the other side, then re-linearise.
                    s.lce = lce_prev - sign(delta) * SQRT_EPS;
                    h = 0.0;
                }
                if s.lce < self.min_fiber_length {
                    s.lce = self.min_fiber_length;
                }
                s.position();
                s.multipliers();
                s.force_error();
                if h <= SQRT_EPS {
                    break;
                }
                h *= 0.5;
            }
            ferr_prev = s.ferr;
            lce_prev = s.lce;
            s.partials();
            s.velocity()?;
            iterations += 1;
        }
        if s.ferr.abs() < tolerance {
            Ok(s.lce)
        } else if s.lce <= self.min_fiber_length {
            Ok(self.min_fiber_length)
        } else {
            Err(format!(
                "the muscle cannot equilibrate: solution error {} N exceeds the tolerance {} N \
                 after {iterations} Newton iterations (activation {ma}, fibre length {} m, \
                 muscle-tendon length {ml} m)",
                s.ferr.abs(),
                tolerance,
                s.lce
            ))
        }
    }
}

/// The variables of `Thelen2003Muscle::initMuscleState`, with its helper lambdas as methods.
struct Equilibrium<'a> {
    m: &'a ThelenMuscle,
    ma: f64,
    ml: f64,
    tolerance: f64,
    lce: f64,
    phi: f64,
    cos_phi: f64,
    tl: f64,
    lce_n: f64,
    tl_n: f64,
    fse: f64,
    fal: f64,
    fpe: f64,
    fv: f64,
    fm: f64,
    ferr: f64,
    d_fm_at_dlce: f64,
    d_ft_dlce: f64,
}

impl<'a> Equilibrium<'a> {
    /// The iteration's start: l_t = 1.01 l_s, f_v = 1, the partials, the velocity estimate, the
    /// force error and the partials again.
    fn start(m: &'a ThelenMuscle, ma: f64, ml: f64, tolerance: f64) -> Result<Self, String> {
        let p = &m.parameters;
        let tl = p.tendon_slack_length * 1.01;
        // MuscleFixedWidthPennationModel::calcFiberLength
        let along = ml - tl;
        let lce = if along >= m.min_fiber_length_along_tendon {
            (m.height * m.height + along * along).sqrt()
        } else {
            m.min_fiber_length
        };
        let mut s = Self {
            m,
            ma,
            ml,
            tolerance,
            lce,
            phi: 0.0,
            cos_phi: 1.0,
            tl,
            lce_n: lce / p.optimal_fiber_length,
            tl_n: tl / p.tendon_slack_length,
            fse: 0.0,
            fal: 0.0,
            fpe: 0.0,
            fv: 0.0,
            fm: 0.0,
            ferr: f64::MAX,
            d_fm_at_dlce: 0.0,
            d_ft_dlce: 0.0,
        };
        s.position();
        s.multipliers();
        s.fv = 1.0;
        s.partials();
        s.velocity()?;
        s.force_error();
        s.partials();
        Ok(s)
    }

    /// positionFunc.
    fn position(&mut self) {
        let p = &self.m.parameters;
        self.phi = self.m.pennation(self.lce).angle();
        self.cos_phi = self.phi.cos();
        self.tl = self.ml - self.lce * self.cos_phi;
        self.lce_n = self.lce / p.optimal_fiber_length;
        self.tl_n = self.tl / p.tendon_slack_length;
    }

    /// multipliersFunc.
    fn multipliers(&mut self) {
        self.fse = self.m.tendon_force_length(self.tl_n).0;
        self.fal = self.m.active_force_length(self.lce_n);
        self.fpe = self.m.passive_force_length(self.lce_n).0;
    }

    /// ferrFunc: F_m cos α - F_t.
    fn force_error(&mut self) {
        let f0 = self.m.parameters.max_isometric_force;
        self.fm = (self.ma * self.fal * self.fv + self.fpe) * f0;
        self.ferr = self.fm * self.cos_phi - self.fse * f0;
    }

    /// partialsFunc (`calcDFmDlce`, `calcDFmATDlce`, `calcDFseDlce`); the tendon's
    /// ∂F_t/∂l_t only feeds the velocity heuristic, which is idle at v_mt = 0.
    fn partials(&mut self) {
        let p = &self.m.parameters;
        let (f0, lopt, ls) = (
            p.max_isometric_force,
            p.optimal_fiber_length,
            p.tendon_slack_length,
        );
        let lce = self.lce;
        let vol = self.m.height;
        let lce_n = lce / lopt;
        let dfal = self
            .m
            .d_active_force_length(lce_n, self.m.active_force_length(lce_n));
        let dfpe = self.m.passive_force_length(lce_n).1;
        let d_fm_dlce = ((self.ma * self.fv) * dfal + dfpe) * f0 * (1.0 / lopt);
        let tmp1 = vol * vol;
        let tmp2 = lce * lce;
        let tmp3 = tmp2 * lce;
        let dcos_dlce = tmp1 / (tmp3 * (1.0 - (tmp1 / tmp2)).powf(0.5));
        self.d_fm_at_dlce = d_fm_dlce * self.cos_phi + self.fm * dcos_dlce;
        let ratio = vol / lce;
        let dphi_dlce = -vol / (lce * lce * (1.0 - ratio * ratio).powf(0.5));
        let dtl_dlce = -self.phi.cos() + lce * self.phi.sin() * dphi_dlce;
        let dfse = self.m.tendon_force_length(self.tl / ls).1;
        self.d_ft_dlce = dfse * dtl_dlce * (f0 / ls);
    }

    /// velocityFunc at v_mt = 0: the tendon and fibre share no path velocity, so ṽ = 0 and
    /// f_v = calcfvInv(a, f_l, 0) (which is 1).
    fn velocity(&mut self) -> Result<(), String> {
        let p = &self.m.parameters;
        let dml = 0.0;
        let dtl = 0.0;
        let dlce = (dml - dtl) * self.cos_phi;
        let dlce_n = dlce / (p.max_contraction_velocity * p.optimal_fiber_length);
        self.fv = self
            .m
            .inverse_force_velocity(self.ma, self.fal, dlce_n, self.tolerance)?;
        Ok(())
    }
}

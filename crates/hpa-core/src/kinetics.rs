//! Cortisol kinetics of a patient: linear (the seed's eq. 3) or bound to CBG and albumin.
//!
//! - [`Kinetics::Linear`]: dC/dt = s(x) − w3·C + u, the seed's cortisol equation with the dose
//!   gain kappa [µg/dL per mg].
//! - [`Kinetics::Binding`]: plasma cortisol C (total, µg/dL, what a serum assay measures) is free
//!   cortisol F plus cortisol bound to one saturable CBG site and, linearly, to albumin:
//!
//!   C = F·(1 + n_alb) + CBG·F / (Kd + F),
//!
//!   solved for F in closed form (a quadratic). The body holds the bound cortisol in the plasma
//!   volume `v_plasma` and the free cortisol in its distribution volume `v_free`, so the amount is
//!   A(C) = v_plasma·(C − F) + v_free·F; only free cortisol is cleared (`cl_free`). With inputs
//!   in µg/min the balance dA/dt = V·(s(x) + u) + r_endo − cl_free·F gives
//!
//!   dC/dt = [V·(s(x) + u) + r_endo − cl_free·F(C)] / A′(C),
//!
//!   where s(x) = f3(x) + w3·C is the HPA model's secretion [µg/dL/min] and V = 1000/kappa dL
//!   the volume in which the model counts it and in which inputs u [µg/dL/min] are expressed
//!   (40 L for the `-hc` presets); so a dose of D mg adds 1000·D µg to A whatever kappa is, and
//!   neither w3 nor kappa is a parameter of the binding patient. The structure is that of the
//!   public models of Rozenveld et al. 2022 (free-cortisol volume and clearance) and Bindellini
//!   et al. 2024 (closed-form saturable CBG binding plus linear albumin binding, bound cortisol
//!   in the plasma volume); the numbers are calibrated on published data (docs/facts.md,
//!   "Binding").
//!
//! The HPA feedback terms see total cortisol (docs/facts.md says why).

use crate::error::{HpaError, Result};
use crate::model::{CORTISOL, HpaModel, Mat3, State};
use crate::params::{Domain, ParamSpec, param_struct};

/// 1 µg/dL of cortisol in nmol/L (molar mass 362.46 g/mol).
pub const NMOL_L_PER_UG_DL: f64 = 27.59;

param_struct! {
    /// The binding patient's cortisol kinetics (docs/facts.md, "Binding").
    pub struct BindingParams {
        cbg: "nmol/L", Domain::NonNegative, "cortisol-binding capacity of CBG (the patient's CBG)";
        kd_cbg: "nmol/L", Domain::Positive, "dissociation constant of cortisol from CBG";
        n_alb: "-", Domain::NonNegative, "albumin-bound to free cortisol ratio (linear binding)";
        v_plasma: "L", Domain::NonNegative, "volume holding the protein-bound cortisol (plasma)";
        v_free: "L", Domain::Positive, "distribution volume of free cortisol";
        cl_free: "L/h", Domain::Positive, "clearance of free cortisol";
        r_endo: "mg/day", Domain::NonNegative, "residual endogenous cortisol secretion";
    }
}

/// The population's binding kinetics (medians of the `-hc` populations; docs/facts.md).
pub mod population {
    /// CBG binding capacity [nmol/L]: 800 nmol/L, the default CBG of Rozenveld et al. 2022.
    pub const CBG_NMOL_L: f64 = 800.0;
    /// Dissociation constant [nmol/L]: calibrated (between the intact, 33, and the cleaved,
    /// 330 nmol/L, CBG of Nguyen et al. 2014) so that the model meets the free fractions of
    /// Clin Biochem 2002;35:539 and the dose dependence of Toothaker and Johannsson.
    pub const KD_CBG_NMOL_L: f64 = 55.0;
    /// Albumin-bound/free ratio: 3.0, a free fraction of 25 % without functional CBG (heat-
    /// inactivated CBG, Lewis et al. 2005).
    pub const N_ALB: f64 = 3.0;
    /// Volume of the bound cortisol [L]: 2.15 L, the central (plasma) volume of Bindellini et
    /// al. 2024.
    pub const V_PLASMA_L: f64 = 2.15;
    /// Distribution volume of free cortisol [L]: calibrated (Rozenveld et al. 2022: 474 L).
    pub const V_FREE_L: f64 = 550.0;
    /// Clearance of free cortisol [L/h]: 200 L/h gives Toothaker's total clearance of 12.5 L/h
    /// after 5 mg IV (Rozenveld et al. 2022: 236 L/h).
    pub const CL_FREE_L_H: f64 = 200.0;
}

impl Default for BindingParams {
    /// The population's median patient ([`population`]), no residual secretion.
    fn default() -> Self {
        BindingParams {
            cbg: population::CBG_NMOL_L,
            kd_cbg: population::KD_CBG_NMOL_L,
            n_alb: population::N_ALB,
            v_plasma: population::V_PLASMA_L,
            v_free: population::V_FREE_L,
            cl_free: population::CL_FREE_L_H,
            r_endo: 0.0,
        }
    }
}

/// The root F ≥ 0 of y = a·F + b·F/(k + F) for y ≥ 0, a > 0, b ≥ 0, k > 0: the positive root of
/// a·F² + (a·k + b − y)·F − y·k = 0, written without cancellation.
fn saturable_root(a: f64, b: f64, k: f64, y: f64) -> f64 {
    if y <= 0.0 {
        return 0.0;
    }
    let p = a * k + b - y;
    let d = (p * p + 4.0 * a * y * k).sqrt();
    if p >= 0.0 {
        2.0 * y * k / (p + d)
    } else {
        (d - p) / (2.0 * a)
    }
}

/// Free cortisol F and its derivatives at total cortisol `total` (F solves
/// total = a·F + b·F/(k + F), a = 1 + n_alb, b = CBG, k = Kd, all in µg/dL): with
/// g(F) = dC/dF = a + b·k/(k + F)², F′ = 1/g and F″ = −g′(F)/g³.
fn bound_at(a: f64, b: f64, k: f64, total: f64) -> Bound {
    let free = saturable_root(a, b, k, total.max(0.0));
    let inv_kf = 1.0 / (k + free);
    let bk_kf2 = b * k * inv_kf * inv_kf;
    let d_free = 1.0 / (a + bk_kf2);
    // g′ = −2·b·k/(k + F)³.
    let dg = -2.0 * bk_kf2 * inv_kf;
    Bound {
        free,
        d_free,
        d2_free: -dg * d_free * d_free * d_free,
    }
}

/// dA/dC and d²A/dC² [dL, dL²/µg] of the amount A = vp·(C − F) + vf·F (volumes [dL]):
/// A′ = vp + (vf − vp)·F′, A″ = (vf − vp)·F″.
fn capacity_at(vp_dl: f64, vf_dl: f64, bound: &Bound) -> (f64, f64) {
    let dv = vf_dl - vp_dl;
    (vp_dl + dv * bound.d_free, dv * bound.d2_free)
}

/// Free cortisol and its first two derivatives in total cortisol, at one total level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    /// Free cortisol F [µg/dL].
    pub free: f64,
    /// dF/dC [-].
    pub d_free: f64,
    /// d²F/dC² [dL/µg].
    pub d2_free: f64,
}

impl BindingParams {
    /// CBG capacity [µg/dL].
    fn cbg_ug_dl(&self) -> f64 {
        self.cbg / NMOL_L_PER_UG_DL
    }

    /// Kd [µg/dL].
    fn kd_ug_dl(&self) -> f64 {
        self.kd_cbg / NMOL_L_PER_UG_DL
    }

    /// Free cortisol [nmol/L] at total cortisol `total_nmol_l` (closed form).
    pub fn free_nmol_l(&self, total_nmol_l: f64) -> f64 {
        saturable_root(1.0 + self.n_alb, self.cbg, self.kd_cbg, total_nmol_l)
    }

    /// Total cortisol [nmol/L] at free cortisol `free_nmol_l` (the inverse of
    /// [`Self::free_nmol_l`]).
    pub fn total_nmol_l(&self, free_nmol_l: f64) -> f64 {
        free_nmol_l * (1.0 + self.n_alb) + self.cbg * free_nmol_l / (self.kd_cbg + free_nmol_l)
    }

    /// Free fraction F/C at total cortisol `total_nmol_l` (its limit 1/(1 + n_alb + CBG/Kd) at
    /// C → 0).
    pub fn free_fraction(&self, total_nmol_l: f64) -> f64 {
        if total_nmol_l > 0.0 {
            self.free_nmol_l(total_nmol_l) / total_nmol_l
        } else {
            1.0 / (1.0 + self.n_alb + self.cbg / self.kd_cbg)
        }
    }

    /// Free cortisol [µg/dL] at total cortisol `total_ug_dl`.
    pub fn free_ug_dl(&self, total_ug_dl: f64) -> f64 {
        saturable_root(
            1.0 + self.n_alb,
            self.cbg_ug_dl(),
            self.kd_ug_dl(),
            total_ug_dl,
        )
    }

    /// Free cortisol and its derivatives at total cortisol `total_ug_dl` ([`bound_at`]).
    pub fn bound(&self, total_ug_dl: f64) -> Bound {
        bound_at(
            1.0 + self.n_alb,
            self.cbg_ug_dl(),
            self.kd_ug_dl(),
            total_ug_dl,
        )
    }

    /// Cortisol in the body [µg] at total plasma cortisol `total_ug_dl`:
    /// A = v_plasma·(C − F) + v_free·F (volumes in dL).
    pub fn amount_ug(&self, total_ug_dl: f64) -> f64 {
        let f = self.free_ug_dl(total_ug_dl);
        10.0 * (self.v_plasma * (total_ug_dl - f) + self.v_free * f)
    }

    /// Total plasma cortisol [µg/dL] when the body holds `amount_ug` (the inverse of
    /// [`Self::amount_ug`], closed form: A = F·(v_free + v_plasma·n_alb) + v_plasma·CBG·F/(Kd + F)).
    pub fn total_from_amount_ug(&self, amount_ug: f64) -> f64 {
        let (vp, vf) = (10.0 * self.v_plasma, 10.0 * self.v_free);
        let free = saturable_root(
            vf + vp * self.n_alb,
            vp * self.cbg_ug_dl(),
            self.kd_ug_dl(),
            amount_ug,
        );
        free * (1.0 + self.n_alb) + self.cbg_ug_dl() * free / (self.kd_ug_dl() + free)
    }

    /// Clearance of free cortisol [dL/min].
    fn cl_dl_min(&self) -> f64 {
        self.cl_free * 10.0 / 60.0
    }

    /// Residual endogenous secretion [µg/min].
    fn r_endo_ug_min(&self) -> f64 {
        self.r_endo * 1000.0 / 1440.0
    }

    /// The elimination rate of free cortisol cl_free/v_free [1/min] (its half-life is ln 2 over
    /// it; the total's apparent half-life is a little longer, by the bound pool).
    pub fn free_elimination_per_min(&self) -> f64 {
        self.cl_free / (60.0 * self.v_free)
    }
}

/// How a patient's cortisol is distributed and eliminated.
#[derive(Debug, Clone, PartialEq)]
pub enum Kinetics {
    /// The seed's linear cortisol equation (eq. 3) with the dose gain kappa.
    Linear,
    /// Cortisol bound to CBG and albumin, free cortisol cleared.
    Binding(BindingParams),
}

impl Kinetics {
    /// Binding kinetics at the population's median ([`BindingParams::default`]).
    pub fn binding() -> Self {
        Kinetics::Binding(BindingParams::default())
    }

    /// The name used in outputs (`linear`, `binding`).
    pub fn name(&self) -> &'static str {
        match self {
            Kinetics::Linear => "linear",
            Kinetics::Binding(_) => "binding",
        }
    }

    /// The binding parameters, if binding.
    pub fn binding_params(&self) -> Option<&BindingParams> {
        match self {
            Kinetics::Linear => None,
            Kinetics::Binding(b) => Some(b),
        }
    }

    /// The names of the model's and the dose model's parameters these kinetics replace: w3 (the
    /// model's linear elimination) and kappa under binding, none under linear.
    pub fn replaced(&self, model: &dyn HpaModel) -> Vec<&'static str> {
        match self {
            Kinetics::Linear => Vec::new(),
            Kinetics::Binding(_) => model
                .cortisol_elimination()
                .map(|(name, _)| name)
                .into_iter()
                .chain(["kappa"])
                .collect(),
        }
    }

    /// The parameter table of these kinetics (empty under linear).
    pub fn specs(&self) -> Vec<ParamSpec> {
        self.binding_params().map_or_else(Vec::new, |b| b.specs())
    }

    /// Set a kinetic parameter; `Ok(false)` if it is not one.
    pub fn set(&mut self, key: &str, value: f64) -> Result<bool> {
        match self {
            Kinetics::Linear => Ok(false),
            Kinetics::Binding(b) => b.set(key, value),
        }
    }

    /// Check that `model` can carry these kinetics: binding needs a model whose cortisol
    /// equation is a secretion minus a linear elimination (both built-in models are).
    pub fn check_model(&self, model: &dyn HpaModel) -> Result<()> {
        if matches!(self, Kinetics::Binding(_)) && model.cortisol_elimination().is_none() {
            return Err(HpaError::input(
                "kinetics",
                format!(
                    "binding kinetics need a model whose cortisol equation is secretion minus a \
                     linear elimination; the {} model does not say which its elimination is",
                    model.name()
                ),
            ));
        }
        Ok(())
    }
}

/// The cortisol equation of a patient with binding kinetics, for the [`crate::patient::Patient`]
/// methods: `w3` is the model's linear elimination rate, `v_dl` the volume 1000/kappa [dL] and
/// `u` the input [µg/dL/min]. The constants in µg/dL, dL and minutes are derived once
/// ([`BoundCortisol::new`]), so that the integrator's right-hand side does not divide them
/// again at every stage.
pub(crate) struct BoundCortisol {
    pub w3: f64,
    pub v_dl: f64,
    /// 1 + n_alb, CBG and Kd [µg/dL] of [`bound_at`].
    a: f64,
    cbg_ug_dl: f64,
    kd_ug_dl: f64,
    /// v_plasma and v_free [dL].
    vp_dl: f64,
    vf_dl: f64,
    cl_dl_min: f64,
    r_endo_ug_min: f64,
}

impl BoundCortisol {
    pub fn new(params: &BindingParams, w3: f64, v_dl: f64) -> Self {
        BoundCortisol {
            w3,
            v_dl,
            a: 1.0 + params.n_alb,
            cbg_ug_dl: params.cbg_ug_dl(),
            kd_ug_dl: params.kd_ug_dl(),
            vp_dl: 10.0 * params.v_plasma,
            vf_dl: 10.0 * params.v_free,
            cl_dl_min: params.cl_dl_min(),
            r_endo_ug_min: params.r_endo_ug_min(),
        }
    }

    fn bound(&self, x3: f64) -> Bound {
        bound_at(self.a, self.cbg_ug_dl, self.kd_ug_dl, x3)
    }

    /// Free cortisol [µg/dL] at total `x3` alone (the equilibrium scan's need: no derivatives).
    fn free(&self, x3: f64) -> f64 {
        saturable_root(self.a, self.cbg_ug_dl, self.kd_ug_dl, x3.max(0.0))
    }

    /// Inflow [µg/min]: secretion s = f3 + w3·C and input, in the volume V, plus r_endo.
    fn inflow_ug_min(&self, f3: f64, x3: f64, u: f64) -> f64 {
        self.v_dl * (f3 + self.w3 * x3 + u) + self.r_endo_ug_min
    }

    /// dC/dt [µg/dL/min] from the model's f3 at x: (inflow − cl·F)/A′(C). With s = Kd + F and
    /// q = a·s² + CBG·Kd, F′ = s²/q ([`bound_at`]), so A′ = (vp·q + (vf − vp)·s²)/q and the rate
    /// takes one division instead of three (the integrator's right-hand side). The product
    /// (inflow − cl·F)·q overflows for total cortisol above about 1e100 µg/dL, where the
    /// integrator then reports a non-finite state.
    pub fn rate(&self, f3: f64, x3: f64, u: f64) -> f64 {
        let free = self.free(x3);
        let s = self.kd_ug_dl + free;
        let s2 = s * s;
        let q = self.a * s2 + self.cbg_ug_dl * self.kd_ug_dl;
        (self.inflow_ug_min(f3, x3, u) - self.cl_dl_min * free) * q
            / (self.vp_dl * q + (self.vf_dl - self.vp_dl) * s2)
    }

    /// The cortisol row of the Jacobian from the model's row `j3` (∂f3/∂x) and f3 at x.
    pub fn jacobian_row(&self, j3: [f64; 3], f3: f64, x3: f64, u: f64) -> [f64; 3] {
        let b = self.bound(x3);
        let (cap, dcap) = capacity_at(self.vp_dl, self.vf_dl, &b);
        let numerator = self.inflow_ug_min(f3, x3, u) - self.cl_dl_min * b.free;
        // ∂s/∂x = j3 + w3·e3.
        [
            self.v_dl * j3[0] / cap,
            self.v_dl * j3[1] / cap,
            (self.v_dl * (j3[2] + self.w3) - self.cl_dl_min * b.d_free) / cap
                - numerator * dcap / (cap * cap),
        ]
    }

    /// ∂(dC/dt)/∂u at total cortisol `x3`: V/A′(C).
    pub fn input_sensitivity(&self, x3: f64) -> f64 {
        let (cap, _) = capacity_at(self.vp_dl, self.vf_dl, &self.bound(x3));
        self.v_dl / cap
    }

    /// The input u' under which the model's own cortisol equation (f3 + u' = 0) balances where
    /// the bound one does with input u: u' = w3·C − (cl_free·F − r_endo)/V + u.
    pub fn equivalent_input(&self, x3: f64, u: f64) -> f64 {
        self.w3 * x3 - (self.cl_dl_min * self.free(x3) - self.r_endo_ug_min) / self.v_dl + u
    }
}

/// Replace the cortisol row of a model Jacobian `j` (at `x`, with f3 the model's cortisol rate)
/// by the binding patient's.
pub(crate) fn bound_jacobian(bc: &BoundCortisol, mut j: Mat3, f3: f64, x: &State, u: f64) -> Mat3 {
    j[CORTISOL] = bc.jacobian_row(j[CORTISOL], f3, x[CORTISOL], u);
    j
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> BindingParams {
        BindingParams::default()
    }

    #[test]
    fn free_and_total_are_inverse_and_the_root_is_accurate_at_every_scale() {
        let b = params();
        for i in 0..200 {
            let total = 1e-3 * 1.08f64.powi(i);
            let free = b.free_nmol_l(total);
            assert!(free > 0.0 && free <= total);
            let back = b.total_nmol_l(free);
            assert!((back - total).abs() <= 1e-12 * total, "{total}: {back}");
        }
        // Without CBG the free fraction is 1/(1 + n_alb) at every level.
        let no_cbg = BindingParams { cbg: 0.0, ..b };
        for total in [1.0, 300.0, 5000.0] {
            assert!((no_cbg.free_fraction(total) - 0.25).abs() < 1e-14);
        }
        assert_eq!(b.free_nmol_l(0.0), 0.0);
        let f0 = b.free_fraction(0.0);
        assert!((b.free_fraction(1e-9) - f0).abs() < 1e-9 * f0);
    }

    #[test]
    fn derivatives_of_free_and_amount_match_finite_differences() {
        let b = params();
        for c in [0.05, 1.0, 8.0, 25.0, 60.0] {
            let h = 1e-5 * c;
            let bd = b.bound(c);
            let fd1 = (b.free_ug_dl(c + h) - b.free_ug_dl(c - h)) / (2.0 * h);
            let fd2 = (b.bound(c + h).d_free - b.bound(c - h).d_free) / (2.0 * h);
            assert!((bd.d_free - fd1).abs() < 1e-7 * fd1, "{c}");
            assert!((bd.d2_free - fd2).abs() < 1e-5 * fd2.abs(), "{c}");
            let (cap, _) = capacity_at(10.0 * b.v_plasma, 10.0 * b.v_free, &bd);
            let fda = (b.amount_ug(c + h) - b.amount_ug(c - h)) / (2.0 * h);
            assert!((cap - fda).abs() < 1e-7 * fda, "{c}");
            let a = b.amount_ug(c);
            assert!((b.total_from_amount_ug(a) - c).abs() < 1e-12 * c);
        }
    }

    #[test]
    fn the_rate_is_the_mass_balance_over_the_amount_s_slope() {
        // dC/dt = (inflow − cl·F)/(dA/dC), the slope of the body's amount by finite differences.
        let p = params();
        let bc = BoundCortisol::new(&p, 0.0058, 400.0);
        for c in [0.01, 1.0, 8.0, 25.0, 60.0, 300.0] {
            for (f3, u) in [(0.01, 0.0), (-0.2, 0.05)] {
                let h = 1e-5 * c;
                let slope = (p.amount_ug(c + h) - p.amount_ug(c - h)) / (2.0 * h);
                let want = (bc.inflow_ug_min(f3, c, u) - bc.cl_dl_min * p.free_ug_dl(c)) / slope;
                let got = bc.rate(f3, c, u);
                assert!(
                    (got - want).abs() <= 1e-8 * want.abs(),
                    "{c}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn a_bound_jacobian_row_matches_finite_differences() {
        let p = params();
        let bc = BoundCortisol::new(&p, 0.0058, 400.0);
        // A model row with secretion s = 0.002·ACTH + 0.001·CRH (f3 = s − w3·C).
        let f3 = |x: &State| 0.001 * x[0] + 0.002 * x[1] - 0.0058 * x[2];
        let rate = |x: &State, u: f64| bc.rate(f3(x), x[2], u);
        for (x, u) in [([2.0, 5.0, 3.0], 0.0), ([0.5, 1.0, 30.0], 0.02)] {
            let row = bc.jacobian_row([0.001, 0.002, -0.0058], f3(&x), x[2], u);
            for c in 0..3 {
                let h = 1e-6 * x[c];
                let (mut xp, mut xm) = (x, x);
                xp[c] += h;
                xm[c] -= h;
                let fd = (rate(&xp, u) - rate(&xm, u)) / (2.0 * h);
                assert!(
                    (row[c] - fd).abs() < 1e-6 * fd.abs().max(1e-9),
                    "{c}: {row:?} {fd}"
                );
            }
            let h = 1e-6;
            let fd = (rate(&x, u + h) - rate(&x, u - h)) / (2.0 * h);
            assert!((bc.input_sensitivity(x[2]) - fd).abs() < 1e-8 * fd);
        }
    }
}

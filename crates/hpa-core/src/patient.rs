//! A patient: an HPA-axis model, the circadian drive and the dose-model parameters, with presets
//! (`normal`, `primary`, `secondary`, `primary-hc`, `secondary-hc`) and parameter overrides by the
//! paper's names.
//!
//! The `-hc` presets are the seed's models with the cortisol kinetics taken from published oral
//! hydrocortisone pharmacokinetics instead of the seed's w3 and hpa's kappa = 1 (docs/facts.md):
//! elimination half-life about 2 h, one-compartment volume about 40 L, F about 0.96, ka about
//! 1.4 /h (Werumeus Buning et al. 2017).
//!
//! Every patient has a [`Kinetics`]: linear (the seed's eq. 3) or cortisol bound to CBG and
//! albumin ([`crate::kinetics`]); [`Preset::default_kinetics`] is the one place that says which
//! a preset starts with. The methods below ([`Patient::rhs_at`], [`Patient::jacobian_at`],
//! [`Patient::cortisol_after_bolus`], …) are the patient's equations under its kinetics; the
//! simulator, the equilibrium and the linearization use them, never the model's own.

use crate::clinic::PatientClinic;
use crate::error::{HpaError, Result, num};
use crate::kinetics::{BoundCortisol, Kinetics, bound_jacobian};
use crate::model::circadian::Circadian;
use crate::model::{Bangsgaard2017, CORTISOL, HpaModel, Mat3, SeedModel, State};
use crate::params::{Domain, ParamSpec, param_struct};

param_struct! {
    /// How an oral dose of hydrocortisone maps to the cortisol equation (see [`crate::dosing`]).
    pub struct DoseParams {
        kappa: "µg/dL per mg", Domain::Positive, "rise of cortisol per mg of hydrocortisone absorbed";
        ka: "1/min", Domain::Positive, "first-order absorption rate from the gut (oral dose model)";
        F: "-", Domain::LeftOpen(0.0, 1.5), "oral bioavailability (oral dose model)";
    }
}

impl Default for DoseParams {
    /// kappa = 1 µg/dL per mg, ka = 0.06 /min (peak about 1 h after a dose), F = 1.
    fn default() -> Self {
        DoseParams {
            kappa: 1.0,
            ka: 0.06,
            F: 1.0,
        }
    }
}

/// Published oral hydrocortisone pharmacokinetics used by the `-hc` presets (docs/facts.md).
pub mod hc_pk {
    /// Elimination half-life of cortisol [min]: about 2 h (1.2–2.1 h reported; 2.1 h in
    /// Werumeus Buning et al. 2017, Hamitouche 2017).
    pub const HALF_LIFE_MIN: f64 = 120.0;
    /// One-compartment volume of distribution of total cortisol [L] (39.82 L, Werumeus Buning
    /// et al. 2017).
    pub const VOLUME_L: f64 = 40.0;
    /// Oral bioavailability (about 0.96; 0.89–1.14 reported).
    pub const BIOAVAILABILITY: f64 = 0.96;
    /// First-order absorption rate [1/h] (1.4 /h, Werumeus Buning et al. 2017).
    pub const KA_PER_H: f64 = 1.4;

    /// Elimination rate w3 = ln 2 / half-life [1/min] = 0.0057762.
    pub fn w3_per_min() -> f64 {
        std::f64::consts::LN_2 / HALF_LIFE_MIN
    }

    /// Rise of plasma cortisol per mg reaching the circulation [µg/dL per mg]:
    /// 1 mg = 1000 µg spread over V L = 10·V dL, i.e. 100 / V = 2.5 for V = 40 L.
    pub fn kappa_ug_dl_per_mg() -> f64 {
        1000.0 / (10.0 * VOLUME_L)
    }

    /// Absorption rate ka [1/min] = 1.4 / 60 = 0.023333.
    pub fn ka_per_min() -> f64 {
        KA_PER_H / 60.0
    }
}

impl DoseParams {
    /// The dose model of published hydrocortisone pharmacokinetics: kappa = 2.5 µg/dL per mg,
    /// ka = 0.02333 /min, F = 0.96 (see [`hc_pk`]).
    pub fn hydrocortisone() -> Self {
        DoseParams {
            kappa: hc_pk::kappa_ug_dl_per_mg(),
            ka: hc_pk::ka_per_min(),
            F: hc_pk::BIOAVAILABILITY,
        }
    }
}

/// The embedded patient presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// Healthy individual (Bangsgaard & Ottesen 2017, subject f).
    Normal,
    /// Primary AI, seed Table 2.
    Primary,
    /// Secondary AI, seed Table 2.
    Secondary,
    /// Primary AI, seed Table 2, with w3, kappa, ka and F from hydrocortisone pharmacokinetics.
    PrimaryHc,
    /// Secondary AI, seed Table 2, with w3, kappa, ka and F from hydrocortisone pharmacokinetics.
    SecondaryHc,
}

impl Preset {
    /// All presets, in display order.
    pub const ALL: [Preset; 5] = [
        Preset::Normal,
        Preset::Primary,
        Preset::Secondary,
        Preset::PrimaryHc,
        Preset::SecondaryHc,
    ];

    /// The name used on the command line and in the API.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Normal => "normal",
            Preset::Primary => "primary",
            Preset::Secondary => "secondary",
            Preset::PrimaryHc => "primary-hc",
            Preset::SecondaryHc => "secondary-hc",
        }
    }

    /// Every preset name, comma-separated (for messages).
    pub fn names() -> String {
        let v: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
        v.join(", ")
    }

    /// The kinetics a patient of this preset starts with: binding (at the population's
    /// constants) for the presets with hydrocortisone's published kinetics (`primary-hc`,
    /// `secondary-hc`), linear for the seed's and the paper's presets (the reproduction's).
    pub fn default_kinetics(self) -> Kinetics {
        match self {
            Preset::PrimaryHc | Preset::SecondaryHc => Kinetics::binding(),
            Preset::Normal | Preset::Primary | Preset::Secondary => Kinetics::Linear,
        }
    }
}

impl std::str::FromStr for Preset {
    type Err = HpaError;
    fn from_str(s: &str) -> Result<Self> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                HpaError::input(
                    "patient",
                    format!("`{s}` is not a preset; expected one of {}", Preset::names()),
                )
            })
    }
}

/// A patient model ready to simulate.
#[derive(Debug, Clone)]
pub struct Patient {
    /// Name of the preset this patient started from.
    pub preset: Preset,
    /// The HPA-axis model.
    pub model: Box<dyn HpaModel>,
    /// The circadian drive C(t).
    pub circadian: Circadian,
    /// Dose-model parameters (under binding kinetics kappa only sets the volume 1000/kappa dL
    /// in which the model's secretion and inputs are counted; see [`crate::kinetics`]).
    pub dose: DoseParams,
    /// How cortisol is distributed and eliminated.
    pub kinetics: Kinetics,
    /// The clinic components drawn for this patient (late doses, the lab's assay; none by
    /// default): applied by the in-silico trial's regimens and samples ([`crate::trial`]).
    pub clinic: PatientClinic,
}

impl Patient {
    /// A patient from a preset with the default circadian and dose parameters.
    pub fn preset(preset: Preset) -> Self {
        let hc = |m: SeedModel| SeedModel {
            w3: hc_pk::w3_per_min(),
            ..m
        };
        let (model, dose): (Box<dyn HpaModel>, DoseParams) = match preset {
            Preset::Normal => (Box::new(Bangsgaard2017::normal()), DoseParams::default()),
            Preset::Primary => (Box::new(SeedModel::primary()), DoseParams::default()),
            Preset::Secondary => (Box::new(SeedModel::secondary()), DoseParams::default()),
            Preset::PrimaryHc => (
                Box::new(hc(SeedModel::primary())),
                DoseParams::hydrocortisone(),
            ),
            Preset::SecondaryHc => (
                Box::new(hc(SeedModel::secondary())),
                DoseParams::hydrocortisone(),
            ),
        };
        Patient {
            preset,
            model,
            circadian: Circadian::default(),
            dose,
            kinetics: preset.default_kinetics(),
            clinic: PatientClinic::default(),
        }
    }

    /// The same patient with `kinetics` (an error if its model cannot carry them).
    pub fn with_kinetics(mut self, kinetics: Kinetics) -> Result<Self> {
        kinetics.check_model(self.model.as_ref())?;
        self.kinetics = kinetics;
        Ok(self)
    }

    /// Override one parameter by its paper name (model, circadian, dose or kinetic parameter).
    /// Under binding kinetics w3 and kappa are not parameters (an error says what replaces them).
    pub fn set_param(&mut self, key: &str, value: f64) -> Result<()> {
        if self.kinetics.replaced(self.model.as_ref()).contains(&key) {
            return Err(HpaError::input(
                format!("parameter `{key}`"),
                "not a parameter of binding kinetics, whose free cortisol is cleared by cl_free \
                 from the volume v_free (the rise per mg follows from the binding); set the \
                 kinetics to linear to use it",
            ));
        }
        if self.model.set(key, value)?
            || self.circadian.set(key, value)?
            || self.dose.set(key, value)?
            || self.kinetics.set(key, value)?
        {
            Ok(())
        } else {
            let valid: Vec<&str> = self.specs().iter().map(|s| s.name).collect();
            Err(HpaError::UnknownParameter {
                key: key.to_string(),
                model: self.preset.name().to_string(),
                valid: valid.join(", "),
            })
        }
    }

    /// Every parameter of the patient: model, then circadian, then dose model, then kinetics
    /// (under binding kinetics without the w3 and kappa they replace).
    pub fn specs(&self) -> Vec<ParamSpec> {
        let replaced = self.kinetics.replaced(self.model.as_ref());
        let mut v = self.model.specs();
        v.extend(self.circadian.specs());
        v.extend(self.dose.specs());
        v.retain(|s| !replaced.contains(&s.name));
        v.extend(self.kinetics.specs());
        v
    }

    /// The parameters changed from the preset (with the same kinetics at their population
    /// values), furthest first (by |log(value / preset value)|), as `name = value (preset p)`,
    /// at most `n`: the likely cause when the model misbehaves.
    pub fn changed_from_preset(&self, n: usize) -> Vec<String> {
        let mut preset = Patient::preset(self.preset);
        preset.kinetics = match self.kinetics {
            Kinetics::Linear => Kinetics::Linear,
            Kinetics::Binding(_) => Kinetics::binding(),
        };
        let base = preset.specs();
        let mut changed: Vec<(f64, String)> = self
            .specs()
            .iter()
            .filter_map(|s| base.iter().find(|b| b.name == s.name).map(|b| (s, b)))
            .filter(|(s, b)| s.value != b.value)
            .map(|(s, b)| {
                let far = (s.value / b.value).abs().ln().abs();
                let far = if far.is_finite() { far } else { f64::INFINITY };
                let (v, p) = (num(s.value), num(b.value));
                (far, format!("{} = {v} (preset {p})", s.name))
            })
            .collect();
        changed.sort_by(|a, b| b.0.total_cmp(&a.0));
        changed.into_iter().take(n).map(|(_, s)| s).collect()
    }

    /// Right-hand side at time `t_min` with cortisol input `u` [µg/dL/min] (seed eqs. 1–3, the
    /// cortisol equation under the patient's kinetics).
    pub fn rhs(&self, t_min: f64, x: &State, u_ug_dl_per_min: f64) -> State {
        self.prepared().rhs(t_min, x, u_ug_dl_per_min)
    }

    /// The binding patient's cortisol equation, if binding.
    fn bound(&self) -> Option<BoundCortisol> {
        let params = self.kinetics.binding_params()?;
        Some(BoundCortisol::new(
            params,
            self.model.cortisol_elimination().map_or(0.0, |(_, w)| w),
            1000.0 / self.dose.kappa,
        ))
    }

    /// The patient with its binding equation derived once ([`Prepared`]): what an integrator
    /// or a scan evaluates many times.
    pub(crate) fn prepared(&self) -> Prepared<'_> {
        Prepared {
            patient: self,
            bound: self.bound(),
        }
    }

    /// Right-hand side at circadian drive `circadian` with input `u` [µg/dL/min]: linear
    /// kinetics add u to the cortisol equation, binding kinetics replace it
    /// ([`crate::kinetics`]).
    pub fn rhs_at(&self, x: &State, circadian: f64, u_ug_dl_per_min: f64) -> State {
        self.prepared().rhs_at(x, circadian, u_ug_dl_per_min)
    }

    /// ∂f/∂x of [`Self::rhs_at`] (row = equation; under binding kinetics it depends on u).
    pub fn jacobian_at(&self, x: &State, circadian: f64, u_ug_dl_per_min: f64) -> Mat3 {
        let j = self.model.jacobian(x, circadian);
        match self.bound() {
            None => j,
            Some(b) => {
                let f3 = self.model.rhs(x, circadian)[CORTISOL];
                bound_jacobian(&b, j, f3, x, u_ug_dl_per_min)
            }
        }
    }

    /// ∂f3/∂u at total cortisol `cortisol_ug_dl`: 1 (linear), V/A′(C) under binding.
    pub fn input_sensitivity(&self, cortisol_ug_dl: f64) -> f64 {
        self.bound()
            .map_or(1.0, |b| b.input_sensitivity(cortisol_ug_dl))
    }

    /// Cortisol [µg/dL] right after a bolus of `dose_mg` reaches the circulation at cortisol
    /// `cortisol_ug_dl`: C + kappa·D (linear), or the total at the body's amount plus D (binding).
    pub fn cortisol_after_bolus(&self, cortisol_ug_dl: f64, dose_mg: f64) -> f64 {
        match self.kinetics.binding_params() {
            None => cortisol_ug_dl + self.dose.kappa * dose_mg,
            Some(b) => b.total_from_amount_ug(b.amount_ug(cortisol_ug_dl) + 1000.0 * dose_mg),
        }
    }

    /// Cortisol [µg/dL] just before a bolus of `dose_mg` that left `after_ug_dl` (the inverse of
    /// [`Self::cortisol_after_bolus`]).
    pub fn cortisol_before_bolus(&self, after_ug_dl: f64, dose_mg: f64) -> f64 {
        match self.kinetics.binding_params() {
            None => after_ug_dl - self.dose.kappa * dose_mg,
            Some(b) => {
                b.total_from_amount_ug((b.amount_ug(after_ug_dl) - 1000.0 * dose_mg).max(0.0))
            }
        }
    }

    /// Rise of cortisol per mg of a small bolus at cortisol `cortisol_ug_dl` [µg/dL per mg]:
    /// kappa (linear), 1000/A′(C) under binding.
    pub fn bolus_gain(&self, cortisol_ug_dl: f64) -> f64 {
        self.dose.kappa * self.input_sensitivity(cortisol_ug_dl)
    }

    /// `[CRH, ACTH]` at which the ACTH and cortisol equations balance for cortisol `x3` and a
    /// constant input `u` (the model's [`HpaModel::balance_at_cortisol`] under the patient's
    /// kinetics).
    pub fn balance_at_cortisol(&self, x3: f64, circadian: f64, u: f64) -> Option<[f64; 2]> {
        self.prepared().balance_at_cortisol(x3, circadian, u)
    }

    /// Free cortisol [µg/dL] at total cortisol `cortisol_ug_dl`, if the kinetics bind it.
    pub fn free_cortisol_ug_dl(&self, cortisol_ug_dl: f64) -> Option<f64> {
        self.kinetics
            .binding_params()
            .map(|b| b.free_ug_dl(cortisol_ug_dl))
    }

    /// The elimination rate [1/min] behind the cortisol half-life: w3 (linear), cl_free/v_free
    /// (binding), if the model has one.
    pub fn elimination_per_min(&self) -> Option<f64> {
        match self.kinetics.binding_params() {
            None => self.model.cortisol_elimination().map(|(_, w)| w),
            Some(b) => Some(b.free_elimination_per_min()),
        }
    }
}

/// A patient with its binding equation derived once ([`Patient::prepared`]); the one
/// implementation of the right-hand side and of the balance behind [`Patient::rhs`],
/// [`Patient::rhs_at`] and [`Patient::balance_at_cortisol`].
pub(crate) struct Prepared<'a> {
    patient: &'a Patient,
    bound: Option<BoundCortisol>,
}

impl Prepared<'_> {
    /// [`Patient::rhs`].
    pub fn rhs(&self, t_min: f64, x: &State, u_ug_dl_per_min: f64) -> State {
        self.rhs_at(x, self.patient.circadian.value(t_min), u_ug_dl_per_min)
    }

    /// [`Patient::rhs_at`].
    pub fn rhs_at(&self, x: &State, circadian: f64, u_ug_dl_per_min: f64) -> State {
        let mut f = self.patient.model.rhs(x, circadian);
        match &self.bound {
            None => f[CORTISOL] += u_ug_dl_per_min,
            Some(b) => f[CORTISOL] = b.rate(f[CORTISOL], x[CORTISOL], u_ug_dl_per_min),
        }
        f
    }

    /// [`Patient::balance_at_cortisol`].
    pub fn balance_at_cortisol(&self, x3: f64, circadian: f64, u: f64) -> Option<[f64; 2]> {
        let u_model = self.bound.as_ref().map_or(u, |b| b.equivalent_input(x3, u));
        self.patient
            .model
            .balance_at_cortisol(x3, circadian, u_model)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_key_names_the_key_and_lists_valid_ones() {
        let mut p = Patient::preset(Preset::Primary);
        let e = p.set_param("k9", 1.0).unwrap_err().to_string();
        assert!(
            e.contains("`k9`") && e.contains("k0") && e.contains("delta") && e.contains("kappa"),
            "{e}"
        );
        p.set_param("delta", 90.0).unwrap();
        p.set_param("kappa", 0.5).unwrap();
        assert_eq!(p.circadian.delta, 90.0);
        assert_eq!(p.dose.kappa, 0.5);
        assert!(p.set_param("F", 0.0).is_err());
        assert!(p.set_param("Nc", f64::INFINITY).is_err());
    }

    #[test]
    fn hc_presets_carry_the_published_kinetics() {
        for (hc, seed) in [
            (Preset::PrimaryHc, Preset::Primary),
            (Preset::SecondaryHc, Preset::Secondary),
        ] {
            // Binding by default; the seed's presets stay linear.
            assert_eq!(Patient::preset(hc).kinetics, Kinetics::binding());
            assert_eq!(Patient::preset(seed).kinetics, Kinetics::Linear);
            let a = Patient::preset(hc).with_kinetics(Kinetics::Linear).unwrap();
            let b = Patient::preset(seed);
            assert_eq!(hc.name().parse::<Preset>().unwrap(), hc);
            for (sa, sb) in a.specs().iter().zip(b.specs()) {
                let expected = match sa.name {
                    // Half-life 120 min: exp(-w3·120) = 1/2.
                    "w3" => {
                        assert!(((-sa.value * 120.0).exp() - 0.5).abs() < 1e-12);
                        continue;
                    }
                    // 1 mg in 40 L (400 dL) = 1000 µg / 400 dL.
                    "kappa" => 2.5,
                    "ka" => 1.4 / 60.0,
                    "F" => 0.96,
                    _ => sb.value,
                };
                assert!((sa.value - expected).abs() < 1e-12, "{}", sa.name);
            }
        }
    }

    #[test]
    fn binding_kinetics_replace_w3_and_kappa_by_their_own_parameters() {
        let linear = Patient::preset(Preset::PrimaryHc)
            .with_kinetics(Kinetics::Linear)
            .unwrap();
        let mut p = linear.clone().with_kinetics(Kinetics::binding()).unwrap();
        let names: Vec<&str> = p.specs().iter().map(|s| s.name).collect();
        for n in [
            "cbg", "kd_cbg", "n_alb", "v_plasma", "v_free", "cl_free", "r_endo", "ka", "F",
        ] {
            assert!(names.contains(&n), "{n}: {names:?}");
        }
        assert!(!names.contains(&"w3") && !names.contains(&"kappa"));
        assert_eq!(names.len(), linear.specs().len() - 2 + 7);
        for key in ["w3", "kappa"] {
            let e = p.set_param(key, 1.0).unwrap_err().to_string();
            assert!(e.contains(key) && e.contains("cl_free"), "{e}");
        }
        p.set_param("cbg", 1000.0).unwrap();
        assert!(p.set_param("cbg", -1.0).is_err());
        assert_eq!(
            p.changed_from_preset(5),
            vec!["cbg = 1000 (preset 800)".to_string()]
        );
        // The model's w3 and the dose's kappa are kept (kappa sets the 40-L volume of inputs).
        assert_eq!(p.dose.kappa, 2.5);
        assert!(linear.free_cortisol_ug_dl(10.0).is_none());
        assert!(p.free_cortisol_ug_dl(10.0).unwrap() < 1.0);
    }

    #[test]
    fn preset_names_parse() {
        assert_eq!("secondary".parse::<Preset>().unwrap(), Preset::Secondary);
        assert!(
            "tertiary"
                .parse::<Preset>()
                .unwrap_err()
                .to_string()
                .contains("tertiary")
        );
    }
}

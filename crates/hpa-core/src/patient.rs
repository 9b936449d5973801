//! A patient: an HPA-axis model, the circadian drive and the dose-model parameters, with presets
//! (`normal`, `primary`, `secondary`, `primary-hc`, `secondary-hc`) and parameter overrides by the
//! paper's names.
//!
//! The `-hc` presets are the seed's models with the cortisol kinetics taken from published oral
//! hydrocortisone pharmacokinetics instead of the seed's w3 and hpa's kappa = 1 (docs/facts.md):
//! elimination half-life about 2 h, one-compartment volume about 40 L, F about 0.96, ka about
//! 1.4 /h (Werumeus Buning et al. 2017).

use crate::error::{HpaError, Result, num};
use crate::model::circadian::Circadian;
use crate::model::{Bangsgaard2017, HpaModel, SeedModel, State};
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
    /// Dose-model parameters.
    pub dose: DoseParams,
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
        }
    }

    /// Override one parameter by its paper name (model, circadian or dose parameter).
    pub fn set_param(&mut self, key: &str, value: f64) -> Result<()> {
        if self.model.set(key, value)?
            || self.circadian.set(key, value)?
            || self.dose.set(key, value)?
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

    /// Every parameter of the patient: model, then circadian, then dose model.
    pub fn specs(&self) -> Vec<ParamSpec> {
        let mut v = self.model.specs();
        v.extend(self.circadian.specs());
        v.extend(self.dose.specs());
        v
    }

    /// The parameters changed from the preset, furthest first (by |log(value / preset value)|),
    /// as `name = value (preset p)`, at most `n`: the likely cause when the model misbehaves.
    pub fn changed_from_preset(&self, n: usize) -> Vec<String> {
        let base = Patient::preset(self.preset).specs();
        let mut changed: Vec<(f64, String)> = self
            .specs()
            .iter()
            .zip(&base)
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

    /// Right-hand side at time `t_min` with cortisol input `u` [µg/dL/min] (seed eqs. 1–3).
    pub fn rhs(&self, t_min: f64, x: &State, u_ug_dl_per_min: f64) -> State {
        let mut f = self.model.rhs(x, self.circadian.value(t_min));
        f[crate::model::CORTISOL] += u_ug_dl_per_min;
        f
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
            let (a, b) = (Patient::preset(hc), Patient::preset(seed));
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

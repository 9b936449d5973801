//! A patient: an HPA-axis model, the circadian drive and the dose-model parameters, with presets
//! (`normal`, `primary`, `secondary`) and parameter overrides by the paper's names.

use crate::error::{HpaError, Result};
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

/// The embedded patient presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// Healthy individual (Bangsgaard & Ottesen 2017, subject f).
    Normal,
    /// Primary AI, seed Table 2.
    Primary,
    /// Secondary AI, seed Table 2.
    Secondary,
}

impl Preset {
    /// All presets, in display order.
    pub const ALL: [Preset; 3] = [Preset::Normal, Preset::Primary, Preset::Secondary];

    /// The name used on the command line and in the API.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Normal => "normal",
            Preset::Primary => "primary",
            Preset::Secondary => "secondary",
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
                    format!("`{s}` is not a preset; expected normal, primary or secondary"),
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
        let model: Box<dyn HpaModel> = match preset {
            Preset::Normal => Box::new(Bangsgaard2017::normal()),
            Preset::Primary => Box::new(SeedModel::primary()),
            Preset::Secondary => Box::new(SeedModel::secondary()),
        };
        Patient {
            preset,
            model,
            circadian: Circadian::default(),
            dose: DoseParams::default(),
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

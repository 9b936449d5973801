//! A patient from a preset, its cortisol kinetics (linear or binding, with the patient's CBG)
//! and parameter overrides by the paper's names, and the dose model a preset is simulated with
//! unless a request says otherwise.

use hpa_core::dosing::DoseModel;
use hpa_core::kinetics::Kinetics;
use hpa_core::patient::{Patient, Preset};
use hpa_core::{HpaError, Setting, num};

use super::error::{Error, Field, Result};
use crate::io::trace::ParamsFile;

/// A preset, its kinetics and CBG, its overrides, in the order given, and the parameter file
/// they came from (its path and SHA-256, recorded in a plan's summary).
#[derive(Debug, Clone, PartialEq)]
pub struct PatientSpec {
    pub preset: Preset,
    /// `None`: the preset's ([`Preset::default_kinetics`]: binding for the `-hc` presets).
    pub kinetics: Option<KineticsKind>,
    /// The patient's CBG binding capacity [nmol/L] (binding kinetics only); `None`: the
    /// population's.
    pub cbg_nmol_l: Option<f64>,
    pub overrides: Vec<(String, f64)>,
    pub params_file: Option<ParamsFile>,
}

/// The kinetics a request names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KineticsKind {
    /// The seed's linear cortisol equation.
    Linear,
    /// Cortisol bound to CBG and albumin, free cortisol cleared (the population's constants).
    Binding,
}

impl KineticsKind {
    /// The name used on the command line, in the API and in outputs.
    pub fn name(self) -> &'static str {
        match self {
            KineticsKind::Linear => "linear",
            KineticsKind::Binding => "binding",
        }
    }

    /// The kind of `kinetics`.
    pub fn of(kinetics: &Kinetics) -> Self {
        match kinetics {
            Kinetics::Linear => KineticsKind::Linear,
            Kinetics::Binding(_) => KineticsKind::Binding,
        }
    }

    /// These kinetics at the population's constants.
    pub fn kinetics(self) -> Kinetics {
        match self {
            KineticsKind::Linear => Kinetics::Linear,
            KineticsKind::Binding => Kinetics::binding(),
        }
    }
}

/// Parse a kinetics name (`linear`, `binding`).
pub fn parse_kinetics(name: &str) -> Result<KineticsKind> {
    match name.trim() {
        "linear" => Ok(KineticsKind::Linear),
        "binding" => Ok(KineticsKind::Binding),
        other => Err(Error::setting(
            Field::Kinetics,
            format!("`{other}` is not a kinetics; expected linear or binding"),
        )),
    }
}

/// Largest CBG binding capacity accepted [nmol/L]: four times the population's 800 (oral
/// oestrogen and pregnancy raise CBG about two- to threefold).
pub const MAX_CBG_NMOL_L: f64 = 4000.0;

/// Parse a preset name (`normal`, `primary`, `secondary`, `primary-hc`, `secondary-hc`).
pub fn parse_preset(name: &str) -> Result<Preset> {
    name.trim()
        .parse::<Preset>()
        .map_err(|e| Error::at(Field::Patient, e.at(Setting::Patient)))
}

/// The dose model of a preset when a request names none: `oral` for the presets with
/// hydrocortisone's published kinetics (`primary-hc`, `secondary-hc`: absorbed from the gut
/// with ka 1.4 /h and F 0.96, the tablets they were fitted to), `bolus` for the paper's presets
/// (the seed's u as an impulse). The one place every workflow and every edge takes it from.
pub fn default_dose_model(preset: Preset) -> DoseModel {
    match preset {
        Preset::PrimaryHc | Preset::SecondaryHc => DoseModel::Oral,
        Preset::Normal | Preset::Primary | Preset::Secondary => DoseModel::Bolus,
    }
}

impl PatientSpec {
    /// The preset without overrides.
    pub fn new(preset: Preset) -> Self {
        PatientSpec {
            preset,
            kinetics: None,
            cbg_nmol_l: None,
            overrides: Vec::new(),
            params_file: None,
        }
    }

    /// The preset with `overrides`.
    pub fn with(preset: Preset, overrides: Vec<(String, f64)>) -> Self {
        PatientSpec {
            overrides,
            ..PatientSpec::new(preset)
        }
    }

    /// The kinetics of the patient: as requested, or the preset's.
    pub fn kinetics_kind(&self) -> KineticsKind {
        self.kinetics
            .unwrap_or_else(|| KineticsKind::of(&self.preset.default_kinetics()))
    }

    /// The patient: the preset under its kinetics, with its CBG, then every override checked
    /// against its domain.
    pub fn build(&self) -> Result<Patient> {
        let mut p = Patient::preset(self.preset);
        if let Some(k) = self.kinetics {
            p = p
                .with_kinetics(k.kinetics())
                .map_err(|e| Error::at(Field::Kinetics, e))?;
        }
        if let Some(cbg) = self.cbg_nmol_l {
            if self.overrides.iter().any(|(k, _)| k == "cbg") {
                return Err(Error::setting(
                    Field::CbgNmolL,
                    format!(
                        "{}: CBG is also given as `cbg` among the parameters; give it once",
                        num(cbg)
                    ),
                ));
            }
            self.set_cbg(&mut p, cbg)?;
        }
        for (k, v) in &self.overrides {
            p.set_param(k, *v).map_err(Error::from)?;
        }
        Ok(p)
    }

    /// Set the patient's CBG: a binding patient's, within 0–[`MAX_CBG_NMOL_L`] nmol/L.
    fn set_cbg(&self, p: &mut Patient, cbg: f64) -> Result<()> {
        if p.kinetics.binding_params().is_none() {
            return Err(Error::setting(
                Field::CbgNmolL,
                format!(
                    "{}: CBG is a parameter of binding kinetics; this patient's kinetics are \
                     linear (give the kinetics as binding, or leave CBG out)",
                    num(cbg)
                ),
            ));
        }
        if !(cbg.is_finite() && (0.0..=MAX_CBG_NMOL_L).contains(&cbg)) {
            return Err(Error::setting(
                Field::CbgNmolL,
                format!(
                    "{}: expected a CBG binding capacity from 0 to {MAX_CBG_NMOL_L} nmol/L \
                     (population 800)",
                    num(cbg)
                ),
            ));
        }
        p.set_param("cbg", cbg).map_err(Error::from)
    }

    /// `dose_model`, or the preset's default.
    pub fn dose_model(&self, dose_model: Option<DoseModel>) -> DoseModel {
        dose_model.unwrap_or(default_dose_model(self.preset))
    }

    /// A library error of a computation on this patient: a numerical failure names the
    /// override likeliest to blame.
    pub fn explain(&self, e: HpaError) -> Error {
        self.blame(Error::from(e))
    }

    /// An application error with a numerical failure's hint set.
    pub fn blame(&self, e: Error) -> Error {
        e.with_hint(self.furthest_override())
    }

    /// The override furthest (by ratio) from its preset value, as `` `Nc` = 1e300 (preset
    /// 0.5217) ``: the likely cause when the numerics fail on this patient.
    pub fn furthest_override(&self) -> Option<String> {
        let preset = Patient::preset(self.preset)
            .with_kinetics(self.kinetics_kind().kinetics())
            .map_or_else(|_| Patient::preset(self.preset).specs(), |p| p.specs());
        let distance = |v: f64, p: f64| -> f64 {
            if v > 0.0 && p > 0.0 {
                (v / p).ln().abs()
            } else {
                (v - p).abs()
            }
        };
        self.overrides
            .iter()
            .filter_map(|(k, v)| {
                let p = preset.iter().find(|s| s.name == k)?.value;
                Some((distance(*v, p), k, *v, p))
            })
            .filter(|(d, ..)| *d > 0.0)
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, k, v, p)| format!("`{k}` = {} (preset {})", num(v), num(p)))
    }
}

/// The equilibrium of the circadian-averaged, untreated patient (`hpa equilibrium --json`,
/// `Patient.equilibrium()`): state, circadian mean, Jacobian (row = equation), eigenvalues,
/// residual and the number of positive roots found.
pub fn equilibrium_json(patient: &Patient) -> hpa_core::Result<serde_json::Value> {
    use hpa_core::design::equilibrium::{eigenvalues, equilibrium};
    let eq = equilibrium(patient)?;
    let ev: Vec<_> = eigenvalues(&eq.jacobian)?
        .into_iter()
        .map(|(re, im)| serde_json::json!({"re": re, "im": im}))
        .collect();
    Ok(serde_json::json!({
        "patient": patient.preset.name(),
        "state": {"crh": eq.state[0], "acth": eq.state[1], "cortisol": eq.state[2]},
        "circadian_mean": eq.circadian_mean,
        "jacobian": eq.jacobian,
        "eigenvalues": ev,
        "residual": eq.residual,
        "positive_roots_found": eq.roots_found,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_furthest_override_is_named_with_its_preset_value() {
        let spec = PatientSpec::with(
            Preset::Primary,
            vec![
                ("k0".into(), 40.0),
                ("Nc".into(), 1e300),
                ("kappa".into(), 0.5),
            ],
        );
        assert_eq!(
            spec.furthest_override().unwrap(),
            "`Nc` = 1e300 (preset 0.5217)"
        );
        assert!(
            PatientSpec::new(Preset::Primary)
                .furthest_override()
                .is_none()
        );
        let e = parse_preset("tertiary").unwrap_err();
        assert!(matches!(
            e,
            Error::Setting {
                field: Field::Patient,
                ..
            }
        ));
        assert_eq!(default_dose_model(Preset::PrimaryHc), DoseModel::Oral);
        assert_eq!(default_dose_model(Preset::Secondary), DoseModel::Bolus);
    }
}

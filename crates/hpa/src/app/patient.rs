//! A patient from a preset and parameter overrides by the paper's names.

use hpa_core::patient::{Patient, Preset};
use hpa_core::{HpaError, Result, Setting, num};

/// A preset and its overrides, in the order given.
#[derive(Debug, Clone, PartialEq)]
pub struct PatientSpec {
    pub preset: Preset,
    pub overrides: Vec<(String, f64)>,
}

/// Parse a preset name (`normal`, `primary`, `secondary`).
pub fn parse_preset(name: &str) -> Result<Preset> {
    name.trim()
        .parse::<Preset>()
        .map_err(|e| e.at(Setting::Patient))
}

impl PatientSpec {
    /// The preset without overrides.
    pub fn new(preset: Preset) -> Self {
        PatientSpec {
            preset,
            overrides: Vec::new(),
        }
    }

    /// The patient, every override checked against its domain.
    pub fn build(&self) -> Result<Patient> {
        let mut p = Patient::preset(self.preset);
        for (k, v) in &self.overrides {
            p.set_param(k, *v)?;
        }
        Ok(p)
    }

    /// The override furthest (by ratio) from its preset value, as `` `Nc` = 1e300 (preset
    /// 0.5217) ``: the likely cause when the numerics fail on this patient.
    pub fn furthest_override(&self) -> Option<String> {
        let preset = Patient::preset(self.preset).specs();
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

/// A numerical failure on `spec`'s patient, with the override most likely to blame.
pub fn blame(spec: &PatientSpec, e: HpaError) -> HpaError {
    match (e, spec.furthest_override()) {
        (HpaError::Numerical { method, detail }, Some(hint)) => HpaError::Numerical {
            method,
            detail: format!(
                "{detail}; of the changed parameters, {hint} is furthest from its preset"
            ),
        },
        (e, _) => e,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_furthest_override_is_named_with_its_preset_value() {
        let spec = PatientSpec {
            preset: Preset::Primary,
            overrides: vec![
                ("k0".into(), 40.0),
                ("Nc".into(), 1e300),
                ("kappa".into(), 0.5),
            ],
        };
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
            HpaError::InvalidSetting {
                setting: Setting::Patient,
                ..
            }
        ));
    }
}

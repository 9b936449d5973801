//! What a cortisol sample measures: serum total cortisol (every serum assay), serum free cortisol
//! (equilibrium dialysis, ultrafiltration) or salivary cortisol, which follows free cortisol.
//!
//! Saliva: salivary cortisol is directly proportional to serum free cortisol and equilibrates
//! with it within 5 minutes (Vining et al. 1983, Ann Clin Biochem 20:329, in normal subjects,
//! patients with adrenal insufficiency and women with raised CBG), so hpa reads saliva as free
//! cortisol times [`SALIVA_PER_FREE`] = 1. The salivary glands' 11β-HSD2 turns part of it into
//! cortisone, most at low levels, and a tablet taken in the hour before contaminates saliva
//! (Blair et al. 2017, Curr Opin Endocrinol Diabetes Obes 24:161): such samples do not follow
//! the model.

use crate::error::{HpaError, Result};
use crate::kinetics::NMOL_L_PER_UG_DL;
use crate::patient::Patient;

/// Salivary over serum free cortisol (Vining et al. 1983: directly proportional; 1).
pub const SALIVA_PER_FREE: f64 = 1.0;

/// What a measured cortisol value is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MeasurementKind {
    /// Serum (plasma) total cortisol: bound plus free, what a serum assay reports.
    #[default]
    SerumTotal,
    /// Serum free cortisol.
    SerumFree,
    /// Salivary cortisol (free cortisol × [`SALIVA_PER_FREE`]).
    Saliva,
}

impl MeasurementKind {
    /// The name used in outputs.
    pub fn name(self) -> &'static str {
        match self {
            MeasurementKind::SerumTotal => "serum total",
            MeasurementKind::SerumFree => "serum free",
            MeasurementKind::Saliva => "saliva",
        }
    }

    /// Whether the kind needs free cortisol, hence binding kinetics.
    pub fn needs_binding(self) -> bool {
        self != MeasurementKind::SerumTotal
    }

    /// What a sample of this kind reads [µg/dL] from `patient` at total cortisol
    /// `cortisol_ug_dl`; an error for free or salivary cortisol of a patient with linear
    /// kinetics (they have no free cortisol).
    pub fn of(self, patient: &Patient, cortisol_ug_dl: f64) -> Result<f64> {
        if self == MeasurementKind::SerumTotal {
            return Ok(cortisol_ug_dl);
        }
        let free = patient.free_cortisol_ug_dl(cortisol_ug_dl).ok_or_else(|| {
            HpaError::input(
                "measurements",
                format!(
                    "{} cortisol needs a patient with binding kinetics (free cortisol); this \
                     patient's kinetics are {}",
                    self.name(),
                    patient.kinetics.name()
                ),
            )
        })?;
        Ok(match self {
            MeasurementKind::Saliva => SALIVA_PER_FREE * free,
            _ => free,
        })
    }
}

impl MeasurementKind {
    /// The total cortisol [µg/dL] at which a sample of this kind from `patient` reads
    /// `value_ug_dl` (the inverse of [`Self::of`]); an error for free or salivary cortisol of a
    /// patient with linear kinetics.
    pub fn total_of(self, patient: &Patient, value_ug_dl: f64) -> Result<f64> {
        if self == MeasurementKind::SerumTotal {
            return Ok(value_ug_dl);
        }
        let Some(b) = patient.kinetics.binding_params() else {
            // The error of a free or salivary sample of a linear patient.
            return self.of(patient, value_ug_dl);
        };
        let free = match self {
            MeasurementKind::Saliva => value_ug_dl / SALIVA_PER_FREE,
            _ => value_ug_dl,
        };
        Ok(b.total_nmol_l(free * NMOL_L_PER_UG_DL) / NMOL_L_PER_UG_DL)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinetics::Kinetics;
    use crate::patient::Preset;

    #[test]
    fn kinds_read_total_free_and_saliva_and_linear_patients_have_no_free_cortisol() {
        let linear = Patient::preset(Preset::PrimaryHc)
            .with_kinetics(Kinetics::Linear)
            .unwrap();
        let bound = linear.clone().with_kinetics(Kinetics::binding()).unwrap();
        assert_eq!(MeasurementKind::SerumTotal.of(&linear, 12.0).unwrap(), 12.0);
        let e = MeasurementKind::Saliva
            .of(&linear, 12.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("binding") && e.contains("saliva"), "{e}");
        let free = MeasurementKind::SerumFree.of(&bound, 12.0).unwrap();
        assert_eq!(free, bound.free_cortisol_ug_dl(12.0).unwrap());
        assert_eq!(MeasurementKind::Saliva.of(&bound, 12.0).unwrap(), free);
        // The inverse: the total whose free (or salivary) cortisol is `free`, and linear
        // patients refused.
        for kind in [MeasurementKind::SerumFree, MeasurementKind::Saliva] {
            assert!((kind.total_of(&bound, free).unwrap() - 12.0).abs() < 1e-9);
            assert!(kind.total_of(&linear, free).is_err());
        }
        assert_eq!(
            MeasurementKind::SerumTotal.total_of(&linear, 7.0).unwrap(),
            7.0
        );
        // 12 µg/dL = 331 nmol/L total: about 7 % free.
        assert!(free > 0.05 * 12.0 && free < 0.09 * 12.0, "{free}");
    }
}

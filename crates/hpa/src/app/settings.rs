//! The MPC settings: a preset with a request's overrides, checked against the library's
//! domains and an edge's own bounds, and one serde view of the settings that ran.

use hpa_core::control::{ControllerPreset, ControllerSettings, Quantize, Scenario};
use hpa_core::dosing::{DoseModel, format_clock};
use hpa_core::num;
use serde::Serialize;

use super::clinical::{ClinicalInput, ClinicalView};
use super::error::{Error, Field, Result};

/// The controller settings a request may override (`None` = the preset's). Clock times are
/// minutes after midnight.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ControllerInput {
    /// `clinical` when `None` ([`DEFAULT_PRESET`]).
    pub preset: Option<ControllerPreset>,
    pub ts_min: Option<f64>,
    /// Prediction horizon Np [samples].
    pub horizon: Option<usize>,
    /// Control horizon Nc [free dosing opportunities].
    pub control_horizon: Option<usize>,
    pub quantize: Option<Quantize>,
    pub dose_step_mg: Option<f64>,
    pub max_dose_mg: Option<f64>,
    pub daily_max_mg: Option<f64>,
    pub daily_min_mg: Option<f64>,
    /// Dosing clock times [min after midnight], any order.
    pub dose_times_min: Option<Vec<f64>>,
    /// `None`: the patient preset's default ([`super::patient::default_dose_model`]).
    pub dose_model: Option<DoseModel>,
    /// Weight on the squared output error [1/(µg/dL)²].
    pub w_y: Option<f64>,
    /// Weight on the squared dose [1/mg²].
    pub w_u: Option<f64>,
    /// The clinical preset's hard stops and objective settings.
    pub clinical: ClinicalInput,
}

/// The controller of a plan, `next` and the page when a request names none: the clinical
/// design (docs/clinical.md). `paper` and `recommended` reproduce the seed paper.
pub const DEFAULT_PRESET: ControllerPreset = ControllerPreset::Clinical;

/// How a simulated closed loop measures its patient (`None` = the paper's: every sample, no
/// noise, seed 1).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScenarioInput {
    /// Measurement clock times [min after midnight].
    pub measure_times_min: Option<Vec<f64>>,
    /// Assay noise [µg/dL, standard deviation].
    pub noise_sd_ug_dl: Option<f64>,
    /// Seed of the assay noise (and of a plan's posterior draws).
    pub seed: Option<u64>,
}

/// An edge's own, tighter bounds (the web page's menus); `None` = the library's domain.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Bounds {
    /// Longest run [days]; `None`: the workflow's own maximum.
    pub max_days: Option<u32>,
    /// Output sampling from..to [min].
    pub sample_min: Option<(f64, f64)>,
    /// The dose steps offered [mg].
    pub dose_steps_mg: Option<&'static [f64]>,
    /// Largest per-dose maximum [mg].
    pub max_dose_mg: Option<f64>,
    /// Largest daily maximum [mg].
    pub daily_max_mg: Option<f64>,
    /// Sample times from..to [min].
    pub ts_min: Option<(f64, f64)>,
    /// Longest prediction horizon [min].
    pub max_horizon_min: Option<f64>,
    pub max_control_horizon: Option<usize>,
    pub max_dose_times: Option<usize>,
    /// Cap on the nodes of one `exact` search.
    pub max_exact_nodes: Option<usize>,
}

impl Bounds {
    /// The longest run: the edge's bound, within the workflow's `max_days`.
    pub fn days(&self, max_days: u32) -> u32 {
        self.max_days.map_or(max_days, |m| m.min(max_days))
    }
}

fn within(field: Field, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(Error::setting(
            field,
            format!(
                "{}{unit}; expected {} to {}{unit}",
                num(v),
                num(lo),
                num(hi)
            ),
        ))
    }
}

impl ControllerInput {
    /// The controller: the preset with every override applied (`default_dose_model` when the
    /// request names none), dosing times sorted, checked.
    pub fn config(
        &self,
        default_dose_model: DoseModel,
        bounds: &Bounds,
    ) -> Result<ControllerSettings> {
        let mut c = self.preset.unwrap_or(DEFAULT_PRESET).settings();
        self.clinical.apply(&mut c)?;
        self.refuse_qp_settings(&c)?;
        self.apply_timing(&mut c, bounds)?;
        if let Some(q) = self.quantize {
            c.quantize = q;
        }
        self.apply_limits(&mut c, bounds)?;
        if let Some(t) = &self.dose_times_min {
            if let Some(max) = bounds.max_dose_times
                && (t.is_empty() || t.len() > max)
            {
                return Err(Error::setting(
                    Field::DoseTimes,
                    format!("{} times; expected 1 to {max} clock times", t.len()),
                ));
            }
            c.dose_times_min = t.clone();
        }
        c.dose_times_min.sort_by(f64::total_cmp);
        c.dose_model = self.dose_model.unwrap_or(default_dose_model);
        if let Some(v) = self.w_y {
            c.w_y = v;
        }
        if let Some(v) = self.w_u {
            c.w_u = v;
        }
        if let Some(n) = bounds.max_exact_nodes {
            c.max_exact_nodes = c.max_exact_nodes.min(n);
        }
        c.validate()?;
        Ok(c)
    }

    /// The QP designs' horizons and weights, refused for the clinical design (which plans whole
    /// days of whole dose steps and would ignore them).
    fn refuse_qp_settings(&self, c: &ControllerSettings) -> Result<()> {
        if c.clinical.is_none() {
            return Ok(());
        }
        let given = [
            (self.horizon.is_some(), Field::Horizon),
            (self.control_horizon.is_some(), Field::ControlHorizon),
            (self.w_y.is_some(), Field::WY),
            (self.w_u.is_some(), Field::WU),
        ];
        match given.into_iter().find_map(|(g, f)| g.then_some(f)) {
            Some(f) => Err(Error::setting(
                f,
                "a setting of the QP presets (recommended, paper); the clinical design plans \
                 whole days of whole dose steps and has no horizon or weights (choose preset \
                 recommended, or leave it out)",
            )),
            None => Ok(()),
        }
    }

    /// Ts and the horizons.
    fn apply_timing(&self, c: &mut ControllerSettings, bounds: &Bounds) -> Result<()> {
        if let Some(v) = self.ts_min {
            if let Some((lo, hi)) = bounds.ts_min {
                within(Field::TsMin, v, lo, hi, " min")?;
            }
            c.ts_min = v;
        }
        if let Some(v) = self.horizon {
            c.horizon = v;
        }
        if let Some(max) = bounds.max_horizon_min
            && (c.horizon == 0 || c.horizon as f64 * c.ts_min > max)
        {
            return Err(Error::setting(
                Field::Horizon,
                format!(
                    "{} samples of {} min; expected 1 to {} samples (at most {} days)",
                    c.horizon,
                    c.ts_min,
                    (max / c.ts_min) as usize,
                    max / 1440.0
                ),
            ));
        }
        if let Some(v) = self.control_horizon {
            if let Some(max) = bounds.max_control_horizon
                && (v == 0 || v > max)
            {
                return Err(Error::setting(
                    Field::ControlHorizon,
                    format!("{v}; expected 1 to {max} free doses"),
                ));
            }
            c.control_horizon = v;
        }
        Ok(())
    }

    /// The dose step and the per-dose and daily limits.
    fn apply_limits(&self, c: &mut ControllerSettings, bounds: &Bounds) -> Result<()> {
        if let Some(v) = self.dose_step_mg {
            if let Some(steps) = bounds.dose_steps_mg
                && !steps.contains(&v)
            {
                let list: Vec<String> = steps.iter().map(|s| num(*s)).collect();
                return Err(Error::setting(
                    Field::DoseStepMg,
                    format!("{} mg; expected one of {} mg", num(v), list.join(", ")),
                ));
            }
            c.dose_step_mg = v;
        }
        let bounded = |field, v: f64, max: Option<f64>| match max {
            Some(max) => within(field, v, 0.0, max, " mg"),
            None => Ok(v),
        };
        if let Some(v) = self.max_dose_mg {
            c.max_dose_mg = bounded(Field::MaxDoseMg, v, bounds.max_dose_mg)?;
        }
        if let Some(v) = self.daily_max_mg {
            c.daily_max_mg = bounded(Field::DailyMaxMg, v, bounds.daily_max_mg)?;
        }
        if let Some(v) = self.daily_min_mg {
            c.daily_min_mg = bounded(Field::DailyMinMg, v, bounds.daily_max_mg)?;
        }
        Ok(())
    }
}

impl ScenarioInput {
    /// The simulated scenario of `days` days from the untreated equilibrium, measured at the
    /// given times with the given assay noise, checked against the controller's sample time.
    pub fn scenario(&self, days: u32, ts_min: f64) -> Result<Scenario> {
        let mut s = Scenario::paper(days);
        s.measurement_times_min = self.measure_times_min.clone();
        if let Some(v) = self.noise_sd_ug_dl {
            s.assay_noise_sd_ug_dl = v;
        }
        if let Some(v) = self.seed {
            s.noise_seed = v;
        }
        s.validate(ts_min)?;
        Ok(s)
    }
}

/// The controller settings every front end reports, under the same JSON keys.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ControllerView {
    pub ts_min: f64,
    pub horizon: usize,
    pub control_horizon: usize,
    pub quantize: &'static str,
    pub dose_step_mg: f64,
    pub max_dose_mg: f64,
    pub daily_max_mg: f64,
    pub daily_min_mg: f64,
    pub dose_times: Vec<String>,
    pub dose_model: &'static str,
    /// The clinical preset's hard stops and settings (absent for the other presets).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clinical: Option<ClinicalView>,
}

impl From<&ControllerSettings> for ControllerView {
    fn from(c: &ControllerSettings) -> Self {
        ControllerView {
            ts_min: c.ts_min,
            horizon: c.horizon,
            control_horizon: c.control_horizon,
            quantize: c.quantize.name(),
            dose_step_mg: c.dose_step_mg,
            max_dose_mg: c.max_dose_mg,
            daily_max_mg: c.daily_max_mg,
            daily_min_mg: c.daily_min_mg,
            dose_times: c.dose_times_min.iter().map(|t| format_clock(*t)).collect(),
            dose_model: c.dose_model.name(),
            clinical: ClinicalView::of(c),
        }
    }
}

/// Every setting of a run (`hpa mpc`'s `summary.json` `config`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SettingsView {
    #[serde(flatten)]
    pub controller: ControllerView,
    pub w_y: f64,
    pub w_u: f64,
    pub operating_point: &'static str,
    pub affine_term: bool,
    pub circadian_feedforward: bool,
    pub measure_times: Option<Vec<String>>,
    pub noise_sd_ug_dl: f64,
    pub seed: u64,
}

impl SettingsView {
    /// The view of controller `c` run in scenario `sc`.
    pub fn new(c: &ControllerSettings, sc: &Scenario) -> Self {
        SettingsView {
            controller: c.into(),
            w_y: c.w_y,
            w_u: c.w_u,
            operating_point: c.operating_point.name(),
            affine_term: c.affine_term,
            circadian_feedforward: c.circadian_feedforward,
            measure_times: sc
                .measurement_times_min
                .as_ref()
                .map(|v| v.iter().map(|t| format_clock(*t)).collect()),
            noise_sd_ug_dl: sc.assay_noise_sd_ug_dl,
            seed: sc.noise_seed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_apply_and_bounds_name_the_setting() {
        let input = ControllerInput {
            preset: Some(ControllerPreset::Paper),
            horizon: Some(20),
            dose_times_min: Some(vec![1200.0, 480.0]),
            ..Default::default()
        };
        let c = input.config(DoseModel::Oral, &Bounds::default()).unwrap();
        assert_eq!(
            (c.horizon, c.dose_times_min.clone(), c.dose_model),
            (20, vec![480.0, 1200.0], DoseModel::Oral)
        );
        let web = Bounds {
            dose_steps_mg: Some(&[2.5, 5.0]),
            ..Default::default()
        };
        let e = ControllerInput {
            dose_step_mg: Some(1.0),
            ..Default::default()
        }
        .config(DoseModel::Bolus, &web)
        .unwrap_err();
        assert!(matches!(
            e,
            Error::Setting {
                field: Field::DoseStepMg,
                ..
            }
        ));
        for w in [f64::NAN, -1.0] {
            let e = ControllerInput {
                w_y: Some(w),
                ..Default::default()
            }
            .config(DoseModel::Bolus, &Bounds::default())
            .unwrap_err();
            assert!(
                matches!(
                    e,
                    Error::Setting {
                        field: Field::WY,
                        ..
                    }
                ),
                "{e}"
            );
        }
    }

    #[test]
    fn the_view_keeps_the_documented_keys() {
        let v = serde_json::to_value(SettingsView::new(
            &ControllerSettings::paper(),
            &Scenario::paper(6),
        ))
        .unwrap();
        let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        keys.sort();
        assert_eq!(
            keys,
            [
                "affine_term",
                "circadian_feedforward",
                "control_horizon",
                "daily_max_mg",
                "daily_min_mg",
                "dose_model",
                "dose_step_mg",
                "dose_times",
                "horizon",
                "max_dose_mg",
                "measure_times",
                "noise_sd_ug_dl",
                "operating_point",
                "quantize",
                "seed",
                "ts_min",
                "w_u",
                "w_y"
            ]
        );
        assert_eq!(
            v["dose_times"],
            serde_json::json!(["08:00", "14:00", "20:00"])
        );
    }
}

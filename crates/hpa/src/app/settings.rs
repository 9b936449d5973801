//! The MPC settings: a preset with a front end's overrides, checked against the library's
//! domains and the front end's own bounds, and one serde view of the settings that ran.

use hpa_core::control::{ControllerSettings, Scenario};
use hpa_core::dosing::format_clock;
use hpa_core::{HpaError, Result, Setting, num};
use serde::Serialize;

use super::parse;

/// The settings a front end may override, as it received them (`None` = the preset's).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SettingsInput {
    /// `paper` or `recommended` (default).
    pub preset: Option<String>,
    pub ts_min: Option<f64>,
    pub horizon: Option<usize>,
    pub control_horizon: Option<usize>,
    pub quantize: Option<String>,
    pub dose_step_mg: Option<f64>,
    pub max_dose_mg: Option<f64>,
    pub daily_max_mg: Option<f64>,
    pub daily_min_mg: Option<f64>,
    /// Clock times `HH:MM`.
    pub dose_times: Option<Vec<String>>,
    pub dose_model: Option<String>,
    /// Clock times `HH:MM`.
    pub measure_times: Option<Vec<String>>,
    pub noise_sd_ug_dl: Option<f64>,
    pub seed: Option<u64>,
    pub w_y: Option<f64>,
    pub w_u: Option<f64>,
}

/// A front end's own, tighter bounds (the web page's menus); `None` = the library's domain.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Bounds {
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

fn within(setting: Setting, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(HpaError::setting(
            setting,
            format!(
                "{}{unit}; expected {} to {}{unit}",
                num(v),
                num(lo),
                num(hi)
            ),
        ))
    }
}

impl SettingsInput {
    /// The controller: the preset with every override applied, checked.
    pub fn config(&self, bounds: &Bounds) -> Result<ControllerSettings> {
        let mut c = ControllerSettings::preset(self.preset.as_deref().unwrap_or("recommended"))?;
        if let Some(v) = self.ts_min {
            if let Some((lo, hi)) = bounds.ts_min {
                within(Setting::TsMin, v, lo, hi, " min")?;
            }
            c.ts_min = v;
        }
        if let Some(v) = self.horizon {
            c.horizon = v;
        }
        if let Some(max) = bounds.max_horizon_min
            && (c.horizon == 0 || c.horizon as f64 * c.ts_min > max)
        {
            return Err(HpaError::setting(
                Setting::Horizon,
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
                return Err(HpaError::setting(
                    Setting::ControlHorizon,
                    format!("{v}; expected 1 to {max} free doses"),
                ));
            }
            c.control_horizon = v;
        }
        if let Some(q) = &self.quantize {
            c.quantize = parse::quantize(q)?;
        }
        if let Some(v) = self.dose_step_mg {
            if let Some(steps) = bounds.dose_steps_mg
                && !steps.contains(&v)
            {
                let list: Vec<String> = steps.iter().map(|s| num(*s)).collect();
                return Err(HpaError::setting(
                    Setting::DoseStepMg,
                    format!("{} mg; expected one of {} mg", num(v), list.join(", ")),
                ));
            }
            c.dose_step_mg = v;
        }
        if let Some(v) = self.max_dose_mg {
            c.max_dose_mg = match bounds.max_dose_mg {
                Some(max) => within(Setting::MaxDoseMg, v, 0.0, max, " mg")?,
                None => v,
            };
        }
        if let Some(v) = self.daily_max_mg {
            c.daily_max_mg = match bounds.daily_max_mg {
                Some(max) => within(Setting::DailyMaxMg, v, 0.0, max, " mg")?,
                None => v,
            };
        }
        if let Some(v) = self.daily_min_mg {
            c.daily_min_mg = match bounds.daily_max_mg {
                Some(max) => within(Setting::DailyMinMg, v, 0.0, max, " mg")?,
                None => v,
            };
        }
        if let Some(t) = &self.dose_times {
            if let Some(max) = bounds.max_dose_times
                && (t.is_empty() || t.len() > max)
            {
                return Err(HpaError::setting(
                    Setting::DoseTimes,
                    format!("{} times; expected 1 to {max} clock times", t.len()),
                ));
            }
            c.dose_times_min = parse::clock_list(Setting::DoseTimes, t)?;
        }
        if let Some(m) = &self.dose_model {
            c.dose_model = parse::dose_model(m)?;
        }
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

    /// The simulated scenario of `days` days from the untreated equilibrium, measured at the
    /// given times with the given assay noise, checked against the controller's sample time.
    pub fn scenario(&self, days: u32, ts_min: f64) -> Result<Scenario> {
        let mut s = Scenario::paper(days);
        if let Some(t) = &self.measure_times {
            s.measurement_times_min = Some(parse::clock_list(Setting::MeasureTimes, t)?);
        }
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
        let input = SettingsInput {
            preset: Some("paper".into()),
            horizon: Some(20),
            dose_times: Some(vec!["08:00".into(), "20:00".into()]),
            ..Default::default()
        };
        let c = input.config(&Bounds::default()).unwrap();
        assert_eq!(
            (c.horizon, c.dose_times_min.clone()),
            (20, vec![480.0, 1200.0])
        );
        let web = Bounds {
            dose_steps_mg: Some(&[2.5, 5.0]),
            ..Default::default()
        };
        let e = SettingsInput {
            dose_step_mg: Some(1.0),
            ..Default::default()
        }
        .config(&web)
        .unwrap_err();
        assert!(matches!(
            e,
            HpaError::InvalidSetting {
                setting: Setting::DoseStepMg,
                ..
            }
        ));
        for w in [f64::NAN, -1.0] {
            let e = SettingsInput {
                w_y: Some(w),
                ..Default::default()
            }
            .config(&Bounds::default())
            .unwrap_err();
            assert!(
                matches!(
                    e,
                    HpaError::InvalidSetting {
                        setting: Setting::WY,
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

//! The per-patient metrics a trial reports, as one table: each entry names the patients.csv
//! column, says how the report prints it and which direction is better, and reads the value
//! from a run's [`PatientMetrics`]. The files, the summary, the paired comparisons, the subgroup
//! tables and the merge all iterate over [`METRICS`], so a new metric is one entry here.

use hpa_core::trial::PatientMetrics;

/// Which direction of a metric is better for the patient.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Better {
    Lower,
    Higher,
    /// No direction is better in general (a dose, an extreme): the comparison gives the shares
    /// of patients lower, tied and higher.
    Neither,
}

impl Better {
    /// `"lower"`, `"higher"` or `None`, as summary.json writes it.
    pub fn name(self) -> Option<&'static str> {
        match self {
            Better::Lower => Some("lower"),
            Better::Higher => Some("higher"),
            Better::Neither => None,
        }
    }
}

/// One reported metric.
#[derive(Debug, Clone, Copy)]
pub struct Metric {
    /// Column of patients.csv and key of summary.json.
    pub key: &'static str,
    /// What the report calls it.
    pub label: &'static str,
    /// The report's unit, after [`Metric::scale`].
    pub unit: &'static str,
    /// Factor from the stored value to the report's (fractions are printed in %).
    pub scale: f64,
    /// Decimals the report prints.
    pub decimals: usize,
    pub better: Better,
    /// The value of a run.
    pub value: fn(&PatientMetrics) -> f64,
}

impl Metric {
    /// A paired difference smaller than this (in the stored unit) is a tie: the report would
    /// print it as zero (half a unit of its last printed digit).
    pub fn tie_margin(&self) -> f64 {
        0.5 * 10f64.powi(-(self.decimals as i32)) / self.scale
    }
}

/// Every metric the trial reports, in the order of the patients.csv columns. Fractions of time
/// are over minute samples from day 2 to the end (see `hpa_core::trial`).
pub const METRICS: [Metric; 18] = [
    Metric {
        key: "rmse_ug_dl",
        label: "RMSE against the reference",
        unit: "µg/dL",
        scale: 1.0,
        decimals: 2,
        better: Better::Lower,
        value: |m| m.rmse_ug_dl,
    },
    Metric {
        key: "time_in_range",
        label: "time in 3–25 µg/dL",
        unit: "%",
        scale: 100.0,
        decimals: 1,
        better: Better::Higher,
        value: |m| m.time_in_range,
    },
    Metric {
        key: "time_below_3",
        label: "time below 3 µg/dL",
        unit: "%",
        scale: 100.0,
        decimals: 1,
        better: Better::Lower,
        value: |m| m.time_below_3,
    },
    Metric {
        key: "time_above_25",
        label: "time above 25 µg/dL",
        unit: "%",
        scale: 100.0,
        decimals: 1,
        better: Better::Lower,
        value: |m| m.time_above_25,
    },
    Metric {
        key: "min_cortisol_ug_dl",
        label: "lowest cortisol",
        unit: "µg/dL",
        scale: 1.0,
        decimals: 2,
        better: Better::Neither,
        value: |m| m.min_cortisol_ug_dl,
    },
    Metric {
        key: "max_cortisol_ug_dl",
        label: "highest cortisol",
        unit: "µg/dL",
        scale: 1.0,
        decimals: 2,
        better: Better::Neither,
        value: |m| m.max_cortisol_ug_dl,
    },
    Metric {
        key: "mean_daily_mg",
        label: "mean daily dose",
        unit: "mg",
        scale: 1.0,
        decimals: 1,
        better: Better::Neither,
        value: |m| m.mean_daily_mg,
    },
    Metric {
        key: "waking_time_below_3",
        label: "waking time below 3 µg/dL",
        unit: "%",
        scale: 100.0,
        decimals: 1,
        better: Better::Lower,
        value: |m| m.waking_time_below_3,
    },
    Metric {
        key: "time_below_zone",
        label: "time below the zone",
        unit: "%",
        scale: 100.0,
        decimals: 1,
        better: Better::Lower,
        value: |m| m.time_below_zone,
    },
    Metric {
        key: "time_above_zone",
        label: "time above the zone",
        unit: "%",
        scale: 100.0,
        decimals: 1,
        better: Better::Lower,
        value: |m| m.time_above_zone,
    },
    Metric {
        key: "min_waking_cortisol_ug_dl",
        label: "lowest waking cortisol",
        unit: "µg/dL",
        scale: 1.0,
        decimals: 2,
        better: Better::Higher,
        value: |m| m.min_waking_cortisol_ug_dl,
    },
    Metric {
        key: "zero_dose_days",
        label: "days without a dose",
        unit: "days",
        scale: 1.0,
        decimals: 2,
        better: Better::Lower,
        value: |m| f64::from(m.zero_dose_days),
    },
    Metric {
        key: "once_daily_days",
        label: "days with one dose",
        unit: "days",
        scale: 1.0,
        decimals: 2,
        better: Better::Lower,
        value: |m| f64::from(m.once_daily_days),
    },
    Metric {
        key: "min_doses_per_day",
        label: "fewest doses on a day",
        unit: "doses",
        scale: 1.0,
        decimals: 2,
        better: Better::Neither,
        value: |m| f64::from(m.min_doses_per_day),
    },
    Metric {
        key: "max_doses_per_day",
        label: "most doses on a day",
        unit: "doses",
        scale: 1.0,
        decimals: 2,
        better: Better::Neither,
        value: |m| f64::from(m.max_doses_per_day),
    },
    Metric {
        key: "hard_stop_violations",
        label: "guideline hard stops broken (all days)",
        unit: "count",
        scale: 1.0,
        decimals: 2,
        better: Better::Lower,
        value: |m| f64::from(m.hard_stop_violations),
    },
    Metric {
        key: "below_3_at_0700",
        label: "days below 3 µg/dL at 07:00",
        unit: "%",
        scale: 100.0,
        decimals: 1,
        better: Better::Lower,
        value: |m| m.below_3_at_0700,
    },
    Metric {
        key: "cortisol_0700_ug_dl",
        label: "cortisol at 07:00 of the last day",
        unit: "µg/dL",
        scale: 1.0,
        decimals: 2,
        better: Better::Neither,
        value: |m| m.cortisol_0700_ug_dl,
    },
];

/// Number of reported metrics.
pub const N_METRICS: usize = METRICS.len();

/// The index of the metric `key`.
pub fn metric_index(key: &str) -> Option<usize> {
    METRICS.iter().position(|m| m.key == key)
}

/// Every metric's value of a run, in [`METRICS`] order.
pub fn values(m: &PatientMetrics) -> [f64; N_METRICS] {
    METRICS.map(|metric| (metric.value)(m))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_unique_and_values_follow_the_table() {
        for (i, m) in METRICS.iter().enumerate() {
            assert_eq!(metric_index(m.key), Some(i), "{}", m.key);
        }
        let run = PatientMetrics {
            rmse_ug_dl: 1.0,
            time_in_range: 0.2,
            time_below_3: 0.3,
            time_above_25: 0.4,
            min_cortisol_ug_dl: 5.0,
            max_cortisol_ug_dl: 6.0,
            mean_daily_mg: 7.0,
            limit_violations: 0,
            ..PatientMetrics::default()
        };
        assert_eq!(values(&run)[..7], [1.0, 0.2, 0.3, 0.4, 5.0, 6.0, 7.0]);
        // Printed to 2 decimals: 0.004 µg/dL prints as 0.00 (a tie), 0.006 as 0.01.
        assert_eq!(METRICS[0].tie_margin(), 0.005);
        // Fractions printed in % to 1 decimal: a tie is below 0.05 percentage points.
        assert!((METRICS[1].tie_margin() - 0.0005).abs() < 1e-15);
    }
}

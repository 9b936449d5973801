//! The cortisol goal of a plan, as every edge names it: a level in µg/dL, `sin` (the paper's
//! sinusoid), `healthy` (the published healthy 24-h profile, Debono 2009) or a daily table of
//! (minute of the day, µg/dL) points. A goal whose daily mean lies below the healthy night-time
//! nadir is refused everywhere: below it the controller would plan no hydrocortisone at all,
//! which is never replacement.

use hpa_core::control::reference::Reference;
use hpa_core::num;

use super::error::{Error, Field, Result};
use super::numbers::round_sig;

/// Lowest daily-mean goal accepted [µg/dL]: the lower end of the healthy nadir's 95 % range
/// (Debono 2009: 1.5–2.5 µg/dL at about 00:20).
pub const MIN_GOAL_MEAN_UG_DL: f64 = 1.5;

/// A cortisol goal as given.
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceSpec {
    /// A constant level [µg/dL].
    Level(f64),
    /// 10 + 5·cos(2π(t − 840)/1440) µg/dL: 15 at 14:00, 5 at 02:00.
    Sin,
    /// The published healthy profile: 15.5 µg/dL at 08:30, 1.8 at 00:20.
    Healthy,
    /// A daily table of (minute of the day, cortisol µg/dL), interpolated linearly; `source`
    /// names it in a run's record (a file's path).
    Table {
        source: String,
        points: Vec<(f64, f64)>,
        /// SHA-256 of the file the points were read from, when they were (a run's record).
        sha256: Option<String>,
    },
}

/// What a goal is, in words, with its daily mean.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Goal {
    /// `constant`, `sin`, `healthy` or `table`.
    pub kind: &'static str,
    pub description: String,
    /// Daily mean of the goal [µg/dL], to 4 significant digits.
    pub daily_mean_ug_dl: f64,
}

impl Default for ReferenceSpec {
    /// 10 µg/dL, the seed's constant goal.
    fn default() -> Self {
        ReferenceSpec::Level(10.0)
    }
}

impl ReferenceSpec {
    /// A level (`10`), `sin` or `healthy`; a table comes from its edge (a file, a JSON list).
    pub fn parse(text: &str) -> Result<Self> {
        match text.trim() {
            "sin" => Ok(ReferenceSpec::Sin),
            "healthy" => Ok(ReferenceSpec::Healthy),
            t => t.parse::<f64>().map(ReferenceSpec::Level).map_err(|_| {
                // Text that names a file is read by the edge; here it names none.
                let file = t.contains(['/', '\\']) || t.to_ascii_lowercase().ends_with(".csv");
                Error::setting(
                    Field::Reference,
                    if file {
                        format!(
                            "`{text}`: no such file; expected a CSV file `t_min,cortisol`, a \
                             level in µg/dL (e.g. 10), `sin` or `healthy`"
                        )
                    } else {
                        format!(
                            "`{text}`: expected a level in µg/dL (e.g. 10), `sin`, `healthy` or a \
                             table of (t_min, cortisol) points"
                        )
                    },
                )
            }),
        }
    }

    /// The goal as a run records it: `10`, `sin`, `healthy` or the table's source.
    pub fn label(&self) -> String {
        match self {
            ReferenceSpec::Level(v) => num(*v),
            ReferenceSpec::Sin => "sin".into(),
            ReferenceSpec::Healthy => "healthy".into(),
            ReferenceSpec::Table { source, .. } => source.clone(),
        }
    }

    /// The reference, checked, and what it is.
    pub fn build(&self) -> Result<(Reference, Goal)> {
        let bad = |e| Error::at(Field::Reference, e);
        let (r, kind, description) = match self {
            ReferenceSpec::Level(v) => (
                Reference::constant(*v).map_err(bad)?,
                "constant",
                format!("constant {} µg/dL", num(*v)),
            ),
            ReferenceSpec::Sin => (
                Reference::Sin,
                "sin",
                "sinusoid 10 + 5·cos(2π(t − 14:00)/24 h) µg/dL: 15 µg/dL at 14:00, 5 µg/dL at 02:00".into(),
            ),
            ReferenceSpec::Healthy => (
                Reference::healthy(),
                "healthy",
                "the published healthy 24-h profile (Debono 2009): 15.5 µg/dL at 08:30, 1.8 µg/dL \
                 at 00:20, rising from about 02:00"
                    .into(),
            ),
            ReferenceSpec::Table { points, .. } => (
                Reference::table(points.clone()).map_err(bad)?,
                "table",
                format!(
                    "daily table of {} points, interpolated linearly",
                    points.len()
                ),
            ),
        };
        let mean = r.daily_mean();
        if mean < MIN_GOAL_MEAN_UG_DL {
            return Err(Error::setting(
                Field::Reference,
                format!(
                    "a goal with a daily mean of {} µg/dL is below the physiological floor of \
                     {MIN_GOAL_MEAN_UG_DL} µg/dL (the healthy night-time nadir): expected a goal \
                     from {MIN_GOAL_MEAN_UG_DL} µg/dL, for example 10",
                    round_sig(mean, 3)
                ),
            ));
        }
        let goal = Goal {
            kind,
            description,
            daily_mean_ug_dl: round_sig(mean, 4),
        };
        Ok((r, goal))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_parses_and_the_floor_holds() {
        assert_eq!(
            ReferenceSpec::parse("healthy").unwrap(),
            ReferenceSpec::Healthy
        );
        assert_eq!(
            ReferenceSpec::parse(" 10 ").unwrap(),
            ReferenceSpec::Level(10.0)
        );
        let (_, g) = ReferenceSpec::Healthy.build().unwrap();
        assert_eq!(g.kind, "healthy");
        assert!(
            g.daily_mean_ug_dl > 5.0 && g.daily_mean_ug_dl < 10.0,
            "{g:?}"
        );
        for bad in [ReferenceSpec::Level(1.0), ReferenceSpec::Level(-5.0)] {
            assert!(matches!(
                bad.build().unwrap_err(),
                Error::Setting {
                    field: Field::Reference,
                    ..
                }
            ));
        }
        assert!(ReferenceSpec::parse("high").is_err());
        for missing in ["goal.csv", "runs/GOAL.CSV", "runs/goal"] {
            let e = ReferenceSpec::parse(missing).unwrap_err().to_string();
            assert!(e.contains(&format!("`{missing}`: no such file")), "{e}");
        }
        let e = ReferenceSpec::parse("high").unwrap_err().to_string();
        assert!(!e.contains("no such file"), "{e}");
        let t = ReferenceSpec::Table {
            source: "r.csv".into(),
            points: vec![(600.0, 5.0), (300.0, 6.0)],
            sha256: None,
        };
        assert!(t.build().is_err());
        assert_eq!(t.label(), "r.csv");
    }
}

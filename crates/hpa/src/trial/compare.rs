//! Paired comparisons: every policy against the baseline policy on every metric of
//! [`METRICS`], patient by patient (the same virtual patient under both policies), over all
//! patients and within tertiles of the subgroup quantities of [`SUBGROUPS`].
//!
//! The difference is policy − baseline, over the patients whose runs under both succeeded; its
//! mean has a BCa bootstrap 95 % interval ([`stats::bootstrap_means`], patients
//! resampled, seeded from the trial's seed), and the shares of patients lower, tied and higher
//! use each metric's tie margin ([`super::metrics::Metric::tie_margin`]).

use hpa_core::plant::noise::stream_seed;
use serde_json::{Map, Value, json};

use super::aggregate::{Aggregate, SubgroupValues};
use super::manifest::Manifest;
use super::metrics::{Better, METRICS, N_METRICS};
use super::stats::{self, CONFIDENCE, Difference, RESAMPLES};

/// A quantity patients are grouped by (in tertiles), computed from one drawn parameter.
#[derive(Debug, Clone, Copy)]
pub struct Subgroup {
    /// The drawn parameter it is computed from.
    pub parameter: &'static str,
    /// What the report calls the quantity.
    pub label: &'static str,
    pub unit: &'static str,
    pub decimals: usize,
    /// The report's names of its lowest, middle and highest tertile.
    pub tertile_names: [&'static str; 3],
    /// The quantity from the parameter's value.
    pub quantity: fn(f64) -> f64,
}

/// The subgroup quantities; a population that does not draw the parameter has no such table
/// (linear kinetics draw w3, binding kinetics cl_free and cbg).
pub const SUBGROUPS: [Subgroup; 3] = [
    Subgroup {
        parameter: "w3",
        label: "cortisol half-life ln 2 / w3",
        unit: "h",
        decimals: 2,
        tertile_names: ["short", "middle", "long"],
        quantity: |w3_per_min| std::f64::consts::LN_2 / w3_per_min / 60.0,
    },
    Subgroup {
        parameter: "cl_free",
        label: "free-cortisol clearance cl_free",
        unit: "L/h",
        decimals: 0,
        tertile_names: ["low", "middle", "high"],
        quantity: |cl_free_l_h| cl_free_l_h,
    },
    Subgroup {
        parameter: "cbg",
        label: "CBG binding capacity",
        unit: "nmol/L",
        decimals: 0,
        tertile_names: ["low", "middle", "high"],
        quantity: |cbg_nmol_l| cbg_nmol_l,
    },
];

/// One policy against the baseline over a set of patients.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyComparison {
    /// Index of the policy.
    pub policy: usize,
    /// Patients whose runs under both policies succeeded.
    pub patients: usize,
    /// Per metric; `None` when no patient is paired.
    pub metrics: Option<[Difference; N_METRICS]>,
}

/// One tertile of a subgroup quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct Tertile {
    /// Smallest and largest value of the quantity among its patients (`None`: no patient).
    pub range: Option<(f64, f64)>,
    /// Patients in the tertile (whose draw succeeded).
    pub patients: usize,
    pub comparisons: Vec<PolicyComparison>,
}

/// The comparisons within the tertiles of one subgroup quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct SubgroupTable {
    /// Index into [`SUBGROUPS`].
    pub subgroup: usize,
    pub tertiles: Vec<Tertile>,
}

/// Every comparison of a trial.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparisons {
    /// Index of the baseline policy.
    pub baseline: usize,
    /// Every other policy against the baseline, over all patients.
    pub overall: Vec<PolicyComparison>,
    pub subgroups: Vec<SubgroupTable>,
}

/// The stream of the bootstrap seeds: beyond any patient number (patients use streams 1…N).
const BOOTSTRAP_STREAM: u64 = 1 << 63;

/// The bootstrap seed of policy `p` in group `group` (0: all patients; then the tertiles).
fn bootstrap_seed(trial_seed: u64, group: u64, p: usize) -> u64 {
    stream_seed(
        stream_seed(trial_seed, BOOTSTRAP_STREAM),
        (group << 32) | p as u64,
    )
}

/// Policy `p` − the baseline over the patients for which `include(patient index)` holds.
fn compare(
    agg: &Aggregate,
    baseline: usize,
    p: usize,
    include: impl Fn(usize) -> bool,
    seed: u64,
) -> PolicyComparison {
    let (a, b) = (&agg.policies[p].rows, &agg.policies[baseline].rows);
    let rows: Vec<[f64; N_METRICS]> = a
        .iter()
        .zip(b)
        .enumerate()
        .filter(|(i, _)| include(*i))
        .filter_map(|(_, (x, y))| {
            let (x, y) = (x.as_ref()?, y.as_ref()?);
            Some(std::array::from_fn(|k| x[k] - y[k]))
        })
        .collect();
    PolicyComparison {
        policy: p,
        patients: rows.len(),
        metrics: stats::differences(&rows, &METRICS.map(|m| m.tie_margin()), seed),
    }
}

/// The comparisons of a trial's aggregate.
pub fn comparisons(m: &Manifest, agg: &Aggregate) -> Comparisons {
    let baseline = m.baseline_index();
    let others: Vec<usize> = (0..m.policies.len()).filter(|&p| p != baseline).collect();
    let overall = others
        .iter()
        .map(|&p| compare(agg, baseline, p, |_| true, bootstrap_seed(m.seed, 0, p)))
        .collect();
    let subgroups = agg
        .subgroups
        .iter()
        .map(|s| subgroup_table(agg, s, baseline, &others, m.seed))
        .collect();
    Comparisons {
        baseline,
        overall,
        subgroups,
    }
}

/// The comparisons of `others` against the baseline within each tertile of one subgroup.
fn subgroup_table(
    agg: &Aggregate,
    s: &SubgroupValues,
    baseline: usize,
    others: &[usize],
    trial_seed: u64,
) -> SubgroupTable {
    let (group, _) = stats::tertiles(&s.values);
    let tertiles = (0..3u8)
        .map(|t| {
            let members: Vec<f64> = s
                .values
                .iter()
                .zip(&group)
                .filter(|(_, g)| **g == Some(t))
                .map(|(v, _)| *v)
                .collect();
            let range = (!members.is_empty()).then(|| {
                let lo = members.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = members.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                (lo, hi)
            });
            let seed_group = 1 + 3 * s.subgroup as u64 + u64::from(t);
            let in_tertile = |i: usize| group[i] == Some(t);
            Tertile {
                range,
                patients: members.len(),
                comparisons: others
                    .iter()
                    .map(|&p| {
                        let seed = bootstrap_seed(trial_seed, seed_group, p);
                        compare(agg, baseline, p, in_tertile, seed)
                    })
                    .collect(),
            }
        })
        .collect();
    SubgroupTable {
        subgroup: s.subgroup,
        tertiles,
    }
}

/// The metric definitions, as summary.json lists them.
pub fn metrics_json() -> Value {
    Value::Array(
        METRICS
            .iter()
            .map(|m| {
                json!({
                    "key": m.key,
                    "label": m.label,
                    "better": m.better.name(),
                    "tie_margin": m.tie_margin(),
                })
            })
            .collect(),
    )
}

/// How the comparisons are computed, as summary.json states it.
pub fn method_json() -> Value {
    json!({
        "difference": "policy − baseline per patient, over the patients whose runs under both succeeded",
        "interval": "bias-corrected and accelerated (BCa) bootstrap of the mean difference, patients resampled with replacement",
        "confidence": CONFIDENCE,
        "resamples": RESAMPLES,
        "tie": "|difference| < the metric's tie_margin",
        "win": "share of patients better under the policy than under the baseline (metrics with a better direction)",
    })
}

fn difference_json(m: &super::metrics::Metric, d: &Difference) -> Value {
    let (win, loss) = match m.better {
        Better::Lower => (Some(d.shares.lower), Some(d.shares.higher)),
        Better::Higher => (Some(d.shares.higher), Some(d.shares.lower)),
        Better::Neither => (None, None),
    };
    json!({
        "mean_difference": d.mean,
        "ci95": d.ci95.map(|(lo, hi)| [lo, hi]),
        "lower": d.shares.lower,
        "tie": d.shares.tie,
        "higher": d.shares.higher,
        "win": win,
        "loss": loss,
    })
}

/// Policy name → `{patients, metrics: {key: difference}}`.
fn policies_json(names: &[String], list: &[PolicyComparison]) -> Value {
    let mut out = Map::new();
    for c in list {
        let metrics = match &c.metrics {
            Some(d) => Value::Object(
                METRICS
                    .iter()
                    .zip(d)
                    .map(|(m, d)| (m.key.to_string(), difference_json(m, d)))
                    .collect(),
            ),
            None => Value::Null,
        };
        out.insert(
            names[c.policy].clone(),
            json!({"patients": c.patients, "metrics": metrics}),
        );
    }
    Value::Object(out)
}

/// summary.json's `comparisons` (policy → metrics) and `subgroups`.
pub fn to_json(names: &[String], c: &Comparisons) -> (Value, Value) {
    let subgroups = c
        .subgroups
        .iter()
        .map(|t| {
            let s = &SUBGROUPS[t.subgroup];
            json!({
                "parameter": s.parameter,
                "quantity": s.label,
                "unit": s.unit,
                "tertiles": t.tertiles.iter().map(|g| json!({
                    "range": g.range.map(|(lo, hi)| [lo, hi]),
                    "patients": g.patients,
                    "comparisons": policies_json(names, &g.comparisons),
                })).collect::<Vec<_>>(),
            })
        })
        .collect();
    (policies_json(names, &c.overall), Value::Array(subgroups))
}

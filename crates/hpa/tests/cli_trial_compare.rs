//! `hpa trial`'s paired comparisons, checked against patients.csv by an independent
//! computation here: per-patient differences, their mean, the shares lower / tied / higher, the
//! interval's width against the normal-theory one, the tertiles of the half-life, the report's
//! table, and `--baseline`.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{hpa, stderr};
use serde_json::Value;

const REGIMEN: &str = "regimen:08:00=10,14:00=5,20:00=5";

/// The metric columns and their tie margins (half a unit of the report's last digit).
const METRICS: [(&str, f64); 7] = [
    ("rmse_ug_dl", 0.005),
    ("time_in_range", 0.0005),
    ("time_below_3", 0.0005),
    ("time_above_25", 0.0005),
    ("min_cortisol_ug_dl", 0.005),
    ("max_cortisol_ug_dl", 0.005),
    ("mean_daily_mg", 0.05),
];

fn run(out: &Path, extra: &[&str]) {
    let mut args = vec![
        "trial",
        "--population",
        "primary-hc",
        "--patients",
        "45",
        "--seed",
        "5",
        "--policy",
        "hc20",
        "--policy",
        REGIMEN,
        "--policy",
        "hc25",
        "--days",
        "2",
        // Linear kinetics: the subgroups are the tertiles of the half-life ln 2 / w3.
        "--kinetics",
        "linear",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = hpa(&args);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Column → values in patient order.
type Columns = BTreeMap<String, Vec<f64>>;

/// patients.csv as policy → column → values in patient order, and w3 per patient.
fn table(dir: &Path) -> (BTreeMap<String, Columns>, Vec<f64>) {
    let mut rdr = csv::Reader::from_path(dir.join("patients.csv")).unwrap();
    let h = rdr.headers().unwrap().clone();
    let mut t: BTreeMap<String, Columns> = BTreeMap::new();
    let mut w3 = Vec::new();
    for rec in rdr.records() {
        let rec = rec.unwrap();
        let policy = rec[1].to_string();
        if policy == "hc20" {
            w3.push(
                rec[h.iter().position(|c| c == "w3").unwrap()]
                    .parse()
                    .unwrap(),
            );
        }
        for (name, _) in METRICS {
            let v: f64 = rec[h.iter().position(|c| c == name).unwrap()]
                .parse()
                .unwrap();
            t.entry(policy.clone())
                .or_default()
                .entry(name.into())
                .or_default()
                .push(v);
        }
    }
    (t, w3)
}

fn summary(dir: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}

/// The patients in each tertile of `values`, cut at R's type-7 percentiles 1/3 and 2/3.
fn tertile_members(values: &[f64]) -> [Vec<usize>; 3] {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let h = p * (sorted.len() - 1) as f64;
        let lo = h.floor() as usize;
        sorted[lo] + (h - h.floor()) * (sorted[(lo + 1).min(sorted.len() - 1)] - sorted[lo])
    };
    let (a, b) = (q(1.0 / 3.0), q(2.0 / 3.0));
    let group = |v: f64| {
        if v <= a {
            0
        } else if v <= b {
            1
        } else {
            2
        }
    };
    let mut out: [Vec<usize>; 3] = Default::default();
    for (i, v) in values.iter().enumerate() {
        out[group(*v)].push(i);
    }
    out
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

#[test]
fn every_metric_is_compared_with_the_baseline_patient_by_patient() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    run(&out, &[]);
    let (t, w3) = table(&out);
    let s = summary(&out);
    assert_eq!(s["baseline"], "hc20");
    let comparisons = s["comparisons"].as_object().unwrap();
    assert_eq!(
        comparisons.keys().collect::<Vec<_>>(),
        ["hc25", REGIMEN],
        "every policy but the baseline"
    );
    for policy in ["hc25", REGIMEN] {
        let c = &comparisons[policy];
        assert_eq!(c["patients"], 45);
        for (name, margin) in METRICS {
            let d: Vec<f64> = t[policy][name]
                .iter()
                .zip(&t["hc20"][name])
                .map(|(a, b)| a - b)
                .collect();
            let n = d.len() as f64;
            let mean = d.iter().sum::<f64>() / n;
            let got = &c["metrics"][name];
            assert!(
                close(got["mean_difference"].as_f64().unwrap(), mean),
                "{policy} {name}"
            );
            let share = |f: &dyn Fn(f64) -> bool| d.iter().filter(|x| f(**x)).count() as f64 / n;
            let (lower, tie, higher) = (
                share(&|x| x <= -margin),
                share(&|x| x.abs() < margin),
                share(&|x| x >= margin),
            );
            assert_eq!(got["lower"].as_f64().unwrap(), lower, "{policy} {name}");
            assert_eq!(got["tie"].as_f64().unwrap(), tie, "{policy} {name}");
            assert_eq!(got["higher"].as_f64().unwrap(), higher, "{policy} {name}");
            let ci = got["ci95"].as_array().unwrap();
            let (lo, hi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
            assert!(
                lo <= mean && mean <= hi,
                "{policy} {name}: {lo} {mean} {hi}"
            );
            // The bootstrap interval's half-width is about 1.96 s/√n (resampling error and
            // skew: within 30 %); a difference without spread has a point interval.
            let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
            let half = 1.96 * sd / n.sqrt();
            if sd == 0.0 {
                assert_eq!((lo, hi), (mean, mean), "{policy} {name}");
            } else {
                let (a, b) = (mean - lo, hi - mean);
                assert!(
                    (a + b) / 2.0 > 0.7 * half && (a + b) / 2.0 < 1.3 * half,
                    "{policy} {name}: {a} {b} vs {half}"
                );
            }
        }
    }
    // Directions: hc25 gives 5 mg more every day, a tie on nothing; less RMSE is a win.
    let dose = &comparisons["hc25"]["metrics"]["mean_daily_mg"];
    assert_eq!(dose["mean_difference"], 5.0);
    assert_eq!(dose["higher"], 1.0);
    assert!(dose["win"].is_null(), "a dose has no better direction");
    let rmse = &comparisons[REGIMEN]["metrics"]["rmse_ug_dl"];
    assert_eq!(rmse["win"], rmse["lower"]);
    let tir = &comparisons[REGIMEN]["metrics"]["time_in_range"];
    assert_eq!(tir["win"], tir["higher"]);

    // Tertiles of the half-life ln 2 / w3, recomputed here.
    let half_life: Vec<f64> = w3
        .iter()
        .map(|w| std::f64::consts::LN_2 / w / 60.0)
        .collect();
    let sub = &s["subgroups"][0];
    assert_eq!(sub["parameter"], "w3");
    let tertiles = sub["tertiles"].as_array().unwrap();
    for (k, (g, members)) in tertiles.iter().zip(tertile_members(&half_life)).enumerate() {
        assert_eq!(g["patients"], members.len(), "tertile {k}");
        let d: Vec<f64> = members
            .iter()
            .map(|&i| t[REGIMEN]["rmse_ug_dl"][i] - t["hc20"]["rmse_ug_dl"][i])
            .collect();
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        let got = g["comparisons"][REGIMEN]["metrics"]["rmse_ug_dl"]["mean_difference"]
            .as_f64()
            .unwrap();
        assert!(close(got, mean), "tertile {k}: {got} vs {mean}");
    }
    assert_eq!(
        tertiles
            .iter()
            .map(|g| g["patients"].as_u64().unwrap())
            .sum::<u64>(),
        45
    );

    // The report states each comparison: the mean difference with its interval, per metric.
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    let rmse_ci = rmse["ci95"].as_array().unwrap();
    let line = format!(
        "| RMSE against the reference (µg/dL) | {:.2} [{:.2}, {:.2}] |",
        rmse["mean_difference"].as_f64().unwrap(),
        rmse_ci[0].as_f64().unwrap(),
        rmse_ci[1].as_f64().unwrap()
    );
    assert!(
        report.contains(&format!("### `{REGIMEN}` − `hc20`")),
        "{report}"
    );
    assert!(report.contains(&line), "{line} not in\n{report}");
    assert!(report.contains("better,") && report.contains("tertiles of the cortisol half-life"));
}

#[test]
fn baseline_chooses_the_reference_policy_and_an_unknown_one_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (first, other) = (dir.path().join("a"), dir.path().join("b"));
    run(&first, &[]);
    run(&other, &["--baseline", REGIMEN]);
    let (a, b) = (summary(&first), summary(&other));
    assert_eq!(b["baseline"], REGIMEN);
    // The same patients: hc20 − regimen is minus regimen − hc20.
    for (name, _) in METRICS {
        let x = a["comparisons"][REGIMEN]["metrics"][name]["mean_difference"]
            .as_f64()
            .unwrap();
        let y = b["comparisons"]["hc20"]["metrics"][name]["mean_difference"]
            .as_f64()
            .unwrap();
        assert!(close(x, -y), "{name}: {x} vs {y}");
    }
    let bad = dir.path().join("c");
    let o = hpa(&[
        "trial",
        "--population",
        "primary-hc",
        "--patients",
        "2",
        "--seed",
        "1",
        "--policy",
        "hc20",
        "--baseline",
        "hc25",
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--baseline `hc25`"), "{}", stderr(&o));
    assert!(!bad.exists());
}

/// Under binding kinetics the subgroups are the tertiles of the drawn free-cortisol clearance
/// and CBG capacity (there is no w3), each recomputed here from patients.csv.
#[test]
fn binding_kinetics_group_patients_by_clearance_and_cbg() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let o = hpa(&[
        "trial",
        "--population",
        "primary-hc",
        "--patients",
        "24",
        "--seed",
        "3",
        "--policy",
        "hc20",
        "--policy",
        "hc25",
        "--days",
        "1",
        "--kinetics",
        "binding",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut rdr = csv::Reader::from_path(out.join("patients.csv")).unwrap();
    let h = rdr.headers().unwrap().clone();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let (policy, cl, cbg) = (col("policy"), col("cl_free"), col("cbg"));
    let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
    let drawn = |c: usize| -> Vec<f64> {
        rows.iter()
            .filter(|r| &r[policy] == "hc20")
            .map(|r| r[c].parse().unwrap())
            .collect()
    };
    let s = summary(&out);
    let subgroups = s["subgroups"].as_array().unwrap();
    let names: Vec<&str> = subgroups
        .iter()
        .map(|g| g["parameter"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["cl_free", "cbg"]);
    for (g, values) in subgroups.iter().zip([drawn(cl), drawn(cbg)]) {
        let counts: Vec<u64> = g["tertiles"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["patients"].as_u64().unwrap())
            .collect();
        let expected: Vec<u64> = tertile_members(&values)
            .iter()
            .map(|m| m.len() as u64)
            .collect();
        assert_eq!(counts, expected, "{}", g["parameter"]);
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## Subgroups: tertiles of the free-cortisol clearance cl_free"));
    assert!(report.contains("## Subgroups: tertiles of the CBG binding capacity"));
    assert!(
        report.contains("| metric | low: "),
        "a capacity's tertiles are low to high"
    );
}

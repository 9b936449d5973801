//! What the MPC arms of `hpa trial` know (`--information`, `--measure`): the fitted arm's
//! clearance against the truth, the oracle against the closed loop run directly, the typical
//! patient's design, the information recorded and checked by merge, and bad values refused
//! with nothing written.

mod common;

use std::path::Path;

use common::{hpa, stderr};
use hpa_core::closed_loop::run_closed_loop_with;
use hpa_core::control::reference::Reference;
use hpa_core::control::{ControllerSettings, Scenario};
use hpa_core::dosing::DoseModel;
use hpa_core::kinetics::Kinetics;
use hpa_core::population::Population;
use hpa_core::trial::{trial_sim_options, untreated_state};

fn run(args: &[&str], out: &Path) {
    let mut a = vec!["trial"];
    a.extend_from_slice(args);
    a.extend(["--out", out.to_str().unwrap()]);
    let o = hpa(&a);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// patients.csv as rows of (column → text).
fn patients(dir: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let mut rdr = csv::Reader::from_path(dir.join("patients.csv")).unwrap();
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    rdr.records()
        .map(|r| {
            let r = r.unwrap();
            header
                .iter()
                .cloned()
                .zip(r.iter().map(String::from))
                .collect()
        })
        .collect()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[test]
fn the_fitted_free_cortisol_clearance_of_binding_patients_is_within_15_percent_in_the_median() {
    // The -hc populations' default: binding kinetics, oral doses; the fit learns cl_free, v_free
    // and ka from each patient's day curve.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    run(
        &[
            "--population",
            "primary-hc",
            "--patients",
            "30",
            "--seed",
            "5",
            "--policy",
            "hc20",
            "--policy",
            "clinical",
            "--days",
            "2",
        ],
        &out,
    );
    let rows = patients(&out);
    let typical = Population::builtin("primary-hc", DoseModel::Oral)
        .unwrap()
        .typical()
        .unwrap()
        .specs()
        .iter()
        .find(|s| s.name == "cl_free")
        .unwrap()
        .value;
    let (mut errors, mut typical_errors) = (Vec::new(), Vec::new());
    for r in rows.iter().filter(|r| r["policy"] == "clinical") {
        assert_eq!(r["status"], "ok", "{r:?}");
        let truth: f64 = r["cl_free"].parse().unwrap();
        let fit: f64 = r["fit_cl_free"].parse().unwrap();
        assert_ne!(fit, truth);
        errors.push(((fit - truth) / truth).abs());
        typical_errors.push(((typical - truth) / truth).abs());
    }
    assert_eq!(errors.len(), 30);
    let (fitted, typical) = (median(errors), median(typical_errors));
    assert!(fitted < 0.15, "median |fit − truth| / truth = {fitted}");
    assert!(fitted < 0.6 * typical, "{fitted} vs typical {typical}");
}

#[test]
fn the_fitted_clearance_is_within_15_percent_of_the_truth_in_the_median() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    run(
        &[
            "--population",
            "primary-hc",
            "--kinetics",
            "linear",
            "--dose-model",
            "bolus",
            "--patients",
            "40",
            "--seed",
            "3",
            "--policy",
            "hc20",
            "--policy",
            "recommended",
            "--days",
            "2",
        ],
        &out,
    );
    let rows = patients(&out);
    assert_eq!(rows.len(), 80);
    let mut errors = Vec::new();
    let mut typical_errors = Vec::new();
    let w3_median = Population::builtin_with("primary-hc", DoseModel::Bolus, Kinetics::Linear)
        .unwrap()
        .typical()
        .unwrap()
        .specs()
        .iter()
        .find(|s| s.name == "w3")
        .unwrap()
        .value;
    for r in rows.iter().filter(|r| r["policy"] == "recommended") {
        assert_eq!(r["status"], "ok", "{r:?}");
        let truth: f64 = r["w3"].parse().unwrap();
        let fit: f64 = r["fit_w3"].parse().unwrap();
        let kappa: f64 = r["fit_kappa"].parse().unwrap();
        assert!(kappa > 0.0);
        // The fit is not the truth itself.
        assert_ne!(fit, truth);
        errors.push(((fit - truth) / truth).abs());
        typical_errors.push(((w3_median - truth) / truth).abs());
    }
    // The fixed regimen's rows carry the same fit (a patient's values).
    for pair in rows.chunks(2) {
        assert_eq!(pair[0]["fit_w3"], pair[1]["fit_w3"]);
    }
    let (fitted, typical) = (median(errors), median(typical_errors));
    assert!(fitted < 0.15, "median |fit − truth| / truth = {fitted}");
    // The day curve informs the fit: it is far closer than the population's median.
    assert!(fitted < 0.6 * typical, "{fitted} vs typical {typical}");
    let m = json(&out.join("trial.json"));
    assert_eq!(m["information"], "fitted");
    assert_eq!(m["measure"], "none");
    assert_eq!(m["fit_parameters"], serde_json::json!(["w3", "kappa"]));
    assert_eq!(m["day_curve"]["start_regimen"], "hc20");
    assert_eq!(m["day_curve"]["days"], 7);
    assert_eq!(
        m["day_curve"]["clock"],
        serde_json::json!([
            "08:00", "09:00", "10:00", "12:00", "14:00", "16:00", "20:00"
        ])
    );
    assert_eq!(m["day_curve"]["assay_cv"], 0.1);
    assert_eq!(m["day_curve"]["assay_loq_nmol_l"], 14.0);
    let s = json(&out.join("summary.json"));
    assert_eq!(s["information"]["information"], "fitted");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("**fitted**"), "{report}");
}

#[test]
fn the_oracle_is_the_closed_loop_on_the_true_patient_measured_hourly() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let (seed, days) = (5u64, 2u32);
    run(
        &[
            "--population",
            "primary",
            "--patients",
            "3",
            "--seed",
            "5",
            "--policy",
            "recommended",
            "--days",
            "2",
            "--information",
            "oracle",
        ],
        &out,
    );
    let rows = patients(&out);
    let doses = std::fs::read_to_string(out.join("doses.csv")).unwrap();
    let pop = Population::builtin("primary", DoseModel::Bolus).unwrap();
    let mut settings = ControllerSettings::recommended();
    settings.dose_model = DoseModel::Bolus;
    let reference = Reference::constant(10.0).unwrap();
    for (i, r) in rows.iter().enumerate() {
        assert!(!r.contains_key("fit_w3"), "{r:?}");
        let (p, _) = pop.draw(seed, i as u64 + 1).unwrap();
        let scenario = Scenario {
            initial_state: Some(untreated_state(&p).unwrap()),
            ..Scenario::paper(days)
        };
        let cl = run_closed_loop_with(&p, &settings, &scenario, &reference, trial_sim_options())
            .unwrap();
        let rmse: f64 = r["rmse_ug_dl"].parse().unwrap();
        assert!(
            (rmse - cl.metrics.rmse_ug_dl).abs() <= 1e-12 * rmse,
            "patient {}: {rmse} vs {}",
            i + 1,
            cl.metrics.rmse_ug_dl
        );
        let given: Vec<f64> = doses
            .lines()
            .skip(1)
            .filter(|l| l.starts_with(&format!("{},", i + 1)))
            .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
            .collect();
        let want: Vec<f64> = cl.dose_events().iter().map(|d| d.dose_mg).collect();
        assert_eq!(given, want, "patient {}", i + 1);
    }
    let m = json(&out.join("trial.json"));
    assert_eq!(
        (&m["information"], &m["measure"]),
        (&"oracle".into(), &"hourly".into())
    );
    assert!(m["day_curve"].is_null());
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("**oracle**") && report.contains("upper bound"));
}

/// Each patient's doses of doses.csv, patient by patient.
fn schedules(dir: &Path, n: usize) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(dir.join("doses.csv")).unwrap();
    (1..=n)
        .map(|i| {
            text.lines()
                .skip(1)
                .filter(|l| l.starts_with(&format!("{i},")))
                .map(|l| l.split_once(',').unwrap().1.to_string())
                .collect()
        })
        .collect()
}

#[test]
fn a_controller_that_measures_nothing_gives_the_typical_patients_plan_to_everyone() {
    let dir = tempfile::tempdir().unwrap();
    let args = |info: &'static str, measure: &'static str| {
        [
            "--population",
            "primary",
            "--patients",
            "4",
            "--seed",
            "2",
            "--policy",
            "paper",
            "--days",
            "2",
            "--information",
            info,
            "--measure",
            measure,
        ]
    };
    let (pop, pop_h, fitted) = (
        dir.path().join("p"),
        dir.path().join("ph"),
        dir.path().join("f"),
    );
    run(&args("population", "none"), &pop);
    run(&args("population", "hourly"), &pop_h);
    run(&args("fitted", "none"), &fitted);
    let same = schedules(&pop, 4);
    assert!(!same[0].is_empty());
    assert!(same.iter().all(|s| *s == same[0]), "{same:?}");
    // Measuring, the same design gives each patient its own doses; so does each patient's fit.
    let measured = schedules(&pop_h, 4);
    assert!(measured.iter().any(|s| *s != measured[0]), "{measured:?}");
    let own = schedules(&fitted, 4);
    assert!(own.iter().any(|s| *s != own[0]), "{own:?}");
    assert_eq!(json(&pop.join("trial.json"))["information"], "population");
}

#[test]
fn day_curves_during_the_run_are_the_same_for_any_thread_count_and_change_the_controllers_doses() {
    let dir = tempfile::tempdir().unwrap();
    let args = |measure: &[&'static str], threads: &'static str| {
        let mut a = vec![
            "--population",
            "primary",
            "--patients",
            "5",
            "--seed",
            "4",
            "--policy",
            "hc20",
            "--policy",
            "clinical",
            "--policy",
            "recommended",
            "--days",
            "4",
            "--sample-clock",
            "08:00,20:00",
            "--threads",
            threads,
            "--measure",
        ];
        a.extend_from_slice(measure);
        a
    };
    let (one, two, blind) = (
        dir.path().join("t1"),
        dir.path().join("t2"),
        dir.path().join("none"),
    );
    run(&args(&["day-curve-every", "2"], "1"), &one);
    run(&args(&["day-curve-every", "2"], "2"), &two);
    run(&args(&["none"], "2"), &blind);
    for f in [
        "patients.csv",
        "doses.csv",
        "samples.csv",
        "profile_counts.csv",
        "summary.json",
        "report.md",
        "trial.json",
    ] {
        assert_eq!(
            std::fs::read(one.join(f)).unwrap(),
            std::fs::read(two.join(f)).unwrap(),
            "{f}"
        );
    }
    assert_eq!(
        json(&one.join("trial.json"))["measure"],
        "day-curve-every 2"
    );
    let report = std::fs::read_to_string(one.join("report.md")).unwrap();
    assert!(report.contains("every 2 days of the run"), "{report}");
    // The same fits and patients: the fixed regimen's rows are the same, the controllers' doses
    // differ for some patient once they read the day curves of days 2 and 4.
    let rows = |d: &Path, policy: &str| -> Vec<String> {
        std::fs::read_to_string(d.join("doses.csv"))
            .unwrap()
            .lines()
            .filter(|l| l.split(',').nth(1) == Some(policy))
            .map(String::from)
            .collect()
    };
    assert_eq!(rows(&one, "hc20"), rows(&blind, "hc20"));
    for policy in ["clinical", "recommended"] {
        assert_ne!(rows(&one, policy), rows(&blind, policy), "{policy}");
        // Day 1 and 2 are decided before the first new curve (day 2's curve starts at 08:00,
        // after 07:30): the clinical design's day-1 doses cannot differ.
        let day1 = |d: &Path| -> Vec<String> {
            rows(d, policy)
                .into_iter()
                .filter(|l| l.split(',').nth(2) == Some("1"))
                .collect()
        };
        assert_eq!(day1(&one), day1(&blind), "{policy}");
    }
}

#[test]
fn merge_refuses_shards_of_other_information() {
    let dir = tempfile::tempdir().unwrap();
    let base = [
        "--population",
        "primary",
        "--patients",
        "4",
        "--seed",
        "1",
        "--policy",
        "hc20",
        "--policy",
        "paper",
        "--days",
        "2",
    ];
    let shard = |k: &str, extra: &[&'static str]| {
        let d = dir
            .path()
            .join(format!("s{}-{}", k.replace('/', "of"), extra.len()));
        let mut a = base.to_vec();
        a.extend(["--shard", k]);
        a.extend_from_slice(extra);
        run(&a, &d);
        d
    };
    let cases: [(&[&str], &str); 4] = [
        (&["--information", "oracle"], "information"),
        (&["--measure", "hourly"], "measure"),
        (&["--measure", "day-curve-every", "2"], "measure"),
        (&["--assay-cv", "0.2"], "day_curve"),
    ];
    let first = shard("1/2", &[]);
    for (other, field) in cases {
        let second = shard("2/2", other);
        let merged = dir.path().join("m");
        let o = hpa(&[
            "trial",
            "merge",
            first.to_str().unwrap(),
            second.to_str().unwrap(),
            "--out",
            merged.to_str().unwrap(),
        ]);
        assert!(!o.status.success(), "{other:?} merged");
        assert!(stderr(&o).contains(field), "{other:?}: {}", stderr(&o));
        assert!(!merged.exists());
        std::fs::remove_dir_all(&second).unwrap();
    }
}

#[test]
fn bad_information_flags_are_named_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let cases: [(&[&str], &str); 14] = [
        (
            &["--measure", "day-curve-every", "0"],
            "--measure `day-curve-every 0`: expected day-curve-every N with N a whole number of days >= 1",
        ),
        (
            &["--measure", "day-curve-every", "7"],
            "--measure day-curve-every 7: expected 1 to the trial's 6 days",
        ),
        (
            &["--measure", "day-curve-every"],
            "--measure `day-curve-every`: expected day-curve-every N",
        ),
        (
            &["--measure", "day-curve-every", "two"],
            "--measure `day-curve-every two`",
        ),
        (
            &[
                "--information",
                "oracle",
                "--measure",
                "day-curve-every",
                "2",
            ],
            "it needs --information fitted",
        ),
        (
            &["--day-curve", "08:00,12:00"],
            "--day-curve 2 sample times for 2 fitted parameters; at least 3",
        ),
        (&["--information", "psychic"], "--information `psychic`"),
        (&["--measure", "weekly"], "--measure `weekly`"),
        (&["--start-regimen", "hc30"], "--start-regimen `hc30`"),
        (&["--start-regimen", "regimen:8=5"], "--start-regimen"),
        (&["--day-curve", "25:00"], "--day-curve"),
        (&["--day-curve", "08:00,08:00"], "--day-curve"),
        (&["--assay-cv", "0"], "--assay-cv"),
        (&["--assay-loq-nmol-l", "-1"], "--assay-loq-nmol-l -1"),
    ];
    for (bad, needle) in cases {
        let mut a = vec![
            "trial",
            "--population",
            "primary",
            "--patients",
            "2",
            "--seed",
            "1",
            "--policy",
            "paper",
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(bad);
        let o = hpa(&a);
        assert!(!o.status.success(), "{bad:?} succeeded");
        let e = stderr(&o);
        assert!(e.contains(needle), "{bad:?}: {e}");
        assert!(!e.contains("panicked"), "{bad:?}: {e}");
        assert!(!out.exists(), "{bad:?} wrote {}", out.display());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}

#[test]
fn a_fit_that_fails_is_the_status_of_the_controller_rows_only() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    // Every value of every day curve below the limit: no fit is possible.
    run(
        &[
            "--population",
            "primary",
            "--patients",
            "3",
            "--seed",
            "1",
            "--policy",
            "hc20",
            "--policy",
            "paper",
            "--days",
            "2",
            "--assay-loq-nmol-l",
            "100000",
        ],
        &out,
    );
    let rows = patients(&out);
    assert_eq!(rows.len(), 6);
    for r in &rows {
        assert!(r["fit_w3"].is_empty() && r["fit_kappa"].is_empty(), "{r:?}");
        match r["policy"].as_str() {
            "hc20" => assert_eq!(r["status"], "ok"),
            _ => {
                assert!(r["status"].starts_with("failed: fit:"), "{r:?}");
                assert!(r["status"].contains("limit of quantification"), "{r:?}");
                assert!(r["rmse_ug_dl"].is_empty());
            }
        }
    }
    let s = json(&out.join("summary.json"));
    assert_eq!(s["policies"]["paper"]["failures"], 3);
    assert_eq!(s["policies"]["hc20"]["failures"], 0);
}

#[test]
fn day_curve_settings_without_a_fit_are_refused_by_name() {
    // Under oracle or population no arm draws or fits the day curve: a setting of it would be
    // silently ignored.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let run = |info: &str, flag: &str, value: &str| {
        let small = "--population primary-hc --patients 2 --seed 1 --policy hc20 --days 2";
        let mut args: Vec<&str> = vec!["trial"];
        args.extend(small.split(' '));
        args.extend([
            "--information",
            info,
            flag,
            value,
            "--out",
            out.to_str().unwrap(),
        ]);
        hpa(&args)
    };
    for (info, flag, value) in [
        ("oracle", "--day-curve", "08:00"),
        ("oracle", "--start-regimen", "hc25"),
        ("population", "--assay-cv", "0.5"),
        ("population", "--assay-loq-nmol-l", "5"),
    ] {
        let o = run(info, flag, value);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{e}");
        assert!(
            e.contains(&format!("{flag} ")) && e.contains(&format!("under `{info}`")),
            "{e}"
        );
        assert!(!out.exists());
    }
    // The same settings with the fit run.
    let o = run("fitted", "--assay-cv", "0.2");
    assert!(o.status.success(), "{}", stderr(&o));
}

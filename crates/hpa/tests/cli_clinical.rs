//! The clinical preset through the command line: the default of `hpa mpc`, `hpa next` and
//! `hpa trial`'s `clinical` policy; the physician's case against the standard regimen simulated
//! open loop by `hpa compare`; hard stops beyond the guideline refused without their override
//! and recorded with it; clinical settings refused for the QP presets; the history's own
//! 07:30 doses replayed by `hpa next`.

mod common;

use common::{csv_rows, hpa, stderr};
use serde_json::Value;

fn json(path: &std::path::Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn mpc(dir: &std::path::Path, extra: &[&str]) -> (std::process::Output, std::path::PathBuf) {
    let out = dir.join("run");
    let mut args = vec![
        "mpc",
        "--patient",
        "primary-hc",
        "--reference",
        "healthy",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    (hpa(&args), out)
}

#[test]
fn the_physicians_case_is_within_the_guideline_and_beats_the_standard_regimen() {
    let dir = tempfile::tempdir().unwrap();
    let (o, out) = mpc(
        dir.path(),
        &[
            "--dose-model",
            "oral",
            "--start-regimen",
            "07:30=10,12:00=5,17:00=5",
            "--dose-times",
            "07:30,12:00,17:00",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let s = json(&out.join("summary.json"));
    assert_eq!(s["preset"], "clinical", "the default preset");
    let c = &s["clinical"];
    assert_eq!(c["waking_time_below_3"], 0.0, "{c}");
    let (_, rows) = csv_rows(&std::fs::read_to_string(out.join("doses.csv")).unwrap());
    for day in 1..=6 {
        let of_day: Vec<f64> = rows
            .iter()
            .filter(|r| r[0] == day.to_string())
            .map(|r| r[2].parse().unwrap())
            .collect();
        let total: f64 = of_day.iter().sum();
        assert!((15.0..=25.0).contains(&total), "day {day}: {of_day:?}");
        assert!(
            of_day.iter().filter(|d| **d > 0.0).count() >= 2,
            "{of_day:?}"
        );
        assert!(
            of_day.iter().all(|d| *d <= of_day[0]),
            "largest first: {of_day:?}"
        );
    }
    // The standard 20 mg/day, simulated open loop by another workflow on the same patient.
    let cmp = dir.path().join("cmp.json");
    let o = hpa(&[
        "compare",
        "--patient",
        "primary-hc",
        "--regimen",
        "hc20",
        "--reference",
        "healthy",
        "--out",
        cmp.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let hc20 = &json(&cmp)["candidates"][0]["clinical"];
    let above = |v: &Value| v["time_above_zone"].as_f64().unwrap();
    assert!(above(c) <= above(hc20), "{c} vs hc20 {hc20}");
    assert!(
        hc20["waking_time_below_3"].as_f64().unwrap() > 0.0,
        "{hc20}"
    );
}

#[test]
fn a_stop_beyond_the_guideline_needs_its_override_which_is_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let (o, out) = mpc(dir.path(), &["--daily-max-mg", "30", "--days", "2"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("--daily-max-mg") && e.contains("override"),
        "{e}"
    );
    assert!(!out.exists(), "no partial output");
    let (o, out) = mpc(
        dir.path(),
        &[
            "--daily-max-mg",
            "30",
            "--override",
            "daily-max",
            "--days",
            "2",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let s = json(&out.join("summary.json"));
    let o = s["overrides"].as_array().unwrap();
    assert_eq!(o.len(), 1, "{s}");
    assert!(
        o[0].as_str().unwrap().contains("daily-max set to 30 mg"),
        "{o:?}"
    );
    assert_eq!(s["config"]["clinical"]["overrides"][0]["stop"], "daily-max");
    assert!(
        s["daily_totals_mg"]
            .as_array()
            .unwrap()
            .iter()
            .all(|t| t.as_f64().unwrap() <= 30.0)
    );
}

#[test]
fn clinical_settings_are_refused_for_the_qp_presets_and_checked_for_clinical() {
    let dir = tempfile::tempdir().unwrap();
    for (extra, flag) in [
        (
            vec!["--preset", "recommended", "--waking", "08:00-20:00"],
            "--waking",
        ),
        (
            vec!["--preset", "paper", "--override", "daily-max"],
            "--override",
        ),
        (vec!["--waking", "20:00-08:00"], "--waking"),
        (vec!["--bedtime", "25:00"], "--bedtime"),
        (vec!["--largest-first", "maybe"], "--largest-first"),
        (vec!["--override", "bedtime-ish"], "--override"),
        (vec!["--min-doses-per-day", "1"], "--min-doses-per-day"),
        (vec!["--max-daily-change-mg", "10"], "--max-daily-change-mg"),
        (vec!["--horizon", "20"], "--horizon"),
        (vec!["--w-u", "0.01"], "--w-u"),
        (vec!["--max-low-risk", "0.2"], "--max-low-risk"),
    ] {
        let (o, out) = mpc(dir.path(), &extra);
        assert!(!o.status.success(), "{extra:?}");
        assert!(stderr(&o).contains(flag), "{extra:?}: {}", stderr(&o));
        assert!(!out.exists());
    }
}

#[test]
fn a_patient_on_nothing_or_too_little_gets_the_guideline_dose_from_day_1() {
    for current in ["none", "07:30=5,12:00=2.5"] {
        let dir = tempfile::tempdir().unwrap();
        let (o, out) = mpc(dir.path(), &["--start-regimen", current, "--days", "3"]);
        assert!(o.status.success(), "{current}: {}", stderr(&o));
        let s = json(&out.join("summary.json"));
        for t in s["daily_totals_mg"].as_array().unwrap() {
            let t = t.as_f64().unwrap();
            assert!((15.0..=25.0).contains(&t), "{current}: {s}");
        }
        assert_eq!(s["clinical"]["zero_dose_days"], 0);
    }
}

#[test]
fn next_replays_a_history_dosed_at_0730_and_keeps_dosing_after_one_high_reading() {
    let dir = tempfile::tempdir().unwrap();
    let doses = dir.path().join("doses.csv");
    std::fs::write(
        &doses,
        "day,time,dose_mg\n1,07:30,10\n1,12:00,5\n1,17:00,5\n2,07:30,10\n2,12:00,5\n2,17:00,5\n",
    )
    .unwrap();
    let measured = dir.path().join("measured.csv");
    std::fs::write(&measured, "day,time,cortisol_ug_dl\n2,22:00,20\n").unwrap();
    let o = hpa(&[
        "next",
        "--patient",
        "primary-hc",
        "--reference",
        "healthy",
        "--doses",
        doses.to_str().unwrap(),
        "--measurements",
        measured.to_str().unwrap(),
        "--days",
        "30",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (h, rows) = csv_rows(&String::from_utf8_lossy(&o.stdout));
    assert_eq!(h.join(","), "day,clock,dose_mg");
    assert_eq!(rows.len(), 90, "three doses a day for 30 days");
    let mut daily = std::collections::BTreeMap::<u32, f64>::new();
    for r in &rows {
        assert!(
            ["07:30", "12:00", "17:00"].contains(&r[1].as_str()),
            "{r:?}"
        );
        *daily.entry(r[0].parse().unwrap()).or_default() += r[2].parse::<f64>().unwrap();
    }
    // Never a day without hydrocortisone; within the guideline; the taper from 20 mg/day is at
    // most 5 mg a day.
    let mut previous = 20.0;
    for (day, total) in &daily {
        assert!((15.0..=25.0).contains(total), "day {day}: {total}");
        assert!((total - previous).abs() <= 5.0 + 1e-9, "day {day}: {total}");
        previous = *total;
    }
}

#[test]
fn the_clinical_trial_policy_keeps_every_hard_stop_and_reports_the_clinical_measures() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("trial");
    let o = hpa(&[
        "trial",
        "--population",
        "primary-hc",
        "--patients",
        "4",
        "--seed",
        "5",
        "--policy",
        "hc20",
        "--policy",
        "clinical",
        "--days",
        "3",
        "--reference",
        "healthy",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(out.join("patients.csv")).unwrap();
    let (h, rows) = csv_rows(&text);
    let col = |k: &str| {
        h.iter()
            .position(|c| c == k)
            .unwrap_or_else(|| panic!("{k}"))
    };
    let clinical: Vec<&Vec<String>> = rows.iter().filter(|r| r[1] == "clinical").collect();
    assert_eq!(clinical.len(), 4);
    for r in clinical {
        assert_eq!(r[col("status")], "ok");
        for k in [
            "hard_stop_violations",
            "limit_violations",
            "zero_dose_days",
            "once_daily_days",
        ] {
            assert_eq!(r[col(k)].parse::<f64>().unwrap(), 0.0, "{k}: {r:?}");
        }
        let mean: f64 = r[col("mean_daily_mg")].parse().unwrap();
        assert!((15.0..=25.0).contains(&mean), "{r:?}");
        assert!(r[col("min_doses_per_day")].parse::<f64>().unwrap() >= 2.0);
    }
    let s = json(&out.join("summary.json"));
    assert!(
        s["policies"]["clinical"]["waking_time_below_3"]["mean"].is_number(),
        "{s}"
    );
}

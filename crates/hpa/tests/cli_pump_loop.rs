//! `hpa mpc --formulation pump --sensor interstitial`: the plan row, every sample and the
//! summary with the limits' counts; an outage runs the programmed basal; bad flags are refused
//! by name, with a non-zero exit and no output folder.

mod common;

use common::{csv_rows, hpa, stderr};

const RATES: &str = "start,end,mg_per_h\n00:00,02:00,0.2\n02:00,04:00,0.9\n04:00,08:00,1.6\n\
                     08:00,12:00,0.8\n12:00,16:00,0.6\n16:00,19:00,0.6\n19:00,24:00,0.4\n";

fn pump_loop(dir: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let out = dir.join("run");
    let mut args = vec![
        "mpc",
        "--patient",
        "primary-hc",
        "--reference",
        "healthy",
        "--formulation",
        "pump",
        "--sensor",
        "interstitial",
        "--days",
        "3",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    hpa(&args)
}

#[test]
fn the_loop_writes_its_plan_samples_and_summary_and_runs_the_basal_in_an_outage() {
    let dir = tempfile::tempdir().unwrap();
    let rates = dir.path().join("rates.csv");
    std::fs::write(&rates, RATES).unwrap();
    let o = pump_loop(
        dir.path(),
        &[
            "--rates",
            rates.to_str().unwrap(),
            "--sensor-outage",
            "2@00:00-06:00",
            "--seed",
            "4",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let run = dir.path().join("run");
    let plan = std::fs::read_to_string(run.join("plan.csv")).unwrap();
    assert!(plan.starts_with("formulation,plan,daily_mg") && plan.contains("\npump,"));
    let (header, rows) = csv_rows(&std::fs::read_to_string(run.join("pump_loop.csv")).unwrap());
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    assert_eq!(rows.len(), 3 * 72);
    let basal = |clock: &str| match &clock[..2] {
        "00" | "01" => 0.2,
        "02" | "03" => 0.9,
        "04" | "05" | "06" | "07" => 1.6,
        _ => unreachable!(),
    };
    for r in &rows[72..90] {
        assert_eq!(r[col("mode")], "fallback");
        assert_eq!(r[col("cause")], "outage");
        assert_eq!(r[col("reading_ug_dl")], "");
        let rate: f64 = r[col("rate_mg_per_h")].parse().unwrap();
        assert_eq!(rate, basal(&r[col("clock")]), "{r:?}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("pump_loop.json")).unwrap())
            .unwrap();
    assert_eq!(summary["minutes_above_max_rate"], 0);
    assert_eq!(summary["window_violations"], 0);
    assert_eq!(summary["program"]["source"], "rates");
    assert!(
        summary["fallback_minutes_by_cause"]["outage"]
            .as_f64()
            .unwrap()
            >= 360.0
    );
    assert!(summary["loop"]["waking_time_below_3"].is_number());
    assert!(summary["open_loop"]["waking_time_below_3"].is_number());
    // Every delivered rate is on 0.1 mg/h and at most the 3 mg/h default.
    for r in &rows {
        let rate: f64 = r[col("rate_mg_per_h")].parse().unwrap();
        assert!(rate <= 3.0 && ((rate * 10.0) - (rate * 10.0).round()).abs() < 1e-9);
    }
}

#[test]
fn bad_flags_are_refused_by_name_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    for (extra, needle) in [
        (vec!["--sensor-min", "7"], "--sensor-min 7"),
        (vec!["--sensor-lag-min", "-1"], "--sensor-lag-min -1"),
        (vec!["--sensor-noise-cv", "2"], "--sensor-noise-cv 2"),
        (vec!["--sensor-dropout", "1.5"], "--sensor-dropout 1.5"),
        (vec!["--sensor-outage", "06:00-01:00"], "--sensor-outage"),
        (
            vec!["--max-rate-mg-per-h", "0.25"],
            "--max-rate-mg-per-h 0.25",
        ),
        (vec!["--max-rate-mg-per-h", "9"], "--max-rate-mg-per-h 9"),
        (vec!["--window-h", "0.1"], "--window-h 0.1"),
        (vec!["--window-max-mg", "0"], "--window-max-mg 0"),
        // Below what the program alone gives in its busiest 4 h: the window would cut the basal.
        (
            vec!["--window-h", "4", "--window-max-mg", "5"],
            "--window-max-mg 5 mg in 4 h: the program alone delivers",
        ),
        (vec!["--stale-min", "5"], "--stale-min 5"),
        (vec!["--sensor", "saliva"], "--sensor"),
    ] {
        let o = pump_loop(dir.path(), &extra);
        let e = stderr(&o);
        assert!(!o.status.success() && e.contains(needle), "{extra:?}: {e}");
        assert!(!dir.path().join("run").exists(), "{extra:?}");
    }
    // Not the pump, no folder, a sensor flag without the sensor.
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary-hc",
        "--reference",
        "healthy",
        "--formulation",
        "ir",
        "--sensor",
        "interstitial",
        "--out",
        dir.path().join("run").to_str().unwrap(),
    ]);
    assert!(!o.status.success() && stderr(&o).contains("--sensor interstitial with the ir"));
    let base = [
        "mpc",
        "--patient",
        "primary-hc",
        "--reference",
        "healthy",
        "--formulation",
        "pump",
    ];
    let o = hpa(&[&base[..], &["--sensor", "interstitial"]].concat());
    assert!(!o.status.success() && stderr(&o).contains("give --out DIR"));
    let o = hpa(&[&base[..], &["--sensor-min", "20"]].concat());
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("--sensor <interstitial>"),
        "{e}"
    );
    assert!(!dir.path().join("run").exists());
}

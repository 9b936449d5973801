//! The pump loop as a trial policy (`pump-loop:standard|clinical|FILE`): bad ones are refused
//! naming the policy without output; it keeps its limits, records its program file, lifts the
//! waking time below 3 µg/dL of a low open-loop program on the same patients, and its files are
//! the same for one and two threads.

mod common;

use std::path::Path;

use common::{hpa, stderr};

/// A flat 0.3 mg/h (7.2 mg/day): too little for most patients.
const LOW_CSV: &str = "start,end,mg_per_h\n00:00,24:00,0.3\n";

/// Run a 6-patient, 3-day trial of `policies` (plus `extra` flags) into `out`.
fn trial(policies: &[&str], extra: &[&str], out: &Path) -> std::process::Output {
    let mut args = vec![
        "trial",
        "--population",
        "primary-hc",
        "--patients",
        "6",
        "--seed",
        "3",
        "--days",
        "3",
    ];
    for p in policies {
        args.extend(["--policy", p]);
    }
    args.extend_from_slice(extra);
    if !extra.contains(&"--information") {
        args.extend(["--information", "oracle"]);
    }
    args.extend(["--out", out.to_str().unwrap()]);
    hpa(&args)
}

fn ok(o: std::process::Output) {
    assert!(o.status.success(), "{}", stderr(&o));
}

/// patients.csv rows as (policy, column → value).
fn rows(dir: &Path) -> Vec<std::collections::HashMap<String, String>> {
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

fn number(r: &std::collections::HashMap<String, String>, c: &str) -> f64 {
    r[c].parse().unwrap()
}

#[test]
fn bad_pump_loop_policies_are_refused_naming_the_policy() {
    let dir = tempfile::tempdir().unwrap();
    let bad_rate = dir.path().join("bad.csv");
    std::fs::write(&bad_rate, "start,end,mg_per_h\n00:00,08:00,0.25\n").unwrap();
    let bad_rate = format!("pump-loop:{}", bad_rate.display());
    let missing = format!("pump-loop:{}", dir.path().join("none.csv").display());
    for (policy, extra, needle) in [
        (
            "pump-loop:",
            &[][..],
            "expected pump-loop:standard, pump-loop:clinical",
        ),
        (&missing, &[], "none.csv"),
        (&bad_rate, &[], "resolution of 0.1 mg/h"),
        (
            "pump-loop:standard",
            &["--dose-model", "bolus"],
            "the pump formulation releases into the depot of the oral dose model",
        ),
        (
            "pump-loop:clinical",
            &["--dose-model", "bolus"],
            "not the bolus model's instant rise",
        ),
    ] {
        let out = dir.path().join("out");
        let o = trial(&[policy], extra, &out);
        let e = stderr(&o);
        assert!(!o.status.success(), "{policy}: accepted");
        assert!(e.contains(&format!("`{policy}`")), "{policy}: {e}");
        assert!(e.contains(needle), "{policy}: {e}");
        assert!(!out.exists(), "{policy}: wrote output");
    }
}

#[test]
fn the_loop_keeps_its_limits_and_lifts_a_low_program_s_waking_time_below_3() {
    let dir = tempfile::tempdir().unwrap();
    let low = dir.path().join("low.csv");
    std::fs::write(&low, LOW_CSV).unwrap();
    let (open, looped) = (
        format!("pump:{}", low.display()),
        format!("pump-loop:{}", low.display()),
    );
    let out = dir.path().join("t");
    let policies = ["pump:standard", "pump-loop:standard", &open, &looped];
    ok(trial(&policies, &[], &out));
    let rows = rows(&out);
    assert_eq!(rows.len(), 6 * policies.len());
    for r in &rows {
        assert_eq!(r["status"], "ok", "{r:?}");
        assert_eq!(number(r, "limit_violations"), 0.0, "{r:?}");
        if r["policy"].starts_with("pump-loop") {
            // The loop's infusion is counted: the default limits allow at most 30 mg a day.
            let mg = number(r, "mean_daily_mg");
            assert!(mg > 0.0 && mg <= 30.0 + 1e-9, "{r:?}");
        }
    }
    let mean = |p: &str, c: &str| {
        let v: Vec<f64> = rows
            .iter()
            .filter(|r| r["policy"] == p)
            .map(|r| number(r, c))
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let w = "waking_time_below_3";
    assert!(mean(&looped, w) <= mean(&open, w), "{rows:?}");
    assert!(mean("pump-loop:standard", w) <= mean("pump:standard", w));
    // The low program leaves waking time below 3 µg/dL for the loop to lift.
    assert!(mean(&open, w) > 0.0, "{rows:?}");
    assert!(mean(&looped, w) < mean(&open, w));
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("trial.json")).unwrap()).unwrap();
    let files = manifest["policy_files"].as_array().unwrap();
    let sha = |p: &str| {
        files
            .iter()
            .find(|f| f["policy"] == p)
            .map(|f| f["sha256"].as_str().unwrap().to_string())
    };
    assert_eq!(sha(&looped).unwrap().len(), 64, "{files:?}");
    assert_eq!(sha(&looped), sha(&open));
}

#[test]
fn pump_loop_files_are_identical_for_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let policies = ["pump-loop:standard", "pump-loop:clinical"];
    let (one, two) = (dir.path().join("t1"), dir.path().join("t2"));
    let extra = ["--information", "population"];
    ok(trial(
        &policies,
        &[&extra[..], &["--threads", "1"]].concat(),
        &one,
    ));
    ok(trial(
        &policies,
        &[&extra[..], &["--threads", "2"]].concat(),
        &two,
    ));
    let names = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(&one), names(&two));
    for n in names(&one) {
        assert!(
            std::fs::read(one.join(&n)).unwrap() == std::fs::read(two.join(&n)).unwrap(),
            "{n} differs"
        );
    }
}

//! `hpa trial` and `hpa trial merge`: byte-identical files for any thread count and for shards
//! merged; every dose within random limits (checked here from doses.csv, independently of the
//! summary's count); a failing patient recorded, not fatal; bad arguments rejected with nothing
//! written.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{hpa, stderr};

/// Every file of a folder: name → bytes.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect()
}

fn trial(extra: &[&str], out: &Path) {
    let mut args = vec![
        "trial",
        "--population",
        "primary-hc",
        "--patients",
        "7",
        "--seed",
        "42",
        "--policy",
        "hc20",
        "--policy",
        "recommended",
        "--days",
        "2",
        "--sample-clock",
        "08:00,23:00",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = hpa(&args);
    assert!(o.status.success(), "{}", stderr(&o));
}

fn assert_same(a: &Path, b: &Path) {
    let (fa, fb) = (files(a), files(b));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (name, bytes) in &fa {
        assert!(bytes == &fb[name], "{name} differs");
    }
}

#[test]
fn files_are_identical_for_one_and_two_threads_and_for_merged_shards() {
    let dir = tempfile::tempdir().unwrap();
    let (one, two) = (dir.path().join("t1"), dir.path().join("t2"));
    trial(&["--threads", "1"], &one);
    trial(&["--threads", "2"], &two);
    assert_same(&one, &two);
    let names: Vec<String> = files(&one).into_keys().collect();
    for f in [
        "patients.csv",
        "doses.csv",
        "samples.csv",
        "summary.json",
        "report.md",
        "fig_last_day_band.png",
    ] {
        assert!(names.iter().any(|n| n == f), "{f} missing: {names:?}");
    }
    let patients = std::fs::read_to_string(one.join("patients.csv")).unwrap();
    let mut lines = patients.lines();
    // primary-hc is simulated with its default, oral dose model and binding kinetics: ka and F
    // are drawn, and CBG, the free-cortisol volume and clearance in place of w3 and kappa; the
    // controller is designed on a fit of the clearance, volume and ka to each patient's day
    // curve (the default information), written beside the truth.
    assert_eq!(
        lines.next().unwrap(),
        "patient,policy,k0,k1,k2,ka,F,cbg,v_free,cl_free,fit_cl_free,fit_v_free,fit_ka,rmse_ug_dl,time_in_range,time_below_3,time_above_25,min_cortisol_ug_dl,max_cortisol_ug_dl,mean_daily_mg,waking_time_below_3,time_below_zone,time_above_zone,min_waking_cortisol_ug_dl,zero_dose_days,once_daily_days,min_doses_per_day,max_doses_per_day,hard_stop_violations,below_3_at_0700,cortisol_0700_ug_dl,limit_violations,status"
    );
    let order: Vec<(String, String)> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].to_string(), f[1].to_string())
        })
        .collect();
    assert_eq!(order.len(), 14);
    assert_eq!(order[0], ("1".into(), "hc20".into()));
    assert_eq!(order[1], ("1".into(), "recommended".into()));
    assert_eq!(order[13], ("7".into(), "recommended".into()));
    // 7 patients × 2 policies × 2 days × 2 clocks.
    let samples = std::fs::read_to_string(one.join("samples.csv")).unwrap();
    assert_eq!(samples.lines().count(), 1 + 7 * 2 * 2 * 2);

    // Shards 1/3 … 3/3 (given to merge out of order) give the unsharded files.
    let mut shard_dirs = Vec::new();
    for k in 1..=3 {
        let d = dir.path().join(format!("s{k}"));
        trial(&["--shard", &format!("{k}/3")], &d);
        shard_dirs.push(d);
    }
    let merged = dir.path().join("merged");
    let o = hpa(&[
        "trial",
        "merge",
        shard_dirs[2].to_str().unwrap(),
        shard_dirs[0].to_str().unwrap(),
        shard_dirs[1].to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same(&one, &merged);

    // A missing shard is an error that writes nothing.
    let bad = dir.path().join("bad");
    let o = hpa(&[
        "trial",
        "merge",
        shard_dirs[0].to_str().unwrap(),
        shard_dirs[2].to_str().unwrap(),
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("shards"), "{}", stderr(&o));
    assert!(!bad.exists());
}

/// A small deterministic generator for the test's random limits.
fn lcg(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*state >> 11) as f64 / (1u64 << 53) as f64
}

#[test]
fn every_mpc_dose_respects_random_limits_and_the_summary_counts_zero_violations() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = 7u64;
    for case in 0..4 {
        let step = [2.5, 5.0][(lcg(&mut rng) * 2.0) as usize];
        let max_dose = step * (1.0 + (lcg(&mut rng) * 4.0).floor());
        let daily_max = (max_dose * (1.0 + lcg(&mut rng) * 2.0)).round();
        let population = ["primary", "secondary-hc", "primary-hc", "secondary"][case];
        let reference = ["10", "sin", "15", "7"][case];
        let out = dir.path().join(format!("c{case}"));
        let (s, m, d) = (
            step.to_string(),
            max_dose.to_string(),
            daily_max.to_string(),
        );
        let o = hpa(&[
            "trial",
            "--population",
            population,
            "--patients",
            "4",
            "--seed",
            &case.to_string(),
            "--policy",
            "paper",
            "--policy",
            "recommended",
            "--days",
            "2",
            "--reference",
            reference,
            "--dose-step-mg",
            &s,
            "--max-dose-mg",
            &m,
            "--daily-max-mg",
            &d,
            "--dose-model",
            if case % 2 == 0 { "bolus" } else { "oral" },
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let doses = std::fs::read_to_string(out.join("doses.csv")).unwrap();
        let mut daily: BTreeMap<(String, String, String), f64> = BTreeMap::new();
        for line in doses.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let mg: f64 = f[4].parse().unwrap();
            assert!(
                mg > 0.0 && mg <= max_dose + 1e-9,
                "case {case}: {line} > {max_dose}"
            );
            let k = mg / step;
            assert!(
                (k - k.round()).abs() < 1e-9,
                "case {case}: {line} off step {step}"
            );
            *daily
                .entry((f[0].into(), f[1].into(), f[2].into()))
                .or_default() += mg;
        }
        for (key, total) in daily {
            assert!(
                total <= daily_max + 1e-9,
                "case {case}: {key:?} {total} > {daily_max}"
            );
        }
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
        for p in ["paper", "recommended"] {
            assert_eq!(
                summary["policies"][p]["limit_violations"], 0,
                "case {case} {p}"
            );
            assert_eq!(summary["policies"][p]["failures"], 0, "case {case} {p}");
        }
    }
}

#[test]
fn a_regimen_above_the_limits_is_counted_as_violations() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let o = hpa(&[
        "trial",
        "--population",
        "secondary",
        "--patients",
        "2",
        "--seed",
        "1",
        "--policy",
        "regimen:08:00=20,20:00=15",
        "--days",
        "2",
        "--max-dose-mg",
        "15",
        "--daily-max-mg",
        "30",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    // Per patient and day: the 20 mg dose and the 35 mg day → 2 × 2 days × 2 patients.
    assert_eq!(
        summary["policies"]["regimen:08:00=20,20:00=15"]["limit_violations"],
        8
    );
}

#[test]
fn a_failing_patient_is_recorded_and_the_trial_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    // psi < 1 with a spread of k0: some patients have no equilibrium.
    let pop = dir.path().join("pop.toml");
    std::fs::write(
        &pop,
        "base = \"primary\"\n[median]\npsi = 0.3\n[cv]\nk0 = 1.0\n",
    )
    .unwrap();
    let out = dir.path().join("t");
    let o = hpa(&[
        "trial",
        "--population",
        pop.to_str().unwrap(),
        "--patients",
        "8",
        "--seed",
        "1",
        "--policy",
        "hc20",
        "--policy",
        "recommended",
        "--days",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut rdr = csv::Reader::from_path(out.join("patients.csv")).unwrap();
    let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 16);
    let failed: Vec<&csv::StringRecord> = rows
        .iter()
        .filter(|r| r[r.len() - 1].starts_with("failed:"))
        .collect();
    assert!(!failed.is_empty(), "no failing patient");
    assert!(failed.len() < rows.len(), "every patient failed");
    assert!(
        failed
            .iter()
            .all(|r| r[r.len() - 1].contains("equilibrium"))
    );
    assert!(
        failed.iter().all(|r| r[3].is_empty()),
        "failed row has metrics"
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let n_hc20 = failed.iter().filter(|r| &r[1] == "hc20").count();
    assert_eq!(summary["policies"]["hc20"]["failures"], n_hc20);
}

#[test]
fn bad_arguments_are_clear_errors_that_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let unknown = dir.path().join("unknown.toml");
    std::fs::write(&unknown, "base = \"primary\"\nspread = 1\n[cv]\nw3 = 0.2\n").unwrap();
    let unknown_param = dir.path().join("param.toml");
    std::fs::write(&unknown_param, "base = \"primary\"\n[cv]\nw4 = 0.2\n").unwrap();
    let negative = dir.path().join("negative.toml");
    std::fs::write(&negative, "base = \"primary\"\n[cv]\nw3 = -0.2\n").unwrap();
    let out = dir.path().join("t");
    let o = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--patients", "0"], "--patients 0"),
        // The shard range once wrapped around: 0 patients, exit 0.
        (
            vec!["--patients", "18446744073709551615"],
            "--patients 18446744073709551615: at most 10000000",
        ),
        (
            vec!["--patients", "1000000000"],
            "at most 10000000 patients",
        ),
        (vec!["--shard", "3/2"], "--shard `3/2`"),
        (vec!["--shard", "0/2"], "--shard `0/2`"),
        (vec!["--policy", "hc30"], "--policy `hc30`"),
        (vec!["--policy", "regimen:8=5"], "regimen"),
        (vec!["--population", "tertiary"], "tertiary"),
        (
            vec!["--population", unknown.to_str().unwrap()],
            "unknown key `spread`",
        ),
        (
            vec!["--population", unknown_param.to_str().unwrap()],
            "`w4`",
        ),
        (vec!["--population", negative.to_str().unwrap()], "≥ 0"),
        (vec!["--days", "0"], "--days 0"),
        (vec!["--max-dose-mg", "-5"], "--max-dose-mg -5"),
        (vec!["--sample-clock", "25:00"], "--sample-clock"),
        (vec!["--threads", "0"], "--threads 0"),
        // A million threads took minutes to start and never ran.
        (
            vec!["--threads", "1000000"],
            "--threads 1000000: expected 1 to 1024",
        ),
    ];
    for (bad, needle) in cases {
        let mut flags = vec![
            ("--population", "primary"),
            ("--patients", "3"),
            ("--seed", "1"),
            ("--policy", "hc20"),
            ("--out", o),
        ];
        match flags.iter_mut().find(|f| f.0 == bad[0]) {
            Some(f) => f.1 = bad[1],
            None => flags.push((bad[0], bad[1])),
        }
        let mut args = vec!["trial"];
        for (k, v) in flags {
            args.extend([k, v]);
        }
        let r = hpa(&args);
        assert!(!r.status.success(), "{bad:?} succeeded");
        let e = stderr(&r);
        assert!(e.contains(needle), "{bad:?}: {e}");
        assert!(!e.contains("panicked"), "{bad:?}: {e}");
        assert!(!out.exists(), "{bad:?} wrote {}", out.display());
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            3,
            "{bad:?} left files"
        );
    }
    // An output folder that holds anything is never written into.
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let r = hpa(&[
        "trial",
        "--population",
        "primary",
        "--patients",
        "2",
        "--seed",
        "1",
        "--policy",
        "hc20",
        "--out",
        o,
    ]);
    assert!(!r.status.success());
    assert!(stderr(&r).contains("not an empty folder"), "{}", stderr(&r));
    assert_eq!(files(&out).len(), 1);
}

#[test]
fn the_report_names_the_days_its_metrics_are_over() {
    // Day 1 is left out as the start, except in a one-day run, which has only day 1.
    let dir = tempfile::tempdir().unwrap();
    for (days, over) in [
        ("1", "Metrics are over day 1 "),
        ("3", "Metrics are over day 2 to the end "),
    ] {
        let out = dir.path().join(days);
        let mut args = vec!["trial", "--days", days, "--out", out.to_str().unwrap()];
        args.extend("--population primary-hc --patients 2 --seed 1 --policy hc20".split(' '));
        let o = hpa(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let report = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert!(report.contains(over), "--days {days}: {report}");
        assert!(!report.contains("from day 2"), "--days {days}: {report}");
    }
}

//! The `hpa mpc` and `hpa linearize` command lines: the files and their exact headers, the
//! summary's keys, and bad input giving a clear message naming the flag, a non-zero exit and no
//! output folder.

mod common;

use common::{csv_rows, hpa, stderr};

#[test]
fn mpc_writes_trajectory_doses_and_summary_that_agree() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary",
        "--reference",
        "sin",
        "--preset",
        "recommended",
        "--days",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (h, traj) = csv_rows(&std::fs::read_to_string(out.join("trajectory.csv")).unwrap());
    assert_eq!(h.join(","), "t_min,crh,acth,cortisol,reference,dose_mg");
    assert_eq!(traj.len(), 2 * 1440 + 1);
    let (h, doses) = csv_rows(&std::fs::read_to_string(out.join("doses.csv")).unwrap());
    assert_eq!(h.join(","), "day,clock,dose_mg");
    let clocks: Vec<(&str, &str)> = doses
        .iter()
        .map(|r| (r[0].as_str(), r[1].as_str()))
        .collect();
    assert_eq!(
        clocks,
        [
            ("1", "08:00"),
            ("1", "14:00"),
            ("1", "20:00"),
            ("2", "08:00"),
            ("2", "14:00"),
            ("2", "20:00")
        ]
    );
    // The doses of doses.csv are the doses of the trajectory at those minutes.
    for (i, r) in doses.iter().enumerate() {
        let t = (i / 3) * 1440 + [480, 840, 1200][i % 3];
        assert_eq!(traj[t][5], r[2], "minute {t}");
        assert_eq!(traj[t][0], t.to_string());
    }
    // sin reference at 14:00 is 15.
    assert_eq!(traj[840][4].parse::<f64>().unwrap(), 15.0);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "preset",
        "rmse_ug_dl",
        "mean_cortisol_ug_dl",
        "min_cortisol_ug_dl",
        "max_cortisol_ug_dl",
        "time_in_range",
        "daily_totals_mg",
        "feasible",
        "notes",
        "solver",
    ] {
        assert!(s.get(key).is_some(), "summary has no `{key}`");
    }
    assert_eq!(s["preset"], "recommended");
    assert_eq!(s["feasible"], true);
    let totals: Vec<f64> = s["daily_totals_mg"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    for (day, total) in totals.iter().enumerate() {
        let from_csv: f64 = doses[day * 3..day * 3 + 3]
            .iter()
            .map(|r| r[2].parse::<f64>().unwrap())
            .sum();
        assert_eq!(*total, from_csv);
        assert!(*total <= 30.0);
    }
    // RMSE recomputed from the trajectory, minutes 1440..=2880.
    let se: f64 = traj[1440..]
        .iter()
        .map(|r| {
            let e = r[3].parse::<f64>().unwrap() - r[4].parse::<f64>().unwrap();
            e * e
        })
        .sum();
    let rmse = (se / (traj.len() - 1440) as f64).sqrt();
    assert!((rmse - s["rmse_ug_dl"].as_f64().unwrap()).abs() < 1e-9);
    assert_eq!(s["solver"]["fallbacks"], 0);
}

#[test]
fn mpc_paper_preset_with_overrides_and_an_infeasible_reference_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p");
    let o = hpa(&[
        "mpc",
        "--patient",
        "secondary",
        "--reference",
        "15",
        "--preset",
        "paper",
        "--days",
        "2",
        "--quantize",
        "exact",
        "--dose-step-mg",
        "2.5",
        "--max-dose-mg",
        "10",
        "--daily-max-mg",
        "20",
        "--dose-times",
        "07:00,12:00",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["preset"], "paper");
    assert_eq!(s["feasible"], false);
    assert!(
        s["notes"][0]
            .as_str()
            .unwrap()
            .contains("highest sustainable")
    );
    let (_, doses) = csv_rows(&std::fs::read_to_string(out.join("doses.csv")).unwrap());
    assert_eq!(doses.len(), 4);
    for r in &doses {
        assert!(r[1] == "07:00" || r[1] == "12:00");
        let d: f64 = r[2].parse().unwrap();
        assert!(d <= 10.0 && (d / 2.5).fract() == 0.0, "{d}");
    }
}

#[test]
fn mpc_reads_a_reference_table_file() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("ref.csv");
    std::fs::write(&f, "t_min,cortisol\n0,6\n480,14\n1200,8\n").unwrap();
    let out = dir.path().join("t");
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary",
        "--reference",
        f.to_str().unwrap(),
        "--days",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (_, traj) = csv_rows(&std::fs::read_to_string(out.join("trajectory.csv")).unwrap());
    assert_eq!(traj[480][4].parse::<f64>().unwrap(), 14.0);
    assert_eq!(traj[240][4].parse::<f64>().unwrap(), 10.0);
}

#[test]
fn bad_mpc_input_names_the_flag_exits_non_zero_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let bad_ref = dir.path().join("bad.csv");
    std::fs::write(&bad_ref, "t_min,cortisol\n0,5\n0,6\n").unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--reference", "high"], "reference"),
        (vec!["--reference=-3"], "reference"),
        (vec!["--reference", bad_ref.to_str().unwrap()], "row 2"),
        (vec!["--reference", "10", "--preset", "best"], "preset"),
        (vec!["--reference", "10", "--horizon", "0"], "--horizon"),
        (
            vec!["--reference", "10", "--control-horizon", "0"],
            "--control-horizon",
        ),
        (vec!["--reference", "10", "--ts-min", "7"], "--ts-min"),
        (
            vec!["--reference", "10", "--dose-times", "08:30"],
            "--dose-times",
        ),
        (
            vec!["--reference", "10", "--dose-times", "25:00"],
            "--dose-times",
        ),
        (vec!["--reference", "10", "--days", "0"], "--days"),
        (
            vec!["--reference", "10", "--max-dose-mg=-5"],
            "--max-dose-mg",
        ),
        (
            vec!["--reference", "10", "--daily-max-mg", "nan"],
            "--daily-max-mg",
        ),
        (
            vec!["--reference", "10", "--dose-step-mg", "0"],
            "--dose-step-mg",
        ),
        (vec!["--reference", "10", "--quantize", "floor"], "quantize"),
        (vec!["--reference", "10", "--dose-model", "iv"], "dose"),
        (vec!["--reference", "10", "--noise-sd=-1"], "--noise-sd"),
        // A negative value after a space is the flag's value, not an unknown argument.
        (
            vec!["--reference", "10", "--noise-sd", "-1"],
            "--noise-sd -1",
        ),
        (
            vec![
                "--reference",
                "10",
                "--preset",
                "recommended",
                "--w-u",
                "-1",
            ],
            "--w-u -1",
        ),
        (
            vec!["--reference", "10", "--max-dose-mg", "-5"],
            "--max-dose-mg -5",
        ),
        (vec!["--reference", "-5"], "0 to 100"),
    ];
    for (i, (extra, needle)) in cases.iter().enumerate() {
        let out = dir.path().join(format!("out{i}"));
        let mut args = vec!["mpc", "--patient", "primary"];
        args.extend(extra.iter());
        args.extend(["--out", out.to_str().unwrap()]);
        let o = hpa(&args);
        let e = stderr(&o);
        assert!(!o.status.success(), "{extra:?} succeeded");
        assert!(
            e.contains(needle),
            "{extra:?}: `{e}` does not name `{needle}`"
        );
        assert!(!e.contains("panicked"), "{e}");
        assert!(!out.exists(), "{extra:?} left an output folder");
    }
}

#[test]
fn linearize_prints_the_design_model_and_ad_is_consistent() {
    let o = hpa(&["linearize", "--patient", "primary", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in ["operating_point", "a", "ad", "bd", "c", "eigenvalues"] {
        assert!(v.get(key).is_some(), "no `{key}`");
    }
    let m = |k: &str| -> Vec<Vec<f64>> {
        v[k].as_array()
            .unwrap()
            .iter()
            .map(|r| {
                r.as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect()
            })
            .collect()
    };
    let (a, ad) = (m("a"), m("ad"));
    assert_eq!(a.len(), 3);
    // Bd = Ad·(kappa e3) with kappa = 1: the third column of Ad.
    let bd: Vec<f64> = v["bd"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    for i in 0..3 {
        assert_eq!(bd[i], ad[i][2]);
    }
    assert_eq!(v["c"], serde_json::json!([0.0, 0.0, 1.0]));
    // A is the Jacobian that `hpa equilibrium` reports at the same (untreated) equilibrium.
    let e = hpa(&["equilibrium", "--patient", "primary", "--json"]);
    let e: serde_json::Value = serde_json::from_slice(&e.stdout).unwrap();
    for (r, row) in a.iter().enumerate() {
        for (c, x) in row.iter().enumerate() {
            assert_eq!(*x, e["jacobian"][r][c].as_f64().unwrap(), "A[{r}][{c}]");
        }
    }
    assert_eq!(v["operating_point"]["cortisol"], e["state"]["cortisol"]);
    let o = hpa(&[
        "linearize",
        "--patient",
        "secondary",
        "--dose-model",
        "oral",
        "--ts-min",
        "30",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["ad"].as_array().unwrap().len(), 4);
    assert_eq!(v["eigenvalues"].as_array().unwrap().len(), 4);
    assert_eq!(v["ts_min"], 30.0);
}

#[test]
fn bad_linearize_input_is_a_clear_error() {
    let o = hpa(&[
        "linearize",
        "--patient",
        "primary",
        "--ts-min",
        "0",
        "--json",
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("ts-min"), "{}", stderr(&o));
    let o = hpa(&["linearize", "--patient", "primary"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--json"));
}

#[test]
fn mpc_with_sparse_noisy_measurements_and_oral_doses_is_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, seed: &str| {
        let out = dir.path().join(name);
        let o = hpa(&[
            "mpc",
            "--patient",
            "secondary",
            "--reference",
            "10",
            "--days",
            "2",
            "--dose-model",
            "oral",
            "--measure-times",
            "07:00,13:00,19:00",
            "--noise-sd",
            "1.5",
            "--seed",
            seed,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let mut summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        // Everything but the wall-clock time repeats.
        summary["solver"]["solve_time_s"] = serde_json::Value::Null;
        (
            std::fs::read_to_string(out.join("trajectory.csv")).unwrap(),
            summary,
        )
    };
    let (d1, s1) = run("a", "7");
    let (d2, s2) = run("b", "7");
    assert!(d1 == d2, "same seed, same trajectory and doses");
    assert_eq!(s1, s2);
    // Another seed: other measurements, so other estimates and doses.
    let (d3, s3) = run("c", "8");
    assert!(d1 != d3, "seed 8 gave the run of seed 7");
    assert_eq!(s3["config"]["seed"], 8);
    assert_eq!(s1["config"]["seed"], 7);
    let s = s1;
    assert_eq!(s["config"]["dose_model"], "oral");
    assert_eq!(
        s["config"]["measure_times"],
        serde_json::json!(["07:00", "13:00", "19:00"])
    );
    assert_eq!(s["config"]["noise_sd_ug_dl"], 1.5);
}

#[test]
fn the_case_that_stalled_the_qp_solver_solves_every_decision() {
    // Before the QP was scaled and Clarabel's settings chosen, two decisions of this run hit the
    // iteration limit and fell back to the previous day's dose.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary",
        "--reference",
        "10",
        "--preset",
        "paper",
        "--dose-times",
        "16:00,18:00,22:00",
        "--horizon",
        "46",
        "--days",
        "11",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stderr(&o).contains("fallback"), "{}", stderr(&o));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["solver"]["failures"], 0);
    assert_eq!(s["solver"]["fallbacks"], 0);
    assert_eq!(s["notes"], serde_json::json!([]));
    let decisions = s["decisions"].as_array().unwrap();
    assert_eq!(decisions.len(), 33);
    for d in decisions {
        assert_eq!(d["qp_status"], "solved", "{d}");
        assert_eq!(d["fallback"], false);
        assert!(d["continuous_mg"].as_f64().unwrap().is_finite());
    }
}

/// Run `hpa mpc` for primary AI, 2 days, reference 10 unless `extra` gives one, with `extra` flags: (success, stderr,
/// summary if written).
fn mpc_run(extra: &[&str]) -> (bool, String, Option<serde_json::Value>) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut args = vec!["mpc", "--patient", "primary", "--days", "2"];
    args.extend(["--out", out.to_str().unwrap()]);
    if !extra.contains(&"--reference") {
        args.extend(["--reference", "10"]);
    }
    // The QP design's limits and notes (the clinical default's: tests/cli_clinical.rs).
    if !extra.contains(&"--preset") {
        args.extend(["--preset", "recommended"]);
    }
    args.extend(extra);
    let o = hpa(&args);
    let summary = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .map(|t| serde_json::from_str(&t).unwrap());
    assert!(
        o.status.success() || !out.exists(),
        "a failed run left {}",
        out.display()
    );
    (o.status.success(), stderr(&o), summary)
}

#[test]
fn limits_below_the_dose_step_are_input_errors() {
    // These used to give 0 mg every day with feasible: true and no note.
    for (extra, flag) in [
        (
            &["--max-dose-mg", "1"][..],
            "--max-dose-mg 1 mg is below the dose step of 5 mg",
        ),
        (
            &["--dose-step-mg", "40"][..],
            "--max-dose-mg 15 mg is below the dose step of 40 mg",
        ),
        (
            &["--daily-max-mg", "4.9"][..],
            "--daily-max-mg 4.9 mg is below the dose step",
        ),
    ] {
        let (ok, e, _) = mpc_run(extra);
        assert!(
            !ok && e.contains(flag) && e.contains("no dose could ever be given"),
            "{extra:?}: {e}"
        );
    }
    // A step too fine to be a dose (it gave 0 mg a day at 1e-308, its levels underflowing).
    for step in ["1e-308", "5e-324", "0.009"] {
        let (ok, e, _) = mpc_run(&["--dose-step-mg", step]);
        assert!(
            !ok && e.contains("--dose-step-mg")
                && e.contains("expected a step from 0.01 to 500 mg"),
            "{step}: {e}"
        );
    }
    // Without quantization any positive limit can dose.
    let (ok, e, s) = mpc_run(&["--max-dose-mg", "1", "--quantize", "none"]);
    assert!(ok, "{e}");
    assert!(s.unwrap()["daily_totals_mg"][1].as_f64().unwrap() > 0.0);
}

#[test]
fn a_zero_maximum_is_legal_but_infeasible_and_said_loudly() {
    let (ok, e, s) = mpc_run(&["--max-dose-mg", "0"]);
    assert!(ok, "{e}");
    let s = s.unwrap();
    assert_eq!(s["feasible"], false);
    assert!(e.contains("NO DOSE CAN BE GIVEN"), "{e}");
    assert!(
        s["notes"][0]
            .as_str()
            .unwrap()
            .contains("NO DOSE CAN BE GIVEN")
    );
    assert_eq!(s["daily_totals_mg"], serde_json::json!([0.0, 0.0]));
}

#[test]
fn feasibility_counts_the_dosing_times_and_the_per_dose_maximum() {
    // One dose a day of at most 15 mg: 15 mg/day sustain about 5.6 µg/dL, not 10.
    let (ok, e, s) = mpc_run(&["--dose-times", "08:00"]);
    assert!(ok, "{e}");
    let s = s.unwrap();
    assert_eq!(s["feasible"], false);
    let h = s["highest_sustainable_ug_dl"].as_f64().unwrap();
    assert!((h - 5.57).abs() < 0.05, "{h}");
    assert!(
        e.contains("under 15 mg/day") && e.contains("1 dosing time"),
        "{e}"
    );
    // 12 mg per dose in 5-mg steps: 10 mg a day.
    let (_, e, s) = mpc_run(&["--dose-times", "08:00", "--max-dose-mg", "12"]);
    assert!(
        e.contains("under 10 mg/day") && e.contains("in 5-mg steps"),
        "{e}"
    );
    assert!(s.unwrap()["highest_sustainable_ug_dl"].as_f64().unwrap() < h);
    // The default three times × 15 mg reach the 30-mg maximum: 10 µg/dL is feasible.
    let (_, _, s) = mpc_run(&[]);
    assert_eq!(s.unwrap()["feasible"], true);
}

#[test]
fn absurd_weights_and_absurd_patients_are_errors() {
    for (extra, needle) in [
        (
            &["--w-y", "1e300"][..],
            "--w-y 1e300; expected a weight from 1e-6 to 1e6",
        ),
        (&["--w-y", "1e-9"][..], "--w-y 1e-9"),
        (
            &["--w-u", "1e7"][..],
            "--w-u 10000000; expected 0 or a weight",
        ),
    ] {
        let (ok, e, _) = mpc_run(extra);
        assert!(!ok && e.contains(needle), "{extra:?}: {e}");
    }
    // Nc = 1e300 used to run to cortisol near 1e297 with rmse null and exit 0.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("p.toml");
    std::fs::write(&p, "Nc = 1e300\n").unwrap();
    let (ok, e, _) = mpc_run(&["--params", p.to_str().unwrap()]);
    assert!(!ok, "{e}");
    assert!(
        e.contains("Nc = 1e300 (preset 0.5217)") && e.contains("outside any physiology"),
        "{e}"
    );
}

#[test]
fn a_daily_minimum_is_kept_and_days_outside_the_guideline_are_noted() {
    // A low goal: about 10 mg a day, below the guideline's 15–25 mg, said in the notes.
    let (ok, e, s) = mpc_run(&["--reference", "4"]);
    assert!(ok, "{e}");
    assert!(e.contains("outside the guideline's 15–25 mg/day"), "{e}");
    let notes = s.unwrap()["notes"].to_string();
    assert!(notes.contains("day 2 10 mg"), "{notes}");
    // With --daily-min-mg 20 every day gives at least 20 mg, and the note is gone.
    let (ok, e, s) = mpc_run(&["--reference", "4", "--daily-min-mg", "20"]);
    assert!(ok, "{e}");
    let s = s.unwrap();
    for t in s["daily_totals_mg"].as_array().unwrap() {
        let t = t.as_f64().unwrap();
        assert!((20.0..=30.0).contains(&t), "{s}");
    }
    assert_eq!(s["config"]["daily_min_mg"], 20.0);
    assert!(!e.contains("guideline"), "{e}");
    // A minimum the limits cannot give is an input error naming the flag.
    for (extra, needle) in [
        (
            &["--daily-min-mg", "31"][..],
            "--daily-min-mg 31 mg; expected 0 to the daily maximum",
        ),
        (
            &["--daily-min-mg", "20", "--dose-times", "08:00"][..],
            "--daily-min-mg 20 mg cannot be given: at most 15 mg a day",
        ),
        (&["--daily-min-mg", "-1"][..], "--daily-min-mg -1 mg"),
    ] {
        let (ok, e, _) = mpc_run(extra);
        assert!(!ok && e.contains(needle), "{extra:?}: {e}");
    }
}

//! `hpa trial --max-low-risk`: the `clinical` policy of a `fitted` trial keeps its risk limit
//! over draws of each patient's fitted posterior. Checked against the clinical design run
//! directly (the fit, its draws and the closed loop of `hpa_core`, measured on every draw after
//! the run, which the trial skips: the doses are the same), against the same design with
//! every plan allowed (the risk limit never raises the share of low draws), for any thread
//! count, recorded and checked by merge, and refused where it cannot apply.

mod common;

use std::path::Path;

use common::{hpa, stderr};
use hpa_core::closed_loop::{TimedReadings, run_closed_loop_reading};
use hpa_core::control::Scenario;
use hpa_core::control::reference::Reference;
use hpa_core::day_curve::{DayCurvePlan, fit_day_curve, posterior_draws};
use hpa_core::dosing::{DoseModel, Regimen};
use hpa_core::population::Population;
use hpa_core::trial::{Policy, trial_sim_options, untreated_state};

const SEED: u64 = 3;
const CV: &str = "--assay-cv";
const GOAL: &str = "--reference";
const DAYS: u32 = 3;

fn trial(extra: &[&str], out: &Path) -> std::process::Output {
    let mut a = vec![
        "trial",
        "--population",
        "primary-hc",
        "--patients",
        "4",
        "--seed",
        "3",
        "--days",
        "3",
        "--policy",
        "hc20",
        "--policy",
        "clinical",
        "--out",
        out.to_str().unwrap(),
    ];
    a.extend_from_slice(extra);
    hpa(&a)
}

/// The clinical doses of patient `i` in doses.csv.
fn clinical_doses(dir: &Path, i: u64) -> Vec<f64> {
    std::fs::read_to_string(dir.join("doses.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .filter(|l| l.starts_with(&format!("{i},clinical,")))
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn the_clinical_arm_plans_over_each_fits_posterior_draws() {
    let dir = tempfile::tempdir().unwrap();
    let (one, two) = (dir.path().join("t1"), dir.path().join("t2"));
    for (out, threads) in [(&one, "1"), (&two, "2")] {
        let o = trial(
            &[
                CV,
                "0.3",
                GOAL,
                "6",
                "--max-low-risk",
                "0.05",
                "--threads",
                threads,
            ],
            out,
        );
        assert!(o.status.success(), "{}", stderr(&o));
    }
    for f in std::fs::read_dir(&one).unwrap() {
        let f = f.unwrap().path();
        let name = f.file_name().unwrap();
        assert_eq!(
            std::fs::read(&f).unwrap(),
            std::fs::read(two.join(name)).unwrap(),
            "{name:?} differs between 1 and 2 threads"
        );
    }
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(one.join("trial.json")).unwrap()).unwrap();
    assert_eq!(m["day_curve"]["posterior_draws"], 100);
    assert_eq!(m["day_curve"]["max_low_risk"], 0.05);

    // The same design run directly: the fit of the trial's day curve, 100 draws of its
    // posterior, the clinical closed loop on the true patient designed on the fit.
    let dm = DoseModel::Oral;
    let pop = Population::builtin("primary-hc", dm).unwrap();
    let typical = pop.typical().unwrap();
    let plan = DayCurvePlan {
        assay_cv: 0.3,
        ..DayCurvePlan::clinic_default()
    };
    let reference = Reference::constant(6.0).unwrap();
    let mut bound = 0;
    for i in 1..=4u64 {
        let (p, _) = pop.draw(SEED, i).unwrap();
        let fit = fit_day_curve(&p, &typical, dm, &plan, (SEED, i), trial_sim_options()).unwrap();
        let draws = posterior_draws(&fit, 100, (SEED, i)).unwrap();
        let scenario = Scenario {
            initial_state: Some(untreated_state(&p).unwrap()),
            measurement_times_min: Some(vec![]),
            ..Scenario::paper(DAYS)
        };
        let run = |limit: f64| {
            let Policy::Mpc(mut s) = Policy::clinical(dm, Regimen::hc20()) else {
                unreachable!()
            };
            s.clinical.as_mut().unwrap().max_low_risk = limit;
            run_closed_loop_reading(
                &p,
                &fit.patient,
                &s,
                &scenario,
                &reference,
                trial_sim_options(),
                Some(&draws),
                &mut TimedReadings::none(),
            )
            .unwrap()
        };
        let kept = run(0.05);
        let want: Vec<f64> = kept.dose_events().iter().map(|d| d.dose_mg).collect();
        assert_eq!(clinical_doses(&one, i), want, "patient {i}");
        // With every plan allowed (a limit of 1), the design may pick a plan with more low
        // draws, never fewer.
        let free = run(1.0);
        let (k, f) = (kept.posterior_risk.unwrap(), free.posterior_risk.unwrap());
        if k.low < f.low {
            bound += 1;
        }
        assert!(
            k.low <= f.low,
            "patient {i}: {} low draws kept, {} free",
            k.low,
            f.low
        );
    }
    // The limit bound for some of these patients (a goal of 6 µg/dL, a 30 % assay error).
    assert!(bound >= 1, "the risk limit bound for no patient");
}

#[test]
fn merge_refuses_shards_with_another_risk_limit_and_bad_uses_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    assert!(trial(&["--shard", "1/2"], &a).status.success());
    assert!(
        trial(&["--shard", "2/2", "--max-low-risk", "0.1"], &b)
            .status
            .success()
    );
    let merged = dir.path().join("m");
    let o = hpa(&[
        "trial",
        "merge",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert!(!o.status.success(), "merged shards of two risk limits");
    assert!(stderr(&o).contains("day_curve"), "{}", stderr(&o));
    assert!(!merged.exists());

    let out = dir.path().join("bad");
    let cases: [(&[&str], &str); 5] = [
        (
            &["--max-low-risk", "0.1", "--information", "oracle"],
            "--max-low-risk 0.1: a limit on draws of each patient's fit; it needs --information fitted",
        ),
        (
            &["--max-low-risk", "0.02"],
            "--max-low-risk 0.02: no plan can meet it on 100 draws",
        ),
        (&["--max-low-risk", "1.5"], "--max-low-risk"),
        (&["--max-low-risk", "-0.1"], "--max-low-risk"),
        (&["--max-low-risk", "nan"], "--max-low-risk"),
    ];
    for (bad, needle) in cases {
        let o = trial(bad, &out);
        assert!(!o.status.success(), "{bad:?} succeeded");
        let e = stderr(&o);
        assert!(e.contains(needle), "{bad:?}: {e}");
        assert!(!e.contains("panicked"), "{bad:?}: {e}");
        assert!(!out.exists(), "{bad:?} wrote {}", out.display());
    }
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
        "--max-low-risk",
        "0.1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("the `clinical` policy keeps it"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
}

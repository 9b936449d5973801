//! The `hpa fit` command line: its files and keys, the fitted patient accepted by the other
//! commands, both units, every flag, the exit status with warnings, and bad input giving a
//! message naming the file and line (or flag), a non-zero exit and no output.

mod common;

use std::path::{Path, PathBuf};

use common::{hpa, stderr};
use hpa_core::design::equilibrium::equilibrium;
use hpa_core::dosing::{DoseModel, Regimen};
use hpa_core::patient::{Patient, Preset};
use hpa_core::plant::noise::GaussianNoise;
use hpa_core::plant::simulate::{Method, Plant, PlantState, SimOptions, simulate};

const CLOCKS: [&str; 9] = [
    "07:30", "09:00", "10:00", "12:00", "13:30", "15:00", "17:00", "19:30", "22:00",
];

/// A day curve on day 2 of hc20 for a patient with a 1.6-h half-life and 2 µg/dL per mg: a tight
/// Dop853 solve on a 2.5-minute grid, 8 % log-normal noise; `(clock, cortisol_ug_dl)`.
fn day_curve(dm: DoseModel) -> Vec<(&'static str, f64)> {
    let mut truth = Patient::preset(Preset::Primary);
    truth
        .set_param("w3", std::f64::consts::LN_2 / 96.0)
        .unwrap();
    truth.set_param("kappa", 2.0).unwrap();
    truth.set_param("ka", 0.03).unwrap();
    let mut plant = Plant::new(&truth, dm);
    plant.options = SimOptions {
        method: Method::Dop853,
        rtol: 1e-13,
        atol: 1e-15,
    };
    let x0 = PlantState::new(equilibrium(&truth).unwrap().state);
    let tr = simulate(&plant, x0, &Regimen::hc20().events(2), 2880.0, 2.5).unwrap();
    let mut g = GaussianNoise::new(9, 0.08);
    CLOCKS
        .iter()
        .map(|c| {
            let (h, m) = c.split_once(':').unwrap();
            let t = 1440.0 + h.parse::<f64>().unwrap() * 60.0 + m.parse::<f64>().unwrap();
            let row = tr.t_min.iter().position(|x| *x == t).unwrap();
            (*c, tr.x[row][2] * g.sample().exp())
        })
        .collect()
}

fn write_csv(dir: &Path, name: &str, header: &str, rows: &[(&str, f64)], scale: f64) -> PathBuf {
    let mut s = format!("{header}\n");
    for (c, v) in rows {
        s.push_str(&format!("2,{c},{}\n", v * scale));
    }
    let p = dir.join(name);
    std::fs::write(&p, s).unwrap();
    p
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn fit_args<'a>(m: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![
        "fit",
        "--patient",
        "primary",
        "--regimen",
        "hc20",
        "--days",
        "2",
        "--measurements",
        m,
        "--out",
        out,
    ];
    v.extend_from_slice(extra);
    v
}

#[test]
fn fit_writes_its_four_files_and_the_patient_is_accepted_everywhere() {
    let dir = tempfile::tempdir().unwrap();
    let m = write_csv(
        dir.path(),
        "m.csv",
        "day,time,cortisol_ug_dl",
        &day_curve(DoseModel::Bolus),
        1.0,
    );
    let out = dir.path().join("fit");
    let o = hpa(&fit_args(m.to_str().unwrap(), out.to_str().unwrap(), &[]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for f in ["patient.toml", "fit.json", "fit.svg", "fit.png"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let v = json(&out.join("fit.json"));
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "cbg_nmol_l",
            "converged",
            "correlation",
            "dose_model",
            "half_life_min",
            "kinetics",
            "n_below_loq",
            "n_measurements",
            "objective",
            "parameters",
            "params",
            "patient",
            "residuals",
            "rmse_ug_dl",
            "warnings"
        ]
    );
    let w3 = &v["parameters"]["w3"];
    for k in ["estimate", "se", "rse_percent", "ci95", "prior"] {
        assert!(!w3[k].is_null(), "{k}");
    }
    assert_eq!(w3["prior"]["median"], 0.001871);
    assert_eq!(w3["prior"]["cv"], 1.5);
    let hl = v["half_life_min"].as_f64().unwrap();
    assert!((hl / 96.0 - 1.0).abs() < 0.25, "half-life {hl} min");
    let est = w3["estimate"].as_f64().unwrap();
    // Derived numbers to 6 significant digits, as a person reads them.
    assert!((hl / (std::f64::consts::LN_2 / est) - 1.0).abs() < 1e-5);
    assert_eq!(
        (v["patient"].as_str(), v["dose_model"].as_str()),
        (Some("primary"), Some("bolus"))
    );
    assert_eq!(
        (v["kinetics"].as_str(), v["cbg_nmol_l"].is_null()),
        (Some("linear"), true)
    );
    assert_eq!(v["params"]["w3"].as_f64(), Some(est));
    let ci = w3["ci95"].as_array().unwrap();
    assert!(ci[0].as_f64().unwrap() < est && est < ci[1].as_f64().unwrap());
    assert_eq!(v["n_measurements"], 9);
    assert_eq!(v["correlation"]["w3"]["w3"], 1.0);
    let r0 = &v["residuals"][0];
    assert_eq!(
        (r0["day"].as_u64(), r0["time"].as_str()),
        (Some(2), Some("07:30"))
    );
    assert_eq!(r0["t_min"], 1890.0);
    for k in ["measured_ug_dl", "predicted_ug_dl", "population_ug_dl"] {
        assert!(r0[k].as_f64().unwrap() > 0.0, "{k}");
    }
    assert!(v["rmse_ug_dl"].as_f64().unwrap() < 2.0);
    let svg = std::fs::read_to_string(out.join("fit.svg")).unwrap();
    assert!(svg.contains("90 % band") && svg.contains("measured") && svg.contains("population"));
    assert!(
        std::fs::read(out.join("fit.png"))
            .unwrap()
            .starts_with(b"\x89PNG")
    );

    // patient.toml is a --params file for simulate, mpc and fit.
    let params = out.join("patient.toml");
    let text = std::fs::read_to_string(&params).unwrap();
    assert!(
        text.contains("w3 = ") && text.contains("kappa = "),
        "{text}"
    );
    let p = params.to_str().unwrap();
    let o = hpa(&[
        "simulate",
        "--patient",
        "primary",
        "--params",
        p,
        "--days",
        "1",
        "--sample-min",
        "60",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mpc_out = dir.path().join("mpc");
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary",
        "--params",
        p,
        "--reference",
        "10",
        "--days",
        "1",
        "--out",
        mpc_out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Refitting from the fitted patient lands on the same estimate (the prior now centres there).
    let out2 = dir.path().join("refit");
    let o = hpa(&fit_args(
        m.to_str().unwrap(),
        out2.to_str().unwrap(),
        &["--params", p],
    ));
    assert!(o.status.code() == Some(0), "{}", stderr(&o));
    let v2 = json(&out2.join("fit.json"));
    let est2 = v2["parameters"]["w3"]["estimate"].as_f64().unwrap();
    assert!((est2 / est - 1.0).abs() < 0.02, "{est2} vs {est}");
}

/// Free cortisol [µg/dL] at total `total` [µg/dL] of the population's binding (CBG `cbg`
/// nmol/L, Kd 55 nmol/L, albumin-bound/free 3; docs/facts.md), solved here independently:
/// the positive root of 4·F² + (4·Kd + CBG − C)·F − C·Kd = 0.
fn free_of(total: f64, cbg: f64) -> f64 {
    let (c, k, b) = (total * 27.59, 55.0, cbg);
    let p = 4.0 * k + b - c;
    (-p + (p * p + 16.0 * c * k).sqrt()) / 8.0 / 27.59
}

#[test]
fn a_salivary_day_curve_fits_the_binding_patient_and_its_posterior_plans_only_that_patient() {
    // The truth: primary-hc with binding kinetics, CBG 600 nmol/L (measured), its free
    // cortisol cleared 30 % faster than the population's; a tight Dop853 solve on a 2.5-minute
    // grid, saliva = free (Vining 1983), 8 % noise.
    let mut truth = Patient::preset(Preset::PrimaryHc);
    truth.set_param("cbg", 600.0).unwrap();
    truth.set_param("cl_free", 260.0).unwrap();
    let mut plant = Plant::new(&truth, DoseModel::Oral);
    plant.options = SimOptions {
        method: Method::Dop853,
        rtol: 1e-13,
        atol: 1e-15,
    };
    let x0 = PlantState::new(equilibrium(&truth).unwrap().state);
    let tr = simulate(&plant, x0, &Regimen::hc20().events(2), 2880.0, 2.5).unwrap();
    let mut g = GaussianNoise::new(9, 0.08);
    let dir = tempfile::tempdir().unwrap();
    let mut text = String::from("day,time,cortisol_saliva_nmol_l\n");
    for c in CLOCKS {
        let (h, m) = c.split_once(':').unwrap();
        let t = 1440.0 + h.parse::<f64>().unwrap() * 60.0 + m.parse::<f64>().unwrap();
        let row = tr.t_min.iter().position(|x| *x == t).unwrap();
        let saliva = free_of(tr.x[row][2], 600.0) * 27.59 * g.sample().exp();
        text.push_str(&format!("2,{c},{saliva}\n"));
    }
    let m = dir.path().join("saliva.csv");
    std::fs::write(&m, text).unwrap();
    let out = dir.path().join("fit");
    let args = |extra: &[&str]| {
        let mut a = vec![
            "fit",
            "--patient",
            "primary-hc",
            "--regimen",
            "hc20",
            "--days",
            "2",
            "--measurements",
            m.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        a.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let run = |a: Vec<String>| hpa(&a.iter().map(String::as_str).collect::<Vec<_>>());
    // A linear patient has no free cortisol: refused, nothing written.
    let o = run(args(&["--kinetics", "linear"]));
    assert!(
        !o.status.success() && stderr(&o).contains("binding"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
    let o = run(args(&["--cbg-nmol-l", "600"]));
    assert!(matches!(o.status.code(), Some(0 | 3)), "{}", stderr(&o));
    let v = json(&out.join("fit.json"));
    assert_eq!(
        (v["kinetics"].as_str(), v["cbg_nmol_l"].as_f64()),
        (Some("binding"), Some(600.0))
    );
    let cl = v["parameters"]["cl_free"]["estimate"].as_f64().unwrap();
    assert!((cl / 260.0 - 1.0).abs() < 0.15, "cl_free {cl} vs 260");
    assert!(v["residuals"][0]["measured_ug_dl"].as_f64().unwrap() < 1.0);
    // The posterior plans the patient it describes, and only that one.
    let (f, p) = (out.join("fit.json"), out.join("patient.toml"));
    let mpc = |params: bool, extra: &[&str]| {
        let plan = dir.path().join(format!("mpc{params}{}", extra.len()));
        let mut a = vec![
            "mpc",
            "--patient",
            "primary-hc",
            "--posterior",
            f.to_str().unwrap(),
            "--reference",
            "healthy",
            "--days",
            "2",
            "--out",
            plan.to_str().unwrap(),
        ];
        if params {
            a.extend_from_slice(&["--params", p.to_str().unwrap()]);
        }
        a.extend_from_slice(extra);
        (hpa(&a), plan)
    };
    // (A plan whose posterior risk limit is not met is written and exits with status 3.)
    let (o, plan) = mpc(true, &[]);
    assert!(matches!(o.status.code(), Some(0 | 3)), "{}", stderr(&o));
    assert!(plan.join("summary.json").is_file());
    // Another CBG or other kinetics: refused, naming what to plan with; nothing written.
    for (params, extra, needle) in [
        (false, &[][..], "--cbg-nmol-l 600"),
        (false, &["--cbg-nmol-l", "800"][..], "--cbg-nmol-l 600"),
        (true, &["--cbg-nmol-l", "800"][..], "cbg"),
        (false, &["--kinetics", "linear"][..], "--kinetics binding"),
    ] {
        let (o, plan) = mpc(params, extra);
        assert!(
            !o.status.success() && stderr(&o).contains(needle),
            "{extra:?}: {}",
            stderr(&o)
        );
        assert!(!plan.exists());
    }
}

#[test]
fn nanomoles_per_litre_give_the_same_fit_and_clock_may_name_the_time() {
    let dir = tempfile::tempdir().unwrap();
    let curve = day_curve(DoseModel::Bolus);
    let a = write_csv(dir.path(), "a.csv", "day,time,cortisol_ug_dl", &curve, 1.0);
    let b = write_csv(
        dir.path(),
        "b.csv",
        "day,clock,cortisol_nmol_l",
        &curve,
        27.59,
    );
    let (oa, ob) = (dir.path().join("a"), dir.path().join("b"));
    for (m, out) in [(&a, &oa), (&b, &ob)] {
        let o = hpa(&fit_args(
            m.to_str().unwrap(),
            out.to_str().unwrap(),
            &["--seed", "4"],
        ));
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    let (va, vb) = (json(&oa.join("fit.json")), json(&ob.join("fit.json")));
    for p in ["w3", "kappa"] {
        let (x, y) = (
            va["parameters"][p]["estimate"].as_f64().unwrap(),
            vb["parameters"][p]["estimate"].as_f64().unwrap(),
        );
        assert!((x / y - 1.0).abs() < 1e-6, "{p}: {x} vs {y}");
    }
}

#[test]
fn oral_fit_frees_ka_and_takes_a_prior_file_a_dose_file_and_an_initial_state() {
    let dir = tempfile::tempdir().unwrap();
    let m = write_csv(
        dir.path(),
        "m.csv",
        "day,time,cortisol_ug_dl",
        &day_curve(DoseModel::Oral),
        1.0,
    );
    let doses = dir.path().join("d.csv");
    let mut d = String::from("day,time,dose_mg\n");
    for day in 1..=2 {
        for (c, mg) in [("08:00", 12), ("14:00", 4), ("20:00", 4)] {
            d.push_str(&format!("{day},{c},{mg}\n"));
        }
    }
    std::fs::write(&doses, d).unwrap();
    let prior = dir.path().join("prior.toml");
    std::fs::write(
        &prior,
        "[ka]\nmedian = 0.04\ncv = 0.8\n[w3]\nupper = 0.05\n",
    )
    .unwrap();
    let out = dir.path().join("oral");
    let o = hpa(&[
        "fit",
        "--patient",
        "primary",
        "--doses",
        doses.to_str().unwrap(),
        "--measurements",
        m.to_str().unwrap(),
        "--dose-model",
        "oral",
        "--prior",
        prior.to_str().unwrap(),
        "--assay-cv",
        "0.08",
        "--initial",
        "188,103,0.3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(matches!(o.status.code(), Some(0 | 3)), "{}", stderr(&o));
    let v = json(&out.join("fit.json"));
    assert_eq!(v["parameters"]["ka"]["prior"]["median"], 0.04);
    assert_eq!(v["parameters"]["ka"]["prior"]["cv"], 0.8);
    let ka = v["parameters"]["ka"]["estimate"].as_f64().unwrap();
    let w3 = v["parameters"]["w3"]["estimate"].as_f64().unwrap();
    assert!(ka > w3 && (ka / 0.03).ln().abs() < 0.5, "ka {ka} w3 {w3}");
    assert!(
        std::fs::read_to_string(out.join("patient.toml"))
            .unwrap()
            .contains("ka = ")
    );
}

#[test]
fn a_fit_with_warnings_is_written_and_exits_with_status_3() {
    let dir = tempfile::tempdir().unwrap();
    // A flat 5 µg/dL under three doses a day: no patient of the model fits that.
    let flat: Vec<(&str, f64)> = CLOCKS.iter().map(|c| (*c, 5.0)).collect();
    let m = write_csv(dir.path(), "m.csv", "day,time,cortisol_ug_dl", &flat, 1.0);
    let out = dir.path().join("w");
    let o = hpa(&fit_args(
        m.to_str().unwrap(),
        out.to_str().unwrap(),
        &["--assay-cv", "0.02"],
    ));
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("hpa: warning:"), "{}", stderr(&o));
    let v = json(&out.join("fit.json"));
    assert!(!v["warnings"].as_array().unwrap().is_empty());
    assert!(out.join("fit.png").is_file());
}

#[test]
fn bad_input_names_the_file_and_line_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let good = day_curve(DoseModel::Bolus);
    let cases: Vec<(&str, String, Vec<&str>, &str)> = vec![
        ("no header", "2,08:00,3\n".into(), vec![], "line 1"),
        (
            "wrong header",
            "day,time,cortisol\n2,08:00,3\n".into(),
            vec![],
            "expected `day,time,cortisol_ug_dl`",
        ),
        (
            "time",
            "day,time,cortisol_ug_dl\n2,24:00,3\n2,09:00,3\n2,10:00,3\n".into(),
            vec![],
            "line 2",
        ),
        (
            "day",
            "day,time,cortisol_ug_dl\n2,08:00,3\n3,09:00,3\n2,10:00,3\n".into(),
            vec![],
            "line 3: day 3 lies outside",
        ),
        (
            "zero",
            "day,time,cortisol_ug_dl\n2,08:00,0\n2,09:00,3\n2,10:00,3\n".into(),
            vec![],
            "line 2: cortisol 0",
        ),
        (
            "nan",
            "day,time,cortisol_ug_dl\n2,08:00,3\n2,09:00,inf\n2,10:00,3\n".into(),
            vec![],
            "line 3",
        ),
        (
            "nmol in ug",
            "day,time,cortisol_ug_dl\n2,08:00,80\n2,09:00,450\n2,10:00,300\n".into(),
            vec![],
            "line 3: cortisol 450",
        ),
        (
            "ug in nmol",
            "day,time,cortisol_nmol_l\n2,08:00,3\n2,09:00,18\n2,10:00,9\n".into(),
            vec![],
            "cortisol_ug_dl",
        ),
        (
            "too few",
            "day,time,cortisol_ug_dl\n2,08:00,3\n2,09:00,18\n".into(),
            vec![],
            "at least 3",
        ),
        (
            "unknown param",
            String::new(),
            vec!["--fit", "w3,k9"],
            "`k9`",
        ),
        ("twice", String::new(), vec!["--fit", "w3,w3"], "twice"),
        (
            "assay cv",
            String::new(),
            vec!["--assay-cv", "-0.1"],
            "--assay-cv",
        ),
    ];
    let mut rows = String::from("day,time,cortisol_ug_dl\n");
    for (c, v) in &good {
        rows.push_str(&format!("2,{c},{v}\n"));
    }
    for (name, text, extra, needle) in cases {
        let m = dir.path().join(format!("{}.csv", name.replace(' ', "_")));
        std::fs::write(&m, if text.is_empty() { rows.clone() } else { text }).unwrap();
        let out = dir.path().join(format!("out_{}", name.replace(' ', "_")));
        let o = hpa(&fit_args(
            m.to_str().unwrap(),
            out.to_str().unwrap(),
            &extra,
        ));
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {e}");
        assert!(e.contains(needle), "{name}: {e}");
        if extra.is_empty() {
            assert!(
                e.contains(m.to_str().unwrap()),
                "{name} names the file: {e}"
            );
        }
        assert!(!out.exists(), "{name}: wrote output");
    }
}

#[test]
fn bad_flags_and_prior_files_are_errors_that_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let m = write_csv(
        dir.path(),
        "m.csv",
        "day,time,cortisol_ug_dl",
        &day_curve(DoseModel::Bolus),
        1.0,
    );
    let m = m.to_str().unwrap();
    let out = dir.path().join("out");
    let o_s = out.to_str().unwrap();
    let prior = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let not_fitted = prior("p1.toml", "[k0]\nmedian = 40\n");
    let bad_key = prior("p2.toml", "[w3]\nmean = 0.005\n");
    let bad_cv = prior("p3.toml", "[w3]\ncv = 0\n");
    let not_table = prior("p4.toml", "w3 = 0.005\n");
    let file = dir.path().join("a_file");
    std::fs::write(&file, "x").unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec![
                "fit",
                "--patient",
                "primary",
                "--days",
                "2",
                "--measurements",
                m,
                "--out",
                o_s,
            ],
            "no dose history",
        ),
        (fit_args(m, o_s, &["--prior", &not_fitted]), "not fitted"),
        (fit_args(m, o_s, &["--prior", &bad_key]), "w3.mean"),
        (fit_args(m, o_s, &["--prior", &bad_cv]), "cv"),
        (
            fit_args(m, o_s, &["--prior", &not_table]),
            "must be a table",
        ),
        (
            fit_args(m, o_s, &["--prior", "/nonexistent/p.toml"]),
            "cannot read prior file",
        ),
        (
            fit_args("/nonexistent/m.csv", o_s, &[]),
            "cannot read measurements file",
        ),
        (
            vec![
                "fit",
                "--patient",
                "primary",
                "--regimen",
                "hc20",
                "--days",
                "0",
                "--measurements",
                m,
                "--out",
                o_s,
            ],
            "--days 0",
        ),
        (
            vec![
                "fit",
                "--patient",
                "primary",
                "--regimen",
                "08:00",
                "--days",
                "2",
                "--measurements",
                m,
                "--out",
                o_s,
            ],
            "--regimen",
        ),
        (fit_args(m, o_s, &["--initial", "1,2"]), "--initial"),
        (
            fit_args(m, o_s, &["--params", "/nonexistent/x.toml"]),
            "parameter file",
        ),
        (fit_args(m, file.to_str().unwrap(), &[]), "not a folder"),
    ];
    for (args, needle) in cases {
        let o = hpa(&args);
        let e = stderr(&o);
        assert!(!o.status.success(), "{args:?}");
        assert!(e.contains(needle), "{args:?}: {e}");
        assert!(!out.exists(), "{args:?}: wrote output");
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
}

/// The command line and the page agree on `primary-hc`: `hpa fit` without `--dose-model` fits
/// the dose model the page sends for the preset (its `default_dose_model`, tablets absorbed from
/// the gut), on the page's example day curve; and `hpa mpc` and `hpa compare` take the page's
/// default goal, `--reference healthy`.
#[test]
fn the_command_line_and_the_page_agree_on_primary_hc() {
    let page_model = hpa::app::patient::default_dose_model(Preset::PrimaryHc);
    assert_eq!(page_model, DoseModel::Oral);
    let dir = tempfile::tempdir().unwrap();
    let curve = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/examples/fit-day-curve.csv");
    let out = dir.path().join("fit");
    let o = hpa(&[
        "fit",
        "--patient",
        "primary-hc",
        "--regimen",
        "hc20",
        "--days",
        "7",
        "--measurements",
        curve.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(matches!(o.status.code(), Some(0 | 3)), "{}", stderr(&o));
    let v = json(&out.join("fit.json"));
    assert_eq!(v["dose_model"].as_str(), Some(page_model.name()));
    // The oral model's absorption rate is fitted, as on the page.
    assert!(!v["parameters"]["ka"].is_null(), "{}", v["parameters"]);
    let plan = dir.path().join("plan");
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary-hc",
        "--reference",
        "healthy",
        "--days",
        "2",
        "--out",
        plan.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = json(&plan.join("summary.json"));
    assert_eq!(s["reference"], "healthy", "{}", s["reference"]);
    assert_eq!(s["dose_model"].as_str(), Some(page_model.name()));
    let cmp = dir.path().join("compare.json");
    let o = hpa(&[
        "compare",
        "--patient",
        "primary-hc",
        "--reference",
        "healthy",
        "--regimen",
        "07:30=10,12:00=5,17:00=5",
        "--regimen",
        "hc20",
        "--out",
        cmp.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c = json(&cmp);
    assert_eq!(c["reference"], "healthy");
    assert_eq!(c["goal"]["kind"], "healthy");
    assert_eq!(c["candidates"].as_array().unwrap().len(), 2);
    assert_eq!(c["zone"]["t_min"].as_array().unwrap().len(), 288);
}

//! The `primary-hc` and `secondary-hc` presets on the command line: `simulate`, `equilibrium` and
//! `mpc` accept them, and a simulated dose shows the published kinetics (analytic checks).

mod common;

use common::{hpa, stderr};

/// `hpa simulate` rows (t_min, crh, acth, cortisol, circadian, dose_mg) for one 10 mg dose at
/// 08:00 of day 1.
fn one_dose(preset: &str, dose_model: &str) -> Vec<Vec<f64>> {
    let dir = tempfile::tempdir().unwrap();
    let doses = dir.path().join("doses.csv");
    std::fs::write(&doses, "day,time,dose_mg\n1,08:00,10\n").unwrap();
    let o = hpa(&[
        "simulate",
        "--patient",
        preset,
        "--days",
        "1",
        "--dose-model",
        dose_model,
        "--doses",
        doses.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

#[test]
fn a_bolus_raises_cortisol_by_2_5_per_mg_and_halves_in_two_hours() {
    // Secondary AI: ACTH is tiny, so the dose's excess decays almost purely at w3 = ln2/120.
    let rows = one_dose("secondary-hc", "bolus");
    let base = rows[479][3];
    let rise = rows[480][3] - base;
    assert!((rise - 25.0).abs() < 0.05, "rise {rise}");
    let excess_2h = rows[600][3] - rows[599 - 120][3];
    assert!(
        (excess_2h / rise - 0.5).abs() < 0.02,
        "excess after 2 h {excess_2h} of {rise}"
    );
}

#[test]
fn an_oral_dose_peaks_where_the_one_compartment_formula_says() {
    // t_max = ln(ka/ke)/(ka − ke) with ka = 1.4/60, ke = ln2/120: 79.5 min after the dose.
    let (ka, ke) = (1.4 / 60.0, std::f64::consts::LN_2 / 120.0);
    let t_max = (ka / ke).ln() / (ka - ke);
    let rows = one_dose("secondary-hc", "oral");
    let peak = (480..720)
        .max_by(|&a, &b| rows[a][3].total_cmp(&rows[b][3]))
        .unwrap();
    assert!(
        (peak as f64 - 480.0 - t_max).abs() <= 3.0,
        "peak at {peak}, expected 480 + {t_max:.1}"
    );
    // Peak height of the one-compartment model: F·D·kappa·ka/(ka−ke)·(e^{−ke t} − e^{−ka t}).
    let c_max = 0.96 * 10.0 * 2.5 * ka / (ka - ke) * ((-ke * t_max).exp() - (-ka * t_max).exp());
    let rise = rows[peak][3] - rows[479][3];
    assert!((rise - c_max).abs() < 0.05 * c_max, "{rise} vs {c_max}");
}

#[test]
fn equilibrium_and_mpc_accept_the_hc_presets() {
    for preset in ["primary-hc", "secondary-hc"] {
        let o = hpa(&["equilibrium", "--patient", preset, "--json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert!(v["residual"].as_f64().unwrap() < 1e-10);
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        let o = hpa(&[
            "mpc",
            "--patient",
            preset,
            "--reference",
            "10",
            "--days",
            "2",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let doses = std::fs::read_to_string(out.join("doses.csv")).unwrap();
        for line in doses.lines().skip(1) {
            let mg: f64 = line.rsplit(',').next().unwrap().parse().unwrap();
            assert!((0.0..=15.0).contains(&mg), "{line}");
        }
    }
}

#[test]
fn an_unknown_preset_lists_the_hc_presets() {
    let o = hpa(&["equilibrium", "--patient", "tertiary", "--json"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("primary-hc"), "{}", stderr(&o));
}

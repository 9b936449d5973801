//! The `primary-hc` and `secondary-hc` presets on the command line: `simulate`, `equilibrium` and
//! `mpc` accept them; under `--kinetics linear` a simulated dose shows the one-compartment
//! kinetics (analytic checks), under their default binding kinetics `simulate` writes free
//! cortisol that satisfies the binding equation with the published constants.

mod common;

use common::{csv_rows, hpa, stderr};

/// `hpa simulate` output for one 10 mg dose at 08:00 of day 1, with `extra` flags.
fn one_dose_csv(preset: &str, dose_model: &str, extra: &[&str]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let doses = dir.path().join("doses.csv");
    std::fs::write(&doses, "day,time,dose_mg\n1,08:00,10\n").unwrap();
    let mut args = vec![
        "simulate",
        "--patient",
        preset,
        "--days",
        "1",
        "--dose-model",
        dose_model,
        "--doses",
        doses.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = hpa(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    String::from_utf8(o.stdout).unwrap()
}

/// `hpa simulate --kinetics linear` rows (t_min, crh, acth, cortisol, circadian, dose_mg) for
/// one 10 mg dose at 08:00 of day 1.
fn one_dose(preset: &str, dose_model: &str) -> Vec<Vec<f64>> {
    let text = one_dose_csv(preset, dose_model, &["--kinetics", "linear"]);
    let (header, rows) = csv_rows(&text);
    assert_eq!(
        header,
        ["t_min", "crh", "acth", "cortisol", "circadian", "dose_mg"]
    );
    rows.iter()
        .map(|r| r.iter().map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// Total cortisol [nmol/L] at free cortisol `free` [nmol/L]: C = F·(1 + n_alb) + CBG·F/(Kd + F)
/// with n_alb = 3 (25 % free without CBG, Lewis et al. 2005), Kd = 55 nmol/L and the patient's
/// CBG (docs/facts.md, "Binding").
fn total_at_free(free: f64, cbg: f64) -> f64 {
    free * 4.0 + cbg * free / (55.0 + free)
}

#[test]
fn binding_is_the_default_of_the_hc_presets_and_simulate_writes_free_cortisol() {
    for (extra, cbg) in [(&[][..], 800.0), (&["--cbg-nmol-l", "400"][..], 400.0)] {
        let text = one_dose_csv("primary-hc", "oral", extra);
        let (header, rows) = csv_rows(&text);
        assert_eq!(
            header,
            [
                "t_min",
                "crh",
                "acth",
                "cortisol",
                "cortisol_free",
                "circadian",
                "dose_mg"
            ]
        );
        let mut peak_fraction: f64 = 0.0;
        for r in rows.iter().step_by(30) {
            let (total, free): (f64, f64) = (r[3].parse().unwrap(), r[4].parse().unwrap());
            let back = total_at_free(free * 27.59, cbg) / 27.59;
            assert!(
                (back - total).abs() < 1e-6 * total.max(1e-3),
                "{total} vs {back}"
            );
            peak_fraction = peak_fraction.max(free / total);
        }
        // Free fraction at the 10 mg peak: above the 4.5 % floor of CBG 800 (1/(4 + 800/55)),
        // below the 25 % without CBG.
        assert!(
            peak_fraction > 0.05 && peak_fraction < 0.25,
            "{peak_fraction}"
        );
    }
    // The seed's presets stay linear: no free cortisol.
    let text = one_dose_csv("primary", "bolus", &[]);
    assert!(!text.lines().next().unwrap().contains("cortisol_free"));
}

#[test]
fn kinetics_and_cbg_are_checked_by_their_flags() {
    for (args, needle) in [
        (&["--kinetics", "bound"][..], "--kinetics"),
        (
            &["--kinetics", "linear", "--cbg-nmol-l", "500"][..],
            "--cbg-nmol-l",
        ),
        (&["--cbg-nmol-l", "-3"][..], "--cbg-nmol-l"),
        (&["--cbg-nmol-l", "1e9"][..], "--cbg-nmol-l"),
    ] {
        let mut a = vec!["simulate", "--patient", "primary-hc", "--days", "1"];
        a.extend_from_slice(args);
        let o = hpa(&a);
        assert!(!o.status.success() && o.stdout.is_empty(), "{args:?}");
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
    }
    // w3 and kappa are parameters of linear kinetics only.
    let dir = tempfile::tempdir().unwrap();
    let toml = dir.path().join("p.toml");
    std::fs::write(&toml, "w3 = 0.006\n").unwrap();
    let o = hpa(&[
        "simulate",
        "--patient",
        "primary-hc",
        "--days",
        "1",
        "--params",
        toml.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("linear"),
        "{}",
        stderr(&o)
    );
    let o = hpa(&[
        "simulate",
        "--patient",
        "primary-hc",
        "--days",
        "1",
        "--kinetics",
        "linear",
        "--params",
        toml.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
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

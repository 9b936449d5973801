//! The `hpa simulate` and `hpa equilibrium` command lines: output format, and bad input giving
//! a clear message, a non-zero exit and no output file.

use std::path::Path;

mod common;

use common::{hpa, stderr};

#[test]
fn simulate_defaults_write_six_days_of_minutes_with_the_exact_header() {
    let o = hpa(&["simulate", "--patient", "secondary", "--regimen", "hc20"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t_min,crh,acth,cortisol,circadian,dose_mg"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 6 * 1440 + 1);
    assert_eq!(rows[0][0], 0.0);
    assert_eq!(rows.last().unwrap()[0], 8640.0);
    // Doses appear at 08:00, 14:00, 20:00 of each day and nowhere else.
    let dosed: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r[5] != 0.0)
        .map(|r| (r[0], r[5]))
        .collect();
    assert_eq!(dosed.len(), 18);
    assert_eq!(dosed[0], (480.0, 12.0));
    assert_eq!(dosed[2], (1200.0, 4.0));
    assert!(
        rows.iter()
            .all(|r| r[1..5].iter().all(|v| v.is_finite() && *v >= 0.0))
    );
}

#[test]
fn simulate_out_file_with_coarse_samples_and_given_initial_state() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.csv");
    let o = hpa(&[
        "simulate",
        "--patient",
        "primary",
        "--days",
        "2",
        "--sample-min",
        "30",
        "--initial",
        "10,20,5",
        "--dose-model",
        "oral",
        "--regimen",
        "08:00=10",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(o.stdout.is_empty());
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(text.lines().count(), 1 + 2 * 48 + 1);
    assert!(text.lines().nth(1).unwrap().starts_with("0,10,20,5,"));
}

#[test]
fn simulate_accepts_a_dose_file_and_a_params_file() {
    let dir = tempfile::tempdir().unwrap();
    let doses = dir.path().join("doses.csv");
    std::fs::write(&doses, "day,time,dose_mg\n1,08:00,10\n2,07:30,5\n").unwrap();
    let params = dir.path().join("p.toml");
    std::fs::write(&params, "kappa = 0.5\nk2 = 2e-5\n").unwrap();
    let o = hpa(&[
        "simulate",
        "--patient",
        "primary",
        "--days",
        "2",
        "--doses",
        doses.to_str().unwrap(),
        "--params",
        params.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows[480][5], 10.0);
    assert_eq!(rows[1440 + 450][5], 5.0);
    // kappa = 0.5: a 10 mg bolus raises cortisol by 5 µg/dL.
    assert!((rows[480][3] - rows[479][3] - 5.0).abs() < 0.01);
}

/// Run `args` with `--out FILE` and check: failure, a message naming `needle`, and that a
/// pre-existing output file is untouched while a new one is never created.
fn assert_rejected(args: &[&str], needle: &str) {
    let dir = tempfile::tempdir().unwrap();
    for existing in [false, true] {
        let out = dir.path().join("out.csv");
        if existing {
            std::fs::write(&out, "keep me").unwrap();
        } else {
            let _ = std::fs::remove_file(&out);
        }
        let mut full: Vec<&str> = args.to_vec();
        full.extend(["--out", out.to_str().unwrap()]);
        let o = hpa(&full);
        assert!(!o.status.success(), "{args:?} should fail");
        let e = stderr(&o);
        assert!(
            e.contains(needle),
            "{args:?}: stderr `{e}` should name `{needle}`"
        );
        assert!(!e.contains("panicked"), "{args:?} panicked: {e}");
        if existing {
            assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep me");
        } else {
            assert!(!Path::new(&out).exists(), "{args:?} created an output file");
        }
        let leftovers: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .collect();
        assert!(
            leftovers.len() <= usize::from(existing),
            "{args:?} left temporary files"
        );
    }
}

#[test]
fn bad_command_line_values_are_rejected_by_name() {
    let cases: [(&[&str], &str); 12] = [
        (&["--patient", "tertiary"], "tertiary"),
        (&["--regimen", "08:00=-5"], "-5"),
        (&["--regimen", "8am"], "8am"),
        (&["--days", "0"], "--days"),
        (&["--days", "100000"], "--days"),
        (&["--sample-min", "-1"], "sample interval"),
        (&["--sample-min", "NaN"], "sample interval"),
        (&["--sample-min", "0.00001"], "samples"),
        (&["--initial", "1,2"], "--initial"),
        (&["--initial", "1,x,3"], "ACTH"),
        (&["--initial", "1,2,-3"], "cortisol"),
        (&["--dose-model", "iv"], "iv"),
    ];
    for (extra, needle) in cases {
        // Every case starts from a valid command; the patient case replaces its --patient.
        let mut args = vec!["simulate", "--patient", "primary"];
        if extra[0] == "--patient" {
            args.truncate(1);
        }
        args.extend_from_slice(extra);
        assert_rejected(&args, needle);
    }
}

#[test]
fn bad_files_are_rejected_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let cases = [
        (write("unknown.toml", "k9 = 1.0\n"), "k9"),
        (write("nonfinite.toml", "w3 = nan\n"), "w3"),
        (write("negative.toml", "w3 = -0.1\n"), "w3"),
        (write("range.toml", "rho = 2\n"), "rho"),
        (write("string.toml", "k0 = \"big\"\n"), "k0"),
        (write("malformed.toml", "k0 = = 3\n"), "TOML"),
    ];
    for (file, needle) in &cases {
        assert_rejected(
            &["simulate", "--patient", "primary", "--params", file],
            needle,
        );
        let o = hpa(&[
            "equilibrium",
            "--patient",
            "primary",
            "--params",
            file,
            "--json",
        ]);
        assert!(
            !o.status.success() && stderr(&o).contains(needle),
            "equilibrium with {file}"
        );
    }
    assert_rejected(
        &[
            "simulate",
            "--patient",
            "primary",
            "--params",
            "/nonexistent.toml",
        ],
        "/nonexistent.toml",
    );
    let doses = [
        (write("d1.csv", "day,clock,mg\n1,08:00,5\n"), "header"),
        (write("d2.csv", "day,time,dose_mg\n0,08:00,5\n"), "line 2"),
        (write("d3.csv", "day,time,dose_mg\n1,8:00pm,5\n"), "8:00pm"),
        (write("d4.csv", "day,time,dose_mg\n1,08:00,-5\n"), "-5"),
        (write("d5.csv", "day,time,dose_mg\n9,08:00,5\n"), "outside"),
        (write("d6.csv", "day,time,dose_mg\n1,08:00\n"), "line 2"),
    ];
    for (file, needle) in &doses {
        assert_rejected(
            &["simulate", "--patient", "primary", "--doses", file],
            needle,
        );
    }
}

#[test]
fn equilibrium_json_has_the_documented_keys() {
    let o = hpa(&["equilibrium", "--patient", "primary", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in ["crh", "acth", "cortisol"] {
        assert!(v["state"][k].as_f64().unwrap() > 0.0);
    }
    assert!(v["circadian_mean"].as_f64().unwrap() > 0.0);
    let j = v["jacobian"].as_array().unwrap();
    assert_eq!(j.len(), 3);
    assert!(j.iter().all(|r| r.as_array().unwrap().len() == 3));
    // Row 3 of the seed model's Jacobian is [0, k2, -w3].
    assert_eq!(j[2][1].as_f64().unwrap(), 0.00001);
    assert_eq!(j[2][2].as_f64().unwrap(), -0.001871);
    assert_eq!(v["eigenvalues"].as_array().unwrap().len(), 3);
    assert!(v["residual"].as_f64().unwrap() < 1e-10);
}

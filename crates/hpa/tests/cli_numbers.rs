//! Numbers as a person reads them: negative values of numeric flags named by the flag, doses to
//! the dose step's precision and never adding up above the daily maximum, `hpa mpc`'s doses.csv
//! read by `hpa simulate --doses` as it is, numerical failures that name the file and the
//! parameter instead of the solver's text.

use std::fs;
use std::path::Path;

mod common;

use common::{hpa, stderr};

#[test]
fn negative_values_of_numeric_flags_are_named_by_the_flag() {
    let mpc = |flag: &str| -> Vec<String> {
        [
            "mpc",
            "--patient",
            "primary",
            "--reference",
            "10",
            "--out",
            "/nonexistent/run",
            flag,
            "-1",
        ]
        .map(String::from)
        .to_vec()
    };
    let mut cases: Vec<(Vec<String>, &str)> = [
        "--days",
        "--horizon",
        "--control-horizon",
        "--seed",
        "--ts-min",
        "--dose-step-mg",
        "--max-dose-mg",
        "--daily-max-mg",
        "--noise-sd",
        "--w-y",
        "--w-u",
    ]
    .into_iter()
    .map(|f| (mpc(f), f))
    .collect();
    for (cmd, flag) in [
        ("simulate --patient primary --days", "--days"),
        ("simulate --patient primary --sample-min", "sample interval"),
        ("linearize --patient primary --json --ts-min", "--ts-min"),
        ("serve --port", "--port"),
        (
            "equilibrium --patient primary --json --time-limit",
            "--time-limit",
        ),
    ] {
        let mut v: Vec<String> = cmd.split(' ').map(String::from).collect();
        v.push("-1".into());
        cases.push((v, flag));
    }
    for (args, flag) in &cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = hpa(&args);
        let e = stderr(&o);
        assert!(!o.status.success(), "{args:?}");
        assert!(e.contains(flag), "{args:?}: {e}");
        assert!(!e.contains("unexpected argument"), "{args:?}: {e}");
    }
}

/// The doses of a doses.csv as `(day, text)`.
fn doses(path: &Path) -> Vec<(u32, String)> {
    let text = fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), "day,clock,dose_mg");
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[2].to_string())
        })
        .collect()
}

/// `text` as a whole number of `1/10^decimals` mg, or `None` with more decimals.
fn in_units(text: &str, decimals: usize) -> Option<i64> {
    let (int, frac) = text.split_once('.').unwrap_or((text, ""));
    if frac.len() > decimals {
        return None;
    }
    let frac = format!("{frac:0<decimals$}");
    Some(int.parse::<i64>().ok()? * 10i64.pow(decimals as u32) + frac.parse::<i64>().unwrap_or(0))
}

fn mpc_run(dir: &Path, name: &str, extra: &[&str]) -> std::path::PathBuf {
    let out = dir.join(name);
    let mut args = vec![
        "mpc",
        "--patient",
        "primary",
        "--reference",
        "10",
        "--days",
        "3",
        "--out",
        out.to_str().unwrap(),
    ];
    if !extra.contains(&"--preset") {
        args.extend(["--preset", "recommended"]);
    }
    args.extend_from_slice(extra);
    let o = hpa(&args);
    assert!(o.status.success(), "{extra:?}: {}", stderr(&o));
    out
}

#[test]
fn doses_show_the_steps_precision_and_never_add_up_above_the_daily_maximum() {
    let dir = tempfile::tempdir().unwrap();
    for (name, extra, decimals) in [
        (
            "tenth",
            &["--dose-step-mg", "0.1", "--quantize", "round"][..],
            1,
        ),
        (
            "none",
            &["--quantize", "none", "--daily-max-mg", "20"][..],
            3,
        ),
    ] {
        let run = mpc_run(dir.path(), name, extra);
        let max_units = if name == "none" { 20_000 } else { 300 };
        let rows = doses(&run.join("doses.csv"));
        assert!(rows.iter().any(|(_, t)| t != "0"), "{name}: no dose given");
        let summary: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
        for day in 1..=3u32 {
            // Summed exactly, in whole units of the shown precision.
            let total: i64 = rows
                .iter()
                .filter(|(d, _)| *d == day)
                .map(|(_, t)| in_units(t, decimals).unwrap_or_else(|| panic!("{name}: dose `{t}`")))
                .sum();
            assert!(total <= max_units, "{name}, day {day}: {total}");
            let shown_total = summary["daily_totals_mg"][day as usize - 1]
                .as_f64()
                .unwrap();
            let text = shown_total.to_string();
            assert!(in_units(&text, decimals).is_some(), "{name}: total {text}");
            if name == "tenth" {
                assert_eq!(
                    in_units(&text, decimals).unwrap(),
                    total,
                    "{name}, day {day}"
                );
            }
        }
    }
}

#[test]
fn the_doses_csv_of_hpa_mpc_feeds_hpa_simulate_as_it_is() {
    let dir = tempfile::tempdir().unwrap();
    let run = mpc_run(dir.path(), "run", &[]);
    let out = dir.path().join("replay.csv");
    let doses_csv = run.join("doses.csv");
    let o = hpa(&[
        "simulate",
        "--patient",
        "primary",
        "--days",
        "3",
        "--doses",
        doses_csv.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The replay of the recommended doses on the same patient is the closed loop's trajectory
    // (no noise, bolus doses): an independent integration of the same doses.
    let read = |p: &Path| -> Vec<Vec<f64>> {
        fs::read_to_string(p)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    let replay = read(&out);
    let closed = read(&run.join("trajectory.csv"));
    assert_eq!(replay.len(), closed.len());
    let worst = replay
        .iter()
        .zip(&closed)
        .map(|(a, b)| (a[3] - b[3]).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-4, "largest cortisol difference {worst} µg/dL");
    let given: f64 = replay.iter().map(|r| r[5]).sum();
    assert!(given > 0.0);
}

#[test]
fn a_numerical_failure_names_the_file_and_the_parameter_not_the_solver() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("extreme.toml");
    fs::write(&file, "k0 = 1e300\nkappa = 0.9\n").unwrap();
    let o = hpa(&[
        "simulate",
        "--patient",
        "secondary",
        "--regimen",
        "hc20",
        "--days",
        "1",
        "--params",
        file.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains(file.to_str().unwrap()), "{e}");
    assert!(e.contains("`k0` = 1e300"), "{e}");
    for leaked in ["Initial step size", "max_steps", "Bad input", "(t, y)"] {
        assert!(!e.contains(leaked), "{e}");
    }
}

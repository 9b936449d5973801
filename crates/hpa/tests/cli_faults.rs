//! The faults found by trying to break `hpa fit`, `next`, `simulate` and `mpc`, each as its
//! reproducer with the safe outcome: the unit of a day curve, doses given twice, values below
//! the assay's limit, endless input files, unidentifiable fits, errors that name their input,
//! a dose late in the evening, and numbers as a person reads them.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use common::{hpa, stderr};

const CLOCKS: [&str; 9] = [
    "07:30", "09:00", "10:00", "12:00", "13:30", "15:00", "17:00", "19:30", "22:00",
];

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

/// A day curve on day 2: `header` then one row per clock with `values`.
fn curve(header: &str, values: &[&str]) -> String {
    let mut s = format!("{header}\n");
    for (c, v) in CLOCKS.iter().zip(values) {
        s.push_str(&format!("2,{c},{v}\n"));
    }
    s
}

fn fit(dir: &Path, measurements: &str, out: &str, extra: &[&str]) -> std::process::Output {
    let out = dir.join(out);
    // Linear kinetics: the faults below are the fit's of w3 and kappa.
    let mut args = vec![
        "fit",
        "--patient",
        "primary-hc",
        "--kinetics",
        "linear",
        "--regimen",
        "hc20",
        "--days",
        "2",
        "--measurements",
        measurements,
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    hpa(&args)
}

/// nmol/L of a patient with low cortisol (peak 94 nmol/L = 3.4 µg/dL): every value is below
/// the 100 µg/dL that one reading may reach, but not as a whole day curve.
const LOW_NMOL: [&str; 9] = ["14", "94", "80", "52", "38", "60", "44", "30", "40"];

#[test]
fn nanomoles_under_a_microgram_header_are_refused_as_a_day_curve() {
    let dir = tempfile::tempdir().unwrap();
    let wrong = write(
        dir.path(),
        "wrong.csv",
        &curve("day,time,cortisol_ug_dl", &LOW_NMOL),
    );
    let o = fit(dir.path(), &wrong, "a", &[]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("wrong.csv") && e.contains("median") && e.contains("cortisol_nmol_l"),
        "{e}"
    );
    assert!(!dir.path().join("a").exists());
    // Under the right header the same numbers fit.
    let right = write(
        dir.path(),
        "right.csv",
        &curve("day,time,cortisol_nmol_l", &LOW_NMOL),
    );
    let o = fit(dir.path(), &right, "b", &[]);
    assert!(matches!(o.status.code(), Some(0 | 3)), "{}", stderr(&o));
}

#[test]
fn a_dose_file_repeating_the_regimen_is_refused_not_summed() {
    let dir = tempfile::tempdir().unwrap();
    let doses = write(
        dir.path(),
        "d.csv",
        "day,time,dose_mg\n1,08:00,12\n1,14:00,4\n1,20:00,4\n2,08:00,12\n",
    );
    let m = write(
        dir.path(),
        "m.csv",
        &curve(
            "day,time,cortisol_ug_dl",
            &["1", "15", "12", "7", "4", "8", "5", "6", "3"],
        ),
    );
    let o = fit(dir.path(), &m, "f", &["--doses", &doses]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("d.csv, line 2") && e.contains("double dose"),
        "{e}"
    );
    assert!(!dir.path().join("f").exists());
    let out = dir.path().join("sim.csv");
    let o = hpa(&[
        "simulate",
        "--patient",
        "primary-hc",
        "--regimen",
        "hc20",
        "--doses",
        &doses,
        "--days",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("double dose"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
    // An extra dose at its own time still adds to the regimen.
    let extra = write(dir.path(), "x.csv", "day,time,dose_mg\n2,11:00,5\n");
    let o = hpa(&[
        "simulate",
        "--patient",
        "primary-hc",
        "--regimen",
        "hc20",
        "--doses",
        &extra,
        "--days",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn values_below_the_limit_of_quantification_are_censored() {
    let dir = tempfile::tempdir().unwrap();
    // The lab's "<14" (nmol/L) in the value column, and the same limit by a `loq` column.
    let mut values = [
        "<14", "480", "390", "240", "150", "300", "190", "250", "120",
    ];
    let m = write(
        dir.path(),
        "m.csv",
        &curve("day,time,cortisol_nmol_l", &values),
    );
    let o = fit(dir.path(), &m, "lt", &[]);
    assert!(matches!(o.status.code(), Some(0 | 3)), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("lt/fit.json")).unwrap())
            .unwrap();
    assert_eq!(v["n_below_loq"], 1);
    assert_eq!(v["residuals"][0]["below_loq"], true);
    assert!((v["residuals"][0]["measured_ug_dl"].as_f64().unwrap() - 14.0 / 27.59).abs() < 1e-9);
    values[0] = "";
    let mut text = String::from("day,time,cortisol_nmol_l,loq\n");
    for (c, x) in CLOCKS.iter().zip(values) {
        text.push_str(&format!("2,{c},{x},14\n"));
    }
    let m2 = write(dir.path(), "m2.csv", &text);
    let o = fit(dir.path(), &m2, "loq", &[]);
    assert!(matches!(o.status.code(), Some(0 | 3)), "{}", stderr(&o));
    let w: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("loq/fit.json")).unwrap())
            .unwrap();
    assert_eq!(w["parameters"], v["parameters"], "the same fit either way");
    // `hpa next` needs measured values: a censored one is named, nothing is printed.
    let o = hpa(&[
        "next",
        "--patient",
        "primary-hc",
        "--reference",
        "8",
        "--measurements",
        &m,
    ]);
    assert!(!o.status.success() && stderr(&o).contains("below the limit of quantification"));
    assert!(o.stdout.is_empty());
}

#[test]
fn an_endless_input_file_is_refused_after_its_cap() {
    let dir = tempfile::tempdir().unwrap();
    let start = Instant::now();
    let o = fit(dir.path(), "/dev/zero", "z", &[]);
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("/dev/zero") && e.contains("16 MiB"),
        "{e}"
    );
    let o = hpa(&[
        "simulate",
        "--patient",
        "primary",
        "--doses",
        "/dev/zero",
        "--days",
        "1",
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("16 MiB"),
        "{}",
        stderr(&o)
    );
    // Reading stops at the cap: far from the minutes an endless read would run.
    assert!(start.elapsed() < Duration::from_secs(60));
}

#[test]
fn a_flat_curve_is_fitted_with_an_identifiability_warning() {
    let dir = tempfile::tempdir().unwrap();
    let m = write(
        dir.path(),
        "flat.csv",
        &curve("day,time,cortisol_ug_dl", &["5"; 9]),
    );
    let o = fit(dir.path(), &m, "flat", &[]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{e}");
    assert!(
        e.contains("w3 and kappa are not identifiable separately"),
        "{e}"
    );
    // Numbers in warnings as a person reads them: 0.1554, not 1.5543e-1; 2.5, not 2.5000e0.
    assert!(!e.contains("e-1") && !e.contains("e0 "), "{e}");
}

#[test]
fn errors_name_the_parameter_or_flag_at_fault() {
    let dir = tempfile::tempdir().unwrap();
    let m = write(
        dir.path(),
        "m.csv",
        &curve(
            "day,time,cortisol_ug_dl",
            &["1", "15", "12", "7", "4", "8", "5", "6", "3"],
        ),
    );
    for (extra, needle) in [
        (vec!["--fit", "psi"], "`psi`"),
        (vec!["--assay-cv", "1e-9"], "--assay-cv"),
        (vec!["--fit", "w3,kappa,ka,F,k0,k1,k2"], "at most 6"),
    ] {
        let o = fit(dir.path(), &m, "e", &extra);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{extra:?}: {e}");
        assert!(e.contains(needle), "{extra:?}: {e}");
        assert!(!dir.path().join("e").exists());
    }
}

#[test]
fn a_dose_late_in_the_evening_counts_on_its_own_day() {
    // 10/5 mg and 5 mg at 23:40 on day 1, planning day 2 under a daily maximum and minimum of
    // 15 mg: the 23:40 dose belongs to day 1, so day 2 gets its full 15 mg.
    let dir = tempfile::tempdir().unwrap();
    let d = write(
        dir.path(),
        "d.csv",
        "day,time,dose_mg\n1,08:00,10\n1,14:00,5\n1,23:40,5\n",
    );
    let m = write(dir.path(), "m.csv", "day,time,cortisol_ug_dl\n1,13:00,8\n");
    let o = hpa(&[
        "next",
        "--patient",
        "primary-hc",
        "--reference",
        "6",
        "--doses",
        &d,
        "--measurements",
        &m,
        "--now",
        "2,06:00",
        "--days",
        "1",
        "--daily-max-mg",
        "15",
        "--daily-min-mg",
        "15",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    let day2: f64 = text
        .lines()
        .skip(1)
        .filter(|l| l.starts_with("2,"))
        .map(|l| l.rsplit(',').next().unwrap().parse::<f64>().unwrap())
        .sum();
    assert_eq!(day2, 15.0, "{text}");
}

/// Whether `s` holds a number with 7 or more decimals (float noise such as 0.7999999999976072).
fn has_long_decimal(s: &str) -> bool {
    let b = s.as_bytes();
    (0..b.len()).any(|i| {
        b[i] == b'.'
            && i > 0
            && b[i - 1].is_ascii_digit()
            && b[i + 1..].iter().take_while(|c| c.is_ascii_digit()).count() >= 7
    })
}

#[test]
fn notes_show_numbers_as_a_person_reads_them() {
    assert!(has_long_decimal("a 0.7999999999976072 mg") && !has_long_decimal("day 2 5.501 mg"));
    let dir = tempfile::tempdir().unwrap();
    let d = write(
        dir.path(),
        "d.csv",
        "day,time,dose_mg\n1,08:00,10\n1,14:00,5\n1,20:00,5\n",
    );
    let m = write(dir.path(), "m.csv", "day,time,cortisol_ug_dl\n1,13:00,20\n");
    // Continuous doses: the daily totals in the notes come from sums of unrounded doses.
    let o = hpa(&[
        "next",
        "--patient",
        "primary-hc",
        "--reference",
        "sin",
        "--doses",
        &d,
        "--measurements",
        &m,
        "--days",
        "3",
        "--quantize",
        "none",
        "--preset",
        "recommended",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let notes = stderr(&o);
    assert!(
        notes.contains("daily total outside the guideline"),
        "{notes}"
    );
    assert!(
        !has_long_decimal(&notes) && !notes.contains("-0 "),
        "{notes}"
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(!has_long_decimal(&out), "{out}");
}

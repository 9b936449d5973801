//! Traceable runs: `hpa mpc`'s summary records the version, every parameter, the parameter
//! file's SHA-256 (checked against coreutils' `sha256sum`), the dose model and the assay noise;
//! without `--out` (or with `--out -`) the doses go to stdout and no file is written; `hpa
//! reproduce --params --dose-model --days` re-runs the paper under other settings and says so.

mod common;

use std::process::Command;

use common::{hpa, stderr};

fn sha256sum(path: &std::path::Path) -> String {
    let o = Command::new("sha256sum")
        .arg(path)
        .output()
        .expect("sha256sum");
    String::from_utf8(o.stdout).unwrap()[..64].to_string()
}

#[test]
fn mpc_summary_records_version_parameters_params_file_dose_model_and_noise() {
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("p.toml");
    std::fs::write(&params, "kappa = 0.8\nk2 = 1.5e-5 # edited\n").unwrap();
    let out = dir.path().join("run");
    let svg = dir.path().join("run.svg");
    let o = hpa(&[
        "mpc",
        "--plot",
        svg.to_str().unwrap(),
        "--patient",
        "primary",
        "--reference",
        "10",
        "--days",
        "2",
        "--params",
        params.to_str().unwrap(),
        "--dose-model",
        "oral",
        "--noise-sd",
        "0.5",
        "--seed",
        "7",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(v["hpa_version"], env!("CARGO_PKG_VERSION"));
    let p = &v["parameters"];
    assert_eq!(
        (p["kappa"].as_f64(), p["k2"].as_f64()),
        (Some(0.8), Some(1.5e-5))
    );
    assert_eq!(
        (p["k0"].as_f64(), p["ka"].as_f64(), p["F"].as_f64()),
        (Some(43.809), Some(0.06), Some(1.0))
    );
    assert_eq!(v["params_file"]["path"], params.to_str().unwrap());
    assert_eq!(v["params_file"]["sha256"], sha256sum(&params));
    assert_eq!(v["dose_model"], "oral");
    assert_eq!(
        v["assay_noise"],
        serde_json::json!({"sd_ug_dl": 0.5, "seed": 7})
    );
}

#[test]
fn mpc_without_a_params_file_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = hpa(&[
        "mpc",
        "--patient",
        "secondary-hc",
        "--reference",
        "8",
        "--days",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(v["params_file"].is_null(), "{v}");
    assert_eq!(v["assay_noise"]["sd_ug_dl"], 0.0);
    // The -hc presets bind cortisol: the free-cortisol clearance is a parameter, kappa is not.
    assert_eq!(v["kinetics"], "binding");
    assert_eq!(v["parameters"]["cl_free"].as_f64(), Some(200.0), "{v}");
    assert!(v["parameters"]["kappa"].is_null(), "{v}");
}

#[test]
fn mpc_prints_its_doses_without_out_or_with_a_dash() {
    let dir = tempfile::tempdir().unwrap();
    let with_out = dir.path().join("run");
    let args = [
        "mpc",
        "--patient",
        "primary",
        "--reference",
        "sin",
        "--days",
        "2",
    ];
    let file_run = hpa(&[&args[..], &["--out", with_out.to_str().unwrap()]].concat());
    assert!(file_run.status.success(), "{}", stderr(&file_run));
    let expected = std::fs::read_to_string(with_out.join("doses.csv")).unwrap();
    for extra in [&[][..], &["--out", "-"][..]] {
        let o = Command::new(env!("CARGO_BIN_EXE_hpa"))
            .args([&args[..], extra].concat())
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(String::from_utf8(o.stdout).unwrap(), expected, "{extra:?}");
        assert!(
            !dir.path().join("-").exists(),
            "`--out -` made a folder named -"
        );
    }
    // Nothing but the run folder of the first call was written.
    let entries: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(entries, [std::ffi::OsString::from("run")]);
}

#[test]
fn a_bad_params_file_names_itself_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("bad.toml");
    std::fs::write(&params, "kappa = \"much\"\n").unwrap();
    let out = dir.path().join("run");
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary",
        "--reference",
        "10",
        "--params",
        params.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("bad.toml") && stderr(&o).contains("kappa"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
}

#[test]
fn reproduce_reruns_under_a_params_file_the_oral_dose_model_and_other_days_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("slow.toml");
    std::fs::write(&params, "kappa = 0.9\n").unwrap();
    let out = dir.path().join("results");
    let o = hpa(&[
        "reproduce",
        "--quiet",
        "--days",
        "2",
        "--dose-model",
        "oral",
        "--params",
        params.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    let section = report
        .split("## Changed from the paper's defaults")
        .nth(1)
        .unwrap()
        .split("## ")
        .next()
        .unwrap();
    assert!(
        section.contains("`--days 2`") && section.contains("`--dose-model oral`"),
        "{section}"
    );
    assert!(
        section.contains(&sha256sum(&params)) && section.contains("kappa = 0.9"),
        "{section}"
    );
    assert!(
        report.contains("- **Dose model**: `oral`"),
        "dose model line"
    );
    assert!(
        report.contains("(hpa's own aim, not a claim of the paper)"),
        "the report speaks of the project only"
    );
    // Two days of minute samples, the oral dose model and kappa in the figures' subtitles.
    let csv = std::fs::read_to_string(out.join("fig4_primary_open_loop.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 1440 + 1);
    let svg = std::fs::read_to_string(out.join("fig5_primary_ref10_paper_hormones.svg")).unwrap();
    assert!(
        svg.contains("2 days from the untreated equilibrium")
            && svg.contains("oral dose model, kappa = 0.9")
    );
}

#[test]
fn reproduce_refuses_a_bad_params_file_or_days_before_writing_anything() {
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("bad.toml");
    std::fs::write(&params, "k9 = 1\n").unwrap();
    let out = dir.path().join("results");
    let o = hpa(&[
        "reproduce",
        "--quiet",
        "--params",
        params.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("k9"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists(), "a bad parameter file wrote a report");
    let o = hpa(&[
        "reproduce",
        "--quiet",
        "--days",
        "0",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("days"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
}

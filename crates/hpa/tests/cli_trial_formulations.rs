//! Formulations as trial policies: `plenadren:SPEC`, `efmody:SPEC`, `pump:FILE`, `pump:standard`
//! and `clinical:FORMULATION` run, bad ones are refused naming the policy; a Plenadren arm is
//! `hpa simulate --formulation plenadren` of the same patient; the pump's clinical plans stay
//! within the daily band; the files are the same for one and two threads; a merge refuses
//! shards whose pump program files differ.

mod common;

use std::path::Path;

use common::{csv_rows, hpa, stderr};

const PUMP_CSV: &str = "start,end,mg_per_h\n00:00,02:00,0.2\n02:00,08:00,1.6\n\
                        08:00,16:00,0.7\n16:00,24:00,0.4\n";

/// Run a small trial of `policies` (plus `extra` flags) into `out`.
fn trial(policies: &[&str], extra: &[&str], out: &Path) -> std::process::Output {
    let mut args = vec![
        "trial",
        "--population",
        "primary-hc",
        "--patients",
        "4",
        "--seed",
        "3",
        "--days",
        "2",
    ];
    for p in policies {
        args.extend(["--policy", p]);
    }
    args.extend_from_slice(extra);
    if !extra.contains(&"--information") {
        args.extend(["--information", "oracle"]);
    }
    args.extend(["--out", out.to_str().unwrap()]);
    hpa(&args)
}

fn ok(o: std::process::Output) {
    assert!(o.status.success(), "{}", stderr(&o));
}

/// patients.csv as (header, rows), its quoted policy names unquoted.
fn patients(dir: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut rdr = csv::Reader::from_path(dir.join("patients.csv")).unwrap();
    let header = rdr.headers().unwrap().iter().map(String::from).collect();
    let rows = rdr
        .records()
        .map(|r| r.unwrap().iter().map(String::from).collect())
        .collect();
    (header, rows)
}

fn col(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap()
}

#[test]
fn bad_formulation_policies_are_refused_naming_the_policy() {
    let dir = tempfile::tempdir().unwrap();
    let bad_rate = dir.path().join("bad.csv");
    std::fs::write(&bad_rate, "start,end,mg_per_h\n00:00,08:00,0.25\n").unwrap();
    let bad_rate = format!("pump:{}", bad_rate.display());
    let missing = format!("pump:{}", dir.path().join("none.csv").display());
    for (policy, extra, needle) in [
        (
            "plenadren:07:00=7.5",
            &[][..],
            "not made of whole 5, 20 mg units",
        ),
        ("plenadren:07:00=10,19:00=10", &[], "once a day, on waking"),
        ("efmody:07:00=20", &[], "at bedtime and on waking"),
        ("efmody:23:00=12,07:00=10", &[], "12 mg at 23:00"),
        (&missing, &[], "none.csv"),
        ("pump:", &[], "expected pump:FILE.csv"),
        (&bad_rate, &[], "resolution of 0.1 mg/h"),
        (
            "clinical:tablet",
            &[],
            "expected ir, plenadren, efmody or pump",
        ),
        (
            "efmody:23:00=20,07:00=10",
            &["--dose-model", "bolus"],
            "the efmody formulation releases into the depot of the oral dose model",
        ),
        (
            "clinical:pump",
            &["--dose-model", "bolus"],
            "the pump formulation releases into the depot",
        ),
    ] {
        let o = trial(&[policy], extra, &dir.path().join("out"));
        let e = stderr(&o);
        assert!(!o.status.success(), "{policy}: accepted");
        assert!(e.contains(&format!("`{policy}`")), "{policy}: {e}");
        assert!(e.contains(needle), "{policy}: {e}");
        assert!(!dir.path().join("out").exists(), "{policy}: wrote output");
    }
}

#[test]
fn every_formulation_policy_runs_and_counts_against_its_own_rules() {
    let dir = tempfile::tempdir().unwrap();
    let pump = dir.path().join("program.csv");
    std::fs::write(&pump, PUMP_CSV).unwrap();
    let pump = format!("pump:{}", pump.display());
    let policies = [
        "hc20",
        "plenadren:07:00=20",
        "efmody:23:00=20,07:00=10",
        &pump,
        "pump:standard",
        "clinical:ir",
        "clinical:plenadren",
        "clinical:efmody",
        "clinical:pump",
    ];
    let out = dir.path().join("t");
    ok(trial(&policies, &[], &out));
    let (h, rows) = patients(&out);
    let (policy, status, daily) = (
        col(&h, "policy"),
        col(&h, "status"),
        col(&h, "mean_daily_mg"),
    );
    let (stops, limit) = (col(&h, "hard_stop_violations"), col(&h, "limit_violations"));
    let number = |r: &Vec<String>, c: usize| r[c].parse::<f64>().unwrap();
    for r in &rows {
        assert_eq!(r[status], "ok", "{r:?}");
        let expected = match r[policy].as_str() {
            "plenadren:07:00=20" => Some(20.0),
            "efmody:23:00=20,07:00=10" => Some(30.0),
            // 0.2·2 + 1.6·6 + 0.7·8 + 0.4·8 mg of infusion a day.
            p if p == pump => Some(18.8),
            "pump:standard" => Some(18.0),
            _ => None,
        };
        if let Some(mg) = expected {
            assert!((number(r, daily) - mg).abs() < 1e-9, "{r:?}");
        }
        // Efmody's 30 mg/day is above the band (both days) and 10 mg more than the 20 before.
        let want_stops = if r[policy].starts_with("efmody") {
            3.0
        } else {
            0.0
        };
        if r[policy] != "hc20" {
            assert_eq!(number(r, stops), want_stops, "{r:?}");
            assert_eq!(number(r, limit), 0.0, "{r:?}");
        }
    }
    // The pump's infusion is no intake: its doses.csv rows are none.
    let doses = std::fs::read_to_string(out.join("doses.csv")).unwrap();
    assert!(!doses.contains("pump"), "{doses}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let below = |p: &str| {
        summary["policies"][p]["below_3_at_0700"]["mean"]
            .as_f64()
            .unwrap()
    };
    // Efmody's bedtime dose and the pump's night blocks cover 07:00.
    assert_eq!(below("clinical:efmody"), 0.0);
    assert_eq!(below("clinical:pump"), 0.0);
}

/// `hpa simulate` of patient `row` of patients.csv (its drawn parameters as a params file).
fn simulate_patient(h: &[String], row: &[String], dir: &Path, args: &[&str]) -> Vec<f64> {
    let drawn = ["k0", "k1", "k2", "ka", "F", "cbg", "v_free", "cl_free"];
    let toml: String = drawn
        .iter()
        .map(|k| format!("{k} = {}\n", row[col(h, k)]))
        .collect();
    let params = dir.join(format!("p{}.toml", row[0]));
    std::fs::write(&params, toml).unwrap();
    let mut a = vec!["simulate", "--patient", "primary-hc", "--days", "2"];
    a.extend(["--params", params.to_str().unwrap()]);
    a.extend_from_slice(args);
    let o = hpa(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    let (sh, srows) = csv_rows(&String::from_utf8(o.stdout).unwrap());
    let c = col(&sh, "cortisol");
    srows.iter().map(|r| r[c].parse().unwrap()).collect()
}

#[test]
fn a_plenadren_arm_is_hpa_simulate_of_the_same_patient() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let clocks = "03:00,07:00,08:00,09:30,12:00,20:00";
    ok(trial(
        &["plenadren:07:00=20"],
        &["--sample-clock", clocks],
        &out,
    ));
    let (h, rows) = patients(&out);
    let (sh, samples) = csv_rows(&std::fs::read_to_string(out.join("samples.csv")).unwrap());
    let (p, day, clock, value) = (
        col(&sh, "patient"),
        col(&sh, "day"),
        col(&sh, "clock"),
        col(&sh, "cortisol_ug_dl"),
    );
    let args = ["--formulation", "plenadren", "--regimen", "07:00=20"];
    let mut compared = 0;
    for row in &rows {
        let c = simulate_patient(&h, row, dir.path(), &args);
        for s in samples.iter().filter(|s| s[p] == row[0]) {
            let (hh, mm) = s[clock].split_once(':').unwrap();
            let d: usize = s[day].parse().unwrap();
            let i =
                (d - 1) * 1440 + hh.parse::<usize>().unwrap() * 60 + mm.parse::<usize>().unwrap();
            let trial_value: f64 = s[value].parse().unwrap();
            // The trial integrates at rtol 1e-5, `hpa simulate` tighter.
            assert!(
                (trial_value / c[i] - 1.0).abs() < 1e-3,
                "patient {} day {d} {}: {trial_value} vs {}",
                row[0],
                s[clock],
                c[i]
            );
            compared += 1;
        }
    }
    assert_eq!(compared, 4 * 2 * 6);
}

#[test]
fn files_are_identical_for_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let pump = dir.path().join("program.csv");
    std::fs::write(&pump, PUMP_CSV).unwrap();
    let pump = format!("pump:{}", pump.display());
    let policies = [
        "clinical:efmody",
        "clinical:pump",
        &pump,
        "plenadren:07:00=20",
    ];
    let (one, two) = (dir.path().join("t1"), dir.path().join("t2"));
    let extra = ["--information", "population", "--sample-clock", "07:00"];
    ok(trial(
        &policies,
        &[&extra[..], &["--threads", "1"]].concat(),
        &one,
    ));
    ok(trial(
        &policies,
        &[&extra[..], &["--threads", "2"]].concat(),
        &two,
    ));
    let names = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(&one), names(&two));
    for n in names(&one) {
        assert!(
            std::fs::read(one.join(&n)).unwrap() == std::fs::read(two.join(&n)).unwrap(),
            "{n} differs"
        );
    }
}

#[test]
fn a_merge_refuses_shards_whose_pump_programs_differ() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("program.csv");
    let policy = format!("pump:{}", file.display());
    let shard = |k: &str, text: &str| {
        std::fs::write(&file, text).unwrap();
        let out = dir.path().join(format!("s{}", &k[..1]));
        ok(trial(&[&policy], &["--shard", k], &out));
        out
    };
    let a = shard("1/2", PUMP_CSV);
    let b = shard("2/2", &PUMP_CSV.replace("1.6", "1.5"));
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("trial.json")).unwrap()).unwrap();
    let files = &manifest["policy_files"];
    assert_eq!(files[0]["policy"], policy.as_str(), "{files}");
    assert_eq!(files[0]["sha256"].as_str().unwrap().len(), 64, "{files}");
    let report = std::fs::read_to_string(a.join("report.md")).unwrap();
    assert!(report.contains(files[0]["sha256"].as_str().unwrap()));
    let merged = dir.path().join("m");
    let o = hpa(&[
        "trial",
        "merge",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("policy_files"), "{}", stderr(&o));
    assert!(!merged.exists());
}

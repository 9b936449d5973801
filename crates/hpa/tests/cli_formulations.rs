//! `hpa simulate --formulation`: `ir` is the oral dose model, the modified-release forms show
//! their published profiles, the pump reads its program, and bad programs and doses are refused
//! with the input named, a non-zero exit and no output.

mod common;

use common::{csv_rows, hpa, stderr};

fn simulate(args: &[&str]) -> String {
    let mut all = vec!["simulate", "--patient", "primary-hc", "--days", "2"];
    all.extend_from_slice(args);
    let o = hpa(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    String::from_utf8(o.stdout).unwrap()
}

/// Column `name` of a CSV text as numbers.
fn column(text: &str, name: &str) -> Vec<f64> {
    let (header, rows) = csv_rows(text);
    let c = header.iter().position(|h| h == name).unwrap();
    rows.iter().map(|r| r[c].parse().unwrap()).collect()
}

#[test]
fn ir_is_the_oral_dose_model() {
    let ir = simulate(&["--formulation", "ir", "--regimen", "hc20"]);
    let oral = simulate(&["--dose-model", "oral", "--regimen", "hc20"]);
    assert_eq!(ir, oral);
}

#[test]
fn plenadren_and_efmody_show_their_published_profiles() {
    let text = simulate(&["--formulation", "plenadren", "--regimen", "07:00=20"]);
    let c = column(&text, "cortisol");
    let doses = column(&text, "dose_mg");
    assert_eq!(doses[420], 20.0);
    // Day 1 after the 07:00 dose: peak 431 ± 126 nmol/L (27.59 nmol/L per µg/dL).
    let peak = c[420..1440].iter().cloned().fold(0.0, f64::max) * 27.59;
    assert!((peak - 431.0).abs() <= 126.0, "{peak}");
    let text = simulate(&["--formulation", "efmody", "--regimen", "23:00=20,07:00=10"]);
    let c = column(&text, "cortisol");
    // Day 2: the peak in the morning, 06:00–10:00.
    let day2 = &c[1440..2880];
    let at = (0..1440)
        .max_by(|&a, &b| day2[a].total_cmp(&day2[b]))
        .unwrap();
    assert!((360..=600).contains(&at), "peak at {at} min");
}

#[test]
fn the_pump_reads_its_program_and_refuses_bad_ones_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("rates.csv");
    std::fs::write(
        &good,
        "start,end,mg_per_h\n00:00,02:00,0.2\n02:00,04:00,0.9\n04:00,08:00,1.6\n\
         08:00,12:00,0.8\n12:00,16:00,0.6\n16:00,19:00,0.6\n19:00,24:00,0.4\n",
    )
    .unwrap();
    let text = simulate(&["--formulation", "pump", "--rates", good.to_str().unwrap()]);
    let c = column(&text, "cortisol");
    assert!(
        c[1440 + 480] > 2.0 * c[1440 + 1380],
        "{} {}",
        c[1920],
        c[2820]
    );
    let out = dir.path().join("out.csv");
    for (rows, needle) in [
        ("00:00,09:00,0.4\n08:00,12:00,1.0\n", "overlaps"),
        ("00:00,09:00,-0.4\n", "negative"),
        ("00:00,09:00,40\n", "5 mg/h"),
        ("00:00,09:00,0.25\n", "resolution"),
        ("09:00,08:00,1\n", "before its end"),
    ] {
        let bad = dir.path().join("bad.csv");
        std::fs::write(&bad, format!("start,end,mg_per_h\n{rows}")).unwrap();
        let o = hpa(&[
            "simulate",
            "--patient",
            "primary-hc",
            "--formulation",
            "pump",
            "--rates",
            bad.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let e = stderr(&o);
        assert!(
            !o.status.success() && e.contains("bad.csv") && e.contains(needle),
            "{e}"
        );
        assert!(!out.exists());
    }
}

#[test]
fn split_modified_release_doses_and_a_bolus_dose_model_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let rates = dir.path().join("rates.csv");
    std::fs::write(&rates, "start,end,mg_per_h\n00:00,24:00,0.8\n").unwrap();
    let rates_path = rates.to_str().unwrap();
    for (args, needle) in [
        (
            vec!["--formulation", "plenadren", "--regimen", "07:00=7.5"],
            "whole",
        ),
        (
            vec![
                "--formulation",
                "efmody",
                "--regimen",
                "23:00=20",
                "--dose-model",
                "bolus",
            ],
            "--dose-model",
        ),
        (vec!["--formulation", "pump"], "--rates"),
        (vec!["--rates", rates_path], "--formulation pump"),
        (
            vec!["--formulation", "tablet"],
            "expected ir, plenadren, efmody or pump",
        ),
    ] {
        let mut all = vec!["simulate", "--patient", "primary-hc"];
        all.extend_from_slice(&args);
        let o = hpa(&all);
        let e = stderr(&o);
        assert!(!o.status.success() && e.contains(needle), "{args:?}: {e}");
        assert!(o.stdout.is_empty());
    }
}

#[test]
fn compare_plans_every_formulation_into_one_table_and_one_figure() {
    let dir = tempfile::tempdir().unwrap();
    let (table, fig) = (dir.path().join("t.csv"), dir.path().join("f.svg"));
    let o = hpa(&[
        "compare",
        "--patient",
        "primary-hc",
        "--formulations",
        "ir,plenadren,efmody,pump",
        "--out",
        table.to_str().unwrap(),
        "--plot",
        fig.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (header, rows) = csv_rows(&std::fs::read_to_string(&table).unwrap());
    assert_eq!(
        header[..4],
        ["formulation", "plan", "daily_mg", "intakes_per_day"]
    );
    let names: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
    assert_eq!(names, ["ir", "plenadren", "efmody", "pump"]);
    // Plenadren once on waking; the pump's rates on its 0.1 mg/h resolution, no intakes.
    assert_eq!(rows[1][3], "1");
    assert!(rows[1][1].starts_with("07:00="), "{}", rows[1][1]);
    assert_eq!(rows[3][3], "0");
    for block in rows[3][1].split(';') {
        let rate = block.split('@').nth(1).unwrap();
        assert!(rate.len() <= 4, "{block}");
    }
    let svg = std::fs::read_to_string(&fig).unwrap();
    assert!(svg.contains("plenadren") && svg.contains("healthy band"));
    // --days does not apply (a plan runs three days) and is refused.
    let o = hpa(&[
        "compare",
        "--patient",
        "primary-hc",
        "--formulations",
        "ir",
        "--days",
        "4",
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("--days"),
        "{}",
        stderr(&o)
    );
    // A formulation named twice is refused and nothing is written.
    let out = dir.path().join("twice.csv");
    let o = hpa(&[
        "compare",
        "--patient",
        "primary-hc",
        "--formulations",
        "ir,ir",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("named twice"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
}

#[test]
fn mpc_plans_within_a_formulation_under_its_rules() {
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary-hc",
        "--reference",
        "healthy",
        "--formulation",
        "efmody",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (_, rows) = csv_rows(&String::from_utf8(o.stdout).unwrap());
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0][0], "efmody");
    // At bedtime and on waking, whole capsules (multiples of 5 mg).
    let intakes: Vec<(&str, f64)> = rows[0][1]
        .split(';')
        .map(|i| {
            let (t, mg) = i.split_once('=').unwrap();
            (t, mg.parse().unwrap())
        })
        .collect();
    assert_eq!(
        intakes.iter().map(|i| i.0).collect::<Vec<_>>(),
        ["07:00", "23:00"]
    );
    assert!(
        intakes
            .iter()
            .all(|i| i.1 > 0.0 && (i.1 / 5.0).fract() == 0.0)
    );
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary-hc",
        "--reference",
        "healthy",
        "--formulation",
        "pump",
        "--seed",
        "3",
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("--seed"),
        "{}",
        stderr(&o)
    );
}

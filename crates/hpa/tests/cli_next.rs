//! `hpa next`: replaying a closed loop's own measurements and doses gives the dose it gave next;
//! the history's files in either unit and either clock header; bad input named by file and line.

mod common;

use std::path::Path;

use common::{csv_rows, hpa, stderr};

const MEASURE: [&str; 8] = [
    "00:00", "04:00", "07:00", "10:00", "13:00", "17:00", "19:00", "22:00",
];

fn minute(day: u32, clock: &str) -> usize {
    let (h, m) = clock.split_once(':').unwrap();
    (day as usize - 1) * 1440 + h.parse::<usize>().unwrap() * 60 + m.parse::<usize>().unwrap()
}

fn write(path: &Path, text: &str) -> String {
    std::fs::write(path, text).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn replaying_an_mpc_run_gives_the_dose_it_gave_at_the_next_opportunity() {
    let dir = tempfile::tempdir().unwrap();
    for (patient, reference, preset) in [
        ("secondary", "sin", "recommended"),
        ("primary", "10", "paper"),
    ] {
        let out = dir.path().join(format!("{patient}-{preset}"));
        let flags = [
            "--patient",
            patient,
            "--reference",
            reference,
            "--preset",
            preset,
        ];
        let measure = MEASURE.join(",");
        let mut args = vec!["mpc", "--days", "3", "--measure-times", &measure];
        args.extend(flags);
        args.extend(["--out", out.to_str().unwrap()]);
        let o = hpa(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let (_, traj) = csv_rows(&std::fs::read_to_string(out.join("trajectory.csv")).unwrap());
        let doses_text = std::fs::read_to_string(out.join("doses.csv")).unwrap();
        let (header, doses) = csv_rows(&doses_text);
        assert!(doses.iter().any(|r| r[2] != "0"), "{doses_text}");
        // The history up to opportunity i: the doses before it, the measurements up to its
        // minute (none falls on a dosing time, so the trajectory holds them exactly).
        for i in [0, 1, 2, 3, 5, 7, 8] {
            let t_opp = minute(doses[i][0].parse().unwrap(), &doses[i][1]);
            let mut dfile = header.join(",") + "\n";
            for r in &doses[..i] {
                dfile += &(r.join(",") + "\n");
            }
            let mut mfile = String::from("day,time,cortisol_ug_dl\n");
            for day in 1..=3u32 {
                for c in MEASURE {
                    let t = minute(day, c);
                    if t <= t_opp {
                        mfile += &format!("{day},{c},{}\n", traj[t][3]);
                    }
                }
            }
            let d = write(&dir.path().join(format!("d{i}.csv")), &dfile);
            let m = write(&dir.path().join(format!("m{i}.csv")), &mfile);
            let now = format!("{},{}", doses[i][0], doses[i][1]);
            let mut args = vec!["next", "--doses", &d, "--measurements", &m];
            if i % 2 == 1 {
                args.extend(["--now", &now]);
            }
            args.extend(flags);
            let o = hpa(&args);
            assert!(o.status.success(), "{}", stderr(&o));
            let (h, rows) = csv_rows(&String::from_utf8(o.stdout).unwrap());
            assert_eq!(h.join(","), "day,clock,dose_mg");
            assert_eq!(rows[0], doses[i], "{patient} {preset}: opportunity {i}");
            assert_eq!(rows.len(), 3, "one day of opportunities from now");
        }
    }
}

#[test]
fn a_day_curve_in_nmol_per_litre_plans_like_the_same_curve_in_micrograms() {
    let dir = tempfile::tempdir().unwrap();
    let curve = [
        ("07:00", 1.2),
        ("09:00", 14.5),
        ("12:00", 6.1),
        ("15:00", 9.8),
        ("19:00", 3.9),
    ];
    let ug: String = curve.iter().map(|(c, v)| format!("1,{c},{v}\n")).collect();
    let nmol: String = curve
        .iter()
        .map(|(c, v)| format!("1,{c},{}\n", v * 27.59))
        .collect();
    let a = write(
        &dir.path().join("ug.csv"),
        &format!("day,time,cortisol_ug_dl\n{ug}"),
    );
    let b = write(
        &dir.path().join("nmol.csv"),
        &format!("day,clock,cortisol_nmol_l\n{nmol}"),
    );
    let d = write(
        &dir.path().join("d.csv"),
        "day,time,dose_mg\n1,08:00,12\n1,14:00,4\n",
    );
    let out = dir.path().join("next.csv");
    let run = |m: &str, out: Option<&Path>| {
        let mut args = vec![
            "next",
            "--patient",
            "primary",
            "--reference",
            "10",
            "--doses",
            &d,
            "--measurements",
            m,
            "--days",
            "2",
            "--preset",
            "recommended",
        ];
        if let Some(p) = out {
            args.extend(["--out", p.to_str().unwrap()]);
        }
        let o = hpa(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8(o.stdout).unwrap()
    };
    let from_ug = run(&a, None);
    assert_eq!(run(&b, None), from_ug);
    // Now is the 19:00 measurement: the first row is the 20:00 dose of day 1, then day 2 and
    // day 3 up to 19:00 (two days from now), every dose within the limits.
    let (_, rows) = csv_rows(&from_ug);
    let when: Vec<(&str, &str)> = rows
        .iter()
        .map(|r| (r[0].as_str(), r[1].as_str()))
        .collect();
    assert_eq!(
        when,
        [
            ("1", "20:00"),
            ("2", "08:00"),
            ("2", "14:00"),
            ("2", "20:00"),
            ("3", "08:00"),
            ("3", "14:00")
        ]
    );
    let day1: f64 = 16.0 + rows[0][2].parse::<f64>().unwrap();
    assert!(day1 <= 30.0, "{rows:?}");
    for r in &rows {
        let v: f64 = r[2].parse().unwrap();
        assert!((0.0..=15.0).contains(&v) && v % 5.0 == 0.0, "{r:?}");
    }
    assert!(rows.iter().any(|r| r[2] != "0"));
    // --out writes the same CSV and prints nothing.
    assert_eq!(run(&a, Some(&out)), "");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), from_ug);
}

#[test]
fn bad_history_is_named_by_file_and_line_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never.csv");
    let base = [
        "next",
        "--patient",
        "primary",
        "--reference",
        "10",
        "--out",
        out.to_str().unwrap(),
    ];
    let m_ok = write(
        &dir.path().join("ok.csv"),
        "day,time,cortisol_ug_dl\n1,07:00,2\n",
    );
    for (extra, needle) in [
        (vec![], "no history"),
        (
            vec![
                "--measurements".to_string(),
                write(
                    &dir.path().join("m1.csv"),
                    "day,time,cortisol_ug_dl\n1,07:00,2\n1,09:00,450\n",
                ),
            ],
            "line 3: cortisol 450 µg/dL is implausible",
        ),
        (
            vec![
                "--measurements".to_string(),
                write(&dir.path().join("m2.csv"), "day,time,cortisol\n1,07:00,2\n"),
            ],
            "m2.csv, line 1",
        ),
        (
            vec![
                "--doses".to_string(),
                write(&dir.path().join("d1.csv"), "day,time,dose_mg\n1,08:00,-5\n"),
            ],
            "d1.csv, line 2",
        ),
        (
            vec![
                "--doses".to_string(),
                write(&dir.path().join("d2.csv"), "day,hour,dose_mg\n"),
            ],
            "(or `clock` for `time`)",
        ),
        (
            vec![
                "--measurements".to_string(),
                m_ok.clone(),
                "--now".to_string(),
                "1,06:00".to_string(),
            ],
            "--now",
        ),
        (
            vec![
                "--measurements".to_string(),
                m_ok.clone(),
                "--now".to_string(),
                "1;06:00".to_string(),
            ],
            "expected DAY,HH:MM",
        ),
        (
            vec![
                "--measurements".to_string(),
                m_ok.clone(),
                "--days".to_string(),
                "0".to_string(),
            ],
            "--days 0",
        ),
        (
            vec![
                "--measurements".to_string(),
                m_ok.clone(),
                "--horizon".to_string(),
                "0".to_string(),
            ],
            "--horizon",
        ),
    ] {
        let mut args: Vec<&str> = base.to_vec();
        args.extend(extra.iter().map(String::as_str));
        let o = hpa(&args);
        assert!(!o.status.success(), "{args:?}");
        let e = stderr(&o);
        assert!(e.contains(needle), "{args:?}: {e}");
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
}

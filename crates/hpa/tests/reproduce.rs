//! `hpa reproduce` and `--plot`, run through the binary into temporary folders.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;

use common::{command as hpa, csv_numbers as read_csv};

/// One reproduction shared by the tests of this file.
fn reproduction() -> &'static Path {
    static DIR: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &DIR.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("results");
        let o = hpa()
            .args(["reproduce", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "reproduce failed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let progress = String::from_utf8_lossy(&o.stderr);
        assert!(
            progress.contains("computed") && progress.contains("wrote"),
            "{progress}"
        );
        (tmp, out)
    })
    .1
}

fn report() -> String {
    std::fs::read_to_string(reproduction().join("report.md")).unwrap()
}

/// Targets of `![..](X.png)` in the report.
fn figure_stems(md: &str) -> Vec<String> {
    let mut v = Vec::new();
    let mut rest = md;
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        let end = rest.find(')').unwrap();
        let target = &rest[..end];
        if let Some(stem) = target.strip_suffix(".png") {
            v.push(stem.to_string());
        }
    }
    v
}

/// Width and height from a PNG's IHDR chunk, after checking the signature.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

/// Share of pixels that are not white, from a full decode.
fn ink_fraction(bytes: &[u8]) -> f64 {
    let dec = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let px = &buf[..info.buffer_size()];
    let ch = info.color_type.samples();
    let n = px.len() / ch;
    let ink = px
        .chunks(ch)
        .filter(|p| p[..3].iter().any(|&c| c < 250))
        .count();
    ink as f64 / n as f64
}

/// A minimal well-formedness check: one root `<svg>`, every element closed in order.
fn check_svg(text: &str) {
    assert!(text.contains("<svg") && text.trim_end().ends_with("</svg>"));
    let mut stack: Vec<String> = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find('<') {
        rest = &rest[i + 1..];
        let end = rest.find('>').expect("unterminated tag");
        let tag = &rest[..end];
        rest = &rest[end + 1..];
        if tag.starts_with('?') || tag.starts_with('!') {
            continue;
        }
        if let Some(name) = tag.strip_prefix('/') {
            assert_eq!(
                stack.pop().as_deref(),
                Some(name.trim()),
                "mismatched </{name}>"
            );
        } else if !tag.ends_with('/') {
            let name = tag.split_whitespace().next().unwrap().to_string();
            stack.push(name);
        }
    }
    assert!(stack.is_empty(), "unclosed elements {stack:?}");
    assert!(text.contains("<text"), "an SVG figure without text");
}

#[test]
fn every_figure_of_the_report_exists_as_valid_svg_and_png_of_a_sensible_size() {
    let md = report();
    let stems = figure_stems(&md);
    // Every relative link of the report resolves.
    let mut rest = md.as_str();
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        let target = &rest[..rest.find(')').unwrap()];
        assert!(reproduction().join(target).is_file(), "dead link {target}");
    }
    // The report shows every PNG the folder holds, and no other.
    let mut pngs: Vec<String> = std::fs::read_dir(reproduction())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter_map(|n| n.strip_suffix(".png").map(String::from))
        .collect();
    pngs.sort();
    let mut shown = stems.clone();
    shown.sort();
    assert_eq!(pngs, shown);
    // 1, 2a, 2b, 3, 4, 6; and two figures (doses, hormones) for each of the 12 MPC cases.
    assert_eq!(stems.len(), 30, "{stems:?}");
    for ai in ["primary", "secondary"] {
        for r in ["10", "15", "sin"] {
            for preset in ["paper", "recommended"] {
                for kind in ["doses", "hormones"] {
                    let stem = format!("fig5_{ai}_ref{r}_{preset}_{kind}");
                    assert!(stems.contains(&stem), "{stem} missing from the report");
                }
            }
        }
    }
    for stem in &stems {
        let dir = reproduction();
        let png = std::fs::read(dir.join(format!("{stem}.png"))).unwrap();
        let (w, h) = png_size(&png);
        assert!(
            (1000..=3000).contains(&w) && (400..=3000).contains(&h),
            "{stem}.png {w}×{h}"
        );
        let ink = ink_fraction(&png);
        assert!(
            (0.01..0.6).contains(&ink),
            "{stem}.png: {ink} of the pixels inked"
        );
        let svg = std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap();
        check_svg(&svg);
        assert!(
            svg.contains(&format!("width=\"{w}\"")) && svg.contains(&format!("height=\"{h}\""))
        );
        assert!(
            dir.join(format!("{stem}.csv")).exists()
                || dir
                    .join(format!(
                        "{}_trajectory.csv",
                        stem.trim_end_matches("_doses")
                            .trim_end_matches("_hormones")
                    ))
                    .exists(),
            "{stem}: no data"
        );
    }
}

struct Recomputed {
    daily_dose_mg: f64,
    mean: f64,
    min: f64,
    max: f64,
    in_range: f64,
    rmse: f64,
}

/// Metrics from day 2 of one strategy in a CSV, computed here from the raw columns.
fn recompute(path: &Path, strategy: &str, reference: &str) -> Recomputed {
    let (header, rows) = read_csv(path);
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("{name} not in {header:?}"))
    };
    let open_loop = header.iter().any(|h| h == "ref_10");
    let (c, d, r) = if open_loop {
        let key = match strategy {
            "normal" => "normal",
            "untreated" => "untreated",
            "HC 20 mg/day" => "hc20",
            "HC 25 mg/day" => "hc25",
            s => panic!("strategy {s}"),
        };
        let rc = match reference {
            "10 µg/dL" => Some(col("ref_10")),
            "15 µg/dL" => Some(col("ref_15")),
            "sinusoid" => Some(col("ref_sin")),
            _ => None,
        };
        (
            col(&format!("{key}_cortisol")),
            col(&format!("{key}_dose_mg")),
            rc,
        )
    } else {
        (col("cortisol"), col("dose_mg"), Some(col("reference")))
    };
    let t = col("t_min");
    let days = (rows.last().unwrap()[t] / 1440.0).round();
    let day2: Vec<&Vec<f64>> = rows.iter().filter(|row| row[t] >= 1440.0).collect();
    let n = day2.len() as f64;
    let cort: Vec<f64> = day2.iter().map(|row| row[c]).collect();
    Recomputed {
        daily_dose_mg: day2.iter().map(|row| row[d]).sum::<f64>() / (days - 1.0),
        mean: cort.iter().sum::<f64>() / n,
        min: cort.iter().copied().fold(f64::INFINITY, f64::min),
        max: cort.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        in_range: cort.iter().filter(|&&x| (3.0..=25.0).contains(&x)).count() as f64 / n,
        rmse: r.map_or(f64::NAN, |r| {
            (day2
                .iter()
                .map(|row| (row[c] - row[r]).powi(2))
                .sum::<f64>()
                / n)
                .sqrt()
        }),
    }
}

#[test]
fn the_report_table_agrees_with_the_csvs_it_was_made_from() {
    let md = report();
    let dir = reproduction();
    let mut checked = HashMap::new();
    let section = md
        .split("\n## Results\n")
        .nth(1)
        .expect("a Results section");
    let section = section.split("\n## ").next().unwrap();
    for line in section
        .lines()
        .filter(|l| l.starts_with("| primary AI") || l.starts_with("| secondary AI"))
    {
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        assert_eq!(cells.len(), 10, "{line}");
        let num = |s: &str| s.trim_end_matches(" %").parse::<f64>().unwrap();
        let data = cells[9].split("](").nth(1).unwrap().trim_end_matches(')');
        let r = recompute(&dir.join(data), cells[2], cells[1]);
        let close = |printed: f64, exact: f64, half_unit: f64, what: &str| {
            assert!(
                (printed - exact).abs() <= half_unit + 1e-9,
                "{line}: {what} printed {printed}, CSV gives {exact}"
            );
        };
        close(num(cells[3]), r.daily_dose_mg, 0.05, "daily dose");
        close(num(cells[4]), r.mean, 0.005, "mean");
        close(num(cells[5]), r.min, 0.005, "min");
        close(num(cells[6]), r.max, 0.005, "max");
        close(num(cells[7]), 100.0 * r.in_range, 0.05, "time in range");
        if cells[8] == "–" {
            assert!(r.rmse.is_nan(), "{line}: a reference but no RMSE");
        } else {
            close(num(cells[8]), r.rmse, 0.005, "RMSE");
        }
        *checked.entry(cells[0].to_string()).or_insert(0) += 1;
    }
    // Per AI type: normal, untreated, and (2 standard therapies + 2 MPC presets) × 3 references.
    let per_type = 2 + 4 * 3;
    assert_eq!(checked.get("primary AI"), Some(&per_type), "{checked:?}");
    assert_eq!(checked.get("secondary AI"), Some(&per_type), "{checked:?}");
}

#[test]
fn each_figures_data_covers_the_stated_days() {
    let dir = reproduction();
    let (h, rows) = read_csv(&dir.join("fig1_circadian.csv"));
    assert_eq!(h[0], "t_min");
    assert_eq!(
        (rows.len(), rows[0][0], rows.last().unwrap()[0]),
        (1441, 0.0, 1440.0)
    );
    for f in ["fig2a_schedule_hc20.csv", "fig2b_schedule_hc25.csv"] {
        let (h, rows) = read_csv(&dir.join(f));
        let day = h.iter().position(|c| c == "day").unwrap();
        let days: Vec<f64> = rows.iter().map(|r| r[day]).collect();
        assert_eq!(rows.len(), 18, "{f}: three doses a day for six days");
        assert_eq!((days[0], days[17]), (1.0, 6.0), "{f}");
    }
    let mut trajectories = vec![
        "fig3_secondary_open_loop.csv".to_string(),
        "fig4_primary_open_loop.csv".to_string(),
    ];
    for e in std::fs::read_dir(dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().to_string();
        if name.ends_with("_trajectory.csv") {
            trajectories.push(name);
        }
    }
    let mut dose_files = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().to_string();
        if name.starts_with("fig5_") && name.ends_with("_doses.csv") {
            let (h, rows) = read_csv(&dir.join(&name));
            assert_eq!(h, ["day", "clock", "t_min", "dose_mg"], "{name}");
            // Every opportunity at 08:00, 14:00, 20:00 of days 1–6, taken or not.
            assert_eq!(rows.len(), 18, "{name}");
            for (i, r) in rows.iter().enumerate() {
                let expect_t = (i / 3) as f64 * 1440.0 + [480.0, 840.0, 1200.0][i % 3];
                assert_eq!(
                    (r[0], r[2]),
                    ((i / 3 + 1) as f64, expect_t),
                    "{name} row {i}"
                );
                assert!(
                    (0.0..=15.0).contains(&r[3]) && r[3] % 5.0 == 0.0,
                    "{name}: dose {}",
                    r[3]
                );
            }
            dose_files += 1;
        }
    }
    assert_eq!(dose_files, 12);
    for f in &trajectories {
        let (h, rows) = read_csv(&dir.join(f));
        assert_eq!(h[0], "t_min", "{f}");
        // Six days, one row per minute, 00:00 of day 1 to 24:00 of day 6.
        assert_eq!(rows.len(), 6 * 1440 + 1, "{f}");
        assert!(
            rows.iter().enumerate().all(|(i, r)| r[0] == i as f64),
            "{f}: not minute-sampled"
        );
        assert!(
            rows.iter().all(|r| r.iter().all(|v| v.is_finite())),
            "{f}: non-finite value"
        );
    }
}

#[test]
fn reproduce_replaces_its_own_report_but_refuses_a_foreign_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let foreign = tmp.path().join("mine");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("notes.txt"), "keep me").unwrap();
    let o = hpa()
        .args(["reproduce", "--quiet", "--out"])
        .arg(&foreign)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("choose a new or empty folder"));
    assert_eq!(
        std::fs::read_to_string(foreign.join("notes.txt")).unwrap(),
        "keep me"
    );
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        1,
        "no temporary folder left"
    );
    // An impossible --out (under a file) fails with a message and leaves nothing behind.
    let file = tmp.path().join("file.txt");
    std::fs::write(&file, "x").unwrap();
    let o = hpa()
        .args(["reproduce", "--quiet", "--out"])
        .arg(file.join("results"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("hpa: error:"));
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        2,
        "only mine/ and file.txt"
    );
    std::fs::remove_file(&file).unwrap();
    // Its own earlier report is replaced as a whole, leaving no temporary folder.
    let ours = tmp.path().join("ours");
    for _ in 0..2 {
        let o = hpa()
            .args(["reproduce", "--quiet", "--out"])
            .arg(&ours)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert!(ours.join("report.md").is_file() && ours.join("fig6_summary.png").is_file());
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        2,
        "mine/ and ours/ only"
    );
}

#[test]
fn reproduce_refuses_an_out_without_a_folder_name_before_computing() {
    let tmp = tempfile::tempdir().unwrap();
    for out in [tmp.path().join("sub").join(".."), PathBuf::from("/")] {
        let t0 = std::time::Instant::now();
        let o = hpa()
            .args(["reproduce", "--quiet", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains("folder name"), "{err}");
        assert!(t0.elapsed().as_secs_f64() < 1.0, "it computed first");
    }
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
}

#[test]
fn plot_writes_the_format_its_extension_names_and_rejects_other_extensions() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("run.csv");
    for bad in ["run.pdf", "run", "run.svg.txt"] {
        let o = hpa()
            .args([
                "simulate",
                "--patient",
                "primary",
                "--regimen",
                "hc20",
                "--days",
                "2",
                "--out",
            ])
            .arg(&csv)
            .arg("--plot")
            .arg(tmp.path().join(bad))
            .output()
            .unwrap();
        assert!(!o.status.success(), "{bad}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(".svg or .png"), "{bad}: {err}");
        assert_eq!(
            std::fs::read_dir(tmp.path()).unwrap().count(),
            0,
            "{bad}: a file was written"
        );
    }
    for good in ["run.png", "run.SVG"] {
        let path = tmp.path().join(good);
        let o = hpa()
            .args([
                "simulate",
                "--patient",
                "secondary",
                "--regimen",
                "hc25",
                "--days",
                "3",
                "--out",
            ])
            .arg(&csv)
            .arg("--plot")
            .arg(&path)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let bytes = std::fs::read(&path).unwrap();
        if good.ends_with("png") {
            let (w, h) = png_size(&bytes);
            assert!(w >= 1000 && h >= 600, "{w}×{h}");
        } else {
            check_svg(&String::from_utf8(bytes).unwrap());
        }
    }
}

#[test]
fn mpc_plot_draws_the_closed_loop_and_a_bad_extension_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let mpc = |plot: &Path| {
        hpa()
            .args([
                "mpc",
                "--patient",
                "secondary",
                "--reference",
                "sin",
                "--preset",
                "paper",
                "--days",
                "2",
                "--out",
            ])
            .arg(&out)
            .arg("--plot")
            .arg(plot)
            .output()
            .unwrap()
    };
    let o = mpc(&tmp.path().join("run.jpg"));
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains(".svg or .png"));
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        0,
        "a file was written"
    );
    let png = tmp.path().join("run.png");
    let o = mpc(&png);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&png).unwrap();
    let (w, h) = png_size(&bytes);
    assert!(w >= 1000 && h >= 800, "{w}×{h}");
    assert!((0.01..0.6).contains(&ink_fraction(&bytes)));
    assert!(out.join("trajectory.csv").exists());
}

#[test]
fn an_output_into_a_missing_folder_writes_no_other_file() {
    // Each output is refused before the other is written: no figure without its CSV, no
    // `--out` folder without its figure.
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("missing");
    let simulate = |out: &Path, plot: &Path| {
        hpa()
            .args(["simulate", "--patient", "primary", "--days", "1", "--out"])
            .arg(out)
            .arg("--plot")
            .arg(plot)
            .output()
            .unwrap()
    };
    for (out, plot, flag) in [
        (missing.join("run.csv"), tmp.path().join("run.png"), "--out"),
        (
            tmp.path().join("run.csv"),
            missing.join("run.png"),
            "--plot",
        ),
    ] {
        let o = simulate(&out, &plot);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{out:?} {plot:?}");
        assert!(
            err.contains(flag) && err.contains("does not exist"),
            "{err}"
        );
        assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0, "{err}");
    }
    let mpc = |out: &Path, plot: &Path| {
        hpa()
            .args([
                "mpc",
                "--patient",
                "primary",
                "--reference",
                "10",
                "--days",
                "1",
            ])
            .args(["--preset", "paper", "--out"])
            .arg(out)
            .arg("--plot")
            .arg(plot)
            .output()
            .unwrap()
    };
    let o = mpc(&tmp.path().join("run"), &missing.join("run.svg"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--plot"), "{err}");
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0, "{err}");
    // A figure inside the folder that `--out` creates is fine.
    let out = tmp.path().join("new").join("run");
    let o = mpc(&out, &tmp.path().join("new").join("run.svg"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("summary.json").is_file());
    assert!(tmp.path().join("new").join("run.svg").is_file());
}

#[test]
fn the_report_states_the_settings_and_where_it_differs_from_the_paper() {
    let md = report();
    let (p, r) = (
        hpa_core::control::ControllerSettings::paper(),
        hpa_core::control::ControllerSettings::recommended(),
    );
    let np = format!(
        "| prediction horizon Np [samples] | {} | {} |",
        p.horizon, r.horizon
    );
    for needle in [
        "## Settings common to every experiment",
        "kappa = 1 µg/dL per mg",
        "## Where the results differ from the paper's text, and why",
        &np,
    ] {
        assert!(md.contains(needle), "report lacks {needle:?}");
    }
    let row = md
        .lines()
        .find(|l| l.starts_with("| MPC: cortisol tracks a constant 15 µg/dL"))
        .expect("the 15 µg/dL claim");
    assert!(row.trim_end().ends_with("| differs |"), "{row}");
}

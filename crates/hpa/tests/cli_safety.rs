//! What hpa promises about ending and about files: extreme parameters end quickly with a
//! message, `--time-limit` stops a run and removes its unfinished outputs, and no output ever
//! replaces an input, a special file, a link, or (on failure) an earlier output.

use std::fs;
use std::path::Path;

mod common;

use common::{hpa, hpa_within, stderr};

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

/// Names in `dir`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    v.sort();
    v
}

#[test]
fn steep_hill_exponents_in_a_params_file_end_quickly_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    for key in ["gamma", "alpha"] {
        let file = write(
            dir.path(),
            &format!("{key}.toml"),
            &format!("{key} = 1000\n"),
        );
        for cmd in [
            vec!["equilibrium", "--patient", "primary", "--json"],
            vec!["simulate", "--patient", "secondary", "--days", "1"],
            vec!["linearize", "--patient", "primary", "--json"],
        ] {
            let mut args = cmd.clone();
            args.extend(["--params", &file]);
            let o = hpa_within(&args, 30.0).unwrap_or_else(|| panic!("{args:?} hung"));
            let e = stderr(&o);
            assert!(!o.status.success(), "{args:?}");
            assert!(
                e.contains(&format!("`{key}` = 1000")) && e.contains("(0, 20]"),
                "{args:?}: {e}"
            );
        }
    }
    // The largest accepted exponent still gives a finite equilibrium.
    let file = write(dir.path(), "edge.toml", "gamma = 20\nalpha = 20\n");
    let o = hpa_within(
        &[
            "equilibrium",
            "--patient",
            "primary",
            "--json",
            "--params",
            &file,
        ],
        30.0,
    )
    .expect("equilibrium at gamma = alpha = 20 hung");
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["residual"].as_f64().unwrap() < 1e-10);
}

#[test]
fn time_limit_stops_a_long_run_and_leaves_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results");
    // `hpa reproduce` takes well over 50 ms in any build.
    let o = hpa_within(
        &[
            "reproduce",
            "--quiet",
            "--time-limit",
            "0.05",
            "--out",
            out.to_str().unwrap(),
        ],
        60.0,
    )
    .expect("--time-limit did not stop the run");
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("--time-limit 0.05"), "{e}");
    assert!(names(dir.path()).is_empty(), "{:?}", names(dir.path()));
    let mpc_out = dir.path().join("run");
    let o = hpa_within(
        &[
            "mpc",
            "--patient",
            "primary",
            "--reference",
            "10",
            "--days",
            "730",
            "--time-limit",
            "0.05",
            "--out",
            mpc_out.to_str().unwrap(),
        ],
        60.0,
    )
    .expect("--time-limit did not stop the run");
    assert!(!o.status.success() && stderr(&o).contains("--time-limit"));
    assert!(names(dir.path()).is_empty(), "{:?}", names(dir.path()));
}

#[test]
fn bad_time_limits_are_refused_by_name() {
    for v in ["0", "-1", "nan", "1e9"] {
        let o = hpa(&[
            "equilibrium",
            "--patient",
            "primary",
            "--json",
            "--time-limit",
            v,
        ]);
        assert!(!o.status.success(), "{v}");
        assert!(stderr(&o).contains("--time-limit"), "{v}: {}", stderr(&o));
    }
}

const SIM: [&str; 6] = [
    "simulate",
    "--patient",
    "primary",
    "--days",
    "1",
    "--sample-min",
];

/// A one-day simulation with hourly samples and `extra` arguments.
fn simulate(extra: &[&str]) -> std::process::Output {
    let mut args: Vec<&str> = SIM.to_vec();
    args.push("60");
    args.extend_from_slice(extra);
    hpa(&args)
}

#[cfg(unix)]
#[test]
fn special_files_and_links_are_refused_and_left_as_they_were() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("pipe");
    assert!(
        std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let o = simulate(&["--out", fifo.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("FIFO"), "{}", stderr(&o));
    assert!(fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
    // A device node: refused, and /dev/null stays a device.
    let o = simulate(&["--out", "/dev/null"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("device"), "{}", stderr(&o));
    assert!(
        fs::symlink_metadata("/dev/null")
            .unwrap()
            .file_type()
            .is_char_device()
    );
    // A symlink: refused, the link and its target unchanged.
    let target = write(dir.path(), "target.csv", "keep me");
    let link = dir.path().join("link.csv");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    for flag in ["--out", "--plot"] {
        let path = if flag == "--plot" {
            let l = dir.path().join("link.svg");
            let _ = std::os::unix::fs::symlink(&target, &l);
            l
        } else {
            link.clone()
        };
        let o = simulate(&[flag, path.to_str().unwrap()]);
        assert!(!o.status.success(), "{flag}");
        assert!(stderr(&o).contains("symbolic link"), "{}", stderr(&o));
        assert!(
            fs::symlink_metadata(&path)
                .unwrap()
                .file_type()
                .is_symlink()
        );
    }
    assert_eq!(fs::read_to_string(&target).unwrap(), "keep me");
    // A folder given as --out of hpa simulate.
    let o = simulate(&["--out", dir.path().to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("folder"));
}

#[test]
fn dash_writes_standard_output() {
    let o = simulate(&["--out", "-"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.starts_with("t_min,crh,acth,cortisol,circadian,dose_mg\n"));
    assert_eq!(text.lines().count(), 1 + 25);
}

#[test]
fn an_output_that_is_also_an_input_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let doses_text = "day,time,dose_mg\n1,08:00,5\n";
    let doses = write(dir.path(), "d.csv", doses_text);
    let params = write(dir.path(), "p.toml", "kappa = 0.5\n");
    let params_svg = write(dir.path(), "p.svg", "kappa = 0.5\n");
    // The same file under another spelling is still the same file.
    let dotted = format!("{}/./d.csv", dir.path().display());
    let cases: Vec<Vec<&str>> = vec![
        vec!["--doses", &doses, "--out", &doses],
        vec!["--doses", &doses, "--out", &dotted],
        vec!["--params", &params, "--out", &params],
        vec!["--params", &params_svg, "--plot", &params_svg],
    ];
    for extra in &cases {
        let o = simulate(extra);
        assert!(!o.status.success(), "{extra:?}");
        let e = stderr(&o);
        assert!(e.contains("also the input"), "{extra:?}: {e}");
    }
    // hpa next: the doses taken are not overwritten by the plan.
    let o = hpa(&[
        "next",
        "--patient",
        "primary",
        "--reference",
        "10",
        "--doses",
        &doses,
        "--out",
        &dotted,
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("also the input"),
        "{}",
        stderr(&o)
    );
    assert_eq!(fs::read_to_string(&doses).unwrap(), doses_text);
    assert_eq!(fs::read_to_string(&params).unwrap(), "kappa = 0.5\n");
    assert_eq!(fs::read_to_string(&params_svg).unwrap(), "kappa = 0.5\n");
    // Two outputs on one path.
    let svg = dir.path().join("x.svg");
    let svg = svg.to_str().unwrap();
    let o = simulate(&["--out", svg, "--plot", svg]);
    assert!(
        !o.status.success() && stderr(&o).contains("same file"),
        "{}",
        stderr(&o)
    );
    assert!(!Path::new(svg).exists());
    // hpa mpc: a parameter file or a reference file inside the output folder.
    let run = dir.path().join("run");
    fs::create_dir(&run).unwrap();
    let p2 = write(&run, "summary.json", "kappa = 1\n");
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary",
        "--reference",
        "10",
        "--days",
        "1",
        "--params",
        &p2,
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("also the input"),
        "{}",
        stderr(&o)
    );
    assert_eq!(fs::read_to_string(&p2).unwrap(), "kappa = 1\n");
    let r = write(&run, "ref.csv", "t_min,cortisol\n0,10\n");
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary",
        "--reference",
        &r,
        "--days",
        "1",
        "--plot",
        &r,
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("also the input"),
        "{}",
        stderr(&o)
    );
    assert_eq!(names(&run), ["ref.csv", "summary.json"]);
}

#[test]
fn a_failing_command_keeps_every_earlier_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = write(dir.path(), "out.csv", "earlier");
    // --plot into a folder: refused before --out is touched.
    let o = simulate(&["--out", &out, "--plot", dir.path().to_str().unwrap()]);
    assert!(!o.status.success());
    assert_eq!(fs::read_to_string(&out).unwrap(), "earlier");
    // hpa mpc where run/summary.json is a folder: trajectory.csv and doses.csv stay as they were.
    let run = dir.path().join("run");
    fs::create_dir_all(run.join("summary.json")).unwrap();
    write(&run, "trajectory.csv", "earlier trajectory");
    write(&run, "doses.csv", "earlier doses");
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary",
        "--reference",
        "10",
        "--days",
        "1",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("summary.json"), "{}", stderr(&o));
    assert_eq!(
        fs::read_to_string(run.join("trajectory.csv")).unwrap(),
        "earlier trajectory"
    );
    assert_eq!(
        fs::read_to_string(run.join("doses.csv")).unwrap(),
        "earlier doses"
    );
    assert_eq!(names(&run), ["doses.csv", "summary.json", "trajectory.csv"]);
    // A successful run replaces its own outputs and leaves no temporary files.
    let o = simulate(&["--out", &out]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(fs::read_to_string(&out).unwrap().starts_with("t_min,"));
    assert_eq!(names(dir.path()), ["out.csv", "run"]);
}

#[test]
fn mpc_into_a_new_nested_folder_creates_it_and_a_failure_removes_it() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("a/b/run");
    // The figure cannot be written (its folder does not exist): nothing is created.
    let bad_plot = dir.path().join("missing/x.svg");
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary",
        "--reference",
        "10",
        "--days",
        "1",
        "--out",
        run.to_str().unwrap(),
        "--plot",
        bad_plot.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(names(dir.path()).is_empty(), "{:?}", names(dir.path()));
    let o = hpa(&[
        "mpc",
        "--patient",
        "primary",
        "--reference",
        "10",
        "--days",
        "1",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(names(&run), ["doses.csv", "summary.json", "trajectory.csv"]);
}

#[test]
fn reproduce_replaces_only_its_own_files_and_never_writes_through_a_link() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results");
    let run = || hpa(&["reproduce", "--quiet", "--out", out.to_str().unwrap()]);
    let o = run();
    assert!(o.status.success(), "{}", stderr(&o));
    let report = fs::read_to_string(out.join("report.md")).unwrap();
    // A file added by hand to the earlier report: refused by name, nothing lost or replaced.
    write(&out, "notes.txt", "keep me");
    fs::create_dir(out.join("extra")).unwrap();
    let o = run();
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("notes.txt") && e.contains("extra"), "{e}");
    assert_eq!(
        fs::read_to_string(out.join("notes.txt")).unwrap(),
        "keep me"
    );
    assert_eq!(fs::read_to_string(out.join("report.md")).unwrap(), report);
    assert_eq!(names(dir.path()), ["results"]);
    // A link to the report folder is refused before any work.
    #[cfg(unix)]
    {
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(&out, &link).unwrap();
        let o = hpa(&["reproduce", "--quiet", "--out", link.to_str().unwrap()]);
        assert!(
            !o.status.success() && stderr(&o).contains("symbolic link"),
            "{}",
            stderr(&o)
        );
        assert!(
            fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
    }
}

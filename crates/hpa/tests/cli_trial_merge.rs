//! Where a trial's files came from, and a merge that refuses what is not one trial: the hpa
//! version, the command line and the SHA-256 of the population and reference files in
//! trial.json, summary.json and report.md (the hashes checked here with `sha256sum`); merges
//! refused for another reference file's contents, another command line, another hpa version and
//! a truncated or edited shard; a `regimen:` policy with commas merged.

mod common;

use std::path::{Path, PathBuf};

use common::{hpa, stderr};
use serde_json::Value;

const REGIMEN: &str = "regimen:08:00=10,14:00=5,20:00=5";

fn base_args<'a>(pop: &'a str, reference: &'a str) -> Vec<&'a str> {
    vec![
        "trial",
        "--population",
        pop,
        "--patients",
        "6",
        "--seed",
        "9",
        "--policy",
        "hc20",
        "--policy",
        REGIMEN,
        "--days",
        "2",
        "--reference",
        reference,
    ]
}

fn run(args: &[&str], extra: &[&str], out: &Path) {
    let mut a = args.to_vec();
    a.extend_from_slice(extra);
    a.extend(["--out", out.to_str().unwrap()]);
    let o = hpa(&a);
    assert!(o.status.success(), "{}", stderr(&o));
}

fn json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn sha256sum(path: &Path) -> String {
    let o = std::process::Command::new("sha256sum")
        .arg(path)
        .output()
        .expect("sha256sum");
    String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .next()
        .unwrap()
        .to_string()
}

fn merge(dirs: &[&PathBuf], out: &Path) -> std::process::Output {
    let mut a = vec!["trial".to_string(), "merge".to_string()];
    a.extend(dirs.iter().map(|d| d.to_str().unwrap().to_string()));
    a.extend(["--out".to_string(), out.to_str().unwrap().to_string()]);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    hpa(&a)
}

struct Files {
    _dir: tempfile::TempDir,
    root: PathBuf,
    pop: String,
    reference: String,
}

fn files() -> Files {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().to_path_buf();
    let pop = root.join("pop.toml");
    std::fs::write(
        &pop,
        "base = \"primary-hc\"\nkinetics = \"linear\"\n[cv]\nw3 = 0.4\nkappa = 0.3\n",
    )
    .unwrap();
    let reference = root.join("ref.csv");
    std::fs::write(&reference, "t_min,cortisol\n0,5\n480,15\n1200,8\n").unwrap();
    Files {
        pop: pop.to_str().unwrap().into(),
        reference: reference.to_str().unwrap().into(),
        _dir: dir,
        root,
    }
}

#[test]
fn outputs_record_the_version_the_command_line_and_the_input_files_hashes() {
    let f = files();
    let out = f.root.join("t");
    let args = base_args(&f.pop, &f.reference);
    run(&args, &["--threads", "1"], &out);
    let pop_sha = sha256sum(Path::new(&f.pop));
    let ref_sha = sha256sum(Path::new(&f.reference));
    let mut line: Vec<&str> = vec!["hpa"];
    line.extend(&args);
    for file in ["trial.json", "summary.json"] {
        let v = json(&out.join(file));
        assert_eq!(v["hpa_version"], env!("CARGO_PKG_VERSION"), "{file}");
        assert_eq!(v["population_sha256"], pop_sha.as_str(), "{file}");
        assert_eq!(v["reference_sha256"], ref_sha.as_str(), "{file}");
        // The command as typed, without --out and --threads (they do not change the files).
        let got: Vec<&str> = v["command_line"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a.as_str().unwrap())
            .collect();
        assert_eq!(got, line, "{file}");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in [
        format!("hpa {}", env!("CARGO_PKG_VERSION")),
        pop_sha.clone(),
        ref_sha.clone(),
        format!("--reference {}", f.reference),
    ] {
        assert!(report.contains(&needle), "{needle} not in\n{report}");
    }
    // summary.json records the data files as written.
    let s = json(&out.join("summary.json"));
    for name in ["patients.csv", "doses.csv", "profile_counts.csv"] {
        let rec = &s["files"][name];
        assert_eq!(rec["sha256"], sha256sum(&out.join(name)).as_str(), "{name}");
        assert_eq!(
            rec["bytes"].as_u64().unwrap(),
            std::fs::metadata(out.join(name)).unwrap().len()
        );
    }
    assert_eq!(s["files"]["patients.csv"]["rows"], 12);
    // Built-in population and constant reference: no file, no hash.
    let plain = f.root.join("plain");
    run(&base_args("primary-hc", "10"), &[], &plain);
    let v = json(&plain.join("trial.json"));
    assert!(v["population_sha256"].is_null() && v["reference_sha256"].is_null());
}

/// Shards 1/2 and 2/2 of `args` into `root/name-1`, `root/name-2`.
fn shards(root: &Path, name: &str, args: &[&str]) -> (PathBuf, PathBuf) {
    let (a, b) = (
        root.join(format!("{name}-1")),
        root.join(format!("{name}-2")),
    );
    run(args, &["--shard", "1/2"], &a);
    run(args, &["--shard", "2/2"], &b);
    (a, b)
}

#[test]
fn a_regimen_policy_with_commas_merges_into_the_unsharded_files() {
    let f = files();
    let args = base_args("primary-hc", "10");
    let whole = f.root.join("whole");
    run(&args, &[], &whole);
    let (a, b) = shards(&f.root, "s", &args);
    let merged = f.root.join("merged");
    let o = merge(&[&a, &b], &merged);
    assert!(o.status.success(), "{}", stderr(&o));
    for e in std::fs::read_dir(&whole).unwrap() {
        let name = e.unwrap().file_name();
        assert!(
            std::fs::read(whole.join(&name)).unwrap() == std::fs::read(merged.join(&name)).unwrap(),
            "{name:?} differs"
        );
    }
    let profile = std::fs::read_to_string(merged.join("profile_counts.csv")).unwrap();
    assert!(
        profile.contains(&format!("\"{REGIMEN}\",")),
        "the name is quoted"
    );
}

#[test]
fn merge_refuses_shards_of_other_inputs_commands_versions_or_contents() {
    let f = files();
    let args = base_args(&f.pop, &f.reference);
    let (a, b) = shards(&f.root, "s", &args);
    let refused = |dirs: &[&PathBuf], needle: &str| {
        let out = f.root.join("merged");
        let o = merge(dirs, &out);
        assert!(!o.status.success(), "merged although {needle}");
        let e = stderr(&o);
        assert!(e.contains(needle), "{needle}: {e}");
        assert!(!out.exists(), "{needle}: wrote {}", out.display());
        let left: Vec<_> = std::fs::read_dir(&f.root)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.'))
            .collect();
        assert!(left.is_empty(), "{needle}: left {left:?}");
    };

    // The same reference file name with other contents (shard 2 run after an edit).
    std::fs::write(&f.reference, "t_min,cortisol\n0,5\n480,16\n1200,8\n").unwrap();
    let b_edited = f.root.join("s-2-edited");
    run(&args, &["--shard", "2/2"], &b_edited);
    refused(&[&a, &b_edited], "reference_sha256");
    // The same population file name with other contents.
    std::fs::write(&f.reference, "t_min,cortisol\n0,5\n480,15\n1200,8\n").unwrap();
    std::fs::write(
        &f.pop,
        "base = \"primary-hc\"\nkinetics = \"linear\"\n[cv]\nw3 = 0.4\nkappa = 0.31\n",
    )
    .unwrap();
    let b_pop = f.root.join("s-2-pop");
    run(&args, &["--shard", "2/2"], &b_pop);
    refused(&[&a, &b_pop], "population_sha256");
    std::fs::write(
        &f.pop,
        "base = \"primary-hc\"\nkinetics = \"linear\"\n[cv]\nw3 = 0.4\nkappa = 0.3\n",
    )
    .unwrap();

    // The same settings typed in another order: another command line.
    let mut reordered = args.clone();
    let days = reordered.iter().position(|a| *a == "--days").unwrap();
    let d = reordered.drain(days..days + 2).collect::<Vec<_>>();
    reordered.splice(1..1, d);
    let b_cmd = f.root.join("s-2-cmd");
    run(&reordered, &["--shard", "2/2"], &b_cmd);
    refused(&[&a, &b_cmd], "command_line");

    // Another hpa version.
    let b_version = f.root.join("s-2-version");
    copy_dir(&b, &b_version);
    let manifest = b_version.join("trial.json");
    let text = std::fs::read_to_string(&manifest).unwrap().replace(
        &format!("\"hpa_version\": \"{}\"", env!("CARGO_PKG_VERSION")),
        "\"hpa_version\": \"0.0.1\"",
    );
    std::fs::write(&manifest, text).unwrap();
    refused(&[&a, &b_version], "hpa 0.0.1");

    // A truncated shard: its summary says 3 patients × 2 policies, the rows hold 2 patients.
    let b_cut = f.root.join("s-2-cut");
    copy_dir(&b, &b_cut);
    let patients = b_cut.join("patients.csv");
    let text = std::fs::read_to_string(&patients).unwrap();
    let kept: Vec<&str> = text.lines().take(5).collect();
    std::fs::write(&patients, kept.join("\n") + "\n").unwrap();
    refused(&[&a, &b_cut], "truncated or changed");
    // An edited dose.
    let b_dose = f.root.join("s-2-dose");
    copy_dir(&b, &b_dose);
    let doses = b_dose.join("doses.csv");
    let text = std::fs::read_to_string(&doses).unwrap();
    std::fs::write(&doses, text.replacen(",12\n", ",13\n", 1)).unwrap();
    refused(&[&a, &b_dose], "doses.csv");

    // The untouched shards merge.
    let out = f.root.join("merged");
    let o = merge(&[&b, &a], &out);
    assert!(o.status.success(), "{}", stderr(&o));
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

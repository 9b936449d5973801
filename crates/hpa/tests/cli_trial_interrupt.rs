//! An interrupted trial leaves nothing behind: stopped by `--time-limit`, SIGHUP, SIGINT, SIGQUIT
//! or SIGTERM while its patients run, `hpa trial` removes its staging folder `.OUT.tmp-PID-K/`
//! and exits with an error (1, 129, 130, 131, 143); the output folder is never created. A staging
//! folder left by a killed run does not block the next, a closed stderr does not stop a trial,
//! and an `--out` the final move could not replace is refused before the work.

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A trial long enough to be interrupted (minutes), into `out`, with `extra` arguments.
fn start(out: &Path, extra: &[&str]) -> Child {
    common::command()
        .args([
            "trial",
            "--population",
            "primary-hc",
            "--patients",
            "200000",
            "--seed",
            "1",
            "--policy",
            "hc20",
            "--policy",
            "recommended",
            "--out",
            out.to_str().unwrap(),
        ])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run hpa")
}

/// Names in `dir`.
fn names(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect()
}

/// Wait until the staging folder holds the trial's files (the run is under way).
fn wait_for_staging(dir: &Path, child: &mut Child) {
    let start = Instant::now();
    loop {
        let staged = names(dir)
            .iter()
            .any(|n| n.starts_with(".t.tmp-") && dir.join(n).join("patients.csv").exists());
        if staged {
            // Let the workers get into the patients.
            std::thread::sleep(Duration::from_millis(500));
            return;
        }
        assert!(child.try_wait().unwrap().is_none(), "the trial ended early");
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no staging folder"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Wait for the child to end (at most 30 s): its exit code and stderr.
fn finish(mut child: Child) -> (Option<i32>, String) {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            panic!("the trial did not stop");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = child.wait_with_output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn signal(child: &Child, name: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{name}"), &child.id().to_string()])
        .status()
        .expect("kill")
        .success();
    assert!(ok, "kill -{name}");
}

#[test]
fn stopping_signals_remove_the_staging_folder() {
    for (name, code) in [("INT", 130), ("TERM", 143), ("HUP", 129), ("QUIT", 131)] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("t");
        let mut child = start(&out, &[]);
        wait_for_staging(dir.path(), &mut child);
        signal(&child, name);
        let (status, e) = finish(child);
        assert_eq!(status, Some(code), "SIG{name}: {e}");
        assert!(e.contains(&format!("SIG{name}")), "{e}");
        assert!(
            names(dir.path()).is_empty(),
            "SIG{name} left {:?}",
            names(dir.path())
        );
    }
}

#[test]
fn the_time_limit_removes_the_staging_folder() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let child = start(&out, &["--time-limit", "3"]);
    let (status, e) = finish(child);
    assert_eq!(status, Some(1), "{e}");
    assert!(e.contains("--time-limit 3"), "{e}");
    assert!(names(dir.path()).is_empty(), "left {:?}", names(dir.path()));
}

/// A short trial into `out`: the command, ready to run.
fn short(out: &Path) -> Command {
    let mut c = common::command();
    c.arg("trial")
        .args("--population primary-hc --patients 4 --seed 1 --days 2 --policy hc20".split(' '))
        .arg("--out")
        .arg(out);
    c
}

#[test]
fn a_staging_folder_left_by_a_killed_run_does_not_block_the_next() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let mut child = start(&out, &[]);
    wait_for_staging(dir.path(), &mut child);
    child.kill().unwrap();
    child.wait().unwrap();
    let left = names(dir.path());
    assert_eq!(left.len(), 1, "{left:?}");
    let o = short(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("summary.json").exists());
    // The stale folder stays, untouched: hpa removes only what it made. (A run with the stale
    // folder's own PID takes the next free name: `io::output`'s tests.)
    let mut now = names(dir.path());
    now.retain(|n| n != "t");
    assert_eq!(now, left);
}

#[test]
fn a_closed_stderr_does_not_stop_a_trial() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let mut child = short(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stderr.take()); // the reader goes away: every message meets a broken pipe
    assert_eq!(
        finish(child).0,
        Some(0),
        "the trial failed or hung with a closed stderr"
    );
    assert!(out.join("summary.json").exists());
    assert_eq!(names(dir.path()), ["t"]);
}

#[cfg(unix)]
#[test]
fn an_out_that_is_a_link_is_refused_before_the_work() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("empty");
    std::fs::create_dir(&target).unwrap();
    for (name, to) in [
        ("link", target.as_path()),
        ("dangling", Path::new("nowhere")),
    ] {
        let link = dir.path().join(name);
        std::os::unix::fs::symlink(to, &link).unwrap();
        // A trailing slash makes the link look like its target; it is the link all the same.
        let o = short(Path::new(&format!("{}/", link.display())))
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains("is a symbolic link"), "{name}/: {e}");
        let o = short(&link).output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{e}");
        assert!(e.contains("is a symbolic link"), "{e}");
        assert!(
            !e.contains("patients in"),
            "the trial ran before the refusal: {e}"
        );
    }
    assert!(names(&target).is_empty());
    let mut left = names(dir.path());
    left.sort();
    assert_eq!(left, ["dangling", "empty", "link"]);
}

#[test]
fn an_empty_out_written_as_dir_slash_dot_is_filled() {
    // `e/.` named the folder's own contents: the final rename onto it failed after the work.
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("e");
    std::fs::create_dir(&empty).unwrap();
    let o = short(&empty.join(".")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(empty.join("summary.json").exists());
    assert_eq!(names(dir.path()), ["e"]);
}

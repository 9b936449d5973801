//! Every file a command writes goes through here, with the semantics of a careful CLI:
//!
//! - an output is a regular file or a new name in an existing folder; a symlink, a folder, a FIFO,
//!   a socket or a device node is refused with a message (nothing is written through a link or
//!   into a special file, so `--out /dev/null` can never replace `/dev/null`); `-` is standard
//!   output where a command offers it;
//! - an output that is also an input of the same command (compared as canonical paths, so
//!   `./d.csv` and `d.csv` are one file) or another output is refused before any work;
//! - all outputs of one command are committed together: each is written to a temporary sibling,
//!   and only when every one of them is written are they renamed into place; if a rename fails
//!   the files already moved are put back as they were. An error therefore never creates,
//!   truncates or replaces any output;
//! - on the CLI's `--time-limit`, SIGINT or SIGTERM the pending temporary files and folders are
//!   removed before the exit ([`abandon`]), and a commit that has begun finishes first.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use anyhow::{Context, Result, bail};

/// Temporary files and folders of the running command, removed by [`abandon`]; also the lock a
/// commit holds while it renames.
static PENDING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn pending() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    PENDING.lock().unwrap_or_else(|e| e.into_inner())
}

/// Temporary folders with content (a report being assembled), removed whole by [`abandon`].
static TREES: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn trees() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    TREES.lock().unwrap_or_else(|e| e.into_inner())
}

/// Set by [`abandon`]: no temporary folder is created after it.
static ABANDONED: AtomicBool = AtomicBool::new(false);

/// Set once a commit has put outputs in place, so that [`abandon`] can tell a command stopped
/// after it wrote them from one stopped before.
static COMMITTED: AtomicBool = AtomicBool::new(false);

/// Create the temporary folder `dir` and register it for [`abandon`], both under its lock, so
/// that a command being abandoned can neither miss the folder nor create it afterwards.
fn create_temp_tree(dir: &Path) -> Result<()> {
    let mut t = trees();
    if ABANDONED.load(Ordering::SeqCst) {
        bail!("the command is being stopped");
    }
    fs::create_dir(dir)?;
    t.push(dir.to_path_buf());
    Ok(())
}

/// Remove a folder with its content, again if a running writer added a file meanwhile.
fn remove_tree(dir: &Path) {
    for _ in 0..20 {
        match fs::remove_dir_all(dir) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                std::thread::sleep(std::time::Duration::from_millis(5))
            }
            _ => return,
        }
    }
}

/// Forget a temporary folder made by [`create_staging_folder`].
pub fn forget_temp_tree(dir: &Path) {
    trees().retain(|p| p != dir);
}

/// Run `f` (a sequence of renames that must not be interrupted) holding the commit lock, so
/// that [`abandon`] waits for it; its success counts as a commit.
pub fn while_committing<R>(f: impl FnOnce() -> Result<R>) -> Result<R> {
    let _guard = pending();
    let result = f();
    if result.is_ok() {
        COMMITTED.store(true, Ordering::SeqCst);
    }
    result
}

/// Remove every temporary file or created folder of the running command. Called when the
/// command is stopped by its time limit, a signal or a panic; waits for a commit in progress to
/// finish. Returns whether a commit had already put the command's outputs in place.
pub fn abandon() -> bool {
    let mut p = pending();
    let mut t = trees();
    ABANDONED.store(true, Ordering::SeqCst);
    for dir in t.drain(..) {
        remove_tree(&dir);
    }
    drop(t);
    for path in p.drain(..).rev() {
        if path.is_dir() {
            let _ = fs::remove_dir(&path);
        } else {
            let _ = fs::remove_file(&path);
        }
    }
    COMMITTED.load(Ordering::SeqCst)
}

/// The folder an output file goes into (`.` for a bare file name).
pub fn parent_folder(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Whether `path` means standard output.
pub fn is_stdout(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// What kind of special file `meta` describes, if it is not a regular file.
fn special_kind(meta: &fs::Metadata) -> Option<&'static str> {
    let t = meta.file_type();
    if t.is_file() {
        return None;
    }
    if t.is_symlink() {
        return Some("a symbolic link");
    }
    if t.is_dir() {
        return Some("a folder");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return Some("a FIFO (named pipe)");
        }
        if t.is_socket() {
            return Some("a socket");
        }
        if t.is_char_device() || t.is_block_device() {
            return Some("a device node");
        }
    }
    Some("not a regular file")
}

/// The canonical form of a path that may not exist yet: its folder canonicalized, then its name.
fn canonical(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = fs::canonicalize(path) {
        return Some(p);
    }
    let dir = fs::canonicalize(parent_folder(path)).ok()?;
    Some(dir.join(path.file_name()?))
}

/// Whether two paths name the same file (or the same place for a new file).
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (canonical(a), canonical(b)) {
        (Some(x), Some(y)) => x == y,
        _ => false,
    }
}

/// The inputs and outputs of one command, checked before it does any work.
#[derive(Debug, Default)]
pub struct Plan {
    inputs: Vec<(String, PathBuf)>,
    outputs: Vec<(String, PathBuf)>,
}

impl Plan {
    /// A plan with no files yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Record an input file named by `flag` (e.g. `--doses`).
    pub fn input(&mut self, flag: &str, path: &Path) -> &mut Self {
        self.inputs.push((flag.to_string(), path.to_path_buf()));
        self
    }

    /// Record an output file named by `what` (e.g. `--out` or `--out run/doses.csv`).
    pub fn output(&mut self, what: &str, path: &Path) -> &mut Self {
        self.outputs.push((what.to_string(), path.to_path_buf()));
        self
    }

    /// Check every output: a regular file or a new name in an existing (or `to_be_created`)
    /// folder, not an input and not another output.
    pub fn check(&self, to_be_created: Option<&Path>) -> Result<()> {
        for (i, (what, out)) in self.outputs.iter().enumerate() {
            if is_stdout(out) {
                continue;
            }
            check_output_path(out, to_be_created).with_context(|| what.clone())?;
            for (flag, input) in &self.inputs {
                if same_file(out, input) {
                    bail!(
                        "{what} {}: this is also the input {flag} {}; hpa never writes over its \
                         own input — choose another output file",
                        out.display(),
                        input.display()
                    );
                }
            }
            for (other, path) in &self.outputs[..i] {
                if !is_stdout(path) && same_file(out, path) {
                    bail!(
                        "{what} {} and {other} {} are the same file; give each output its own \
                         name",
                        out.display(),
                        path.display()
                    );
                }
            }
        }
        Ok(())
    }
}

/// Fail unless `path` may be written: its folder exists (or is `to_be_created`, a folder the
/// command creates itself with its parents, or one of those parents), and it is either absent or
/// a regular file — never a symlink, folder, FIFO, socket or device node.
pub fn check_output_path(path: &Path, to_be_created: Option<&Path>) -> Result<()> {
    if path.file_name().is_none() {
        bail!("{}: expected a file name", path.display());
    }
    if let Ok(meta) = fs::symlink_metadata(path)
        && let Some(kind) = special_kind(&meta)
    {
        bail!(
            "cannot write {}: it is {kind}; hpa writes only regular files (it never writes \
             through a link or into a special file){}",
            path.display(),
            if kind == "a folder" {
                ""
            } else {
                " — give a regular file's path, or leave the option out (or `-` where offered) \
                 for standard output"
            }
        );
    }
    let dir = parent_folder(path);
    let plain = |p: &Path| -> PathBuf {
        p.components()
            .filter(|c| *c != std::path::Component::CurDir)
            .collect()
    };
    if dir.is_dir() || to_be_created.is_some_and(|c| plain(c).starts_with(plain(&dir))) {
        return Ok(());
    }
    bail!(
        "cannot write {}: folder {} does not exist",
        path.display(),
        dir.display()
    );
}

/// The result folder `out` as the final rename must name it: without a trailing `/` or `/.`,
/// which would make a link look like its target and a folder like its own contents.
pub fn result_folder(out: &Path) -> PathBuf {
    out.components().collect()
}

/// Refuse a result folder `out` (named by `flag`) that the final rename of a staging folder
/// could not replace: a symbolic link, or a mount point (an empty volume mounted for the
/// results). Checked before the work, so that a long run does not end in "cannot move".
pub fn check_result_folder(out: &Path, flag: &str) -> Result<()> {
    let Ok(meta) = fs::symlink_metadata(out) else {
        return Ok(());
    };
    if meta.file_type().is_symlink() {
        bail!(
            "{flag} {}: is a symbolic link; hpa writes its results into a real folder, not \
             through a link — give the folder itself or a new name",
            out.display()
        );
    }
    if meta.is_dir() && is_mount_point(out, &meta) {
        bail!(
            "{flag} {}: is a mount point, which a finished result folder cannot be moved onto — \
             give a new folder inside it, such as {}",
            out.display(),
            out.join("results").display()
        );
    }
    Ok(())
}

/// Whether the folder `dir` is a mount point: on another device than its parent, or listed
/// in /proc/self/mountinfo (a bind mount on the same device).
fn is_mount_point(dir: &Path, meta: &fs::Metadata) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        let Ok(canonical) = fs::canonicalize(dir) else {
            return false;
        };
        let parent = canonical.parent().unwrap_or(&canonical);
        if fs::metadata(parent).is_ok_and(|p| p.dev() != meta.dev()) {
            return true;
        }
        let Ok(mounts) = fs::read_to_string("/proc/self/mountinfo") else {
            return false;
        };
        let target = canonical.to_string_lossy();
        mounts
            .lines()
            .filter_map(|line| line.split(' ').nth(4))
            .any(|mount| mount == target)
    }
    #[cfg(not(unix))]
    {
        let _ = (dir, meta);
        false
    }
}

/// Create a fresh hidden staging folder next to the result folder `out` (named by `flag`),
/// registered for [`abandon`]: `.NAME.tmp-PID-K` with the first free K, so that a folder left by
/// a killed run (SIGKILL cannot be caught) never blocks a new one, even one with the same PID
/// in a container. NAME is cut to 64 bytes' worth of characters, to stay within a file name's
/// limit.
pub fn create_staging_folder(out: &Path, flag: &str) -> Result<PathBuf> {
    let name: String = out
        .file_name()
        .with_context(|| format!("{flag} {}: has no folder name", out.display()))?
        .to_string_lossy()
        .chars()
        .scan(0, |bytes, c| {
            *bytes += c.len_utf8();
            (*bytes <= 64).then_some(c)
        })
        .collect();
    let parent = parent_folder(out);
    for k in 0..1000 {
        let tmp = parent.join(format!(".{name}.tmp-{}-{k}", std::process::id()));
        match create_temp_tree(&tmp) {
            Err(e)
                if e.downcast_ref::<std::io::Error>()
                    .is_some_and(|e| e.kind() == std::io::ErrorKind::AlreadyExists) =>
            {
                continue;
            }
            created => {
                return created.map(|()| tmp).with_context(|| {
                    format!(
                        "{flag} {}: cannot create the staging folder in {} (the results are \
                         assembled beside {flag} and moved into place at the end)",
                        out.display(),
                        parent.display()
                    )
                });
            }
        }
    }
    bail!(
        "{flag} {}: a thousand staging folders .{name}.tmp-{}-K are left in {}; remove them",
        out.display(),
        std::process::id(),
        parent.display()
    )
}

/// Outputs staged in temporary siblings, waiting to be committed together.
#[derive(Debug, Default)]
pub struct Staged {
    /// `(temporary file, final path)`.
    files: Vec<(PathBuf, PathBuf)>,
    /// Bytes for standard output.
    stdout: Vec<u8>,
}

impl Staged {
    /// Nothing staged yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Write `bytes` into a temporary sibling of `path`; for `-`, keep them for standard output,
    /// written once every file is in place.
    pub fn add(&mut self, path: &Path, bytes: &[u8]) -> Result<()> {
        if is_stdout(path) {
            self.stdout.extend_from_slice(bytes);
            return Ok(());
        }
        check_output_path(path, None)?;
        let tmp = temp_sibling(path)?;
        // Pushed first, so that a failed write is removed with the rest on drop.
        self.files.push((tmp.clone(), path.to_path_buf()));
        write_new(&tmp, bytes)
    }

    /// Move every staged file into place. If one move fails, the files moved before it are
    /// restored (earlier contents put back, new files removed) and the temporaries removed.
    pub fn commit(mut self) -> Result<()> {
        let mut guard = pending();
        let files = std::mem::take(&mut self.files);
        let result = commit_files(&files, &mut guard);
        if result.is_ok() && !files.is_empty() {
            COMMITTED.store(true, Ordering::SeqCst);
        }
        for (tmp, _) in &files {
            let _ = fs::remove_file(tmp);
            guard.retain(|p| p != tmp);
        }
        drop(guard);
        result?;
        if !self.stdout.is_empty() {
            std::io::stdout()
                .lock()
                .write_all(&self.stdout)
                .context("cannot write to standard output")?;
        }
        Ok(())
    }
}

impl Drop for Staged {
    /// Staged files that were never committed are removed.
    fn drop(&mut self) {
        let mut guard = pending();
        for (tmp, _) in self.files.drain(..) {
            let _ = fs::remove_file(&tmp);
            guard.retain(|p| *p != tmp);
        }
    }
}

/// A fresh temporary name next to `path`, registered for [`abandon`].
fn temp_sibling(path: &Path) -> Result<PathBuf> {
    static COUNT: AtomicUsize = AtomicUsize::new(0);
    let name = path
        .file_name()
        .with_context(|| format!("output path {} has no file name", path.display()))?
        .to_string_lossy()
        .to_string();
    let n = COUNT.fetch_add(1, Ordering::Relaxed);
    let tmp = parent_folder(path).join(format!(".{name}.tmp-{}-{n}", std::process::id()));
    pending().push(tmp.clone());
    Ok(tmp)
}

/// Create `tmp` (it must not exist) and write `bytes` into it.
fn write_new(tmp: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(tmp)
        .with_context(|| format!("cannot create {}", tmp.display()))?;
    f.write_all(bytes)
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    f.sync_all().ok();
    Ok(())
}

/// Rename every `(tmp, path)` into place, undoing on failure: an existing file is first kept
/// as a hard link (or a copy) next to it, and put back if a later rename fails.
fn commit_files(files: &[(PathBuf, PathBuf)], pending: &mut Vec<PathBuf>) -> Result<()> {
    let mut done: Vec<(&Path, Option<PathBuf>)> = Vec::new();
    let mut result = Ok(());
    for (tmp, path) in files {
        // Checked again at the last moment: the path may have changed since the command began.
        if let Err(e) = check_output_path(path, None) {
            result = Err(e);
            break;
        }
        let backup = if fs::symlink_metadata(path).is_ok() {
            let b = PathBuf::from(format!("{}.old", tmp.display()));
            pending.push(b.clone());
            if let Err(e) = fs::hard_link(path, &b).or_else(|_| fs::copy(path, &b).map(|_| ())) {
                result =
                    Err(e).with_context(|| format!("cannot keep a copy of {}", path.display()));
                break;
            }
            Some(b)
        } else {
            None
        };
        if let Err(e) = fs::rename(tmp, path) {
            if let Some(b) = backup {
                let _ = fs::remove_file(b);
            }
            result = Err(e).with_context(|| format!("cannot move output into {}", path.display()));
            break;
        }
        done.push((path, backup));
    }
    let backups: Vec<PathBuf> = done.iter().filter_map(|(_, b)| b.clone()).collect();
    if result.is_err() {
        for (path, backup) in done.iter().rev() {
            match backup {
                Some(b) => {
                    let _ = fs::rename(b, path);
                }
                None => {
                    let _ = fs::remove_file(path);
                }
            }
        }
    }
    for b in &backups {
        let _ = fs::remove_file(b);
    }
    pending.retain(|p| !backups.contains(p));
    result
}

/// Create the folder `dir` (and its parents) for outputs; returns the folders it created,
/// registered for [`abandon`], so that a failed command can remove them again with
/// [`remove_created`].
pub fn create_folder(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut missing = Vec::new();
    let mut p = Some(dir);
    while let Some(d) = p {
        if d.as_os_str().is_empty() || d.exists() {
            break;
        }
        missing.push(d.to_path_buf());
        p = d.parent();
    }
    missing.reverse();
    {
        let mut guard = pending();
        guard.extend(missing.iter().cloned());
    }
    if let Err(e) = fs::create_dir_all(dir) {
        remove_created(&missing);
        return Err(e).with_context(|| format!("cannot create the folder {}", dir.display()));
    }
    Ok(missing)
}

/// Remove folders made by [`create_folder`] (only while empty), deepest first.
pub fn remove_created(created: &[PathBuf]) {
    let mut guard = pending();
    for d in created.iter().rev() {
        let _ = fs::remove_dir(d);
        guard.retain(|p| p != d);
    }
}

/// Forget folders made by [`create_folder`] once the outputs are in them.
pub fn keep_created(created: &[PathBuf]) {
    pending().retain(|p| !created.contains(p));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_staging_folder_takes_the_first_free_name_and_a_short_one() {
        let dir = tempfile::tempdir().unwrap();
        let pid = std::process::id();
        // Left by a killed run with this PID (a container's hpa is PID 1 every time).
        fs::create_dir(dir.path().join(format!(".t.tmp-{pid}-0"))).unwrap();
        let tmp = create_staging_folder(&dir.path().join("t"), "--out").unwrap();
        forget_temp_tree(&tmp);
        assert_eq!(tmp, dir.path().join(format!(".t.tmp-{pid}-1")));
        assert!(tmp.is_dir());
        // A 250-byte name (with a 3-byte character astride the cut) stays within 255 bytes.
        let long = format!("{}€{}", "a".repeat(63), "b".repeat(184));
        let tmp = create_staging_folder(&dir.path().join(&long), "--out").unwrap();
        forget_temp_tree(&tmp);
        let name = tmp.file_name().unwrap().to_str().unwrap().to_string();
        assert_eq!(name, format!(".{}.tmp-{pid}-0", "a".repeat(63)));
    }

    #[test]
    fn a_missing_parent_is_named_with_the_flag() {
        let dir = tempfile::tempdir().unwrap();
        let e = create_staging_folder(&dir.path().join("no/t"), "--out").unwrap_err();
        let e = format!("{e:#}");
        assert!(e.starts_with("--out "), "{e}");
        assert!(e.contains("cannot create the staging folder"), "{e}");
    }

    #[cfg(unix)]
    #[test]
    fn links_are_refused_as_result_folders_and_plain_folders_are_not() {
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real");
        fs::create_dir(&real).unwrap();
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        let e = format!("{:#}", check_result_folder(&link, "--out").unwrap_err());
        assert!(e.contains("--out") && e.contains("symbolic link"), "{e}");
        check_result_folder(&real, "--out").unwrap();
        check_result_folder(&dir.path().join("new"), "--out").unwrap();
        assert!(!is_mount_point(&real, &fs::metadata(&real).unwrap()));
    }
}

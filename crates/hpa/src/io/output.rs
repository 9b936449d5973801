//! Atomic output: a file is written to a temporary sibling and renamed into place, so an error
//! never leaves a partial, truncated or corrupt output file behind.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

/// The folder an output file goes into (`.` for a bare file name).
pub fn parent_folder(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Fail unless the folder `path` would be written into exists (or is `to_be_created`, a folder
/// the command creates itself with its parents, or one of those parents), so a command can refuse
/// a bad output path before it writes anything else.
pub fn check_output_path(path: &Path, to_be_created: Option<&Path>) -> Result<()> {
    let dir = parent_folder(path);
    let plain = |p: &Path| -> PathBuf {
        p.components()
            .filter(|c| *c != std::path::Component::CurDir)
            .collect()
    };
    if dir.is_dir() || to_be_created.is_some_and(|c| plain(c).starts_with(plain(&dir))) {
        return Ok(());
    }
    anyhow::bail!(
        "cannot write {}: folder {} does not exist",
        path.display(),
        dir.display()
    );
}

/// Write `bytes` to `path` atomically (temporary file in the same folder, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    check_output_path(path, None)?;
    let dir = parent_folder(path);
    let name = path
        .file_name()
        .with_context(|| format!("output path {} has no file name", path.display()))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| -> Result<()> {
        let mut f =
            fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        f.write_all(bytes)
            .with_context(|| format!("cannot write {}", tmp.display()))?;
        f.sync_all().ok();
        fs::rename(&tmp, path)
            .with_context(|| format!("cannot move output into {}", path.display()))?;
        Ok(())
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

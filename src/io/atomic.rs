//! Crash-safe file writing: write a temporary sibling, fsync, rename over the target.

use super::OutputError;
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Distinguishes temporary files of concurrent writes from the same process.
static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// The directory holding `path` (`.` for a bare file name).
fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// A fresh temporary sibling of `path`: `.<name>.tmp-<pid>-<n>` in the same directory, so the
/// final rename never crosses a file system.
fn temp_sibling(path: &Path) -> Result<PathBuf, OutputError> {
    let name = path.file_name().ok_or_else(|| {
        OutputError::format("write", path, "the path does not name a file".to_string())
    })?;
    let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    let tmp_name = format!(
        ".{}.tmp-{}-{}",
        name.to_string_lossy(),
        std::process::id(),
        n
    );
    Ok(parent_dir(path).join(tmp_name))
}

/// Writes the file at `path` atomically.
///
/// `f` writes the whole content into a buffered writer on a temporary sibling file
/// (`.<name>.tmp-<pid>-<n>`); the data is then flushed, fsynced and renamed over `path`. A crash
/// or an error therefore never leaves a half-written `path`: either the old content (or no file)
/// or the complete new one. On any error the temporary file is removed and `path` is untouched.
/// The directory must exist.
pub fn write_atomic(
    path: &Path,
    f: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<(), OutputError> {
    let tmp = temp_sibling(path)?;
    let result = write_and_sync(&tmp, f).and_then(|()| fs::rename(&tmp, path));
    match result {
        Ok(()) => {
            sync_dir(parent_dir(path));
            Ok(())
        }
        Err(cause) => {
            if let Err(e) = fs::remove_file(&tmp) {
                if e.kind() != io::ErrorKind::NotFound {
                    log::warn!("could not remove temporary file {}: {e}", tmp.display());
                }
            }
            Err(OutputError::io("write", path, cause))
        }
    }
}

fn write_and_sync(tmp: &Path, f: impl FnOnce(&mut dyn Write) -> io::Result<()>) -> io::Result<()> {
    let file = OpenOptions::new().write(true).create_new(true).open(tmp)?;
    let mut w = BufWriter::new(file);
    f(&mut w)?;
    w.flush()?;
    let file = w.into_inner().map_err(|e| e.into_error())?;
    file.sync_all()
}

/// Makes a completed rename durable (best effort: not every platform can fsync a directory).
fn sync_dir(dir: &Path) {
    #[cfg(unix)]
    if let Ok(d) = File::open(dir) {
        if let Err(e) = d.sync_all() {
            log::debug!("fsync of directory {} failed: {e}", dir.display());
        }
    }
    #[cfg(not(unix))]
    let _ = dir;
}

/// Checks before a run that output can be written into `dir`: creates it (and its parents) if
/// missing, then writes and removes a small probe file.
///
/// The error names `dir` and the cause, e.g.
/// `cannot create directory /data/out: Not a directory (os error 20)`.
pub fn check_writable_dir(dir: &Path) -> Result<(), OutputError> {
    if !dir.is_dir() {
        fs::create_dir_all(dir).map_err(|e| OutputError::io("create directory", dir, e))?;
    }
    let probe = dir.join(format!(".pdsph-write-probe-{}", std::process::id()));
    let written = File::create(&probe).and_then(|mut file| {
        file.write_all(b"probe\n")?;
        file.sync_all()
    });
    let removed = fs::remove_file(&probe);
    written.map_err(|e| OutputError::io("write into directory", dir, e))?;
    removed.map_err(|e| OutputError::io("remove a probe file in directory", dir, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_util::TempDir;

    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn write_atomic_writes_and_leaves_no_temp_file() {
        let dir = TempDir::new("atomic-ok");
        let target = dir.0.join("out.txt");
        write_atomic(&target, |w| w.write_all(b"first")).unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"first");
        write_atomic(&target, |w| w.write_all(b"second, longer")).unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"second, longer");
        assert_eq!(entries(&dir.0), vec!["out.txt".to_string()]);
    }

    #[test]
    fn write_atomic_failure_keeps_old_content() {
        let dir = TempDir::new("atomic-fail");
        let target = dir.0.join("keep.txt");
        fs::write(&target, b"old content").unwrap();
        let err = write_atomic(&target, |w| {
            w.write_all(b"partial new content")?;
            Err(io::Error::other("simulated failure"))
        })
        .unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("keep.txt"), "{msg}");
        assert!(msg.contains("simulated failure"), "{msg}");
        assert_eq!(fs::read(&target).unwrap(), b"old content");
        assert_eq!(entries(&dir.0), vec!["keep.txt".to_string()]);
    }

    #[test]
    fn write_atomic_failure_without_existing_target_creates_nothing() {
        let dir = TempDir::new("atomic-fail-new");
        let target = dir.0.join("new.txt");
        assert!(write_atomic(&target, |_| Err(io::Error::other("nope"))).is_err());
        assert!(entries(&dir.0).is_empty());
    }

    #[test]
    fn write_atomic_into_missing_directory_names_the_target() {
        let dir = TempDir::new("atomic-missing");
        let target = dir.0.join("no_such_dir").join("x.vtu");
        let msg = write_atomic(&target, |w| w.write_all(b"x"))
            .unwrap_err()
            .to_string();
        assert!(msg.starts_with("cannot write "), "{msg}");
        assert!(msg.contains(&target.display().to_string()), "{msg}");
    }

    #[test]
    fn check_writable_dir_creates_missing_dirs_and_cleans_up() {
        let dir = TempDir::new("writable");
        let out = dir.0.join("a").join("b");
        check_writable_dir(&out).unwrap();
        assert!(out.is_dir());
        assert!(entries(&out).is_empty());
        // An existing directory is fine too.
        check_writable_dir(&out).unwrap();
    }

    #[test]
    fn check_writable_dir_under_a_regular_file_fails_with_path() {
        let dir = TempDir::new("unwritable");
        let file = dir.0.join("plain_file");
        fs::write(&file, b"x").unwrap();
        let bad = file.join("frames");
        let err = check_writable_dir(&bad).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains(&bad.display().to_string()), "{msg}");
        assert!(msg.starts_with("cannot create directory "), "{msg}");
        assert_eq!(err.path(), bad.as_path());
    }
}

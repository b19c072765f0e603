//! Input and output: crash-safe file writing ([`atomic`]), VTK XML frames (`.vtu`) with a
//! ParaView `.pvd` series ([`vtk`]), a run's output directory and the frame's fields
//! ([`frames`]), checkpoints ([`checkpoint`]) and the byte codec they and the distributed
//! run's messages share ([`codec`]), and self-contained PNG figures.
//!
//! Nothing in this module prints; diagnostics go through `log`.

pub mod atomic;
pub mod checkpoint;
pub mod codec;
pub mod frames;
pub mod gauges;
pub mod vtk;
pub mod writer;

pub use atomic::{check_writable_dir, write_atomic};
pub use vtk::{pvtu_xml, read_vtu, write_vtu, Compression, Field, FieldData, Frame, PvdSeries};

use std::path::{Path, PathBuf};

/// An output file could not be written (or, for the readers, read).
///
/// The message names the path and the cause, e.g.
/// `cannot write /x/y.vtu: Permission denied (os error 13)`. The cause is part of the message
/// rather than a separate `source()`, so error chains do not print it twice.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// An operating-system error while touching `path`.
    #[error("cannot {action} {}: {cause}", path.display())]
    Io {
        /// What was being done: `"write"`, `"read"`, `"create directory"`, ...
        action: &'static str,
        /// The file or directory concerned (the final target, never a temporary name).
        path: PathBuf,
        /// The operating-system error.
        cause: std::io::Error,
    },
    /// The data could not be encoded or decoded, or was inconsistent.
    #[error("cannot {action} {}: {message}", path.display())]
    Format {
        /// What was being done: `"write"` or `"read"`.
        action: &'static str,
        /// The file concerned.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
}

impl OutputError {
    /// An I/O error while doing `action` on `path`.
    pub fn io(action: &'static str, path: &Path, cause: std::io::Error) -> Self {
        OutputError::Io {
            action,
            path: path.to_path_buf(),
            cause,
        }
    }

    /// An encoding/decoding or consistency error while doing `action` on `path`.
    pub fn format(action: &'static str, path: &Path, message: impl Into<String>) -> Self {
        OutputError::Format {
            action,
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    /// The path the error is about.
    pub fn path(&self) -> &Path {
        match self {
            OutputError::Io { path, .. } | OutputError::Format { path, .. } => path,
        }
    }
}

#[cfg(test)]
pub(crate) mod test_util {
    use std::path::PathBuf;
    use std::sync::atomic::{AtomicU64, Ordering};

    static COUNTER: AtomicU64 = AtomicU64::new(0);

    /// A fresh, empty directory under the system temp dir, removed when dropped.
    pub(crate) struct TempDir(pub PathBuf);

    impl TempDir {
        pub(crate) fn new(tag: &str) -> Self {
            let n = COUNTER.fetch_add(1, Ordering::Relaxed);
            let dir = std::env::temp_dir()
                .join(format!("pdsph-io-test-{tag}-{}-{n}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            TempDir(dir)
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

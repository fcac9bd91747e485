//! Files written whole or not at all. Every file a command produces (a figure, a CSV, a
//! written profile) is written to a temporary beside its target — `NAME.XXXXXX.partial`, in
//! the same directory so the rename cannot cross a file system — synced, and renamed into
//! place only when complete. Until then nothing exists under the final name, so a signal, a
//! full disk or a crash leaves no file that looks finished; the temporary is removed on every
//! way out the process sees (an error, a drop, a shutdown signal it caught), and where it
//! cannot be (SIGKILL, power loss) its `.partial` name says what it is.
//!
//! No target is ever overwritten unless the caller asks ([`Overwrite::Replace`]), and no
//! target is written through a symbolic link: the rename replaces the directory entry itself,
//! and an existing entry of any kind (a dangling link too) is refused by default.
//!
//! A command that writes outputs calls [`crate::host::catch_interrupts`] first: a shutdown
//! signal then no longer kills the process half way through a write but marks it
//! interrupted, and [`WholeFile::finish`] discards the temporary instead of renaming it.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use tempfile::NamedTempFile;

/// What can go wrong writing an output.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// An entry under the target's name may not be replaced: any entry with `Overwrite::Refuse`,
    /// a directory always.
    #[error("{path} already exists; refusing to overwrite it")]
    Exists {
        /// The target, whose existing entry was left as it was.
        path: PathBuf,
    },
    /// Creating, writing, syncing or renaming the temporary failed.
    #[error("{path}: {source}")]
    Io {
        /// The target being written.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A shutdown signal was caught before the rename: the temporary was discarded, the target
    /// left untouched.
    #[error("{path} not written: interrupted by a signal (nothing was left under its name)")]
    Interrupted {
        /// The target that was not written.
        path: PathBuf,
    },
}

/// Whether an existing target may be replaced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Overwrite {
    /// An existing entry under the target's name (file, directory, link) is an error.
    Refuse,
    /// An existing file is replaced atomically (the link itself if it is a link: never the
    /// file it points to); a directory never is. What may be replaced is the caller's call.
    Replace,
}

/// A file being written under a temporary name; [`finish`](Self::finish) puts it in place.
/// Dropped unfinished, the temporary is removed.
pub struct WholeFile {
    target: PathBuf,
    overwrite: Overwrite,
    out: BufWriter<NamedTempFile>,
}

impl WholeFile {
    /// Starts `target`'s temporary; refuses at once a target that exists (with
    /// [`Overwrite::Refuse`]), so no work is done for a file that could not be placed.
    pub fn create(target: &Path, overwrite: Overwrite) -> Result<WholeFile, OutputError> {
        if overwrite == Overwrite::Refuse && target.symlink_metadata().is_ok() {
            return Err(OutputError::Exists { path: target.to_path_buf() });
        }
        let io = |source| OutputError::Io { path: target.to_path_buf(), source };
        let name = target.file_name().ok_or_else(|| {
            io(std::io::Error::new(std::io::ErrorKind::InvalidInput, "names a directory, not a file"))
        })?;
        let dir = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let mut prefix = name.to_os_string();
        prefix.push(".");
        let tmp = tempfile::Builder::new().prefix(&prefix).suffix(".partial").tempfile_in(dir).map_err(io)?;
        Ok(WholeFile { target: target.to_path_buf(), overwrite, out: BufWriter::with_capacity(1 << 20, tmp) })
    }

    /// The target this file will be placed at.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The temporary's path (for messages and tests).
    pub fn temporary(&self) -> &Path {
        self.out.get_ref().path()
    }

    /// Flushes, syncs and renames the temporary onto the target (never over an existing entry
    /// unless [`Overwrite::Replace`]); a shutdown signal caught on the way discards it.
    pub fn finish(self) -> Result<PathBuf, OutputError> {
        let target = self.target;
        let io = |source| OutputError::Io { path: target.clone(), source };
        let tmp = self.out.into_inner().map_err(|e| io(e.into_error()))?;
        tmp.as_file().sync_all().map_err(io)?;
        if crate::host::interrupted() {
            return Err(OutputError::Interrupted { path: target });
        }
        let placed = match self.overwrite {
            Overwrite::Refuse => tmp.persist_noclobber(&target),
            Overwrite::Replace => {
                if target.symlink_metadata().is_ok_and(|m| m.is_dir()) {
                    return Err(OutputError::Exists { path: target });
                }
                tmp.persist(&target)
            }
        };
        placed.map_err(|e| {
            if e.error.kind() == std::io::ErrorKind::AlreadyExists {
                OutputError::Exists { path: target.clone() }
            } else {
                io(e.error)
            }
        })?;
        // The rename is durable only once the directory entry is.
        if let Some(dir) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
            let _ = File::open(dir).and_then(|d| d.sync_all());
        }
        Ok(target)
    }
}

impl Write for WholeFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.out.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// Writes `bytes` to `target` whole or not at all.
pub fn write_whole(target: &Path, bytes: &[u8], overwrite: Overwrite) -> Result<PathBuf, OutputError> {
    let mut f = WholeFile::create(target, overwrite)?;
    f.write_all(bytes).map_err(|source| OutputError::Io { path: target.to_path_buf(), source })?;
    f.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> =
            std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    }

    #[test]
    fn nothing_is_under_the_final_name_until_finish_and_a_drop_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.csv");
        let mut f = WholeFile::create(&target, Overwrite::Refuse).unwrap();
        f.write_all(b"a,b\n1,2\n").unwrap();
        f.flush().unwrap();
        assert!(!target.exists());
        let names = entries(dir.path());
        assert_eq!(names.len(), 1);
        assert!(names[0].starts_with("out.csv.") && names[0].ends_with(".partial"), "{names:?}");
        drop(f);
        assert!(entries(dir.path()).is_empty());

        let mut f = WholeFile::create(&target, Overwrite::Refuse).unwrap();
        f.write_all(b"whole\n").unwrap();
        assert_eq!(f.finish().unwrap(), target);
        assert_eq!(std::fs::read(&target).unwrap(), b"whole\n");
        assert_eq!(entries(dir.path()), ["out.csv"]);
    }

    #[test]
    fn an_existing_entry_is_refused_and_a_link_is_replaced_not_followed() {
        let dir = tempfile::tempdir().unwrap();
        let kept = dir.path().join("r.mcap");
        std::fs::write(&kept, b"recording").unwrap();
        let link = dir.path().join("r.svg");
        std::os::unix::fs::symlink(&kept, &link).unwrap();
        for target in [&kept, &link] {
            assert!(matches!(write_whole(target, b"x", Overwrite::Refuse), Err(OutputError::Exists { .. })));
        }
        // A dangling link is an entry too.
        let dangling = dir.path().join("d.png");
        std::os::unix::fs::symlink(dir.path().join("nowhere"), &dangling).unwrap();
        assert!(matches!(write_whole(&dangling, b"x", Overwrite::Refuse), Err(OutputError::Exists { .. })));
        // Replacing through the link replaces the link: the recording it pointed to is intact.
        write_whole(&link, b"figure", Overwrite::Replace).unwrap();
        assert_eq!(std::fs::read(&kept).unwrap(), b"recording");
        assert!(!link.symlink_metadata().unwrap().file_type().is_symlink());
        assert_eq!(std::fs::read(&link).unwrap(), b"figure");
        // A directory is never replaced.
        let sub = dir.path().join("sub.png");
        std::fs::create_dir(&sub).unwrap();
        assert!(write_whole(&sub, b"x", Overwrite::Replace).is_err());
        assert!(sub.is_dir());
    }
}

//! Files in and out: PLY clouds, per-tick traces and frame dumps, and the one way every
//! output file is written ([`AtomicFile`], [`write_atomic`]): whole or not at all.

pub mod dumps;
pub mod ply;
#[cfg(feature = "rerun")]
pub mod rerun;
pub mod trace;

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// A file written whole or not at all. Its bytes go to a temporary file beside the target
/// (`NAME.tmp`); [`AtomicFile::commit`] flushes and syncs it and renames it over the target.
/// Dropped without a commit (an error on the way, a full disk), it removes the temporary file
/// and leaves the target as it was: a reader sees the old file or the new one, never a part.
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    w: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Start writing `path` (its temporary file is created, or truncated if a killed writer
    /// left one).
    pub fn create(path: &Path) -> Result<Self> {
        let tmp = temporary_path(path);
        let file = File::create(&tmp).map_err(|e| Error::io(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            w: Some(BufWriter::new(file)),
        })
    }

    /// Flush and sync what was written (so that a full disk is reported here rather than
    /// lost when the file is closed) and rename it over the target. On an error the
    /// temporary file is removed and the target is left as it was.
    pub fn commit(mut self) -> Result<()> {
        let io = |e| Error::io(&self.path, e);
        let w = self.w.take().expect("written until committed");
        let file = w.into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        drop(file);
        std::fs::rename(&self.tmp, &self.path).map_err(io)?;
        // Renamed: nothing is left for Drop to remove.
        self.tmp = PathBuf::new();
        Ok(())
    }

    fn writer(&mut self) -> &mut BufWriter<File> {
        self.w.as_mut().expect("written until committed")
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.writer().write(buf)
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.writer().write_all(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.writer().flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.tmp.as_os_str().is_empty() {
            // Close before removing; the bytes are thrown away, so a failed flush is moot.
            drop(self.w.take().map(BufWriter::into_parts));
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// The temporary file [`AtomicFile`] writes `path` through: `NAME.tmp` beside it.
pub fn temporary_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_owned();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Write `bytes` as the whole of `path`, atomically ([`AtomicFile`]): on an error (a full
/// disk included) `path` is left as it was and no temporary file remains.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes).map_err(|e| Error::io(path, e))?;
    f.commit()
}

/// A CSV writer's error on `path` as the library's: an I/O error (a full disk) as
/// [`Error::Io`], which says why in the system's words, anything else as [`Error::Encode`].
pub(crate) fn csv_error(path: &Path, e: csv::Error) -> Error {
    let message = e.to_string();
    match e.into_kind() {
        csv::ErrorKind::Io(cause) => Error::io(path, cause),
        _ => Error::encode(path, message),
    }
}

/// Finish the CSV of `path` written through an [`AtomicFile`]: flush the writer, then commit
/// the file.
pub(crate) fn commit_csv(path: &Path, w: csv::Writer<AtomicFile>) -> Result<()> {
    let f = w
        .into_inner()
        .map_err(|e| Error::io(path, e.into_error()))?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_committed_file_replaces_the_old_one_and_leaves_no_temporary_file() {
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("summary.csv");
        std::fs::write(&p, "old").unwrap();
        write_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
        assert!(!temporary_path(&p).exists());
    }

    #[test]
    fn an_uncommitted_file_leaves_the_old_one_and_no_temporary_file() {
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("summary.md");
        std::fs::write(&p, "old").unwrap();
        {
            let mut f = AtomicFile::create(&p).unwrap();
            f.write_all(b"half of the new").unwrap();
            assert!(temporary_path(&p).exists());
        }
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
        assert!(!temporary_path(&p).exists());
    }

    /// A rename that fails (a directory in the way) is an error naming the file and leaves no
    /// temporary file; the directory in the way stays.
    #[test]
    fn a_failed_rename_leaves_no_temporary_file() {
        let t = tempfile::tempdir().unwrap();
        let blocked = t.path().join("calibration.md");
        std::fs::create_dir_all(blocked.join("inside")).unwrap();
        let e = write_atomic(&blocked, b"x").unwrap_err();
        assert!(e.to_string().contains("calibration.md"), "{e}");
        assert!(!temporary_path(&blocked).exists());
        assert!(blocked.join("inside").is_dir());
    }

    /// /dev/full fails every write with ENOSPC, as a full disk does: the error names the file
    /// and says why, and nothing is left behind.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_full_disk_is_a_readable_error_naming_the_file() {
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("paired.csv");
        std::os::unix::fs::symlink("/dev/full", temporary_path(&p)).unwrap();
        let e = write_atomic(&p, &[b'x'; 100_000]).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with(&format!("{}: ", p.display())) && msg.contains("No space left"),
            "{msg}"
        );
        assert!(!p.exists());
        assert!(std::fs::symlink_metadata(temporary_path(&p)).is_err());
    }
}

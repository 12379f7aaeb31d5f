//! Writing a file of the calibration whole or not at all: into a temporary file beside it,
//! synced, then renamed over it. A write that fails (a full disk, a closed directory) leaves
//! the file as it was and no temporary file behind.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The temporary file [`write_atomically`] writes `path` through: `path` with `.tmp` added.
fn temporary(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".tmp");
    PathBuf::from(name)
}

/// Write the file at `path` with `write`, atomically; `write`'s errors name `path`.
pub(super) fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<()>,
) -> Result<()> {
    let tmp = temporary(path);
    let written = (|| {
        let file = File::create(&tmp).map_err(|e| Error::io(path, e))?;
        let mut w = BufWriter::new(file);
        write(&mut w)?;
        let file = w
            .into_inner()
            .map_err(|e| Error::io(path, e.into_error()))?;
        file.sync_all().map_err(|e| Error::io(path, e))?;
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
    })();
    if written.is_err() {
        // The temporary file may not exist (its creation failed): nothing to remove then.
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// Write `bytes` as the file at `path`, atomically.
pub(super) fn write_bytes_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomically(path, |w| w.write_all(bytes).map_err(|e| Error::io(path, e)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_the_file_as_it_was_and_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("calibration.md");
        write_bytes_atomically(&path, b"first\n").unwrap();
        let e = write_atomically(&path, |w| {
            w.write_all(b"half of it").unwrap();
            Err(Error::io(&path, std::io::Error::other("no space left")))
        })
        .unwrap_err();
        assert!(e.to_string().contains("calibration.md"), "{e}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "first\n");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["calibration.md"]);
        // A rename that fails (a directory in the way) leaves no temporary file either.
        let blocked = dir.path().join("blocked");
        std::fs::create_dir_all(blocked.join("inside")).unwrap();
        assert!(write_bytes_atomically(&blocked, b"x").is_err());
        assert!(!temporary(&blocked).exists());
    }
}

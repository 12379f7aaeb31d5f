//! An output directory written whole or not at all: filled in a temporary directory beside
//! it, renamed into place once everything in it is written, and removed if the writing
//! fails (or is abandoned).

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// A new output directory being written.
#[derive(Debug)]
pub struct Staged {
    /// Where it goes once complete.
    dir: PathBuf,
    /// Where it is written meanwhile.
    tmp: PathBuf,
    committed: bool,
}

impl Staged {
    /// Start writing the directory `dir`, which must not exist or be empty
    /// ([`Error::OutputExists`]); an unwritable place is an [`Error::Io`] naming `dir`.
    pub fn new(dir: &Path) -> Result<Self> {
        let is_empty_dir = |d: &Path| std::fs::read_dir(d).is_ok_and(|mut e| e.next().is_none());
        if dir.symlink_metadata().is_ok() && !(dir.is_dir() && is_empty_dir(dir)) {
            return Err(Error::OutputExists {
                path: dir.to_path_buf(),
            });
        }
        let name = dir.file_name().ok_or_else(|| Error::OutputExists {
            path: dir.to_path_buf(),
        })?;
        let parent = dir.parent().filter(|p| !p.as_os_str().is_empty());
        let parent = parent.unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(|e| Error::io(dir, e))?;
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".tmp-{}", std::process::id()));
        let tmp = parent.join(tmp_name);
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
        }
        std::fs::create_dir(&tmp).map_err(|e| Error::io(dir, e))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            tmp,
            committed: false,
        })
    }

    /// The temporary directory to write into.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Put the complete directory in place.
    pub fn commit(mut self) -> Result<()> {
        if self.dir.is_dir() {
            std::fs::remove_dir(&self.dir).map_err(|e| Error::io(&self.dir, e))?;
        }
        std::fs::rename(&self.tmp, &self.dir).map_err(|e| Error::io(&self.dir, e))?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staged {
    /// An uncommitted directory is removed, whatever it holds.
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_directory_appears_whole_or_not_at_all() {
        let t = tempfile::tempdir().unwrap();
        let out = t.path().join("a").join("traces");
        let s = Staged::new(&out).unwrap();
        std::fs::write(s.path().join("x.csv"), "1\n").unwrap();
        assert!(!out.exists());
        s.commit().unwrap();
        assert_eq!(std::fs::read_to_string(out.join("x.csv")).unwrap(), "1\n");
        // Abandoned: nothing left, not even the temporary directory.
        let other = t.path().join("a").join("dumps");
        let s = Staged::new(&other).unwrap();
        std::fs::write(s.path().join("x.csv"), "1\n").unwrap();
        drop(s);
        let left: Vec<_> = std::fs::read_dir(t.path().join("a")).unwrap().collect();
        assert_eq!(left.len(), 1, "only traces/");
        // A non-empty directory or a file is refused; an empty directory is taken.
        for taken in [&out, &out.join("x.csv")] {
            let e = Staged::new(taken).unwrap_err();
            assert!(matches!(e, Error::OutputExists { .. }), "{e}");
        }
        std::fs::create_dir(&other).unwrap();
        Staged::new(&other).unwrap().commit().unwrap();
        assert!(other.is_dir());
    }
}

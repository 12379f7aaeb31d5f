//! Files in and out: PLY clouds, per-tick traces and frame dumps.

pub mod dumps;
pub mod ply;
pub mod trace;

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use crate::error::{Error, Result};

/// A buffered writer on a new (or truncated) file at `path`.
fn create(path: &Path) -> Result<BufWriter<File>> {
    Ok(BufWriter::new(
        File::create(path).map_err(|e| Error::io(path, e))?,
    ))
}

//! Per-column agreement of two runs' `episodes.csv` (e.g. the GPU and CPU backends on the
//! same grid, or two ulag versions), over the columns both runs have.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::experiment::key::EpisodeKey;
use crate::experiment::run_dir::rows::{read_cells, records_of};
use crate::experiment::run_dir::EPISODES_CSV;
use crate::pipeline::EpisodeRecord;

/// Agreement of one column.
#[derive(Debug, Clone, Serialize)]
pub struct ColumnAgreement {
    pub column: String,
    pub compared: usize,
    pub mismatches: usize,
    /// Largest relative difference |a − b| / max(|a|, |b|) of a float column (0 otherwise).
    pub max_rel_diff: f64,
}

impl ColumnAgreement {
    /// Count one pair of values `va`, `vb` of this column: float columns agree within `rel_tol`
    /// relative difference, every other column exactly.
    fn add(&mut self, va: &str, vb: &str, rel_tol: f64) {
        self.compared += 1;
        let (equal, rel) = cells_agree(va, vb, rel_tol);
        self.max_rel_diff = self.max_rel_diff.max(rel);
        if !equal {
            self.mismatches += 1;
        }
    }
}

/// The default relative tolerance of float columns (that of `ulag compare`).
pub const DEFAULT_REL_TOL: f64 = 1e-6;

/// Whether two cells of one column agree, and their relative difference |a − b| / max(|a|,
/// |b|) (0 unless both are floats): floats within `rel_tol`, every other cell exactly.
pub fn cells_agree(va: &str, vb: &str, rel_tol: f64) -> (bool, f64) {
    match (va.parse::<f64>(), vb.parse::<f64>()) {
        (Ok(p), Ok(q)) if va.contains('.') || vb.contains('.') || va.contains('e') => {
            let scale = p.abs().max(q.abs());
            let rel = if scale > 0.0 {
                (p - q).abs() / scale
            } else {
                0.0
            };
            (rel <= rel_tol, rel)
        }
        _ => (va == vb, 0.0),
    }
}

/// The measured column, excluded from comparisons.
pub const MEASURED: &str = "retarget_compute_ms";

pub use crate::experiment::key::KEY_COLUMNS;
use crate::experiment::key::REQUIRED_KEY_COLUMNS;

/// The agreement of two runs: each column both have (in the first run's order, the measured
/// one left out), and the columns only one of them has (runs of different ulag versions).
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    pub columns: Vec<ColumnAgreement>,
    pub only_in_a: Vec<String>,
    pub only_in_b: Vec<String>,
}

impl Comparison {
    /// Values of the shared columns that disagree.
    pub fn mismatches(&self) -> usize {
        self.columns.iter().map(|c| c.mismatches).sum()
    }
}

/// One run's `episodes.csv` as text: its header and its rows in file order, each with its
/// episode's key read from the [`KEY_COLUMNS`] whatever the other columns are (a run of this
/// ulag's columns is also checked cell by cell, as a report reads it).
struct Cells {
    header: Vec<String>,
    rows: Vec<(EpisodeKey, csv::StringRecord)>,
}

fn read_run(dir: &Path) -> Result<Cells> {
    let path = dir.join(EPISODES_CSV);
    let cells = read_cells(&path)?;
    if cells.header.iter().eq(EpisodeRecord::COLUMNS) {
        records_of(&path, &cells)?;
    }
    let header: Vec<String> = cells.header.iter().map(str::to_string).collect();
    let ix = KEY_COLUMNS.map(|c| header.iter().position(|h| h == c));
    if let Some(c) = (0..REQUIRED_KEY_COLUMNS).find(|&c| ix[c].is_none()) {
        return Err(Error::decode(
            &path,
            format!(
                "row 1: no `{}` column; expected the columns {}",
                KEY_COLUMNS[c],
                KEY_COLUMNS[..REQUIRED_KEY_COLUMNS].join(", ")
            ),
        ));
    }
    let mut seen = HashSet::new();
    let mut rows = Vec::with_capacity(cells.rows.len());
    for r in cells.rows {
        let line = r.position().map_or(0, |p| p.line());
        let key = EpisodeKey::of_cells(&ix.map(|i| i.and_then(|i| r.get(i))));
        let key = key.ok_or_else(|| {
            Error::decode(&path, format!("row {line}: no episode key (a mode, a whole µm of shift, a whole µs of lag, a seed, and the camera's period in whole µs, policy and probabilities where given)"))
        })?;
        if !seen.insert(key.clone()) {
            return Err(Error::decode(
                &path,
                format!("row {line}: an episode given twice"),
            ));
        }
        rows.push((key, r));
    }
    Ok(Cells { header, rows })
}

/// Compare the episodes of two runs column by column, over the columns both runs have (a run
/// of another ulag version may have others: [`Comparison`] names them). Episodes are matched
/// by their key ([`KEY_COLUMNS`]); both runs must hold the same episodes
/// ([`Error::EpisodeCountsDiffer`], [`Error::EpisodeMissing`]). Float columns agree within
/// `rel_tol` relative difference, every other column exactly; `retarget_compute_ms` is
/// skipped.
pub fn compare(a: &Path, b: &Path, rel_tol: f64) -> Result<Comparison> {
    let (ra, rb) = (read_run(a)?, read_run(b)?);
    if ra.rows.len() != rb.rows.len() {
        return Err(Error::EpisodeCountsDiffer {
            a: a.to_path_buf(),
            a_episodes: ra.rows.len(),
            b: b.to_path_buf(),
            b_episodes: rb.rows.len(),
        });
    }
    let only = |x: &Cells, y: &Cells| -> Vec<String> {
        x.header
            .iter()
            .filter(|h| !y.header.contains(h))
            .cloned()
            .collect()
    };
    let (only_in_a, only_in_b) = (only(&ra, &rb), only(&rb, &ra));
    let shared: Vec<(usize, usize)> = ra
        .header
        .iter()
        .enumerate()
        .filter(|(_, h)| *h != MEASURED)
        .filter_map(|(i, h)| rb.header.iter().position(|g| g == h).map(|j| (i, j)))
        .collect();
    let mut columns: Vec<ColumnAgreement> = shared
        .iter()
        .map(|&(i, _)| ColumnAgreement {
            column: ra.header[i].clone(),
            compared: 0,
            mismatches: 0,
            max_rel_diff: 0.0,
        })
        .collect();
    let mut in_b: HashMap<&EpisodeKey, &csv::StringRecord> =
        rb.rows.iter().map(|(k, r)| (k, r)).collect();
    for (k, x) in &ra.rows {
        let y = in_b.remove(k).ok_or_else(|| Error::EpisodeMissing {
            episode: k.to_string(),
            a: a.to_path_buf(),
            b: b.to_path_buf(),
        })?;
        for (c, &(i, j)) in columns.iter_mut().zip(&shared) {
            c.add(&x[i], &y[j], rel_tol);
        }
    }
    Ok(Comparison {
        columns,
        only_in_a,
        only_in_b,
    })
}

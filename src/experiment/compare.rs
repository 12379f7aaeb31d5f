//! `ulag compare`: per-column agreement of two runs' `episodes.csv` (e.g. the GPU and CPU
//! backends on the same grid).

use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::experiment::run_dir::{key_text, read_rows, row_key, EPISODES_CSV};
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

/// The measured column, excluded from comparisons.
pub const MEASURED: &str = "retarget_compute_ms";

fn fields(r: &EpisodeRecord) -> Vec<(String, String)> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(true)
        .from_writer(Vec::new());
    w.serialize(r).expect("row serialises");
    let text = String::from_utf8(w.into_inner().expect("in memory")).expect("utf-8");
    let mut lines = text.lines();
    let h: Vec<String> = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .map(str::to_string)
        .collect();
    let v: Vec<String> = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .map(str::to_string)
        .collect();
    h.into_iter().zip(v).collect()
}

/// Compare the episodes of two runs column by column. Episodes are matched by (mode, shift,
/// lag, seed); both runs must hold the same episodes. Float columns agree within `rel_tol`
/// relative difference, every other column exactly; `retarget_compute_ms` is skipped.
pub fn compare(a: &Path, b: &Path, rel_tol: f64) -> Result<Vec<ColumnAgreement>> {
    let (ra, _) = read_rows(&a.join(EPISODES_CSV))?;
    let (rb, _) = read_rows(&b.join(EPISODES_CSV))?;
    let mut mb: std::collections::HashMap<_, &EpisodeRecord> =
        rb.iter().map(|r| (row_key(r), r)).collect();
    if ra.len() != rb.len() {
        return Err(Error::Run {
            context: "compare".into(),
            message: format!(
                "{} holds {} episodes, {} holds {}",
                a.display(),
                ra.len(),
                b.display(),
                rb.len()
            ),
        });
    }
    let mut cols: Vec<ColumnAgreement> = Vec::new();
    for x in &ra {
        let y = mb.remove(&row_key(x)).ok_or_else(|| Error::Run {
            context: "compare".into(),
            message: format!(
                "episode {} of {} is missing from {}",
                key_text(&row_key(x)),
                a.display(),
                b.display()
            ),
        })?;
        for (k, ((name, va), (_, vb))) in fields(x).into_iter().zip(fields(y)).enumerate() {
            if name == MEASURED {
                continue;
            }
            if cols.len() <= k {
                cols.resize_with(k + 1, || ColumnAgreement {
                    column: String::new(),
                    compared: 0,
                    mismatches: 0,
                    max_rel_diff: 0.0,
                });
            }
            let c = &mut cols[k];
            c.column = name;
            c.compared += 1;
            let equal = match (va.parse::<f64>(), vb.parse::<f64>()) {
                (Ok(p), Ok(q)) if va.contains('.') || vb.contains('.') || va.contains('e') => {
                    let scale = p.abs().max(q.abs());
                    let rel = if scale > 0.0 {
                        (p - q).abs() / scale
                    } else {
                        0.0
                    };
                    c.max_rel_diff = c.max_rel_diff.max(rel);
                    rel <= rel_tol
                }
                _ => va == vb,
            };
            if !equal {
                c.mismatches += 1;
            }
        }
    }
    cols.retain(|c| !c.column.is_empty());
    Ok(cols)
}

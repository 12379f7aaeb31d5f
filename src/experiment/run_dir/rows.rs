//! `episodes.csv`: reading its rows (a last line cut by a kill tolerated), writing it whole or
//! appending rows as episodes finish, and checking each row on its own.

use std::fs::File;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::experiment::key::describe;
use crate::pipeline::EpisodeRecord;
use crate::retarget::Mode;
use crate::Outcome;

/// One row of an `episodes.csv` as read, with where it came from (for messages).
#[derive(Debug, Clone)]
pub struct CsvRow {
    /// "FILE row N" (N counts lines from 1, the header being row 1).
    pub at: String,
    pub record: EpisodeRecord,
}

/// The rows of an `episodes.csv`.
#[derive(Debug, Clone)]
pub struct ReadRows {
    pub rows: Vec<CsvRow>,
    /// The last line was cut short by an interrupted write and was left out.
    pub cut: bool,
    /// The file has no bytes at all (not even a header).
    pub empty: bool,
}

/// Read the rows of an `episodes.csv`. A last line cut short by an interrupted write is
/// dropped (and reported in [`ReadRows::cut`]); a header other than
/// [`EpisodeRecord::COLUMNS`], an unknown mode or outcome or any other malformed row is an
/// error naming the row.
pub fn read_csv(path: &Path) -> Result<ReadRows> {
    let cells = read_cells(path)?;
    Ok(ReadRows {
        rows: records_of(path, &cells)?,
        cut: cells.cut,
        empty: cells.empty,
    })
}

/// The rows of the cells of `path` read by [`read_cells`], as [`read_csv`] reads them (the
/// same header and row checks).
pub fn records_of(path: &Path, cells: &CsvCells) -> Result<Vec<CsvRow>> {
    let headers = &cells.header;
    if cells.whole_lines && !headers.iter().eq(EpisodeRecord::COLUMNS) {
        return Err(Error::decode(
            path,
            format!(
                "row 1: not the episodes.csv header; expected {}",
                EpisodeRecord::COLUMNS.join(",")
            ),
        ));
    }
    let mut rows = Vec::new();
    for rec in &cells.rows {
        let line = rec.position().map_or(0, |p| p.line());
        let record: EpisodeRecord = rec
            .deserialize(Some(headers))
            .map_err(|e| Error::decode(path, format!("row {line}: {}", deser_message(&e, rec))))?;
        rows.push(CsvRow {
            at: format!("{} row {line}", path.display()),
            record,
        });
    }
    Ok(rows)
}

/// An `episodes.csv` as text: its header and its rows, of whatever columns (a run of another
/// ulag version included), a last line cut short by an interrupted write dropped.
#[derive(Debug)]
pub struct CsvCells {
    pub header: csv::StringRecord,
    /// Each with its position (line) in the file.
    pub rows: Vec<csv::StringRecord>,
    /// The last line was cut short and dropped.
    pub cut: bool,
    /// The file is empty (0 bytes).
    pub empty: bool,
    /// The file holds at least one whole line (a header).
    pub whole_lines: bool,
}

/// Read an `episodes.csv` as text cells ([`CsvCells`]); a row of another width than the
/// header is an error naming it.
pub fn read_cells(path: &Path) -> Result<CsvCells> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let cut = !bytes.is_empty() && !bytes.ends_with(b"\n");
    let end = if cut {
        bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1)
    } else {
        bytes.len()
    };
    let mut rdr = csv::Reader::from_reader(&bytes[..end]);
    let header = rdr
        .headers()
        .map_err(|e| Error::decode(path, format!("row 1: {e}")))?
        .clone();
    let rows = rdr
        .records()
        .map(|r| r.map_err(|e| Error::decode(path, e.to_string())))
        .collect::<Result<_>>()?;
    Ok(CsvCells {
        header,
        rows,
        cut,
        empty: bytes.is_empty(),
        whole_lines: end > 0,
    })
}

/// A csv deserialisation error without its position (the caller names the row), naming
/// the column: csv reports it for most fields, not for an unknown enum name.
fn deser_message(e: &csv::Error, rec: &csv::StringRecord) -> String {
    let csv::ErrorKind::Deserialize { err, .. } = e.kind() else {
        return e.to_string();
    };
    let column = err
        .field()
        .and_then(|i| EpisodeRecord::COLUMNS.get(i as usize).copied())
        .or_else(|| bad_name_column(rec));
    match column {
        Some(c) => format!("column {c}: {}", err.kind()),
        None => err.kind().to_string(),
    }
}

/// The `mode` or `outcome` column if its text is not a known name.
fn bad_name_column(rec: &csv::StringRecord) -> Option<&'static str> {
    let text = |c: &str| {
        let i = EpisodeRecord::COLUMNS.iter().position(|x| *x == c)?;
        Some(serde_json::Value::String(rec.get(i)?.to_string()))
    };
    if text("mode").is_some_and(|v| serde_json::from_value::<Mode>(v).is_err()) {
        Some("mode")
    } else if text("outcome").is_some_and(|v| serde_json::from_value::<Outcome>(v).is_err()) {
        Some("outcome")
    } else {
        None
    }
}

/// [`read_csv`] with every row checked ([`check_row`]): well formed, finite, `success`
/// matching `outcome`.
pub fn read_checked_csv(path: &Path) -> Result<ReadRows> {
    let read = read_csv(path)?;
    for r in &read.rows {
        check_row(r)?;
    }
    Ok(read)
}

/// The records of an `episodes.csv` and whether its last line was cut (see [`read_csv`]).
pub fn read_rows(path: &Path) -> Result<(Vec<EpisodeRecord>, bool)> {
    let r = read_csv(path)?;
    Ok((r.rows.into_iter().map(|r| r.record).collect(), r.cut))
}

/// Write records as a complete `episodes.csv` (atomically: a temporary file, then rename).
pub fn write_rows(path: &Path, rows: &[EpisodeRecord]) -> Result<()> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(crate::io::AtomicFile::create(path)?);
    w.write_record(EpisodeRecord::COLUMNS)
        .map_err(|e| crate::io::csv_error(path, e))?;
    for r in rows {
        w.serialize(r).map_err(|e| crate::io::csv_error(path, e))?;
    }
    crate::io::commit_csv(path, w)
}

/// An `episodes.csv` open for appending rows as episodes finish (a header first if the file
/// is new or empty); every [`RowAppender::append`] is flushed, so a killed run leaves a
/// valid CSV of what finished.
pub struct RowAppender {
    path: PathBuf,
    w: csv::Writer<File>,
}

impl RowAppender {
    /// Open (or create) `path` for appending.
    pub fn open(path: &Path) -> Result<Self> {
        let fresh = std::fs::metadata(path).map_or(true, |m| m.len() == 0);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(file);
        if fresh {
            w.write_record(EpisodeRecord::COLUMNS)
                .map_err(|e| Error::encode(path, e))?;
            w.flush().map_err(|e| Error::io(path, e))?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            w,
        })
    }

    /// Append `rows` and flush them to the file.
    pub fn append<'a>(&mut self, rows: impl IntoIterator<Item = &'a EpisodeRecord>) -> Result<()> {
        for r in rows {
            self.w
                .serialize(r)
                .map_err(|e| crate::io::csv_error(&self.path, e))?;
        }
        self.w.flush().map_err(|e| Error::io(&self.path, e))
    }
}

/// Refuse a row with a NaN or infinite number ([`Error::NonFiniteValue`]), or whose
/// `success` disagrees with its `outcome` ([`Error::SuccessMismatch`]).
pub fn check_row(r: &CsvRow) -> Result<()> {
    let rec = &r.record;
    if let Some((column, value)) = rec
        .floats()
        .into_iter()
        .find_map(|(c, v)| v.filter(|x| !x.is_finite()).map(|x| (c, x)))
    {
        return Err(Error::NonFiniteValue {
            at: r.at.clone(),
            episode: describe(rec),
            column: column.to_string(),
            value,
        });
    }
    crate::experiment::report::check_summable(&r.at, rec)?;
    if rec.success != (rec.outcome == Outcome::Success) {
        return Err(Error::SuccessMismatch {
            at: r.at.clone(),
            episode: describe(rec),
            success: rec.success,
            outcome: rec.outcome.to_string(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record() -> EpisodeRecord {
        EpisodeRecord {
            outcome: Outcome::EdgePinch,
            retarget_latency_ms: None,
            final_error_m: 0.1,
            two_stage: true,
            pf_ess: Some(40.0),
            pf_reseeded: Some(false),
            fresh_points: 10,
            ticks: 100,
            premature_closure: true,
            ..crate::experiment::report::tests::row(Mode::UarPf, 2.0, 100.0, 3, false)
        }
    }

    #[test]
    fn the_header_is_the_serde_field_order() {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(record()).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap(), EpisodeRecord::COLUMNS.join(","));
        assert_eq!(
            lines.next().unwrap(),
            "uar-pf,2.0,100.0,,0.0,once,0.0,0.0,0.0,3,false,edge_pinch,,0.5,0.3,0.1,true,false,,,,40.0,false,10,100,false,true,false,0.0,0.01,-0.02,1.0,,,,,,0,,,,"
        );
    }

    /// /dev/full fails every write with ENOSPC, as a full disk does: the rewrite of a run's
    /// rows fails naming the file, the old rows stay, and no temporary file is left.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_full_disk_leaves_the_old_rows_and_no_temporary_file() {
        let t = tempfile::tempdir().unwrap();
        let p = t.path().join("episodes.csv");
        write_rows(&p, &[record()]).unwrap();
        let before = std::fs::read(&p).unwrap();
        let tmp = crate::io::temporary_path(&p);
        std::os::unix::fs::symlink("/dev/full", &tmp).unwrap();
        let e = write_rows(&p, &vec![record(); 2000])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with(&format!("{}: ", p.display())) && e.contains("No space left"),
            "{e}"
        );
        assert_eq!(std::fs::read(&p).unwrap(), before);
        assert!(
            std::fs::symlink_metadata(&tmp).is_err(),
            "{} left behind",
            tmp.display()
        );
    }
}

//! Reading one of the harness's tables, with the checks every table shares: the file is there
//! (else what writes it), it has a header with each column once and at least one row, each
//! row has a cell per column and is of the table's family, each cell holds what its column
//! must (a number where one is read, finite, ≥ 0 where it is a distance or a duration, a 0/1
//! flag, a name of the column's closed set), and no case is given twice. Every refusal names
//! the file, the row (the header is row 1) and, where one cell is at fault, its column.

use std::collections::HashMap;
use std::path::Path;

use csv::StringRecord;
use serde::de::value::{Error as ValueError, StrDeserializer};
use serde::de::DeserializeOwned;

use crate::error::{Error, Result};

/// A row type of one of the harness's tables.
pub(super) trait Row: Sized {
    /// The table's file name.
    const FILE: &'static str;
    /// The harness's name of the table's family, as its `family` column writes it.
    const FAMILY: &'static str;
    /// What writes the table (for a missing one).
    const WRITTEN_BY: &'static str;
    /// The columns that tell the row's case apart from every other case of the table.
    const CASE: &'static [&'static str];
    /// The row from its cells, each checked against what its column holds.
    fn from_cells(cells: &Cells) -> CellResult<Self>;
}

/// Why a row's cells do not make a row.
#[derive(Debug)]
pub(super) enum CellError {
    /// The header has no column of this name, which the row type reads.
    NoColumn(&'static str),
    /// The cell of the column does not hold what the column must; `message` says what it
    /// holds and what was expected.
    Bad {
        column: &'static str,
        message: String,
    },
}

/// The result of reading a row's cells.
pub(super) type CellResult<T> = std::result::Result<T, CellError>;

/// A refusal of the cell of `column`.
pub(super) fn bad(column: &'static str, message: impl Into<String>) -> CellError {
    CellError::Bad {
        column,
        message: message.into(),
    }
}

/// What a number read from a table must be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Expect {
    /// Any finite number (an offset, an angle, a position).
    Finite,
    /// A finite number ≥ 0 (a distance, a height, a shift, a lag).
    AtLeastZero,
    /// A finite number > 0 (a speed).
    AboveZero,
}

impl Expect {
    fn holds(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Expect::Finite => true,
                Expect::AtLeastZero => v >= 0.0,
                Expect::AboveZero => v > 0.0,
            }
    }

    fn what(self) -> &'static str {
        match self {
            Expect::Finite => "a finite number",
            Expect::AtLeastZero => "a finite number ≥ 0",
            Expect::AboveZero => "a finite number > 0",
        }
    }
}

/// One row of a table: its cells by column name.
pub(super) struct Cells<'a> {
    headers: &'a StringRecord,
    record: &'a StringRecord,
}

impl<'a> Cells<'a> {
    /// The cell of `column`, `None` where the table has no such column.
    fn get(&self, column: &str) -> Option<&'a str> {
        let i = self.headers.iter().position(|h| h == column)?;
        self.record.get(i)
    }

    /// The cell of `column`, which the table must have.
    fn cell(&self, column: &'static str) -> CellResult<&'a str> {
        self.get(column).ok_or(CellError::NoColumn(column))
    }

    /// The cell of `column`, `None` where the table has no such column or the cell is empty.
    fn optional(&self, column: &str) -> Option<&'a str> {
        self.get(column).filter(|t| !t.is_empty())
    }

    /// The number in the cell of `column`, which must be `expect`.
    pub fn number(&self, column: &'static str, expect: Expect) -> CellResult<f64> {
        parse_number(column, self.cell(column)?, expect)
    }

    /// The number in the cell of `column`, which must be `expect`; `None` where the table has
    /// no such column or the cell is empty.
    pub fn optional_number(&self, column: &'static str, expect: Expect) -> CellResult<Option<f64>> {
        self.optional(column)
            .map(|t| parse_number(column, t, expect))
            .transpose()
    }

    /// The 0/1 flag in the cell of `column`, as a boolean.
    pub fn flag(&self, column: &'static str) -> CellResult<bool> {
        match self.cell(column)? {
            "0" => Ok(false),
            "1" => Ok(true),
            "" => Err(bad(column, "the cell is empty: expected a 0/1 flag")),
            t => Err(bad(column, format!("`{t}` is not a 0/1 flag"))),
        }
    }

    /// The whole number 0 ..= 4294967295 in the cell of `column`.
    pub fn whole(&self, column: &'static str) -> CellResult<u32> {
        let t = self.cell(column)?;
        t.parse().map_err(|_| {
            bad(
                column,
                format!("`{t}` is not a whole number from 0 to {}", u32::MAX),
            )
        })
    }

    /// The text of the cell of `column`, which must not be empty.
    pub fn text(&self, column: &'static str) -> CellResult<&'a str> {
        let t = self.cell(column)?;
        if t.is_empty() {
            return Err(bad(column, "the cell is empty"));
        }
        Ok(t)
    }

    /// The name in the cell of `column`, as its closed set `T` (by `T`'s serde names).
    pub fn name<T: DeserializeOwned>(&self, column: &'static str) -> CellResult<T> {
        parse_name(column, self.cell(column)?)
    }

    /// The name in the cell of `column`, as its closed set `T`; `None` where the table has no
    /// such column or the cell is empty.
    pub fn optional_name<T: DeserializeOwned>(
        &self,
        column: &'static str,
    ) -> CellResult<Option<T>> {
        self.optional(column)
            .map(|t| parse_name(column, t))
            .transpose()
    }

    /// The row's case: the cells of `columns`, numbers to 6 decimals (the harness writes no
    /// more), so that two rows of the same case give the same text.
    fn case(&self, columns: &[&str]) -> String {
        let value = |c: &str| {
            let t = self.get(c).unwrap_or("");
            match t.parse::<f64>() {
                // + 0.0: −0 and 0 are one case.
                Ok(v) => ((v * 1e6).round() / 1e6 + 0.0).to_string(),
                Err(_) => t.to_string(),
            }
        };
        let parts: Vec<String> = columns
            .iter()
            .map(|c| format!("{c} {}", value(c)))
            .collect();
        parts.join(", ")
    }
}

fn parse_number(column: &'static str, t: &str, expect: Expect) -> CellResult<f64> {
    if t.is_empty() {
        return Err(bad(
            column,
            format!("the cell is empty: expected {}", expect.what()),
        ));
    }
    match t.parse::<f64>() {
        Ok(v) if expect.holds(v) => Ok(v),
        _ => Err(bad(column, format!("`{t}` is not {}", expect.what()))),
    }
}

fn parse_name<T: DeserializeOwned>(column: &'static str, t: &str) -> CellResult<T> {
    T::deserialize(StrDeserializer::<ValueError>::new(t)).map_err(|e| bad(column, e.to_string()))
}

/// Every row of the table `T::FILE` in `dir`, each checked (see the module's documentation).
pub(super) fn read_table<T: Row>(dir: &Path) -> Result<Vec<T>> {
    let path = dir.join(T::FILE);
    if !path.exists() {
        return Err(Error::MissingTable {
            path,
            written_by: T::WRITTEN_BY.to_string(),
        });
    }
    let mut rdr = csv::Reader::from_path(&path).map_err(|e| Error::decode(&path, e.to_string()))?;
    let headers = header(&path, &mut rdr)?;
    let family = headers.iter().position(|h| h == "family");
    let mut rows = Vec::new();
    let mut cases: HashMap<String, usize> = HashMap::new();
    for (i, record) in rdr.records().enumerate() {
        let row = i + 2;
        let record = record.map_err(|e| Error::table_row(&path, row, record_message(&e)))?;
        if record == headers {
            let message = "the header again (two tables in one file?): expected one header, then one row per case";
            return Err(Error::table_row(&path, row, message));
        }
        if let Some(f) = family.map(|c| &record[c]).filter(|f| *f != T::FAMILY) {
            let message = format!(
                "column family: `{f}` where this table holds `{}`",
                T::FAMILY
            );
            return Err(Error::table_row(&path, row, message));
        }
        let cells = Cells {
            headers: &headers,
            record: &record,
        };
        rows.push(T::from_cells(&cells).map_err(|e| cell_error(&path, row, e))?);
        let case = cells.case(T::CASE);
        if let Some(first) = cases.get(&case) {
            let message =
                format!("the case of row {first} again ({case}): expected each case once");
            return Err(Error::table_row(&path, row, message));
        }
        cases.insert(case, row);
    }
    if rows.is_empty() {
        return Err(Error::decode(
            &path,
            "it holds a header and no row: expected one row per case",
        ));
    }
    Ok(rows)
}

/// The header of the table at `path`: there, and each column once.
fn header(path: &Path, rdr: &mut csv::Reader<std::fs::File>) -> Result<StringRecord> {
    let headers = rdr
        .headers()
        .map_err(|e| Error::table_row(path, 1, record_message(&e)))?
        .clone();
    if headers.iter().all(str::is_empty) {
        return Err(Error::decode(
            path,
            "the file is empty: expected the harness's header, then one row per case",
        ));
    }
    for (i, h) in headers.iter().enumerate() {
        if let Some(j) = headers.iter().skip(i + 1).position(|o| o == h) {
            let message = format!(
                "the header names column `{h}` twice (columns {} and {}): expected each column once",
                i + 1,
                i + j + 2
            );
            return Err(Error::table_row(path, 1, message));
        }
    }
    Ok(headers)
}

/// A refusal of row `row` of the table at `path` for `e`; a column the header lacks is a
/// refusal of the header (row 1).
fn cell_error(path: &Path, row: usize, e: CellError) -> Error {
    match e {
        CellError::NoColumn(column) => Error::table_row(
            path,
            1,
            format!("the header has no column `{column}`, which ulag reads"),
        ),
        CellError::Bad { column, message } => {
            Error::table_row(path, row, format!("column {column}: {message}"))
        }
    }
}

/// A record that the CSV reader refuses, in a user's words.
fn record_message(e: &csv::Error) -> String {
    match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => format!("it has {len} cells where the header has {expected_len} columns"),
        csv::ErrorKind::Utf8 { .. } => "it is not valid UTF-8 text".to_string(),
        _ => e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A table of offsets and pushes, with the harness's descent table's columns.
    #[derive(Debug)]
    struct Push {
        push_m: f64,
    }

    const DESCENT_CSV: &str = "descent.csv";

    impl Row for Push {
        const FILE: &'static str = DESCENT_CSV;
        const FAMILY: &'static str = "descent";
        const WRITTEN_BY: &'static str = "the test writes it";
        const CASE: &'static [&'static str] = &["dx_m", "dy_m", "yaw_deg"];

        fn from_cells(c: &Cells) -> CellResult<Self> {
            for column in ["dx_m", "dy_m", "yaw_deg"] {
                c.number(column, Expect::Finite)?;
            }
            Ok(Push {
                push_m: c.number("push_m", Expect::AtLeastZero)?,
            })
        }
    }

    const HEADER: &str = "family,split,dx_m,dy_m,yaw_deg,outcome,push_m\n";
    const ROW: &str = "descent,fit,0,0,0,clear,0\n";

    /// `text` as the descent table of a fresh directory, read back.
    fn read(text: &str) -> Result<Vec<Push>> {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(DESCENT_CSV), text).unwrap();
        read_table(dir.path())
    }

    /// The message of the refusal of `text` as the descent table, of row `row` (`None`: of
    /// the whole file).
    fn refusal(text: &str, row: Option<usize>) -> String {
        let e = read(text).unwrap_err();
        match row {
            Some(n) => assert!(
                matches!(&e, Error::TableRow { row, .. } if *row == n),
                "{e:?}"
            ),
            None => assert!(matches!(&e, Error::Decode { .. }), "{e:?}"),
        }
        let text = e.to_string();
        assert!(text.contains(DESCENT_CSV), "{text}");
        text
    }

    #[test]
    fn an_empty_or_header_only_table_is_refused() {
        for empty in ["", "\n"] {
            assert!(refusal(empty, None).contains("the file is empty"));
        }
        assert!(refusal(HEADER, None).contains("a header and no row"));
        let rows = read(&format!("{HEADER}{ROW}descent,held_out,0,0,15,clear,0.5\n")).unwrap();
        let pushes: Vec<f64> = rows.iter().map(|r| r.push_m).collect();
        assert_eq!(pushes, [0.0, 0.5]);
    }

    #[test]
    fn a_case_given_twice_is_refused_naming_both_rows() {
        // The same case to 6 decimals, −0 as 0: a duplicate.
        let e = refusal(
            &format!("{HEADER}{ROW}descent,held_out,0,0.01,15,clear,0\ndescent,fit,-0.0000001,0,0.0,clear,0\n"),
            Some(4),
        );
        assert!(
            e.contains("the case of row 2 again (dx_m 0, dy_m 0, yaw_deg 0)"),
            "{e}"
        );
        let e = refusal(&format!("{HEADER}{ROW}{HEADER}{ROW}"), Some(3));
        assert!(e.contains("the header again"), "{e}");
    }

    #[test]
    fn a_header_or_row_that_does_not_fit_is_refused() {
        let e = refusal(&format!("{}{ROW}", HEADER.replace("dy_m", "dx_m")), Some(1));
        assert!(e.contains("column `dx_m` twice (columns 3 and 4)"), "{e}");
        let e = refusal(
            &format!("{}{ROW}", HEADER.replace("dy_m", "dyy_m")),
            Some(1),
        );
        assert!(e.contains("the header has no column `dy_m`"), "{e}");
        let e = refusal(
            &format!("{HEADER}{ROW}descent,fit,0,0.01,0,clear\n"),
            Some(3),
        );
        assert!(
            e.contains("it has 6 cells where the header has 7 columns"),
            "{e}"
        );
        let e = refusal(&format!("{HEADER}sweep,fit,0,0,0,clear,0\n"), Some(2));
        assert!(
            e.contains("column family: `sweep` where this table holds `descent`"),
            "{e}"
        );
    }
}

//! The report files of a run directory: writing every summary ([`crate::experiment::report`])
//! and, where the library is built with the `figures` feature, every figure of its rows; and
//! removing exactly those files.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::experiment::report::{
    self, summarize, summary_markdown, write_paired_csv, write_summary_csv, Summary,
};
use crate::pipeline::EpisodeRecord;

/// The summary files [`write_report`] writes into a run directory.
pub const SUMMARY_FILES: [&str; 3] = ["summary.csv", "summary.md", "paired.csv"];
/// The folder of the figures, and the files [`write_report`] writes into it.
pub const FIGURES_DIR: &str = "figures";
pub const FIGURE_FILES: [&str; 8] = [
    "fig2_success_heatmap.png",
    "fig2_success_heatmap.svg",
    "fig3_latency.png",
    "fig3_latency.svg",
    "success_vs_shift.png",
    "success_vs_shift.svg",
    "failure_breakdown.png",
    "failure_breakdown.svg",
];
/// The figures [`write_report`] writes into [`FIGURES_DIR`] besides [`FIGURE_FILES`] where the
/// run has stream rows (and removes where it has none, so that none is left from other rows):
/// success against the mean frame age, and the realised latencies beside the requested ones.
pub const STREAM_FIGURE_FILES: [&str; 4] = [
    "fig_stream_age.png",
    "fig_stream_age.svg",
    "fig_stream_latency.png",
    "fig_stream_latency.svg",
];
/// The figures [`write_report`] writes into [`FIGURES_DIR`] besides the others where a cube
/// moves in some row (a conveyor speed above 0; removed where none moves): success over belt
/// speed × mean frame age, and the contact offset against v · age.
pub const CONVEYOR_FIGURE_FILES: [&str; 4] = [
    "fig_conveyor_success.png",
    "fig_conveyor_success.svg",
    "fig_conveyor_lag.png",
    "fig_conveyor_lag.svg",
];

/// Whether [`write_report`] drew the figures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Figures {
    /// Every file of [`FIGURE_FILES`] was written into [`FIGURES_DIR`], of
    /// [`STREAM_FIGURE_FILES`] where the run has stream rows, and of
    /// [`CONVEYOR_FIGURE_FILES`] where a cube moves in some row.
    Drawn,
    /// None was: the library was built without its `figures` feature (which draws them with
    /// plotters). The summaries were written all the same.
    NotBuilt,
}

/// What [`write_report`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The summaries, as written to [`SUMMARY_FILES`].
    pub summary: Summary,
    pub figures: Figures,
}

/// The paths of every file [`write_report`] writes into `dir`: the summaries, then the
/// figures (those of a stream and of a conveyor too).
pub fn output_paths(dir: &Path) -> Vec<PathBuf> {
    let figs = dir.join(FIGURES_DIR);
    SUMMARY_FILES
        .iter()
        .map(|f| dir.join(f))
        .chain(FIGURE_FILES.iter().map(|f| figs.join(f)))
        .chain(STREAM_FIGURE_FILES.iter().map(|f| figs.join(f)))
        .chain(CONVEYOR_FIGURE_FILES.iter().map(|f| figs.join(f)))
        .collect()
}

/// Refuse to write the report into `dir` over a file ulag did not write
/// ([`Error::ForeignOutput`]): a path of [`output_paths`] that holds something other than a
/// file, or a file whose content is not one a report writes (a user's own `summary.md`).
/// Missing outputs, and outputs an earlier report wrote, are fine.
pub fn check_outputs_are_ulags(dir: &Path) -> Result<()> {
    for p in output_paths(dir) {
        let Ok(meta) = std::fs::symlink_metadata(&p) else {
            continue;
        };
        let ours = meta.is_file() && {
            let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
            written_by_ulag(&p, &bytes)
        };
        if !ours {
            return Err(Error::ForeignOutput {
                path: p,
                is_file: meta.is_file(),
            });
        }
    }
    Ok(())
}

/// Whether a run has a stream row and whether a cube moves in it: the four headers a summary
/// may have.
const AXES_PRESENT: [(bool, bool); 4] =
    [(false, false), (true, false), (false, true), (true, true)];

/// Whether `bytes` are what a report writes at `path`: a summary's first line, of a run on
/// demand or with a stream, still or moving (or an empty `paired.csv`, or one without `p_holm`, as earlier
/// versions wrote), or a figure as plotters draws it (an SVG of its header, a PNG of 8-bit
/// RGB with no chunk but image data).
fn written_by_ulag(path: &Path, bytes: &[u8]) -> bool {
    let starts =
        |line: &str| bytes.starts_with(line.as_bytes()) && bytes.get(line.len()) == Some(&b'\n');
    match path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default()
    {
        "summary.csv" => AXES_PRESENT
            .iter()
            .any(|&(stream, moving)| starts(&report::summary_columns(stream, moving).join(","))),
        "paired.csv" => {
            bytes.is_empty()
                || starts(&report::PAIRED_COLUMNS_BEFORE_HOLM.join(","))
                || AXES_PRESENT.iter().any(|&(stream, moving)| {
                    starts(&report::paired_columns(stream, moving).join(","))
                })
        }
        "summary.md" => starts(report::SUMMARY_MD_TITLE),
        n if n.ends_with(".svg") => bytes.starts_with(b"<svg width=\""),
        _ => is_plotters_png(bytes),
    }
}

/// Whether `bytes` are a PNG as plotters writes one: 8-bit RGB, and no chunk but IHDR, IDAT
/// and IEND (image editors and screenshots add others: pHYs, sRGB, tEXt, …).
fn is_plotters_png(bytes: &[u8]) -> bool {
    const SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
    let Some(mut rest) = bytes.strip_prefix(SIGNATURE) else {
        return false;
    };
    // IHDR: width, height, bit depth 8, colour type 2 (RGB).
    if rest.get(4..8) != Some(b"IHDR") || rest.get(16..18) != Some(&[8, 2]) {
        return false;
    }
    while rest.len() >= 12 {
        let len = u32::from_be_bytes([rest[0], rest[1], rest[2], rest[3]]) as usize;
        if !matches!(&rest[4..8], b"IHDR" | b"IDAT" | b"IEND") {
            return false;
        }
        rest = rest.get(12 + len..).unwrap_or_default();
    }
    rest.is_empty()
}

/// Remove a previous report's files from `dir`: the summaries and the figure files ulag
/// writes, the temporary files of any write a kill interrupted ([`crate::io::AtomicFile`]),
/// and `figures/` itself only if that leaves it empty. A user's other files stay.
pub fn remove_outputs(dir: &Path) -> Result<()> {
    let figs = dir.join(FIGURES_DIR);
    for out in output_paths(dir) {
        for p in [crate::io::temporary_path(&out), out] {
            if p.is_file() {
                std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
            }
        }
    }
    let empty = std::fs::read_dir(&figs).is_ok_and(|mut d| d.next().is_none());
    if empty {
        std::fs::remove_dir(&figs).map_err(|e| Error::io(&figs, e))?;
    }
    Ok(())
}

/// Write every summary of `rows` into `dir`, and every figure where the library draws them
/// (see [`Figures`]). Each file is written atomically ([`crate::io::AtomicFile`]): on an
/// error (a full disk) the file being written keeps its old content, no temporary file is
/// left, and the error names that file and says why.
pub fn write_report(dir: &Path, rows: &[EpisodeRecord]) -> Result<Report> {
    let summary = summarize(rows);
    write_summary_csv(&dir.join("summary.csv"), &summary)?;
    write_paired_csv(&dir.join("paired.csv"), &summary)?;
    let md = dir.join("summary.md");
    crate::io::write_atomic(&md, summary_markdown(&summary).as_bytes())?;
    let figures = draw_figures(dir, rows, &summary)?;
    Ok(Report { summary, figures })
}

/// Draw every figure of `rows` into `dir/figures`; without stream rows, remove the stream
/// figures an earlier report left there, and without a moving cube the conveyor's.
#[cfg(feature = "figures")]
fn draw_figures(dir: &Path, rows: &[EpisodeRecord], s: &Summary) -> Result<Figures> {
    let figs = dir.join(FIGURES_DIR);
    std::fs::create_dir_all(&figs).map_err(|e| Error::io(&figs, e))?;
    crate::experiment::figures::write_all(&figs, rows, s)?;
    let stale = [
        (!s.axes.stream, &STREAM_FIGURE_FILES),
        (!s.axes.moving, &CONVEYOR_FIGURE_FILES),
    ];
    for (_, files) in stale.into_iter().filter(|(gone, _)| *gone) {
        for p in files.iter().map(|f| figs.join(f)) {
            if p.is_file() {
                std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
            }
        }
    }
    Ok(Figures::Drawn)
}

/// Built without the `figures` feature: no figure is drawn.
#[cfg(not(feature = "figures"))]
fn draw_figures(_dir: &Path, _rows: &[EpisodeRecord], _s: &Summary) -> Result<Figures> {
    Ok(Figures::NotBuilt)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stream run's rows, the cube on a 5 cm/s belt in odd seeds: every output of
    /// [`output_paths`] is written of them.
    fn rows() -> Vec<EpisodeRecord> {
        let mut rows = crate::experiment::report::tests::stream_rows();
        for r in rows.iter_mut().filter(|r| r.seed % 2 == 1) {
            r.speed_cm_s = 5.0;
            r.contact_offset_mm = Some(2.0 + r.seed as f64);
        }
        rows
    }

    /// The stream figures are drawn where the run has stream rows, also for an `empirical:`
    /// spec whose file is gone (its density left out), and the conveyor's where a cube moves;
    /// both are removed by the report of a still run without stream rows.
    #[cfg(feature = "figures")]
    #[test]
    fn stream_and_conveyor_figures_come_and_go_with_their_rows() {
        use crate::experiment::report::tests::row;
        let t = tempfile::tempdir().unwrap();
        let dir = t.path();
        let mut stream = rows();
        stream[0].latency = Some("empirical:/nonexistent/latencies.csv".into());
        let figs = dir.join(FIGURES_DIR);
        assert_eq!(write_report(dir, &stream).unwrap().figures, Figures::Drawn);
        let drawn = FIGURE_FILES.iter().chain(&STREAM_FIGURE_FILES);
        for f in drawn.chain(&CONVEYOR_FIGURE_FILES) {
            assert!(figs.join(f).is_file(), "{f}");
        }
        let svg = std::fs::read_to_string(figs.join("fig_stream_latency.svg")).unwrap();
        assert!(
            svg.contains("requested density not drawn"),
            "the missing file is noted"
        );
        assert!(svg.contains("lognormal:100:0.5") && svg.contains("mean frame age"));
        let on_demand: Vec<EpisodeRecord> = (0..3)
            .map(|seed| row(crate::retarget::Mode::UarPf, 2.0, 100.0, seed, true))
            .collect();
        write_report(dir, &on_demand).unwrap();
        for f in FIGURE_FILES {
            assert!(figs.join(f).is_file(), "{f}");
        }
        for f in STREAM_FIGURE_FILES.iter().chain(&CONVEYOR_FIGURE_FILES) {
            assert!(!figs.join(f).exists(), "{f} left from the stream rows");
        }
    }

    /// A full disk while any one output is written (its temporary file is /dev/full, which
    /// fails every write with ENOSPC): the error names that output and says why in the
    /// system's words, its old content stays, and no temporary file is left.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_full_disk_leaves_every_output_whole_and_no_temporary_file() {
        let t = tempfile::tempdir().unwrap();
        let dir = t.path();
        std::fs::create_dir(dir.join(FIGURES_DIR)).unwrap();
        let drawn = write_report(dir, &rows()).unwrap().figures == Figures::Drawn;
        for out in output_paths(dir)
            .into_iter()
            .filter(|p| drawn || p.parent() == Some(dir))
        {
            std::fs::write(&out, "old").unwrap();
            let tmp = crate::io::temporary_path(&out);
            std::os::unix::fs::symlink("/dev/full", &tmp).unwrap();
            let e = write_report(dir, &rows()).unwrap_err().to_string();
            let want = format!("{}: No space left on device (os error 28)", out.display());
            assert_eq!(e, want);
            assert_eq!(
                std::fs::read_to_string(&out).unwrap(),
                "old",
                "{}",
                out.display()
            );
            assert!(
                std::fs::symlink_metadata(&tmp).is_err(),
                "{} left",
                tmp.display()
            );
        }
    }
}

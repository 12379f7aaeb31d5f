//! The grid through the library alone (no command line): its refusals are errors a caller
//! can match, in the library's words (GridSpec fields, GridOptions options, never a flag);
//! a run tells its progress; a report says whether it drew the figures; episodes are keyed
//! in whole µm and µs exactly as their rows are written.

use std::path::Path;

use ulag::backend::CpuBackend;
use ulag::error::{GridField, GridSize};
use ulag::experiment::grid::{
    merge, run_grid, run_grid_with, GridOptions, GridSpec, Progress, Shard,
};
use ulag::experiment::key::EpisodeKey;
use ulag::experiment::outputs::{self, Figures};
use ulag::experiment::run_dir::{self, RunStatus};
use ulag::{Config, Error, Mode, Model};

fn model() -> Model {
    Model::new(Config::default()).unwrap()
}

/// 2 modes × 2 shifts × 1 lag × 2 seeds: 8 episodes.
fn small() -> GridSpec {
    GridSpec {
        modes: vec![Mode::None, Mode::Nearest],
        shifts_cm: vec![0.0, 4.0],
        lags_ms: vec![100.0],
        seeds: 2,
        seed_base: 0,
        ..GridSpec::paper()
    }
}

/// The error of running `grid` into a new directory in `t`, which must not have been created.
fn refusal(t: &Path, grid: &GridSpec) -> Error {
    let out = t.join("never");
    let e = run_grid(
        &model(),
        &CpuBackend,
        grid,
        &GridOptions::new(&out, &CpuBackend),
    )
    .expect_err("the grid ran");
    assert!(!out.exists(), "{e}: the refused grid created its directory");
    e
}

fn speaks_the_library(e: &Error) {
    let msg = e.to_string();
    assert!(!msg.contains("--"), "a library error names a flag: {msg}");
}

#[test]
fn grid_refusals_are_variants_naming_gridspec_fields() {
    let t = tempfile::tempdir().unwrap();
    let with = |f: &dyn Fn(&mut GridSpec)| {
        let mut g = small();
        f(&mut g);
        refusal(t.path(), &g)
    };
    let e = with(&|g| g.seeds = 0);
    assert!(matches!(e, Error::EmptyGrid), "{e}");
    speaks_the_library(&e);
    let e = with(&|g| g.shifts_cm = vec![0.0, 2.0, 2.0]);
    assert!(
        matches!(&e, Error::RepeatedGridValue { field: GridField::ShiftsCm, value } if value == "2"),
        "{e}"
    );
    assert_eq!(
        e.to_string(),
        "shifts_cm: 2 is given twice; give each shift once"
    );
    let e = with(&|g| g.lags_ms = vec![0.0, 33.3333]);
    assert!(
        matches!(e, Error::GridValueNotWhole { field: GridField::LagsMs, value } if value == 33.3333),
        "{e}"
    );
    speaks_the_library(&e);
    let e = with(&|g| g.seeds = u32::MAX);
    assert!(
        matches!(
            e,
            Error::TooManyEpisodes {
                size: GridSize {
                    seeds: u32::MAX,
                    ..
                },
                ..
            }
        ),
        "{e}"
    );
    speaks_the_library(&e);
    let e = with(&|g| g.shifts_cm = vec![0.0, 30.0]);
    let Error::BadGridCell {
        field,
        value,
        cause,
    } = &e
    else {
        panic!("{e}");
    };
    assert_eq!((*field, *value), (GridField::ShiftsCm, 30.0));
    assert!(matches!(**cause, Error::OutOfRange { .. }), "{cause}");
    assert!(e.to_string().starts_with("shifts_cm holds 30: "), "{e}");
    // A shard past the last episode is no refusal: it plans none.
    let past_the_end = Shard {
        index: 9,
        count: 10,
    };
    assert!(small().plan(Some(past_the_end)).unwrap().is_empty());
    speaks_the_library(&e);
}

#[test]
fn run_directory_refusals_are_variants_naming_gridoptions() {
    let t = tempfile::tempdir().unwrap();
    let (m, dir) = (model(), t.path().join("run"));
    run_grid(
        &m,
        &CpuBackend,
        &small(),
        &GridOptions::new(&dir, &CpuBackend),
    )
    .unwrap();
    let e = run_grid(
        &m,
        &CpuBackend,
        &small(),
        &GridOptions::new(&dir, &CpuBackend),
    )
    .unwrap_err();
    assert!(
        matches!(&e, Error::RunExists { dir: d, run: Some(r) } if *d == dir && r == "a complete run of 8 episodes"),
        "{e}"
    );
    assert!(e.to_string().contains("GridOptions::resume"), "{e}");
    speaks_the_library(&e);
    let mut resume = GridOptions::new(&dir, &CpuBackend);
    resume.resume = true;
    let other = GridSpec {
        seeds: 3,
        ..small()
    };
    let e = run_grid(&m, &CpuBackend, &other, &resume).unwrap_err();
    assert!(matches!(e, Error::ResumeMismatch { .. }), "{e}");
    speaks_the_library(&e);
    let e = merge(&[], &t.path().join("merged")).unwrap_err();
    assert!(matches!(e, Error::NoShards), "{e}");
    // A shard left running does not merge; the error says how to finish it, in library words.
    let shard = t.path().join("shard");
    let mut opts = GridOptions::new(&shard, &CpuBackend);
    opts.shard = Some(Shard { index: 0, count: 2 });
    run_grid(&m, &CpuBackend, &small(), &opts).unwrap();
    let mut info = run_dir::read_info(&shard).unwrap();
    info.status = RunStatus::Running;
    run_dir::write_info(&shard, &info).unwrap();
    let e = merge(&[shard], &t.path().join("merged")).unwrap_err();
    assert!(
        matches!(&e, Error::ShardIncomplete { status, .. } if status == "running"),
        "{e}"
    );
    speaks_the_library(&e);
}

/// Every call it was told, in order.
#[derive(Default)]
struct Recorded {
    told: Vec<(u64, u64)>,
    finished: usize,
}

impl Progress for Recorded {
    fn episodes(&mut self, done: u64, total: u64) {
        self.told.push((done, total));
    }
    fn finished(&mut self) {
        self.finished += 1;
    }
}

#[test]
fn a_run_tells_its_progress_from_none_to_every_episode() {
    let t = tempfile::tempdir().unwrap();
    let mut opts = GridOptions::new(t.path().join("run"), &CpuBackend);
    opts.batch_size = 3;
    let mut p = Recorded::default();
    let run = run_grid_with(&model(), &CpuBackend, &small(), &opts, &mut p).unwrap();
    assert_eq!(run.ran_now, 8);
    assert_eq!(p.told.first(), Some(&(0, 8)));
    assert_eq!(p.told.last(), Some(&(8, 8)));
    assert!(
        p.told.windows(2).all(|w| w[0].0 <= w[1].0 && w[1].1 == 8),
        "{:?}",
        p.told
    );
    assert!(
        p.told.len() >= 4,
        "told only {:?}: not as batches finish",
        p.told
    );
    assert_eq!(p.finished, 1);
}

#[test]
fn a_report_says_whether_it_drew_the_figures() {
    let t = tempfile::tempdir().unwrap();
    let run = run_grid(
        &model(),
        &CpuBackend,
        &small(),
        &GridOptions::new(t.path().join("run"), &CpuBackend),
    )
    .unwrap();
    let report = outputs::write_report(&run.dir, &run.rows).unwrap();
    for f in outputs::SUMMARY_FILES {
        assert!(run.dir.join(f).is_file(), "{f}");
    }
    assert_eq!(report.summary.modes, [Mode::None, Mode::Nearest]);
    let figures = run.dir.join(outputs::FIGURES_DIR);
    if cfg!(feature = "figures") {
        assert_eq!(report.figures, Figures::Drawn);
        for f in outputs::FIGURE_FILES {
            assert!(figures.join(f).is_file(), "{f}");
        }
    } else {
        assert_eq!(report.figures, Figures::NotBuilt);
        assert!(!figures.exists());
    }
}

#[test]
fn episodes_are_keyed_as_their_rows_are_written() {
    let t = tempfile::tempdir().unwrap();
    // Shifts and lags with decimals, one computed in floating point (0.1 + 0.2 plans the
    // row of 0.3 cm): every row read back has the key of its planned episode.
    let grid = GridSpec {
        modes: vec![Mode::None],
        shifts_cm: vec![0.1 + 0.2, 2.5001],
        lags_ms: vec![0.001, 33.333],
        seeds: 2,
        seed_base: 0,
        ..GridSpec::paper()
    };
    let run = run_grid(
        &model(),
        &CpuBackend,
        &grid,
        &GridOptions::new(t.path().join("run"), &CpuBackend),
    )
    .unwrap();
    let (rows, cut) = run_dir::read_rows(&run.dir.join(run_dir::EPISODES_CSV)).unwrap();
    assert!(!cut);
    let planned: Vec<EpisodeKey> = grid
        .plan(None)
        .unwrap()
        .iter()
        .map(|s| EpisodeKey::of_spec(s).unwrap())
        .collect();
    let read: Vec<EpisodeKey> = rows
        .iter()
        .map(|r| EpisodeKey::of_row(r).unwrap())
        .collect();
    assert_eq!(read, planned);
    assert_eq!(
        (
            read[0].shift_um,
            read[0].lag_us,
            read[7].shift_um,
            read[7].lag_us
        ),
        (3_000, 1, 25_001, 33_333)
    );
    assert_eq!(
        read[0].to_string(),
        "mode=none shift_cm=0.3 lag_ms=0.001 seed=0"
    );
    // The run reads back as complete: report's check places every row.
    let checked = run_dir::read_checked(&run.dir).unwrap();
    assert_eq!(checked.placed.rows.len(), 8);
}

/// A [`Progress`] that asks the run to stop once `after` episodes have finished, and counts
/// how often it was asked.
struct StopAfter {
    after: u64,
    done: u64,
    asked: u64,
}

impl Progress for StopAfter {
    fn episodes(&mut self, done: u64, _total: u64) {
        self.done = done;
    }
    fn stop_requested(&mut self) -> bool {
        self.asked += 1;
        self.done >= self.after
    }
}

/// The rows of a run without the one measured (non-deterministic) column.
fn deterministic_rows(dir: &Path) -> Vec<ulag::EpisodeRecord> {
    let (rows, _) = run_dir::read_rows(&dir.join(run_dir::EPISODES_CSV)).unwrap();
    rows.into_iter()
        .map(|mut r| {
            r.retarget_compute_ms = 0.0;
            r
        })
        .collect()
}

#[test]
fn a_run_asked_to_stop_stops_within_a_tick_keeps_its_rows_and_resumes_to_the_clean_rows() {
    let t = tempfile::tempdir().unwrap();
    let clean = run_grid(
        &model(),
        &CpuBackend,
        &small(),
        &GridOptions::new(t.path().join("clean"), &CpuBackend),
    )
    .unwrap();
    let out = t.path().join("stopped");
    let mut opts = GridOptions::new(&out, &CpuBackend);
    opts.batch_size = 8;
    let mut stop = StopAfter {
        after: 1,
        done: 0,
        asked: 0,
    };
    let e = run_grid_with(&model(), &CpuBackend, &small(), &opts, &mut stop).unwrap_err();
    let Error::Interrupted { csv, done, total } = &e else {
        panic!("{e}");
    };
    // One batch of all 8 episodes: asked at the end of every tick, and stopped at the end of
    // the first tick in which an episode finished (that of the shortest episode), before the
    // batch ran to its end.
    assert_eq!(*total, 8);
    assert!((1..8).contains(done), "{e}");
    let shortest = clean.rows.iter().map(|r| r.ticks).min().unwrap();
    assert_eq!(stop.asked, u64::from(shortest));
    assert_eq!(*csv, out.join(run_dir::EPISODES_CSV));
    assert_eq!(deterministic_rows(&out).len() as u64, *done);
    assert_eq!(run_dir::read_info(&out).unwrap().status, RunStatus::Running);
    speaks_the_library(&e);
    opts.resume = true;
    let resumed = run_grid(&model(), &CpuBackend, &small(), &opts).unwrap();
    assert_eq!(resumed.ran_now as u64, 8 - done);
    assert_eq!(deterministic_rows(&out), deterministic_rows(&clean.dir));
}

#[test]
fn a_grid_reads_back_from_its_run_json_as_it_was_given() {
    // Shifts whose shortest decimal a fast float parser reads one ulp off: 0.0020000004999999998
    // cm is 20 µm (its row says 0.002) but one ulp up it is no whole number of µm, and
    // 2.0000000000000226 cm one ulp off is another grid.
    let g = GridSpec {
        modes: vec![Mode::None],
        shifts_cm: vec![0.0020000004999999998, 2.0000000000000226],
        lags_ms: vec![0.0],
        seeds: 1,
        seed_base: 0,
        ..GridSpec::paper()
    };
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("run");
    let opts = GridOptions::new(&dir, &CpuBackend);
    run_grid(&model(), &CpuBackend, &g, &opts).unwrap();
    let info = run_dir::read_info(&dir).unwrap();
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&info.grid.shifts_cm), bits(&g.shifts_cm));
    assert_eq!(run_dir::read_checked(&dir).unwrap().placed.rows.len(), 2);
    let resumed = GridOptions {
        resume: true,
        ..opts
    };
    let again = run_grid(&model(), &CpuBackend, &g, &resumed).unwrap();
    assert!(again.was_complete);
}

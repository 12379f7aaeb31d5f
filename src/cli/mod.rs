//! The `ulag` command line: one file per command; this module parses and dispatches, and
//! holds the `--quiet` switch every command's notes go through ([`note!`]).

use std::sync::atomic::{AtomicBool, Ordering};

/// Set by `--quiet`: the notes of a command that succeeds are not printed.
static QUIET: AtomicBool = AtomicBool::new(false);

/// Print nothing on stderr but errors from here on (`--quiet`).
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// Whether `--quiet` was given.
pub fn quiet() -> bool {
    QUIET.load(Ordering::Relaxed)
}

/// `eprintln!` a note (the backend chosen, what was written, a warning about the input),
/// unless `--quiet` was given. Errors are returned, never noted: they are printed all the same.
macro_rules! note {
    ($($arg:tt)*) => {
        if !$crate::cli::quiet() {
            eprintln!($($arg)*);
        }
    };
}

mod adapters;
mod args;
mod bench;
mod calibrate;
mod compare;
mod config;
mod episode;
mod errors;
mod grid;
mod icp;
mod replay;
mod report;

use anyhow::Result;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "ulag",
    version,
    about = "U-LAG Shift×Lag goal-retargeting benchmark (batched, CPU/GPU)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Print nothing on stderr unless the command fails: no progress bar, no note of the
    /// backend chosen or of what was written, no warning.
    #[arg(long, global = true)]
    quiet: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Print the full resolved configuration as TOML (the defaults without options).
    Config(config::ConfigCmd),
    /// Run one Shift×Lag episode and print its outcome.
    Episode(episode::EpisodeCmd),
    /// Run the Shift×Lag grid (default: the paper's full grid, all five modes, 7,500
    /// episodes) and write episodes.csv, summaries and figures into a run directory.
    Grid(grid::GridCmd),
    /// Compare two runs' episodes column by column (e.g. --backend gpu against cpu); exits
    /// non-zero if any column disagrees past the tolerance.
    Compare(compare::CompareCmd),
    /// Simulate episodes of a finished run again (on the CPU backend, from its run.json),
    /// check each against its row in episodes.csv, print the rows and write their traces,
    /// frame dumps and Rerun recordings.
    Replay(replay::ReplayCmd),
    /// Regenerate summary.csv, summary.md, paired.csv and figures/ from DIR/episodes.csv.
    Report(report::ReportCmd),
    /// Merge the shard runs DIR... into --out DIR (one grid and config, every episode once).
    Merge(report::MergeCmd),
    /// Measure speed (release build), per backend: `ulag bench` times single episodes and
    /// batches per mode; `ulag bench grid` runs the paper's cells with enough seeds for each
    /// of --sizes episodes as one batch of that many environments (in memory) and reports
    /// episodes/s; `ulag bench kernels` measures rays, particle updates and ICP
    /// correspondences per second at --sizes environments.
    Bench(bench::BenchCmd),
    /// Register SOURCE onto TARGET with the project's point-to-point ICP (Open3D semantics)
    /// and print one JSON object: transform (4x4 row-major), fitness, inlier_rmse,
    /// iterations, converged.
    Icp(icp::IcpCmd),
    /// Compare ulag's contact model with the PyBullet calibration tables (grasps at an offset,
    /// open descents, sweeps, stale closures; the Shift×Lag episode under oracle perception),
    /// case by case: outcome agreement and push errors per family and split.
    Calibrate(calibrate::CalibrateCmd),
    /// List the wgpu adapters this machine offers (honours WGPU_BACKEND).
    Adapters,
}

/// Parse the command line and run the command it names.
pub fn run() -> Result<()> {
    let cli = Cli::parse();
    set_quiet(cli.quiet);
    match cli.command {
        Command::Config(c) => c.run(),
        Command::Episode(c) => c.run(),
        Command::Grid(c) => c.run(),
        Command::Compare(c) => c.run(),
        Command::Replay(c) => c.run(),
        Command::Report(c) => c.run(),
        Command::Merge(c) => c.run(),
        Command::Bench(c) => c.run(),
        Command::Icp(c) => c.run(),
        Command::Calibrate(c) => c.run(),
        Command::Adapters => adapters::run(),
    }
}

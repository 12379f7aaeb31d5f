//! A retargeter of your own beside the built-in modes: `nearest-hover` is `nearest` with one
//! more centimetre of hover, run on a small Shift×Lag grid next to `nearest` and `uar-pf`
//! through the library, on the same paired episodes. It writes a run directory like
//! `ulag grid` does (rows, summaries, figures, `run.json`) and prints the per-mode table.
//!
//! ```sh
//! cargo run --release --example custom_retargeter            # into runs/custom-retargeter
//! cargo run --release --example custom_retargeter -- DIR     # into DIR
//! ```
//!
//! The run is resumed if DIR already holds it (interrupted or complete), so running the
//! example again completes or re-reports it; `ulag report`, `ulag compare` and `ulag merge`
//! read it like any other run.

use std::path::{Path, PathBuf};

use ulag::backend::CpuBackend;
use ulag::experiment::grid::{run_grid, GridOptions, GridOutcome, GridSpec};
use ulag::experiment::{outputs, report};
use ulag::retarget::{
    goals_at, Margins, Mode, Needs, RetargetDetail, RetargetInput, RetargetOutput, Retargeter,
};
use ulag::{Config, Model};

/// `nearest` with a higher pre-grasp: all three goals from the fresh pose proxy (paper eqs.
/// 2–4), δ_hover raised by `extra_hover_m` (m) above Table I's nominal offset.
pub struct HigherHover {
    pub extra_hover_m: f64,
}

impl Retargeter for HigherHover {
    fn needs(&self) -> Needs {
        // Neither the ICP registration nor a PF belief: the fresh proxy is enough.
        Needs {
            retargets: true,
            ..Needs::default()
        }
    }

    fn retarget(&self, cfg: &Config, input: &RetargetInput<'_>) -> Option<RetargetOutput> {
        let margins = Margins {
            hover: input.nominal.hover + self.extra_hover_m,
            ..input.nominal
        };
        let proxy = &input.fresh.proxy;
        Some(RetargetOutput {
            goals: goals_at(cfg, &proxy.center_v(), &margins),
            estimate: proxy.center,
            margins,
            detail: RetargetDetail::None,
        })
    }
}

/// The name the custom mode runs under.
pub const MODE: &str = "nearest-hover";

/// The default configuration with `nearest-hover` added.
pub fn model() -> ulag::Result<Model> {
    Model::new(Config::default())?.with_retargeter(
        MODE,
        HigherHover {
            extra_hover_m: 0.01,
        },
    )
}

/// The example's grid: `nearest`, `nearest-hover` and `uar-pf` × shifts {0, 4, 8} cm × lags
/// {0, 200, 400} ms × 10 seeds (270 episodes).
pub fn grid(model: &Model) -> ulag::Result<GridSpec> {
    Ok(GridSpec {
        modes: vec![Mode::Nearest, model.mode(MODE)?, Mode::UarPf],
        shifts_cm: vec![0.0, 4.0, 8.0],
        lags_ms: vec![0.0, 200.0, 400.0],
        seeds: 10,
        seed_base: 0,
        ..GridSpec::paper()
    })
}

/// Run (or resume) the example's grid into `out` and write its summaries and figures. The
/// outcome holds the directory's lock (no other process may write there) until dropped.
pub fn run(out: &Path) -> ulag::Result<(GridOutcome, report::Summary)> {
    let model = model()?;
    let grid = grid(&model)?;
    let backend = CpuBackend;
    let mut opts = GridOptions::new(out, &backend);
    opts.resume = true;
    let run = run_grid(&model, &backend, &grid, &opts)?;
    let summary = outputs::write_report(&run.dir, &run.rows)?.summary;
    Ok((run, summary))
}

fn main() -> ulag::Result<()> {
    let out = std::env::args_os()
        .nth(1)
        .map_or_else(|| PathBuf::from("runs/custom-retargeter"), PathBuf::from);
    let (run, summary) = run(&out)?;
    eprintln!(
        "{} episodes ({} run now) -> {}",
        run.rows.len(),
        run.ran_now,
        run.dir.display()
    );
    print!("{}", report::overall_table(&summary));
    Ok(())
}

//! Family e: the harness's Shift×Lag episodes under oracle perception, each run again through
//! ulag's pipeline (CPU backend) after checking that the row's draws (initial cube position,
//! shift direction) are ulag's own.

use std::path::Path;

use serde::Serialize;

use super::read::read_table;
use super::tables::{OracleRow, PyBulletOutcome, ORACLE_EPISODES_CSV};
use crate::backend::CpuBackend;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::pipeline::outcome::Outcome;
use crate::pipeline::{run_batch, EpisodeRecord, EpisodeSpec, Model, RunOptions};
use crate::retarget::Mode;

/// One Shift×Lag episode under oracle perception, in PyBullet and in ulag.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeComparison {
    pub mode: Mode,
    /// The episode's shift (cm) and injected lag (ms).
    pub shift_cm: f64,
    pub lag_ms: f64,
    pub seed: u32,
    pub pybullet_success: bool,
    pub ulag_success: bool,
    /// How the episode ended in the harness, and in ulag.
    pub pybullet_outcome: PyBulletOutcome,
    pub ulag_outcome: Outcome,
}

/// Family e: every episode of the harness's oracle table in `dir` (`none` and `nearest`, seed
/// base 0) run through ulag's pipeline (CPU backend) with oracle perception
/// ([`Config::with_oracle_perception`]) and `cfg`'s control and contact settings. The table
/// is read and checked first (a missing or empty one, a row that cannot be an episode or an
/// episode twice is an error naming it), and each row's episode is checked against the model
/// (a shift or lag it refuses is an error naming the row). The harness replays ulag's own draws
/// (initial cube position, shift direction); a row whose draws are not ulag's is an error
/// naming it.
pub fn compare_oracle_episodes(cfg: &Config, dir: &Path) -> Result<Vec<EpisodeComparison>> {
    let path = dir.join(ORACLE_EPISODES_CSV);
    let rows = read_table::<OracleRow>(dir)?;
    let specs: Vec<EpisodeSpec> = rows
        .iter()
        .map(|r| EpisodeSpec::new(r.mode.clone(), r.shift_cm, r.lag_ms, 0, r.seed))
        .collect();
    let records = oracle_records(cfg, &path, &specs)?;
    rows.into_iter()
        .zip(records)
        .enumerate()
        .map(|(i, (r, e))| compare_episode(&path, i + 2, r, &e))
        .collect()
}

/// ulag's rows of `specs`, one per row of the table at `path` (its data rows from line 2), run
/// through the pipeline (CPU backend) with oracle perception and `cfg`'s other settings; an
/// episode the model refuses is an error naming its row.
pub(super) fn oracle_records(
    cfg: &Config,
    path: &Path,
    specs: &[EpisodeSpec],
) -> Result<Vec<EpisodeRecord>> {
    let model = Model::new(cfg.clone().with_oracle_perception())?;
    for (i, s) in specs.iter().enumerate() {
        model
            .validate_spec(s)
            .map_err(|e| Error::table_row(path, i + 2, e))?;
    }
    let (outs, _) = run_batch(&model, &CpuBackend, specs, &RunOptions::default())?;
    Ok(outs.into_iter().map(|o| o.record).collect())
}

/// Row `row` of the table at `path` beside ulag's episode `e` of the same draws.
fn compare_episode(
    path: &Path,
    row: usize,
    r: OracleRow,
    e: &EpisodeRecord,
) -> Result<EpisodeComparison> {
    if !r.draws.are_of(e) {
        let message = format!(
            "its initial cube or shift direction is not ulag's draw for seed {} (seed base 0)",
            r.seed
        );
        return Err(Error::table_row(path, row, message));
    }
    Ok(EpisodeComparison {
        mode: r.mode,
        shift_cm: r.shift_cm,
        lag_ms: r.lag_ms,
        seed: r.seed,
        pybullet_success: r.pybullet.success,
        ulag_success: e.success,
        pybullet_outcome: r.pybullet.outcome,
        ulag_outcome: e.outcome,
    })
}

//! Family f: the harness's conveyor episodes (`nearest` and `uar-pf-cv` on a camera stream
//! and a belt, replayed in PyBullet from ulag's goals), each run again through ulag's pipeline
//! (CPU backend) under oracle perception after checking that the row's draws (initial cube
//! position, shift and conveyor directions) are ulag's own.

use std::path::Path;

use serde::Serialize;

use super::read::read_table;
use super::tables::{ConveyorRow, Draws, PyBulletOutcome, CONVEYOR_CSV};
use crate::config::Config;
use crate::error::{Error, Result};
use crate::pipeline::outcome::Outcome;
use crate::pipeline::{EpisodeRecord, EpisodeSpec};
use crate::retarget::Mode;
use crate::sim::conveyor::MotionParams;

/// One conveyor episode under oracle perception, in PyBullet and in ulag.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConveyorComparison {
    pub mode: Mode,
    /// The episode's shift (cm) and belt speed (cm/s).
    pub shift_cm: f64,
    pub speed_cm_s: f64,
    /// The camera stream's latency spec, in its canonical spelling (`fixed:66`).
    pub latency: String,
    pub seed: u32,
    pub pybullet_success: bool,
    pub ulag_success: bool,
    /// How the episode ended in the harness, and in ulag.
    pub pybullet_outcome: PyBulletOutcome,
    pub ulag_outcome: Outcome,
    /// How the ulag episode whose goals the harness replayed ended (the table's
    /// `ulag_outcome`): `ulag_outcome` where the table was made by this ulag and config.
    pub replayed_outcome: Outcome,
}

impl ConveyorComparison {
    /// Whether ulag ends the episode as the one whose goals the harness replayed did; where it
    /// does not, the table was made by another ulag or config, and PyBullet's side of the row
    /// is not the episode ulag ran.
    pub fn as_replayed(&self) -> bool {
        self.ulag_outcome == self.replayed_outcome
    }
}

/// Family f: every episode of the harness's conveyor table in `dir` (seed base 0) run through
/// ulag's pipeline (CPU backend) with oracle perception, the row's camera stream, belt speed
/// and travel, and `cfg`'s other settings. A missing table is no error (no episode: the family
/// is left out of the report); a row that cannot be an episode, an episode twice, an episode
/// the model refuses or draws that are not ulag's are errors naming the row.
pub fn compare_conveyor_episodes(cfg: &Config, dir: &Path) -> Result<Vec<ConveyorComparison>> {
    let path = dir.join(CONVEYOR_CSV);
    if !path.exists() {
        return Ok(Vec::new());
    }
    let rows = read_table::<ConveyorRow>(dir)?;
    let specs: Vec<EpisodeSpec> = rows
        .iter()
        .map(|r| {
            EpisodeSpec::new(r.mode.clone(), r.shift_cm, 0.0, 0, r.seed)
                .with_stream(r.stream.clone())
                .with_motion(MotionParams::new(r.speed_cm_s, r.travel_m))
        })
        .collect();
    let records = super::oracle::oracle_records(cfg, &path, &specs)?;
    rows.into_iter()
        .zip(records)
        .enumerate()
        .map(|(i, (r, e))| compare_episode(&path, i + 2, r, &e))
        .collect()
}

/// Row `row` of the table at `path` beside ulag's episode `e` of the same draws.
fn compare_episode(
    path: &Path,
    row: usize,
    r: ConveyorRow,
    e: &EpisodeRecord,
) -> Result<ConveyorComparison> {
    let same =
        r.draws.are_of(e) && Draws::near(e.conveyor_dir_rad.unwrap_or(0.0), r.conveyor_dir_rad);
    if !same {
        let message = format!(
            "its initial cube, shift or conveyor direction is not ulag's draw for seed {} (seed base 0)",
            r.seed
        );
        return Err(Error::table_row(path, row, message));
    }
    Ok(ConveyorComparison {
        mode: r.mode,
        shift_cm: r.shift_cm,
        speed_cm_s: r.speed_cm_s,
        latency: r.stream.latency.to_string(),
        seed: r.seed,
        pybullet_success: r.pybullet.success,
        ulag_success: e.success,
        pybullet_outcome: r.pybullet.outcome,
        ulag_outcome: e.outcome,
        replayed_outcome: r.replayed_outcome,
    })
}

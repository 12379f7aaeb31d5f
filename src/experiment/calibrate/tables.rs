//! The harness's tables as ulag reads them: one row type per table, holding the columns the
//! comparison uses, and what each of those columns must hold. The closed sets among them
//! (split, finger coupling, gripper command, sweep axis, outcomes, 0/1 flags, mode names) are
//! parsed once, here, into enums and booleans; a row whose cells do not hold what their
//! columns must, or whose cells contradict each other (a `fit` case at a yaw other than 0°, a
//! sweep whose line is not its lateral offset, a success flag against its outcome), is an
//! error naming the file, the row and the column.

use serde::{Deserialize, Serialize};

use super::primitives::DescentOutcome;
use super::read::{bad, CellResult, Cells, Expect, Row};
use crate::pipeline::outcome::Outcome;
use crate::pipeline::EpisodeRecord;
use crate::retarget::Mode;
use crate::sim::stream::{LatencySpec, StreamParams};

/// The harness's table of grasps at an offset (family a).
pub const GRASP_CSV: &str = "grasp.csv";
/// The harness's table of open descents (family b).
pub const DESCENT_CSV: &str = "descent.csv";
/// The harness's table of sideways sweeps (family c).
pub const SWEEP_CSV: &str = "sweep.csv";
/// The harness's table of premature closures and second tries (family d).
pub const STALE_CSV: &str = "stale_grasp.csv";
/// The harness's Shift×Lag episodes under oracle perception (family e).
pub const ORACLE_EPISODES_CSV: &str = "shift_lag_oracle.csv";
/// The harness's conveyor episodes replayed from ulag's goals (family f).
pub const CONVEYOR_CSV: &str = "conveyor.csv";

/// The harness's split of its cases: `fit` (yaw 0° of families a and b, what the contact model
/// was chosen from) or `held_out` (everything else).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Yaw 0° of families a and b.
    Fit,
    /// Every other case.
    HeldOut,
}

impl Split {
    /// The harness's name for the split.
    pub fn name(self) -> &'static str {
        match self {
            Split::Fit => "fit",
            Split::HeldOut => "held_out",
        }
    }
}

/// How the harness coupled the two fingers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(super) enum Fingers {
    /// Each finger driven on its own (panda-gym as is; ulag's gripper).
    Independent,
    /// The fingers geared to each other (the real Franka Hand).
    Coupled,
}

/// How the harness commanded the gripper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(super) enum Grip {
    /// The opening ramped at the gripper's speed (ulag's gripper).
    Ramp,
    /// panda-gym's full-rate command.
    Full,
}

/// The world axis a sweep moves along.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepAxis {
    /// Along +x: the sweep line's lateral offset is in y.
    X,
    /// Along +y: the sweep line's lateral offset is in x.
    Y,
}

/// How one of the harness's Shift×Lag episodes ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PyBulletOutcome {
    /// The released cube rests within the place tolerance of the place target.
    Success,
    /// The fingers closed on nothing.
    Miss,
    /// The cube was released, but not within the place tolerance.
    NotPlaced,
    /// The episode ran out of ticks.
    Timeout,
}

/// What writes the tables of families a–d, by family letter.
macro_rules! written_by_harness {
    ($family:literal) => {
        concat!(
            "`calibration/harness.py --out DIR --families ",
            $family,
            "` writes it (README, \"Fidelity\")"
        )
    };
}

/// The split of a case: fit where `fit_at_yaw_0` holds the cube's yaw of a family whose
/// yaw-0° cases are the fit ones (a and b) and that yaw is 0°, held out otherwise; a table
/// that says otherwise is refused.
fn split(cells: &Cells, fit_at_yaw_0: Option<f64>) -> CellResult<Split> {
    let split: Split = cells.name("split")?;
    let expected = match fit_at_yaw_0 {
        Some(0.0) => Split::Fit,
        _ => Split::HeldOut,
    };
    if split != expected {
        return Err(bad(
            "split",
            format!(
                "`{}` where the harness's split is `{}` (fit: the yaw-0° cases of families a and b; held_out: every other case)",
                split.name(),
                expected.name()
            ),
        ));
    }
    Ok(split)
}

/// A case of family a or b: its split (fit at yaw 0°), the EE offset `dx_m`, `dy_m` from the
/// cube centre (world x, y; m) and the cube's yaw `yaw_deg` (degrees).
fn fit_at_yaw_0(c: &Cells) -> CellResult<(Split, f64, f64, f64)> {
    let yaw_deg = c.number("yaw_deg", Expect::Finite)?;
    Ok((
        split(c, Some(yaw_deg))?,
        c.number("dx_m", Expect::Finite)?,
        c.number("dy_m", Expect::Finite)?,
        yaw_deg,
    ))
}

/// One row of the grasp table (family a), the columns compared. The protocol columns
/// (`fingers`, `grip`, `approach_m`) are optional: a table without them is of ulag's protocol.
#[derive(Debug, Clone)]
pub(super) struct GraspRow {
    pub split: Split,
    pub dx_m: f64,
    pub dy_m: f64,
    pub yaw_deg: f64,
    pub fingers: Option<Fingers>,
    pub grip: Option<Grip>,
    pub approach_m: Option<f64>,
    pub captured: bool,
}

impl Row for GraspRow {
    const FILE: &'static str = GRASP_CSV;
    const FAMILY: &'static str = "grasp";
    const WRITTEN_BY: &'static str = written_by_harness!("a");
    const CASE: &'static [&'static str] =
        &["fingers", "grip", "approach_m", "dx_m", "dy_m", "yaw_deg"];

    fn from_cells(c: &Cells) -> CellResult<Self> {
        let (split, dx_m, dy_m, yaw_deg) = fit_at_yaw_0(c)?;
        Ok(GraspRow {
            split,
            dx_m,
            dy_m,
            yaw_deg,
            fingers: c.optional_name("fingers")?,
            grip: c.optional_name("grip")?,
            approach_m: c.optional_number("approach_m", Expect::Finite)?,
            captured: c.flag("captured")?,
        })
    }
}

/// One row of the descent table (family b), the columns compared; a row without a push has
/// pushed the cube 0 m.
#[derive(Debug, Clone)]
pub(super) struct DescentRow {
    pub split: Split,
    pub dx_m: f64,
    pub dy_m: f64,
    pub yaw_deg: f64,
    pub outcome: DescentOutcome,
    pub push_m: Option<f64>,
}

impl Row for DescentRow {
    const FILE: &'static str = DESCENT_CSV;
    const FAMILY: &'static str = "descent";
    const WRITTEN_BY: &'static str = written_by_harness!("b");
    const CASE: &'static [&'static str] = &["dx_m", "dy_m", "yaw_deg"];

    fn from_cells(c: &Cells) -> CellResult<Self> {
        let (split, dx_m, dy_m, yaw_deg) = fit_at_yaw_0(c)?;
        Ok(DescentRow {
            split,
            dx_m,
            dy_m,
            yaw_deg,
            outcome: c.name("outcome")?,
            push_m: c.optional_number("push_m", Expect::AtLeastZero)?,
        })
    }
}

/// One row of the sweep table (family c), the columns compared: a sweep along +`axis`, from
/// `start` to `end` (world x, y; m) on the line at `lateral_m` from the cube centre.
#[derive(Debug, Clone)]
pub(super) struct SweepRow {
    pub split: Split,
    pub axis: SweepAxis,
    pub lateral_m: f64,
    pub tip_h_m: f64,
    pub speed_m_s: f64,
    pub start_x_m: f64,
    pub start_y_m: f64,
    pub end_x_m: f64,
    pub end_y_m: f64,
    pub push_m: f64,
}

impl Row for SweepRow {
    const FILE: &'static str = SWEEP_CSV;
    const FAMILY: &'static str = "sweep";
    const WRITTEN_BY: &'static str = written_by_harness!("c");
    const CASE: &'static [&'static str] = &["axis", "lateral_m", "tip_h_m", "speed_m_s"];

    fn from_cells(c: &Cells) -> CellResult<Self> {
        let row = SweepRow {
            split: split(c, None)?,
            axis: c.name("axis")?,
            lateral_m: c.number("lateral_m", Expect::Finite)?,
            tip_h_m: c.number("tip_h_m", Expect::AtLeastZero)?,
            speed_m_s: c.number("speed_m_s", Expect::AboveZero)?,
            start_x_m: c.number("start_x_m", Expect::Finite)?,
            start_y_m: c.number("start_y_m", Expect::Finite)?,
            end_x_m: c.number("end_x_m", Expect::Finite)?,
            end_y_m: c.number("end_y_m", Expect::Finite)?,
            push_m: c.number("push_m", Expect::AtLeastZero)?,
        };
        row.check_line()?;
        Ok(row)
    }
}

impl SweepRow {
    /// The sweep runs along +`axis` on the line `lateral_m` off the cube centre: the case's
    /// offset is the line that was swept.
    fn check_line(&self) -> CellResult<()> {
        let (along, across, columns) = match self.axis {
            SweepAxis::X => (
                [self.start_x_m, self.end_x_m],
                [self.start_y_m, self.end_y_m],
                ("start_x_m", "end_x_m", "start_y_m", "end_y_m"),
            ),
            SweepAxis::Y => (
                [self.start_y_m, self.end_y_m],
                [self.start_x_m, self.end_x_m],
                ("start_y_m", "end_y_m", "start_x_m", "end_x_m"),
            ),
        };
        let off = |v: f64| (v - self.lateral_m).abs() > 1e-9;
        if off(across[0]) || off(across[1]) {
            let message = format!(
                "{} and {} are {} and {} where the sweep's line is at lateral_m = {}",
                columns.2, columns.3, across[0], across[1], self.lateral_m
            );
            return Err(bad("lateral_m", message));
        }
        if along[1] <= along[0] {
            let message = format!(
                "{} = {} is not beyond {} = {}: a sweep runs along +{}",
                columns.1,
                along[1],
                columns.0,
                along[0],
                if self.axis == SweepAxis::X { "x" } else { "y" }
            );
            return Err(bad(columns.1, message));
        }
        Ok(())
    }
}

/// One row of the stale-grasp table (family d), the columns compared.
#[derive(Debug, Clone)]
pub(super) struct StaleRow {
    pub split: Split,
    pub fingers: Fingers,
    pub dx_m: f64,
    pub dy_m: f64,
    pub yaw_deg: f64,
    pub reopen_disp_m: f64,
    pub second_captured: bool,
}

impl Row for StaleRow {
    const FILE: &'static str = STALE_CSV;
    const FAMILY: &'static str = "stale_grasp";
    const WRITTEN_BY: &'static str = written_by_harness!("d");
    const CASE: &'static [&'static str] = &["fingers", "grip", "dx_m", "dy_m", "yaw_deg"];

    fn from_cells(c: &Cells) -> CellResult<Self> {
        Ok(StaleRow {
            split: split(c, None)?,
            fingers: c.name("fingers")?,
            dx_m: c.number("dx_m", Expect::Finite)?,
            dy_m: c.number("dy_m", Expect::Finite)?,
            yaw_deg: c.number("yaw_deg", Expect::Finite)?,
            reopen_disp_m: c.number("reopen_disp_m", Expect::AtLeastZero)?,
            second_captured: c.flag("second_captured")?,
        })
    }
}

/// One row of the oracle episode table (family e), the columns compared: an episode of
/// `none` or `nearest` (the modes the harness scripts), its draws and how it ended.
#[derive(Debug, Clone)]
pub(super) struct OracleRow {
    pub mode: Mode,
    pub shift_cm: f64,
    pub lag_ms: f64,
    pub seed: u32,
    pub draws: Draws,
    pub pybullet: PyBulletEnd,
}

impl Row for OracleRow {
    const FILE: &'static str = ORACLE_EPISODES_CSV;
    const FAMILY: &'static str = "shift_lag_oracle";
    const WRITTEN_BY: &'static str = "`ulag grid --profile oracle --modes none,nearest --seeds 20 --out RUN`, then `calibration/harness.py --out DIR --families e --episodes-from RUN/episodes.csv` write it (README, \"Fidelity\")";
    const CASE: &'static [&'static str] = &["mode", "shift_cm", "lag_ms", "seed"];

    fn from_cells(c: &Cells) -> CellResult<Self> {
        split(c, None)?;
        Ok(OracleRow {
            mode: scripted_mode(c.text("mode")?)?,
            shift_cm: c.number("shift_cm", Expect::AtLeastZero)?,
            lag_ms: c.number("lag_ms", Expect::AtLeastZero)?,
            seed: c.whole("seed")?,
            draws: Draws::from_cells(c)?,
            pybullet: PyBulletEnd::from_cells(c)?,
        })
    }
}

/// ulag's draws an episode row of families e and f replays (world frame): the initial cube
/// centre (m) and the shift's direction (rad).
#[derive(Debug, Clone)]
pub(super) struct Draws {
    pub cube_x0_m: f64,
    pub cube_y0_m: f64,
    pub shift_dir_rad: f64,
}

impl Draws {
    /// How far a row's draws may lie from ulag's and still be the same draw (m, rad): the
    /// tables write them to 6 decimals.
    const TOL: f64 = 1e-5;

    fn from_cells(c: &Cells) -> CellResult<Self> {
        Ok(Draws {
            cube_x0_m: c.number("cube_x0_m", Expect::Finite)?,
            cube_y0_m: c.number("cube_y0_m", Expect::Finite)?,
            shift_dir_rad: c.number("shift_dir_rad", Expect::Finite)?,
        })
    }

    /// Whether these are the draws of ulag's episode `e`.
    pub fn are_of(&self, e: &EpisodeRecord) -> bool {
        Self::near(e.cube_x0_m, self.cube_x0_m)
            && Self::near(e.cube_y0_m, self.cube_y0_m)
            && Self::near(e.shift_dir_rad, self.shift_dir_rad)
    }

    /// Whether two draws (m or rad) are the same within [`Draws::TOL`].
    pub fn near(a: f64, b: f64) -> bool {
        (a - b).abs() < Self::TOL
    }
}

/// How an episode ended in PyBullet (the columns `success`, `outcome`; the flag checked
/// against the outcome).
#[derive(Debug, Clone)]
pub(super) struct PyBulletEnd {
    pub success: bool,
    pub outcome: PyBulletOutcome,
}

impl PyBulletEnd {
    fn from_cells(c: &Cells) -> CellResult<Self> {
        let outcome: PyBulletOutcome = c.name("outcome")?;
        success_of(c, "success", "outcome", outcome == PyBulletOutcome::Success)?;
        Ok(PyBulletEnd {
            success: outcome == PyBulletOutcome::Success,
            outcome,
        })
    }
}

/// One row of the conveyor episode table (family f), the columns compared: an episode of
/// `nearest` or `uar-pf-cv` on a camera stream and a belt, its draws and how it ended.
#[derive(Debug, Clone)]
pub(super) struct ConveyorRow {
    pub mode: Mode,
    pub shift_cm: f64,
    /// Belt speed (cm/s) and travel (m).
    pub speed_cm_s: f64,
    pub travel_m: f64,
    pub seed: u32,
    pub stream: StreamParams,
    /// ulag's draws: the cube and shift's, and the belt's direction (world frame, rad).
    pub draws: Draws,
    pub conveyor_dir_rad: f64,
    /// How the ulag episode whose goals the harness replayed ended (`ulag_outcome`).
    pub replayed_outcome: Outcome,
    pub pybullet: PyBulletEnd,
}

impl Row for ConveyorRow {
    const FILE: &'static str = CONVEYOR_CSV;
    const FAMILY: &'static str = "conveyor";
    const WRITTEN_BY: &'static str = "`ulag grid --profile oracle --preset conveyor --modes nearest,uar-pf-cv --seeds 10 --out RUN` and `ulag replay RUN --limit 480 --trace RUN/traces`, then `calibration/harness.py --out DIR --families f --conveyor-from RUN` write it (README, \"Fidelity\")";
    const CASE: &'static [&'static str] = &[
        "mode",
        "shift_cm",
        "speed_cm_s",
        "seed",
        "period_ms",
        "latency",
        "updates",
        "drop_prob",
        "hold_prob",
    ];

    fn from_cells(c: &Cells) -> CellResult<Self> {
        split(c, None)?;
        let row = ConveyorRow {
            mode: conveyor_mode(c.text("mode")?)?,
            shift_cm: c.number("shift_cm", Expect::AtLeastZero)?,
            speed_cm_s: c.number("speed_cm_s", Expect::AtLeastZero)?,
            travel_m: c.number("travel_m", Expect::AtLeastZero)?,
            seed: c.whole("seed")?,
            stream: stream_cells(c)?,
            draws: Draws::from_cells(c)?,
            conveyor_dir_rad: c.number("conveyor_dir_rad", Expect::Finite)?,
            replayed_outcome: c.name("ulag_outcome")?,
            pybullet: PyBulletEnd::from_cells(c)?,
        };
        success_of(
            c,
            "ulag_success",
            "ulag_outcome",
            row.replayed_outcome == Outcome::Success,
        )?;
        c.flag("ulag_contact")?;
        Ok(row)
    }
}

/// Check that the 0/1 flag of the column `success` of a row is 1 exactly when the outcome in
/// the column `outcome` is a success (`is_success`).
fn success_of(
    c: &Cells,
    success: &'static str,
    outcome: &'static str,
    is_success: bool,
) -> CellResult<()> {
    let flag = c.flag(success)?;
    if flag != is_success {
        let message = format!(
            "{} where {outcome} is `{}`: {success} is 1 exactly when {outcome} is `success`",
            flag as u8,
            c.text(outcome)?
        );
        return Err(bad(success, message));
    }
    Ok(())
}

/// The camera stream of a row: period_ms, latency, updates, drop_prob, hold_prob.
fn stream_cells(c: &Cells) -> CellResult<StreamParams> {
    let latency = c.text("latency")?;
    let updates = c.text("updates")?;
    Ok(StreamParams {
        period_ms: c.number("period_ms", Expect::AtLeastZero)?,
        latency: LatencySpec::parse(latency).map_err(|e| bad("latency", e.to_string()))?,
        drop_prob: c.number("drop_prob", Expect::AtLeastZero)?,
        hold_prob: c.number("hold_prob", Expect::AtLeastZero)?,
        updates: updates
            .parse()
            .map_err(|e: crate::error::Error| bad("updates", e.to_string()))?,
    })
}

/// A mode family f replays: `nearest` or `uar-pf-cv`.
fn conveyor_mode(name: &str) -> CellResult<Mode> {
    match name.parse() {
        Ok(m @ (Mode::Nearest | Mode::UarPfCv)) => Ok(m),
        _ => Err(bad(
            "mode",
            format!("`{name}` is not a mode family f replays: expected nearest or uar-pf-cv"),
        )),
    }
}

/// A mode the harness scripts (`none`, `nearest`) by its name.
fn scripted_mode(name: &str) -> CellResult<Mode> {
    match name.parse() {
        Ok(m @ (Mode::None | Mode::Nearest)) => Ok(m),
        _ => Err(bad(
            "mode",
            format!("`{name}` is not a mode the harness scripts: expected none or nearest"),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::{Error, Result};
    use crate::experiment::calibrate::read::read_table;

    /// `rows` written as the table of `T` in a fresh directory, read back.
    fn read<T: Row>(rows: &str) -> Result<Vec<T>> {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(T::FILE), rows).unwrap();
        read_table(dir.path())
    }

    /// The message of the refusal of `rows` as the table of `T`, which must be of row `row`.
    fn refusal<T: Row + std::fmt::Debug>(rows: &str, row: usize) -> String {
        let e = read::<T>(rows).unwrap_err();
        assert!(
            matches!(&e, Error::TableRow { row: r, .. } if *r == row),
            "{e:?}"
        );
        let text = e.to_string();
        assert!(
            text.contains(T::FILE) && text.contains(&format!("row {row}")),
            "{text}"
        );
        text
    }

    #[test]
    fn closed_sets_are_parsed_once_into_their_enums() {
        let rows: Vec<GraspRow> = read(
            "split,fingers,grip,approach_m,dx_m,dy_m,yaw_deg,captured\n\
             fit,independent,ramp,0.002,0,0,0,1\n\
             held_out,coupled,full,,0.01,0,15,0\n\
             held_out,,,,0,0,30,1\n",
        )
        .unwrap();
        let cols: Vec<_> = rows
            .iter()
            .map(|r| (r.split, r.fingers, r.grip, r.captured))
            .collect();
        assert_eq!(
            cols,
            [
                (
                    Split::Fit,
                    Some(Fingers::Independent),
                    Some(Grip::Ramp),
                    true
                ),
                (
                    Split::HeldOut,
                    Some(Fingers::Coupled),
                    Some(Grip::Full),
                    false
                ),
                (Split::HeldOut, None, None, true),
            ]
        );
        let rows: Vec<SweepRow> = read(
            "split,axis,lateral_m,tip_h_m,speed_m_s,start_x_m,start_y_m,end_x_m,end_y_m,push_m\n\
             held_out,y,0.0,0.005,0.3,0.0,-0.1,0.0,0.0,0.08\n",
        )
        .unwrap();
        assert_eq!(rows[0].axis, SweepAxis::Y);
    }

    #[test]
    fn a_bad_value_is_an_error_naming_the_file_the_row_and_the_column() {
        let e = refusal::<StaleRow>(
            "split,fingers,dx_m,dy_m,yaw_deg,reopen_disp_m,second_captured\n\
             held_out,independent,0,0,0,0,1\n\
             held_out,independent,0.01,0,0,0,2\n",
            3,
        );
        assert!(
            e.contains("column second_captured: `2` is not a 0/1 flag"),
            "{e}"
        );
        let e = refusal::<GraspRow>(
            "split,fingers,dx_m,dy_m,yaw_deg,captured\nfit,tripled,0,0,0,1\n",
            2,
        );
        assert!(e.contains("column fingers") && e.contains("tripled"), "{e}");
        let e = refusal::<OracleRow>(
            &format!("{ORACLE}mine,4,200,0,0,0,0,1,success,held_out\n"),
            2,
        );
        assert!(
            e.contains("`mine` is not a mode the harness scripts: expected none or nearest"),
            "{e}"
        );
    }

    const DESCENT: &str = "split,dx_m,dy_m,yaw_deg,outcome,push_m\n";
    const ORACLE: &str =
        "mode,shift_cm,lag_ms,seed,cube_x0_m,cube_y0_m,shift_dir_rad,success,outcome,split\n";

    #[test]
    fn numbers_that_cannot_be_are_refused_naming_the_column() {
        for (row, column, expected) in [
            (
                "fit,NaN,0,0,clear,0",
                "dx_m",
                "`NaN` is not a finite number",
            ),
            (
                "fit,0,inf,0,clear,0",
                "dy_m",
                "`inf` is not a finite number",
            ),
            (
                "fit,0,0,,clear,0",
                "yaw_deg",
                "the cell is empty: expected a finite number",
            ),
            (
                "fit,0,0,0,clear,-0.001",
                "push_m",
                "`-0.001` is not a finite number ≥ 0",
            ),
            (
                "fit,0,0,0,clear,1e999",
                "push_m",
                "`1e999` is not a finite number ≥ 0",
            ),
            (
                "fit,0.0x,0,0,clear,0",
                "dx_m",
                "`0.0x` is not a finite number",
            ),
        ] {
            let e = refusal::<DescentRow>(&format!("{DESCENT}{row}\n"), 2);
            assert!(e.contains(&format!("column {column}: {expected}")), "{e}");
        }
        let sweep =
            "split,axis,lateral_m,tip_h_m,speed_m_s,start_x_m,start_y_m,end_x_m,end_y_m,push_m\n";
        for (row, column) in [
            ("held_out,x,0.0,-0.005,0.3,-0.1,0.0,0.0,0.0,0.0", "tip_h_m"),
            ("held_out,x,0.0,0.005,0,-0.1,0.0,0.0,0.0,0.0", "speed_m_s"),
            ("held_out,x,0.0,0.005,0.3,-0.1,0.0,0.0,0.0,-1", "push_m"),
        ] {
            let e = refusal::<SweepRow>(&format!("{sweep}{row}\n"), 2);
            assert!(e.contains(&format!("column {column}: ")), "{e}");
        }
        for (row, column) in [
            ("none,-2,0,0,0,0,0,1,success,held_out", "shift_cm"),
            ("none,2,-100,0,0,0,0,1,success,held_out", "lag_ms"),
            ("none,2,100,-1,0,0,0,1,success,held_out", "seed"),
            ("none,2,100,4294967296,0,0,0,1,success,held_out", "seed"),
            ("none,2,100,0,0,0,0,1,success,fit", "split"),
        ] {
            let e = refusal::<OracleRow>(&format!("{ORACLE}{row}\n"), 2);
            assert!(e.contains(&format!("column {column}: ")), "{e}");
        }
    }

    #[test]
    fn cells_that_contradict_each_other_are_refused() {
        let e = refusal::<DescentRow>(&format!("{DESCENT}held_out,0,0,0,clear,0\n"), 2);
        assert!(
            e.contains("column split: `held_out` where the harness's split is `fit`"),
            "{e}"
        );
        let e = refusal::<DescentRow>(&format!("{DESCENT}fit,0,0,15,clear,0\n"), 2);
        assert!(e.contains("column split: `fit`"), "{e}");
        let sweep =
            "split,axis,lateral_m,tip_h_m,speed_m_s,start_x_m,start_y_m,end_x_m,end_y_m,push_m\n";
        let e = refusal::<SweepRow>(
            &format!("{sweep}fit,x,0.0,0.005,0.3,-0.1,0.0,0.0,0.0,0.0\n"),
            2,
        );
        assert!(e.contains("column split"), "{e}");
        let e = refusal::<SweepRow>(
            &format!("{sweep}held_out,x,0.01,0.005,0.3,-0.1,0.0,0.0,0.0,0.0\n"),
            2,
        );
        assert!(
            e.contains("column lateral_m: start_y_m and end_y_m are 0 and 0"),
            "{e}"
        );
        let e = refusal::<SweepRow>(
            &format!("{sweep}held_out,y,0.0,0.005,0.3,0.0,0.0,0.0,-0.1,0.0\n"),
            2,
        );
        assert!(
            e.contains("column end_y_m: end_y_m = -0.1 is not beyond"),
            "{e}"
        );
        let e = refusal::<OracleRow>(&format!("{ORACLE}none,4,200,0,0,0,0,1,miss,held_out\n"), 2);
        assert!(
            e.contains("column success: 1 where outcome is `miss`"),
            "{e}"
        );
    }

    #[test]
    fn a_missing_table_says_what_writes_it() {
        let dir = tempfile::tempdir().unwrap();
        let e = read_table::<OracleRow>(dir.path()).unwrap_err();
        assert!(matches!(&e, Error::MissingTable { .. }), "{e:?}");
        let e = e.to_string();
        assert!(e.contains("shift_lag_oracle.csv: no such table"), "{e}");
        assert!(
            e.contains("ulag grid --profile oracle") && e.contains("--families e"),
            "{e}"
        );
        let e = read_table::<DescentRow>(dir.path())
            .unwrap_err()
            .to_string();
        assert!(e.contains("--families b` writes it"), "{e}");
    }

    #[test]
    fn split_names_are_the_tables_names() {
        for s in [Split::Fit, Split::HeldOut] {
            assert_eq!(
                serde_json::to_string(&s).unwrap(),
                format!("\"{}\"", s.name())
            );
        }
    }
}

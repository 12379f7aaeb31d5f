//! Families a–d case by case: every row of the harness's tables that is of the protocol ulag
//! matches, run through ulag's primitives, ulag's outcome beside PyBullet's; and the table of
//! the compared cases.

use std::path::Path;

use serde::{Serialize, Serializer};

use super::primitives::{self, DescentOutcome, PUSH_TOL_M};
use super::read::{read_table, Row};
use super::tables::{DescentRow, Fingers, GraspRow, Grip, Split, StaleRow, SweepAxis, SweepRow};
use crate::config::Config;
use crate::error::{Error, Result};

/// The sweep speed of the harness's rows that match ulag's servo (m/s; 3 mm per 10 ms tick).
const SWEEP_SPEED_M_S: f64 = 0.3;

/// The protocol of the harness's grasps that matches ulag's gripper: both fingers driven to the
/// same opening independently, on a ramp at the gripper's speed.
const FINGERS: Fingers = Fingers::Independent;
const GRIP: Grip = Grip::Ramp;

/// A family of compared cases. The variants are declared in the order of their names, the
/// order in which the agreement report lists them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Family {
    /// Family f: the conveyor episodes replayed from ulag's goals.
    Conveyor,
    /// Family b: open descents onto the cube.
    Descent,
    /// Family a at ulag's grasp depth (`offsets.approach_m`).
    Grasp,
    /// Family a at the harness's other grasp depths.
    GraspDepth,
    /// Family e: the Shift×Lag episodes under oracle perception.
    ShiftLagOracle,
    /// Family d: a premature closure on a stale goal, then the re-aimed grasp.
    StaleGrasp,
    /// Family c: sideways sweeps at ulag's servo speed.
    Sweep,
}

impl Family {
    /// Every family, in the order of their names.
    pub const ALL: [Family; 7] = [
        Family::Conveyor,
        Family::Descent,
        Family::Grasp,
        Family::GraspDepth,
        Family::ShiftLagOracle,
        Family::StaleGrasp,
        Family::Sweep,
    ];

    /// The family's name in the agreement report and the table of compared cases.
    pub fn name(self) -> &'static str {
        match self {
            Family::Conveyor => "conveyor",
            Family::Descent => "descent",
            Family::Grasp => "grasp",
            Family::GraspDepth => "grasp_depth",
            Family::ShiftLagOracle => "shift_lag_oracle",
            Family::StaleGrasp => "stale_grasp",
            Family::Sweep => "sweep",
        }
    }
}

impl Serialize for Family {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

/// Whether a grasp held the cube after the lift and the hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Capture {
    /// Held.
    Captured,
    /// Not held.
    NotCaptured,
}

impl From<bool> for Capture {
    fn from(held: bool) -> Self {
        if held {
            Capture::Captured
        } else {
            Capture::NotCaptured
        }
    }
}

/// Whether a sweep pushed the cube: moved it more than [`PUSH_TOL_M`] in xy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Push {
    /// Moved more than the threshold.
    Pushed,
    /// Moved less, or not at all.
    NotPushed,
}

impl Push {
    /// The verdict on a cube moved `push_m` (world xy, m).
    pub fn of(push_m: f64) -> Self {
        if push_m > PUSH_TOL_M {
            Push::Pushed
        } else {
            Push::NotPushed
        }
    }
}

/// The outcome of one case, as PyBullet or ulag judged it; written by its name
/// (`captured`/`not_captured`, the descent outcomes, `pushed`/`not_pushed`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(untagged)]
pub enum CaseOutcome {
    /// Grasps (families a and d).
    Grasp(Capture),
    /// Open descents (family b).
    Descent(DescentOutcome),
    /// Sweeps (family c).
    Sweep(Push),
}

/// One case of a family, as PyBullet and ulag judged it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseComparison {
    pub family: Family,
    pub split: Split,
    /// EE offset from the cube centre (world x, y; m) and the cube's yaw (degrees).
    pub dx_m: f64,
    pub dy_m: f64,
    pub yaw_deg: f64,
    /// The outcome in PyBullet (the harness's table) and in ulag.
    pub pybullet: CaseOutcome,
    pub ulag: CaseOutcome,
    /// Lateral push of the cube (world xy, m); empty for grasps.
    pub pybullet_push_m: Option<f64>,
    pub ulag_push_m: Option<f64>,
    /// Sweeps: the axis swept along and the finger-tip height above the table (m).
    pub sweep_axis: Option<SweepAxis>,
    pub tip_h_m: Option<f64>,
}

impl CaseComparison {
    /// A case of `family` at EE offset `d_m` (world x, y; m) from the centre of a cube yawed
    /// `yaw_deg` (degrees), without push or sweep columns.
    fn new(
        family: Family,
        split: Split,
        (d_m, yaw_deg): ([f64; 2], f64),
        pybullet: CaseOutcome,
        ulag: CaseOutcome,
    ) -> Self {
        CaseComparison {
            family,
            split,
            dx_m: d_m[0],
            dy_m: d_m[1],
            yaw_deg,
            pybullet,
            ulag,
            pybullet_push_m: None,
            ulag_push_m: None,
            sweep_axis: None,
            tip_h_m: None,
        }
    }

    /// The case with the cube's push in PyBullet and in ulag (world xy, m).
    fn with_push(self, pybullet_m: f64, ulag_m: f64) -> Self {
        CaseComparison {
            pybullet_push_m: Some(pybullet_m),
            ulag_push_m: Some(ulag_m),
            ..self
        }
    }
}

/// Run families a, b, c and d through ulag's contact model: every case of the harness's
/// tables in `dir` (of the protocol ulag matches), with ulag's outcome beside PyBullet's.
/// Family a's rows at another grasp depth than `offsets.approach_m` (the depth variants)
/// are reported as [`Family::GraspDepth`]. All four tables are read and checked before any
/// case runs; a table that is missing, empty, holds a row that cannot be a case or a case
/// twice, or holds no case of ulag's protocol is an error naming it (and the row).
pub fn compare_cases(cfg: &Config, dir: &Path) -> Result<Vec<CaseComparison>> {
    const FINGERS_ON_A_RAMP: &str = "independent fingers on a ramp";
    let grasps = read_table::<GraspRow>(dir)?;
    let grasps = of_protocol(dir, grasps, GraspRow::same_protocol, FINGERS_ON_A_RAMP)?;
    let descents = read_table::<DescentRow>(dir)?;
    let sweeps = read_table::<SweepRow>(dir)?;
    let sweeps = of_protocol(dir, sweeps, SweepRow::at_servo_speed, "at 0.3 m/s")?;
    let stale = read_table::<StaleRow>(dir)?;
    let stale = of_protocol(dir, stale, |r| r.fingers == FINGERS, "independent fingers")?;
    let mut out = grasp_cases(cfg, grasps);
    out.extend(descent_cases(cfg, descents));
    out.extend(sweep_cases(cfg, sweeps));
    out.extend(stale_cases(cfg, stale));
    Ok(out)
}

/// The `rows` of the table `T::FILE` in `dir` that are of the protocol ulag matches
/// (`same`, described as `protocol`); none is an error: the family would vanish from the
/// comparison.
fn of_protocol<T: Row>(
    dir: &Path,
    rows: Vec<T>,
    same: impl Fn(&T) -> bool,
    protocol: &str,
) -> Result<Vec<T>> {
    let n = rows.len();
    let kept: Vec<T> = rows.into_iter().filter(same).collect();
    if kept.is_empty() {
        let message = format!("none of its {n} rows is of the protocol ulag compares ({protocol})");
        return Err(Error::decode(dir.join(T::FILE), message));
    }
    Ok(kept)
}

impl GraspRow {
    /// Of the protocol ulag matches: independent fingers on a ramp (or columns that do not say).
    fn same_protocol(&self) -> bool {
        self.fingers.is_none_or(|f| f == FINGERS) && self.grip.is_none_or(|g| g == GRIP)
    }
}

impl SweepRow {
    /// At ulag's servo speed.
    fn at_servo_speed(&self) -> bool {
        (self.speed_m_s - SWEEP_SPEED_M_S).abs() <= 1e-9
    }
}

/// Family a, the rows of the protocol ulag matches.
fn grasp_cases(cfg: &Config, rows: Vec<GraspRow>) -> Vec<CaseComparison> {
    let cases = rows.into_iter().map(|r| {
        let approach = r.approach_m.unwrap_or(cfg.offsets.approach_m);
        let u = primitives::grasp_at_offset(cfg, r.dx_m, r.dy_m, r.yaw_deg.to_radians(), approach);
        let nominal = (approach - cfg.offsets.approach_m).abs() < 1e-9;
        let family = if nominal {
            Family::Grasp
        } else {
            Family::GraspDepth
        };
        let (pb, u) = (
            CaseOutcome::Grasp(r.captured.into()),
            CaseOutcome::Grasp(u.captured.into()),
        );
        CaseComparison::new(family, r.split, ([r.dx_m, r.dy_m], r.yaw_deg), pb, u)
    });
    cases.collect()
}

/// Family d (independent fingers): the second grasp's capture, and how far the premature
/// closure moved the cube.
fn stale_cases(cfg: &Config, rows: Vec<StaleRow>) -> Vec<CaseComparison> {
    let cases = rows.into_iter().map(|r| {
        let u = primitives::stale_grasp(cfg, r.dx_m, r.dy_m, r.yaw_deg.to_radians());
        let pb = CaseOutcome::Grasp(r.second_captured.into());
        let ul = CaseOutcome::Grasp(u.second.captured.into());
        let at = ([r.dx_m, r.dy_m], r.yaw_deg);
        CaseComparison::new(Family::StaleGrasp, r.split, at, pb, ul)
            .with_push(r.reopen_disp_m, u.displaced_m)
    });
    cases.collect()
}

/// Family b, the open descents.
fn descent_cases(cfg: &Config, rows: Vec<DescentRow>) -> Vec<CaseComparison> {
    let cases = rows.into_iter().map(|r| {
        let u = primitives::descent_onto_cube(cfg, r.dx_m, r.dy_m, r.yaw_deg.to_radians());
        let (pb, ul) = (
            CaseOutcome::Descent(r.outcome),
            CaseOutcome::Descent(u.outcome),
        );
        let at = ([r.dx_m, r.dy_m], r.yaw_deg);
        CaseComparison::new(Family::Descent, r.split, at, pb, ul)
            .with_push(r.push_m.unwrap_or(0.0), u.push_m)
    });
    cases.collect()
}

/// Family c, the sweeps at ulag's servo speed: pushed (> [`PUSH_TOL_M`]) or not, and how far.
fn sweep_cases(cfg: &Config, rows: Vec<SweepRow>) -> Vec<CaseComparison> {
    let cases = rows.into_iter().map(|r| {
        let (start, end) = ([r.start_x_m, r.start_y_m], [r.end_x_m, r.end_y_m]);
        let u = primitives::sweep(cfg, r.tip_h_m, start, end);
        // The case's offset from the cube centre is the sweep line's lateral offset.
        let d_m = match r.axis {
            SweepAxis::X => [0.0, r.lateral_m],
            SweepAxis::Y => [r.lateral_m, 0.0],
        };
        let (pb, ul) = (
            CaseOutcome::Sweep(Push::of(r.push_m)),
            CaseOutcome::Sweep(Push::of(u)),
        );
        let case = CaseComparison::new(Family::Sweep, r.split, (d_m, 0.0), pb, ul);
        CaseComparison {
            sweep_axis: Some(r.axis),
            tip_h_m: Some(r.tip_h_m),
            ..case.with_push(r.push_m, u)
        }
    });
    cases.collect()
}

/// Write the compared `cases` to the CSV file at `path`, one row each, outcomes by name.
/// The file is written whole or not at all (a temporary file beside it, then renamed).
pub fn write_cases(path: &Path, cases: &[CaseComparison]) -> Result<()> {
    let mut w = csv::Writer::from_writer(crate::io::AtomicFile::create(path)?);
    for c in cases {
        w.serialize(c).map_err(|e| crate::io::csv_error(path, e))?;
    }
    crate::io::commit_csv(path, w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::calibrate::tables::{DESCENT_CSV, GRASP_CSV};

    #[test]
    fn families_are_declared_in_the_order_of_their_names() {
        let mut by_name = Family::ALL;
        by_name.sort_by_key(|f| f.name());
        let mut by_order = Family::ALL;
        by_order.sort();
        assert_eq!(by_name, by_order);
        assert_eq!(by_order, Family::ALL);
    }

    #[test]
    fn compared_cases_are_written_with_their_names() {
        let grasp = CaseComparison::new(
            Family::GraspDepth,
            Split::Fit,
            ([0.01, 0.0], 0.0),
            CaseOutcome::Grasp(Capture::Captured),
            CaseOutcome::Grasp(Capture::NotCaptured),
        );
        let descent = CaseComparison::new(
            Family::Descent,
            Split::HeldOut,
            ([0.0, 0.045], 15.0),
            CaseOutcome::Descent(DescentOutcome::LandsOnTop),
            CaseOutcome::Descent(DescentOutcome::SlidesOff),
        )
        .with_push(0.0, 0.004);
        let sweep = CaseComparison {
            sweep_axis: Some(SweepAxis::Y),
            tip_h_m: Some(0.005),
            ..CaseComparison::new(
                Family::Sweep,
                Split::HeldOut,
                ([0.0, 0.0], 0.0),
                CaseOutcome::Sweep(Push::of(0.08)),
                CaseOutcome::Sweep(Push::of(0.001)),
            )
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cases.csv");
        write_cases(&path, &[grasp, descent, sweep]).unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "family,split,dx_m,dy_m,yaw_deg,pybullet,ulag,pybullet_push_m,ulag_push_m,sweep_axis,tip_h_m\n\
             grasp_depth,fit,0.01,0.0,0.0,captured,not_captured,,,,\n\
             descent,held_out,0.0,0.045,15.0,lands_on_top,slides_off,0.0,0.004,,\n\
             sweep,held_out,0.0,0.0,0.0,pushed,not_pushed,,,y,0.005\n"
        );
    }

    #[test]
    fn an_unknown_descent_outcome_is_an_error_naming_the_table_and_the_row() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join(GRASP_CSV),
            "split,dx_m,dy_m,yaw_deg,captured\nfit,0,0,0,1\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join(DESCENT_CSV),
            "split,dx_m,dy_m,yaw_deg,outcome,push_m\nfit,0,0,0,flew_away,0\n",
        )
        .unwrap();
        let e = compare_cases(&Config::default(), dir.path())
            .unwrap_err()
            .to_string();
        assert!(e.contains("descent.csv") && e.contains("row 2"), "{e}");
        assert!(
            e.contains("column outcome") && e.contains("flew_away"),
            "{e}"
        );
    }
}

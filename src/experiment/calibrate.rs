//! `ulag calibrate`: the scripted primitives of `calibration/harness.py` (PyBullet, panda-gym's
//! scene) run through ulag's own contact model, and compared case by case with the tables the
//! harness wrote (`assets/calibration/*.csv`).
//!
//! Here: family a (grasp at an offset), family b (open descent onto the cube) and family c
//! (sideways sweeps of the open gripper, at ulag's servo speed). The hand is
//! moved directly (EE position and pad opening, world frame), at the servo's speed
//! (`servo.max_step_m` per tick) and the gripper's (`gripper.speed_m_s`), with the same hover
//! (`offsets.hover_m`), grasp depth (`offsets.approach_m` below the top face), 8 cm lift and
//! 0.5 s hold as the harness; IK is left out, as it is not what is being calibrated. The cube
//! rests at the world origin (centre at half its edge), yawed by the case's angle; offsets
//! (dx, dy) place the EE relative to the cube centre. Each case is labelled `fit` or
//! `held_out` by the harness (yaw 0° of families a and b are the fit cases).

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{Vector2, Vector3};
use serde::Deserialize;

use crate::config::Config;
use crate::error::{Error, Result};
use crate::sim::contact::{self, GraspEvent, HandState};
use crate::sim::scene::CubePose;

/// The harness's table of grasps at an offset (family a).
pub const GRASP_CSV: &str = "grasp.csv";
/// The harness's table of open descents (family b).
pub const DESCENT_CSV: &str = "descent.csv";
/// The harness's table of sideways sweeps (family c).
pub const SWEEP_CSV: &str = "sweep.csv";
/// The harness's table of premature closures and second tries (family d).
pub const STALE_CSV: &str = "stale_grasp.csv";

/// The harness's threshold for "pushed" (descents sliding off, sweeps): the cube moved more
/// than this in xy (m).
pub const PUSH_TOL_M: f64 = 0.002;
/// The sweep speed of the harness's rows that match ulag's servo (m/s; 3 mm per 10 ms tick).
const SWEEP_SPEED_M_S: f64 = 0.3;

/// The protocol variant of the harness's grasp table that matches ulag's gripper: both
/// fingers driven to the same opening independently, on a ramp at the gripper's speed, at
/// the grasp depth `offsets.approach_m`.
const GRASP_FINGERS: &str = "independent";
const GRASP_GRIP: &str = "ramp";

/// How the cube moved and ended in one simulated primitive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspResult {
    /// Held by the gripper after the lift and the hold.
    pub captured: bool,
    /// What the closing reported, if it reached the cube.
    pub event: Option<GraspEvent>,
    /// Cube displacement while closing (world x, y; m).
    pub closing_shift_m: [f64; 2],
}

/// The outcome of an open descent onto the cube.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum DescentOutcome {
    /// The fingers went down beside the cube without touching it.
    Clear,
    /// A finger landed on the top face and the descent stopped there.
    LandsOnTop,
    /// A finger touched the cube and pushed it aside.
    SlidesOff,
}

impl DescentOutcome {
    /// The harness's name for the outcome.
    pub fn name(&self) -> &'static str {
        match self {
            DescentOutcome::Clear => "clear",
            DescentOutcome::LandsOnTop => "lands_on_top",
            DescentOutcome::SlidesOff => "slides_off",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        [Self::Clear, Self::LandsOnTop, Self::SlidesOff]
            .into_iter()
            .find(|o| o.name() == s)
    }
}

/// An open descent: its outcome and how far the cube was pushed (world xy, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DescentResult {
    pub outcome: DescentOutcome,
    pub push_m: f64,
}

/// The simulated hand and cube of one primitive.
struct Bench<'a> {
    cfg: &'a Config,
    hand: HandState,
    cube: CubePose,
    held: Option<Vector3<f64>>,
    event: Option<GraspEvent>,
    floor_hit: bool,
    push_m: f64,
    push_v: Vector2<f64>,
}

impl<'a> Bench<'a> {
    /// The open hand at the hover above cube centre + (dx, dy), the cube at rest.
    fn new(cfg: &'a Config, dx: f64, dy: f64, yaw_rad: f64) -> Self {
        let h = cfg.scene.cube_edge_m / 2.0;
        Self {
            cfg,
            hand: HandState {
                ee: Vector3::new(dx, dy, 2.0 * h + cfg.offsets.hover_m),
                width: cfg.gripper.max_width_m,
            },
            cube: CubePose {
                center: Vector3::new(0.0, 0.0, h),
                yaw: yaw_rad,
            },
            held: None,
            event: None,
            floor_hit: false,
            push_m: 0.0,
            push_v: Vector2::zeros(),
        }
    }

    /// One control tick towards `new`: contact resolves it, a held cube follows the EE.
    fn tick(&mut self, mut new: HandState) {
        if let Some(offset) = self.held {
            new.width = new.width.max(self.hand.width);
            self.cube.center = new.ee + offset;
            self.hand = new;
            return;
        }
        let step = contact::step(self.cfg, &self.hand, &new, &mut self.cube, &mut self.push_v);
        if let Some(floor) = step.ee_z_floor {
            self.floor_hit = true;
            new.ee.z = new.ee.z.max(floor);
        }
        self.push_m += step.push_m;
        if let Some(g) = step.grasp {
            self.event = Some(g);
            if g == GraspEvent::Captured {
                self.held = Some(self.cube.center - new.ee);
            }
        }
        self.hand = new;
    }

    /// Move the EE in a straight line to `goal` (world, m) at the servo's step, then stop.
    fn move_to(&mut self, goal: Vector3<f64>) {
        let step = self.cfg.servo.max_step_m;
        for _ in 0..10_000 {
            let d = goal - self.hand.ee;
            if d.norm() <= 1e-9 {
                return;
            }
            let ee = self.hand.ee
                + if d.norm() > step {
                    d * (step / d.norm())
                } else {
                    d
                };
            let before = self.hand.ee;
            self.tick(HandState { ee, ..self.hand });
            if (self.hand.ee - before).norm() < 1e-12 {
                return; // blocked (resting on the cube's top)
            }
        }
    }

    /// From the hover over the current EE xy: descend to `approach` below the top face,
    /// close, lift 8 cm, hold 0.5 s.
    fn grasp_here(&mut self, approach: f64) -> GraspResult {
        let (cfg, ee) = (self.cfg, self.hand.ee);
        self.move_to(Vector3::new(ee.x, ee.y, cfg.scene.cube_edge_m - approach));
        let before = self.cube.center;
        self.grip_to(0.0, 0);
        let closing_shift_m = [self.cube.center.x - before.x, self.cube.center.y - before.y];
        let ee = self.hand.ee;
        self.move_to(Vector3::new(ee.x, ee.y, ee.z + 0.08));
        self.hold(LIFT_HOLD_S);
        GraspResult {
            captured: self.held.is_some() && self.cube.center.z > cfg.scene.cube_edge_m,
            event: self.event,
            closing_shift_m,
        }
    }

    /// Let go of a held cube: it drops straight onto the table.
    fn release(&mut self) {
        if self.held.take().is_some() {
            self.cube.center.z = self.cfg.scene.cube_edge_m / 2.0;
        }
    }

    /// Keep the hand where it is for `secs` (s).
    fn hold(&mut self, secs: f64) {
        for _ in 0..(secs / self.cfg.dt()).round() as u32 {
            self.tick(self.hand);
        }
    }

    /// Drive the opening to `width` (m) at the gripper's speed, then hold for `settle` ticks.
    fn grip_to(&mut self, width: f64, settle: u32) {
        let dw = self.cfg.gripper.speed_m_s * self.cfg.dt();
        while (self.hand.width - width).abs() > 1e-12 {
            let w = if width < self.hand.width {
                (self.hand.width - dw).max(width)
            } else {
                (self.hand.width + dw).min(width)
            };
            let before = self.hand.width;
            self.tick(HandState {
                width: w,
                ..self.hand
            });
            if self.held.is_some() || self.hand.width == before {
                break;
            }
        }
        for _ in 0..settle {
            self.tick(self.hand);
        }
    }
}

/// The harness's holds (s): after the lift, after an open descent, after a sweep.
const LIFT_HOLD_S: f64 = 0.5;
const DESCENT_HOLD_S: f64 = 0.2;
const SWEEP_HOLD_S: f64 = 0.3;
/// The squeeze after the closing ramp (s): the harness closes for 0.6 s, 0.4 s of ramp.
const SQUEEZE_S: f64 = 0.2;

/// Family a: hover over cube centre + (dx, dy) (m), descend to the grasp depth
/// `approach_m` below the top face (negative: above it), close, lift 8 cm, hold 0.5 s.
pub fn grasp_at_offset(
    cfg: &Config,
    dx: f64,
    dy: f64,
    yaw_rad: f64,
    approach_m: f64,
) -> GraspResult {
    let mut b = Bench::new(cfg, dx, dy, yaw_rad);
    b.grasp_here(approach_m)
}

/// What the premature closure of family d did, and the second try.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaleResult {
    /// How far the cube was moved by the closure on the stale goal and the re-opening
    /// (world xy, m).
    pub displaced_m: f64,
    /// The re-aimed grasp held the cube after the lift and the hold.
    pub second: GraspResult,
}

/// Family d: descend over the stale goal cube centre + (dx, dy) (m) to the grasp depth,
/// close, re-open where it is, rise to the hover height, then re-aim over the cube's true
/// centre and grasp there (family a's sequence).
pub fn stale_grasp(cfg: &Config, dx: f64, dy: f64, yaw_rad: f64) -> StaleResult {
    let mut b = Bench::new(cfg, dx, dy, yaw_rad);
    let top = cfg.scene.cube_edge_m;
    let hover = top + cfg.offsets.hover_m;
    b.move_to(Vector3::new(dx, dy, top - cfg.offsets.approach_m));
    b.grip_to(0.0, 0);
    b.hold(SQUEEZE_S);
    b.release();
    b.grip_to(cfg.gripper.max_width_m, 0);
    let ee = b.hand.ee;
    b.move_to(Vector3::new(ee.x, ee.y, hover));
    let c = b.cube.center;
    let displaced_m = c.xy().norm();
    b.move_to(Vector3::new(c.x, c.y, hover));
    let second = b.grasp_here(cfg.offsets.approach_m);
    StaleResult {
        displaced_m,
        second,
    }
}

/// Family b: the open gripper from the hover above cube centre + (dx, dy) (m) down to the
/// grasp depth.
pub fn descent_onto_cube(cfg: &Config, dx: f64, dy: f64, yaw_rad: f64) -> DescentResult {
    let mut b = Bench::new(cfg, dx, dy, yaw_rad);
    let goal_z = cfg.scene.cube_edge_m - cfg.offsets.approach_m;
    b.move_to(Vector3::new(dx, dy, goal_z));
    b.hold(DESCENT_HOLD_S);
    let moved = b.cube.center.xy().norm();
    let outcome = if b.floor_hit && b.hand.ee.z > goal_z + 1e-3 {
        DescentOutcome::LandsOnTop
    } else if moved > PUSH_TOL_M {
        DescentOutcome::SlidesOff
    } else {
        DescentOutcome::Clear
    };
    DescentResult {
        outcome,
        push_m: moved,
    }
}

/// Family c: the open gripper with its finger tips `tip_h` (m) above the table, moved in a
/// straight line from `start` to `end` (world xy, m); returns how far the cube was pushed
/// (world xy, m).
pub fn sweep(cfg: &Config, tip_h: f64, start: [f64; 2], end: [f64; 2]) -> f64 {
    let z = tip_h + cfg.gripper.finger_tip_below_ee_m;
    let mut b = Bench::new(cfg, start[0], start[1], 0.0);
    b.hand.ee = Vector3::new(start[0], start[1], z);
    b.move_to(Vector3::new(end[0], end[1], z));
    b.hold(SWEEP_HOLD_S);
    b.cube.center.xy().norm()
}

/// One row of the sweep table.
#[derive(Debug, Clone, Deserialize)]
struct SweepRow {
    split: String,
    axis: String,
    lateral_m: f64,
    tip_h_m: f64,
    speed_m_s: f64,
    start_x_m: f64,
    start_y_m: f64,
    end_x_m: f64,
    end_y_m: f64,
    push_m: f64,
}

/// One row of the harness's tables, the columns both families share.
#[derive(Debug, Clone, Deserialize)]
struct CaseRow {
    split: String,
    dx_m: f64,
    dy_m: f64,
    yaw_deg: f64,
    #[serde(default)]
    fingers: Option<String>,
    #[serde(default)]
    grip: Option<String>,
    #[serde(default)]
    approach_m: Option<f64>,
    #[serde(default)]
    captured: Option<u8>,
    #[serde(default)]
    outcome: Option<String>,
    #[serde(default)]
    push_m: Option<f64>,
}

/// Every row of the harness table at `path`, decoded as `T`; a bad row is an error naming the
/// file and the row.
fn read_cases<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    let mut rdr = csv::Reader::from_path(path).map_err(|e| Error::decode(path, e.to_string()))?;
    rdr.deserialize()
        .enumerate()
        .map(|(i, r)| r.map_err(|e| Error::decode(path, format!("row {}: {e}", i + 2))))
        .collect()
}

/// Agreement of one family on one split.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Agreement {
    /// Cases compared.
    pub cases: usize,
    /// Cases whose outcome agrees.
    pub agree: usize,
    /// Push distance errors |ulag − PyBullet| (m) over the cases where either pushed.
    pub push_errors_m: Vec<f64>,
}

impl Agreement {
    /// Outcome agreement, 0 ..= 1 (NaN with no case).
    pub fn rate(&self) -> f64 {
        self.agree as f64 / self.cases as f64
    }

    /// Median and worst push error (m), if any push was compared.
    pub fn push_median_worst_m(&self) -> Option<(f64, f64)> {
        let mut v = self.push_errors_m.clone();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let mid = v.len() / 2;
        let median = if v.len() % 2 == 0 {
            (v[mid - 1] + v[mid]) / 2.0
        } else {
            v[mid]
        };
        Some((median, v[v.len() - 1]))
    }

    fn add(&mut self, agree: bool, push: Option<(f64, f64)>) {
        self.cases += 1;
        self.agree += agree as usize;
        if let Some((a, b)) = push.filter(|(a, b)| *a > 0.0 || *b > 0.0) {
            self.push_errors_m.push((a - b).abs());
        }
    }
}

/// Agreement per family, then per split (`fit`, `held_out`).
pub type Report = BTreeMap<(&'static str, String), Agreement>;

/// One case of a family, as PyBullet and ulag judged it (for `ulag calibrate --cases`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CaseComparison {
    pub family: &'static str,
    pub split: String,
    /// EE offset from the cube centre (world x, y; m) and the cube's yaw (degrees).
    pub dx_m: f64,
    pub dy_m: f64,
    pub yaw_deg: f64,
    /// Outcome names: `captured`/`not_captured` (grasps), the descent outcomes.
    pub pybullet: String,
    pub ulag: String,
    /// Lateral push of the cube (world xy, m); empty for grasps.
    pub pybullet_push_m: Option<f64>,
    pub ulag_push_m: Option<f64>,
    /// Sweeps: the axis swept along (`x`, `y`) and the finger-tip height above the table (m).
    pub sweep_axis: Option<String>,
    pub tip_h_m: Option<f64>,
}

fn captured_name(c: bool) -> String {
    if c { "captured" } else { "not_captured" }.to_string()
}

/// The agreement per family and split of compared `cases`.
pub fn agreement(cases: &[CaseComparison]) -> Report {
    let mut report = Report::new();
    for c in cases {
        let push = c.pybullet_push_m.zip(c.ulag_push_m);
        report
            .entry((c.family, c.split.clone()))
            .or_default()
            .add(c.pybullet == c.ulag, push);
    }
    report
}

/// Run families a, b, c and d through ulag's contact model: every case of the harness's
/// tables in `dir` (of the protocol ulag matches), with ulag's outcome beside PyBullet's.
/// Family a's rows at another grasp depth than `offsets.approach_m` (the depth variants)
/// are reported as `grasp_depth`.
pub fn compare_cases(cfg: &Config, dir: &Path) -> Result<Vec<CaseComparison>> {
    let mut out = grasp_cases(cfg, dir)?;
    out.extend(descent_cases(cfg, dir)?);
    out.extend(sweep_cases(cfg, dir)?);
    out.extend(stale_cases(cfg, dir)?);
    Ok(out)
}

/// Family a, the rows of the protocol ulag matches (independent fingers on a ramp).
fn grasp_cases(cfg: &Config, dir: &Path) -> Result<Vec<CaseComparison>> {
    let mut out = Vec::new();
    for r in read_cases::<CaseRow>(&dir.join(GRASP_CSV))? {
        let same_protocol = r.fingers.as_deref().is_none_or(|f| f == GRASP_FINGERS)
            && r.grip.as_deref().is_none_or(|g| g == GRASP_GRIP);
        let Some(pb) = r.captured.filter(|_| same_protocol) else {
            continue;
        };
        let approach = r.approach_m.unwrap_or(cfg.offsets.approach_m);
        let u = grasp_at_offset(cfg, r.dx_m, r.dy_m, r.yaw_deg.to_radians(), approach);
        let nominal = (approach - cfg.offsets.approach_m).abs() < 1e-9;
        out.push(CaseComparison {
            family: if nominal { "grasp" } else { "grasp_depth" },
            split: r.split,
            dx_m: r.dx_m,
            dy_m: r.dy_m,
            yaw_deg: r.yaw_deg,
            pybullet: captured_name(pb == 1),
            ulag: captured_name(u.captured),
            pybullet_push_m: None,
            ulag_push_m: None,
            sweep_axis: None,
            tip_h_m: None,
        });
    }
    Ok(out)
}

/// One row of the stale-grasp table (family d), the columns compared.
#[derive(Debug, Clone, Deserialize)]
struct StaleRow {
    split: String,
    fingers: String,
    dx_m: f64,
    dy_m: f64,
    yaw_deg: f64,
    reopen_disp_m: f64,
    second_captured: u8,
}

/// Family d (independent fingers): the second grasp's capture, and how far the premature
/// closure moved the cube.
fn stale_cases(cfg: &Config, dir: &Path) -> Result<Vec<CaseComparison>> {
    let mut out = Vec::new();
    for r in read_cases::<StaleRow>(&dir.join(STALE_CSV))? {
        if r.fingers != GRASP_FINGERS {
            continue;
        }
        let u = stale_grasp(cfg, r.dx_m, r.dy_m, r.yaw_deg.to_radians());
        out.push(CaseComparison {
            family: "stale_grasp",
            split: r.split,
            dx_m: r.dx_m,
            dy_m: r.dy_m,
            yaw_deg: r.yaw_deg,
            pybullet: captured_name(r.second_captured == 1),
            ulag: captured_name(u.second.captured),
            pybullet_push_m: Some(r.reopen_disp_m),
            ulag_push_m: Some(u.displaced_m),
            sweep_axis: None,
            tip_h_m: None,
        });
    }
    Ok(out)
}

/// Family b, the open descents.
fn descent_cases(cfg: &Config, dir: &Path) -> Result<Vec<CaseComparison>> {
    let mut out = Vec::new();
    for r in read_cases::<CaseRow>(&dir.join(DESCENT_CSV))? {
        let pb = r
            .outcome
            .as_deref()
            .and_then(DescentOutcome::parse)
            .ok_or_else(|| {
                Error::decode(
                    dir.join(DESCENT_CSV),
                    format!("unknown descent outcome {:?}", r.outcome),
                )
            })?;
        let u = descent_onto_cube(cfg, r.dx_m, r.dy_m, r.yaw_deg.to_radians());
        out.push(CaseComparison {
            family: "descent",
            split: r.split,
            dx_m: r.dx_m,
            dy_m: r.dy_m,
            yaw_deg: r.yaw_deg,
            pybullet: pb.name().to_string(),
            ulag: u.outcome.name().to_string(),
            pybullet_push_m: Some(r.push_m.unwrap_or(0.0)),
            ulag_push_m: Some(u.push_m),
            sweep_axis: None,
            tip_h_m: None,
        });
    }
    Ok(out)
}

/// Family c, the sweeps at ulag's servo speed: pushed (> [`PUSH_TOL_M`]) or not, and how far.
fn sweep_cases(cfg: &Config, dir: &Path) -> Result<Vec<CaseComparison>> {
    let mut out = Vec::new();
    for r in read_cases::<SweepRow>(&dir.join(SWEEP_CSV))? {
        if (r.speed_m_s - SWEEP_SPEED_M_S).abs() > 1e-9 {
            continue;
        }
        let u = sweep(
            cfg,
            r.tip_h_m,
            [r.start_x_m, r.start_y_m],
            [r.end_x_m, r.end_y_m],
        );
        let name = |m: f64| {
            if m > PUSH_TOL_M {
                "pushed"
            } else {
                "not_pushed"
            }
            .to_string()
        };
        let (dx, dy) = if r.axis == "x" {
            (0.0, r.lateral_m)
        } else {
            (r.lateral_m, 0.0)
        };
        out.push(CaseComparison {
            family: "sweep",
            split: r.split,
            dx_m: dx,
            dy_m: dy,
            yaw_deg: 0.0,
            pybullet: name(r.push_m),
            ulag: name(u),
            pybullet_push_m: Some(r.push_m),
            ulag_push_m: Some(u),
            sweep_axis: Some(r.axis.clone()),
            tip_h_m: Some(r.tip_h_m),
        });
    }
    Ok(out)
}

/// The harness's Shift×Lag episodes under oracle perception (family e), if present.
pub const ORACLE_EPISODES_CSV: &str = "shift_lag_oracle.csv";

/// One row of the harness's oracle episode table (family e), the columns compared.
#[derive(Debug, Clone, Deserialize)]
struct OracleRow {
    mode: String,
    shift_cm: f64,
    lag_ms: f64,
    seed: u32,
    cube_x0_m: f64,
    cube_y0_m: f64,
    shift_dir_rad: f64,
    success: u8,
    outcome: String,
}

/// One Shift×Lag episode under oracle perception, in PyBullet and in ulag.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpisodeComparison {
    pub mode: String,
    pub shift_cm: f64,
    pub lag_ms: f64,
    pub seed: u32,
    pub pybullet_success: bool,
    pub ulag_success: bool,
    /// The harness's outcome name (success, miss, not_placed, timeout) and ulag's.
    pub pybullet_outcome: String,
    pub ulag_outcome: String,
}

/// Family e: every episode of the harness's oracle table (`none` and `nearest`, seed base 0)
/// run through ulag's pipeline (CPU backend) under `--profile oracle` with `cfg`'s control and
/// contact settings; empty if the table is absent. The harness replays ulag's own draws (initial
/// cube position, shift direction), checked here episode by episode.
pub fn compare_oracle_episodes(cfg: &Config, dir: &Path) -> Result<Vec<EpisodeComparison>> {
    let path = dir.join(ORACLE_EPISODES_CSV);
    if !path.exists() {
        return Ok(Vec::new());
    }
    let rows = read_cases::<OracleRow>(&path)?;
    let model = crate::pipeline::Model::new(cfg.clone().with_oracle_perception())?;
    let specs = rows
        .iter()
        .map(|r| {
            let mode = r.mode.parse().map_err(|_| {
                Error::decode(&path, format!("mode {:?} is not a built-in mode", r.mode))
            })?;
            Ok(crate::pipeline::EpisodeSpec::new(
                mode, r.shift_cm, r.lag_ms, 0, r.seed,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    let opts = crate::pipeline::RunOptions::default();
    let (outs, _) = crate::pipeline::run_batch(&model, &crate::backend::CpuBackend, &specs, &opts)?;
    rows.into_iter()
        .zip(outs)
        .enumerate()
        .map(|(i, (r, o))| {
            let e = &o.record;
            let same = (e.cube_x0_m - r.cube_x0_m).abs() < 1e-5
                && (e.cube_y0_m - r.cube_y0_m).abs() < 1e-5
                && (e.shift_dir_rad - r.shift_dir_rad).abs() < 1e-5;
            if !same {
                return Err(Error::decode(
                    &path,
                    format!("row {}: its initial cube or shift direction is not ulag's draw for seed {} (seed base 0)", i + 2, r.seed),
                ));
            }
            Ok(EpisodeComparison {
                mode: r.mode,
                shift_cm: r.shift_cm,
                lag_ms: r.lag_ms,
                seed: r.seed,
                pybullet_success: r.success == 1,
                ulag_success: e.success,
                pybullet_outcome: r.outcome,
                ulag_outcome: e.outcome.name().to_string(),
            })
        })
        .collect()
}

/// Episode agreement of family e, added to `report` as (`shift_lag_oracle`, `held_out`).
pub fn add_oracle_agreement(report: &mut Report, eps: &[EpisodeComparison]) {
    for e in eps {
        report
            .entry(("shift_lag_oracle", "held_out".to_string()))
            .or_default()
            .add(e.pybullet_success == e.ulag_success, None);
    }
}

/// Family e cell by cell, as Markdown: per mode, shift and lag the successes of PyBullet and
/// of ulag and the episodes where they agree.
pub fn oracle_cells_markdown(eps: &[EpisodeComparison]) -> String {
    let mut cells: BTreeMap<(String, i64, i64), [usize; 4]> = BTreeMap::new();
    for e in eps {
        let c = cells
            .entry((
                e.mode.clone(),
                (e.shift_cm * 10.0).round() as i64,
                e.lag_ms.round() as i64,
            ))
            .or_default();
        c[0] += 1;
        c[1] += e.pybullet_success as usize;
        c[2] += e.ulag_success as usize;
        c[3] += (e.pybullet_success == e.ulag_success) as usize;
    }
    let mut md = String::from(
        "| mode | shift (cm) | lag (ms) | episodes | PyBullet successes | ulag successes | agree |\n|---|---|---|---|---|---|---|\n",
    );
    for ((mode, s10, lag), c) in &cells {
        md.push_str(&format!(
            "| {mode} | {} | {lag} | {} | {} | {} | {} |\n",
            *s10 as f64 / 10.0,
            c[0],
            c[1],
            c[2],
            c[3]
        ));
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_centred_grasp_captures_without_moving_the_cube() {
        let cfg = Config::default();
        let r = grasp_at_offset(&cfg, 0.0, 0.0, 0.0, cfg.offsets.approach_m);
        assert!(r.captured, "{r:?}");
        assert_eq!(r.event, Some(GraspEvent::Captured));
        assert!(r.closing_shift_m[0].abs() < 1e-12 && r.closing_shift_m[1].abs() < 1e-12);
    }

    #[test]
    fn a_grasp_beside_the_cube_does_not_capture() {
        let cfg = Config::default();
        // 30 mm along x: the finger axes lie outside the 20 mm half face.
        let r = grasp_at_offset(&cfg, 0.03, 0.0, 0.0, cfg.offsets.approach_m);
        assert!(!r.captured, "{r:?}");
        assert_ne!(r.event, Some(GraspEvent::Captured));
    }

    #[test]
    fn a_sweep_pushes_the_cube_only_when_a_finger_meets_it() {
        let cfg = Config::default();
        // Along x, fingers at y = ±47.5 mm pass either side of the 40 mm cube.
        assert_eq!(sweep(&cfg, 0.005, [-0.1, 0.0], [0.0, 0.0]), 0.0);
        // Along y the leading finger meets the −y face and pushes the cube ahead of it.
        let pushed = sweep(&cfg, 0.005, [0.0, -0.1], [0.0, 0.0]);
        assert!(pushed > PUSH_TOL_M, "{pushed}");
        // Above the cube's top nothing touches it.
        assert_eq!(sweep(&cfg, 0.045, [0.0, -0.1], [0.0, 0.0]), 0.0);
    }

    #[test]
    fn descents_are_clear_between_the_fingers_and_land_on_top_over_the_face() {
        let cfg = Config::default();
        let centred = descent_onto_cube(&cfg, 0.0, 0.0, 0.0);
        assert_eq!(centred.outcome, DescentOutcome::Clear);
        assert_eq!(centred.push_m, 0.0);
        // The open fingers sit 47.5 mm either side of the EE along y: 45 mm puts one over
        // the middle of the top face.
        let over = descent_onto_cube(&cfg, 0.0, 0.045, 0.0);
        assert_eq!(over.outcome, DescentOutcome::LandsOnTop, "{over:?}");
    }

    #[test]
    fn tables_are_compared_case_by_case_per_split() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join(GRASP_CSV),
            "split,fingers,approach_m,dx_m,dy_m,yaw_deg,captured\n\
             fit,independent,0.002,0,0,0,1\n\
             fit,independent,0.002,0.03,0,0,1\n\
             held_out,independent,0.002,0,0,15,1\n\
             fit,coupled,0.002,0,0,0,0\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join(DESCENT_CSV),
            "split,dx_m,dy_m,yaw_deg,outcome,push_m\n\
             fit,0,0,0,clear,0\n\
             held_out,0,0.045,0,lands_on_top,0\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join(SWEEP_CSV),
            "split,axis,lateral_m,tip_h_m,speed_m_s,start_x_m,start_y_m,end_x_m,end_y_m,push_m\n\
             held_out,x,0.0,0.005,0.3,-0.1,0.0,0.0,0.0,0.0\n\
             held_out,x,0.0,0.005,0.1,-0.1,0.0,0.0,0.0,0.0\n\
             held_out,y,0.0,0.005,0.3,0.0,-0.1,0.0,0.0,0.08\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join(STALE_CSV),
            "split,fingers,dx_m,dy_m,yaw_deg,reopen_disp_m,second_captured\n\
             held_out,independent,0,0,0,0,1\n\
             held_out,coupled,0,0,0,0,1\n",
        )
        .unwrap();
        let r = agreement(&compare_cases(&Config::default(), dir.path()).unwrap());
        let st = &r[&("stale_grasp", "held_out".to_string())];
        // The coupled-finger row is another protocol; a centred stale goal is a capture
        // on the first closing, dropped on re-opening, and captured again.
        assert_eq!((st.cases, st.agree), (1, 1));
        // Sweeps at 0.1 m/s are another protocol; along x the open fingers straddle the cube,
        // along y the leading finger pushes it.
        let sw = &r[&("sweep", "held_out".to_string())];
        assert_eq!((sw.cases, sw.agree), (2, 2));
        let fit = &r[&("grasp", "fit".to_string())];
        // The coupled-finger row is another protocol: left out.
        assert_eq!((fit.cases, fit.agree), (2, 1));
        assert_eq!(r[&("grasp", "held_out".to_string())].cases, 1);
        assert_eq!(r[&("descent", "fit".to_string())].agree, 1);
        assert_eq!(r[&("descent", "held_out".to_string())].agree, 1);
    }

    #[test]
    fn an_unknown_descent_outcome_is_an_error_naming_the_table() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join(GRASP_CSV),
            "split,dx_m,dy_m,yaw_deg,captured\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join(DESCENT_CSV),
            "split,dx_m,dy_m,yaw_deg,outcome,push_m\nfit,0,0,0,flew_away,0\n",
        )
        .unwrap();
        let e = compare_cases(&Config::default(), dir.path()).unwrap_err();
        assert!(e.to_string().contains("descent.csv") && e.to_string().contains("flew_away"));
    }
}

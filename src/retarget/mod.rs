//! The retargeting map R(C_stale, C_fresh, state) → (g_pre, g_grasp, g_post) of paper §II-D,
//! its goal geometry (§II-C), the shared vision guard and the two-stage decision (§II-E).
//!
//! Every mode implements [`Retargeter`]; the episode wraps each call in the same guard and
//! the same two-stage waypointing, so modes differ only in the goals they propose.

mod icp;
mod nearest;
mod uar;

pub use icp::IcpRetarget;
pub use nearest::{Nearest, NoRetarget};
pub use uar::{uar_margins, Uar, UarPf};

use nalgebra::{Vector2, Vector3};
use serde::Serialize;

use crate::config::Config;
use crate::error::{Error, Result};
use crate::perception::proxy::Proxy;

/// A retargeting mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// No retargeting: the stale goals are executed unchanged.
    None,
    /// Goals recomputed from the latest valid pose proxy.
    Nearest,
    /// Point-to-point ICP of the stale cloud onto the fresh one; the stale pre-grasp is
    /// transported, grasp and post come from the latest proxy.
    Icp,
    /// Nearest geometry with uncertainty-inflated margins.
    Uar,
    /// A particle-filter belief over the object centre, goals at its mean with UAR margins.
    UarPf,
}

impl Mode {
    /// Every mode, in the paper's order.
    pub const ALL: [Mode; 5] = [Mode::None, Mode::Nearest, Mode::Icp, Mode::Uar, Mode::UarPf];

    /// The mode's name as used on the command line and in CSV files.
    pub fn name(&self) -> &'static str {
        match self {
            Mode::None => "none",
            Mode::Nearest => "nearest",
            Mode::Icp => "icp",
            Mode::Uar => "uar",
            Mode::UarPf => "uar-pf",
        }
    }

    /// The retargeter of this mode. Retargeters are stateless maps; the state they need
    /// (the PF belief, the ICP registration) is computed by batched stages beforehand.
    pub fn retargeter(&self) -> &'static dyn Retargeter {
        match self {
            Mode::None => &NoRetarget,
            Mode::Nearest => &Nearest,
            Mode::Icp => &IcpRetarget,
            Mode::Uar => &Uar,
            Mode::UarPf => &UarPf,
        }
    }
}

impl std::str::FromStr for Mode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Mode::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| Error::UnknownMode(s.to_string()))
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The three task goals (EE positions, world frame, m); orientation is always top-down.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Goals {
    pub pre: [f64; 3],
    pub grasp: [f64; 3],
    pub post: [f64; 3],
}

/// The offsets δ_hover, δ_approach, δ_lift in effect (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Margins {
    pub hover: f64,
    pub approach: f64,
    pub lift: f64,
}

impl Margins {
    /// Table I's nominal offsets.
    pub fn nominal(cfg: &Config) -> Self {
        Self {
            hover: cfg.offsets.hover_m,
            approach: cfg.offsets.approach_m,
            lift: cfg.offsets.lift_m,
        }
    }
}

/// Goals of paper eqs. (2)–(4) for an object-centre estimate `o` (world, m): the top plane
/// is z_top = ô_z + a/2; pre = top + δ_hover, grasp = top − δ_approach, post = top + δ_lift.
pub fn goals_at(cfg: &Config, o: &Vector3<f64>, m: &Margins) -> Goals {
    let top = o.z + cfg.scene.cube_edge_m / 2.0;
    Goals {
        pre: [o.x, o.y, top + m.hover],
        grasp: [o.x, o.y, top - m.approach],
        post: [o.x, o.y, top + m.lift],
    }
}

/// One capture as the retargeters see it.
#[derive(Debug, Clone)]
pub struct Observation {
    /// Control tick of the capture.
    pub tick: u32,
    /// Segmented cloud (world frame, m); empty if the frame was dropped.
    pub cloud: Vec<[f32; 3]>,
    /// Its pose proxy and quality.
    pub proxy: Proxy,
    /// The frame was dropped.
    pub dropped: bool,
}

/// What a retargeter gets: the stale and fresh observations (the fresh one already passed
/// the guard), the goals being executed, the EE position (world, m), and what the batched
/// stages computed for this environment: the ICP registration of the stale cloud onto the
/// fresh one (mode `icp`) and the particle filter's belief after the fresh update (`uar-pf`).
#[derive(Debug, Clone, Copy)]
pub struct RetargetInput<'a> {
    pub stale: &'a Observation,
    pub fresh: &'a Observation,
    pub current: &'a Goals,
    pub ee: [f64; 3],
    pub icp: Option<&'a crate::perception::icp::IcpResult>,
    pub belief: Option<&'a PfReport>,
}

/// The particle filter's state after the fresh update (for `retarget.json` and the CSV).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PfReport {
    pub belief: crate::perception::pf::Belief,
    pub step: crate::perception::pf::PfStepReport,
    pub particles: u32,
}

/// Mode-specific detail of a retarget decision.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RetargetDetail {
    None,
    Icp(crate::perception::icp::IcpResult),
    Pf(PfReport),
}

/// What a retargeter proposes.
#[derive(Debug, Clone, Serialize)]
pub struct RetargetOutput {
    /// The new goals.
    pub goals: Goals,
    /// The object-centre estimate the goals were built from (world, m).
    pub estimate: [f64; 3],
    /// The offsets used.
    pub margins: Margins,
    /// What the mode computed on the way.
    pub detail: RetargetDetail,
}

/// A realisation of the retargeting map, asked for goals exactly once per episode,
/// immediately after the injected lag.
pub trait Retargeter: Send + Sync {
    /// The mode this retargeter implements.
    fn mode(&self) -> Mode;
    /// New goals, or `None` to keep executing the current ones.
    fn retarget(&self, cfg: &Config, input: &RetargetInput<'_>) -> Option<RetargetOutput>;
    /// Whether this mode uses the captures taken every `camera.period_ticks` during the
    /// approach (the PF's belief, ICP's stale cloud). Modes that do not are spared them;
    /// their outcomes are the same either way, because every random draw is keyed by tick.
    fn uses_approach_captures(&self) -> bool {
        false
    }
}

/// The guard's verdict on a fresh capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GuardVerdict {
    /// The fresh proxy is trusted.
    Accepted,
    /// The fresh frame was dropped or its proxy had too few points; fall back.
    NoValidProxy,
    /// The fresh proxy jumped by more than τ_xy or τ_z from the trusted reference.
    Outlier,
}

/// The vision guard of §II-E: compare the fresh proxy with the trusted reference (m).
pub fn guard(cfg: &Config, fresh: &Proxy, reference: &Proxy) -> GuardVerdict {
    if !fresh.valid {
        return GuardVerdict::NoValidProxy;
    }
    let dxy = Vector2::new(
        fresh.center[0] - reference.center[0],
        fresh.center[1] - reference.center[1],
    )
    .norm();
    let dz = (fresh.center[2] - reference.center[2]).abs();
    if dxy > cfg.guard.tau_xy_m || dz > cfg.guard.tau_z_m {
        GuardVerdict::Outlier
    } else {
        GuardVerdict::Accepted
    }
}

/// Why two-stage waypointing fired (or did not).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TwoStageReason {
    /// Direct approach: the correction is small and the path clears the cube's sides.
    Direct,
    /// The XY correction exceeds the jump threshold.
    LargeJump,
    /// A finger would pass within the side margins of the cube on the direct path.
    NearSide,
    /// Two-stage is disabled in the config.
    Disabled,
}

impl TwoStageReason {
    /// True if the UP→XY→DOWN sequence is used.
    pub fn fires(&self) -> bool {
        matches!(self, TwoStageReason::LargeJump | TwoStageReason::NearSide)
    }
}

/// Decide between two-stage and direct for moving from `ee` (opening `width`) to the new
/// grasp, given the cube-centre estimate `est` (all world frame, m). The direct path is the
/// straight line the servo follows; it is sampled every millimetre and a finger that passes
/// below the estimated top plus the side band within `side_proximity` of the estimated
/// cube footprint fires two-stage.
pub fn two_stage_decision(
    cfg: &Config,
    ee: &[f64; 3],
    width: f64,
    old: &Goals,
    new: &Goals,
    est: &[f64; 3],
) -> TwoStageReason {
    if !cfg.two_stage.enabled {
        return TwoStageReason::Disabled;
    }
    let jump = Vector2::new(new.grasp[0] - old.grasp[0], new.grasp[1] - old.grasp[1]).norm();
    if jump > cfg.two_stage.jump_threshold_m {
        return TwoStageReason::LargeJump;
    }
    let a = Vector3::from(*ee);
    let b = Vector3::from(new.grasp);
    let len = (b - a).norm();
    let steps = (len / 1e-3).ceil().max(1.0) as usize;
    let half = cfg.scene.cube_edge_m / 2.0;
    let top = est[2] + half;
    let r = cfg.gripper.finger_radius_m + cfg.two_stage.side_proximity_m;
    let cube = crate::sim::scene::CubePose {
        center: Vector3::from(*est),
        yaw: 0.0,
    };
    // The gripper opens to its maximum before descending.
    let w = width.max(cfg.gripper.max_width_m);
    for i in 0..=steps {
        let p = a + (b - a) * (i as f64 / steps as f64);
        let (tip, _) = crate::sim::contact::finger_z(cfg, p.z);
        if tip >= top + cfg.two_stage.side_band_m {
            continue;
        }
        for f in crate::sim::contact::finger_xy(cfg, &p, w) {
            if crate::sim::contact::push_off_disc(&cube, half, f, r).is_some() {
                return TwoStageReason::NearSide;
            }
        }
    }
    TwoStageReason::Direct
}

//! The retargeting map R(C_stale, C_fresh, state) → (g_pre, g_grasp, g_post) of paper §II-D
//! and its goal geometry (§II-C); the shared vision guard and the two-stage decision (§II-E)
//! sit beside it in [`guard`](mod@guard) and [`two_stage`].
//!
//! Every mode implements [`Retargeter`]; the episode wraps each call in the same guard and
//! the same two-stage waypointing, so modes differ only in the goals they propose and in
//! what they declare they need ([`Needs`]).

pub mod guard;
mod icp;
mod nearest;
pub mod two_stage;
mod uar;

pub use guard::{guard, GuardVerdict};
pub use icp::IcpRetarget;
pub use nearest::{Nearest, NoRetarget};
pub use two_stage::{two_stage_decision, TwoStageReason};
pub use uar::{uar_margins, Uar, UarPf};

use nalgebra::Vector3;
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

/// What a mode needs from the pipeline besides the stale and fresh observations. The
/// pipeline asks for this instead of testing which mode an episode runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Needs {
    /// The mode proposes new goals at all; `false` keeps the stale goals (and the retarget
    /// report says so).
    pub retargets: bool,
    /// The captures taken every `camera.period_ticks` during the approach (they refresh
    /// C_stale and feed the PF). Modes that do not need them are spared them; their
    /// outcomes are the same either way, because every random draw is keyed by tick.
    pub approach_captures: bool,
    /// The batched ICP registration of the stale cloud onto the fresh one
    /// ([`RetargetInput::icp`]).
    pub icp_registration: bool,
    /// A particle-filter belief, initialised at the plan capture and updated at every valid
    /// capture after it ([`RetargetInput::belief`]).
    pub pf_belief: bool,
}

/// A realisation of the retargeting map, asked for goals exactly once per episode,
/// immediately after the injected lag.
pub trait Retargeter: Send + Sync {
    /// What the pipeline must compute for this mode.
    fn needs(&self) -> Needs;
    /// New goals, or `None` to keep executing the current ones.
    fn retarget(&self, cfg: &Config, input: &RetargetInput<'_>) -> Option<RetargetOutput>;
}

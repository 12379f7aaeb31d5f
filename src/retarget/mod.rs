//! The retargeting map R(C_stale, C_fresh, state) → (g_pre, g_grasp, g_post) of paper §II-D
//! and its goal geometry (§II-C); the shared vision guard and the two-stage decision (§II-E)
//! sit beside it in [`guard`](mod@guard) and [`two_stage`].
//!
//! Every mode implements [`Retargeter`] (or, keeping a state per episode,
//! [`StatefulRetargeter`]; or, asked once per tick for all its environments updating then,
//! [`BatchRetargeter`]); the episode wraps each call in the same guard and the same two-stage
//! waypointing, so modes differ only in the goals they propose, the state they keep and what
//! they declare they need ([`Needs`]).

mod batch;
pub mod guard;
mod icp;
mod mode;
mod nearest;
pub mod two_stage;
mod uar;
mod uar_pf_cv;

pub(crate) use batch::Stateful;
pub use batch::{BatchRetargeter, EpisodeState, StatefulRetargeter};
pub use guard::{guard, GuardVerdict};
pub use icp::IcpRetarget;
pub use mode::{CustomName, Mode, Retargeters};
pub use nearest::{Nearest, NoRetarget};
pub use two_stage::{two_stage_decision, Reaim, TwoStageReason};
pub use uar::{uar_margins, Uar, UarPf};
pub use uar_pf_cv::{time_to_contact_s, UarPfCv};

use nalgebra::Vector3;
use serde::Serialize;

use crate::config::Config;
use crate::perception::proxy::Proxy;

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
    /// Capture time t_j and arrival time a_j (s since the episode's start): on demand both
    /// are the start of the capture's tick; for a stream, the frame's capture instant and the
    /// instant it arrived after its latency and queueing (it is used from the first tick
    /// starting at or after it).
    pub capture_s: f64,
    pub arrival_s: f64,
    /// Segmented cloud (world frame, m); empty if the frame was dropped.
    pub cloud: Vec<[f32; 3]>,
    /// Its pose proxy and quality.
    pub proxy: Proxy,
    /// The frame was dropped.
    pub dropped: bool,
}

/// What a retargeter gets, for one environment, at an update (world frame, m, throughout):
/// on demand, the one update right after the lag; for a stream, the update from the first
/// frame captured after the trigger (`once`) or from each frame that arrives (`every-frame`).
/// Built-in and custom modes get the same input.
#[derive(Debug, Clone, Copy)]
pub struct RetargetInput<'a> {
    /// The episode: its mode, shift, lag, camera and seed (with `seed_base`, its identity).
    pub episode: &'a crate::pipeline::EpisodeSpec,
    /// Which update of the episode this is: 0 for the first the guard let through, then 1, 2, …
    pub update_index: u32,
    /// The time now (s since the episode's start): the start of the update's tick.
    pub now_s: f64,
    /// C_stale: the last valid capture before the trigger (refreshed during the approach
    /// for modes that ask for [`Needs::approach_captures`]); its cloud and pose proxy.
    pub stale: &'a Observation,
    /// C_fresh: the capture right after the lag (for a stream, the newest frame that arrived),
    /// already accepted by the vision guard.
    pub fresh: &'a Observation,
    /// The guard's trusted reference: the estimate the goals in force were built from.
    pub trusted: &'a Proxy,
    /// The goals being executed (pre, grasp, post).
    pub current: &'a Goals,
    /// The goals in force at the trigger, made from the stale capture (pre, grasp, post): on
    /// demand and under `once` the same as `current`; under `every-frame` a retargeter that
    /// corrects the stale goals (as `icp` transports the stale pre-grasp) starts from these,
    /// not from an earlier update's.
    pub stale_goals: &'a Goals,
    /// Table I's nominal offsets δ_hover, δ_approach, δ_lift (`[offsets]` of the config).
    pub nominal: Margins,
    /// The EE position now.
    pub ee: [f64; 3],
    /// The batched ICP registration of the stale cloud onto the fresh one, if the mode asks
    /// for [`Needs::icp_registration`] (`None` otherwise).
    pub icp: Option<&'a crate::perception::icp::IcpResult>,
    /// The particle filter's belief after the fresh update, if the mode asks for
    /// [`Needs::pf_belief`] (`None` otherwise).
    pub belief: Option<&'a PfReport>,
}

/// The particle filter's state after the fresh update (for `retarget.json` and the CSV).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PfReport {
    /// The belief over the object centre at the fresh frame's capture.
    pub belief: crate::perception::pf::Belief,
    pub step: crate::perception::pf::PfStepReport,
    pub particles: u32,
    /// The constant-velocity filter's velocity belief ([`Needs::pf_velocity`]; `None` for
    /// the random-walk filter, and then not written).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity: Option<crate::perception::pf_cv::VelocityBelief>,
    /// How far ahead of the fresh frame's capture the retargeter predicted the belief (s;
    /// `uar-pf-cv`'s lead; `None`, and not written, where no retargeter led it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lead_s: Option<f64>,
}

/// Mode-specific detail of a retarget decision.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RetargetDetail {
    None,
    Icp(crate::perception::icp::IcpResult),
    Pf(PfReport),
}

/// What a retargeter proposes. The pipeline then decides two-stage or direct from the goals
/// and the estimate, exactly as for the built-in modes.
#[derive(Debug, Clone, Serialize)]
pub struct RetargetOutput {
    /// The new goals (world, m).
    pub goals: Goals,
    /// The object-centre estimate the goals were built from (world, m); the two-stage
    /// decision tests the finger paths against a cube centred here.
    pub estimate: [f64; 3],
    /// The offsets used (m; reported, not applied again).
    pub margins: Margins,
    /// What the mode computed on the way (an ICP registration or a PF report fills the
    /// `icp_*` or `pf_*` columns of `episodes.csv`).
    pub detail: RetargetDetail,
}

impl RetargetOutput {
    /// Refuse goals, an estimate or margins holding a NaN or an infinity, naming the first.
    pub fn check(&self) -> std::result::Result<(), String> {
        let g = &self.goals;
        let m = &self.margins;
        let values: [(&str, &[f64]); 5] = [
            ("goals.pre", &g.pre),
            ("goals.grasp", &g.grasp),
            ("goals.post", &g.post),
            ("estimate", &self.estimate),
            ("margins", &[m.hover, m.approach, m.lift]),
        ];
        match values
            .iter()
            .find(|(_, v)| v.iter().any(|x| !x.is_finite()))
        {
            Some((name, v)) => Err(format!("{name} = {v:?}; every value must be finite")),
            None => Ok(()),
        }
    }
}

/// What a mode needs from the pipeline besides the stale and fresh observations. The
/// pipeline asks for this instead of testing which mode an episode runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Needs {
    /// The mode proposes new goals at all; `false` keeps the stale goals (and the retarget
    /// report says so).
    pub retargets: bool,
    /// The captures taken during the approach: every `camera.period_ticks` on demand, every
    /// frame captured before the trigger with a stream (they refresh C_stale and feed the PF).
    /// Modes that do not need them are spared them; their outcomes are the same either way,
    /// because every random draw is keyed by tick or frame.
    pub approach_captures: bool,
    /// The batched ICP registration of the stale cloud onto the fresh one
    /// ([`RetargetInput::icp`]).
    pub icp_registration: bool,
    /// A particle-filter belief, initialised at the plan capture and updated at every valid
    /// capture after it ([`RetargetInput::belief`]).
    pub pf_belief: bool,
    /// With `pf_belief`: the constant-velocity filter (`[pf_cv]`), whose particles carry a
    /// planar velocity and which weighs each frame at its capture time, instead of the
    /// random walk; [`PfReport::velocity`] holds its velocity belief.
    pub pf_velocity: bool,
}

/// A realisation of the retargeting map, asked for goals at each of an episode's updates.
///
/// When it is asked depends on the episode's camera ([`crate::sim::stream::StreamParams`]):
/// on demand (the paper's protocol) and with `stream.updates = once`, once per episode, at
/// the one update after the lag or from the first frame captured after the trigger; with
/// `stream.updates = every-frame`, once per frame that arrives and passes the guard, until
/// the pads close on goals that came from an update. [`RetargetInput::update_index`] counts
/// the episode's updates (0 for the first), [`RetargetInput::now_s`] is the time now and
/// each observation's [`Observation::capture_s`] and [`Observation::arrival_s`] say how old
/// it is (s since the episode's start), and [`RetargetInput::episode`] names the episode, so
/// a retargeter can be lag-aware.
///
/// This is also the extension point for retargeters from outside the crate: implement it,
/// add it to a model under a name of your own ([`crate::Model::with_retargeter`]), and run
/// [`Mode::custom`] episodes or grids with that model next to the built-in modes. The vision
/// guard runs before [`Retargeter::retarget`] is asked (a rejected capture never reaches
/// it), the two-stage decision and the replanning after it, and the batched ICP and PF stages
/// run for it when [`Retargeter::needs`] asks for them, all exactly as for the built-in
/// modes; its results are written under its name. `examples/custom_retargeter.rs` is a
/// complete example. A retargeter is shared by every environment of a batch, so it must not
/// carry state from one call to the next in itself (interior mutability), or the paired
/// design and determinism are lost: its answer is a function of its input. A retargeter that
/// needs memory across an episode's updates (a filter of its own, a count of the frames seen)
/// implements [`StatefulRetargeter`] instead, whose per-episode state the pipeline keeps.
/// The pipeline asks a `Retargeter` through the blanket [`BatchRetargeter`] implementation,
/// once per environment; a retargeter that runs best vectorised (the Python package's)
/// implements [`BatchRetargeter`] itself.
pub trait Retargeter: Send + Sync {
    /// What the pipeline must compute for this mode; asked once per episode, when its batch
    /// is built.
    fn needs(&self) -> Needs;
    /// New goals, or `None` to keep executing the current ones. Goals holding a NaN or an
    /// infinity end the run with [`crate::Error::BadGoals`], naming the mode and episode.
    fn retarget(&self, cfg: &Config, input: &RetargetInput<'_>) -> Option<RetargetOutput>;
}

//! The state of one environment: robot, cube and perception, why a capture was taken and
//! what the contact stage saw. [`super::batch::BatchState`] holds one row of each per environment.

use serde::Serialize;

use crate::perception::proxy::Proxy;
use crate::retarget::Observation;
use crate::sim::conveyor::Conveyor;
use crate::sim::robot::JointVec;
use crate::sim::scene::CubePose;

/// Robot state of one environment.
#[derive(Debug, Clone, Copy)]
pub struct RobotState {
    /// Joint angles (rad).
    pub q: JointVec,
    /// EE position from FK (world, m), now and one tick ago.
    pub ee: [f64; 3],
    pub ee_prev: [f64; 3],
    /// Pad opening (m), now and one tick ago, and its commanded value.
    pub width: f64,
    pub width_prev: f64,
    pub width_target: f64,
    /// The servo's commanded EE position this tick (world, m).
    pub cmd: [f64; 3],
    /// Path length of the EE so far (m).
    pub travel: f64,
}

/// Cube state of one environment.
#[derive(Debug, Clone, Copy)]
pub struct CubeState {
    pub pose: CubePose,
    /// Captured by the gripper; it then sits at EE + `offset`.
    pub held: bool,
    pub offset: [f64; 3],
    /// Contact ignores the cube until the gripper opens again (after an under-reach).
    pub ignore_until_open: bool,
    /// The last closing reached the cube with this event.
    pub close_event: Option<crate::sim::contact::GraspEvent>,
    /// Consecutive ticks the descent was blocked on the cube's top.
    pub blocked_ticks: u32,
    /// The cube's velocity from a push in the last tick (world xy, m/s): it coasts on once
    /// the hand lets go ([`crate::sim::contact::step`]).
    pub push_v: [f64; 2],
    /// The belt carrying the cube: `None` for a still cube, and from the tick the hand or a
    /// pad first touches it on (the contact model alone moves it then).
    pub conveyor: Option<Conveyor>,
    /// The cube's centre in the grasp frame (the EE's: x along the pads' width, y along the
    /// closing; m) when a finger pad first touched it, `None` before.
    pub pad_contact_m: Option<[f64; 2]>,
}

/// Why a capture is taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CapturePurpose {
    /// The first capture, repeated every tick until its proxy is valid: the plan comes from it.
    Plan,
    /// During the approach, for modes that need them (on demand every `camera.period_ticks`,
    /// with a stream each frame captured before the trigger):
    /// refreshes C_stale and feeds the PF.
    Approach,
    /// C_fresh: on demand the capture after the lag, taken at the start of the retarget tick;
    /// with a stream, a frame captured after the trigger that the update policy takes.
    Fresh,
}

impl CapturePurpose {
    /// The name written to frame dumps: "plan", "approach" or "fresh".
    pub fn name(&self) -> &'static str {
        match self {
            CapturePurpose::Plan => "plan",
            CapturePurpose::Approach => "approach",
            CapturePurpose::Fresh => "fresh",
        }
    }
}

impl std::fmt::Display for CapturePurpose {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Perception state of one environment.
#[derive(Default)]
pub struct PerceptionState {
    /// The last valid capture before the trigger: C_stale.
    pub stale: Option<Observation>,
    /// The capture after the lag: C_fresh.
    pub fresh: Option<Observation>,
    /// The trusted reference of the guard (the estimate the goals in force came from).
    pub trusted: Option<Proxy>,
    /// Cube points of every capture, in order.
    pub points_per_capture: Vec<u32>,
    /// Points of the fresh capture's cloud (0 without one), kept when the cloud is freed.
    pub fresh_points: u32,
}

impl PerceptionState {
    /// Free the clouds of `stale` and `fresh`, which nothing reads once an episode's updates
    /// are over (frame dumps keep copies of their own); proxies and counts stay.
    pub fn release_clouds(&mut self) {
        for o in [&mut self.stale, &mut self.fresh].into_iter().flatten() {
            o.cloud = Vec::new();
        }
    }

    /// Keep a capture taken for `purpose`: a valid plan capture's proxy becomes the trusted
    /// reference of the guard, and the capture C_stale; a valid approach capture refreshes C_stale; the
    /// fresh capture is kept whatever its proxy (the guard judges it). Invalid plan and
    /// approach captures are dropped.
    pub fn store(&mut self, purpose: CapturePurpose, obs: Observation) {
        match purpose {
            CapturePurpose::Plan => {
                if obs.proxy.valid {
                    self.trusted = Some(obs.proxy);
                    self.stale = Some(obs);
                }
            }
            CapturePurpose::Approach => {
                if obs.proxy.valid {
                    self.stale = Some(obs);
                }
            }
            CapturePurpose::Fresh => {
                self.fresh_points = obs.cloud.len() as u32;
                self.fresh = Some(obs);
            }
        }
    }
}

/// What the contact stage saw in one tick, as written to traces. Where several apply in one
/// tick the later check wins: top, then push, then grasp or pads, then table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactFlag {
    /// No contact.
    None,
    /// The cube is held and follows the EE.
    Held,
    /// A finger rests on the cube's top: the descent is blocked.
    Top,
    /// The gripper pushed the cube sideways.
    Push,
    /// A closing reached the cube (captured, under-reach or edge pinch).
    Grasp,
    /// The closing pads centred the cube without grasping it yet.
    Pads,
    /// The finger tips rest on the table.
    Table,
}

impl ContactFlag {
    /// The name written to traces.
    pub fn name(&self) -> &'static str {
        match self {
            ContactFlag::None => "none",
            ContactFlag::Held => "held",
            ContactFlag::Top => "top",
            ContactFlag::Push => "push",
            ContactFlag::Grasp => "grasp",
            ContactFlag::Pads => "pads",
            ContactFlag::Table => "table",
        }
    }
}

impl std::fmt::Display for ContactFlag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

//! One typed configuration for the whole simulator: the paper's Table I and every default of
//! the design (servo, tolerances, offsets, guard, camera, sensor, contact, timeouts).
//!
//! Units: metres, radians, seconds unless a key's suffix says otherwise (`_deg`, `_ms`,
//! `_px`, `_hz`). Frames: world z up, table top at z = 0, robot base at `scene.robot_base_m`.
//!
//! A config is loaded from TOML (every key optional, missing keys keep their defaults),
//! overridden per key with `section.key=value`, and validated: unknown keys and out-of-range
//! values are errors that name the key and the allowed range.

use serde::{Deserialize, Serialize};

mod overrides;
mod validate;

/// The full configuration. `Config::default()` is the documented default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub scene: SceneConfig,
    pub robot: RobotConfig,
    pub servo: ServoConfig,
    pub gripper: GripperConfig,
    pub offsets: OffsetsConfig,
    pub two_stage: TwoStageConfig,
    pub guard: GuardConfig,
    pub perception: PerceptionConfig,
    pub camera: CameraConfig,
    pub sensor: SensorConfig,
    pub contact: ContactConfig,
    pub episode: EpisodeConfig,
    pub icp: IcpConfig,
    pub uar: UarConfig,
    pub pf: PfConfig,
}

/// The table, the cube and where things are (world frame, metres).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// Cube edge a (m). Paper Table I: 0.04.
    pub cube_edge_m: f64,
    /// Centre of the square the initial cube centre is drawn from (world x, y; m). Each
    /// element lies within ±(`table_half_extent_m` − `reach_radius_m`): the reach disc stays
    /// on the table.
    pub workspace_center_m: [f64; 2],
    /// Half-size of that square (m): the initial centre is uniform in centre ± this.
    pub init_half_size_m: f64,
    /// Radius around `workspace_center_m` that the robot reaches top-down at every task
    /// height (m). A shift that could leave this disc is rejected.
    pub reach_radius_m: f64,
    /// Initial cube yaw is uniform in ± this (rad). 0 = axis-aligned cubes.
    pub cube_yaw_max_rad: f64,
    /// The table top is the square ± this around the world origin, at z = 0 (m).
    pub table_half_extent_m: f64,
    /// Robot base position in the world (m). panda-gym places it at (−0.6, 0, 0). x, y lie
    /// within ±`table_half_extent_m`, z within ±1 m of the table top.
    pub robot_base_m: [f64; 3],
    /// Where the cube is placed (world x, y; m); the cube is released above it. Each
    /// element lies within ±(`table_half_extent_m` − `cube_edge_m`/2): on the table.
    pub place_xy_m: [f64; 2],
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            cube_edge_m: 0.04,
            workspace_center_m: [0.0, 0.0],
            init_half_size_m: 0.04,
            reach_radius_m: 0.16,
            cube_yaw_max_rad: 0.0,
            table_half_extent_m: 0.8,
            robot_base_m: [-0.6, 0.0, 0.0],
            place_xy_m: [0.0, 0.15],
        }
    }
}

/// Franka Panda kinematics and the damped-least-squares IK.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Neutral joint configuration (rad); the episode starts here. Each joint lies within
    /// its limits `crate::sim::robot::JOINT_LIMITS`.
    pub neutral_q_rad: [f64; 7],
    /// DLS damping λ (m-equivalent); larger is more robust near singularities, slower.
    pub ik_damping: f64,
    /// IK iterations per control tick at most (warm-started from the last q).
    pub ik_max_iters: u32,
    /// IK stops when the position error is below this (m).
    pub ik_tolerance_m: f64,
    /// IK stops only when the orientation error is also below this (rad).
    pub ik_orientation_tolerance_rad: f64,
    /// Gain of the null-space pull towards the neutral posture (once per solve, i.e. per tick; 0 = off).
    pub ik_nullspace_gain: f64,
    /// A target the IK misses by more than this (m) makes the episode `unreachable`.
    pub unreachable_tolerance_m: f64,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            neutral_q_rad: [0.0, 0.41, 0.0, -1.85, 0.0, 2.26, 0.79],
            ik_damping: 0.02,
            ik_max_iters: 30,
            ik_tolerance_m: 1e-6,
            ik_orientation_tolerance_rad: 1e-5,
            ik_nullspace_gain: 0.05,
            unreachable_tolerance_m: 2e-3,
        }
    }
}

/// The unchanged first-order Cartesian servo of paper §II-F and its arrival tolerances.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServoConfig {
    /// Control rate (Hz). Paper: 100.
    pub rate_hz: f64,
    /// Δmax: the largest EE displacement per tick (m).
    pub max_step_m: f64,
    /// Arrival tolerance ε_xy for ordinary waypoints (m). Table I: 15 mm.
    pub arrival_xy_m: f64,
    /// Arrival tolerance ε_z for ordinary waypoints (m). Table I: 10 mm.
    pub arrival_z_m: f64,
    /// Arrival tolerance ε_xy at the grasp (direct-grasp, m). Table I: 5 mm.
    pub direct_xy_m: f64,
    /// Arrival tolerance ε_z at the grasp (direct-grasp, m). Table I: 6 mm.
    pub direct_z_m: f64,
}

impl Default for ServoConfig {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            max_step_m: 0.003,
            arrival_xy_m: 0.015,
            arrival_z_m: 0.010,
            direct_xy_m: 0.005,
            direct_z_m: 0.006,
        }
    }
}

/// The parallel gripper: geometry (in the EE frame, top-down) and speed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperConfig {
    /// Opening between the finger pads when fully open (m). Panda: 0.08.
    pub max_width_m: f64,
    /// Opening/closing speed of the pad gap (m/s).
    pub speed_m_s: f64,
    /// The paper's "finger radius" (m), a parameter of its two-stage test only (Table I:
    /// 7.5 mm): the direct path is refused where a disc of this radius plus
    /// `two_stage.side_proximity_m` at a finger would touch the cube. Contact and rendering
    /// use the pad geometry below.
    pub finger_radius_m: f64,
    /// Half width of a finger pad along the hand x axis (world x when top-down; m). Panda
    /// (`meshes/collision/finger.obj` at the tip, as PyBullet collides with it): 8.7 mm.
    pub pad_half_width_m: f64,
    /// Thickness of a finger along the closing axis (hand y, world y top-down), from its inner
    /// pad face outwards (m). Panda collision mesh at the tip: 14 mm.
    pub pad_thickness_m: f64,
    /// Finger length from tip to the hand (m).
    pub finger_length_m: f64,
    /// How far the finger tips reach below the EE (grasp-frame) point (m). Panda
    /// (`panda_grasptarget` and the finger collision mesh, measured in PyBullet): 7.25 mm.
    pub finger_tip_below_ee_m: f64,
    /// Half extents of the hand box (x, y, z; m), in the EE frame; the box sits on the
    /// finger tops. Each in 0.005 ..= 0.3 m.
    pub hand_half_extents_m: [f64; 3],
}

impl Default for GripperConfig {
    fn default() -> Self {
        Self {
            max_width_m: 0.08,
            speed_m_s: 0.2,
            finger_radius_m: 0.0075,
            pad_half_width_m: 0.0087,
            pad_thickness_m: 0.014,
            finger_length_m: 0.05,
            finger_tip_below_ee_m: 0.00725,
            hand_half_extents_m: [0.03, 0.1, 0.03],
        }
    }
}

/// Waypoint offsets of paper §II-C (Table I) and the vertical clearance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OffsetsConfig {
    /// δ_hover: pre-grasp height above the cube's top plane (m). Table I: 30 mm.
    pub hover_m: f64,
    /// δ_approach: grasp depth below the top plane (m). Table I: 2 mm.
    pub approach_m: f64,
    /// δ_lift: post-lift height above the top plane (m). Table I: 80 mm.
    pub lift_m: f64,
    /// Vertical clearance added above the hover height for two-stage's z_safe (m). Table I: 1 cm.
    pub clearance_m: f64,
}

impl Default for OffsetsConfig {
    fn default() -> Self {
        Self {
            hover_m: 0.030,
            approach_m: 0.002,
            lift_m: 0.080,
            clearance_m: 0.010,
        }
    }
}

/// Two-stage (UP→XY→DOWN) activation, paper §II-E and Table I.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TwoStageConfig {
    /// Use two-stage waypointing at all (false = always direct).
    pub enabled: bool,
    /// XY correction above which two-stage fires (m). Table I: 30 mm.
    pub jump_threshold_m: f64,
    /// Band above the cube's top within which a finger counts as "beside" the cube (m). Table I: 2 mm.
    pub side_band_m: f64,
    /// A finger passing closer than this to a cube side fires two-stage (m). Table I: 3 mm.
    pub side_proximity_m: f64,
}

impl Default for TwoStageConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            jump_threshold_m: 0.030,
            side_band_m: 0.002,
            side_proximity_m: 0.003,
        }
    }
}

/// The vision guard of paper §II-E.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuardConfig {
    /// Reject a fresh proxy whose XY jump from the trusted reference exceeds this (m). Table I: 0.45.
    pub tau_xy_m: f64,
    /// Reject a fresh proxy whose z jump exceeds this (m). Table I: 0.45.
    pub tau_z_m: f64,
}

impl Default for GuardConfig {
    fn default() -> Self {
        Self {
            tau_xy_m: 0.45,
            tau_z_m: 0.45,
        }
    }
}

/// Pose proxy and cloud quality, paper §II-B.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionConfig {
    /// A clipped cloud with fewer points than this gives an invalid proxy.
    pub min_points: u32,
    /// Lower percentile of the per-axis clipping (percent). Paper: 1.
    pub clip_low_pct: f64,
    /// Upper percentile of the per-axis clipping (percent). Paper: 99.
    pub clip_high_pct: f64,
    /// Oracle perception (`--profile oracle`, with a clean sensor): every capture sees the
    /// table and the cube alone (the robot is left out of the rendered scene, so nothing
    /// occludes the cube) and its proxy is valid and centred on the true cube pose (world, m),
    /// whatever the cloud; the proxy's dispersions σ_xy, σ_z are still measured from that
    /// cloud (0 where it has too few points). It separates a mode's perception failures from
    /// its control and contact failures.
    pub oracle: bool,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            min_points: 30,
            clip_low_pct: 1.0,
            clip_high_pct: 99.0,
            oracle: false,
        }
    }
}

/// The fixed pinhole depth camera (OpenCV convention: x right, y down, z forward).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Image width (px).
    pub width_px: u32,
    /// Image height (px).
    pub height_px: u32,
    /// Vertical field of view (degrees). Paper: 60.
    pub fov_y_deg: f64,
    /// Camera centre in the world (m); each element within ±10 m.
    pub position_m: [f64; 3],
    /// World point on the optical axis (m); each element within ±10 m, and not the camera
    /// centre nor straight above or below it.
    pub look_at_m: [f64; 3],
    /// Depths below this are invalid (m).
    pub near_m: f64,
    /// Depths beyond this are invalid (m).
    pub far_m: f64,
    /// Capture period during the approach (ticks): the camera also captures every this
    /// many ticks before the trigger (the stale cloud is the last of them).
    pub period_ticks: u32,
    /// Pixels added around the cube's projected bounding box when raycasting only the
    /// region of interest.
    pub roi_margin_px: u32,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width_px: 640,
            height_px: 480,
            fov_y_deg: 60.0,
            position_m: [0.35, 0.5, 0.5],
            look_at_m: [0.0, 0.0, 0.0],
            near_m: 0.1,
            far_m: 3.0,
            period_ticks: 10,
            roi_margin_px: 3,
        }
    }
}

/// The depth-sensor model (DESIGN §2). `SensorConfig::clean()` turns every effect off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Depth noise σ at zero distance (m): σ(d) = base + quad·d².
    pub depth_noise_base_m: f64,
    /// Quadratic growth of the depth noise σ with z-depth d (m per m²).
    pub depth_noise_quad_per_m: f64,
    /// Probability that a pixel has no valid depth.
    pub invalid_pixel_prob: f64,
    /// Probability that a cube pixel on the silhouette is labelled background.
    pub seg_drop_prob: f64,
    /// Probability that a non-cube pixel next to the silhouette is labelled cube.
    pub seg_spurious_prob: f64,
    /// Probability that a whole frame is dropped.
    pub frame_dropout_prob: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            depth_noise_base_m: 0.001,
            depth_noise_quad_per_m: 0.002,
            invalid_pixel_prob: 0.005,
            seg_drop_prob: 0.1,
            seg_spurious_prob: 0.05,
            frame_dropout_prob: 0.02,
        }
    }
}

impl SensorConfig {
    /// The `clean` profile: a perfect depth camera and segmentation.
    pub fn clean() -> Self {
        Self {
            depth_noise_base_m: 0.0,
            depth_noise_quad_per_m: 0.0,
            invalid_pixel_prob: 0.0,
            seg_drop_prob: 0.0,
            seg_spurious_prob: 0.0,
            frame_dropout_prob: 0.0,
        }
    }
}

/// The simplified quasi-static contact model (DESIGN §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactConfig {
    /// How far the squeezed pads sink into the cube's outline (m): the depth of the contact
    /// patch on each pad. Measured in PyBullet (panda-gym's finger contact stiffness): a
    /// centred grasp closes to a 30.9 mm gap on the 40 mm cube, 4.5 mm per pad.
    pub pad_penetration_m: f64,
    /// Closing captures the cube only if, on both pads, the patch where the cube's outline
    /// lies within `pad_penetration_m` of its extreme (along world y, inside the pad's x
    /// band) is at least this long along world x (m); less, but touching, is an edge pinch.
    /// Fit: the yaw-0° PyBullet grasps allow 3.7 ..= 8.7 mm (the face left under the pad at
    /// 25 and 20 mm offsets); 6.2 mm is the middle.
    pub capture_min_patch_m: f64,
    /// ... and the pads overlap the cube by at least this much in z (m); less is an
    /// under-reach (the pads slip over the top). Fit: PyBullet's grasp-depth variant holds
    /// the cube with 5.0 mm of pad on its sides and drops it with 4.0 mm; 4.5 mm between.
    pub capture_min_overlap_z_m: f64,
    /// A finger descending onto the cube whose footprint overlaps the cube's by at most this
    /// (the minimal separating translation, m) slides off and pushes the cube instead of
    /// landing on its top. Fit: every value in 5.1 ..= 8 mm gives the best agreement on the
    /// yaw-0° PyBullet descents (93.9 %); 6.5 mm is the middle.
    pub edge_slip_m: f64,
    /// A pad that slides off the cube's edge while descending kicks the cube this much
    /// further than the overlap along its push (m). Measured: the median, over the yaw-0°
    /// slide-offs of the PyBullet descent table (fit split), of PyBullet's push minus the
    /// overlap: 2.5 mm.
    pub slide_kick_m: f64,
    /// Coulomb friction between the cube and the table: a pushed cube coasts
    /// v² / (2 μ g) once the hand stops touching it. panda-gym: lateral friction 0.5 on the
    /// cube and on the table, combined by Bullet as their product, 0.25.
    pub cube_table_friction: f64,
    /// A lateral push larger than this (m, summed over the episode) is a side-contact event.
    pub push_event_m: f64,
    /// A descent blocked on the cube's top this many consecutive ticks (outside the lag)
    /// ends the episode as a jam.
    pub jam_abort_ticks: u32,
}

impl Default for ContactConfig {
    fn default() -> Self {
        Self {
            pad_penetration_m: 0.0045,
            capture_min_patch_m: 0.0062,
            capture_min_overlap_z_m: 0.0045,
            edge_slip_m: 0.0065,
            slide_kick_m: 0.0025,
            cube_table_friction: 0.25,
            push_event_m: 0.001,
            jam_abort_ticks: 50,
        }
    }
}

/// Episode control: timeouts and success.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EpisodeConfig {
    /// The episode times out after this many control ticks: 10 ..= [`EPISODE_MAX_TICKS`].
    pub max_ticks: u32,
    /// Success: the released cube's centre lies within this XY distance of the place
    /// target (m).
    pub place_tolerance_m: f64,
    /// Ticks the initial plan may wait for a valid first capture (dropouts, occlusion).
    pub initial_capture_ticks: u32,
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            max_ticks: 1500,
            place_tolerance_m: 0.02,
            initial_capture_ticks: 20,
        }
    }
}

/// Largest `episode.max_ticks`: 100 000 ticks are 1000 s at 100 Hz (100 s at the fastest
/// `servo.rate_hz`, 1000 Hz), far beyond a pick and place (default 1500 ticks, 15 s); a
/// larger cap only lets an episode that cannot finish run for hours.
pub const EPISODE_MAX_TICKS: u32 = 100_000;

/// Largest `icp.max_iters`. The paper caps ICP at I ≤ 30 (Open3D's default); 1000 leaves
/// room to study the cap while keeping one registration's cost bounded (each iteration is a
/// nearest-neighbour pass over the cloud).
pub const ICP_MAX_ITERS: u32 = 1000;

/// Point-to-point ICP (paper §II-D.2, Open3D semantics).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IcpConfig {
    /// Maximum correspondence distance (m): farther pairs are rejected as outliers. 3 cm is
    /// under the cube's edge, so a wrong face cannot pair up, and over the proxy noise.
    /// Range 0.001 ..= 0.5 m: at 0 no pair is kept (every registration falls back), and
    /// 0.5 m already spans the whole reachable workspace (`scene.reach_radius_m` ≤ 0.25 m).
    pub max_dist_m: f64,
    /// Iteration cap. Paper: I ≤ 30 (Open3D's default). Range 1 ..= [`ICP_MAX_ITERS`]
    /// (0 would never apply a rigid update).
    pub max_iters: u32,
    /// Early stop when both |Δfitness| and |Δinlier_rmse| fall below this. Open3D: 1e-6.
    /// Range 1e-12 ..= 0.01 (fitness is a fraction in [0, 1]: a larger tolerance stops after
    /// the first update; 0 would stop only on exact equality).
    pub tolerance: f64,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self {
            max_dist_m: 0.03,
            max_iters: 30,
            tolerance: 1e-6,
        }
    }
}

/// Uncertainty-aware margins, δ' = clip(δ0 + λ·σ_xy) (paper §II-C, §II-D.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UarConfig {
    /// Margin slope λ (m of margin per m of σ_xy). A clean 4 cm cube cloud has
    /// σ_xy ≈ a/√12 ≈ 11.5 mm, so λ = 0.5 adds ≈ 6 mm of hover clearance and grasp depth;
    /// noisier or biased clouds (spurious pixels widen the spread) add more, up to the clamps.
    /// Range 0 ..= 10 (0 = the nominal offsets; a negative slope would be clamped away).
    pub lambda: f64,
    /// Upper clamp of δ_hover (m); the lower clamp is `offsets.hover_m`. Range
    /// `offsets.hover_m` ..= 0.2 m (the largest `offsets.hover_m`).
    pub hover_max_m: f64,
    /// Upper clamp of δ_approach (m); the lower clamp is `offsets.approach_m`. 12 mm keeps
    /// the finger tips above the table and the grasp above the cube's centre. Range
    /// `offsets.approach_m` ..= `scene.cube_edge_m`/2.
    pub approach_max_m: f64,
    /// Upper clamp of δ_lift (m; the lift uses λ/2); the lower clamp is `offsets.lift_m`.
    /// Range `offsets.lift_m` ..= 0.3 m (the largest `offsets.lift_m`).
    pub lift_max_m: f64,
}

impl Default for UarConfig {
    fn default() -> Self {
        Self {
            lambda: 0.5,
            hover_max_m: 0.05,
            approach_max_m: 0.012,
            lift_max_m: 0.1,
        }
    }
}

/// Particles per environment, inclusive range accepted by `pf.particles` on every backend
/// (the paper's N ∈ [64, 128]; the WGSL PF kernel holds at most 128: 32 invocations × 4).
pub const PF_PARTICLES: std::ops::RangeInclusive<u32> = 64..=128;

/// The particle filter of UAR-PF (paper §II-D.4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PfConfig {
    /// Particles N per environment. Paper: N ∈ [64, 128]; range [`PF_PARTICLES`].
    pub particles: u32,
    /// Process-noise floor σ per update in x, y (m). Range 0 ..= 0.05 m (0 = none; more
    /// than the largest cube's size per update makes the belief meaningless).
    pub process_base_xy_m: f64,
    /// Process-noise floor σ per update in z (m). Range 0 ..= 0.05 m.
    pub process_base_z_m: f64,
    /// Lag-adaptive growth of the x, y process noise: σ = √(base² + q²·Δt), Δt the time
    /// since the last update (m/√s). 0.02 gives 6 mm after a 0.1 s camera period and
    /// 13 mm after a 400 ms lag. Range 0 ..= 0.2 m/√s (0.2 gives 13 cm after 400 ms, more
    /// than the largest shift).
    pub q_xy_m_per_sqrt_s: f64,
    /// Lag-adaptive growth of the z process noise (m/√s): small, the stressor is in-plane.
    /// Range 0 ..= 0.2 m/√s.
    pub q_z_m_per_sqrt_s: f64,
    /// The likelihood's covariance is diag(σ_xy², σ_xy², σ_z²) of the cloud (paper), scaled by
    /// this factor squared. σ_xy measures the cloud's spread (≈ 11.5 mm for a 4 cm cube), not
    /// the error of its box centre (≈ 1–2 mm here); 0.2 calibrates one to the other. 1.0 is
    /// the paper's covariance as written. Range 0 ..= 5 (0 leaves only the floors).
    pub obs_sigma_scale: f64,
    /// Floor of the likelihood's σ in x, y (m). Range 1e-4 ..= 0.1 m: the likelihood divides
    /// by σ, so it must stay positive even for a degenerate cloud (σ_xy = 0).
    pub obs_floor_xy_m: f64,
    /// Floor of the likelihood's σ in z (m). Range 1e-4 ..= 0.1 m.
    pub obs_floor_z_m: f64,
    /// A measurement farther than this many σ (diagonal Mahalanobis distance against the
    /// belief covariance plus the likelihood's) is inconsistent with the whole belief (a
    /// teleport): the particles are re-seeded around it. Range 1 ..= 100 σ (below 1σ,
    /// consistent measurements re-seed the belief; 0 re-seeds at every update).
    pub gate_sigma: f64,
    /// Weighting that leaves ESS below this × N is a collapse: re-seed around the measurement
    /// instead. Range 0 ..= `resample_frac` (ESS/N lies in [1/N, 1]; a collapse threshold
    /// above the resampling one would leave no weighting to resample).
    pub collapse_frac: f64,
    /// Low-variance resampling when ESS < this × N. Paper: N/2. Range 0 ..= 1 (0 = never
    /// resample; ESS never exceeds N).
    pub resample_frac: f64,
}

impl Default for PfConfig {
    fn default() -> Self {
        Self {
            particles: 128,
            process_base_xy_m: 0.0005,
            process_base_z_m: 0.0005,
            q_xy_m_per_sqrt_s: 0.02,
            q_z_m_per_sqrt_s: 0.002,
            obs_sigma_scale: 0.2,
            obs_floor_xy_m: 0.001,
            obs_floor_z_m: 0.001,
            gate_sigma: 4.0,
            collapse_frac: 0.1,
            resample_frac: 0.5,
        }
    }
}

impl Config {
    /// The default config with the `clean` sensor profile.
    pub fn clean() -> Self {
        Self::default().with_clean_sensor()
    }

    /// The default config with the `oracle` perception profile: a clean sensor, and every
    /// capture's proxy the true cube pose, unoccluded (see [`PerceptionConfig::oracle`]).
    pub fn oracle() -> Self {
        Self::default().with_oracle_perception()
    }

    /// This config with the `clean` sensor profile (every sensor effect off), the rest kept.
    pub fn with_clean_sensor(mut self) -> Self {
        self.sensor = SensorConfig::clean();
        self
    }

    /// This config with the `oracle` perception profile (a clean sensor, every capture's
    /// proxy the true cube pose), servo, contact and the rest kept.
    pub fn with_oracle_perception(self) -> Self {
        let mut c = self.with_clean_sensor();
        c.perception.oracle = true;
        c
    }

    /// Control period Δt (s).
    pub fn dt(&self) -> f64 {
        1.0 / self.servo.rate_hz
    }
}

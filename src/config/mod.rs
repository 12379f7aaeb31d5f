//! One typed configuration for the whole simulator: the paper's Table I and every default of
//! the design (servo, tolerances, offsets, guard, camera, sensor, contact, timeouts).
//!
//! Units: metres, radians, seconds unless a key's suffix says otherwise (`_deg`, `_ms`,
//! `_px`, `_hz`). Frames: world z up, table top at z = 0, robot base at `scene.robot_base_m`.
//!
//! Each key is declared once below, in its section's `section!` table: type, default,
//! allowed range and unit (a range of the form `|c| …` reads its bounds from other keys of
//! the config `c`; `rule` names a check relating the key to others). The table gives the
//! section's struct, its `Default` and its checks; each key's rustdoc ends with its range.
//!
//! A config is loaded from TOML (every key optional, missing keys keep their defaults),
//! overridden per key with `section.key=value`, and validated: unknown keys and out-of-range
//! values are errors that name the key, the value and the allowed range.

use std::f64::consts::FRAC_PI_4;

use crate::sim::conveyor::{MotionParams, DEFAULT_TRAVEL_M, MAX_SPEED_M_S, MAX_TRAVEL_M};
use crate::sim::robot::JOINT_LIMITS;
use crate::sim::stream::{LatencySpec, StreamParams, UpdatePolicy};
use declare::{each, plus_minus, section, sections};

mod declare;
mod overrides;
mod validate;

sections! {
    /// The full configuration. `Config::default()` is the documented default.
    pub struct Config {
        scene: SceneConfig,
        robot: RobotConfig,
        servo: ServoConfig,
        gripper: GripperConfig,
        offsets: OffsetsConfig,
        two_stage: TwoStageConfig,
        guard: GuardConfig,
        perception: PerceptionConfig,
        camera: CameraConfig,
        sensor: SensorConfig,
        contact: ContactConfig,
        episode: EpisodeConfig,
        icp: IcpConfig,
        uar: UarConfig,
        pf: PfConfig,
        pf_cv: PfCvConfig,
        stream: StreamConfig,
        motion: MotionConfig,
    }
}

/// Largest cube edge `scene.cube_edge_m` accepts (m); bounds the keys measured against it.
pub const CUBE_EDGE_MAX_M: f64 = 0.08;

section! {
    /// The table, the cube and where things are (world frame, metres).
    pub struct SceneConfig {
        /// Cube edge a (m). Paper Table I: 0.04.
        cube_edge_m: f64 = 0.04, [0.01 ..= CUBE_EDGE_MAX_M] "metres";
        /// Centre of the square the initial cube centre is drawn from (world x, y; m). Each
        /// element keeps the reach disc on the table.
        workspace_center_m: [f64; 2] = [0.0, 0.0],
            [|c| each(plus_minus(c.scene.table_half_extent_m - c.scene.reach_radius_m))]
            "metres (the reach disc on the table: ± scene.table_half_extent_m − scene.reach_radius_m)";
        /// Half-size of that square (m): the initial centre is uniform in centre ± this. The
        /// square's corners lie inside the reach disc (± this × √2 ≤ `reach_radius_m`).
        init_half_size_m: f64 = 0.04, [0.0 ..= 0.1] "metres", rule validate::corners_within_reach;
        /// Radius around `workspace_center_m` that the robot reaches top-down at every task
        /// height (m). A shift that could leave this disc is rejected.
        reach_radius_m: f64 = 0.16, [0.0 ..= 0.25] "metres";
        /// Initial cube yaw is uniform in ± this (rad). 0 = axis-aligned cubes.
        cube_yaw_max_rad: f64 = 0.0, [0.0 ..= FRAC_PI_4] "radians";
        /// The table top is the square ± this around the world origin, at z = 0 (m).
        table_half_extent_m: f64 = 0.8, [0.3 ..= 5.0] "metres";
        /// Robot base position in the world (m). panda-gym places it at (−0.6, 0, 0).
        robot_base_m: [f64; 3] = [-0.6, 0.0, 0.0],
            [|c| [
                plus_minus(c.scene.table_half_extent_m),
                plus_minus(c.scene.table_half_extent_m),
                -1.0 ..= 1.0,
            ]]
            "metres (x, y over the table; z within 1 m of the table top, about the Panda's reach)";
        /// Where the cube is placed (world x, y; m); the cube is released above it. Each
        /// element keeps the placed cube on the table.
        place_xy_m: [f64; 2] = [0.0, 0.15],
            [|c| each(plus_minus(c.scene.table_half_extent_m - c.scene.cube_edge_m / 2.0))]
            "metres (the placed cube on the table)";
    }
}

section! {
    /// Franka Panda kinematics and the damped-least-squares IK.
    pub struct RobotConfig {
        /// Neutral joint configuration (rad); the episode starts here. Each joint lies within
        /// its limits, [`JOINT_LIMITS`].
        neutral_q_rad: [f64; 7] = [0.0, 0.41, 0.0, -1.85, 0.0, 2.26, 0.79],
            [JOINT_LIMITS.map(|(lo, hi)| lo ..= hi)]
            "radians (Franka joint limits)";
        /// DLS damping λ (m-equivalent); larger is more robust near singularities, slower.
        ik_damping: f64 = 0.02, [1e-6 ..= 1.0] "";
        /// IK iterations per control tick at most (warm-started from the last q).
        ik_max_iters: u32 = 30, [1 ..= 1000] "iterations";
        /// IK stops when the position error is below this (m).
        ik_tolerance_m: f64 = 1e-6, [1e-9 ..= 1e-3] "metres";
        /// IK stops only when the orientation error is also below this (rad).
        ik_orientation_tolerance_rad: f64 = 1e-5, [1e-9 ..= 1e-2] "radians";
        /// Gain of the null-space pull towards the neutral posture (once per solve, i.e. per
        /// tick; 0 = off).
        ik_nullspace_gain: f64 = 0.05, [0.0 ..= 1.0] "";
        /// A target the IK misses by more than this (m) makes the episode `unreachable`.
        unreachable_tolerance_m: f64 = 2e-3, [1e-5 ..= 0.05] "metres";
    }
}

section! {
    /// The unchanged first-order Cartesian servo of paper §II-F and its arrival tolerances.
    pub struct ServoConfig {
        /// Control rate (Hz). Paper: 100.
        rate_hz: f64 = 100.0, [10.0 ..= 1000.0] "Hz";
        /// Δmax: the largest EE displacement per tick (m).
        max_step_m: f64 = 0.003, [1e-4 ..= 0.05] "metres per tick";
        /// Arrival tolerance ε_xy for ordinary waypoints (m). Table I: 15 mm.
        arrival_xy_m: f64 = 0.015, [1e-4 ..= 0.1] "metres";
        /// Arrival tolerance ε_z for ordinary waypoints (m). Table I: 10 mm.
        arrival_z_m: f64 = 0.010, [1e-4 ..= 0.1] "metres";
        /// Arrival tolerance ε_xy at the grasp (direct-grasp, m). Table I: 5 mm.
        direct_xy_m: f64 = 0.005, [1e-4 ..= 0.1] "metres";
        /// Arrival tolerance ε_z at the grasp (direct-grasp, m). Table I: 6 mm.
        direct_z_m: f64 = 0.006, [1e-4 ..= 0.1] "metres";
    }
}

section! {
    /// The parallel gripper: geometry (in the EE frame, top-down) and speed.
    pub struct GripperConfig {
        /// Opening between the finger pads when fully open (m). Panda: 0.08.
        max_width_m: f64 = 0.08,
            [|c| c.scene.cube_edge_m + 0.005 ..= 0.2] "metres (wider than the cube)";
        /// Opening/closing speed of the pad gap (m/s).
        speed_m_s: f64 = 0.2, [0.01 ..= 2.0] "m/s";
        /// The paper's "finger radius" (m), a parameter of its two-stage test only (Table I:
        /// 7.5 mm): the direct path is refused where a disc of this radius plus
        /// `two_stage.side_proximity_m` at a finger would touch the cube. Contact and rendering
        /// use the pad geometry below.
        finger_radius_m: f64 = 0.0075, [0.001 ..= 0.03] "metres";
        /// Half width of a finger pad along the hand x axis (world x when top-down; m). Panda
        /// (`meshes/collision/finger.obj` at the tip, as PyBullet collides with it): 8.7 mm.
        pad_half_width_m: f64 = 0.0087, [0.001 ..= 0.05] "metres";
        /// Thickness of a finger along the closing axis (hand y, world y top-down), from its inner
        /// pad face outwards (m). Panda collision mesh at the tip: 14 mm.
        pad_thickness_m: f64 = 0.014, [0.001 ..= 0.05] "metres";
        /// Finger length from tip to the hand (m).
        finger_length_m: f64 = 0.05, [0.01 ..= 0.2] "metres";
        /// How far the finger tips reach below the EE (grasp-frame) point (m). Panda
        /// (`panda_grasptarget` and the finger collision mesh, measured in PyBullet): 7.25 mm.
        finger_tip_below_ee_m: f64 = 0.00725,
            [|c| 0.0 ..= c.gripper.finger_length_m] "metres (within the finger)";
        /// Half extents of the hand box (x, y, z; m), in the EE frame; the box sits on the
        /// finger tops.
        hand_half_extents_m: [f64; 3] = [0.03, 0.1, 0.03], [each(0.005 ..= 0.3)] "metres";
    }
}

section! {
    /// Waypoint offsets of paper §II-C (Table I) and the vertical clearance.
    pub struct OffsetsConfig {
        /// δ_hover: pre-grasp height above the cube's top plane (m). Table I: 30 mm.
        hover_m: f64 = 0.030, [0.0 ..= 0.2] "metres";
        /// δ_approach: grasp depth below the top plane (m). Table I: 2 mm.
        approach_m: f64 = 0.002,
            [|c| 0.0 ..= c.scene.cube_edge_m / 2.0] "metres (above the cube centre)";
        /// δ_lift: post-lift height above the top plane (m). Table I: 80 mm.
        lift_m: f64 = 0.080, [0.0 ..= 0.3] "metres";
        /// Vertical clearance added above the hover height for two-stage's z_safe (m). Table I:
        /// 1 cm.
        clearance_m: f64 = 0.010, [0.0 ..= 0.1] "metres";
    }
}

section! {
    /// Two-stage (UP→XY→DOWN) activation, paper §II-E and Table I.
    pub struct TwoStageConfig {
        /// Use two-stage waypointing at all (false = always direct).
        enabled: bool = true;
        /// XY correction above which two-stage fires (m). Table I: 30 mm.
        jump_threshold_m: f64 = 0.030, [0.0 ..= 0.5] "metres";
        /// Band above the cube's top within which a finger counts as "beside" the cube (m).
        /// Table I: 2 mm.
        side_band_m: f64 = 0.002, [0.0 ..= 0.05] "metres";
        /// A finger passing closer than this to a cube side fires two-stage (m). Table I: 3 mm.
        side_proximity_m: f64 = 0.003, [0.0 ..= 0.05] "metres";
    }
}

section! {
    /// The vision guard of paper §II-E.
    pub struct GuardConfig {
        /// Reject a fresh proxy whose XY jump from the trusted reference exceeds this (m).
        /// Table I: 0.45.
        tau_xy_m: f64 = 0.45, [1e-3 ..= 10.0] "metres";
        /// Reject a fresh proxy whose z jump exceeds this (m). Table I: 0.45.
        tau_z_m: f64 = 0.45, [1e-3 ..= 10.0] "metres";
    }
}

section! {
    /// Pose proxy and cloud quality, paper §II-B.
    pub struct PerceptionConfig {
        /// A clipped cloud with fewer points than this gives an invalid proxy.
        min_points: u32 = 30, [3 ..= 1_000_000] "points";
        /// Lower percentile of the per-axis clipping (percent). Paper: 1.
        clip_low_pct: f64 = 1.0, [0.0 ..= 49.0] "percent";
        /// Upper percentile of the per-axis clipping (percent). Paper: 99.
        clip_high_pct: f64 = 99.0, [51.0 ..= 100.0] "percent";
        /// Oracle perception (the oracle profile, [`Config::oracle`], with a clean sensor):
        /// every capture sees the table and the cube alone (the robot is left out of the
        /// rendered scene, so nothing occludes the cube) and its proxy is valid and centred on
        /// the true cube pose (world, m), whatever the cloud; the proxy's dispersions σ_xy,
        /// σ_z are still measured from that cloud (0 where it has too few points). It
        /// separates a mode's perception failures from its control and contact failures.
        oracle: bool = false;
    }
}

section! {
    /// The fixed pinhole depth camera (OpenCV convention: x right, y down, z forward).
    pub struct CameraConfig {
        /// Image width (px).
        width_px: u32 = 640, [8 ..= 8192] "px";
        /// Image height (px).
        height_px: u32 = 480, [8 ..= 8192] "px";
        /// Vertical field of view (degrees). Paper: 60.
        fov_y_deg: f64 = 60.0, [1.0 ..= 170.0] "degrees";
        /// Camera centre in the world (m).
        position_m: [f64; 3] = [0.35, 0.5, 0.5],
            [each(-10.0 ..= 10.0)] "metres (world frame, within ±10 m of the origin)";
        /// World point on the optical axis (m): not the camera centre, nor straight above or
        /// below it.
        look_at_m: [f64; 3] = [0.0, 0.0, 0.0],
            [each(-10.0 ..= 10.0)] "metres (world frame, within ±10 m of the origin)",
            rule validate::optical_axis_defined;
        /// Depths below this are invalid (m).
        near_m: f64 = 0.1, [0.0 ..= 1.0] "metres";
        /// Depths beyond this are invalid (m).
        far_m: f64 = 3.0, [|c| c.camera.near_m + 0.01 ..= 100.0] "metres (beyond camera.near_m)";
        /// Capture period during the approach (ticks): the camera also captures every this
        /// many ticks before the trigger (the stale cloud is the last of them).
        period_ticks: u32 = 10, [1 ..= 10_000] "ticks";
        /// Pixels added around the cube's projected bounding box when raycasting only the
        /// region of interest.
        roi_margin_px: u32 = 3, [1 ..= 1000] "px";
    }
}

section! {
    /// The depth-sensor model. `SensorConfig::clean()` turns every effect off.
    pub struct SensorConfig {
        /// Depth noise σ at zero distance (m): σ(d) = base + quad·d².
        depth_noise_base_m: f64 = 0.001, [0.0 ..= 0.05] "metres";
        /// Quadratic growth of the depth noise σ with z-depth d (m per m²).
        depth_noise_quad_per_m: f64 = 0.002, [0.0 ..= 0.05] "metres per m²";
        /// Probability that a pixel has no valid depth.
        invalid_pixel_prob: f64 = 0.005, [0.0 ..= 1.0] "a probability";
        /// Probability that a cube pixel on the silhouette is labelled background.
        seg_drop_prob: f64 = 0.1, [0.0 ..= 1.0] "a probability";
        /// Probability that a non-cube pixel next to the silhouette is labelled cube.
        seg_spurious_prob: f64 = 0.05, [0.0 ..= 1.0] "a probability";
        /// Probability that a whole frame is dropped.
        frame_dropout_prob: f64 = 0.02, [0.0 ..= 1.0] "a probability";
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

section! {
    /// The simplified quasi-static contact model.
    pub struct ContactConfig {
        /// How far the squeezed pads sink into the cube's outline (m): the depth of the contact
        /// patch on each pad. Measured in PyBullet (panda-gym's finger contact stiffness): a
        /// centred grasp closes to a 30.9 mm gap on the 40 mm cube, 4.5 mm per pad.
        pad_penetration_m: f64 = 0.0045,
            [|c| 0.0 ..= c.scene.cube_edge_m / 2.0] "metres (up to half the cube edge)";
        /// Closing captures the cube only if, on both pads, the patch where the cube's outline
        /// lies within `pad_penetration_m` of its extreme (along world y, inside the pad's x
        /// band) is at least this long along world x (m); less, but touching, is an edge pinch.
        /// Fit: the yaw-0° PyBullet grasps allow 3.7 ..= 8.7 mm (the face left under the pad at
        /// 25 and 20 mm offsets); 6.2 mm is the middle.
        capture_min_patch_m: f64 = 0.0062,
            [|c| 0.0 ..= c.scene.cube_edge_m] "metres (up to the cube edge)";
        /// ... and the pads overlap the cube by at least this much in z (m); less is an
        /// under-reach (the pads slip over the top). Fit: PyBullet's grasp-depth variant holds
        /// the cube with 5.0 mm of pad on its sides and drops it with 4.0 mm; 4.5 mm between.
        capture_min_overlap_z_m: f64 = 0.0045,
            [|c| 0.0 ..= c.scene.cube_edge_m] "metres (up to the cube edge)";
        /// A finger descending onto the cube whose footprint overlaps the cube's by at most this
        /// (the minimal separating translation, m) slides off and pushes the cube instead of
        /// landing on its top. Fit: every value in 5.1 ..= 8 mm gives the best agreement on the
        /// yaw-0° PyBullet descents (93.9 %); 6.5 mm is the middle.
        edge_slip_m: f64 = 0.0065, [|c| 0.0 ..= c.scene.cube_edge_m] "metres";
        /// A pad that slides off the cube's edge while descending kicks the cube this much
        /// further than the overlap along its push (m). Measured: the median, over the yaw-0°
        /// slide-offs of the PyBullet descent table (fit split), of PyBullet's push minus the
        /// overlap: 2.5 mm.
        slide_kick_m: f64 = 0.0025, [0.0 ..= CUBE_EDGE_MAX_M] "metres";
        /// Coulomb friction between the cube and the table: a pushed cube coasts
        /// v² / (2 μ g) once the hand stops touching it. panda-gym: lateral friction 0.5 on the
        /// cube and on the table, combined by Bullet as their product, 0.25.
        cube_table_friction: f64 = 0.25, [0.01 ..= 2.0] "(a friction coefficient)";
        /// A lateral push larger than this (m, summed over the episode) is a side-contact event.
        push_event_m: f64 = 0.001, [0.0 ..= 0.1] "metres";
        /// A descent blocked on the cube's top this many consecutive ticks (outside the lag)
        /// ends the episode as a jam.
        jam_abort_ticks: u32 = 50, [1 ..= 100_000] "ticks";
    }
}

section! {
    /// Episode control: timeouts and success.
    pub struct EpisodeConfig {
        /// The episode times out after this many control ticks (at most
        /// [`EPISODE_MAX_TICKS`]).
        max_ticks: u32 = 1500, [10 ..= EPISODE_MAX_TICKS] "ticks";
        /// Success: the released cube's centre lies within this XY distance of the place
        /// target (m).
        place_tolerance_m: f64 = 0.02, [1e-4 ..= 1.0] "metres";
        /// Ticks the initial plan may wait for a valid first capture (dropouts, occlusion).
        initial_capture_ticks: u32 = 20, [1 ..= 10_000] "ticks";
    }
}

section! {
    /// The camera's frames: on demand (the paper's protocol, `period_ms = 0`) or a stream whose
    /// frames arrive after drawn latencies. Grid axes (`--period-ms`, `--latencies`, …)
    /// override these keys. Checked together by [`crate::sim::stream::StreamParams::check`].
    pub struct StreamConfig {
        /// Frame period P (ms): 0 = on demand (a capture of age zero after the hold L); else
        /// at least one control tick (10 ms at 100 Hz), at most 1000 ms. A 30 Hz camera: 33.3.
        period_ms: f64 = 0.0, [0.0 ..= 1000.0] "ms";
        /// How each frame's latency is drawn (ms): `fixed:MS`, `uniform:MIN:MAX`,
        /// `normal:MEAN:SD` (clamped at 0), `lognormal:MEDIAN:SIGMA` (SIGMA the standard
        /// deviation of the log) or `empirical:FILE.csv` (a column of latencies in ms).
        latency: LatencySpec = LatencySpec::Fixed { ms: 0.0 };
        /// Probability that a frame never arrives, in [0, 1).
        drop_prob: f64 = 0.0;
        /// Probability that a frame keeps the previous frame's latency, in [0, 1).
        hold_prob: f64 = 0.0;
        /// When the retargeter runs: `once` (the paper) or `every-frame`.
        updates: UpdatePolicy = UpdatePolicy::Once;
    }
}

impl StreamConfig {
    /// The camera these keys describe.
    pub fn params(&self) -> StreamParams {
        StreamParams {
            period_ms: self.period_ms,
            latency: self.latency.clone(),
            drop_prob: self.drop_prob,
            hold_prob: self.hold_prob,
            updates: self.updates,
        }
    }
}

section! {
    /// The conveyor: the cube slides over the table at `speed_m_s` along a direction drawn per
    /// seed, from the episode's start, for at most `travel_m` or until the hand or a finger
    /// pad first touches it (then the contact model alone moves it). The paper's shift still
    /// teleports it at the trigger, and the belt goes on from there. A grid's `--speeds-cm-s`
    /// overrides `speed_m_s`.
    pub struct MotionConfig {
        /// Belt speed v (m/s): 0 = a still cube (the paper's protocol).
        speed_m_s: f64 = 0.0, [0.0 ..= MAX_SPEED_M_S] "m/s";
        /// The most the belt carries the cube (m). An episode (or a grid's speed) is refused
        /// where the belt and the shift could carry the cube out of the reach disc:
        /// min(travel, v × episode.max_ticks × Δt) + r + √2 × scene.init_half_size_m ≤
        /// scene.reach_radius_m ([`crate::Model::validate_spec`]).
        travel_m: f64 = DEFAULT_TRAVEL_M, [0.0 ..= MAX_TRAVEL_M] "metres";
    }
}

impl MotionConfig {
    /// The conveyor these keys describe.
    pub fn params(&self) -> MotionParams {
        MotionParams {
            speed_m_s: self.speed_m_s,
            travel_m: self.travel_m,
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

section! {
    /// Point-to-point ICP (paper §II-D.2, Open3D semantics).
    pub struct IcpConfig {
        /// Maximum correspondence distance (m): farther pairs are rejected as outliers. 3 cm is
        /// under the cube's edge, so a wrong face cannot pair up, and over the proxy noise.
        /// At 0 no pair would be kept (every registration falls back), and 0.5 m already spans
        /// the whole reachable workspace (`scene.reach_radius_m` ≤ 0.25 m).
        max_dist_m: f64 = 0.03, [1e-3 ..= 0.5] "metres";
        /// Iteration cap. Paper: I ≤ 30 (Open3D's default); at most [`ICP_MAX_ITERS`] (0 would
        /// never apply a rigid update).
        max_iters: u32 = 30, [1 ..= ICP_MAX_ITERS] "iterations";
        /// Early stop when both |Δfitness| and |Δinlier_rmse| fall below this. Open3D: 1e-6.
        /// Fitness is a fraction in [0, 1]: a tolerance above 0.01 stops after the first
        /// update; 0 would stop only on exact equality.
        tolerance: f64 = 1e-6, [1e-12 ..= 1e-2] "";
    }
}

section! {
    /// Uncertainty-aware margins, δ' = clip(δ0 + λ·σ_xy) (paper §II-C, §II-D.3).
    pub struct UarConfig {
        /// Margin slope λ (m of margin per m of σ_xy). A clean 4 cm cube cloud has
        /// σ_xy ≈ a/√12 ≈ 11.5 mm, so λ = 0.5 adds ≈ 6 mm of hover clearance and grasp depth;
        /// noisier or biased clouds (spurious pixels widen the spread) add more, up to the clamps.
        /// 0 = the nominal offsets; a negative slope would be clamped away.
        lambda: f64 = 0.5, [0.0 ..= 10.0] "metres of margin per metre of σ_xy";
        /// Upper clamp of δ_hover (m); the lower clamp is `offsets.hover_m`. At most the
        /// largest `offsets.hover_m`.
        hover_max_m: f64 = 0.05,
            [|c| c.offsets.hover_m ..= 0.2] "metres (at least offsets.hover_m)";
        /// Upper clamp of δ_approach (m); the lower clamp is `offsets.approach_m`. 12 mm keeps
        /// the finger tips above the table and the grasp above the cube's centre.
        approach_max_m: f64 = 0.012,
            [|c| c.offsets.approach_m ..= c.scene.cube_edge_m / 2.0]
            "metres (from offsets.approach_m to half of scene.cube_edge_m: above the cube centre)";
        /// Upper clamp of δ_lift (m; the lift uses λ/2); the lower clamp is `offsets.lift_m`.
        /// At most the largest `offsets.lift_m`.
        lift_max_m: f64 = 0.1, [|c| c.offsets.lift_m ..= 0.3] "metres (at least offsets.lift_m)";
    }
}

/// Particles per environment, inclusive range accepted by `pf.particles` on every backend
/// (the paper's N ∈ [64, 128]; the WGSL PF kernel holds at most 128: 32 invocations × 4).
pub const PF_PARTICLES: std::ops::RangeInclusive<u32> = 64..=128;

section! {
    /// The particle filter of UAR-PF (paper §II-D.4).
    pub struct PfConfig {
        /// Particles N per environment. Paper: N ∈ [64, 128]; [`PF_PARTICLES`] holds on every
        /// backend.
        particles: u32 = 128, [PF_PARTICLES] "particles";
        /// Process-noise floor σ per update in x, y (m). 0 = none; more than the largest
        /// cube's size per update makes the belief meaningless.
        process_base_xy_m: f64 = 0.0005, [0.0 ..= 0.05] "metres";
        /// Process-noise floor σ per update in z (m).
        process_base_z_m: f64 = 0.0005, [0.0 ..= 0.05] "metres";
        /// Lag-adaptive growth of the x, y process noise: σ = √(base² + q²·Δt), Δt the time
        /// since the last update (m/√s). 0.02 gives 6 mm after a 0.1 s camera period and
        /// 13 mm after a 400 ms lag; the largest, 0.2 m/√s, gives 13 cm after 400 ms, more than
        /// the largest shift.
        q_xy_m_per_sqrt_s: f64 = 0.02, [0.0 ..= 0.2] "m/√s";
        /// Lag-adaptive growth of the z process noise (m/√s): small, the stressor is in-plane.
        q_z_m_per_sqrt_s: f64 = 0.002, [0.0 ..= 0.2] "m/√s";
        /// The likelihood's covariance is diag(σ_xy², σ_xy², σ_z²) of the cloud (paper), scaled by
        /// this factor squared. σ_xy measures the cloud's spread (≈ 11.5 mm for a 4 cm cube), not
        /// the error of its box centre (≈ 1–2 mm here); 0.2 calibrates one to the other. 1.0 is
        /// the paper's covariance as written; 0 leaves only the floors.
        obs_sigma_scale: f64 = 0.2, [0.0 ..= 5.0] "";
        /// Floor of the likelihood's σ in x, y (m): the likelihood divides by σ, so it must
        /// stay positive even for a degenerate cloud (σ_xy = 0).
        obs_floor_xy_m: f64 = 0.001, [1e-4 ..= 0.1] "metres";
        /// Floor of the likelihood's σ in z (m).
        obs_floor_z_m: f64 = 0.001, [1e-4 ..= 0.1] "metres";
        /// A measurement farther than this many σ (diagonal Mahalanobis distance against the
        /// belief covariance plus the likelihood's) is inconsistent with the whole belief (a
        /// teleport): the particles are re-seeded around it. Below 1σ, consistent measurements
        /// would re-seed the belief; 0 would re-seed at every update.
        gate_sigma: f64 = 4.0, [1.0 ..= 100.0] "standard deviations";
        /// Weighting that leaves ESS below this × N is a collapse: re-seed around the measurement
        /// instead. ESS/N lies in [1/N, 1]; a collapse threshold above the resampling one would
        /// leave no weighting to resample.
        collapse_frac: f64 = 0.1,
            [|c| 0.0 ..= c.pf.resample_frac] "a fraction of N (at most pf.resample_frac)";
        /// Low-variance resampling when ESS < this × N. Paper: N/2. 0 = never resample; ESS
        /// never exceeds N.
        resample_frac: f64 = 0.5, [0.0 ..= 1.0] "a fraction of N";
    }
}

section! {
    /// The constant-velocity particle filter of `uar-pf-cv`: each particle carries a planar
    /// velocity (vx, vy; world frame, m/s) beside its position. The keys it shares with
    /// `uar-pf` (particles, likelihood, floors, gate, resampling, the z process noise) are
    /// `[pf]`'s.
    pub struct PfCvConfig {
        /// Spectral density q of the white-noise acceleration in x and y (m²/s³): between
        /// two captures Δt apart the velocity gains noise of variance q·Δt and the position
        /// q·Δt³/3 (correlated q·Δt²/2). A conveyor runs at a constant speed (0.1–0.5 m/s at
        /// most on the benches of the dynamic-grasping benchmarks) and changes it over
        /// seconds: 2e-4 lets the velocity drift by √(q·1 s) ≈ 1.4 cm/s in a second, a belt
        /// speeding up or turning at about 1.5 cm/s², and adds 2.6 mm/s and 0.05 mm over a
        /// 33 ms frame. Smaller q estimates a steady belt's velocity more finely but follows
        /// a change more slowly: the filter's time constant is about (r/q)^¼, r = σ²·Δt the
        /// frames' noise density, 0.16 s for 2 mm at 30 Hz. With N = 128 particles q is
        /// also what keeps the velocities diverse after resampling: at 1e-4 they lose it and
        /// the prediction errors grow for still and moving cubes alike; at 1e-3 a still
        /// cube's position predicted 0.5 s ahead wanders by 5–10 mm. The largest, 1 m²/s³,
        /// makes the velocity meaningless.
        accel_q_m2_per_s3: f64 = 2e-4, [0.0 ..= 1.0] "m²/s³";
        /// σ of each velocity component at initialisation (m/s): the prior over the belt's
        /// velocity, centred on a still cube. 0.1 spans speeds up to 10 cm/s at one σ and
        /// 0.3 m/s at three; a wider prior spreads N particles too thin to learn a velocity
        /// from the few frames of an approach, a narrower one misses fast belts.
        init_velocity_sigma_m_s: f64 = 0.1, [0.0 ..= 1.0] "m/s";
        /// The longest time the belief is predicted ahead of its last capture (s): the
        /// frame's age plus the servo's time to contact, capped here so a wrong velocity is
        /// never extrapolated past it.
        max_lead_s: f64 = 2.0, [0.0 ..= 10.0] "seconds";
        /// The rate (1/s) at which the filter expects the object to come to rest: in each
        /// prediction over Δt a particle's velocity is set to zero with probability
        /// min(rate·Δt, 1) before it moves (a move–stop model, as ground-target trackers use
        /// for vehicles that halt). A belt that stops at its end, or a cube the hand has
        /// stopped, is then followed within a few frames: the stopped particles match the
        /// frames at once, where the white acceleration alone sheds a 10 cm/s velocity over
        /// ~0.5 s, which the lead extrapolates into centimetres of overshoot. The price is
        /// paid by a moving cube: a frame or two cannot tell a stop from noise, so the
        /// stopped particles sometimes slow the mean velocity. 1/s is the rate, of 0, ¼, ½,
        /// 1, 2 and 4, with the least summed mean error 0.5 s ahead over belts at 5–10 cm/s
        /// (30 episodes of synthetic 30 Hz frames, 2 mm noise) running on (4.9 mm at 0,
        /// 8.9 mm at 1/s) and stopped 0.2 s before (37.1 mm at 0, 3.8 mm at 1/s). 0 turns
        /// the stop off (the constant-velocity model alone).
        stop_rate_per_s: f64 = 1.0, [0.0 ..= 10.0] "1/s";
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

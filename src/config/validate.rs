//! Range checks: one `validate` per section for the keys it owns (ranges that need no other
//! section), then the checks that relate two sections, in [`Config::validate`].
//!
//! Every error names the key (an array element as `key[i]`) and the allowed range.

use std::f64::consts::{FRAC_PI_4, SQRT_2};

use super::*;
use crate::error::{Error, Result};

/// Largest cube edge `scene.cube_edge_m` accepts (m); bounds the keys measured against it.
const CUBE_EDGE_MAX_M: f64 = 0.08;

impl Config {
    /// Check every value against its allowed range: each section's own keys in file order,
    /// then the ranges that depend on another section.
    pub fn validate(&self) -> Result<()> {
        self.scene.validate()?;
        self.robot.validate()?;
        self.servo.validate()?;
        self.gripper.validate()?;
        self.offsets.validate()?;
        self.two_stage.validate()?;
        self.guard.validate()?;
        self.perception.validate()?;
        self.camera.validate()?;
        self.sensor.validate()?;
        self.contact.validate()?;
        self.episode.validate()?;
        self.icp.validate()?;
        self.uar.validate()?;
        self.pf.validate()?;
        self.validate_against_cube()?;
        self.validate_uar_clamps()
    }

    /// Keys whose range is a fraction of the cube edge `scene.cube_edge_m` (m).
    fn validate_against_cube(&self) -> Result<()> {
        let a = self.scene.cube_edge_m;
        let (g, o, k) = (&self.gripper, &self.offsets, &self.contact);
        range(
            "gripper.max_width_m",
            g.max_width_m,
            a + 0.005,
            0.2,
            "metres (wider than the cube)",
        )?;
        range(
            "offsets.approach_m",
            o.approach_m,
            0.0,
            a / 2.0,
            "metres (above the cube centre)",
        )?;
        range(
            "contact.capture_min_patch_m",
            k.capture_min_patch_m,
            0.0,
            a,
            "metres (up to the cube edge)",
        )?;
        range(
            "contact.pad_penetration_m",
            k.pad_penetration_m,
            0.0,
            a / 2.0,
            "metres (up to half the cube edge)",
        )?;
        range(
            "contact.capture_min_overlap_z_m",
            k.capture_min_overlap_z_m,
            0.0,
            a,
            "metres (up to the cube edge)",
        )?;
        range("contact.edge_slip_m", k.edge_slip_m, 0.0, a, "metres")
    }

    /// The UAR clamps lie between their nominal offsets and the largest offset allowed.
    fn validate_uar_clamps(&self) -> Result<()> {
        let (o, u) = (&self.offsets, &self.uar);
        range(
            "uar.hover_max_m",
            u.hover_max_m,
            o.hover_m,
            0.2,
            "metres (at least offsets.hover_m)",
        )?;
        range(
            "uar.approach_max_m",
            u.approach_max_m,
            o.approach_m,
            self.scene.cube_edge_m / 2.0,
            "metres (from offsets.approach_m to half of scene.cube_edge_m: above the cube centre)",
        )?;
        range(
            "uar.lift_max_m",
            u.lift_max_m,
            o.lift_m,
            0.3,
            "metres (at least offsets.lift_m)",
        )
    }
}

impl SceneConfig {
    /// Check the scene's keys: sizes, and positions that keep the cube on the table.
    pub fn validate(&self) -> Result<()> {
        range(
            "scene.cube_edge_m",
            self.cube_edge_m,
            0.01,
            CUBE_EDGE_MAX_M,
            "metres",
        )?;
        range(
            "scene.init_half_size_m",
            self.init_half_size_m,
            0.0,
            0.1,
            "metres",
        )?;
        range(
            "scene.reach_radius_m",
            self.reach_radius_m,
            0.0,
            0.25,
            "metres",
        )?;
        range(
            "scene.cube_yaw_max_rad",
            self.cube_yaw_max_rad,
            0.0,
            FRAC_PI_4,
            "radians",
        )?;
        let table = self.table_half_extent_m;
        range("scene.table_half_extent_m", table, 0.3, 5.0, "metres")?;
        if self.init_half_size_m * SQRT_2 > self.reach_radius_m {
            return Err(Error::range(
                "scene.init_half_size_m",
                self.init_half_size_m,
                format!(
                    "a square whose corners lie inside scene.reach_radius_m = {}",
                    self.reach_radius_m
                ),
            ));
        }
        let centre = table - self.reach_radius_m;
        elements(
            "scene.workspace_center_m",
            &self.workspace_center_m,
            [(-centre, centre); 2],
            "metres (the reach disc on the table: ± scene.table_half_extent_m − scene.reach_radius_m)",
        )?;
        let place = table - self.cube_edge_m / 2.0;
        elements(
            "scene.place_xy_m",
            &self.place_xy_m,
            [(-place, place); 2],
            "metres (the placed cube on the table)",
        )?;
        elements(
            "scene.robot_base_m",
            &self.robot_base_m,
            [(-table, table), (-table, table), (-1.0, 1.0)],
            "metres (x, y over the table; z within 1 m of the table top, about the Panda's reach)",
        )
    }
}

impl RobotConfig {
    /// Check the neutral posture against the joint limits and the IK parameters.
    pub fn validate(&self) -> Result<()> {
        elements(
            "robot.neutral_q_rad",
            &self.neutral_q_rad,
            crate::sim::robot::JOINT_LIMITS,
            "radians (Franka joint limits)",
        )?;
        range("robot.ik_damping", self.ik_damping, 1e-6, 1.0, "")?;
        range_u("robot.ik_max_iters", self.ik_max_iters, 1, 1000)?;
        range(
            "robot.ik_tolerance_m",
            self.ik_tolerance_m,
            1e-9,
            1e-3,
            "metres",
        )?;
        range(
            "robot.ik_orientation_tolerance_rad",
            self.ik_orientation_tolerance_rad,
            1e-9,
            1e-2,
            "radians",
        )?;
        range(
            "robot.ik_nullspace_gain",
            self.ik_nullspace_gain,
            0.0,
            1.0,
            "",
        )?;
        range(
            "robot.unreachable_tolerance_m",
            self.unreachable_tolerance_m,
            1e-5,
            0.05,
            "metres",
        )
    }
}

impl ServoConfig {
    /// Check the control rate, the step cap and the arrival tolerances.
    pub fn validate(&self) -> Result<()> {
        range("servo.rate_hz", self.rate_hz, 10.0, 1000.0, "Hz")?;
        range(
            "servo.max_step_m",
            self.max_step_m,
            1e-4,
            0.05,
            "metres per tick",
        )?;
        range("servo.arrival_xy_m", self.arrival_xy_m, 1e-4, 0.1, "metres")?;
        range("servo.arrival_z_m", self.arrival_z_m, 1e-4, 0.1, "metres")?;
        range("servo.direct_xy_m", self.direct_xy_m, 1e-4, 0.1, "metres")?;
        range("servo.direct_z_m", self.direct_z_m, 1e-4, 0.1, "metres")
    }
}

impl GripperConfig {
    /// Check the gripper geometry and speed (the opening against the cube: [`Config::validate`]).
    pub fn validate(&self) -> Result<()> {
        range("gripper.max_width_m", self.max_width_m, 0.0, 0.2, "metres")?;
        range("gripper.speed_m_s", self.speed_m_s, 0.01, 2.0, "m/s")?;
        range(
            "gripper.finger_radius_m",
            self.finger_radius_m,
            0.001,
            0.03,
            "metres",
        )?;
        range(
            "gripper.pad_half_width_m",
            self.pad_half_width_m,
            0.001,
            0.05,
            "metres",
        )?;
        range(
            "gripper.pad_thickness_m",
            self.pad_thickness_m,
            0.001,
            0.05,
            "metres",
        )?;
        range(
            "gripper.finger_length_m",
            self.finger_length_m,
            0.01,
            0.2,
            "metres",
        )?;
        range(
            "gripper.finger_tip_below_ee_m",
            self.finger_tip_below_ee_m,
            0.0,
            self.finger_length_m,
            "metres (within the finger)",
        )?;
        elements(
            "gripper.hand_half_extents_m",
            &self.hand_half_extents_m,
            [(0.005, 0.3); 3],
            "metres",
        )
    }
}

impl OffsetsConfig {
    /// Check the waypoint offsets (the grasp depth against the cube: [`Config::validate`]).
    pub fn validate(&self) -> Result<()> {
        range("offsets.hover_m", self.hover_m, 0.0, 0.2, "metres")?;
        range(
            "offsets.approach_m",
            self.approach_m,
            0.0,
            CUBE_EDGE_MAX_M / 2.0,
            "metres",
        )?;
        range("offsets.lift_m", self.lift_m, 0.0, 0.3, "metres")?;
        range("offsets.clearance_m", self.clearance_m, 0.0, 0.1, "metres")
    }
}

impl TwoStageConfig {
    /// Check the two-stage activation thresholds.
    pub fn validate(&self) -> Result<()> {
        range(
            "two_stage.jump_threshold_m",
            self.jump_threshold_m,
            0.0,
            0.5,
            "metres",
        )?;
        range(
            "two_stage.side_band_m",
            self.side_band_m,
            0.0,
            0.05,
            "metres",
        )?;
        range(
            "two_stage.side_proximity_m",
            self.side_proximity_m,
            0.0,
            0.05,
            "metres",
        )
    }
}

impl GuardConfig {
    /// Check the guard's jump thresholds.
    pub fn validate(&self) -> Result<()> {
        range("guard.tau_xy_m", self.tau_xy_m, 1e-3, 10.0, "metres")?;
        range("guard.tau_z_m", self.tau_z_m, 1e-3, 10.0, "metres")
    }
}

impl PerceptionConfig {
    /// Check the proxy's point minimum and clipping percentiles (low below high).
    pub fn validate(&self) -> Result<()> {
        range_u("perception.min_points", self.min_points, 3, 1_000_000)?;
        range(
            "perception.clip_low_pct",
            self.clip_low_pct,
            0.0,
            49.0,
            "percent",
        )?;
        range(
            "perception.clip_high_pct",
            self.clip_high_pct,
            51.0,
            100.0,
            "percent",
        )
    }
}

impl CameraConfig {
    /// Check the image, the pose (finite, within ±10 m, a well-defined optical axis) and
    /// the depth range.
    pub fn validate(&self) -> Result<()> {
        range_u("camera.width_px", self.width_px, 8, 8192)?;
        range_u("camera.height_px", self.height_px, 8, 8192)?;
        range("camera.fov_y_deg", self.fov_y_deg, 1.0, 170.0, "degrees")?;
        let world = "metres (world frame, within ±10 m of the origin)";
        elements(
            "camera.position_m",
            &self.position_m,
            [(-10.0, 10.0); 3],
            world,
        )?;
        elements(
            "camera.look_at_m",
            &self.look_at_m,
            [(-10.0, 10.0); 3],
            world,
        )?;
        range("camera.near_m", self.near_m, 0.0, 1.0, "metres")?;
        range(
            "camera.far_m",
            self.far_m,
            self.near_m + 0.01,
            100.0,
            "metres (beyond camera.near_m)",
        )?;
        range_u("camera.period_ticks", self.period_ticks, 1, 10_000)?;
        range_u("camera.roi_margin_px", self.roi_margin_px, 1, 1000)?;
        let axis: [f64; 3] = std::array::from_fn(|i| self.look_at_m[i] - self.position_m[i]);
        let len = axis.iter().map(|x| x * x).sum::<f64>().sqrt();
        let horiz = (axis[0] * axis[0] + axis[1] * axis[1]).sqrt();
        if len < 1e-6 || horiz < 1e-3 * len {
            return Err(Error::range(
                "camera.look_at_m",
                format!("{:?}", self.look_at_m),
                "a point away from camera.position_m, not straight above or below it",
            ));
        }
        Ok(())
    }
}

impl SensorConfig {
    /// Check the noise σ and the probabilities of the sensor model.
    pub fn validate(&self) -> Result<()> {
        range(
            "sensor.depth_noise_base_m",
            self.depth_noise_base_m,
            0.0,
            0.05,
            "metres",
        )?;
        range(
            "sensor.depth_noise_quad_per_m",
            self.depth_noise_quad_per_m,
            0.0,
            0.05,
            "metres per m²",
        )?;
        for (key, p) in [
            ("sensor.invalid_pixel_prob", self.invalid_pixel_prob),
            ("sensor.seg_drop_prob", self.seg_drop_prob),
            ("sensor.seg_spurious_prob", self.seg_spurious_prob),
            ("sensor.frame_dropout_prob", self.frame_dropout_prob),
        ] {
            range(key, p, 0.0, 1.0, "a probability")?;
        }
        Ok(())
    }
}

impl ContactConfig {
    /// Check the contact thresholds (those measured against the cube: [`Config::validate`]).
    pub fn validate(&self) -> Result<()> {
        let most = CUBE_EDGE_MAX_M;
        range(
            "contact.capture_min_patch_m",
            self.capture_min_patch_m,
            0.0,
            most,
            "metres",
        )?;
        range(
            "contact.pad_penetration_m",
            self.pad_penetration_m,
            0.0,
            most / 2.0,
            "metres",
        )?;
        range(
            "contact.capture_min_overlap_z_m",
            self.capture_min_overlap_z_m,
            0.0,
            most,
            "metres",
        )?;
        range("contact.edge_slip_m", self.edge_slip_m, 0.0, most, "metres")?;
        range(
            "contact.slide_kick_m",
            self.slide_kick_m,
            0.0,
            most,
            "metres",
        )?;
        range(
            "contact.cube_table_friction",
            self.cube_table_friction,
            0.01,
            2.0,
            "(a friction coefficient)",
        )?;
        range(
            "contact.push_event_m",
            self.push_event_m,
            0.0,
            0.1,
            "metres",
        )?;
        range_u("contact.jam_abort_ticks", self.jam_abort_ticks, 1, 100_000)
    }
}

impl EpisodeConfig {
    /// Check the timeouts and the success tolerance.
    pub fn validate(&self) -> Result<()> {
        range_u("episode.max_ticks", self.max_ticks, 10, EPISODE_MAX_TICKS)?;
        range(
            "episode.place_tolerance_m",
            self.place_tolerance_m,
            1e-4,
            1.0,
            "metres",
        )?;
        range_u(
            "episode.initial_capture_ticks",
            self.initial_capture_ticks,
            1,
            10_000,
        )
    }
}

impl IcpConfig {
    /// Check the correspondence distance, the iteration cap and the early-stop tolerance.
    pub fn validate(&self) -> Result<()> {
        range("icp.max_dist_m", self.max_dist_m, 1e-3, 0.5, "metres")?;
        range_u("icp.max_iters", self.max_iters, 1, ICP_MAX_ITERS)?;
        range("icp.tolerance", self.tolerance, 1e-12, 1e-2, "")
    }
}

impl UarConfig {
    /// Check the margin slope and the clamps' absolute bounds (against the nominal offsets:
    /// [`Config::validate`]).
    pub fn validate(&self) -> Result<()> {
        range(
            "uar.lambda",
            self.lambda,
            0.0,
            10.0,
            "metres of margin per metre of σ_xy",
        )?;
        range("uar.hover_max_m", self.hover_max_m, 0.0, 0.2, "metres")?;
        range(
            "uar.approach_max_m",
            self.approach_max_m,
            0.0,
            CUBE_EDGE_MAX_M / 2.0,
            "metres",
        )?;
        range("uar.lift_max_m", self.lift_max_m, 0.0, 0.3, "metres")
    }
}

impl PfConfig {
    /// Check the particle count, the noise σ, the gate and the ESS thresholds (the collapse
    /// threshold at most the resampling one).
    pub fn validate(&self) -> Result<()> {
        let (lo, hi) = (*PF_PARTICLES.start(), *PF_PARTICLES.end());
        range_u("pf.particles", self.particles, lo, hi)?;
        range(
            "pf.process_base_xy_m",
            self.process_base_xy_m,
            0.0,
            0.05,
            "metres",
        )?;
        range(
            "pf.process_base_z_m",
            self.process_base_z_m,
            0.0,
            0.05,
            "metres",
        )?;
        range(
            "pf.q_xy_m_per_sqrt_s",
            self.q_xy_m_per_sqrt_s,
            0.0,
            0.2,
            "m/√s",
        )?;
        range(
            "pf.q_z_m_per_sqrt_s",
            self.q_z_m_per_sqrt_s,
            0.0,
            0.2,
            "m/√s",
        )?;
        range("pf.obs_sigma_scale", self.obs_sigma_scale, 0.0, 5.0, "")?;
        range(
            "pf.obs_floor_xy_m",
            self.obs_floor_xy_m,
            1e-4,
            0.1,
            "metres",
        )?;
        range("pf.obs_floor_z_m", self.obs_floor_z_m, 1e-4, 0.1, "metres")?;
        range(
            "pf.gate_sigma",
            self.gate_sigma,
            1.0,
            100.0,
            "standard deviations",
        )?;
        range(
            "pf.resample_frac",
            self.resample_frac,
            0.0,
            1.0,
            "a fraction of N",
        )?;
        range(
            "pf.collapse_frac",
            self.collapse_frac,
            0.0,
            self.resample_frac,
            "a fraction of N (at most pf.resample_frac)",
        )
    }
}

/// `v` finite and in `lo ..= hi`; the error names `key` and the range with its `unit`.
fn range(key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<()> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        let (lo, hi) = (show(lo), show(hi));
        Err(Error::range(key, show(v), format!("{lo} ..= {hi}{unit}")))
    }
}

/// A number as printed in a message: 13 significant digits, so that a derived bound such as
/// 0.8 − 0.16 reads 0.64 rather than 0.6400000000000001, and exponent notation outside
/// 1e-4 ..< 1e7 (1e-12, not 0.000000000001).
fn show(x: f64) -> String {
    let r: f64 = format!("{x:.12e}").parse().unwrap_or(x);
    if r != 0.0 && r.is_finite() && !(1e-4..1e7).contains(&r.abs()) {
        format!("{r:e}")
    } else {
        r.to_string()
    }
}

/// Every element `v[i]` finite and in `bounds[i]`; the error names `key[i]`.
fn elements<const N: usize>(
    key: &str,
    v: &[f64; N],
    bounds: [(f64, f64); N],
    unit: &str,
) -> Result<()> {
    for (i, (x, (lo, hi))) in v.iter().zip(bounds).enumerate() {
        range(&format!("{key}[{i}]"), *x, lo, hi, unit)?;
    }
    Ok(())
}

/// `v` in `lo ..= hi`; the error names `key` and the range.
fn range_u(key: &str, v: u32, lo: u32, hi: u32) -> Result<()> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(Error::range(key, v, format!("an integer in {lo} ..= {hi}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(r: Result<()>) -> String {
        r.expect_err("out of range").to_string()
    }

    #[test]
    fn every_default_section_validates() {
        let c = Config::default();
        c.scene.validate().unwrap();
        c.camera.validate().unwrap();
        c.icp.validate().unwrap();
        c.uar.validate().unwrap();
        c.pf.validate().unwrap();
        c.validate().unwrap();
    }

    #[test]
    fn array_elements_refuse_non_finite_values_by_element() {
        let mut s = SceneConfig::default();
        s.place_xy_m[1] = f64::NAN;
        let e = err(s.validate());
        assert!(
            e.contains("scene.place_xy_m[1]") && e.contains("..="),
            "{e}"
        );
        let mut c = CameraConfig::default();
        c.look_at_m[2] = f64::NEG_INFINITY;
        let e = err(c.validate());
        assert!(
            e.contains("camera.look_at_m[2]") && e.contains("-10 ..= 10"),
            "{e}"
        );
    }

    #[test]
    fn workspace_centre_keeps_the_reach_disc_on_the_table() {
        let mut s = SceneConfig {
            workspace_center_m: [0.64, 0.0],
            ..SceneConfig::default()
        };
        s.validate().unwrap();
        s.workspace_center_m = [0.65, 0.0];
        let e = err(s.validate());
        assert!(
            e.contains("scene.workspace_center_m[0]") && e.contains("-0.64 ..= 0.64 metres"),
            "{e}"
        );
    }

    #[test]
    fn pf_refuses_zero_particles_and_out_of_range_fractions() {
        let mut p = PfConfig {
            particles: 0,
            ..PfConfig::default()
        };
        assert!(err(p.validate()).contains("pf.particles` = 0"));
        p.particles = 129;
        assert!(err(p.validate()).contains("64 ..= 128"));
        p.particles = 64;
        p.resample_frac = 2.0;
        assert!(err(p.validate()).contains("pf.resample_frac"));
        p.resample_frac = 0.05;
        let e = err(p.validate());
        assert!(
            e.contains("pf.collapse_frac") && e.contains("0 ..= 0.05"),
            "{e}"
        );
    }

    #[test]
    fn uar_clamps_lie_between_the_offsets_and_their_bounds() {
        let mut c = Config::default();
        c.uar.hover_max_m = 0.02; // below offsets.hover_m = 0.03
        let e = err(c.validate());
        assert!(
            e.contains("uar.hover_max_m") && e.contains("0.03 ..= 0.2"),
            "{e}"
        );
        let mut c = Config::default();
        c.uar.approach_max_m = 0.025; // over half the 4 cm cube
        let e = err(c.validate());
        assert!(
            e.contains("uar.approach_max_m") && e.contains("0.002 ..= 0.02"),
            "{e}"
        );
    }

    #[test]
    fn gripper_opening_is_checked_against_the_cube() {
        let mut c = Config::default();
        c.gripper.max_width_m = 0.044;
        c.gripper.validate().unwrap();
        let e = err(c.validate());
        assert!(
            e.contains("gripper.max_width_m") && e.contains("wider than the cube"),
            "{e}"
        );
    }
}

//! Helpers shared by the integration tests.

use nalgebra::Vector3;
use rand::Rng;
use ulag::sim::robot::forward;
use ulag::sim::scene::{build_scene, CubePose, Scene};
use ulag::Config;

/// A random scene: joint angles within ±`joint_spread` (rad) of neutral, a cube anywhere
/// within ±15 cm of the table centre (world frame) with yaw within ±0.7 rad, a random gripper
/// opening (0–8 cm). Returns the scene and the cube's pose.
pub fn random_scene(cfg: &Config, rng: &mut impl Rng, joint_spread: f64) -> (Scene, CubePose) {
    let mut q = cfg.robot.neutral_q_rad;
    for v in q.iter_mut() {
        *v += rng.random_range(-joint_spread..joint_spread);
    }
    let cube = CubePose {
        center: Vector3::new(
            rng.random_range(-0.15..0.15),
            rng.random_range(-0.15..0.15),
            0.02,
        ),
        yaw: rng.random_range(-0.7..0.7),
    };
    let fk = forward(&q, &Vector3::from(cfg.scene.robot_base_m));
    (
        build_scene(cfg, &fk, rng.random_range(0.0..0.08), &cube),
        cube,
    )
}

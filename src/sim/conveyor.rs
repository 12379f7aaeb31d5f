//! The conveyor: the cube carried over the table at a constant velocity along a seeded
//! direction from the episode's start, for at most a travel, until the hand or a finger pad
//! first touches it (the contact model alone moves it from then on).
//!
//! Until that contact the carried distance at time t (s since the episode's start) is
//! `min(v·t, travel)`: the cube's path is analytic ([`Conveyor::displacement`]). The cube's
//! yaw does not change, and nothing of the belt acts on the cube after the hand-over.

use nalgebra::Vector2;
use serde::Serialize;

use crate::error::{number, Error, Result};
use crate::sim::rng::{CounterRng, Stream};

/// Largest conveyor speed (m/s): 50 cm/s, well above the moving-target benchmarks' 3 cm/s
/// and about the Panda's Cartesian servo at Δmax = 3 mm per 10 ms tick (30 cm/s).
pub const MAX_SPEED_M_S: f64 = 0.5;

/// Largest conveyor travel (m): about the diameter of the reachable workspace.
pub const MAX_TRAVEL_M: f64 = 0.3;

/// Default conveyor travel (m).
pub const DEFAULT_TRAVEL_M: f64 = 0.15;

/// What the conveyor asks of an episode: its speed and its travel. The default is a still
/// cube (speed 0: the paper's protocol).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MotionParams {
    /// Belt speed v (m/s; 0 = a still cube).
    pub speed_m_s: f64,
    /// The most the belt carries the cube (m).
    pub travel_m: f64,
}

impl Default for MotionParams {
    fn default() -> Self {
        Self {
            speed_m_s: 0.0,
            travel_m: DEFAULT_TRAVEL_M,
        }
    }
}

impl MotionParams {
    /// A belt of `speed_cm_s` (cm/s, as the grid's options give it) and travel `travel_m` (m).
    pub fn new(speed_cm_s: f64, travel_m: f64) -> Self {
        Self {
            speed_m_s: speed_cm_s / 100.0,
            travel_m,
        }
    }

    /// Whether the cube moves (a speed above 0 and a travel above 0).
    pub fn is_moving(&self) -> bool {
        self.speed_m_s > 0.0 && self.travel_m > 0.0
    }

    /// The speed as `episodes.csv` writes it (cm/s).
    pub fn speed_cm_s(&self) -> f64 {
        speed_cm_s_of(self.speed_m_s)
    }

    /// Refuse a speed outside 0 ..= [`MAX_SPEED_M_S`] m/s or a travel outside
    /// 0 ..= [`MAX_TRAVEL_M`] m (NaN among them), naming the key `motion.speed_m_s` or
    /// `motion.travel_m`.
    pub fn check(&self) -> Result<()> {
        if !(self.speed_m_s >= 0.0 && self.speed_m_s <= MAX_SPEED_M_S) {
            return Err(Error::range(
                "motion.speed_m_s",
                number(self.speed_m_s),
                format!("a conveyor speed in 0 ..= {MAX_SPEED_M_S} m/s (0 = a still cube)"),
            ));
        }
        if !(self.travel_m >= 0.0 && self.travel_m <= MAX_TRAVEL_M) {
            return Err(Error::range(
                "motion.travel_m",
                number(self.travel_m),
                format!("a conveyor travel in 0 ..= {MAX_TRAVEL_M} metres"),
            ));
        }
        Ok(())
    }

    /// The farthest the belt can carry the cube in an episode of `duration_s` (s): its travel,
    /// or less where the speed cannot cover it in that time (m).
    pub fn reach_m(&self, duration_s: f64) -> f64 {
        if self.is_moving() {
            (self.speed_m_s * duration_s).min(self.travel_m)
        } else {
            0.0
        }
    }
}

/// A speed (m/s) as `episodes.csv` writes it (cm/s), rounded to whole µm/s so that the
/// decimal a grid gives (`2` cm/s) reads back as that value.
pub fn speed_cm_s_of(speed_m_s: f64) -> f64 {
    (speed_m_s * 1e6).round() / 1e4
}

/// One episode's belt: its direction and its [`MotionParams`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Conveyor {
    /// Unit direction of the motion (world xy).
    pub dir: Vector2<f64>,
    pub motion: MotionParams,
}

impl Conveyor {
    /// The belt of episode `seed` of run seed `seed_base`: its direction drawn from
    /// [`Stream::ConveyorDirection`], keyed by the seeds alone (so seed k moves the same way in
    /// every mode and cell: the paired design).
    pub fn new(motion: MotionParams, seed_base: u32, seed: u32) -> Self {
        let rng = CounterRng::new(seed_base, seed, 0, Stream::ConveyorDirection);
        let angle = std::f64::consts::TAU * rng.uniform(0) as f64;
        Self {
            dir: Vector2::new(angle.cos(), angle.sin()),
            motion,
        }
    }

    /// The direction of the motion (rad, world frame, from +x towards +y), in [0, 2π).
    pub fn direction_rad(&self) -> f64 {
        self.dir
            .y
            .atan2(self.dir.x)
            .rem_euclid(std::f64::consts::TAU)
    }

    /// Distance carried by time `t_s` (s since the episode's start): `min(v·t, travel)` (m).
    pub fn distance_m(&self, t_s: f64) -> f64 {
        (self.motion.speed_m_s * t_s.max(0.0)).min(self.motion.travel_m)
    }

    /// The cube's displacement by the belt at time `t_s` (s since the episode's start; world
    /// xy, m).
    pub fn displacement(&self, t_s: f64) -> Vector2<f64> {
        self.dir * self.distance_m(t_s)
    }

    /// The displacement over one control tick from `t_s` to `t_s + dt_s` (world xy, m).
    pub fn step(&self, t_s: f64, dt_s: f64) -> Vector2<f64> {
        self.dir * (self.distance_m(t_s + dt_s) - self.distance_m(t_s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_belt_carries_at_its_speed_until_its_travel() {
        let c = Conveyor::new(MotionParams::new(5.0, 0.1), 0, 3);
        assert!((c.dir.norm() - 1.0).abs() < 1e-12);
        assert_eq!(c.distance_m(0.0), 0.0);
        assert!((c.distance_m(1.0) - 0.05).abs() < 1e-15);
        assert_eq!(c.distance_m(2.0), 0.1);
        assert_eq!(c.distance_m(9.0), 0.1);
        let steps: Vector2<f64> = (0..300).map(|k| c.step(k as f64 * 0.01, 0.01)).sum();
        assert!((steps - c.displacement(3.0)).norm() < 1e-15);
        let a = c.direction_rad();
        assert!((0.0..std::f64::consts::TAU).contains(&a));
        assert!((Vector2::new(a.cos(), a.sin()) - c.dir).norm() < 1e-12);
    }

    #[test]
    fn directions_are_keyed_by_the_seeds_alone_and_spread_over_the_circle() {
        let m = MotionParams::new(2.0, 0.1);
        assert_eq!(Conveyor::new(m, 0, 3).dir, Conveyor::new(m, 0, 3).dir);
        let fast = MotionParams::new(10.0, 0.2);
        assert_eq!(Conveyor::new(m, 0, 3).dir, Conveyor::new(fast, 0, 3).dir);
        assert_ne!(Conveyor::new(m, 0, 3).dir, Conveyor::new(m, 1, 3).dir);
        let mean: Vector2<f64> = (0..2000).map(|k| Conveyor::new(m, 0, k).dir).sum();
        assert!(mean.norm() / 2000.0 < 0.05, "{mean}");
    }

    #[test]
    fn speeds_and_travels_out_of_range_are_refused_naming_the_key() {
        for (speed, travel, key) in [
            (-0.01, 0.1, "motion.speed_m_s"),
            (f64::NAN, 0.1, "motion.speed_m_s"),
            (0.51, 0.1, "motion.speed_m_s"),
            (0.1, -0.01, "motion.travel_m"),
            (0.1, 0.31, "motion.travel_m"),
            (0.1, f64::INFINITY, "motion.travel_m"),
        ] {
            let m = MotionParams {
                speed_m_s: speed,
                travel_m: travel,
            };
            let e = m.check().unwrap_err().to_string();
            assert!(e.starts_with(&format!("`{key}`")), "{e}");
        }
        assert!(MotionParams::new(50.0, 0.3).check().is_ok());
        assert!(MotionParams::default().check().is_ok());
        assert!(!MotionParams::default().is_moving());
        assert_eq!(MotionParams::new(2.0, 0.15).reach_m(3.0), 0.06);
        assert_eq!(MotionParams::new(2.0, 0.15).reach_m(15.0), 0.15);
        assert_eq!(speed_cm_s_of(0.05), 5.0);
    }
}

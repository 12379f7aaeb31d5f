//! The static model shared by every environment, and one episode's specification.

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use crate::config::{Config, RobotConfig};
use crate::error::{Error, Result};
use crate::perception::pf::PfParams;
use crate::perception::pf_cv::PfCvParams;
use crate::retarget::{
    BatchRetargeter, Mode, Retargeter, Retargeters, Stateful, StatefulRetargeter,
};
use crate::sim::camera::Camera;
use crate::sim::conveyor::{Conveyor, MotionParams};
use crate::sim::raycast::CameraPod;
use crate::sim::rng::{CounterRng, Stream};
use crate::sim::robot::{self as kinematics, IkParams};
use crate::sim::scene::CubePose;
use crate::sim::stream::StreamParams;

/// Read-only data shared by every environment.
#[derive(Debug, Clone)]
pub struct Model {
    pub cfg: Config,
    pub camera: Camera,
    pub cam: CameraPod,
    /// Robot base (world, m).
    pub base: Vector3<f64>,
    /// The EE orientation held throughout (top-down).
    pub ee_rot: Matrix3<f64>,
    /// Particle-filter parameters.
    pub pf: PfParams,
    /// The constant-velocity particle filter's own parameters (`uar-pf-cv`).
    pub pf_cv: PfCvParams,
    /// IK parameters (from `[robot]`).
    pub ik: IkParams,
    /// The custom modes this model can run and their retargeters (none from
    /// [`Model::new`]; add them with [`Model::with_retargeter`]).
    pub retargeters: Retargeters,
}

impl Model {
    /// Build the model of a validated config.
    pub fn new(cfg: Config) -> Result<Self> {
        cfg.validate()?;
        let camera = Camera::new(&cfg.camera);
        Ok(Self {
            cam: CameraPod::new(&camera),
            camera,
            base: Vector3::from(cfg.scene.robot_base_m),
            ee_rot: kinematics::top_down(),
            pf: PfParams::from_config(&cfg.pf),
            pf_cv: PfCvParams::from_config(&cfg),
            ik: ik_params(&cfg.robot),
            retargeters: Retargeters::default(),
            cfg,
        })
    }

    /// This model with one more custom mode, `name`, run by `retargeter`: episodes and
    /// grids of [`Mode::custom`]`(name)` then run through the same guard, two-stage decision
    /// and batched stages as the built-in modes. Refuses an invalid name
    /// ([`crate::retarget::CustomName`]) and a name added before.
    pub fn with_retargeter(
        self,
        name: &str,
        retargeter: impl Retargeter + 'static,
    ) -> Result<Self> {
        self.with_batch_retargeter(name, std::sync::Arc::new(retargeter))
    }

    /// This model with one more custom mode, `name`, run by a [`StatefulRetargeter`]: as
    /// [`Model::with_retargeter`], and each episode of the mode keeps the state
    /// `retargeter` makes for it, handed to it mutably at each of the episode's updates.
    pub fn with_stateful_retargeter(
        self,
        name: &str,
        retargeter: impl StatefulRetargeter + 'static,
    ) -> Result<Self> {
        self.with_batch_retargeter(name, std::sync::Arc::new(Stateful(retargeter)))
    }

    /// This model with one more custom mode, `name`, run by a [`BatchRetargeter`]: asked
    /// once per tick for all environments of the mode updating in that tick, wrapped in the
    /// same guard, two-stage decision and batched stages as a [`Retargeter`]. The same name
    /// rules as [`Model::with_retargeter`].
    pub fn with_batch_retargeter(
        mut self,
        name: &str,
        retargeter: std::sync::Arc<dyn BatchRetargeter>,
    ) -> Result<Self> {
        self.retargeters.add(name, retargeter)?;
        Ok(self)
    }

    /// The retargeter of `mode`: a built-in mode's, or the custom one added under its name
    /// ([`Error::NoRetargeter`] if there is none).
    pub fn retargeter(&self, mode: &Mode) -> Result<&dyn BatchRetargeter> {
        self.retargeters.get(mode)
    }

    /// The mode called `name`: a built-in mode or a custom mode of this model.
    pub fn mode(&self, name: &str) -> Result<Mode> {
        self.retargeters.mode(name)
    }

    /// Lag in control ticks, N = ⌊L/Δt⌋.
    pub fn lag_ticks(&self, lag_ms: f64) -> u32 {
        let dt_ms = 1000.0 / self.cfg.servo.rate_hz;
        (lag_ms / dt_ms + 1e-9).floor() as u32
    }

    /// The largest shift the reachable workspace allows (m).
    pub fn max_shift_m(&self) -> f64 {
        let s = &self.cfg.scene;
        s.reach_radius_m - s.init_half_size_m * std::f64::consts::SQRT_2
    }

    /// The farthest the belt of `spec` can carry its cube in an episode (m):
    /// [`MotionParams::reach_m`] over `episode.max_ticks` ticks.
    pub fn conveyor_reach_m(&self, spec: &EpisodeSpec) -> f64 {
        let duration_s = self.cfg.episode.max_ticks as f64 * self.cfg.dt();
        spec.motion.reach_m(duration_s)
    }

    /// Refuse a belt that, with the shift of `spec`, could carry the cube out of the reachable
    /// workspace for some direction (`max`: the largest shift the workspace allows): the belt's
    /// reach and the shift together may not exceed `max`. The error names `motion.travel_m`.
    fn check_conveyor_reach(&self, spec: &EpisodeSpec, max: f64) -> Result<()> {
        let reach = self.conveyor_reach_m(spec);
        if reach == 0.0 || reach + spec.shift_m <= max + 1e-12 {
            return Ok(());
        }
        let m = &spec.motion;
        Err(Error::range(
            "motion.travel_m",
            format!("{} m", m.travel_m),
            format!(
                "at most {} m with a belt of {} cm/s and a shift of {} cm: the belt (up to {} m in an episode of {} ticks) and the shift, in one direction, can carry the cube out of the reachable workspace (scene.reach_radius_m = {} m around the workspace centre, initial square ± {} m); lower the speed, motion.travel_m or the shift, or widen scene.reach_radius_m",
                ((max - spec.shift_m).max(0.0) * 1e4).floor() / 1e4,
                m.speed_cm_s(),
                (spec.shift_m * 1e6).round() / 1e4,
                (reach * 1e4).round() / 1e4,
                self.cfg.episode.max_ticks,
                self.cfg.scene.reach_radius_m,
                self.cfg.scene.init_half_size_m
            ),
        ))
    }

    /// Check an episode against this model: a mode it has a retargeter for, non-negative
    /// finite shift and lag, a conveyor in range ([`MotionParams::check`]), a shift that,
    /// with the conveyor's reach, keeps the cube in the reachable workspace, a lag shorter
    /// than the episode.
    pub fn validate_spec(&self, spec: &EpisodeSpec) -> Result<()> {
        self.retargeter(&spec.mode)?;
        if !(spec.shift_m.is_finite() && spec.shift_m >= 0.0) {
            return Err(Error::range(
                "shift",
                format!("{} cm", spec.shift_m * 100.0),
                "a non-negative shift in cm",
            ));
        }
        spec.motion.check()?;
        let max = self.max_shift_m();
        self.check_conveyor_reach(spec, max)?;
        if spec.shift_m > max + 1e-12 {
            return Err(Error::range(
                "shift",
                format!("{} cm", spec.shift_m * 100.0),
                format!(
                    "at most {:.2} cm: a larger shift can leave the reachable workspace (scene.reach_radius_m = {} m around the workspace centre, initial square ± {} m)",
                    max * 100.0,
                    self.cfg.scene.reach_radius_m,
                    self.cfg.scene.init_half_size_m
                ),
            ));
        }
        if !(spec.lag_ms.is_finite() && spec.lag_ms >= 0.0) {
            return Err(Error::range(
                "lag",
                format!("{} ms", spec.lag_ms),
                "a non-negative lag in ms",
            ));
        }
        spec.stream.check(1000.0 * self.cfg.dt())?;
        if spec.stream.is_stream() && spec.lag_ms != 0.0 {
            return Err(Error::range(
                "lag",
                format!("{} ms", spec.lag_ms),
                "0 with a camera stream (stream.period_ms > 0): the stream's frame latencies replace the paper's hold",
            ));
        }
        if self.lag_ticks(spec.lag_ms) >= self.cfg.episode.max_ticks / 2 {
            return Err(Error::range(
                "lag",
                format!("{} ms", spec.lag_ms),
                format!(
                    "less than half the episode ({} ticks)",
                    self.cfg.episode.max_ticks
                ),
            ));
        }
        Ok(())
    }
}

/// The IK parameters of a `[robot]` section.
pub fn ik_params(robot: &RobotConfig) -> IkParams {
    IkParams {
        damping: robot.ik_damping,
        max_iters: robot.ik_max_iters,
        tolerance_m: robot.ik_tolerance_m,
        orientation_tolerance_rad: robot.ik_orientation_tolerance_rad,
        nullspace_gain: robot.ik_nullspace_gain,
        neutral_q_rad: robot.neutral_q_rad,
    }
}

/// One episode to run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeSpec {
    pub mode: Mode,
    /// Teleport distance r (m).
    pub shift_m: f64,
    /// Injected perception lag L (ms).
    pub lag_ms: f64,
    /// Run seed (the grid's `--seed-base`).
    pub seed_base: u32,
    /// Episode seed index k: with the same `seed_base`, seed k draws the same initial cube
    /// pose, shift direction and sensor noise in every mode and cell (paired design).
    pub seed: u32,
    /// Shift direction (rad, world frame, from +x towards +y); `None` draws it.
    pub direction_rad: Option<f64>,
    /// The camera: on demand (the paper's, [`StreamParams::default`]) or a stream.
    pub stream: StreamParams,
    /// The conveyor: a still cube (the paper's, [`MotionParams::default`]) or a moving one.
    pub motion: MotionParams,
}

impl EpisodeSpec {
    /// The episode of `mode` at a shift of `shift_cm` (cm, as the grid's options give it) and a
    /// lag of `lag_ms` (ms), seed `seed` of run seed `seed_base`, its shift direction drawn.
    pub fn new(mode: Mode, shift_cm: f64, lag_ms: f64, seed_base: u32, seed: u32) -> Self {
        Self {
            mode,
            shift_m: shift_cm / 100.0,
            lag_ms,
            seed_base,
            seed,
            direction_rad: None,
            stream: StreamParams::default(),
            motion: MotionParams::default(),
        }
    }

    /// This episode with conveyor `motion`.
    pub fn with_motion(mut self, motion: MotionParams) -> Self {
        self.motion = motion;
        self
    }

    /// This episode's belt: its motion and its direction, drawn from the seeds alone.
    pub fn conveyor(&self) -> Conveyor {
        Conveyor::new(self.motion, self.seed_base, self.seed)
    }

    /// The cube's centre (world, m) at the start of control tick `tick` while the belt carries
    /// it, the trigger having fired in tick `trigger_tick` (if it did): the initial centre,
    /// plus the belt's displacement at t = `tick` × Δt, plus the shift r along the shift
    /// direction from the tick after the trigger's on. The pipeline's cube follows this path
    /// until the hand or a pad first touches it.
    pub fn conveyed_center(
        &self,
        cfg: &Config,
        tick: u32,
        trigger_tick: Option<u32>,
    ) -> Vector3<f64> {
        let (cube, dir) = self.draws(cfg);
        let belt = self.conveyor().displacement(tick as f64 * cfg.dt());
        let shift = match trigger_tick {
            Some(t) if t < tick => self.shift_m,
            _ => 0.0,
        };
        cube.center + Vector3::new(belt.x + shift * dir.cos(), belt.y + shift * dir.sin(), 0.0)
    }

    /// This episode with camera `stream`.
    pub fn with_stream(mut self, stream: StreamParams) -> Self {
        self.stream = stream;
        self
    }

    /// The initial cube pose and the shift direction of this episode (world frame).
    pub fn draws(&self, cfg: &Config) -> (CubePose, f64) {
        let s = &cfg.scene;
        let rng = CounterRng::new(self.seed_base, self.seed, 0, Stream::CubeInit);
        let [u, v] = rng.uniform2(0);
        let yaw = (2.0 * rng.uniform(1) as f64 - 1.0) * s.cube_yaw_max_rad;
        let cube = CubePose {
            center: Vector3::new(
                s.workspace_center_m[0] + (2.0 * u as f64 - 1.0) * s.init_half_size_m,
                s.workspace_center_m[1] + (2.0 * v as f64 - 1.0) * s.init_half_size_m,
                s.cube_edge_m / 2.0,
            ),
            yaw,
        };
        let dir = self.direction_rad.unwrap_or_else(|| {
            std::f64::consts::TAU
                * CounterRng::new(self.seed_base, self.seed, 0, Stream::ShiftDirection).uniform(0)
                    as f64
        });
        (cube, dir)
    }
}

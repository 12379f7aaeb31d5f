//! `ulag episode`: run one Shift×Lag episode and print its outcome.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};

use ulag::{EpisodeOutput, EpisodeSpec, Mode, Model, RunOptions};

use super::args::{backend_choice, open_backend, BackendChoice, CameraFlags, ConfigArgs};

/// The lag of `ulag episode` on an on-demand camera when `--lag-ms` is not given (ms).
const DEFAULT_LAG_MS: f64 = 200.0;

#[derive(clap::Args)]
pub struct EpisodeCmd {
    /// Retargeting mode: none, nearest, icp, uar, uar-pf, uar-pf-cv.
    #[arg(long, default_value = "nearest")]
    mode: String,
    /// Teleport distance r at the trigger (cm).
    #[arg(long, default_value_t = 6.0, allow_negative_numbers = true)]
    shift_cm: f64,
    /// Injected perception lag L (ms); the stale goals run for ⌊L/Δt⌋ ticks. The paper's
    /// hold, on an on-demand camera (default: 200; 0 with a camera stream, which takes no
    /// other).
    #[arg(long, allow_negative_numbers = true)]
    lag_ms: Option<f64>,
    /// Episode seed index (with --seed-base 0 this is the grid's seed k).
    #[arg(long, default_value_t = 0)]
    seed: u32,
    /// Run seed base.
    #[arg(long, default_value_t = 0)]
    seed_base: u32,
    /// Fix the shift direction (degrees from world +x towards +y) instead of drawing it.
    #[arg(long, allow_negative_numbers = true)]
    direction_deg: Option<f64>,
    /// Write one CSV row per control tick to FILE.
    #[arg(long, value_name = "FILE")]
    trace: Option<PathBuf>,
    /// Write every capture (depth .npy/.png, segmentation, cloud .ply, metadata .json)
    /// and retarget.json into DIR.
    #[arg(long, value_name = "DIR")]
    dump_frames: Option<PathBuf>,
    /// Write a Rerun recording of the episode to FILE (.rrd; open it with `rerun FILE`).
    /// Needs a ulag built with `--features rerun`.
    #[arg(long, value_name = "FILE")]
    rerun: Option<PathBuf>,
    /// Print the full record as JSON instead of a summary.
    #[arg(long)]
    json: bool,
    /// Backend for the batched stages: auto, cpu, gpu (as for `ulag grid`).
    #[arg(long, value_parser = backend_choice(), default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
    #[command(flatten)]
    cfg: ConfigArgs,
    // Last: the flags after a help heading are listed under it.
    #[command(flatten, next_help_heading = CameraFlags::OVERRIDES)]
    camera: CameraFlags,
}

/// The flag of the `[stream]` key `key` (`stream.period_ms` → `--period-ms`).
fn stream_flag(key: &str) -> Option<&'static str> {
    Some(match key {
        "stream.period_ms" => "--period-ms",
        "stream.latency" => "--latency",
        "stream.updates" => "--updates",
        "stream.drop_prob" => "--drop-prob",
        "stream.hold_prob" => "--hold-prob",
        _ => return None,
    })
}

/// A refusal of the episode's camera in the command line's words (the flag of the key it
/// names), `None` for another error.
fn camera_words(e: &ulag::Error) -> Option<String> {
    match e {
        ulag::Error::OutOfRange {
            key,
            value,
            expected,
        } => stream_flag(key).map(|flag| format!("{flag} {value}: expected {expected}")),
        ulag::Error::StreamOnly { key, value } => stream_flag(key).map(|flag| {
            format!("{flag} {value} needs a camera stream: give --period-ms above 0 (e.g. 33.3, a 30 Hz camera), or leave {flag} out")
        }),
        _ => None,
    }
}

impl EpisodeCmd {
    /// The episode these options name (checked against `model`).
    fn spec(&self, model: &Model) -> Result<EpisodeSpec> {
        let mode: Mode = self.mode.parse()?;
        if let Some(d) = self.direction_deg {
            if !d.is_finite() {
                bail!("--direction-deg {d}: expected a finite angle in degrees");
            }
        }
        let camera = self.camera.params(&model.cfg);
        let lag_ms = match self.lag_ms {
            Some(l) if l != 0.0 && camera.is_stream() => bail!(
                "--lag-ms {l} with --period-ms {}: a lag is the paper's hold on an on-demand camera, and a camera stream's frame latencies replace it; leave --lag-ms out (0 with a stream) or give --lag-ms 0",
                camera.period_ms
            ),
            Some(l) => l,
            None if camera.is_stream() => 0.0,
            None => DEFAULT_LAG_MS,
        };
        let spec = EpisodeSpec {
            direction_rad: self.direction_deg.map(f64::to_radians),
            ..EpisodeSpec::new(mode, self.shift_cm, lag_ms, self.seed_base, self.seed)
                .with_stream(camera)
                .with_motion(model.cfg.motion.params())
        };
        if let Err(e) = model.validate_spec(&spec) {
            match camera_words(&e) {
                Some(text) => bail!(text),
                None => return Err(anyhow::Error::new(e).context("invalid episode")),
            }
        }
        if let Some(dir) = &self.dump_frames {
            let non_empty = dir.exists()
                && std::fs::read_dir(dir)
                    .map(|mut d| d.next().is_some())
                    .unwrap_or(true);
            if non_empty {
                bail!(
                    "--dump-frames {}: directory exists and is not empty",
                    dir.display()
                );
            }
        }
        Ok(spec)
    }

    pub fn run(self) -> Result<()> {
        if let Some(path) = self.rerun.as_ref().filter(|_| !cfg!(feature = "rerun")) {
            let e = ulag::Error::RerunNotBuilt { path: path.clone() };
            return Err(anyhow::Error::new(e).context("--rerun"));
        }
        let model = Model::new(self.cfg.build()?)?;
        let spec = self.spec(&model)?;
        let opts = RunOptions {
            trace: self.trace.is_some() || self.rerun.is_some(),
            dump_frames: self.dump_frames.is_some() || self.rerun.is_some(),
        };
        let be = open_backend(self.backend)?;
        let info = be.backend.info();
        note!("backend: {} on {}", info.kind, info.adapter);
        let start = Instant::now();
        #[cfg(feature = "rerun")]
        let tap = ulag::io::rerun::ParticleTap::new(be.backend.as_ref());
        #[cfg(feature = "rerun")]
        let backend: &dyn ulag::backend::Backend = &tap;
        #[cfg(not(feature = "rerun"))]
        let backend = be.backend.as_ref();
        let out = ulag::run_batch(&model, backend, &[spec], &opts)?
            .0
            .remove(0);
        let wall_ms = start.elapsed().as_secs_f64() * 1e3;
        if let Some(path) = &self.trace {
            write_trace(path, &out)?;
        }
        if let Some(dir) = &self.dump_frames {
            ulag::io::dumps::dump_frames(&model, dir, &out)?;
        }
        #[cfg(feature = "rerun")]
        if let Some(path) = &self.rerun {
            ulag::io::rerun::write_recording(&model, path, &out, &tap.take())
                .with_context(|| format!("--rerun {}", path.display()))?;
        }
        if self.json {
            // The CSV row, plus what the row only summarises: event ticks and points per capture.
            let mut v = serde_json::to_value(&out.record)?;
            if let Some(m) = v.as_object_mut() {
                m.insert("events".into(), serde_json::to_value(out.events)?);
                m.insert(
                    "points_per_capture".into(),
                    serde_json::to_value(&out.points_per_capture)?,
                );
            }
            println!("{}", serde_json::to_string_pretty(&v)?);
        } else {
            print_summary(&model, &out, wall_ms);
        }
        Ok(())
    }
}

fn write_trace(path: &Path, out: &EpisodeOutput) -> Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("--trace {}", path.display()))?;
    }
    ulag::io::trace::write_trace_csv(path, &out.trace)?;
    Ok(())
}

fn print_summary(model: &Model, out: &EpisodeOutput, wall_ms: f64) {
    let r = &out.record;
    println!("mode              {}", r.mode);
    println!(
        "shift, lag        {} cm, {} ms (seed {})",
        r.shift_cm, r.lag_ms, r.seed
    );
    if let Some(latency) = &r.latency {
        println!(
            "camera            a frame every {} ms, latency {latency}, updates {}, drop {}, hold {}",
            r.period_ms, r.updates, r.drop_prob, r.hold_prob
        );
    }
    println!("success           {}", r.success);
    println!("outcome           {}", r.outcome);
    match r.retarget_latency_ms {
        Some(l) => println!(
            "retarget latency  {l:.1} ms (+ {:.3} ms compute)",
            r.retarget_compute_ms
        ),
        None => println!("retarget latency  - (episode ended before the update)"),
    }
    println!("two-stage         {}", r.two_stage);
    println!("guard rejected    {}", r.guard_rejected);
    println!("EE travel         {:.4} m", r.ee_travel_m);
    println!("final cube error  {:.4} m", r.final_error_m);
    println!(
        "ticks             {} ({:.2} s simulated)",
        r.ticks,
        r.ticks as f64 * model.cfg.dt()
    );
    println!("cube points       {:?} per capture", out.points_per_capture);
    println!("wall time         {wall_ms:.2} ms");
}

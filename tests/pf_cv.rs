//! `uar-pf-cv`'s constant-velocity particle filter against a constant-velocity truth, and
//! the mode end to end: its config keys refused out of range, episodes on a still cube and
//! on a camera stream.

use rand::{Rng, SeedableRng};
use ulag::backend::{Backend, PfCvTask, ReferenceBackend};
use ulag::perception::pf::{PfBatch, PfJob};
use ulag::perception::pf_cv::{predict_ahead, velocity_belief, PfCvParams};
use ulag::pipeline::Model;
use ulag::sim::stream::{LatencySpec, StreamParams, UpdatePolicy};
use ulag::{run_batch, Config, EpisodeSpec, Mode, RunOptions};

/// Measurement noise of the synthetic frames, per axis (m): about a pose proxy's error.
const NOISE_M: f64 = 0.002;

/// What the filter believes after weighing frames of a cube at `start` (world, m) moving at
/// `v` (m/s), captured at `times` (s) with ±`NOISE_M` Gaussian noise: the belief's mean,
/// mean velocity and the position it predicts `lead_s` after the last capture, for episode
/// `episode`; and the velocity error after each frame (m/s).
struct Run {
    velocity: [f64; 2],
    predicted: [f64; 3],
    velocity_errors: Vec<f64>,
}

fn run(episode: u32, start: [f64; 3], v: [f64; 2], times: &[f64], lead_s: f64) -> Run {
    let belt = Belt {
        v,
        stops_s: f64::INFINITY,
    };
    run_with(&Config::default(), episode, start, belt, times, lead_s)
}

/// A belt's velocity (world frame, m/s) and the time (s) it stops.
#[derive(Clone, Copy)]
struct Belt {
    v: [f64; 2],
    stops_s: f64,
}

impl Belt {
    /// The cube's displacement (m) at `t` (s).
    fn moved(&self, t: f64) -> [f64; 2] {
        let t = t.min(self.stops_s);
        [self.v[0] * t, self.v[1] * t]
    }

    /// The cube's velocity (m/s) at `t` (s).
    fn velocity(&self, t: f64) -> [f64; 2] {
        if t < self.stops_s {
            self.v
        } else {
            [0.0, 0.0]
        }
    }
}

fn run_with(
    cfg: &Config,
    episode: u32,
    start: [f64; 3],
    belt: Belt,
    times: &[f64],
    lead_s: f64,
) -> Run {
    let cv = PfCvParams::from_config(cfg);
    let mut rng = rand::rngs::StdRng::seed_from_u64(episode as u64);
    let mut normal = || {
        let (u1, u2): (f64, f64) = (1.0 - rng.random::<f64>(), rng.random());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    };
    let mut batch = PfBatch::new(1, cv.pf.particles);
    let mut errors = Vec::new();
    let mut last = times[0];
    for (j, &t) in times.iter().enumerate() {
        let d = belt.moved(t);
        let z = [
            (start[0] + d[0] + NOISE_M * normal()) as f32,
            (start[1] + d[1] + NOISE_M * normal()) as f32,
            (start[2] + NOISE_M * normal()) as f32,
        ];
        let job = PfJob {
            offset: 0,
            seed: 5,
            episode,
            tick: (t * 100.0).round() as u32,
            z,
            dt: (t - last) as f32,
            sigma: [NOISE_M as f32; 3],
            use_z: 1.0,
        };
        last = t;
        let tasks = &mut PfCvTask::of(&mut batch, &[job]);
        if j == 0 {
            ReferenceBackend.pf_cv_seed(&cv, tasks).unwrap();
        } else {
            ReferenceBackend.pf_cv_update(&cv, tasks).unwrap();
        }
        let b = batch.belief(0);
        let vb = velocity_belief(&batch, 0, &b.mean);
        let v = belt.velocity(t);
        errors.push((vb.mean[0] - v[0]).hypot(vb.mean[1] - v[1]));
    }
    let b = batch.belief(0);
    let vb = velocity_belief(&batch, 0, &b.mean);
    let (predicted, _) = predict_ahead(&b, &vb, cv.accel_q as f64, lead_s);
    Run {
        velocity: vb.mean,
        predicted,
        velocity_errors: errors,
    }
}

/// A 30 Hz camera's capture times over `seconds`, each jittered by up to ±5 ms (known ages).
fn capture_times(seconds: f64, jitter_seed: u64) -> Vec<f64> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(jitter_seed);
    (0..(seconds * 30.0) as usize)
        .map(|j| j as f64 / 30.0 + rng.random_range(-0.005..0.005))
        .collect()
}

/// One episode of a cube at constant velocity, predicted 0.5 s ahead of its last frame.
struct Tracked {
    /// Error of the prediction (m).
    led: f64,
    /// Error of aiming at the truth at the last frame (m): v · 0.5 s.
    unled: f64,
    /// Velocity error after the last frame, and after the fourth (m/s).
    velocity_error: f64,
    early_velocity_error: f64,
}

/// Cubes at four velocities (2–10 cm/s), six episodes each, tracked under `cfg`.
fn tracked_at_constant_velocity(cfg: &Config) -> Vec<Vec<Tracked>> {
    let (start, lead) = ([0.02, -0.03, 0.02], 0.5);
    [[0.05, 0.0], [0.0, -0.1], [0.07, 0.07], [-0.02, 0.03]]
        .into_iter()
        .enumerate()
        .map(|(k, v)| {
            (0..6)
                .map(|episode| {
                    let times = capture_times(1.5, 10 * k as u64 + episode as u64);
                    let belt = Belt {
                        v,
                        stops_s: f64::INFINITY,
                    };
                    let r = run_with(cfg, episode, start, belt, &times, lead);
                    let t = times.last().unwrap() + lead;
                    let truth = [start[0] + v[0] * t, start[1] + v[1] * t];
                    Tracked {
                        led: (r.predicted[0] - truth[0]).hypot(r.predicted[1] - truth[1]),
                        unled: v[0].hypot(v[1]) * lead,
                        velocity_error: *r.velocity_errors.last().unwrap(),
                        early_velocity_error: r.velocity_errors[3],
                    }
                })
                .collect()
        })
        .collect()
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.collect();
    v.iter().sum::<f64>() / v.len() as f64
}

fn median(v: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = v.collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn the_constant_velocity_model_alone_predicts_a_cube_moving_at_constant_velocity() {
    let mut cfg = Config::default();
    cfg.pf_cv.stop_rate_per_s = 0.0;
    for (k, eps) in tracked_at_constant_velocity(&cfg).iter().enumerate() {
        for (e, t) in eps.iter().enumerate() {
            // 0.5 s ahead of the last frame: within 15 mm of the truth.
            assert!(t.led < 0.015, "velocity {k} episode {e}: {} m off", t.led);
            assert!(t.velocity_error < 0.03, "velocity {k} episode {e}");
        }
        // The velocity estimate converges: after 1.5 s of frames its error is a fraction of
        // its error after 0.1 s (means over the episodes).
        let first = mean(eps.iter().map(|t| t.early_velocity_error));
        let last = mean(eps.iter().map(|t| t.velocity_error));
        assert!(last < 0.5 * first, "velocity {k}: {first} → {last} m/s");
    }
}

#[test]
fn the_filter_predicts_a_cube_moving_at_constant_velocity() {
    // With the stop hypothesis (the default), a frame or two cannot tell a stop from noise:
    // now and then the stopped particles weigh enough to slow the mean velocity, so the
    // bounds are on medians and means, not every episode.
    let all = tracked_at_constant_velocity(&Config::default());
    for (k, eps) in all.iter().enumerate() {
        let led = median(eps.iter().map(|t| t.led));
        assert!(led < 0.01, "velocity {k}: median {led} m off at +0.5 s");
        let first = median(eps.iter().map(|t| t.early_velocity_error));
        let last = median(eps.iter().map(|t| t.velocity_error));
        assert!(
            last < 0.5 * first,
            "velocity {k}: {first} → {last} m/s (medians)"
        );
    }
    let led = mean(all.iter().flatten().map(|t| t.led));
    let unled = mean(all.iter().flatten().map(|t| t.unled));
    println!(
        "mean error at +0.5 s: {:.1} mm led, {:.1} mm not led",
        led * 1e3,
        unled * 1e3
    );
    // Leading pays: a third or less of the error of aiming at the last frame's position.
    assert!(led < unled / 3.0, "{led} vs {unled}");
}

#[test]
fn a_still_cube_stays_put() {
    let start = [-0.04, 0.05, 0.02];
    for episode in 0..8 {
        let r = run(
            episode,
            start,
            [0.0, 0.0],
            &capture_times(1.0, episode as u64),
            0.6,
        );
        let err = (r.predicted[0] - start[0]).hypot(r.predicted[1] - start[1]);
        // 0.6 s ahead (a descent and the closing): within 1 cm of where it stands.
        assert!(err < 0.01, "episode {episode}: {err} m off at +0.6 s");
        let speed = r.velocity[0].hypot(r.velocity[1]);
        assert!(speed < 0.02, "episode {episode}: {:?} m/s", r.velocity);
    }
}

/// The prediction errors (m), `lead_s` ahead of frames that end `after_s` after the belt
/// stopped, of belts at 5–10 cm/s that stop at 0.6 s, under `cfg`.
fn errors_after_a_stop(cfg: &Config, after_s: f64, lead_s: f64) -> Vec<f64> {
    let start = [0.03, -0.02, 0.02];
    let mut errors = Vec::new();
    for (k, v) in [[0.1, 0.0], [0.0, -0.07], [0.05, 0.05]]
        .into_iter()
        .enumerate()
    {
        let belt = Belt { v, stops_s: 0.6 };
        for episode in 0..6 {
            let times = capture_times(0.6 + after_s, 10 * k as u64 + episode as u64);
            let r = run_with(cfg, episode, start, belt, &times, lead_s);
            let rest = belt.moved(f64::INFINITY);
            let truth = [start[0] + rest[0], start[1] + rest[1]];
            errors.push((r.predicted[0] - truth[0]).hypot(r.predicted[1] - truth[1]));
        }
    }
    errors
}

#[test]
fn a_belt_that_stops_is_followed_within_a_few_frames() {
    let cfg = Config::default();
    let mut without = Config::default();
    without.pf_cv.stop_rate_per_s = 0.0;
    for after_s in [0.2, 0.4] {
        let with_stop = errors_after_a_stop(&cfg, after_s, 0.5);
        let cv_only = errors_after_a_stop(&without, after_s, 0.5);
        let (a, b) = (
            mean(with_stop.iter().copied()),
            mean(cv_only.iter().copied()),
        );
        println!(
            "{after_s} s after the stop, +0.5 s: mean {:.1} mm with the stop, {:.1} mm without",
            a * 1e3,
            b * 1e3
        );
        // Six frames after the stop the belief is at rest within 1 cm on average, where the
        // constant-velocity model alone still extrapolates the belt by centimetres.
        assert!(a < 0.01 && a < b / 4.0, "{after_s} s: {a} vs {b} m");
        let worst = median(with_stop.iter().copied());
        assert!(worst < 0.006, "{after_s} s: median {worst} m");
    }
}

#[test]
fn pf_cv_keys_out_of_range_are_refused_naming_them() {
    for (key, value, expected) in [
        ("accel_q_m2_per_s3", -0.1, "m²/s³"),
        ("accel_q_m2_per_s3", 2.0, "m²/s³"),
        ("init_velocity_sigma_m_s", f64::NAN, "m/s"),
        ("init_velocity_sigma_m_s", 1.5, "m/s"),
        ("max_lead_s", -1.0, "seconds"),
        ("max_lead_s", 11.0, "seconds"),
        ("stop_rate_per_s", -0.5, "1/s"),
        ("stop_rate_per_s", 20.0, "1/s"),
    ] {
        let mut cfg = Config::default();
        match key {
            "accel_q_m2_per_s3" => cfg.pf_cv.accel_q_m2_per_s3 = value,
            "init_velocity_sigma_m_s" => cfg.pf_cv.init_velocity_sigma_m_s = value,
            "stop_rate_per_s" => cfg.pf_cv.stop_rate_per_s = value,
            _ => cfg.pf_cv.max_lead_s = value,
        }
        let e = cfg.validate().unwrap_err().to_string();
        assert!(
            e.contains(&format!("pf_cv.{key}")) && e.contains(expected),
            "{key} = {value}: {e}"
        );
        assert!(Model::new(cfg).is_err());
    }
    Config::default().validate().unwrap();
}

#[test]
fn the_mode_is_built_in_but_not_a_paper_mode() {
    let m: Mode = "uar-pf-cv".parse().unwrap();
    assert_eq!(m, Mode::UarPfCv);
    assert_eq!(m.to_string(), "uar-pf-cv");
    assert!(Mode::ALL.contains(&m) && !Mode::PAPER.contains(&m));
    assert!(Mode::custom("UAR-PF-CV").is_err());
    assert_eq!(
        ulag::experiment::grid::GridSpec::paper().modes,
        Mode::PAPER.to_vec()
    );
}

/// Episodes of `mode` at `shift_cm` on `stream`, seeds 0..`seeds`: their successes and the
/// leads (s) of the updates that took.
fn episodes(
    mode: Mode,
    shift_cm: f64,
    lag_ms: f64,
    stream: &StreamParams,
    seeds: u32,
) -> (u32, Vec<f64>) {
    let model = Model::new(Config::default()).unwrap();
    let specs: Vec<EpisodeSpec> = (0..seeds)
        .map(|s| EpisodeSpec::new(mode.clone(), shift_cm, lag_ms, 0, s).with_stream(stream.clone()))
        .collect();
    let (out, _) = run_batch(&model, &ReferenceBackend, &specs, &RunOptions::default()).unwrap();
    let leads = out
        .iter()
        .filter_map(|o| match o.retarget.as_ref()?.detail.as_ref()? {
            ulag::retarget::RetargetDetail::Pf(p) => p.lead_s,
            _ => None,
        })
        .collect();
    (out.iter().map(|o| o.record.success as u32).sum(), leads)
}

#[test]
fn episodes_on_a_still_cube_lead_by_the_time_to_contact_and_succeed() {
    let (ok, leads) = episodes(Mode::UarPfCv, 0.0, 200.0, &StreamParams::default(), 12);
    assert!(ok >= 11, "{ok}/12 successes");
    assert_eq!(leads.len(), 12);
    // On demand the fresh frame is of age zero: the lead is the servo's descent and the
    // closing of the pads (a few tenths of a second), never the cap.
    for l in &leads {
        assert!((0.2..1.5).contains(l), "lead {l} s");
    }
    let (walk, _) = episodes(Mode::UarPf, 0.0, 200.0, &StreamParams::default(), 12);
    println!("still cube, 0 cm, 200 ms: uar-pf-cv {ok}/12, uar-pf {walk}/12");
}

#[test]
fn episodes_on_a_camera_stream_weigh_every_frame() {
    let stream = StreamParams {
        period_ms: 33.3,
        latency: LatencySpec::parse("lognormal:100:0.5").unwrap(),
        updates: UpdatePolicy::EveryFrame,
        ..StreamParams::default()
    };
    let (ok, leads) = episodes(Mode::UarPfCv, 4.0, 0.0, &stream, 12);
    assert!(ok >= 10, "{ok}/12 successes");
    assert!(
        !leads.is_empty() && leads.iter().all(|l| *l > 0.0 && *l <= 2.0),
        "{leads:?}"
    );
}

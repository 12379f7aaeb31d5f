//! The conveyor: until the hand or a pad first touches it the cube follows the analytic path
//! (start + belt + the shift after the trigger) tick by tick, in the trace and in every capture
//! (on demand and on a stream); from that touch on the belt no longer moves it; the contact
//! columns; the belt's direction is the seed's in every mode; a belt that could carry the cube
//! out of reach is refused before anything runs.

use ulag::pipeline::{ContactFlag, EpisodeOutput, EpisodeRecord, Model, TracePhase};
use ulag::sim::conveyor::MotionParams;
use ulag::sim::stream::{LatencySpec, StreamParams};
use ulag::{run_episode, Config, EpisodeSpec, Mode, RunOptions};

fn clean() -> Model {
    Model::new(Config::clean()).unwrap()
}

fn moving(mode: Mode, shift_cm: f64, speed_cm_s: f64, travel_m: f64, seed: u32) -> EpisodeSpec {
    EpisodeSpec::new(mode, shift_cm, 100.0, 0, seed)
        .with_motion(MotionParams::new(speed_cm_s, travel_m))
}

fn record(m: &Model, spec: EpisodeSpec) -> EpisodeRecord {
    run_episode(m, spec, &RunOptions::default()).unwrap().record
}

fn traced(m: &Model, spec: EpisodeSpec) -> EpisodeOutput {
    let opts = RunOptions {
        trace: true,
        dump_frames: true,
    };
    run_episode(m, spec, &opts).unwrap()
}

/// The tick the trigger fired in (the lag's first trace row is the tick after it).
fn trigger_tick(out: &EpisodeOutput) -> Option<u32> {
    let lag = out.trace.iter().find(|r| r.phase == TracePhase::Lag)?;
    Some(lag.tick - 1)
}

/// The first tick in which the hand or a pad touched the cube, as the trace flags it.
fn first_touch(out: &EpisodeOutput) -> Option<u32> {
    let touch = |f: ContactFlag| !matches!(f, ContactFlag::None | ContactFlag::Table);
    out.trace.iter().find(|r| touch(r.contact)).map(|r| r.tick)
}

fn distance(a: [f64; 3], b: nalgebra::Vector3<f64>) -> f64 {
    (nalgebra::Vector3::from(a) - b).norm()
}

#[test]
fn the_cube_follows_the_analytic_path_until_the_first_touch() {
    let m = clean();
    let mut carried_mm = Vec::new();
    for seed in 0..6 {
        let spec = moving(Mode::Nearest, 2.0, 5.0, 0.08, seed);
        let out = traced(&m, spec.clone());
        let (t, touch) = (trigger_tick(&out), first_touch(&out).unwrap());
        let start = spec.conveyed_center(&m.cfg, 0, None);
        for r in out.trace.iter().filter(|r| r.tick < touch) {
            // A row shows the end of its tick: the start of the next.
            let want = spec.conveyed_center(&m.cfg, r.tick + 1, t);
            assert!(
                distance(r.cube, want) < 1e-12,
                "seed {seed} tick {}: {:?} vs {want}",
                r.tick,
                r.cube
            );
            assert_eq!(r.cube_yaw, out.trace[0].cube_yaw, "the yaw stays");
        }
        // Every capture of the cube before the touch saw it on that path, at its tick.
        for f in out.frames.iter().filter(|f| f.tick <= touch) {
            let want = spec.conveyed_center(&m.cfg, f.tick, t);
            assert!(
                distance(f.cube.center.into(), want) < 1e-12,
                "frame {}",
                f.tick
            );
        }
        let belt = spec.conveyed_center(&m.cfg, touch, None) - start;
        carried_mm.push(belt.norm() * 1000.0);
    }
    // 5 cm/s for the second or so of the approach: centimetres, not a still cube.
    assert!(carried_mm.iter().all(|&d| d > 20.0), "{carried_mm:?}");
}

#[test]
fn a_stream_frame_shows_the_cube_where_it_was_at_its_capture_tick() {
    let m = clean();
    let stream = StreamParams {
        period_ms: 33.3,
        latency: LatencySpec::Fixed { ms: 66.0 },
        ..StreamParams::default()
    };
    // uar-pf takes every frame of the approach.
    let spec = EpisodeSpec::new(Mode::UarPf, 2.0, 0.0, 0, 1)
        .with_stream(stream)
        .with_motion(MotionParams::new(5.0, 0.08));
    let out = traced(&m, spec.clone());
    let touch = first_touch(&out).unwrap();
    let trigger = trigger_tick(&out);
    let early: Vec<_> = out.frames.iter().filter(|f| f.tick <= touch).collect();
    assert!(early.len() > 3, "{} frames before the touch", early.len());
    for f in early {
        let want = spec.conveyed_center(&m.cfg, f.tick, trigger);
        assert!(
            distance(f.cube.center.into(), want) < 1e-12,
            "frame {}",
            f.tick
        );
    }
}

#[test]
fn after_the_first_touch_the_belt_no_longer_moves_the_cube() {
    let m = clean();
    let mut still_ticks = 0;
    for seed in 0..6 {
        // 2 cm/s and 8 cm of travel: the belt would still be running at the end.
        let spec = moving(Mode::Nearest, 2.0, 2.0, 0.08, seed);
        let out = traced(&m, spec.clone());
        let touch = first_touch(&out).unwrap();
        let t = trigger_tick(&out).unwrap();
        assert!(touch > t, "seed {seed}: the touch comes after the trigger");
        for w in out.trace.windows(3).filter(|w| w[0].tick > touch) {
            // No contact in this tick nor the last (no coast after a push), no trigger.
            let free = w[1..].iter().all(|r| r.contact == ContactFlag::None);
            let belt = spec.conveyed_center(&m.cfg, w[2].tick + 1, None)
                - spec.conveyed_center(&m.cfg, w[2].tick, None);
            if free && belt.norm() > 1e-6 {
                assert_eq!(w[2].cube, w[1].cube, "seed {seed} tick {}", w[2].tick);
                still_ticks += 1;
            }
        }
    }
    assert!(still_ticks > 50, "{still_ticks} ticks checked");
}

#[test]
fn the_first_pad_contact_is_recorded_in_the_grasp_frame() {
    let m = clean();
    for seed in 0..6 {
        let still = record(&m, EpisodeSpec::new(Mode::Nearest, 0.0, 0.0, 0, seed));
        let (dx, dy) = (still.contact_dx_mm.unwrap(), still.contact_dy_mm.unwrap());
        assert!((still.contact_offset_mm.unwrap() - dx.hypot(dy)).abs() < 1e-9);
        // A still cube under the hand: the pads meet it centred to a few mm.
        assert!(
            still.success && dx.abs() < 5.0 && dy.abs() < 25.0,
            "{still:?}"
        );
        assert_eq!((still.speed_cm_s, still.conveyor_dir_rad), (0.0, None));
    }
    // The hand closes where the cube was: on a cube moving 10 cm/s the pads meet it far
    // off centre, along the belt.
    let mut moved_mm = Vec::new();
    for seed in 0..6 {
        let r = record(&m, moving(Mode::Nearest, 0.0, 10.0, 0.1, seed));
        assert_eq!(r.speed_cm_s, 10.0);
        if let Some(o) = r.contact_offset_mm {
            moved_mm.push(o);
        }
    }
    let mean = moved_mm.iter().sum::<f64>() / moved_mm.len().max(1) as f64;
    assert!(mean > 5.0, "{moved_mm:?}");
}

#[test]
fn no_pad_contact_leaves_the_columns_empty() {
    let m = clean();
    // `none` after a 10 cm shift closes on nothing.
    let empty = (0..10).find_map(|seed| {
        let r = record(&m, EpisodeSpec::new(Mode::None, 10.0, 0.0, 0, seed));
        (r.push_total_m == 0.0 && !r.landed_on_top).then_some(r)
    });
    let r = empty.expect("an episode that never touches the cube");
    assert_eq!(
        (r.contact_dx_mm, r.contact_dy_mm, r.contact_offset_mm),
        (None, None, None)
    );
}

#[test]
fn seed_k_moves_the_same_way_in_every_mode() {
    let m = clean();
    let dirs: Vec<Option<f64>> = [Mode::None, Mode::Nearest, Mode::UarPf]
        .into_iter()
        .map(|mode| {
            let spec = moving(mode, 4.0, 2.0, 0.05, 7);
            record(&m, spec).conveyor_dir_rad
        })
        .collect();
    assert!(
        dirs[0].is_some() && dirs.iter().all(|d| *d == dirs[0]),
        "{dirs:?}"
    );
}

#[test]
fn a_belt_that_could_leave_the_reach_is_refused_naming_the_key() {
    let m = clean();
    // 0.16 m reach, ± 4 cm square: 10.34 cm of room, 4 cm of it the shift's.
    let ok = moving(Mode::Nearest, 4.0, 5.0, 0.06, 0);
    m.validate_spec(&ok).unwrap();
    let e = m
        .validate_spec(&moving(Mode::Nearest, 4.0, 5.0, 0.07, 0))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("`motion.travel_m` = 0.07 m"), "{e}");
    assert!(e.contains("at most 0.0634 m with a belt of 5 cm/s"), "{e}");
    // A slow belt that cannot cover its travel in an episode (15 s) is held to what it covers.
    m.validate_spec(&moving(Mode::Nearest, 4.0, 0.4, 0.3, 0))
        .unwrap();
    for (speed_cm_s, key) in [(-1.0, "motion.speed_m_s"), (f64::NAN, "motion.speed_m_s")] {
        let e = m
            .validate_spec(&moving(Mode::Nearest, 0.0, speed_cm_s, 0.05, 0))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with(&format!("`{key}`")), "{e}");
    }
    // The config's belt: the model takes it (`--set` in any order), its episodes are checked.
    let mut cfg = Config::clean();
    cfg.motion.speed_m_s = 0.05;
    let m = Model::new(cfg.clone()).unwrap();
    let spec = EpisodeSpec::new(Mode::Nearest, 0.0, 0.0, 0, 0).with_motion(cfg.motion.params());
    let e = m.validate_spec(&spec).unwrap_err().to_string();
    assert!(
        e.starts_with("`motion.travel_m` = 0.15 m is out of range: expected at most 0.1034 m"),
        "{e}"
    );
}

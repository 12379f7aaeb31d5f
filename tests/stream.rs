//! The camera stream through the whole pipeline: frame statistics, the `once` and
//! `every-frame` update policies, the paired design across modes, drops, and determinism
//! across thread counts and batch compositions.

use ulag::backend::CpuBackend;
use ulag::pipeline::{EpisodeOutput, Model};
use ulag::sim::stream::{LatencySpec, StreamParams, UpdatePolicy};
use ulag::{run_batch, Config, EpisodeRecord, EpisodeSpec, Mode, Outcome, RunOptions};

fn stream(latency: &str, updates: UpdatePolicy, drop_prob: f64) -> StreamParams {
    StreamParams {
        period_ms: 33.3,
        latency: LatencySpec::parse(latency).unwrap(),
        drop_prob,
        hold_prob: 0.0,
        updates,
    }
}

fn specs(modes: &[Mode], shifts: &[f64], s: &StreamParams, seeds: u32) -> Vec<EpisodeSpec> {
    let mut v = Vec::new();
    for m in modes {
        for &r in shifts {
            for seed in 0..seeds {
                v.push(EpisodeSpec::new(m.clone(), r, 0.0, 0, seed).with_stream(s.clone()));
            }
        }
    }
    v
}

fn model() -> Model {
    Model::new(Config::default()).unwrap()
}

fn run_on(m: &Model, specs: &[EpisodeSpec], opts: &RunOptions) -> Vec<EpisodeOutput> {
    run_batch(m, &CpuBackend, specs, opts).unwrap().0
}

/// The rows of `specs`, the measured column zeroed.
fn rows(specs: &[EpisodeSpec]) -> Vec<EpisodeRecord> {
    run_on(&model(), specs, &RunOptions::default())
        .into_iter()
        .map(|o| EpisodeRecord {
            retarget_compute_ms: 0.0,
            ..o.record
        })
        .collect()
}

fn count(rows: &[EpisodeRecord], f: impl Fn(&EpisodeRecord) -> bool) -> usize {
    rows.iter().filter(|r| f(r)).count()
}

#[test]
fn a_fixed_latency_is_the_frames_latency_and_ages_lie_within_a_tick_of_it() {
    let s = stream("fixed:66", UpdatePolicy::Once, 0.0);
    for r in rows(&specs(&[Mode::Nearest], &[4.0], &s, 10)) {
        assert_eq!(r.latency.as_deref(), Some("fixed:66"));
        assert_eq!((r.period_ms, r.updates), (33.3, UpdatePolicy::Once));
        assert_eq!(r.frame_latency_ms_mean, Some(66.0), "{r:?}");
        assert_eq!(r.frame_latency_ms_max, Some(66.0));
        let age = r.frame_age_ms_mean.unwrap();
        // Delivered at the first 10 ms tick at or after the arrival.
        assert!((66.0..76.0 + 1e-9).contains(&age), "age {age}");
        assert_eq!(r.frames_dropped, Some(0));
        // About one frame per 33.3 ms from the trigger to the end.
        let after_trigger_s = r.frames_delivered.unwrap() as f64 * 0.0333;
        assert!(after_trigger_s > 0.3 && after_trigger_s < r.ticks as f64 * 0.01);
        if r.guard_rejected {
            // The guard discarded the one frame: the stale goals stay, no latency.
            assert_eq!((r.updates_applied, r.retarget_latency_ms), (0, None));
            continue;
        }
        assert_eq!(r.updates_applied, 1);
        // The update waits for the first frame captured after the trigger: its latency
        // and the wait for its capture (less than a period), in whole ticks.
        let wait = r.retarget_latency_ms.unwrap();
        assert!((60.0..=66.0 + 33.3 + 10.0).contains(&wait), "{wait} ms");
    }
}

#[test]
fn under_once_every_retargeting_mode_waits_for_the_same_frame_of_a_seed() {
    // Paired design: before the trigger every mode moves alike, and the stream is keyed by
    // seed and frame, so the update's frame and so its latency are the seed's, in every mode.
    let s = stream("lognormal:100:0.5", UpdatePolicy::Once, 0.05);
    let modes = [Mode::Nearest, Mode::Icp, Mode::Uar, Mode::UarPf];
    let r = rows(&specs(&modes, &[6.0], &s, 12));
    let per_mode: Vec<&[EpisodeRecord]> = r.chunks(12).collect();
    for seed in 0..12 {
        let first = &per_mode[0][seed];
        for rows in &per_mode[1..] {
            let other = &rows[seed];
            if first.guard_rejected || other.guard_rejected {
                continue;
            }
            assert_eq!(
                first.retarget_latency_ms, other.retarget_latency_ms,
                "seed {seed}: {} vs {}",
                first.mode, other.mode
            );
        }
        assert!(per_mode.iter().all(|rows| rows[seed].updates_applied <= 1));
    }
}

#[test]
fn every_frame_keeps_updating_where_once_updates_once() {
    let modes = [Mode::None, Mode::Nearest, Mode::UarPf];
    let once = rows(&specs(
        &modes,
        &[6.0],
        &stream("fixed:66", UpdatePolicy::Once, 0.0),
        8,
    ));
    let each = rows(&specs(
        &modes,
        &[6.0],
        &stream("fixed:66", UpdatePolicy::EveryFrame, 0.0),
        8,
    ));
    for (a, b) in once.iter().zip(&each) {
        assert_eq!(b.updates, UpdatePolicy::EveryFrame);
        match a.mode {
            Mode::None => assert_eq!((a.updates_applied, b.updates_applied), (0, 0)),
            _ => {
                assert!(a.updates_applied <= 1);
                assert!(b.updates_applied > 1, "{b:?}");
            }
        }
    }
    // The stale goals of `none` never change, whatever the policy: the same episodes.
    assert_eq!(
        once[..8],
        each[..8]
            .iter()
            .map(|r| EpisodeRecord {
                updates: UpdatePolicy::Once,
                ..r.clone()
            })
            .collect::<Vec<_>>()[..]
    );
}

#[test]
fn later_frames_rescue_the_updates_whose_one_frame_the_guard_discarded() {
    let modes = [Mode::Nearest, Mode::Uar];
    let shifts = [2.0, 6.0, 10.0];
    let once = rows(&specs(
        &modes,
        &shifts,
        &stream("fixed:66", UpdatePolicy::Once, 0.0),
        20,
    ));
    let each = rows(&specs(
        &modes,
        &shifts,
        &stream("fixed:66", UpdatePolicy::EveryFrame, 0.0),
        20,
    ));
    let fallbacks = |r: &[EpisodeRecord]| count(r, |r| r.outcome == Outcome::GuardFallback);
    assert!(
        fallbacks(&once) > 0,
        "the one occluded frame happens on a stream too"
    );
    assert!(
        fallbacks(&each) < fallbacks(&once),
        "every-frame {} vs once {} guard fallbacks",
        fallbacks(&each),
        fallbacks(&once)
    );
    // A guard fallback means the guard discarded every frame it saw after the trigger.
    assert!(each
        .iter()
        .filter(|r| r.outcome == Outcome::GuardFallback)
        .all(|r| r.updates_applied == 0));
}

#[test]
fn dropped_frames_are_counted_and_never_delivered() {
    let s = StreamParams {
        drop_prob: 0.5,
        ..stream("uniform:20:80", UpdatePolicy::Once, 0.0)
    };
    let r = rows(&specs(&[Mode::Nearest], &[2.0], &s, 30));
    let delivered: u32 = r.iter().map(|r| r.frames_delivered.unwrap()).sum();
    let dropped: u32 = r.iter().map(|r| r.frames_dropped.unwrap()).sum();
    let share = dropped as f64 / (delivered + dropped) as f64;
    assert!(
        (0.4..0.6).contains(&share),
        "{dropped} of {} dropped",
        delivered + dropped
    );
    for r in &r {
        let (mean, max) = (
            r.frame_latency_ms_mean.unwrap(),
            r.frame_latency_ms_max.unwrap(),
        );
        assert!(
            (20.0..=80.0).contains(&mean) && mean <= max && max <= 80.0,
            "{r:?}"
        );
    }
}

#[test]
fn latency_alone_never_ends_an_episode_without_a_detection() {
    // 250 ms is 25 ticks, longer than the 20 ticks the plan may wait after a first frame.
    let s = stream("fixed:250", UpdatePolicy::Once, 0.0);
    let r = rows(&specs(&[Mode::None, Mode::Nearest], &[0.0, 4.0], &s, 10));
    assert_eq!(count(&r, |r| r.outcome == Outcome::NoDetection), 0);
    assert!(count(&r, |r| r.success) >= 20, "the unshifted ones succeed");
}

#[test]
fn a_stream_grid_is_the_same_on_any_thread_count_and_batch_composition() {
    let mut all = Vec::new();
    for updates in UpdatePolicy::ALL {
        let s = StreamParams {
            hold_prob: 0.3,
            ..stream("lognormal:100:0.5", updates, 0.05)
        };
        all.extend(specs(&Mode::ALL, &[4.0, 10.0], &s, 3));
    }
    let whole = rows(&all);
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| rows(&all));
    assert_eq!(whole, one_thread);
    let mut halves = rows(&all[..all.len() / 2 + 7]);
    halves.extend(rows(&all[all.len() / 2 + 7..]));
    assert_eq!(whole, halves);
}

#[test]
fn the_trace_shows_each_delivered_frame_and_its_age() {
    let s = stream("fixed:66", UpdatePolicy::EveryFrame, 0.0);
    let spec = specs(&[Mode::Nearest], &[4.0], &s, 1);
    let opts = RunOptions {
        trace: true,
        ..RunOptions::default()
    };
    let out = run_on(&model(), &spec, &opts).remove(0);
    let frames: Vec<(u32, f64)> = out.trace.iter().filter_map(|t| t.frame).collect();
    // One frame per 33.3 ms: one in three or four ticks, each 66 to 76 ms old.
    let ticks = out.trace.len() as f64;
    assert!(
        (frames.len() as f64 - ticks / 3.33).abs() < 3.0,
        "{} frames",
        frames.len()
    );
    assert!(frames.windows(2).all(|w| w[1].0 == w[0].0 + 1));
    assert!(frames.iter().all(|f| (66.0..76.0 + 1e-9).contains(&f.1)));
}

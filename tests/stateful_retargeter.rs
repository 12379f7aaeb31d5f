//! Per-episode retargeter state (`StatefulRetargeter`, `BatchRetargeter::new_state`): made
//! once per episode, handed back mutably at each of its updates with the episode it belongs
//! to, never shared between episodes, freed when the episode ends; a stateful mode whose
//! state changes nothing (the running mean of one fresh proxy) reproduces `nearest` row for
//! row. On demand there is one update per episode (`update_index` 0); on a stream with
//! `every-frame`, the same state carries across the episode's updates in order.

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use ulag::backend::CpuBackend;
use ulag::retarget::{
    goals_at, Mode, Needs, RetargetDetail, RetargetInput, RetargetOutput, StatefulRetargeter,
};
use ulag::sim::stream::{LatencySpec, StreamParams, UpdatePolicy};
use ulag::{run_batch, run_batch_streaming, Config, EpisodeRecord, EpisodeSpec, Model, RunOptions};

const MODE: &str = "mean-of-fresh";

/// Counts the states alive: one more when made, one fewer when dropped.
struct Alive(Arc<AtomicUsize>);

impl Drop for Alive {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// One episode's state: which state it is, whose, and the fresh proxies seen so far.
struct Tally {
    id: usize,
    episode: EpisodeSpec,
    calls: u32,
    sum: [f64; 3],
    _alive: Alive,
}

/// What one call saw.
#[derive(Debug, Clone)]
struct Call {
    state_id: usize,
    state_episode: EpisodeSpec,
    episode: EpisodeSpec,
    calls: u32,
    update_index: u32,
    now_s: f64,
    fresh_s: [f64; 2],
    stale_s: [f64; 2],
}

/// Goals from the running mean of the fresh proxies of the episode's updates (eqs. 2–4 at
/// Table I's margins), keeping a log of every call; its clones share the counts and the log.
#[derive(Default, Clone)]
struct MeanOfFresh {
    made: Arc<AtomicUsize>,
    alive: Arc<AtomicUsize>,
    log: Arc<Mutex<Vec<Call>>>,
}

impl StatefulRetargeter for MeanOfFresh {
    type State = Tally;
    fn needs(&self) -> Needs {
        Needs {
            retargets: true,
            ..Needs::default()
        }
    }
    fn new_state(&self, episode: &EpisodeSpec) -> Tally {
        self.alive.fetch_add(1, Ordering::SeqCst);
        Tally {
            id: self.made.fetch_add(1, Ordering::SeqCst),
            episode: episode.clone(),
            calls: 0,
            sum: [0.0; 3],
            _alive: Alive(self.alive.clone()),
        }
    }
    fn retarget(
        &self,
        cfg: &Config,
        input: &RetargetInput<'_>,
        state: &mut Tally,
    ) -> Option<RetargetOutput> {
        state.calls += 1;
        let p = input.fresh.proxy.center;
        let n = state.calls as f64;
        let mut mean = [0.0; 3];
        for a in 0..3 {
            state.sum[a] += p[a];
            mean[a] = state.sum[a] / n;
        }
        self.log.lock().unwrap().push(Call {
            state_id: state.id,
            state_episode: state.episode.clone(),
            episode: input.episode.clone(),
            calls: state.calls,
            update_index: input.update_index,
            now_s: input.now_s,
            fresh_s: [input.fresh.capture_s, input.fresh.arrival_s],
            stale_s: [input.stale.capture_s, input.stale.arrival_s],
        });
        Some(RetargetOutput {
            goals: goals_at(cfg, &mean.into(), &input.nominal),
            estimate: mean,
            margins: input.nominal,
            detail: RetargetDetail::None,
        })
    }
}

fn model() -> (Model, MeanOfFresh) {
    let probe = MeanOfFresh::default();
    let model = Model::new(Config::default())
        .unwrap()
        .with_stateful_retargeter(MODE, probe.clone())
        .unwrap();
    (model, probe)
}

/// Every episode of `modes` × shifts {0, 4, 8} cm × lags {0, 100, 300} ms × 6 seeds.
fn specs(modes: &[Mode]) -> Vec<EpisodeSpec> {
    let mut out = Vec::new();
    for mode in modes {
        for shift in [0.0, 4.0, 8.0] {
            for lag in [0.0, 100.0, 300.0] {
                out.extend((0..6).map(|k| EpisodeSpec::new(mode.clone(), shift, lag, 0, k)));
            }
        }
    }
    out
}

/// The calls of each state, in order, checked against the episode they were made for: one
/// state per episode, one episode per state, its count of calls carried from call to call.
fn calls_by_state(log: &[Call]) -> HashMap<usize, Vec<Call>> {
    let mut by_state: HashMap<usize, Vec<Call>> = HashMap::new();
    for c in log {
        assert_eq!(c.state_episode, c.episode, "a state met another episode");
        by_state.entry(c.state_id).or_default().push(c.clone());
    }
    let mut owner: HashMap<String, usize> = HashMap::new();
    for (id, calls) in &by_state {
        let key = format!("{:?}", calls[0].episode);
        let other = owner.insert(key.clone(), *id);
        assert!(other.is_none(), "two states for {key}");
        for (n, c) in calls.iter().enumerate() {
            assert_eq!(c.calls as usize, n + 1, "state {id} lost a call");
        }
    }
    by_state
}

fn as_nearest(r: &EpisodeRecord) -> EpisodeRecord {
    let mut r = r.clone();
    r.retarget_compute_ms = 0.0;
    r.mode = Mode::Nearest;
    r
}

#[test]
fn each_episode_gets_its_own_state_once_and_one_update_on_demand_reproduces_nearest() {
    let (model, probe) = model();
    let custom = model.mode(MODE).unwrap();
    let specs = specs(&[Mode::Nearest, custom.clone()]);
    let (out, _) = run_batch(&model, &CpuBackend, &specs, &RunOptions::default()).unwrap();
    let n = specs.len() / 2;
    assert_eq!(
        probe.made.load(Ordering::SeqCst),
        n,
        "one state per episode"
    );
    assert_eq!(
        probe.alive.load(Ordering::SeqCst),
        0,
        "states outlived the run"
    );
    for (a, b) in out[..n].iter().zip(&out[n..]) {
        assert_eq!(b.record.mode, custom);
        assert_eq!(as_nearest(&b.record), as_nearest(&a.record));
    }
    let log = probe.log.lock().unwrap();
    let by_state = calls_by_state(&log);
    let updated = out[n..]
        .iter()
        .filter(|o| o.retarget.as_ref().is_some_and(|r| r.goals_after.is_some()))
        .count();
    assert!(updated > n / 2, "only {updated} of {n} episodes retargeted");
    assert_eq!(by_state.len(), updated);
    for c in log.iter() {
        // On demand: one update, right after the hold, from a capture of age zero taken after
        // the stale one.
        assert_eq!((c.calls, c.update_index), (1, 0), "{c:?}");
        assert_eq!(c.fresh_s, [c.now_s; 2], "{c:?}");
        assert!(
            c.stale_s[0] == c.stale_s[1] && c.stale_s[0] < c.now_s,
            "{c:?}"
        );
    }
}

#[test]
fn an_episodes_state_is_freed_when_the_episode_ends_not_when_the_batch_does() {
    let (model, probe) = model();
    let specs = specs(&[model.mode(MODE).unwrap()]);
    let mut finished = 0;
    let mut seen_running = false;
    run_batch_streaming(
        &model,
        &CpuBackend,
        &specs,
        &RunOptions::default(),
        &mut |done| {
            finished += done.len();
            let alive = probe.alive.load(Ordering::SeqCst);
            assert_eq!(
                alive,
                specs.len() - finished,
                "after {finished} episodes ended"
            );
            seen_running |= finished > 0 && finished < specs.len();
            Ok(())
        },
    )
    .unwrap();
    assert_eq!(finished, specs.len());
    assert!(seen_running, "every episode ended in the same tick");
}

#[test]
fn on_a_stream_the_state_follows_the_episode_through_its_updates_in_order() {
    let (model, probe) = model();
    let stream = StreamParams {
        period_ms: 33.3,
        latency: LatencySpec::Fixed { ms: 66.0 },
        updates: UpdatePolicy::EveryFrame,
        ..StreamParams::default()
    };
    let mut specs = Vec::new();
    for shift in [0.0, 4.0, 8.0] {
        for k in 0..8 {
            let spec = EpisodeSpec::new(model.mode(MODE).unwrap(), shift, 0.0, 0, k);
            specs.push(spec.with_stream(stream.clone()));
        }
    }
    run_batch(&model, &CpuBackend, &specs, &RunOptions::default()).unwrap();
    assert_eq!(probe.made.load(Ordering::SeqCst), specs.len());
    assert_eq!(probe.alive.load(Ordering::SeqCst), 0);
    let log = probe.log.lock().unwrap();
    let by_state = calls_by_state(&log);
    assert!(
        by_state.len() > specs.len() / 2,
        "{} retargeted",
        by_state.len()
    );
    for calls in by_state.values() {
        assert_eq!(calls[0].episode.stream, stream);
        assert_eq!(calls[0].update_index, 0, "{:?}", calls[0]);
        for w in calls.windows(2) {
            assert!(w[1].update_index > w[0].update_index, "{w:?}");
            assert!(w[1].now_s > w[0].now_s, "{w:?}");
        }
        for c in calls {
            let [capture, arrival] = c.fresh_s;
            assert!(capture <= arrival && arrival <= c.now_s + 1e-12, "{c:?}");
        }
    }
    // Every frame that arrives after the trigger asks again: state carries across updates.
    assert!(
        by_state.values().any(|c| c.len() > 1),
        "some episode was asked more than once"
    );
}

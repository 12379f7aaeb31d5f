//! The per-tick stage pipeline over a whole batch.
//!
//! One control tick is, in order:
//!
//! 1. **capture** — on demand, environments due a capture (the plan capture until one is
//!    valid, one every `camera.period_ticks` during the approach, the fresh capture after the
//!    lag); with a camera stream, the frames captured this tick keep their view and the
//!    frames arriving now that something consumes are taken. Each builds its scene, raycasts
//!    the region of interest and runs the sensor model on the [`Backend`], then computes the
//!    pose proxy;
//! 2. **retarget** — environments holding a fresh capture or frame run the guard, their
//!    retargeter and the two-stage decision (on demand and under `once` exactly once, under
//!    `every-frame` at each frame);
//! 3. **servo + IK + FK** — the Cartesian servo steps the EE target towards the active
//!    waypoint by at most Δmax, the DLS IK tracks it, FK gives the EE actually reached;
//! 4. **contact** — landing, closing and pushes against the cube; a captured cube follows;
//! 5. **fsm** — waypoint arrival, the trigger (teleport by r), gripper waits, outcomes;
//! 6. **log** — trace rows.
//!
//! Captures happen at the start of a tick, so on demand the stale goals run for exactly
//! N = ⌊L/Δt⌋ ticks after the trigger and the new goals act from the tick of the fresh
//! capture; a stream's frame acts from the first tick starting at or after its arrival.
//! Every stage is a function of the batch state alone; the order in which rayon visits
//! environments cannot change a result. The task itself advances only through the fsm stage: the
//! other stages ask it which capture is due, hand it the plan and the retarget goals, and let
//! it end an episode.

mod batch;
mod capture;
mod contact;
mod frames;
mod fsm;
mod log;
pub mod model;
mod motion;
pub mod outcome;
pub mod output;
mod retarget;
mod state;
pub mod timings;

pub use fsm::{Phase, TracePhase};
pub use model::{EpisodeSpec, Model};
pub use output::{EpisodeOutput, EpisodeRecord, FrameRecord, RetargetReport, SkipReason, TraceRow};
pub use state::{CapturePurpose, ContactFlag};
pub use timings::{Stage, StageShares, StageTimings};

use batch::{take_output, BatchState};
use capture::stage_capture;
use contact::stage_contact;
use fsm::stage_fsm;
use log::stage_log;
use motion::stage_servo_ik_fk;
use retarget::stage_retarget;

use crate::backend::Backend;
use crate::error::Result;

/// What to record besides the per-episode results.
#[derive(Debug, Clone, Copy, Default)]
pub struct RunOptions {
    /// Keep one [`TraceRow`] per tick per episode.
    pub trace: bool,
    /// Also render every capture at full resolution for `--dump-frames`.
    pub dump_frames: bool,
}

/// Run every episode of `specs` as one batch to completion; outputs in `specs` order.
pub fn run_batch(
    model: &Model,
    backend: &dyn Backend,
    specs: &[EpisodeSpec],
    opts: &RunOptions,
) -> Result<(Vec<EpisodeOutput>, StageTimings)> {
    let mut out: Vec<Option<EpisodeOutput>> = (0..specs.len()).map(|_| None).collect();
    let timings = run_batch_streaming(model, backend, specs, opts, &mut |done| {
        for (i, o) in done {
            out[i] = Some(o);
        }
        Ok(())
    })?;
    Ok((
        out.into_iter()
            .map(|o| o.expect("every episode finishes"))
            .collect(),
        timings,
    ))
}

/// Run `specs` as one batch; at the end of every tick, hand the episodes that finished in
/// it (with their index in `specs`; none, in most ticks) to `sink`, and free their state. An
/// error from `sink` stops the run: `sink` is also where a caller stops a batch early.
pub fn run_batch_streaming(
    model: &Model,
    backend: &dyn Backend,
    specs: &[EpisodeSpec],
    opts: &RunOptions,
    sink: &mut dyn FnMut(Vec<(usize, EpisodeOutput)>) -> Result<()>,
) -> Result<StageTimings> {
    let mut st = BatchState::new(model, specs)?;
    let mut emitted = vec![false; st.len()];
    let mut timings = StageTimings::default();
    while emitted.iter().any(|e| !e) {
        let t = &mut timings;
        t.time(Stage::Capture, || {
            stage_capture(model, backend, &mut st, opts)
        })?;
        t.time(Stage::Retarget, || stage_retarget(model, backend, &mut st))?;
        t.time(Stage::ServoIkFk, || stage_servo_ik_fk(model, &mut st));
        t.time(Stage::Contact, || stage_contact(model, &mut st));
        t.time(Stage::Fsm, || stage_fsm(model, st.tick, st.rows()));
        t.time(Stage::Log, || -> Result<()> {
            if opts.trace {
                stage_log(model, &mut st);
            }
            let finished: Vec<usize> = (0..st.len())
                .filter(|&i| st.task[i].done && !emitted[i])
                .collect();
            let end = st.tick + 1;
            let done: Vec<(usize, EpisodeOutput)> = finished
                .into_iter()
                .map(|i| {
                    emitted[i] = true;
                    (i, take_output(model, &mut st, i, end))
                })
                .collect();
            sink(done)
        })?;
        st.tick += 1;
        t.ticks = st.tick;
    }
    Ok(timings)
}

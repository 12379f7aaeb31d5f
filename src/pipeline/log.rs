//! Stage 6, log: one trace row per tick per episode.

use rayon::prelude::*;

use crate::pipeline::batch::BatchState;
use crate::pipeline::fsm::{Phase, TracePhase};
use crate::pipeline::model::*;
use crate::pipeline::output::*;

/// Stage 6: trace rows.
pub fn stage_log(model: &Model, st: &mut BatchState) {
    let dt = model.cfg.dt();
    let tick = st.tick;
    let delivered: Vec<Option<(u32, f64)>> = st
        .stream
        .iter()
        .map(|s| s.as_ref().and_then(|s| s.delivered_now))
        .collect();
    st.rows_and_traces()
        .zip(delivered)
        .for_each(|((env, trace), frame)| {
            let (task, robot, cube, flag) = (&*env.task, &*env.robot, &*env.cube, *env.flag);
            let outcome = &*env.outcome;
            let done = TracePhase::Task(Phase::Done);
            if task.done && outcome.is_some() && trace.last().is_some_and(|r| r.phase == done) {
                return;
            }
            trace.push(TraceRow {
                tick,
                t_s: tick as f64 * dt,
                phase: task.trace_phase(tick),
                q: robot.q,
                ee: robot.ee,
                goal: task.current_goal().unwrap_or(robot.cmd),
                gripper_width_m: robot.width,
                cube: cube.pose.center.into(),
                cube_yaw: cube.pose.yaw,
                contact: flag,
                frame,
            });
        });
}

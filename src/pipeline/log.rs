//! Stage 6, log: one trace row per tick per episode.

use rayon::prelude::*;

use crate::pipeline::fsm::*;
use crate::pipeline::model::*;
use crate::pipeline::output::*;
use crate::pipeline::state::*;

/// Stage 6: trace rows.
pub fn stage_log(model: &Model, st: &mut BatchState) {
    let dt = model.cfg.dt();
    let tick = st.tick;
    (
        st.trace.par_iter_mut(),
        st.task.par_iter(),
        st.robot.par_iter(),
        st.cube.par_iter(),
        st.contact_flag.par_iter(),
        st.outcome.par_iter(),
    )
        .into_par_iter()
        .for_each(|(trace, task, robot, cube, flag, outcome)| {
            if task.done && outcome.is_some() && trace.last().is_some_and(|r| r.phase == "done") {
                return;
            }
            let goal = match task.steps.get(task.at) {
                Some(Step::Move { goal, .. }) => *goal,
                _ => robot.cmd,
            };
            let phase = if task.done {
                "done"
            } else if task.in_lag(tick) {
                "lag"
            } else {
                task.phase.name()
            };
            trace.push(TraceRow {
                tick,
                t_s: tick as f64 * dt,
                phase,
                q: robot.q,
                ee: robot.ee,
                goal,
                gripper_width_m: robot.width,
                cube: cube.pose.center.into(),
                cube_yaw: cube.pose.yaw,
                contact: flag,
            });
        });
}

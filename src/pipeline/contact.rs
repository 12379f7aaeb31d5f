//! Stage 4, contact: landing, closing and pushes against the cube; a captured cube follows.

use crate::pipeline::motion::track;
use nalgebra::Vector3;
use rayon::prelude::*;

use crate::pipeline::model::*;
use crate::pipeline::state::*;
use crate::sim::contact::{self, GraspEvent, HandState};

/// Stage 4: contact.
pub fn stage_contact(model: &Model, st: &mut BatchState) {
    let cfg = &model.cfg;
    let tick = st.tick;
    (
        st.task.par_iter_mut(),
        st.robot.par_iter_mut(),
        st.cube.par_iter_mut(),
        st.events.par_iter_mut(),
        st.outcome.par_iter_mut(),
        st.contact_flag.par_iter_mut(),
    )
        .into_par_iter()
        .for_each(|(task, robot, cube, events, outcome, flag)| {
            if task.done {
                return;
            }
            *flag = "none";
            if cube.held {
                cube.pose.center = Vector3::from(robot.ee) + Vector3::from(cube.offset);
                cube.blocked_ticks = 0;
                *flag = "held";
                return;
            }
            let table_floor = cfg.gripper.finger_tip_below_ee_m;
            let mut blocked = false;
            if !cube.ignore_until_open {
                let prev = HandState {
                    ee: Vector3::from(robot.ee_prev),
                    width: robot.width_prev,
                };
                let new = HandState {
                    ee: Vector3::from(robot.ee),
                    width: robot.width,
                };
                let step = contact::step(cfg, &prev, &new, &mut cube.pose);
                if let Some(floor) = step.ee_z_floor {
                    blocked = true;
                    events.landed_on_top_tick.get_or_insert(tick);
                    *flag = "top";
                    if robot.ee[2] < floor {
                        robot.cmd[2] = floor;
                        track(model, robot, outcome, task);
                    }
                }
                if step.push_m > 0.0 {
                    *flag = "push";
                    events.push_total_m += step.push_m;
                    if events.push_total_m > cfg.contact.push_event_m
                        && events.side_contact_tick.is_none()
                    {
                        events.side_contact_tick = Some(tick);
                    }
                }
                if let Some(g) = step.grasp {
                    *flag = "grasp";
                    cube.close_event = Some(g);
                    match g {
                        GraspEvent::Captured => {
                            cube.held = true;
                            cube.offset = (cube.pose.center - Vector3::from(robot.ee)).into();
                            robot.width_target = robot.width;
                        }
                        GraspEvent::UnderReach => cube.ignore_until_open = true,
                        GraspEvent::EdgePinch => {}
                    }
                } else if step.centering_m > 0.0 {
                    *flag = "pads";
                }
            }
            if robot.cmd[2] < table_floor - 1e-9 && !task.done {
                // The finger tips rest on the table: a fixture jam if it persists.
                robot.cmd[2] = table_floor;
                track(model, robot, outcome, task);
                blocked = true;
                *flag = "table";
            }
            cube.blocked_ticks = if blocked { cube.blocked_ticks + 1 } else { 0 };
        });
}

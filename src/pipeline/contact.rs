//! Stage 4, contact: the conveyor carries a cube it still holds, then landing, closing and
//! pushes against the cube; a captured cube follows. The first touch of the hand or a pad
//! hands the cube over from the conveyor to the contact model for good.

use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;

use crate::pipeline::batch::BatchState;
use crate::pipeline::fsm::EnvRow;
use crate::pipeline::model::*;
use crate::pipeline::motion::track;
use crate::pipeline::state::*;
use crate::sim::contact::{self, GraspEvent, HandState};

/// The hand against the cube over this tick's motion: landing on its top (the EE is held at
/// the floor it gives), pushes, closing on it. Returns true if the descent was blocked.
fn cube_contact(model: &Model, env: &mut EnvRow<'_>, tick: u32) -> bool {
    let cfg = &model.cfg;
    let (robot, cube, events) = (&mut *env.robot, &mut *env.cube, &mut *env.events);
    let prev = HandState {
        ee: Vector3::from(robot.ee_prev),
        width: robot.width_prev,
    };
    let new = HandState {
        ee: Vector3::from(robot.ee),
        width: robot.width,
    };
    let mut push_v = Vector2::from(cube.push_v);
    let before = cube.pose.center;
    let step = contact::step(cfg, &prev, &new, &mut cube.pose, &mut push_v);
    cube.push_v = push_v.into();
    if step.pad_touch && cube.pad_contact_m.is_none() {
        let g = model.ee_rot.transpose() * (before - new.ee);
        cube.pad_contact_m = Some([g.x, g.y]);
    }
    if step.pad_touch || step.hand_touch {
        cube.conveyor = None;
    }
    let mut blocked = false;
    if let Some(floor) = step.ee_z_floor {
        blocked = true;
        events.landed_on_top_tick.get_or_insert(tick);
        *env.flag = ContactFlag::Top;
        if robot.ee[2] < floor {
            robot.cmd[2] = floor;
            track(model, robot, env.outcome, env.task);
        }
    }
    if step.push_m > 0.0 {
        *env.flag = ContactFlag::Push;
        events.push_total_m += step.push_m;
        if events.push_total_m > cfg.contact.push_event_m && events.side_contact_tick.is_none() {
            events.side_contact_tick = Some(tick);
        }
    }
    if let Some(g) = step.grasp {
        *env.flag = ContactFlag::Grasp;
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
        *env.flag = ContactFlag::Pads;
    }
    blocked
}

/// The conveyor's step over tick `tick`: a cube it still carries moves by the belt's
/// displacement from t = tick × Δt to the tick's end (so that at the start of each tick it
/// lies where [`EpisodeSpec::conveyed_center`] puts it).
fn convey(model: &Model, cube: &mut CubeState, tick: u32) {
    if let Some(belt) = cube.conveyor {
        let dt = model.cfg.dt();
        let d = belt.step(tick as f64 * dt, dt);
        cube.pose.center.x += d.x;
        cube.pose.center.y += d.y;
    }
}

/// Stage 4 for one environment.
fn step_contact(model: &Model, env: &mut EnvRow<'_>, tick: u32) {
    if env.task.done {
        return;
    }
    *env.flag = ContactFlag::None;
    let cube = &mut *env.cube;
    if cube.held {
        cube.pose.center = Vector3::from(env.robot.ee) + Vector3::from(cube.offset);
        cube.blocked_ticks = 0;
        *env.flag = ContactFlag::Held;
        return;
    }
    convey(model, cube, tick);
    let table_floor = model.cfg.gripper.finger_tip_below_ee_m;
    let mut blocked = false;
    if !env.cube.ignore_until_open {
        blocked = cube_contact(model, env, tick);
    }
    if env.robot.cmd[2] < table_floor - 1e-9 && !env.task.done {
        // The finger tips rest on the table: a fixture jam if it persists.
        env.robot.cmd[2] = table_floor;
        track(model, env.robot, env.outcome, env.task);
        blocked = true;
        *env.flag = ContactFlag::Table;
    }
    let cube = &mut *env.cube;
    cube.blocked_ticks = if blocked { cube.blocked_ticks + 1 } else { 0 };
}

/// Stage 4: contact.
pub fn stage_contact(model: &Model, st: &mut BatchState) {
    let tick = st.tick;
    st.rows()
        .for_each(|mut env| step_contact(model, &mut env, tick));
}

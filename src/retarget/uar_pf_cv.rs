//! `uar-pf-cv`: a retargeter that leads the lag — goals where the constant-velocity
//! particle filter's belief says the cube will be when the pads reach it, with UAR margins
//! grown by the belief's spread there.

use nalgebra::Vector3;

use super::{
    goals_at, two_stage_decision, uar_margins, Goals, Margins, Needs, Reaim, RetargetDetail,
    RetargetInput, RetargetOutput, Retargeter,
};
use crate::config::Config;
use crate::perception::pf_cv::{predict_ahead, PfCvParams};

/// Rounds of the lead's fixed point: the lead gives the goals, the goals the servo's path and
/// so the lead; goals a few millimetres apart change the path by as much, under a tick.
const LEAD_ROUNDS: usize = 3;

/// The time (s) from now until the pads reach a cube at the goals `g` (world, m), for the
/// hand at `ee` (world, m) executing the goals `current`: the servo's path to the grasp as
/// the update will queue it — UP to the safe height, across to the pre-grasp's x, y and DOWN
/// when the two-stage rule fires for the re-aim from `current` to `g` (cube centre `est`),
/// else straight to the grasp — at Δmax per tick (`servo.max_step_m`, the servo's speed
/// limit), then the pads closing from fully open to the cube's edge at `gripper.speed_m_s`.
pub fn time_to_contact_s(
    cfg: &Config,
    ee: &[f64; 3],
    current: &Goals,
    g: &Goals,
    est: &[f64; 3],
) -> f64 {
    let reaim = Reaim {
        ee,
        width: cfg.gripper.max_width_m,
        old: current,
        new: g,
        estimate: est,
    };
    let path_m = if two_stage_decision(cfg, &reaim).fires() {
        let safe = ee[2].max(g.pre[2] + cfg.offsets.clearance_m);
        let across = (g.pre[0] - ee[0]).hypot(g.pre[1] - ee[1]);
        (safe - ee[2]) + across + (safe - g.grasp[2])
    } else {
        (Vector3::from(g.grasp) - Vector3::from(*ee)).norm()
    };
    let ticks = (path_m / cfg.servo.max_step_m).ceil();
    let closing_s =
        ((cfg.gripper.max_width_m - cfg.scene.cube_edge_m) / cfg.gripper.speed_m_s).max(0.0);
    ticks * cfg.dt() + closing_s
}

/// UAR-PF-CV: the constant-velocity particle filter's belief at the fresh frame's capture
/// time, predicted ahead by the frame's age plus [`time_to_contact_s`] (recomputed at each
/// update, capped at `pf_cv.max_lead_s`); goals at the predicted mean, with the UAR margins
/// of the fresh cloud's σ_xy combined (in quadrature) with the spread the prediction adds
/// to the belief's. O(N) for the belief, O(1) for the lead.
#[derive(Debug, Clone, Copy, Default)]
pub struct UarPfCv;

impl Retargeter for UarPfCv {
    /// `uar-pf`'s needs, with the constant-velocity filter.
    fn needs(&self) -> Needs {
        Needs {
            pf_velocity: true,
            ..super::UarPf.needs()
        }
    }

    fn retarget(&self, cfg: &Config, input: &RetargetInput<'_>) -> Option<RetargetOutput> {
        let pf = input.belief?;
        let vel = pf.velocity?;
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !finite(&pf.belief.mean) || !finite(&vel.mean) {
            return None;
        }
        let cv = PfCvParams::from_config(cfg);
        let age_s = (input.now_s - input.fresh.capture_s).max(0.0);
        let aim = |lead_s: f64| {
            let (mean, cov) = predict_ahead(&pf.belief, &vel, cv.accel_q as f64, lead_s);
            // The spread the prediction adds to the belief's (m, per axis).
            let grown = 0.5 * (cov[0][0] + cov[1][1] - pf.belief.cov[0][0] - pf.belief.cov[1][1]);
            let sigma = input.fresh.proxy.sigma_xy.hypot(grown.max(0.0).sqrt());
            let margins = uar_margins(cfg, sigma);
            (goals_at(cfg, &Vector3::from(mean), &margins), mean, margins)
        };
        let lead_of = |g: &Goals, est: &[f64; 3]| {
            (age_s + time_to_contact_s(cfg, &input.ee, input.current, g, est)).min(cv.max_lead_s)
        };
        let mut lead_s = age_s.min(cv.max_lead_s);
        for _ in 0..LEAD_ROUNDS {
            let (g, est, _) = aim(lead_s);
            lead_s = lead_of(&g, &est);
        }
        let (goals, estimate, margins): (Goals, [f64; 3], Margins) = aim(lead_s);
        Some(RetargetOutput {
            goals,
            estimate,
            margins,
            detail: RetargetDetail::Pf(super::PfReport {
                lead_s: Some(lead_s),
                ..*pf
            }),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_time_to_contact_follows_the_servos_path_at_its_speed_limit() {
        let cfg = Config::default();
        let m = Margins::nominal(&cfg);
        let at = |x: f64| goals_at(&cfg, &Vector3::new(x, 0.0, 0.02), &m);
        let (g, est) = (at(0.0), [0.0, 0.0, 0.02]);
        let closing = (cfg.gripper.max_width_m - cfg.scene.cube_edge_m) / cfg.gripper.speed_m_s;
        // Straight down from the pre-grasp: the descent at Δmax per tick, then the closing.
        let ee = g.pre;
        let down = g.pre[2] - g.grasp[2];
        let direct = time_to_contact_s(&cfg, &ee, &g, &g, &est);
        let want = (down / cfg.servo.max_step_m).ceil() * cfg.dt() + closing;
        assert!((direct - want).abs() < 1e-12, "{direct} vs {want}");
        // A 5 cm re-aim fires two-stage: up to the safe height, across, down.
        let moved = at(0.05);
        let est = [0.05, 0.0, 0.02];
        let two_stage = time_to_contact_s(&cfg, &ee, &g, &moved, &est);
        let safe = ee[2].max(moved.pre[2] + cfg.offsets.clearance_m);
        let path = (safe - ee[2]) + 0.05 + (safe - moved.grasp[2]);
        let want = (path / cfg.servo.max_step_m).ceil() * cfg.dt() + closing;
        assert!((two_stage - want).abs() < 1e-12, "{two_stage} vs {want}");
        assert!(two_stage > direct);
    }
}

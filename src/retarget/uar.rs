//! `uar` and `uar-pf` (paper §II-D.3, §II-D.4).

use super::{goals_at, Margins, Needs, RetargetDetail, RetargetInput, RetargetOutput, Retargeter};
use crate::config::Config;
use nalgebra::Vector3;

/// Uncertainty-aware margins for a cloud of lateral dispersion `sigma_xy` (m):
/// δ' = clip(δ0 + λ·σ_xy, δ0, δmax) for hover and approach, and the same with λ/2 for the lift.
/// A NaN or negative σ (no valid cloud) gives the nominal offsets.
pub fn uar_margins(cfg: &Config, sigma_xy: f64) -> Margins {
    let (o, u) = (&cfg.offsets, &cfg.uar);
    let s = if sigma_xy.is_finite() {
        sigma_xy.max(0.0)
    } else {
        0.0
    };
    Margins {
        hover: (o.hover_m + u.lambda * s).clamp(o.hover_m, u.hover_max_m),
        approach: (o.approach_m + u.lambda * s).clamp(o.approach_m, u.approach_max_m),
        lift: (o.lift_m + 0.5 * u.lambda * s).clamp(o.lift_m, u.lift_max_m),
    }
}

/// UAR: goals from the latest proxy with margins inflated by its σ_xy. O(1).
#[derive(Debug, Clone, Copy, Default)]
pub struct Uar;

impl Retargeter for Uar {
    fn needs(&self) -> Needs {
        Needs {
            retargets: true,
            ..Needs::default()
        }
    }
    fn retarget(&self, cfg: &Config, input: &RetargetInput<'_>) -> Option<RetargetOutput> {
        let p = &input.fresh.proxy;
        let margins = uar_margins(cfg, p.sigma_xy);
        Some(RetargetOutput {
            goals: goals_at(cfg, &p.center_v(), &margins),
            estimate: p.center,
            margins,
            detail: RetargetDetail::None,
        })
    }
}

/// UAR-PF: goals at the particle filter's belief mean with the UAR margins of the fresh
/// cloud. The belief is updated by the batched PF stages at every valid capture. O(N).
#[derive(Debug, Clone, Copy, Default)]
pub struct UarPf;

impl Retargeter for UarPf {
    fn needs(&self) -> Needs {
        Needs {
            retargets: true,
            approach_captures: true,
            icp_registration: false,
            pf_belief: true,
            pf_velocity: false,
        }
    }
    fn retarget(&self, cfg: &Config, input: &RetargetInput<'_>) -> Option<RetargetOutput> {
        let pf = input.belief?;
        let mean = pf.belief.mean;
        if !mean.iter().all(|v| v.is_finite()) {
            return None;
        }
        let margins = uar_margins(cfg, input.fresh.proxy.sigma_xy);
        Some(RetargetOutput {
            goals: goals_at(cfg, &Vector3::from(mean), &margins),
            estimate: mean,
            margins,
            detail: RetargetDetail::Pf(*pf),
        })
    }
}

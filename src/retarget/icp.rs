//! `icp` (paper §II-D.2): transport the stale pre-grasp through the registration of the
//! stale cloud onto the fresh one; grasp and post from the latest proxy.

use super::{goals_at, Margins, Needs, RetargetDetail, RetargetInput, RetargetOutput, Retargeter};
use crate::config::Config;

/// ICP retargeting. If registration fell back (too few points or correspondences, a
/// degenerate set), the transform is the identity or the last estimate it reached, as
/// reported in the result, so the pre-grasp stays where the registration left it.
#[derive(Debug, Clone, Copy, Default)]
pub struct IcpRetarget;

impl Retargeter for IcpRetarget {
    fn needs(&self) -> Needs {
        Needs {
            retargets: true,
            approach_captures: true,
            icp_registration: true,
            pf_belief: false,
            pf_velocity: false,
        }
    }
    fn retarget(&self, cfg: &Config, input: &RetargetInput<'_>) -> Option<RetargetOutput> {
        let reg = input.icp?;
        let margins = Margins::nominal(cfg);
        let fresh = input.fresh.proxy.center_v();
        let mut goals = goals_at(cfg, &fresh, &margins);
        goals.pre = reg.apply(&input.stale_goals.pre);
        Some(RetargetOutput {
            goals,
            estimate: input.fresh.proxy.center,
            margins,
            detail: RetargetDetail::Icp(reg.clone()),
        })
    }
}

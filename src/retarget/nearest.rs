//! `none` and `nearest` (paper §II-D.1).

use super::{goals_at, Margins, Needs, RetargetDetail, RetargetInput, RetargetOutput, Retargeter};
use crate::config::Config;

/// The no-retarget baseline: the stale goals stay in force.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoRetarget;

impl Retargeter for NoRetarget {
    fn needs(&self) -> Needs {
        Needs::default()
    }
    fn retarget(&self, _cfg: &Config, _input: &RetargetInput<'_>) -> Option<RetargetOutput> {
        None
    }
}

/// Nearest geometry: all three goals from the latest valid proxy, nominal offsets. O(1).
#[derive(Debug, Clone, Copy, Default)]
pub struct Nearest;

impl Retargeter for Nearest {
    fn needs(&self) -> Needs {
        Needs {
            retargets: true,
            ..Needs::default()
        }
    }
    fn retarget(&self, cfg: &Config, input: &RetargetInput<'_>) -> Option<RetargetOutput> {
        let o = input.fresh.proxy.center_v();
        let margins = Margins::nominal(cfg);
        Some(RetargetOutput {
            goals: goals_at(cfg, &o, &margins),
            estimate: input.fresh.proxy.center,
            margins,
            detail: RetargetDetail::None,
        })
    }
}

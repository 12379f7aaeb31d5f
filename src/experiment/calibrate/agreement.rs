//! How far ulag and PyBullet agree, per family and split: the share of cases whose outcome
//! agrees, and the errors of the push distances.

use std::collections::BTreeMap;

use super::compare::{CaseComparison, Family};
use super::conveyor::ConveyorComparison;
use super::oracle::EpisodeComparison;
use super::tables::Split;

/// Agreement of one family on one split.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Agreement {
    /// Cases compared.
    pub cases: usize,
    /// Cases whose outcome agrees.
    pub agree: usize,
    /// Push distance errors |ulag − PyBullet| (m) over the cases where either pushed.
    pub push_errors_m: Vec<f64>,
}

impl Agreement {
    /// Outcome agreement, 0 ..= 1 (NaN with no case).
    pub fn rate(&self) -> f64 {
        self.agree as f64 / self.cases as f64
    }

    /// Median and worst push error (m), if any push was compared.
    pub fn push_median_worst_m(&self) -> Option<(f64, f64)> {
        let mut v = self.push_errors_m.clone();
        let median = crate::experiment::stats::median(&mut v)?;
        Some((median, v[v.len() - 1]))
    }

    fn add(&mut self, agree: bool, push: Option<(f64, f64)>) {
        self.cases += 1;
        self.agree += agree as usize;
        if let Some((a, b)) = push.filter(|(a, b)| *a > 0.0 || *b > 0.0) {
            self.push_errors_m.push((a - b).abs());
        }
    }
}

/// Agreement per family, then per split, in that order.
pub type Report = BTreeMap<(Family, Split), Agreement>;

/// The agreement per family and split of compared `cases`.
pub fn agreement(cases: &[CaseComparison]) -> Report {
    let mut report = Report::new();
    for c in cases {
        let push = c.pybullet_push_m.zip(c.ulag_push_m);
        report
            .entry((c.family, c.split))
            .or_default()
            .add(c.pybullet == c.ulag, push);
    }
    report
}

/// Episode agreement of family e (success or not), added to `report` as
/// ([`Family::ShiftLagOracle`], [`Split::HeldOut`]).
pub fn add_oracle_agreement(report: &mut Report, eps: &[EpisodeComparison]) {
    let agrees = eps.iter().map(|e| e.pybullet_success == e.ulag_success);
    add_episodes(report, Family::ShiftLagOracle, agrees);
}

/// Episode agreement of family f (success or not), added to `report` as
/// ([`Family::Conveyor`], [`Split::HeldOut`]).
pub fn add_conveyor_agreement(report: &mut Report, eps: &[ConveyorComparison]) {
    let agrees = eps.iter().map(|e| e.pybullet_success == e.ulag_success);
    add_episodes(report, Family::Conveyor, agrees);
}

/// Episodes of `family` (held out), each agreeing on success or not, added to `report`.
fn add_episodes(report: &mut Report, family: Family, agrees: impl Iterator<Item = bool>) {
    for agree in agrees {
        report
            .entry((family, Split::HeldOut))
            .or_default()
            .add(agree, None);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::experiment::calibrate::compare::compare_cases;
    use crate::experiment::calibrate::tables::{DESCENT_CSV, GRASP_CSV, STALE_CSV, SWEEP_CSV};

    #[test]
    fn tables_are_compared_case_by_case_per_split() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join(GRASP_CSV),
            "split,fingers,approach_m,dx_m,dy_m,yaw_deg,captured\n\
             fit,independent,0.002,0,0,0,1\n\
             fit,independent,0.002,0.03,0,0,1\n\
             held_out,independent,0.002,0,0,15,1\n\
             fit,coupled,0.002,0,0,0,0\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join(DESCENT_CSV),
            "split,dx_m,dy_m,yaw_deg,outcome,push_m\n\
             fit,0,0,0,clear,0\n\
             held_out,0,0.045,15,lands_on_top,0\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join(SWEEP_CSV),
            "split,axis,lateral_m,tip_h_m,speed_m_s,start_x_m,start_y_m,end_x_m,end_y_m,push_m\n\
             held_out,x,0.0,0.005,0.3,-0.1,0.0,0.0,0.0,0.0\n\
             held_out,x,0.0,0.005,0.1,-0.1,0.0,0.0,0.0,0.0\n\
             held_out,y,0.0,0.005,0.3,0.0,-0.1,0.0,0.0,0.08\n",
        )
        .unwrap();
        std::fs::write(
            dir.path().join(STALE_CSV),
            "split,fingers,dx_m,dy_m,yaw_deg,reopen_disp_m,second_captured\n\
             held_out,independent,0,0,0,0,1\n\
             held_out,coupled,0,0,0,0,1\n",
        )
        .unwrap();
        let r = agreement(&compare_cases(&Config::default(), dir.path()).unwrap());
        let st = &r[&(Family::StaleGrasp, Split::HeldOut)];
        // The coupled-finger row is another protocol; a centred stale goal is a capture
        // on the first closing, dropped on re-opening, and captured again.
        assert_eq!((st.cases, st.agree), (1, 1));
        // Sweeps at 0.1 m/s are another protocol; along x the open fingers straddle the cube,
        // along y the leading finger pushes it.
        let sw = &r[&(Family::Sweep, Split::HeldOut)];
        assert_eq!((sw.cases, sw.agree), (2, 2));
        let fit = &r[&(Family::Grasp, Split::Fit)];
        // The coupled-finger row is another protocol: left out.
        assert_eq!((fit.cases, fit.agree), (2, 1));
        assert_eq!(r[&(Family::Grasp, Split::HeldOut)].cases, 1);
        assert_eq!(r[&(Family::Descent, Split::Fit)].agree, 1);
        assert_eq!(r[&(Family::Descent, Split::HeldOut)].agree, 1);
    }
}

//! The events of a recording: text log entries of `events` at their ticks — each phase
//! entered (two-stage phases included), the lag window, the teleport, the frames a stream
//! delivered, the retarget update with its guard verdict and two-stage decision, the
//! contact events, and the outcome.

use nalgebra::Vector3;

use super::Log;
use crate::error::Result;
use crate::pipeline::{EpisodeOutput, Model};

/// A tick's cube move larger than this is the teleport (m): the cube moves by far less in
/// any tick of contact.
const TELEPORT_MIN_M: f64 = 0.005;

impl Log<'_> {
    pub(super) fn events(&self, model: &Model, out: &EpisodeOutput) -> Result<()> {
        let dt = model.cfg.dt();
        let info = rerun::TextLogLevel::INFO;
        let mut phase = "";
        for (i, r) in out.trace.iter().enumerate() {
            self.at_tick(r.tick, dt);
            let name = r.phase.name();
            if name != phase {
                let text = match (phase, name) {
                    (_, "lag") => "trigger: the lag starts (the stale goals run on)".to_string(),
                    ("lag", _) => format!("the lag ends; phase {name}"),
                    _ => format!("phase {name}"),
                };
                self.event(&text, info)?;
                phase = name;
            }
            let prev = i.checked_sub(1).map(|j| Vector3::from(out.trace[j].cube));
            if prev.is_some_and(|p| (Vector3::from(r.cube) - p).norm() > TELEPORT_MIN_M) {
                self.event(
                    "teleport: the cube jumps by the shift",
                    rerun::TextLogLevel::WARN,
                )?;
            }
            if let Some((frame, age_ms)) = r.frame {
                self.event(
                    &format!("frame {frame} delivered, {age_ms:.1} ms after its capture"),
                    rerun::TextLogLevel::DEBUG,
                )?;
            }
        }
        self.update(model, out)?;
        self.contacts(model, out)?;
        self.outcome(model, out)
    }

    /// The retarget update at its tick: guard verdict, skip reason, two-stage decision.
    fn update(&self, model: &Model, out: &EpisodeOutput) -> Result<()> {
        let Some(r) = &out.retarget else {
            return Ok(());
        };
        self.at_tick(r.tick, model.cfg.dt());
        let mut text = format!("retarget update ({}): guard {:?}", r.mode, r.guard);
        if let Some(skip) = &r.skipped {
            text.push_str(&format!("; {skip}"));
        }
        if let Some(two) = &r.two_stage {
            text.push_str(&format!("; two-stage decision {two:?}"));
        }
        let level = if r.skipped.is_some() {
            rerun::TextLogLevel::WARN
        } else {
            rerun::TextLogLevel::INFO
        };
        self.event(&text, level)
    }

    fn contacts(&self, model: &Model, out: &EpisodeOutput) -> Result<()> {
        let e = &out.events;
        for (tick, what) in [
            (
                e.side_contact_tick,
                "side contact: the cube is pushed sideways",
            ),
            (
                e.premature_closure_tick,
                "premature closure on the stale goals",
            ),
            (e.landed_on_top_tick, "a finger landed on the cube's top"),
        ] {
            if let Some(t) = tick {
                self.at_tick(t, model.cfg.dt());
                self.event(what, rerun::TextLogLevel::WARN)?;
            }
        }
        Ok(())
    }

    /// The outcome at the last tick.
    fn outcome(&self, model: &Model, out: &EpisodeOutput) -> Result<()> {
        let r = &out.record;
        let last = out.trace.last().map_or(r.ticks, |t| t.tick);
        self.at_tick(last, model.cfg.dt());
        let level = if r.success {
            rerun::TextLogLevel::INFO
        } else {
            rerun::TextLogLevel::ERROR
        };
        let text = format!(
            "outcome: {} (final cube error {:.4} m, {} ticks)",
            r.outcome.name(),
            r.final_error_m,
            r.ticks
        );
        self.event(&text, level)
    }
}

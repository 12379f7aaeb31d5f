//! The batched form of the retargeting map: one call per tick for every environment of a mode
//! updating in that tick, for retargeters that run best vectorised (such as a Python one).

use super::{Needs, RetargetInput, RetargetOutput, Retargeter};
use crate::config::Config;

/// A retargeter asked once per tick, per mode, for every environment of that mode whose
/// update is due in the tick and went through the vision guard (world frame, m, throughout).
///
/// The retarget stage calls this for every mode; a per-environment [`Retargeter`] is one
/// through the blanket implementation below, which asks it for each input in turn, so the
/// built-in modes run exactly as before. Add one to a model under a name with
/// [`crate::Model::with_batch_retargeter`]. The guard runs before it, the two-stage decision
/// and the replanning after it, for each environment, exactly as for a [`Retargeter`].
pub trait BatchRetargeter: Send + Sync {
    /// What the pipeline must compute for this mode; asked once per episode, when its batch
    /// is built.
    fn needs(&self) -> Needs;
    /// One answer per input, in the inputs' order: new goals, or `None` to keep the current
    /// ones. `Err(message)` ends the run with [`crate::Error::RetargeterFailed`], which names
    /// the mode and the episodes of this call and carries the message; so does an answer of
    /// another length. Goals holding a NaN or an infinity end it with
    /// [`crate::Error::BadGoals`], naming the episode.
    fn retarget_batch(
        &self,
        cfg: &Config,
        inputs: &[RetargetInput<'_>],
    ) -> Result<Vec<Option<RetargetOutput>>, String>;
}

/// Every per-environment retargeter is a batch retargeter: it is asked for each input in turn.
impl<R: Retargeter + ?Sized> BatchRetargeter for R {
    fn needs(&self) -> Needs {
        Retargeter::needs(self)
    }
    fn retarget_batch(
        &self,
        cfg: &Config,
        inputs: &[RetargetInput<'_>],
    ) -> Result<Vec<Option<RetargetOutput>>, String> {
        Ok(inputs.iter().map(|i| self.retarget(cfg, i)).collect())
    }
}

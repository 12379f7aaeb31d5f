//! The batched form of the retargeting map: one call per tick for every environment of a mode
//! updating in that tick, for retargeters that run best vectorised (such as a Python one);
//! the per-episode state a retargeter may keep ([`EpisodeState`]), and the typed form of that
//! state for a per-environment retargeter ([`StatefulRetargeter`]).

use super::{Needs, RetargetInput, RetargetOutput, Retargeter};
use crate::config::Config;
use crate::pipeline::EpisodeSpec;

/// One episode's state, kept for a retargeter by the pipeline: made by
/// [`BatchRetargeter::new_state`] when the episode's batch is built, handed back mutably at
/// each of the episode's updates, dropped when the episode ends. Never shared between
/// episodes. A [`StatefulRetargeter`] sees its own typed state instead. `Sync` because the
/// batch is read from many threads; a state that is only ever handed over mutably needs no
/// `Cell` or `RefCell`, so plain data qualifies.
pub type EpisodeState = Box<dyn std::any::Any + Send + Sync>;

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
    /// The state of a new episode, made once per episode when its batch is built (before its
    /// first tick) and handed to every [`BatchRetargeter::retarget_batch`] call that asks for
    /// that episode. The default keeps none (`Box::new(())`).
    fn new_state(&self, episode: &EpisodeSpec) -> EpisodeState {
        let _ = episode;
        Box::new(())
    }
    /// One answer per input, in the inputs' order: new goals, or `None` to keep the current
    /// ones. `states[k]` is the state [`BatchRetargeter::new_state`] made for `inputs[k]`'s
    /// episode, as the previous calls left it. `Err(message)` ends the run with
    /// [`crate::Error::RetargeterFailed`], which names the mode and the episodes of this call
    /// and carries the message; so does an answer of another length. Goals holding a NaN or
    /// an infinity end it with [`crate::Error::BadGoals`], naming the episode.
    fn retarget_batch(
        &self,
        cfg: &Config,
        inputs: &[RetargetInput<'_>],
        states: &mut [&mut EpisodeState],
    ) -> Result<Vec<Option<RetargetOutput>>, String>;
}

/// Every per-environment retargeter is a batch retargeter: it is asked for each input in
/// turn, and keeps no per-episode state.
impl<R: Retargeter + ?Sized> BatchRetargeter for R {
    fn needs(&self) -> Needs {
        Retargeter::needs(self)
    }
    fn retarget_batch(
        &self,
        cfg: &Config,
        inputs: &[RetargetInput<'_>],
        _states: &mut [&mut EpisodeState],
    ) -> Result<Vec<Option<RetargetOutput>>, String> {
        Ok(inputs.iter().map(|i| self.retarget(cfg, i)).collect())
    }
}

/// A per-environment retargeter that keeps a state of its own per episode (a filter, a
/// count of updates, the frames seen so far), asked for each input in turn like a
/// [`Retargeter`]; add one to a model with [`crate::Model::with_stateful_retargeter`].
///
/// [`StatefulRetargeter::new_state`] is called once per episode, when its batch is built;
/// [`StatefulRetargeter::retarget`] then gets that episode's state mutably at each of its
/// updates, and the state is dropped when the episode ends. Episodes never share a state,
/// so the retargeter itself stays a shared, immutable map (`Send + Sync`) and the paired
/// design and determinism hold across threads and batch sizes.
///
/// ```
/// use ulag::retarget::{goals_at, Needs, RetargetDetail, RetargetInput, RetargetOutput};
/// use ulag::retarget::StatefulRetargeter;
/// use ulag::{Config, EpisodeSpec, Model, RunOptions};
///
/// /// Goals from the mean of the fresh proxies of the episode's updates so far.
/// struct MeanOfFresh;
/// impl StatefulRetargeter for MeanOfFresh {
///     type State = (u32, [f64; 3]); // updates seen, the sum of their proxies (world, m)
///     fn needs(&self) -> Needs {
///         Needs { retargets: true, ..Needs::default() }
///     }
///     fn new_state(&self, _episode: &EpisodeSpec) -> Self::State {
///         (0, [0.0; 3])
///     }
///     fn retarget(
///         &self,
///         cfg: &Config,
///         input: &RetargetInput<'_>,
///         (n, sum): &mut Self::State,
///     ) -> Option<RetargetOutput> {
///         *n += 1;
///         let mean: [f64; 3] = std::array::from_fn(|a| {
///             sum[a] += input.fresh.proxy.center[a];
///             sum[a] / *n as f64
///         });
///         Some(RetargetOutput {
///             goals: goals_at(cfg, &mean.into(), &input.nominal),
///             estimate: mean,
///             margins: input.nominal,
///             detail: RetargetDetail::None,
///         })
///     }
/// }
///
/// let model = Model::new(Config::default())?.with_stateful_retargeter("mean-of-fresh", MeanOfFresh)?;
/// let spec = EpisodeSpec::new(model.mode("mean-of-fresh")?, 4.0, 200.0, 0, 0);
/// let out = ulag::run_episode(&model, spec, &RunOptions::default())?;
/// assert_eq!(out.record.mode.name(), "mean-of-fresh");
/// # Ok::<(), ulag::Error>(())
/// ```
pub trait StatefulRetargeter: Send + Sync {
    /// One episode's state.
    type State: Send + Sync + 'static;
    /// What the pipeline must compute for this mode; asked once per episode, when its batch
    /// is built.
    fn needs(&self) -> Needs;
    /// The state of `episode` before its first update.
    fn new_state(&self, episode: &EpisodeSpec) -> Self::State;
    /// New goals, or `None` to keep executing the current ones, as
    /// [`Retargeter::retarget`]; `state` is this episode's, as its previous updates left it.
    fn retarget(
        &self,
        cfg: &Config,
        input: &RetargetInput<'_>,
        state: &mut Self::State,
    ) -> Option<RetargetOutput>;
}

/// A [`StatefulRetargeter`] as a [`BatchRetargeter`]: its states are boxed as
/// [`EpisodeState`]s and unboxed at each call. Only [`crate::Model::with_stateful_retargeter`]
/// makes one, and the pipeline hands a retargeter only the states it made itself, so each
/// unboxing finds its own `R::State`.
pub(crate) struct Stateful<R>(pub(crate) R);

impl<R: StatefulRetargeter> BatchRetargeter for Stateful<R> {
    fn needs(&self) -> Needs {
        self.0.needs()
    }
    fn new_state(&self, episode: &EpisodeSpec) -> EpisodeState {
        Box::new(self.0.new_state(episode))
    }
    fn retarget_batch(
        &self,
        cfg: &Config,
        inputs: &[RetargetInput<'_>],
        states: &mut [&mut EpisodeState],
    ) -> Result<Vec<Option<RetargetOutput>>, String> {
        inputs
            .iter()
            .zip(states.iter_mut())
            .map(|(input, state)| match state.downcast_mut::<R::State>() {
                Some(state) => Ok(self.0.retarget(cfg, input, state)),
                None => Err(format!(
                    "the state handed to it for an episode is not a `{}` (it was made by another retargeter)",
                    std::any::type_name::<R::State>()
                )),
            })
            .collect()
    }
}

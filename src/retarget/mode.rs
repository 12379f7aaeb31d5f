//! Retargeting modes by name: the built-in modes (the paper's five and `uar-pf-cv`), and custom modes whose
//! retargeters come from outside the crate and are held, by name, in a [`Retargeters`] set.

use std::sync::Arc;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::{BatchRetargeter, IcpRetarget, Nearest, NoRetarget, Uar, UarPf, UarPfCv};
use crate::error::{Error, Result};

/// A retargeting mode: one of the six built-in modes, or a custom mode known by its
/// name, whose retargeter the model's [`Retargeters`] supply. A mode is written by its name
/// in `episodes.csv`, the summaries, the figures and `run.json`, and read back from it.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Mode {
    /// No retargeting: the stale goals are executed unchanged.
    None,
    /// Goals recomputed from the latest valid pose proxy.
    Nearest,
    /// Point-to-point ICP of the stale cloud onto the fresh one; the stale pre-grasp is
    /// transported, grasp and post come from the latest proxy.
    Icp,
    /// Nearest geometry with uncertainty-inflated margins.
    Uar,
    /// A particle-filter belief over the object centre, goals at its mean with UAR margins.
    UarPf,
    /// A constant-velocity particle filter over the object centre and its planar velocity,
    /// each frame weighed at its capture time and the belief predicted to the time the pads
    /// are expected to reach the cube; goals there with UAR margins. Not one of the paper's
    /// modes: [`Mode::PAPER`] leaves it out.
    UarPfCv,
    /// A retargeter from outside the crate, by its name ([`Mode::custom`]).
    Custom(CustomName),
}

impl Mode {
    /// Every built-in mode: the paper's five in its order, then `uar-pf-cv`.
    pub const ALL: [Mode; 6] = [
        Mode::None,
        Mode::Nearest,
        Mode::Icp,
        Mode::Uar,
        Mode::UarPf,
        Mode::UarPfCv,
    ];

    /// The paper's five modes, in its order: the default modes of a grid.
    pub const PAPER: [Mode; 5] = [Mode::None, Mode::Nearest, Mode::Icp, Mode::Uar, Mode::UarPf];

    /// The custom mode `name` (see [`CustomName::new`] for the names allowed). Its
    /// retargeter is looked up by this name in the model's [`Retargeters`] when it runs.
    pub fn custom(name: &str) -> Result<Self> {
        Ok(Mode::Custom(CustomName::new(name)?))
    }

    /// The mode's name as used on the command line and in CSV files.
    pub fn name(&self) -> &str {
        match self {
            Mode::None => "none",
            Mode::Nearest => "nearest",
            Mode::Icp => "icp",
            Mode::Uar => "uar",
            Mode::UarPf => "uar-pf",
            Mode::UarPfCv => "uar-pf-cv",
            Mode::Custom(n) => n.as_str(),
        }
    }

    /// One of the built-in modes (which the `ulag` command line can run).
    pub fn is_builtin(&self) -> bool {
        !matches!(self, Mode::Custom(_))
    }

    /// The retargeter of a built-in mode (`None` for a custom mode, whose retargeter the
    /// model's [`Retargeters`] hold). Retargeters are stateless maps; the state they need
    /// (the PF belief, the ICP registration) is computed by batched stages beforehand.
    fn batch_retargeter(&self) -> Option<&'static dyn BatchRetargeter> {
        Some(match self {
            Mode::None => &NoRetarget,
            Mode::Nearest => &Nearest,
            Mode::Icp => &IcpRetarget,
            Mode::Uar => &Uar,
            Mode::UarPf => &UarPf,
            Mode::UarPfCv => &UarPfCv,
            Mode::Custom(_) => return None,
        })
    }

    /// The built-in mode called exactly `name`.
    fn builtin(name: &str) -> Option<Self> {
        Mode::ALL.into_iter().find(|m| m.name() == name)
    }

    /// The mode a file names: a built-in mode, or else a custom mode of that name.
    fn from_name(name: &str) -> Result<Self> {
        match Mode::builtin(name) {
            Some(m) => Ok(m),
            None => Mode::custom(name),
        }
    }
}

/// Built-in modes only: this is how the command line reads `--mode` and `--modes`. A custom
/// mode is made with [`Mode::custom`] or [`Retargeters::add`].
impl std::str::FromStr for Mode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Mode::builtin(s).ok_or_else(|| Error::UnknownMode(s.to_string()))
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

impl Serialize for Mode {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Mode {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        Mode::from_name(&name).map_err(serde::de::Error::custom)
    }
}

/// The longest custom mode name (characters).
pub const MAX_NAME_LEN: usize = 64;

/// The name of a custom mode: 1 to `MAX_NAME_LEN` (64) characters from `A–Z a–z 0–9 . _ -`,
/// starting with a letter or a digit, and not a built-in mode's name in any letter case.
/// Such a name needs no quoting in CSV, Markdown or a shell, and no row can be read as
/// belonging to the wrong mode.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct CustomName(Arc<str>);

impl CustomName {
    /// Check `name` (see the type's rules); the error says which rule it breaks.
    pub fn new(name: &str) -> Result<Self> {
        let bad = |reason: String| {
            Err(Error::BadModeName {
                name: name.to_string(),
                reason,
            })
        };
        if name.is_empty() {
            return bad("it is empty".into());
        }
        if let Some(c) = name
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-')))
        {
            let what = if c.is_whitespace() {
                "whitespace".to_string()
            } else {
                format!("`{c}`")
            };
            return bad(format!("it holds {what}"));
        }
        if !name.starts_with(|c: char| c.is_ascii_alphanumeric()) {
            return bad("it does not start with a letter or a digit".into());
        }
        if name.len() > MAX_NAME_LEN {
            return bad(format!(
                "it has {} characters, more than {MAX_NAME_LEN}",
                name.len()
            ));
        }
        if let Some(b) = Mode::ALL
            .iter()
            .find(|b| b.name().eq_ignore_ascii_case(name))
        {
            return bad(format!("it is the name of the built-in mode `{b}`"));
        }
        Ok(Self(name.into()))
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

/// The custom modes of a model and their retargeters, in the order they were added (the
/// built-in modes need no entry). Cloning shares the retargeters.
#[derive(Clone, Default)]
pub struct Retargeters {
    custom: Vec<(Mode, Arc<dyn BatchRetargeter>)>,
}

impl Retargeters {
    /// Add the custom mode `name`, run by `retargeter` (a per-environment [`crate::retarget::Retargeter`] or a
    /// [`BatchRetargeter`]); returns the mode. Refuses a name that is not a valid
    /// [`CustomName`] or that was added before.
    pub fn add(&mut self, name: &str, retargeter: Arc<dyn BatchRetargeter>) -> Result<Mode> {
        let mode = Mode::custom(name)?;
        if self.custom.iter().any(|(m, _)| *m == mode) {
            return Err(Error::DuplicateMode(name.to_string()));
        }
        self.custom.push((mode.clone(), retargeter));
        Ok(mode)
    }

    /// The retargeter of `mode`: a built-in mode's own, or the one added under a custom
    /// mode's name.
    pub fn get(&self, mode: &Mode) -> Result<&dyn BatchRetargeter> {
        if let Some(r) = mode.batch_retargeter() {
            return Ok(r);
        }
        self.custom
            .iter()
            .find(|(m, _)| m == mode)
            .map(|(_, r)| r.as_ref())
            .ok_or_else(|| Error::NoRetargeter(mode.name().to_string()))
    }

    /// The mode called `name`: a built-in mode or a custom mode added here.
    pub fn mode(&self, name: &str) -> Result<Mode> {
        let mode = Mode::from_name(name)?;
        self.get(&mode)?;
        Ok(mode)
    }

    /// The custom modes added, in order.
    pub fn custom_modes(&self) -> impl Iterator<Item = &Mode> {
        self.custom.iter().map(|(m, _)| m)
    }
}

impl std::fmt::Debug for Retargeters {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.custom_modes()).finish()
    }
}

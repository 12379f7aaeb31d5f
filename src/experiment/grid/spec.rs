//! The grid's definition: its modes, shifts, lags and seeds ([`GridSpec`]), its shards, the
//! checks of its values, and its plan (every episode in canonical order).

use serde::{Deserialize, Serialize};

use crate::error::{number, Error, GridField, Result};
use crate::experiment::key::{lag_us, planned_shift_um};
use crate::pipeline::{EpisodeSpec, Model};
use crate::retarget::Mode;

/// A grid value's whole-unit key (µm of a shift, µs of a lag), `None` if it has none.
type WholeKey = fn(&f64) -> Option<i64>;

/// The most episodes one grid may plan (before a shard is taken): 10 million, about 1,300
/// paper grids, ~10 GB of rows in memory. Checked before any episode is allocated.
pub const MAX_EPISODES: u64 = 10_000_000;

/// The cells and seeds of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    pub modes: Vec<Mode>,
    /// Shifts r (cm), each a whole number of micrometres.
    pub shifts_cm: Vec<f64>,
    /// Lags L (ms), each a whole number of microseconds.
    pub lags_ms: Vec<f64>,
    /// Seeds per cell: k = 0 .. seeds.
    pub seeds: u32,
    pub seed_base: u32,
}

/// A grid's shift (cm) in whole micrometres: that of the rows its episodes write.
fn shift_key(shift_cm: &f64) -> Option<i64> {
    planned_shift_um(&EpisodeSpec::new(Mode::None, *shift_cm, 0.0, 0, 0))
}

/// The first value of `v` whose key (by `key`) appears before it, with the value that has
/// that key first and the key.
fn first_repeat<T, K: PartialEq>(v: &[T], key: impl Fn(&T) -> K) -> Option<(&T, &T, K)> {
    let mut keys: Vec<K> = v.iter().map(key).collect();
    let i = (0..v.len()).find(|&i| keys[..i].contains(&keys[i]))?;
    let first = keys[..i].iter().position(|k| *k == keys[i])?;
    Some((&v[first], &v[i], keys.swap_remove(i)))
}

/// A repeat of `first` in the list `field`, whose key (µm or µs) is `key`: the same value
/// given twice ([`Error::RepeatedGridValue`]), or two values that one cell's rows would hold
/// ([`Error::SameGridCell`]).
fn repeated(field: GridField, first: f64, value: f64, key: i64) -> Error {
    if first.to_bits() == value.to_bits() {
        return Error::RepeatedGridValue {
            field,
            value: number(value),
        };
    }
    Error::SameGridCell {
        field,
        first: number(first),
        value: number(value),
        key,
    }
}

impl GridSpec {
    /// The paper's grid (§III-A) for all five modes: 6 shifts × 5 lags × 50 seeds × 5 modes.
    pub fn paper() -> Self {
        Self {
            modes: Mode::ALL.to_vec(),
            shifts_cm: vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0],
            lags_ms: vec![0.0, 100.0, 200.0, 300.0, 400.0],
            seeds: 50,
            seed_base: 0,
        }
    }

    /// Episodes in the whole grid (saturating; no allocation).
    pub fn episode_count(&self) -> u64 {
        [
            self.modes.len() as u64,
            self.shifts_cm.len() as u64,
            self.lags_ms.len() as u64,
            self.seeds as u64,
        ]
        .into_iter()
        .fold(1u64, u64::saturating_mul)
    }

    /// The episode of cell (`shift_cm`, `lag_ms`) with mode `none` and seed 0: what the
    /// checks of a cell look at (episodes of one cell differ only in mode and seed).
    fn cell(&self, shift_cm: f64, lag_ms: f64) -> EpisodeSpec {
        EpisodeSpec::new(Mode::None, shift_cm, lag_ms, self.seed_base, 0)
    }

    /// Refuse an empty grid ([`Error::EmptyGrid`]), a shift or lag that is not a whole number
    /// of micrometres or microseconds ([`Error::GridValueNotWhole`]: cells are told apart in
    /// those units), a value given twice in one list ([`Error::RepeatedGridValue`]), two values
    /// of one list in the same whole µm or µs, whose rows would be one cell's
    /// ([`Error::SameGridCell`], e.g. shifts 1 and 1.0000000001 cm, both written 1) and a grid
    /// of more than [`MAX_EPISODES`] episodes ([`Error::TooManyEpisodes`]).
    pub fn check(&self) -> Result<()> {
        if self.modes.is_empty()
            || self.shifts_cm.is_empty()
            || self.lags_ms.is_empty()
            || self.seeds == 0
        {
            return Err(Error::EmptyGrid);
        }
        let lists: [(GridField, &[f64], WholeKey); 2] = [
            (GridField::ShiftsCm, &self.shifts_cm, shift_key),
            (GridField::LagsMs, &self.lags_ms, |l| lag_us(*l)),
        ];
        for (field, values, key) in lists {
            if let Some(&value) = values.iter().find(|v| key(v).is_none()) {
                return Err(Error::GridValueNotWhole { field, value });
            }
        }
        if let Some((_, m, _)) = first_repeat(&self.modes, Mode::clone) {
            return Err(Error::RepeatedGridValue {
                field: GridField::Modes,
                value: m.name().to_string(),
            });
        }
        for (field, values, key) in lists {
            if let Some((&first, &v, Some(k))) = first_repeat(values, key) {
                return Err(repeated(field, first, v, k));
            }
        }
        self.check_size()
    }

    /// Refuse a grid of more than [`MAX_EPISODES`] episodes.
    fn check_size(&self) -> Result<()> {
        let episodes = self.episode_count();
        if episodes > MAX_EPISODES {
            return Err(Error::TooManyEpisodes {
                modes: self.modes.len(),
                shifts: self.shifts_cm.len(),
                lags: self.lags_ms.len(),
                seeds: self.seeds,
                episodes,
                max: MAX_EPISODES,
            });
        }
        Ok(())
    }

    /// Every episode in canonical order: mode, shift, lag, seed. Call [`GridSpec::check`]
    /// first (or use [`GridSpec::plan`]): this allocates the whole grid.
    pub fn episodes(&self) -> Vec<EpisodeSpec> {
        let mut v = Vec::with_capacity(self.episode_count().min(MAX_EPISODES) as usize);
        for mode in &self.modes {
            for &s in &self.shifts_cm {
                for &l in &self.lags_ms {
                    for seed in 0..self.seeds {
                        v.push(EpisodeSpec::new(mode.clone(), s, l, self.seed_base, seed));
                    }
                }
            }
        }
        v
    }

    /// Check every shift and lag against `model` (a reachable shift, a lag shorter than half
    /// an episode: [`Model::validate_spec`]); a refusal is [`Error::BadGridCell`], naming the
    /// list and the value. Episodes of one cell differ only in mode and seed, which the check
    /// does not depend on.
    pub fn check_cells(&self, model: &Model) -> Result<()> {
        let bad = |field, value, cause| Error::BadGridCell {
            field,
            value,
            cause: Box::new(cause),
        };
        for &s in &self.shifts_cm {
            model
                .validate_spec(&self.cell(s, 0.0))
                .map_err(|e| bad(GridField::ShiftsCm, s, e))?;
        }
        for &l in &self.lags_ms {
            model
                .validate_spec(&self.cell(0.0, l))
                .map_err(|e| bad(GridField::LagsMs, l, e))?;
        }
        Ok(())
    }

    /// Refuse a mode that `model` has no retargeter for ([`Error::NoRetargeter`]): a custom
    /// mode must be added to the model ([`Model::with_retargeter`]) before its grid runs.
    pub fn check_modes(&self, model: &Model) -> Result<()> {
        for m in &self.modes {
            model.retargeter(m)?;
        }
        Ok(())
    }

    /// The custom modes of this grid, in its order.
    pub fn custom_modes(&self) -> Vec<&Mode> {
        self.modes.iter().filter(|m| !m.is_builtin()).collect()
    }

    /// The checked episodes of `shard` (all of them without one), in canonical order. A
    /// shard past the grid's last episode (more shards than episodes) holds none: its run is
    /// empty and complete, and merges with the others.
    pub fn plan(&self, shard: Option<Shard>) -> Result<Vec<EpisodeSpec>> {
        self.check()?;
        shard.map(Shard::check).transpose()?;
        let all = self.episodes();
        Ok(match shard {
            None => all,
            Some(sh) => all
                .into_iter()
                .enumerate()
                .filter(|(i, _)| *i as u64 % sh.count as u64 == sh.index as u64)
                .map(|(_, s)| s)
                .collect(),
        })
    }
}

/// Shard K of N: the episodes whose canonical index i has i mod N = K.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    /// Refuse a shard of no shards or past the last ([`Error::OutOfRange`] with key
    /// `shard`): shard K of N needs 0 ≤ K < N.
    pub fn check(self) -> Result<()> {
        if self.count == 0 || self.index >= self.count {
            let expected = match self.count {
                0 => "N ≥ 1 shards (K/N with 0 ≤ K < N, e.g. 0/4)".to_string(),
                n => format!("K < N: shards 0/{n} … {}/{n}", n - 1),
            };
            return Err(Error::range("shard", self, expected));
        }
        Ok(())
    }
}

/// `K/N`, e.g. `0/4`: text of another form is [`Error::ShardForm`], K ≥ N or N = 0
/// [`Error::OutOfRange`] with key `shard` ([`Shard::check`]).
impl std::str::FromStr for Shard {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let form = || Error::ShardForm(s.to_string());
        let (k, n) = s.split_once('/').ok_or_else(form)?;
        let shard = Self {
            index: k.trim().parse().map_err(|_| form())?,
            count: n.trim().parse().map_err(|_| form())?,
        };
        shard.check()?;
        Ok(shard)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_episode_cap_is_checked_without_allocating() {
        let g = GridSpec {
            seeds: u32::MAX,
            ..GridSpec::paper()
        };
        assert_eq!(g.episode_count(), 150 * u32::MAX as u64);
        let e = g.plan(None).unwrap_err();
        assert!(
            matches!(
                e,
                Error::TooManyEpisodes {
                    max: MAX_EPISODES,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("lower seeds"), "{e}");
    }

    #[test]
    fn a_shard_is_k_of_n_written_k_slash_n() {
        let sh: Shard = " 1 / 4".parse().unwrap();
        assert_eq!(sh, Shard { index: 1, count: 4 });
        for text in ["1", "a/4", "1/2/3", "", "1 of 2", "-1/2"] {
            let e = text.parse::<Shard>().unwrap_err();
            assert!(
                matches!(&e, Error::ShardForm(t) if t == text),
                "{text}: {e}"
            );
        }
        for (text, expected) in [("4/4", "shards 0/4 … 3/4"), ("1/0", "N ≥ 1")] {
            let e = text.parse::<Shard>().unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("`shard` = {text} is out of range")),
                "{e}"
            );
            assert!(e.contains(expected), "{e}");
        }
        // A shard built in code (or read from a run.json) is checked before its plan divides
        // by its count.
        let none = Shard { index: 0, count: 0 };
        let e = GridSpec::paper().plan(Some(none)).unwrap_err();
        assert!(
            matches!(&e, Error::OutOfRange { key, .. } if key == "shard"),
            "{e}"
        );
    }

    #[test]
    fn repeated_grid_values_name_their_field() {
        let g = GridSpec {
            shifts_cm: vec![0.0, 2.0, 2.0],
            ..GridSpec::paper()
        };
        let e = g.check().unwrap_err().to_string();
        assert_eq!(e, "shifts_cm: 2 is given twice; give each shift once");
        let g = GridSpec {
            modes: vec![Mode::Icp, Mode::UarPf, Mode::Icp],
            ..GridSpec::paper()
        };
        let e = g.check().unwrap_err().to_string();
        assert!(e.contains("modes: icp is given twice"), "{e}");
        // 0.3 and 0.1 + 0.2 plan the same row (shift_cm = 0.3): the same cell twice.
        let g = GridSpec {
            shifts_cm: vec![0.3, 0.1 + 0.2],
            ..GridSpec::paper()
        };
        let e = g.check().unwrap_err();
        assert!(
            matches!(
                e,
                Error::SameGridCell {
                    field: GridField::ShiftsCm,
                    key: 3000,
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn values_that_differ_but_are_written_alike_are_refused_naming_both() {
        let with = |shifts_cm: Vec<f64>, lags_ms: Vec<f64>| {
            let g = GridSpec {
                shifts_cm,
                lags_ms,
                ..GridSpec::paper()
            };
            g.check().unwrap_err().to_string()
        };
        assert_eq!(
            with(vec![1.0, 1.0000000001], vec![0.0]),
            "shifts_cm: 1 and 1.0000000001 are one shift: cells are told apart in whole micrometres (10000 here); give each shift once"
        );
        // A subnormal shift is the row of no shift; its message keeps to a few digits.
        let e = with(vec![0.0, 1e-310], vec![0.0]);
        assert!(
            e.starts_with("shifts_cm: 0 and 1e-310 are one shift"),
            "{e}"
        );
        let e = with(vec![0.0], vec![0.0, -0.0]);
        assert!(e.starts_with("lags_ms: 0 and -0 are one lag"), "{e}");
        let e = with(vec![0.0], vec![1e-310]);
        assert_eq!(
            e,
            "lags_ms: 1e-310 is not a whole number of microseconds; cells are told apart in whole µm of shift and µs of lag"
        );
    }

    #[test]
    fn shifts_and_lags_finer_than_a_micrometre_or_a_microsecond_are_refused() {
        for (g, field, value) in [
            (
                GridSpec {
                    shifts_cm: vec![2.0, 2.00001],
                    ..GridSpec::paper()
                },
                GridField::ShiftsCm,
                2.00001,
            ),
            (
                GridSpec {
                    lags_ms: vec![0.0, 33.3333],
                    ..GridSpec::paper()
                },
                GridField::LagsMs,
                33.3333,
            ),
        ] {
            let e = g.check().unwrap_err();
            let Error::GridValueNotWhole { field: f, value: v } = e else {
                panic!("{e}");
            };
            assert_eq!((f, v), (field, value));
        }
        let g = GridSpec {
            shifts_cm: vec![0.0001, 9.9999],
            lags_ms: vec![0.001, 33.333],
            ..GridSpec::paper()
        };
        g.check().unwrap();
    }
}

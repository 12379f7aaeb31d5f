//! Checking a config against its declaration: the passes of [`Config::validate`], the range
//! check of each kind of value, and the rules that relate keys.
//!
//! Every error names the key (an array element as `key[i]`), the value and what was expected.

use std::f64::consts::SQRT_2;
use std::fmt;
use std::ops::RangeInclusive;

use super::Config;
use crate::error::{Error, Result};

/// The passes of a check, in order. A bound read from another key is read only once that
/// key has passed its own check: keys of fixed range come first, then the keys whose range
/// is read from others (a key read in that pass is declared, and so checked, earlier), then
/// the rules relating keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Pass {
    Fixed,
    Given,
    Rules,
}

impl Config {
    /// Check every value against its allowed range and the rules between keys: keys of a
    /// fixed range first, in declaration order, then the keys whose range is read from other
    /// keys (each read only once it has passed its own check), then the rules.
    pub fn validate(&self) -> Result<()> {
        for pass in [Pass::Fixed, Pass::Given, Pass::Rules] {
            self.check_keys(pass)?;
        }
        self.stream.params().check(1000.0 * self.dt())
    }
}

/// A key as errors name it: `section.name`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Key {
    pub section: &'static str,
    pub name: &'static str,
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}", self.section, self.name)
    }
}

/// A kind of value a key holds, and how it is checked against its range.
pub(super) trait Ranged {
    /// The allowed values: an inclusive range, or one per element of an array.
    type Bounds;

    /// The value lies in `bounds` (and is finite); the error names `key`, the bounds and `unit`.
    fn check(&self, key: Key, bounds: Self::Bounds, unit: &str) -> Result<()>;

    /// The value as an error shows it.
    fn shown(&self) -> String;

    /// The verdict of a rule about this key: its error states what the key must be.
    fn rule(&self, key: Key, verdict: Result<(), String>) -> Result<()> {
        verdict.map_err(|expected| Error::range(&key.to_string(), self.shown(), expected))
    }
}

impl Ranged for f64 {
    type Bounds = RangeInclusive<f64>;

    fn check(&self, key: Key, bounds: Self::Bounds, unit: &str) -> Result<()> {
        in_range(&key.to_string(), *self, bounds, unit)
    }

    fn shown(&self) -> String {
        show(*self)
    }
}

impl<const N: usize> Ranged for [f64; N] {
    type Bounds = [RangeInclusive<f64>; N];

    /// Every element `v[i]` in `bounds[i]`; the error names `key[i]`.
    fn check(&self, key: Key, bounds: Self::Bounds, unit: &str) -> Result<()> {
        for (i, (x, range)) in self.iter().zip(bounds).enumerate() {
            in_range(&format!("{key}[{i}]"), *x, range, unit)?;
        }
        Ok(())
    }

    fn shown(&self) -> String {
        format!("{self:?}")
    }
}

impl Ranged for u32 {
    type Bounds = RangeInclusive<u32>;

    fn check(&self, key: Key, bounds: Self::Bounds, unit: &str) -> Result<()> {
        if bounds.contains(self) {
            return Ok(());
        }
        let (lo, hi) = bounds.into_inner();
        let expected = format!("an integer in {lo} ..= {hi}{}", spaced(unit));
        Err(Error::range(&key.to_string(), self, expected))
    }

    fn shown(&self) -> String {
        self.to_string()
    }
}

/// `v` finite and in `range`; the error names `key` and the range with its `unit`.
fn in_range(key: &str, v: f64, range: RangeInclusive<f64>, unit: &str) -> Result<()> {
    let (lo, hi) = range.into_inner();
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        let expected = format!("{} ..= {}{}", show(lo), show(hi), spaced(unit));
        Err(Error::range(key, show(v), expected))
    }
}

/// `unit` after a space, or nothing for a key without one.
fn spaced(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    }
}

/// A number as printed in a message: 13 significant digits, so that a derived bound such as
/// 0.8 − 0.16 reads 0.64 rather than 0.6400000000000001, and exponent notation outside
/// 1e-4 ..< 1e7 (1e-12, not 0.000000000001).
fn show(x: f64) -> String {
    let r: f64 = format!("{x:.12e}").parse().unwrap_or(x);
    if r != 0.0 && r.is_finite() && !(1e-4..1e7).contains(&r.abs()) {
        format!("{r:e}")
    } else {
        r.to_string()
    }
}

/// Rule of `scene.init_half_size_m`: the square the initial cube centre is drawn from keeps
/// its corners inside the reach disc.
pub(super) fn corners_within_reach(c: &Config) -> Result<(), String> {
    let s = &c.scene;
    if s.init_half_size_m * SQRT_2 > s.reach_radius_m {
        return Err(format!(
            "a square whose corners lie inside scene.reach_radius_m = {}",
            s.reach_radius_m
        ));
    }
    Ok(())
}

/// Rule of `camera.look_at_m`: the optical axis is defined (the point lies away from the
/// camera centre) and not vertical (the image's up direction is then defined).
pub(super) fn optical_axis_defined(c: &Config) -> Result<(), String> {
    let cam = &c.camera;
    let axis: [f64; 3] = std::array::from_fn(|i| cam.look_at_m[i] - cam.position_m[i]);
    let len = axis.iter().map(|x| x * x).sum::<f64>().sqrt();
    let horiz = (axis[0] * axis[0] + axis[1] * axis[1]).sqrt();
    if len < 1e-6 || horiz < 1e-3 * len {
        return Err(
            "a point away from camera.position_m, not straight above or below it".to_string(),
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(c: &Config) -> String {
        c.validate().expect_err("out of range").to_string()
    }

    #[test]
    fn the_default_validates() {
        Config::default().validate().unwrap();
        Config::clean().validate().unwrap();
        Config::oracle().validate().unwrap();
    }

    #[test]
    fn array_elements_refuse_non_finite_values_by_element() {
        let mut c = Config::default();
        c.scene.place_xy_m[1] = f64::NAN;
        let e = err(&c);
        assert_eq!(
            e,
            "`scene.place_xy_m[1]` = NaN is out of range: expected -0.78 ..= 0.78 metres (the placed cube on the table)"
        );
        let mut c = Config::default();
        c.camera.look_at_m[2] = f64::NEG_INFINITY;
        let e = err(&c);
        assert!(
            e.contains("camera.look_at_m[2]") && e.contains("-10 ..= 10"),
            "{e}"
        );
    }

    #[test]
    fn workspace_centre_keeps_the_reach_disc_on_the_table() {
        let mut c = Config::default();
        c.scene.workspace_center_m = [0.64, 0.0];
        c.validate().unwrap();
        c.scene.workspace_center_m = [0.65, 0.0];
        let e = err(&c);
        assert!(
            e.contains("scene.workspace_center_m[0]") && e.contains("-0.64 ..= 0.64 metres"),
            "{e}"
        );
    }

    #[test]
    fn integer_keys_state_their_range_and_unit() {
        let mut c = Config::default();
        c.pf.particles = 0;
        assert_eq!(
            err(&c),
            "`pf.particles` = 0 is out of range: expected an integer in 64 ..= 128 particles"
        );
        c.pf.particles = 129;
        assert!(err(&c).contains("64 ..= 128"));
    }

    #[test]
    fn a_range_read_from_another_key_waits_for_that_key() {
        // pf.collapse_frac is declared before pf.resample_frac and bounded by it: a bad
        // resample_frac is reported as itself, not as a collapse_frac out of a NaN range.
        let mut c = Config::default();
        c.pf.resample_frac = f64::NAN;
        let e = err(&c);
        assert!(e.starts_with("`pf.resample_frac` = NaN"), "{e}");
        c.pf.resample_frac = 0.05;
        let e = err(&c);
        assert!(
            e.contains("pf.collapse_frac") && e.contains("0 ..= 0.05"),
            "{e}"
        );
    }

    #[test]
    fn uar_clamps_lie_between_the_offsets_and_their_bounds() {
        let mut c = Config::default();
        c.uar.hover_max_m = 0.02; // below offsets.hover_m = 0.03
        let e = err(&c);
        assert!(
            e.contains("uar.hover_max_m") && e.contains("0.03 ..= 0.2"),
            "{e}"
        );
        let mut c = Config::default();
        c.uar.approach_max_m = 0.025; // over half the 4 cm cube
        let e = err(&c);
        assert!(
            e.contains("uar.approach_max_m") && e.contains("0.002 ..= 0.02"),
            "{e}"
        );
    }

    #[test]
    fn gripper_opening_is_checked_against_the_cube() {
        let mut c = Config::default();
        c.gripper.max_width_m = 0.044;
        let e = err(&c);
        assert!(
            e.contains("gripper.max_width_m")
                && e.contains("0.045 ..= 0.2 metres (wider than the cube)"),
            "{e}"
        );
        c.gripper.max_width_m = 0.045;
        c.validate().unwrap();
    }

    #[test]
    fn rules_name_their_key_and_value() {
        let mut c = Config::default();
        c.scene.reach_radius_m = 0.05;
        assert_eq!(
            err(&c),
            "`scene.init_half_size_m` = 0.04 is out of range: expected a square whose corners lie inside scene.reach_radius_m = 0.05"
        );
        let mut c = Config::default();
        c.camera.look_at_m = [0.35, 0.5, 0.0];
        assert_eq!(
            err(&c),
            "`camera.look_at_m` = [0.35, 0.5, 0.0] is out of range: expected a point away from camera.position_m, not straight above or below it"
        );
    }
}

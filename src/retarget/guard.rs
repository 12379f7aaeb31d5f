//! The vision guard of paper §II-E: a fresh capture is trusted only if its proxy is valid
//! and lies within τ_xy, τ_z of the trusted reference; otherwise the stale goals stay.

use nalgebra::Vector2;
use serde::Serialize;

use crate::config::Config;
use crate::perception::proxy::Proxy;

/// The guard's verdict on a fresh capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GuardVerdict {
    /// The fresh proxy is trusted.
    Accepted,
    /// The fresh frame was dropped or its proxy had too few points; fall back.
    NoValidProxy,
    /// The fresh proxy jumped by more than τ_xy or τ_z from the trusted reference.
    Outlier,
}

/// The vision guard of §II-E: compare the fresh proxy with the trusted reference (m).
pub fn guard(cfg: &Config, fresh: &Proxy, reference: &Proxy) -> GuardVerdict {
    if !fresh.valid {
        return GuardVerdict::NoValidProxy;
    }
    let dxy = Vector2::new(
        fresh.center[0] - reference.center[0],
        fresh.center[1] - reference.center[1],
    )
    .norm();
    let dz = (fresh.center[2] - reference.center[2]).abs();
    if dxy > cfg.guard.tau_xy_m || dz > cfg.guard.tau_z_m {
        GuardVerdict::Outlier
    } else {
        GuardVerdict::Accepted
    }
}

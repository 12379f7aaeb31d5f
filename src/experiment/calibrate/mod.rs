//! Calibration: ulag's contact model against the tables of the PyBullet harness
//! (`calibration/harness.py`, panda-gym's scene; committed in `assets/calibration/`), case by
//! case.
//!
//! One file per concept, imported one way (read → nothing of these; tables → read, primitives;
//! compare → read, tables, primitives; oracle → read, tables; conveyor → read, tables, oracle;
//! agreement → compare, oracle, conveyor; markdown → agreement, oracle, conveyor; figures →
//! compare, primitives, tables):
//!
//! - `read` — reading one table, with the checks every table shares (there, a header, rows,
//!   cells that hold what their columns must, each case once), refusals naming file and row;
//! - `tables` — the harness's tables: one row type per table, its closed sets parsed into
//!   enums, what each column must hold;
//! - `primitives` — the harness's scripted primitives run through ulag's contact model;
//! - `compare` — families a–d case by case, ulag's outcome beside PyBullet's;
//! - `oracle` — family e, the Shift×Lag episodes under oracle perception, through the pipeline;
//! - `conveyor` — family f, the conveyor episodes replayed from ulag's goals, through the
//!   pipeline;
//! - `agreement` — the agreement per family and split;
//! - `markdown` — the agreement as Markdown, and the document `calibration.md`;
//! - `figures` (with the `figures` feature) — the capture, descent and sweep figures.
//!
//! The calibration's own files are written whole or not at all (`io::write_atomic`).
//!
//! Each case is labelled `fit` or `held_out` by the harness (yaw 0° of families a and b are
//! the fit cases).

mod agreement;
mod compare;
mod conveyor;
#[cfg(feature = "figures")]
mod figures;
mod markdown;
mod oracle;
mod primitives;
mod read;
mod tables;

pub use agreement::{add_conveyor_agreement, add_oracle_agreement, agreement, Agreement, Report};
pub use compare::{compare_cases, write_cases, Capture, CaseComparison, CaseOutcome, Family, Push};
pub use conveyor::{compare_conveyor_episodes, ConveyorComparison};
#[cfg(feature = "figures")]
pub use figures::write_figures;
pub use markdown::{
    agreement_markdown, conveyor_cells_markdown, document_markdown, oracle_cells_markdown,
    summary_markdown, write_document, DOCUMENT,
};
pub use oracle::{compare_oracle_episodes, EpisodeComparison};
pub use primitives::{
    descent_onto_cube, grasp_at_offset, stale_grasp, sweep, DescentOutcome, DescentResult,
    GraspResult, StaleResult, PUSH_TOL_M,
};
pub use tables::{
    PyBulletOutcome, Split, SweepAxis, CONVEYOR_CSV, DESCENT_CSV, GRASP_CSV, ORACLE_EPISODES_CSV,
    STALE_CSV, SWEEP_CSV,
};

//! The per-tick trace of an episode as CSV (world frame, metres, radians, seconds).

use std::path::Path;

use super::AtomicFile;
use crate::error::Result;
use crate::pipeline::TraceRow;

/// The trace's CSV header (world frame, metres, radians).
pub const TRACE_HEADER: [&str; 24] = [
    "t_s",
    "phase",
    "q1",
    "q2",
    "q3",
    "q4",
    "q5",
    "q6",
    "q7",
    "ee_x",
    "ee_y",
    "ee_z",
    "goal_x",
    "goal_y",
    "goal_z",
    "gripper_width_m",
    "cube_x",
    "cube_y",
    "cube_z",
    "cube_yaw",
    "contact",
    "tick",
    "frame_index",
    "frame_age_ms",
];

/// Write one row per control tick: time, phase, joints, EE, active goal, opening, cube, contact,
/// tick and, for a camera stream, the newest frame delivered in the tick (its index and age,
/// ms; empty in ticks without one and on demand) (atomically: on an error no part of the file
/// is left).
pub fn write_trace_csv(path: &Path, rows: &[TraceRow]) -> Result<()> {
    let mut w = csv::Writer::from_writer(AtomicFile::create(path)?);
    w.write_record(TRACE_HEADER)
        .map_err(|e| super::csv_error(path, e))?;
    for r in rows {
        let mut rec: Vec<String> = Vec::with_capacity(TRACE_HEADER.len());
        rec.push(format!("{}", r.t_s));
        rec.push(r.phase.to_string());
        rec.extend(r.q.iter().map(|v| v.to_string()));
        rec.extend(r.ee.iter().map(|v| v.to_string()));
        rec.extend(r.goal.iter().map(|v| v.to_string()));
        rec.push(r.gripper_width_m.to_string());
        rec.extend(r.cube.iter().map(|v| v.to_string()));
        rec.push(r.cube_yaw.to_string());
        rec.push(r.contact.to_string());
        rec.push(r.tick.to_string());
        rec.push(r.frame.map_or(String::new(), |(j, _)| j.to_string()));
        rec.push(r.frame.map_or(String::new(), |(_, age)| age.to_string()));
        w.write_record(&rec)
            .map_err(|e| super::csv_error(path, e))?;
    }
    super::commit_csv(path, w)
}

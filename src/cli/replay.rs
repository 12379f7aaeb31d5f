//! `ulag replay RUN_DIR`: simulate selected episodes of a finished run again on the CPU
//! backend, check each against its row in `episodes.csv`, print the rows and write their
//! traces, frame dumps and Rerun recordings.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};

use ulag::experiment::replay::{ReplayOutputs, RunToReplay, Selection};
use ulag::{EpisodeRecord, Outcome};

use super::args::CameraFlags;

#[derive(clap::Args)]
pub struct ReplayCmd {
    /// The run directory (`ulag grid --out DIR`): its run.json and episodes.csv.
    run_dir: PathBuf,
    /// One episode, MODE/SHIFT_CM/LAG_MS/SEED (e.g. uar-pf/8/100/3); on a run of several
    /// belt speeds, name its speed with --speed-cm-s; on a run of several cameras, its camera
    /// with --period-ms, --latency, --updates, --drop-prob, --hold-prob.
    #[arg(long, value_name = "MODE/SHIFT/LAG/SEED",
          conflicts_with_all = ["mode", "outcome", "shift_cm", "lag_ms", "seed", "limit"])]
    episode: Option<String>,
    /// Only episodes of this mode.
    #[arg(long)]
    mode: Option<String>,
    /// Only episodes of this outcome (success, guard_fallback, miss, …).
    #[arg(long, value_parser = outcome)]
    outcome: Option<Outcome>,
    /// Only episodes of this shift r (cm).
    #[arg(long, allow_negative_numbers = true)]
    shift_cm: Option<f64>,
    /// Only episodes of this lag L (ms).
    #[arg(long, allow_negative_numbers = true)]
    lag_ms: Option<f64>,
    /// Only episodes of this seed index k.
    #[arg(long)]
    seed: Option<u32>,
    /// Only episodes of this conveyor speed v (cm/s; 0 = a still cube).
    #[arg(long, value_name = "CM_S", allow_negative_numbers = true)]
    speed_cm_s: Option<f64>,
    /// Replay at most N of the episodes the filters select, in the order of episodes.csv.
    #[arg(long, value_name = "N", default_value_t = ulag::experiment::replay::DEFAULT_LIMIT)]
    limit: usize,
    /// Write each episode's per-tick trace (as `ulag episode --trace`) to DIR/NAME.csv;
    /// DIR is new (or empty).
    #[arg(long, value_name = "DIR")]
    trace: Option<PathBuf>,
    /// Write each episode's frame dumps (as `ulag episode --dump-frames`) to DIR/NAME/.
    #[arg(long, value_name = "DIR")]
    dump_frames: Option<PathBuf>,
    /// Write each episode's Rerun recording to DIR/NAME.rrd (needs a ulag built with
    /// `--features rerun`).
    #[arg(long, value_name = "DIR")]
    rerun: Option<PathBuf>,
    // Last: the flags after a help heading are listed under it.
    #[command(flatten, next_help_heading = CameraFlags::FILTERS)]
    camera: CameraFlags,
}

/// An outcome's CSV name.
fn outcome(text: &str) -> std::result::Result<Outcome, String> {
    let names: Vec<&str> = Outcome::ALL.iter().map(|o| o.name()).collect();
    Outcome::ALL
        .into_iter()
        .find(|o| o.name() == text.trim())
        .ok_or_else(|| format!("expected one of {}", names.join(", ")))
}

impl ReplayCmd {
    /// The rows these options select.
    fn selection(&self) -> Result<Selection> {
        if self.limit == 0 {
            bail!("--limit 0: expected at least 1 episode");
        }
        let camera = self.camera.filter();
        let sel = match &self.episode {
            Some(text) => Selection::episode(text)?,
            None => Selection {
                mode: self.mode.clone(),
                outcome: self.outcome,
                shift_cm: self.shift_cm,
                lag_ms: self.lag_ms,
                seed: self.seed,
                limit: Some(self.limit),
                ..Selection::default()
            },
        };
        Ok(Selection {
            camera,
            speed_cm_s: self.speed_cm_s,
            ..sel
        })
    }

    pub fn run(self) -> Result<()> {
        let outputs = ReplayOutputs {
            trace: self.trace.clone(),
            dump_frames: self.dump_frames.clone(),
            rerun: self.rerun.clone(),
        };
        if let Some(path) = outputs.rerun.as_ref().filter(|_| !cfg!(feature = "rerun")) {
            let e = ulag::Error::RerunNotBuilt { path: path.clone() };
            return Err(anyhow::Error::new(e).context("--rerun"));
        }
        let sel = self.selection()?;
        let run = RunToReplay::open(&self.run_dir).context("replay")?;
        let rows = run.select(&sel).context("replay")?;
        let model = run.model().context("replay")?;
        note!(
            "replaying {} episode{} of {} on the CPU backend",
            rows.len(),
            if rows.len() == 1 { "" } else { "s" },
            self.run_dir.display()
        );
        let done = run.replay(&model, &rows, &outputs).context("replay")?;
        print_rows(&done.iter().map(|d| &d.replayed).collect::<Vec<_>>());
        if let Some(d) = done.first() {
            println!(
                "every row replays as episodes.csv holds it ({}; {} left out: measured)",
                d.agreement,
                ulag::experiment::compare::MEASURED
            );
        }
        for (what, dir) in [
            ("traces", &outputs.trace),
            ("frame dumps", &outputs.dump_frames),
            ("Rerun recordings", &outputs.rerun),
        ] {
            if let Some(dir) = dir {
                note!("wrote the {what} into {}", dir.display());
            }
        }
        Ok(())
    }
}

/// Print rows as a table: the key, the belt speed of a run where a cube moves, the camera of
/// a stream, the outcome and what it measured.
fn print_rows(rows: &[&EpisodeRecord]) {
    let moving = rows.iter().any(|r| r.speed_cm_s != 0.0);
    let speed = |r: &EpisodeRecord| match moving {
        true => format!(" {:>10}", r.speed_cm_s),
        false => String::new(),
    };
    let stream = rows.iter().any(|r| r.latency.is_some());
    let camera = |r: &EpisodeRecord| match &r.latency {
        Some(l) if stream => format!(
            " {:>9} {:<20} {:<11} {:>5} {:>5}",
            r.period_ms, l, r.updates, r.drop_prob, r.hold_prob
        ),
        _ if stream => format!(" {:>9} {:<20} {:<11} {:>5} {:>5}", 0, "", "", "", ""),
        _ => String::new(),
    };
    let mut head = if moving {
        format!(" {:>10}", "speed_cm_s")
    } else {
        String::new()
    };
    if stream {
        head.push_str(&format!(
            " {:>9} {:<20} {:<11} {:>5} {:>5}",
            "period_ms", "latency", "updates", "drop", "hold"
        ));
    }
    println!(
        "{:<10} {:>8} {:>6} {:>4}{head} {:<18} {:>5} {:>13}",
        "mode", "shift_cm", "lag_ms", "seed", "outcome", "ticks", "final_error_m"
    );
    for r in rows {
        println!(
            "{:<10} {:>8} {:>6} {:>4}{}{} {:<18} {:>5} {:>13.4}",
            r.mode.to_string(),
            r.shift_cm,
            r.lag_ms,
            r.seed,
            speed(r),
            camera(r),
            r.outcome.name(),
            r.ticks,
            r.final_error_m
        );
    }
}

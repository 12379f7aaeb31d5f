//! Replaying episodes of a finished run: each selected row of its `episodes.csv`
//! ([`select`]) is simulated again on the CPU backend from the run's own `run.json` (its
//! config, seed base and grid: the very episode its plan held), and the new row is checked
//! against the stored one — bit for bit where the run's backend was exact, within
//! `ulag compare`'s tolerance otherwise, the measured compute time left out. The replayed
//! episodes' traces, frame dumps and (with the `rerun` feature) Rerun recordings are written
//! into new directories, one entry per episode named by its key ([`entry_name`]), each
//! directory whole or not at all ([`staged`]).

pub mod select;
pub mod staged;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::backend::CpuBackend;
use crate::config::Config;
use crate::error::{number, Error, Result};
use crate::experiment::compare::{cells_agree, DEFAULT_REL_TOL, MEASURED};
use crate::experiment::grid::GridSpec;
use crate::experiment::key::EpisodeKey;
use crate::experiment::run_dir::rows::read_cells;
use crate::experiment::run_dir::{read_info, RunInfo, Version, EPISODES_CSV, RUN_JSON};
use crate::pipeline::{run_batch, EpisodeOutput, EpisodeRecord, EpisodeSpec, Model, RunOptions};

pub use select::{CameraFilter, Selection, DEFAULT_LIMIT};
pub use staged::Staged;

/// A finished (or interrupted) run read back for replay.
#[derive(Debug)]
pub struct RunToReplay {
    pub dir: PathBuf,
    pub info: RunInfo,
    /// The run's configuration, read from its `run.json`.
    pub config: Config,
    /// The columns of its `episodes.csv` and its rows, in file order, each with its cells.
    header: Vec<String>,
    rows: Vec<StoredRow>,
    /// The run's planned episodes by key, and where each key's row is in `rows`.
    plan: HashMap<EpisodeKey, EpisodeSpec>,
    row_of: HashMap<EpisodeKey, usize>,
}

/// A row of `episodes.csv` and its cells as the file holds them.
type StoredRow = (EpisodeRecord, csv::StringRecord);

/// How a replayed row agreed with its stored row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Agreement {
    /// Every column but the measured one, bit for bit (the run's backend was exact).
    BitForBit,
    /// Every column but the measured one, floats within this relative tolerance (the run
    /// ran on a backend held to tolerances).
    WithinTolerance(f64),
}

impl std::fmt::Display for Agreement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Agreement::BitForBit => f.write_str("bit for bit"),
            Agreement::WithinTolerance(t) => write!(f, "within relative tolerance {t:e}"),
        }
    }
}

/// One replayed episode.
#[derive(Debug, Clone)]
pub struct Replayed {
    /// Its entry's name in the output directories ([`entry_name`]).
    pub name: String,
    /// Its row as the run stored it and as the replay made it.
    pub stored: EpisodeRecord,
    pub replayed: EpisodeRecord,
    pub agreement: Agreement,
}

/// What a replay writes: each a new directory holding one entry per episode, named by
/// [`entry_name`]: `NAME.csv` (the per-tick trace of `ulag episode --trace`), `NAME/` (the
/// frame dumps of `ulag episode --dump-frames`), `NAME.rrd` (a Rerun recording; needs the
/// `rerun` feature).
#[derive(Debug, Clone, Default)]
pub struct ReplayOutputs {
    pub trace: Option<PathBuf>,
    pub dump_frames: Option<PathBuf>,
    pub rerun: Option<PathBuf>,
}

impl RunToReplay {
    /// Read the run in `dir`: its `run.json` ([`Error::NotARun`] without one), written by this
    /// crate version of ulag ([`Error::ReplayVersion`]), and its `episodes.csv`.
    pub fn open(dir: &Path) -> Result<Self> {
        let why = if !dir.is_dir() {
            Some("no such directory")
        } else if !dir.join(RUN_JSON).is_file() {
            Some("no run.json in it")
        } else {
            None
        };
        if let Some(why) = why {
            return Err(Error::NotARun {
                dir: dir.to_path_buf(),
                why: why.into(),
            });
        }
        let info = read_info(dir)?;
        let this = Version::this();
        if info.crate_version != this.crate_version {
            return Err(Error::ReplayVersion {
                dir: dir.to_path_buf(),
                run: info.version().to_string(),
                this: this.to_string(),
            });
        }
        let config = Config::from_toml_str(&info.config_toml, &dir.join(RUN_JSON))?;
        let (header, rows) = stored_rows(&dir.join(EPISODES_CSV))?;
        let plan = info
            .grid
            .plan(info.shard)?
            .into_iter()
            .filter_map(|s| Some((EpisodeKey::of_spec(&s)?, s)))
            .collect();
        let row_of = rows
            .iter()
            .enumerate()
            .filter_map(|(i, (r, _))| Some((EpisodeKey::of_row(r)?, i)))
            .collect();
        Ok(Self {
            dir: dir.to_path_buf(),
            info,
            config,
            header,
            rows,
            plan,
            row_of,
        })
    }

    /// A model of the run's configuration, holding no custom retargeter: add those of a run
    /// of custom modes with [`Model::with_retargeter`] before replaying it.
    pub fn model(&self) -> Result<Model> {
        Model::new(self.config.clone())
    }

    /// The rows of `episodes.csv`, in file order.
    pub fn rows(&self) -> impl Iterator<Item = &EpisodeRecord> {
        self.rows.iter().map(|(r, _)| r)
    }

    /// Whether the run's backend (each shard's, for a merged run) gave the reference
    /// backend's results bit for bit: the CPU and reference backends, and the GPU backend on
    /// lavapipe (Mesa's Vulkan driver on the CPU).
    pub fn exact(&self) -> bool {
        self.info.adapter.split(" + ").all(adapter_is_exact)
    }

    /// The rows `sel` selects, in file order: [`Error::NothingSelected`] if none; for one
    /// episode ([`Selection::episode`]), [`Error::NoSuchEpisode`] if none and
    /// [`Error::AmbiguousEpisode`] if the run has it at several belt speeds or on several
    /// cameras.
    pub fn select(&self, sel: &Selection) -> Result<Vec<EpisodeRecord>> {
        let latency = sel.latency_cell()?;
        let hits: Vec<EpisodeRecord> = self
            .rows()
            .filter(|r| sel.matches(r, latency.as_deref()))
            .take(sel.limit.unwrap_or(usize::MAX))
            .cloned()
            .collect();
        let dir = self.dir.clone();
        match (hits.len(), sel.one_episode) {
            (0, true) => Err(Error::NoSuchEpisode {
                dir,
                episode: sel.episode_text(),
                run: grid_text(&self.info.grid),
            }),
            (0, false) => Err(Error::NothingSelected {
                dir,
                filters: sel.filters_text(),
                run: grid_text(&self.info.grid),
            }),
            (n, true) if n > 1 => {
                let (axes, names) = select::ambiguous_axes(&hits);
                Err(Error::AmbiguousEpisode {
                    dir,
                    episode: sel.episode_text(),
                    count: n,
                    axes,
                    names,
                })
            }
            _ => Ok(hits),
        }
    }

    /// Replay `rows` (rows of this run) on the CPU backend with `model` (of the run's
    /// configuration: [`RunToReplay::model`], with the custom retargeters of the run's custom
    /// modes), check each against its stored row ([`Error::ReplayMismatch`] naming the
    /// columns) and write `outputs`. Nothing is written unless every row agrees; an output
    /// directory is written whole or not at all.
    pub fn replay(
        &self,
        model: &Model,
        rows: &[EpisodeRecord],
        outputs: &ReplayOutputs,
    ) -> Result<Vec<Replayed>> {
        if model.cfg.to_toml() != self.config.to_toml() {
            return Err(Error::ReplayConfig {
                dir: self.dir.clone(),
            });
        }
        check_rerun_built(outputs)?;
        let specs = rows
            .iter()
            .map(|r| self.spec_of(model, r))
            .collect::<Result<Vec<_>>>()?;
        let staged = Outputs::new(outputs)?;
        let opts = RunOptions {
            trace: outputs.trace.is_some() || outputs.rerun.is_some(),
            dump_frames: outputs.dump_frames.is_some() || outputs.rerun.is_some(),
        };
        // Full outputs hold every capture at full resolution: one episode at a time then.
        let chunk = if opts.dump_frames {
            1
        } else {
            specs.len().max(1)
        };
        let mut done = Vec::with_capacity(rows.len());
        for (specs, rows) in specs.chunks(chunk).zip(rows.chunks(chunk)) {
            let (outs, steps) = run_chunk(model, specs, &opts, outputs.rerun.is_some())?;
            for (out, stored) in outs.into_iter().zip(rows) {
                let agreement = self.check(stored, &out.record)?;
                let name = entry_name(stored);
                staged.write(model, &name, &out, &steps)?;
                done.push(Replayed {
                    name,
                    stored: stored.clone(),
                    replayed: out.record,
                    agreement,
                });
            }
        }
        staged.commit()?;
        Ok(done)
    }

    /// The planned episode of the row `r`, whose mode `model` must hold a retargeter for.
    fn spec_of(&self, model: &Model, r: &EpisodeRecord) -> Result<EpisodeSpec> {
        let key = EpisodeKey::of_row(r);
        let spec = key.as_ref().and_then(|k| self.plan.get(k));
        let spec = spec.ok_or_else(|| Error::NoSuchEpisode {
            dir: self.dir.clone(),
            episode: crate::experiment::key::describe(r),
            run: grid_text(&self.info.grid),
        })?;
        match model.retargeter(&spec.mode) {
            Err(Error::NoRetargeter(mode)) => Err(Error::UnregisteredRetargeter {
                dir: self.dir.clone(),
                episode: crate::experiment::key::describe(r),
                mode,
            }),
            Err(e) => Err(e),
            Ok(_) => Ok(spec.clone()),
        }
    }

    /// Check the replayed row against the stored one over the columns `episodes.csv` has,
    /// the measured one left out.
    fn check(&self, stored: &EpisodeRecord, replayed: &EpisodeRecord) -> Result<Agreement> {
        let agreement = if self.exact() {
            Agreement::BitForBit
        } else {
            Agreement::WithinTolerance(DEFAULT_REL_TOL)
        };
        let at = EpisodeKey::of_row(stored).and_then(|k| self.row_of.get(&k));
        let (header, cells) = match at {
            Some(&i) => (self.header.clone(), self.rows[i].1.clone()),
            None => (columns(), record_cells(stored)),
        };
        let new = record_cells(replayed);
        let differing = differing_columns(&header, &cells, &new, agreement);
        if differing.is_empty() {
            return Ok(agreement);
        }
        let this = Version::this();
        let note = if self.info.version() == this {
            String::new()
        } else {
            format!(
                " (the run was written by ulag {}, this is ulag {this}: another revision may simulate it differently)",
                self.info.version()
            )
        };
        Err(Error::ReplayMismatch {
            dir: self.dir.clone(),
            episode: crate::experiment::key::describe(stored),
            how: format!("compared {agreement}"),
            columns: differing.join("; "),
            note,
        })
    }
}

/// The columns of `header` (the stored file's, as far as this ulag knows them; the
/// measured one left out) in which `stored` and `new` (a row of [`EpisodeRecord::COLUMNS`])
/// disagree, each as `column: stored X, replayed Y`.
fn differing_columns(
    header: &[String],
    stored: &csv::StringRecord,
    new: &csv::StringRecord,
    agreement: Agreement,
) -> Vec<String> {
    let mut out = Vec::new();
    for (i, column) in header.iter().enumerate() {
        let Some(j) = EpisodeRecord::COLUMNS.iter().position(|c| c == column) else {
            continue;
        };
        let (a, b) = (stored.get(i).unwrap_or(""), new.get(j).unwrap_or(""));
        let agree = match agreement {
            Agreement::BitForBit => a == b,
            Agreement::WithinTolerance(tol) => cells_agree(a, b, tol).0,
        };
        if column != MEASURED && !agree {
            out.push(format!("{column}: stored {a}, replayed {b}"));
        }
    }
    out
}

/// Whether an adapter as `run.json` records it gives the reference backend's results bit for
/// bit: `cpu (rayon)` or `cpu` (a library run), `reference`, or a wgpu adapter on lavapipe
/// (`… (Vulkan, Cpu, llvmpipe …)`).
fn adapter_is_exact(adapter: &str) -> bool {
    adapter.starts_with("cpu")
        || adapter.starts_with("reference")
        || adapter.contains("(Vulkan, Cpu, llvmpipe")
}

/// The columns of this ulag's `episodes.csv`.
fn columns() -> Vec<String> {
    EpisodeRecord::COLUMNS
        .iter()
        .map(|c| c.to_string())
        .collect()
}

/// A record's cells as `episodes.csv` writes them.
fn record_cells(r: &EpisodeRecord) -> csv::StringRecord {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.serialize(r).expect("a record serialises to memory");
    let bytes = w.into_inner().expect("an in-memory writer flushes");
    csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(&bytes[..])
        .records()
        .next()
        .and_then(|r| r.ok())
        .expect("the record reads back")
}

/// The header and rows (each with its cells) of the `episodes.csv` at `path`, of this ulag's
/// columns or fewer (a run written before some columns were added: they take their defaults).
fn stored_rows(path: &Path) -> Result<(Vec<String>, Vec<StoredRow>)> {
    let cells = read_cells(path)?;
    let header = cells.header.clone();
    let mut rows = Vec::with_capacity(cells.rows.len());
    for rec in cells.rows {
        let line = rec.position().map_or(0, |p| p.line());
        let record: EpisodeRecord = rec
            .deserialize(Some(&header))
            .map_err(|e| Error::decode(path, format!("row {line}: {e}")))?;
        rows.push((record, rec));
    }
    Ok((header.iter().map(str::to_string).collect(), rows))
}

/// An episode's entry name in the replay's output directories, from its key:
/// `uar-pf_8cm_100ms_seed3`; on a camera stream the camera follows
/// (`_33.3ms-period_fixed-66ms_once_drop0_hold0`), every character but letters, digits and
/// `.+-` written as `-`.
pub fn entry_name(r: &EpisodeRecord) -> String {
    let mut name = format!(
        "{}_{}cm_{}ms_seed{}",
        r.mode,
        number(r.shift_cm),
        number(r.lag_ms),
        r.seed
    );
    if r.speed_cm_s != 0.0 {
        // A moving cube: the belt's speed, so that a run of several speeds names each apart.
        name.push_str(&format!("_belt{}cm-s", number(r.speed_cm_s)));
    }
    if let Some(latency) = &r.latency {
        name.push_str(&format!(
            "_{}ms-period_{latency}ms_{}_drop{}_hold{}",
            number(r.period_ms),
            r.updates,
            number(r.drop_prob),
            number(r.hold_prob)
        ));
    }
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._+-".contains(c) {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// A grid as messages list it: `modes none, icp; shifts_cm 0, 8; lags_ms 0, 100; seeds
/// 0..49 (base 0)`, its camera axes where it has a stream and its belt speeds where one
/// moves.
fn grid_text(g: &GridSpec) -> String {
    let list = |v: &[f64]| v.iter().map(|x| number(*x)).collect::<Vec<_>>().join(", ");
    let modes: Vec<String> = g.modes.iter().map(|m| m.to_string()).collect();
    let mut text = format!(
        "modes {}; shifts_cm {}; lags_ms {}; seeds 0..{} (base {})",
        modes.join(", "),
        list(&g.shifts_cm),
        list(&g.lags_ms),
        g.seeds.saturating_sub(1),
        g.seed_base
    );
    if g.period_ms.iter().any(|p| *p > 0.0) {
        let latencies: Vec<String> = g.latencies.iter().map(|l| l.to_string()).collect();
        let updates: Vec<String> = g.updates.iter().map(|u| u.to_string()).collect();
        text.push_str(&format!(
            "; period_ms {}; latencies {}; updates {}; drop_prob {}; hold_prob {}",
            list(&g.period_ms),
            latencies.join(", "),
            updates.join(", "),
            list(&g.drop_prob),
            list(&g.hold_prob)
        ));
    }
    if g.speeds_cm_s.iter().any(|v| *v != 0.0) {
        text.push_str(&format!("; speeds_cm_s {}", list(&g.speeds_cm_s)));
    }
    text
}

/// Refuse a Rerun recording from a ulag built without the `rerun` feature.
fn check_rerun_built(outputs: &ReplayOutputs) -> Result<()> {
    match &outputs.rerun {
        Some(path) if !cfg!(feature = "rerun") => Err(Error::RerunNotBuilt { path: path.clone() }),
        _ => Ok(()),
    }
}

/// What a recording shows of the particle filter, kept while the episodes ran (nothing
/// without the `rerun` feature).
#[cfg(feature = "rerun")]
type Steps = Vec<crate::io::rerun::ParticleStep>;
#[cfg(not(feature = "rerun"))]
type Steps = ();

/// Run `specs` as one batch on the CPU backend; for a recording (`record`, one episode),
/// through a [`crate::io::rerun::ParticleTap`] that keeps its particle filter's steps.
fn run_chunk(
    model: &Model,
    specs: &[EpisodeSpec],
    opts: &RunOptions,
    record: bool,
) -> Result<(Vec<EpisodeOutput>, Steps)> {
    #[cfg(feature = "rerun")]
    if record {
        let tap = crate::io::rerun::ParticleTap::new(&CpuBackend);
        let (outs, _) = run_batch(model, &tap, specs, opts)?;
        return Ok((outs, tap.take()));
    }
    let _ = record;
    let (outs, _) = run_batch(model, &CpuBackend, specs, opts)?;
    Ok((outs, Steps::default()))
}

/// The replay's output directories being written.
struct Outputs {
    trace: Option<Staged>,
    dump_frames: Option<Staged>,
    rerun: Option<Staged>,
}

impl Outputs {
    fn new(o: &ReplayOutputs) -> Result<Self> {
        let stage = |p: &Option<PathBuf>| p.as_deref().map(Staged::new).transpose();
        Ok(Self {
            trace: stage(&o.trace)?,
            dump_frames: stage(&o.dump_frames)?,
            rerun: stage(&o.rerun)?,
        })
    }

    /// Write the outputs of one episode, `name` its entry.
    fn write(&self, model: &Model, name: &str, out: &EpisodeOutput, steps: &Steps) -> Result<()> {
        if let Some(d) = &self.trace {
            crate::io::trace::write_trace_csv(&d.path().join(format!("{name}.csv")), &out.trace)?;
        }
        if let Some(d) = &self.dump_frames {
            crate::io::dumps::dump_frames(model, &d.path().join(name), out)?;
        }
        if let Some(d) = &self.rerun {
            write_rerun(model, &d.path().join(format!("{name}.rrd")), out, steps)?;
        }
        Ok(())
    }

    fn commit(self) -> Result<()> {
        for d in [self.trace, self.dump_frames, self.rerun]
            .into_iter()
            .flatten()
        {
            d.commit()?;
        }
        Ok(())
    }
}

/// Write the Rerun recording of `out` to `path`.
#[cfg(feature = "rerun")]
fn write_rerun(model: &Model, path: &Path, out: &EpisodeOutput, steps: &Steps) -> Result<()> {
    crate::io::rerun::write_recording(model, path, out, steps)
}

#[cfg(not(feature = "rerun"))]
fn write_rerun(_model: &Model, path: &Path, _out: &EpisodeOutput, _steps: &Steps) -> Result<()> {
    Err(Error::RerunNotBuilt {
        path: path.to_path_buf(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_adapters_are_the_cpu_the_reference_and_lavapipe() {
        for a in [
            "cpu (rayon)",
            "cpu",
            "reference",
            "gpu: llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, Cpu, llvmpipe Mesa 22.3.6 (LLVM 15.0.6)) (every batched stage on the GPU)",
        ] {
            assert!(adapter_is_exact(a), "{a}");
        }
        for a in [
            "NVIDIA H100 (Vulkan, DiscreteGpu, NVIDIA 550.0)",
            "llvmpipe (LLVM 15.0.6, 256 bits) (Gl, Cpu, 4.5 (Core Profile) Mesa 22.3.6)",
        ] {
            assert!(!adapter_is_exact(a), "{a}");
        }
    }

    #[test]
    fn entry_names_are_the_key_in_file_name_characters() {
        let mut r = crate::experiment::report::tests::row(
            crate::retarget::Mode::UarPf,
            8.0,
            100.0,
            3,
            true,
        );
        assert_eq!(entry_name(&r), "uar-pf_8cm_100ms_seed3");
        r.latency = Some("empirical:/a b/lat.csv".into());
        r.period_ms = 33.3;
        assert_eq!(
            entry_name(&r),
            "uar-pf_8cm_100ms_seed3_33.3ms-period_empirical--a-b-lat.csvms_once_drop0_hold0"
        );
        r.speed_cm_s = 5.0;
        assert!(entry_name(&r).starts_with("uar-pf_8cm_100ms_seed3_belt5cm-s_33.3ms-period"));
    }
}

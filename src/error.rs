//! The library's one error type.

use std::path::PathBuf;

/// Every error the `ulag` library can return. The CLI wraps these with `anyhow` at its edge.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A configuration file could not be parsed as TOML.
    #[error("config file {path}: malformed TOML: {message}")]
    ConfigSyntax { path: PathBuf, message: String },

    /// A configuration key does not exist.
    #[error("unknown config key `{key}`; known keys here: {known}")]
    UnknownKey { key: String, known: String },

    /// A configuration value has the wrong type (e.g. a string where a number is expected).
    #[error("config key `{key}`: {message}")]
    ConfigType { key: String, message: String },

    /// A configuration or run parameter lies outside its allowed range.
    #[error("`{key}` = {value} is out of range: expected {expected}")]
    OutOfRange {
        key: String,
        value: String,
        expected: String,
    },

    /// An override ([`crate::Config::set`]) that is not of the form `section.key=value`.
    #[error("override `{0}` is not of the form section.key=value (e.g. servo.max_step_m=0.003)")]
    BadOverride(String),

    /// A mode name on the command line that is not a built-in mode.
    #[error("unknown mode `{0}`; expected one of: none, nearest, icp, uar, uar-pf (a retargeter of your own runs through the library: Model::with_retargeter)")]
    UnknownMode(String),

    /// A custom mode name that breaks a rule of [`crate::retarget::CustomName`].
    #[error("`{name}` is not a valid custom mode name: {reason} (a custom mode name is 1 to 64 characters from A-Z a-z 0-9 . _ -, starts with a letter or a digit, and is no built-in mode's name: none, nearest, icp, uar, uar-pf)")]
    BadModeName { name: String, reason: String },

    /// A custom mode added twice to one set of retargeters.
    #[error("custom mode `{0}` is added twice; give each retargeter its own name")]
    DuplicateMode(String),

    /// An episode or grid names a custom mode that the model holds no retargeter for.
    #[error("mode `{0}` has no retargeter here: it is not a built-in mode (none, nearest, icp, uar, uar-pf) and the model holds no custom retargeter of that name; add it with Model::with_retargeter")]
    NoRetargeter(String),

    /// A retargeter proposed goals the pipeline cannot execute (a NaN or an infinity).
    #[error("mode `{mode}`, episode {episode}: the retargeter proposed unusable goals: {message}")]
    BadGoals {
        mode: String,
        episode: String,
        message: String,
    },

    /// A batch retargeter failed (e.g. a Python exception, or an answer of the wrong shape):
    /// names the mode and the episodes it was asked for, and carries its message (for a
    /// Python retargeter, the traceback).
    #[error("mode `{mode}`, episode {episodes}: the retargeter failed: {message}")]
    RetargeterFailed {
        mode: String,
        episodes: String,
        message: String,
    },

    /// An I/O error on a named file. The cause is part of the message (and not also a
    /// `source`, which `{:#}` would print a second time).
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },

    /// An encoder failed (PNG, CSV, JSON) while writing a named file.
    #[error("{path}: could not write: {message}")]
    Encode { path: PathBuf, message: String },

    /// A file (CSV, JSON) could not be decoded while reading it.
    #[error("could not read {path}: {message}")]
    Decode { path: PathBuf, message: String },

    /// One row of a table (CSV) cannot be used: a value that does not parse, or a row that
    /// contradicts what it is compared with. `row` counts the header as row 1.
    #[error("could not read {path}: row {row}: {message}")]
    TableRow {
        path: PathBuf,
        row: usize,
        message: String,
    },

    /// A camera-stream latency spec is malformed or out of range.
    #[error("latency `{spec}`: expected {expected}")]
    LatencySpec { spec: String, expected: String },

    /// An update policy other than `once` or `every-frame`.
    #[error("update policy `{0}` is unknown: expected once or every-frame")]
    UpdatePolicy(String),

    /// A stream key set for an on-demand camera (`stream.period_ms = 0`), which has no frame
    /// stream for it to act on.
    #[error("`{key}` = {value} needs a camera stream: set stream.period_ms (ms) above 0, or leave {key} at its default")]
    StreamOnly { key: &'static str, value: String },

    /// An empirical latency file (a column of latencies in ms) cannot be used; `row` is
    /// 1-based, 0 for the file as a whole.
    #[error("latency file {path}{}: {message}", if *row > 0 { format!(", row {row}") } else { String::new() })]
    LatencyFile {
        path: PathBuf,
        row: usize,
        message: String,
    },

    /// A table that a comparison reads is not there; `written_by` says what writes it.
    #[error("{path}: no such table; {written_by}")]
    MissingTable { path: PathBuf, written_by: String },

    /// A PLY file is malformed or unsupported.
    #[error("{path}: {message}")]
    Ply { path: PathBuf, message: String },

    /// The grid ([`crate::experiment::grid::GridSpec`]) lacks a mode, a shift, a lag, a
    /// value of a camera axis or a seed.
    #[error(
        "the grid is empty: give at least one of modes, shifts_cm, lags_ms, period_ms, latencies, updates, drop_prob, hold_prob and speeds_cm_s each, and seeds ≥ 1"
    )]
    EmptyGrid,

    /// A value given twice in one list of a grid.
    #[error("{field}: {value} is given twice; give each {} once", field.noun())]
    RepeatedGridValue { field: GridField, value: String },

    /// Two values of one list of a grid (`first`, then `value`) that differ but fall in the
    /// same whole unit its cells are told apart in (`key` micrometres of shift or
    /// microseconds of lag), so that their rows would be one cell's.
    #[error("{field}: {first} and {value} are one {}: cells are told apart in whole {} ({key} here); give each {} once", field.noun(), field.unit(), field.noun())]
    SameGridCell {
        field: GridField,
        first: String,
        value: String,
        key: i64,
    },

    /// A shift (cm), lag (ms) or frame period (ms) of a grid that is not a whole number of the
    /// unit its cells are told apart in: micrometres of shift, microseconds of lag and period.
    #[error("{field}: {} is not a whole number of {}; cells are told apart in {}", number(*value), field.unit(), field.whole_rule())]
    GridValueNotWhole { field: GridField, value: f64 },

    /// A camera value of a grid outside its range (a frame period in ms, a drop or hold
    /// probability); `expected` says what the list takes.
    #[error("{field}: {} is out of range: expected {expected}", number(*value))]
    GridValueOutOfRange {
        field: GridField,
        value: f64,
        expected: String,
    },

    /// A lag L ≠ 0 (ms; the paper's hold, on an on-demand camera) in a grid with a camera
    /// stream: `with` is the list that asks for one (`period_ms` above 0, or `latencies`), and
    /// `value` its value. A stream's frame latencies replace the hold.
    #[error("lags_ms holds {} and {with} holds {value}: a lag is the paper's hold on an on-demand camera, and a camera stream's frame latencies replace it; give lags_ms = [0] with a stream", number(*lag))]
    GridLagWithStream {
        lag: f64,
        with: GridField,
        value: String,
    },

    /// A camera value that acts on a stream's frames only (a latency, an update policy other
    /// than `once`, a drop or hold probability above 0) in a grid whose `period_ms` holds 0
    /// (on demand); `default` is the list's on-demand value.
    #[error("{field} holds {value}, which needs a camera stream, and period_ms holds 0 (on demand: no frames for it to act on); give only periods above 0 (ms), or leave {field} at {default}")]
    GridStreamOnly {
        field: GridField,
        value: String,
        default: String,
    },

    /// A grid of more than [`crate::experiment::grid::MAX_EPISODES`] episodes.
    #[error("{size} = {episodes} episodes; a grid may hold at most {max} (lower seeds or split the grid into several runs)")]
    TooManyEpisodes {
        size: GridSize,
        episodes: u64,
        max: u64,
    },

    /// A shard given as text that is not of the form `K/N` (two whole numbers).
    #[error("shard `{0}` is not of the form K/N: shard K of N shards, 0 ≤ K < N, e.g. 0/4")]
    ShardForm(String),

    /// A shift (cm) or lag (ms) of a grid that the model refuses
    /// ([`crate::Model::validate_spec`]); `cause` says why.
    #[error("{field} holds {}: {cause}", number(*value))]
    BadGridCell {
        field: GridField,
        value: f64,
        cause: Box<Error>,
    },

    /// A camera of a grid (one combination of its camera axes, `camera` its values) that
    /// the model refuses ([`crate::Model::validate_spec`]); `cause` says why.
    #[error("the camera {camera}: {cause}")]
    BadGridCamera { camera: String, cause: Box<Error> },

    /// A new run's directory holds another run's results; `run` describes that run
    /// (`a complete run of 24 episodes`) where its `run.json` can be read.
    #[error("{} holds another run's results{}; resume it (GridOptions::resume) or choose another directory (GridOptions::force would delete that run's episodes.csv, run.json, summaries and figures)", dir.display(), run.as_ref().map_or(String::new(), |r| format!(" ({r})")))]
    RunExists { dir: PathBuf, run: Option<String> },

    /// A grid run stopped because its [`crate::experiment::grid::Progress`] asked it to
    /// (e.g. on Ctrl-C), after `done` of the `total` episodes it was to run: their rows are in
    /// `csv`, and resuming the run ([`crate::experiment::grid::GridOptions::resume`]) runs the
    /// rest.
    #[error("{}: the run stopped when asked to, after {done} of the {total} episodes it was to run; their rows are in that file, and resuming the run runs the rest", csv.display())]
    Interrupted { csv: PathBuf, done: u64, total: u64 },

    /// A file at the path of a report's output (`summary.md`, a figure, …) that ulag did not
    /// write: a report would overwrite it.
    #[error("{}: not a file ulag wrote ({}), and writing the report would overwrite it; move it away, or ask for it to be overwritten (GridOptions::force)", path.display(), if *is_file { "its content is not ulag's" } else { "it is not a file" })]
    ForeignOutput { path: PathBuf, is_file: bool },

    /// The run to resume in `dir` has another config, grid or shard than the one asked for.
    #[error("{}: the run there has a different config, grid or shard; resume it with the same ones", dir.display())]
    ResumeMismatch { dir: PathBuf },

    /// The run to resume in `dir` was written by another ulag (`run`, its version and git
    /// revision) than this one (`this`): resuming it would put rows of both in one run.
    #[error("{}: the run there was written by ulag {run}, and this is ulag {this}; its rows and new ones would come from different code, so it is not resumed: finish it with the ulag that started it, or run it again from the start (GridOptions::force)", dir.display())]
    ResumeVersionMismatch {
        dir: PathBuf,
        run: String,
        this: String,
    },

    /// Another process holds the lock of run directory `dir` (its lock file `lock`).
    #[error("{}: another ulag process holds {} (it is running or merging into it; its lock is {}); wait for it to finish", dir.display(), dir.display(), lock.display())]
    RunLocked { dir: PathBuf, lock: PathBuf },

    /// Every directory name a new unique run directory could take exists.
    #[error("{}-2 … {}-10000 all exist; choose another directory", stem.display(), stem.display())]
    NoUniqueDir { stem: PathBuf },

    /// A row of an `episodes.csv` with a NaN or infinite number. `at` is `FILE row N`,
    /// `episode` the row's mode, shift, lag and seed.
    #[error("{at} ({episode}): {column} = {value}; expected a finite number")]
    NonFiniteValue {
        at: String,
        episode: String,
        column: String,
        value: f64,
    },

    /// A row of an `episodes.csv` with a finite number no episode can have: a time, length
    /// or count below 0, an ICP fitness outside 0 ..= 1, or a magnitude past
    /// [`crate::experiment::report::MAX_MAGNITUDE`] (which the summaries' sums would turn
    /// into an infinity). `at` is `FILE row N`, `expected` the column's range.
    #[error("{at} ({episode}): {column} = {value:?}; expected {expected}")]
    ImpossibleValue {
        at: String,
        episode: String,
        column: String,
        value: f64,
        expected: String,
    },

    /// A row whose `success` disagrees with its `outcome`.
    #[error("{at} ({episode}): success = {success} but outcome = {outcome}; success is true exactly when the outcome is success")]
    SuccessMismatch {
        at: String,
        episode: String,
        success: bool,
        outcome: String,
    },

    /// A row whose episode is not one of its run's grid and shard.
    #[error("{at} ({episode}): not an episode of this run's grid and shard")]
    EpisodeOutsideRun { at: String, episode: String },

    /// A row whose mode is not one of its run's `modes` (comma-separated).
    #[error("{at} ({episode}): mode `{mode}` is not one of this run's modes ({modes})")]
    ModeOutsideRun {
        at: String,
        episode: String,
        mode: String,
        modes: String,
    },

    /// A second row of an episode where each must appear once (the first at `first_at`).
    #[error("{at} ({episode}): the episode appears twice (first at {first_at})")]
    RepeatedEpisode {
        at: String,
        episode: String,
        first_at: String,
    },

    /// A second row of an episode whose results differ from the first's (at `first_at`).
    #[error("{at} ({episode}): the episode appears with different results (first at {first_at})")]
    ConflictingEpisode {
        at: String,
        episode: String,
        first_at: String,
    },

    /// `missing` of the `planned` episodes of a complete run have no row; `example` is one.
    #[error("{missing} of {planned} episodes of this complete run are missing, e.g. {example}")]
    MissingEpisodes {
        missing: usize,
        planned: usize,
        example: String,
    },

    /// An `episodes.csv` without a row (`empty`: without even a header).
    #[error("{} holds no episodes{}", path.display(), if *empty { " (the file is empty)" } else { "" })]
    NoEpisodes { path: PathBuf, empty: bool },

    /// An `episodes.csv` that must be whole ends with a line cut short.
    #[error("{} ends with a partial row", path.display())]
    PartialRow { path: PathBuf },

    /// A row whose shift or lag is not a whole number of µm or µs, so that no grid's episode
    /// can be it (see [`Error::GridValueNotWhole`]).
    #[error("{at} ({episode}): its shift or lag is not a whole number of µm or µs, so it is no grid's episode")]
    UnkeyedEpisode { at: String, episode: String },

    /// A merge of no shard directories.
    #[error("no shard directories to merge")]
    NoShards,

    /// Shard directory `dir` holds a run of another config or grid than `first`.
    #[error("{} has a different config or grid than {}", dir.display(), first.display())]
    ShardMismatch { dir: PathBuf, first: PathBuf },

    /// Shard directory `dir` was written by another ulag (`version`) than the first shard
    /// `first` (`first_version`).
    #[error("{} was written by ulag {version} and {} by ulag {first_version}; the shards of one run must come from one ulag: run every shard with the same one", dir.display(), first.display())]
    ShardVersionMismatch {
        dir: PathBuf,
        version: String,
        first: PathBuf,
        first_version: String,
    },

    /// Shard directory `dir` holds a run that is not complete (`status` as in its run.json).
    #[error("{} is not complete (status {status}); finish it first (run_grid with GridOptions::resume)", dir.display())]
    ShardIncomplete { dir: PathBuf, status: String },

    /// The directory a merge writes into holds a run's results already.
    #[error("{} already holds a run's results", out.display())]
    MergeTargetExists { out: PathBuf },

    /// Two runs compared hold different numbers of episodes.
    #[error("{} holds {a_episodes} episodes, {} holds {b_episodes}", a.display(), b.display())]
    EpisodeCountsDiffer {
        a: PathBuf,
        a_episodes: usize,
        b: PathBuf,
        b_episodes: usize,
    },

    /// An episode of run `a` that run `b` lacks.
    #[error("episode {episode} of {} is missing from {}", a.display(), b.display())]
    EpisodeMissing {
        episode: String,
        a: PathBuf,
        b: PathBuf,
    },

    /// A thread count outside 1 ..= `max` (the most a pool accepts).
    #[error("{threads} threads: expected 1 ..= {max} (leave the count out to use one per core)")]
    Threads { threads: usize, max: usize },

    /// A backend (CPU or GPU) could not be opened or failed to run a stage.
    #[error("backend `{backend}`: {message}")]
    Backend {
        backend: crate::backend::info::BackendKind,
        message: String,
    },

    /// A backend name that is none of `auto`, `cpu` and `gpu`.
    #[error("backend `{0}`: no such backend; expected cpu, gpu or auto")]
    UnknownBackend(String),

    /// The GPU backend was asked for, but this build of the library has none (it is built
    /// with the cargo feature `gpu`, on by default).
    #[error("backend `gpu`: this build of ulag has no GPU backend; build it with the cargo feature `gpu` (`--features gpu`)")]
    NoGpuBackend,

    /// A file (a configuration file, a run's `run.json`) holds a value that fails its check:
    /// `cause` names the key or list and says why.
    #[error("{}: {cause}", path.display())]
    InFile { path: PathBuf, cause: Box<Error> },

    /// A value in a configuration file has the wrong type; names the file and the key.
    #[error("{}: {key}: {message}", path.display())]
    ConfigFileType {
        path: PathBuf,
        key: String,
        message: String,
    },

    /// `dir`, given as a finished run to replay, is not one: no such directory, or no
    /// `run.json` in it (`why` says which).
    #[error("{}: {why}; replay reads a run directory that `ulag grid` wrote (its run.json and episodes.csv)", dir.display())]
    NotARun { dir: PathBuf, why: String },

    /// The run in `dir` was written by another crate version of ulag (`run`) than this one
    /// (`this`): its episodes cannot be replayed here.
    #[error("{}: the run there was written by ulag {run}, and this is ulag {this}; another version simulates episodes differently, so its rows cannot be replayed here: replay them with the ulag that wrote them", dir.display())]
    ReplayVersion {
        dir: PathBuf,
        run: String,
        this: String,
    },

    /// An episode named for replay not of the form `MODE/SHIFT_CM/LAG_MS/SEED`.
    #[error("episode `{text}`: {why}; expected MODE/SHIFT_CM/LAG_MS/SEED, e.g. uar-pf/8/100/3")]
    EpisodeForm { text: String, why: String },

    /// The run in `dir` holds no episode of the key asked for; `run` lists its grid.
    #[error("{}: the run holds no episode {episode} (it ran {run})", dir.display())]
    NoSuchEpisode {
        dir: PathBuf,
        episode: String,
        run: String,
    },

    /// An episode named for replay matches `count` episodes of the run, one per belt speed
    /// or camera (`axes`); `names` lists the filters that name it.
    #[error("{}: {count} episodes match {episode}, one per {axes} of the run; name it too ({names})", dir.display())]
    AmbiguousEpisode {
        dir: PathBuf,
        episode: String,
        count: usize,
        axes: String,
        names: String,
    },

    /// The filters of a replay select no episode of the run in `dir`; `run` lists its grid.
    #[error("{}: no episode matches {filters} (the run ran {run})", dir.display())]
    NothingSelected {
        dir: PathBuf,
        filters: String,
        run: String,
    },

    /// An episode of a custom mode whose retargeter the replaying model does not hold.
    #[error("{}: episode {episode} ran the custom mode `{mode}`, whose retargeter is not registered here; replay it through the library with a Model that holds it (RunToReplay::model, then Model::with_retargeter(\"{mode}\", …)), or from Python with ulag.replay(…, retargeters={{\"{mode}\": …}})", dir.display())]
    UnregisteredRetargeter {
        dir: PathBuf,
        episode: String,
        mode: String,
    },

    /// The model given to replay a run has another configuration than the run's.
    #[error("{}: the model given has another configuration than the run's; build it from the run's (RunToReplay::model)", dir.display())]
    ReplayConfig { dir: PathBuf },

    /// A replayed episode's row differs from the one its run stored: `columns` names each
    /// column with both values; `note` tells where the run's ulag revision was another.
    #[error("{}: episode {episode} replays differently from its row in episodes.csv ({how}): {columns}{note}", dir.display())]
    ReplayMismatch {
        dir: PathBuf,
        episode: String,
        how: String,
        columns: String,
        note: String,
    },

    /// A replay output directory that exists and is not empty (`path`): replay writes a new
    /// one, whole or not at all.
    #[error("{}: exists and is not an empty directory; replay writes its outputs into a new directory: give another, or remove it", path.display())]
    OutputExists { path: PathBuf },

    /// A Rerun recording was asked of a ulag built without the `rerun` feature.
    #[error("{}: this ulag was built without Rerun recordings; rebuild it with the `rerun` feature (cargo build --release --features rerun, or cargo run --release --features rerun -- …)", path.display())]
    RerunNotBuilt { path: PathBuf },
}

impl Error {
    /// Wrap an `std::io::Error` with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, cause: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            cause,
        }
    }

    /// An encoder (PNG, CSV, JSON, SVG) failed writing `path`.
    pub fn encode(path: impl Into<PathBuf>, e: impl std::fmt::Display) -> Self {
        Error::Encode {
            path: path.into(),
            message: e.to_string(),
        }
    }

    /// `path` could not be read as expected: `message` says where and why.
    pub fn decode(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Decode {
            path: path.into(),
            message: message.into(),
        }
    }

    /// Row `row` (the header is row 1) of the table at `path` cannot be used.
    pub fn table_row(
        path: impl Into<PathBuf>,
        row: usize,
        message: impl std::fmt::Display,
    ) -> Self {
        Error::TableRow {
            path: path.into(),
            row,
            message: message.to_string(),
        }
    }

    /// An out-of-range error for `key`.
    pub fn range(key: &str, value: impl std::fmt::Display, expected: impl Into<String>) -> Self {
        Error::OutOfRange {
            key: key.to_string(),
            value: value.to_string(),
            expected: expected.into(),
        }
    }
}

/// A number as messages write it: its decimal (`2`, `0.0001`, `1.0000000001`), or its
/// exponent form where that decimal is long (`1e-310`, not 310 digits).
pub fn number(v: f64) -> String {
    let decimal = v.to_string();
    if decimal.len() > 24 {
        format!("{v:e}")
    } else {
        decimal
    }
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// A list of a grid that an error is about: the field of that name of
/// [`crate::experiment::grid::GridSpec`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GridField {
    Modes,
    /// Shifts r (cm).
    ShiftsCm,
    /// Lags L (ms).
    LagsMs,
    /// Frame periods P (ms) of the camera.
    PeriodMs,
    /// Latency specs of the camera stream.
    Latencies,
    /// Update policies.
    Updates,
    /// Frame drop probabilities.
    DropProb,
    /// Latency hold probabilities.
    HoldProb,
    /// Conveyor speeds (cm/s).
    SpeedsCmS,
}

impl GridField {
    /// The field's name: `modes`, `shifts_cm`, `lags_ms`, `period_ms`, `latencies`,
    /// `updates`, `drop_prob`, `hold_prob`, `speeds_cm_s`.
    pub fn name(self) -> &'static str {
        match self {
            GridField::Modes => "modes",
            GridField::ShiftsCm => "shifts_cm",
            GridField::LagsMs => "lags_ms",
            GridField::PeriodMs => "period_ms",
            GridField::Latencies => "latencies",
            GridField::Updates => "updates",
            GridField::DropProb => "drop_prob",
            GridField::HoldProb => "hold_prob",
            GridField::SpeedsCmS => "speeds_cm_s",
        }
    }

    /// One value of the list: `mode`, `shift`, `lag`, `period`, `latency`, …
    pub fn noun(self) -> &'static str {
        match self {
            GridField::Modes => "mode",
            GridField::ShiftsCm => "shift",
            GridField::LagsMs => "lag",
            GridField::PeriodMs => "period",
            GridField::Latencies => "latency",
            GridField::Updates => "update policy",
            GridField::DropProb => "drop probability",
            GridField::HoldProb => "hold probability",
            GridField::SpeedsCmS => "speed",
        }
    }

    /// The unit the list's values are whole numbers of: micrometres of shift, microseconds
    /// of lag and of period, micrometres per second of speed (the other lists have none: the
    /// empty string).
    pub fn unit(self) -> &'static str {
        match self {
            GridField::ShiftsCm => "micrometres",
            GridField::SpeedsCmS => "micrometres per second",
            GridField::LagsMs | GridField::PeriodMs => "microseconds",
            _ => "",
        }
    }

    /// The whole units cells are told apart in, as an error about this list says them.
    pub fn whole_rule(self) -> &'static str {
        match self {
            GridField::PeriodMs => "whole µs of frame period",
            GridField::SpeedsCmS => "whole µm/s of conveyor speed",
            _ => "whole µm of shift and µs of lag",
        }
    }
}

/// How many values each list of a grid holds (its size: their product), as an error
/// about its size says them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GridSize {
    pub modes: usize,
    pub shifts: usize,
    pub lags: usize,
    pub periods: usize,
    pub latencies: usize,
    pub updates: usize,
    pub drops: usize,
    pub holds: usize,
    pub speeds: usize,
    pub seeds: u32,
}

impl GridSize {
    /// Episodes of a grid of this size (saturating).
    pub fn episodes(&self) -> u64 {
        [
            self.modes,
            self.shifts,
            self.lags,
            self.periods,
            self.latencies,
            self.updates,
            self.drops,
            self.holds,
            self.speeds,
        ]
        .into_iter()
        .map(|n| n as u64)
        .fold(self.seeds as u64, u64::saturating_mul)
    }
}

/// `5 modes × 6 shifts × 5 lags × 50 seeds`, a camera axis named where it holds other
/// than one value (`× 3 latencies`).
impl std::fmt::Display for GridSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} modes × {} shifts × {} lags",
            self.modes, self.shifts, self.lags
        )?;
        let camera = [
            (self.periods, "periods"),
            (self.latencies, "latencies"),
            (self.updates, "update policies"),
            (self.drops, "drop probabilities"),
            (self.holds, "hold probabilities"),
            (self.speeds, "speeds"),
        ];
        for (n, what) in camera.into_iter().filter(|(n, _)| *n != 1) {
            write!(f, " × {n} {what}")?;
        }
        write!(f, " × {} seeds", self.seeds)
    }
}

impl std::fmt::Display for GridField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

//! Retargeters from outside the crate: `examples/custom_retargeter.rs` runs and writes its
//! custom mode under its name everywhere; a custom mode gets exactly the guard, two-stage
//! decision and batched stages of a built-in one; names are validated; custom runs resume
//! and merge through the library, and the CLI reads them but refuses to resume them.
// Without the `cli` feature the tests that run the binary, and their helpers, are left out.
#![cfg_attr(not(feature = "cli"), allow(unused))]

use std::path::Path;
use std::process::Output;
use std::sync::Mutex;

use ulag::backend::CpuBackend;
use ulag::experiment::grid::{merge, run_grid, GridOptions, GridSpec, Shard};
use ulag::retarget::{
    IcpRetarget, Margins, Mode, Nearest, Needs, NoRetarget, RetargetInput, RetargetOutput,
    Retargeter, UarPf,
};
use ulag::{run_batch, run_episode, Config, EpisodeRecord, EpisodeSpec, Error, Model, RunOptions};

#[allow(dead_code)]
#[path = "../examples/custom_retargeter.rs"]
mod example;

#[cfg(feature = "cli")]
#[path = "common/cli.rs"]
mod cli_run;
#[cfg(feature = "cli")]
use cli_run::ulag;

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn spec(mode: Mode, shift_cm: f64, lag_ms: f64, seed: u32) -> EpisodeSpec {
    EpisodeSpec::new(mode, shift_cm, lag_ms, 0, seed)
}

/// The error running `spec` must end with.
fn episode_error(model: &Model, spec: EpisodeSpec) -> Error {
    match run_episode(model, spec, &RunOptions::default()) {
        Ok(_) => panic!("the episode ran"),
        Err(e) => e,
    }
}

/// A record with the measured column zeroed and the mode replaced, for comparing results.
fn result_as(r: &EpisodeRecord, mode: &Mode) -> EpisodeRecord {
    let mut r = r.clone();
    r.retarget_compute_ms = 0.0;
    r.mode = mode.clone();
    r
}

fn deterministic(rows: &[EpisodeRecord]) -> Vec<EpisodeRecord> {
    rows.iter().map(|r| result_as(r, &r.mode)).collect()
}

#[test]
fn the_example_runs_nearest_hover_beside_nearest_and_uar_pf_under_its_name() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("run");
    let (run, summary) = example::run(&dir).unwrap();
    assert_eq!((run.rows.len(), run.ran_now), (270, 270));
    let csv = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    for m in ["nearest,", "nearest-hover,", "uar-pf,"] {
        assert_eq!(csv.lines().filter(|l| l.starts_with(m)).count(), 90, "{m}");
    }
    let modes: Vec<&str> = summary.overall.iter().map(|r| r.mode.name()).collect();
    assert_eq!(modes, ["nearest", "uar-pf", "nearest-hover"]);
    let table = ulag::experiment::report::overall_table(&summary);
    let line = table
        .lines()
        .find(|l| l.starts_with("nearest-hover "))
        .unwrap();
    assert!(line.split_whitespace().nth(1) == Some("90"), "{table}");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(
        info["grid"]["modes"],
        serde_json::json!(["nearest", "nearest-hover", "uar-pf"])
    );
    let md = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(
        md.contains("## nearest-hover: success rate by cell"),
        "{md}"
    );
    assert!(md.contains("### uar-pf vs nearest-hover"), "{md}");
    let mut written = vec!["summary.csv", "paired.csv"];
    if cfg!(feature = "figures") {
        written.push("figures/fig2_success_heatmap.svg");
    }
    for f in written {
        let body = std::fs::read_to_string(dir.join(f)).unwrap();
        assert!(body.contains("nearest-hover"), "{f} lacks the custom mode");
    }
    // Paired design: the custom mode's seed k is the same episode as nearest's.
    let of = |m: &'static str| run.rows.iter().filter(move |r| r.mode.name() == m);
    for (a, b) in of("nearest").zip(of("nearest-hover")) {
        assert_eq!(
            (a.shift_cm, a.lag_ms, a.seed, a.cube_x0_m, a.shift_dir_rad),
            (b.shift_cm, b.lag_ms, b.seed, b.cube_x0_m, b.shift_dir_rad)
        );
    }
    // Running the example again (once this run's lock is released) finds the run complete
    // and changes nothing.
    let rows = run.rows.clone();
    drop(run);
    let (again, _) = example::run(&dir).unwrap();
    assert!(again.was_complete && again.ran_now == 0);
    assert_eq!(deterministic(&again.rows), deterministic(&rows));
}

#[test]
fn nearest_hover_aims_its_pre_grasp_one_centimetre_above_nearests() {
    let model = example::model().unwrap();
    let hover = model.mode(example::MODE).unwrap();
    let mut compared = 0;
    for seed in 0..8 {
        let report = |mode: &Mode| {
            run_episode(
                &model,
                spec(mode.clone(), 4.0, 200.0, seed),
                &RunOptions::default(),
            )
            .unwrap()
            .retarget
            .and_then(|r| r.goals_after.zip(r.margins))
        };
        let (Some((gn, mn)), Some((gh, mh))) = (report(&Mode::Nearest), report(&hover)) else {
            continue;
        };
        compared += 1;
        assert!((gh.pre[2] - gn.pre[2] - 0.01).abs() < 1e-12, "seed {seed}");
        assert_eq!((gh.grasp, gh.post), (gn.grasp, gn.post), "seed {seed}");
        assert!((mh.hover - mn.hover - 0.01).abs() < 1e-15, "seed {seed}");
        assert_eq!(
            (mh.approach, mh.lift),
            (mn.approach, mn.lift),
            "seed {seed}"
        );
    }
    assert!(compared >= 4, "only {compared} episodes retargeted");
}

#[test]
fn a_custom_mode_running_a_builtin_retargeter_reproduces_it_row_for_row() {
    let model = Model::new(Config::default())
        .unwrap()
        .with_retargeter("my-none", NoRetarget)
        .unwrap()
        .with_retargeter("my-nearest", Nearest)
        .unwrap()
        .with_retargeter("my-icp", IcpRetarget)
        .unwrap()
        .with_retargeter("my-uar-pf", UarPf)
        .unwrap();
    let pairs = [
        (Mode::None, "my-none"),
        (Mode::Nearest, "my-nearest"),
        (Mode::Icp, "my-icp"),
        (Mode::UarPf, "my-uar-pf"),
    ];
    let mut modes: Vec<Mode> = pairs.iter().map(|p| p.0.clone()).collect();
    modes.extend(pairs.iter().map(|p| model.mode(p.1).unwrap()));
    let grid = GridSpec {
        modes,
        shifts_cm: vec![0.0, 4.0, 8.0, 10.0],
        lags_ms: vec![0.0, 200.0, 400.0],
        seeds: 8,
        seed_base: 0,
        ..GridSpec::paper()
    };
    // One batch holding built-in and custom modes side by side.
    let (out, _) = run_batch(
        &model,
        &CpuBackend,
        &grid.plan(None).unwrap(),
        &RunOptions::default(),
    )
    .unwrap();
    let rows: Vec<EpisodeRecord> = out.into_iter().map(|o| o.record).collect();
    let half = rows.len() / 2;
    let (builtin, custom) = rows.split_at(half);
    for (b, c) in builtin.iter().zip(custom) {
        assert_eq!(result_as(c, &b.mode), result_as(b, &b.mode), "{}", c.mode);
    }
    assert!(custom.iter().any(|r| r.icp_fitness.is_some()));
    assert!(custom.iter().any(|r| r.pf_ess.is_some()));
    assert!(custom.iter().any(|r| r.two_stage));
    assert!(custom.iter().any(|r| r.guard_rejected));
}

/// What a [`Probe`] was given at one update.
struct Seen {
    icp: bool,
    belief: bool,
    nominal: Margins,
    trusted: [f64; 3],
    current_pre: [f64; 3],
    /// A valid fresh proxy, and non-empty fresh and stale clouds.
    clouds: bool,
}

/// A retargeter that keeps what it was given and answers as `nearest` does.
struct Probe {
    needs: Needs,
    seen: Mutex<Vec<Seen>>,
}

impl Retargeter for Probe {
    fn needs(&self) -> Needs {
        self.needs
    }
    fn retarget(&self, cfg: &Config, input: &RetargetInput<'_>) -> Option<RetargetOutput> {
        self.seen.lock().unwrap().push(Seen {
            icp: input.icp.is_some(),
            belief: input.belief.is_some(),
            nominal: input.nominal,
            trusted: input.trusted.center,
            current_pre: input.current.pre,
            clouds: input.fresh.proxy.valid
                && !input.fresh.cloud.is_empty()
                && !input.stale.cloud.is_empty(),
        });
        Nearest.retarget(cfg, input)
    }
}

#[test]
fn a_custom_retargeter_receives_what_it_declares_it_needs() {
    let cfg = Config::default();
    for (icp, pf) in [(false, false), (true, false), (false, true)] {
        let probe = Probe {
            needs: Needs {
                retargets: true,
                approach_captures: pf,
                icp_registration: icp,
                pf_belief: pf,
                pf_velocity: false,
            },
            seen: Mutex::new(Vec::new()),
        };
        let probe = std::sync::Arc::new(probe);
        let mut model = Model::new(cfg.clone()).unwrap();
        let mode = model.retargeters.add("probe", probe.clone()).unwrap();
        let specs: Vec<EpisodeSpec> = (0..6).map(|k| spec(mode.clone(), 4.0, 100.0, k)).collect();
        let (out, _) = run_batch(&model, &CpuBackend, &specs, &RunOptions::default()).unwrap();
        let seen = probe.seen.lock().unwrap();
        assert!(seen.len() >= 4, "{} updates", seen.len());
        for Seen {
            icp: got_icp,
            belief: got_pf,
            nominal,
            trusted,
            current_pre,
            clouds,
        } in seen.iter()
        {
            assert_eq!((*got_icp, *got_pf), (icp, pf));
            assert_eq!(*nominal, Margins::nominal(&cfg));
            assert!(*clouds && trusted.iter().all(|v| v.is_finite()));
            // The goals in force were planned from the trusted estimate.
            let planned = trusted[2] + cfg.scene.cube_edge_m / 2.0 + cfg.offsets.hover_m;
            assert!((current_pre[2] - planned).abs() < 1e-9 && current_pre[0] == trusted[0]);
        }
        let with_goals = out
            .iter()
            .filter(|o| o.retarget.as_ref().is_some_and(|r| r.goals_after.is_some()));
        assert_eq!(with_goals.count(), seen.len());
    }
}

/// A retargeter whose goals hold a NaN.
struct NanGoals;

impl Retargeter for NanGoals {
    fn needs(&self) -> Needs {
        Nearest.needs()
    }
    fn retarget(&self, cfg: &Config, input: &RetargetInput<'_>) -> Option<RetargetOutput> {
        let mut out = Nearest.retarget(cfg, input)?;
        out.goals.pre[2] = f64::NAN;
        Some(out)
    }
}

#[test]
fn unusable_goals_end_the_run_with_an_error_naming_the_mode_and_episode() {
    let model = Model::new(Config::default())
        .unwrap()
        .with_retargeter("nan-goals", NanGoals)
        .unwrap();
    let mode = model.mode("nan-goals").unwrap();
    let e = episode_error(&model, spec(mode, 4.0, 0.0, 2));
    assert!(matches!(e, Error::BadGoals { .. }), "{e}");
    let msg = e.to_string();
    for needle in [
        "mode `nan-goals`",
        "shift_cm=4",
        "seed=2",
        "goals.pre",
        "NaN",
    ] {
        assert!(msg.contains(needle), "lacks {needle:?}: {msg}");
    }
}

#[test]
fn custom_mode_names_are_checked_with_a_message_that_says_why() {
    let long = "m".repeat(65);
    let cases: [(&str, &str); 9] = [
        ("", "it is empty"),
        ("my mode", "whitespace"),
        ("a,b", "`,`"),
        ("tab\tname", "whitespace"),
        ("nearest", "built-in mode `nearest`"),
        ("UAR-PF", "built-in mode `uar-pf`"),
        ("-x", "does not start with a letter or a digit"),
        ("café", "`é`"),
        (&long, "more than 64"),
    ];
    for (name, why) in cases {
        let e = Mode::custom(name).unwrap_err();
        assert!(matches!(e, Error::BadModeName { .. }), "{name:?}: {e}");
        assert!(e.to_string().contains(why), "{name:?}: {e}");
        let e = Model::new(Config::default())
            .unwrap()
            .with_retargeter(name, Nearest)
            .unwrap_err();
        assert!(e.to_string().contains(why), "{name:?}: {e}");
    }
    for ok in ["nearest-hover", "my_mode.v2", "9lives", "Nearest2"] {
        assert_eq!(Mode::custom(ok).unwrap().name(), ok);
    }
    // Unique within a model and within a grid.
    let model = example::model().unwrap();
    let e = model
        .clone()
        .with_retargeter(example::MODE, Nearest)
        .unwrap_err();
    assert!(matches!(e, Error::DuplicateMode(_)), "{e}");
    let hover = model.mode(example::MODE).unwrap();
    let mut grid = example::grid(&model).unwrap();
    grid.modes.push(hover);
    let e = grid.check().unwrap_err().to_string();
    assert!(e.contains("nearest-hover is given twice"), "{e}");
    // The CLI reads built-in names only.
    assert!(matches!(
        "nearest-hover".parse::<Mode>(),
        Err(Error::UnknownMode(_))
    ));
}

#[test]
fn a_custom_mode_without_its_retargeter_is_refused_before_anything_runs() {
    let t = tempfile::tempdir().unwrap();
    let bare = Model::new(Config::default()).unwrap();
    let stranger = Mode::custom("stranger").unwrap();
    assert!(matches!(bare.mode("stranger"), Err(Error::NoRetargeter(_))));
    let e = episode_error(&bare, spec(stranger.clone(), 2.0, 0.0, 0));
    assert!(matches!(e, Error::NoRetargeter(_)), "{e}");
    assert!(e.to_string().contains("Model::with_retargeter"), "{e}");
    let grid = GridSpec {
        modes: vec![Mode::Nearest, stranger],
        ..GridSpec::paper()
    };
    let out = t.path().join("never");
    let e = run_grid(
        &bare,
        &CpuBackend,
        &grid,
        &GridOptions::new(&out, &CpuBackend),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("mode `stranger` has no retargeter"),
        "{e}"
    );
    assert!(!out.exists(), "a refused grid created its directory");
}

/// The small custom grid of the resume and merge test, run into `dir` (one shard or all).
fn small_run(model: &Model, dir: &Path, shard: Option<Shard>, resume: bool) -> Vec<EpisodeRecord> {
    let grid = GridSpec {
        shifts_cm: vec![0.0, 6.0],
        lags_ms: vec![0.0, 200.0],
        seeds: 4,
        ..example::grid(model).unwrap()
    };
    let mut opts = GridOptions::new(dir, &CpuBackend);
    opts.shard = shard;
    opts.resume = resume;
    let run = run_grid(model, &CpuBackend, &grid, &opts).unwrap();
    ulag::experiment::outputs::write_report(&run.dir, &run.rows).unwrap();
    run.rows
}

#[cfg(feature = "cli")]
#[test]
fn custom_runs_resume_and_merge_through_the_library_and_the_cli_reads_but_never_resumes_them() {
    let t = tempfile::tempdir().unwrap();
    let model = example::model().unwrap();
    let whole = t.path().join("whole");
    let all = small_run(&model, &whole, None, false);
    assert_eq!(all.len(), 48);
    // Interrupted after 10 rows: the library resumes it to the same rows.
    let cut = t.path().join("cut");
    std::fs::create_dir(&cut).unwrap();
    let csv = std::fs::read_to_string(whole.join("episodes.csv")).unwrap();
    let head: Vec<&str> = csv.lines().take(11).collect();
    std::fs::write(cut.join("episodes.csv"), head.join("\n") + "\n").unwrap();
    let mut info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(whole.join("run.json")).unwrap()).unwrap();
    info["status"] = "running".into();
    std::fs::write(cut.join("run.json"), info.to_string()).unwrap();
    let o = ulag(&["grid", "--resume", cut.to_str().unwrap(), "--quiet"]);
    let msg = text(&o);
    assert!(!o.status.success(), "{msg}");
    for needle in [
        "custom modes (nearest-hover)",
        "cannot rebuild",
        "through the library",
    ] {
        assert!(msg.contains(needle), "lacks {needle:?}: {msg}");
    }
    assert_eq!(
        deterministic(&small_run(&model, &cut, None, true)),
        deterministic(&all)
    );
    // Two shards, merged by the library and by the CLI, hold the whole run.
    let shard = |k: u32| {
        let d = t.path().join(format!("shard{k}"));
        small_run(&model, &d, Some(Shard { index: k, count: 2 }), false);
        d
    };
    let shards = vec![shard(0), shard(1)];
    let merged = merge(&shards, &t.path().join("merged")).unwrap();
    assert_eq!(deterministic(&merged.rows), deterministic(&all));
    let cli_merged = t.path().join("cli-merged");
    let args = [
        "merge",
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
        "--out",
        cli_merged.to_str().unwrap(),
    ];
    let o = ulag(&args);
    assert!(
        o.status.success() && text(&o).contains("nearest-hover"),
        "{}",
        text(&o)
    );
    let o = ulag(&[
        "compare",
        whole.to_str().unwrap(),
        cli_merged.to_str().unwrap(),
    ]);
    assert!(
        o.status.success() && text(&o).contains("the runs agree"),
        "{}",
        text(&o)
    );
    let o = ulag(&["report", cut.to_str().unwrap()]);
    assert!(
        o.status.success() && text(&o).contains("nearest-hover"),
        "{}",
        text(&o)
    );
    // The CLI runs built-in modes only, and says where a custom one runs.
    for args in [
        &["grid", "--modes", "nearest,nearest-hover", "--quiet"][..],
        &["episode", "--mode", "nearest-hover"][..],
    ] {
        let o = ulag(args);
        let msg = text(&o);
        assert!(!o.status.success(), "{args:?}: {msg}");
        assert!(
            msg.contains("unknown mode `nearest-hover`") && msg.contains("through the library"),
            "{args:?}: {msg}"
        );
    }
}

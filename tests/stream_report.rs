//! The report of a small stream grid run through the pipeline (two modes × two latency specs
//! × both update policies, 5 seeds): its summaries group by every camera axis, its pairs by
//! every axis and the seed, its frame statistics reach the summaries, and the stream figures
//! are drawn.

use ulag::backend::CpuBackend;
use ulag::experiment::outputs::{self, Figures};
use ulag::experiment::report::{self, Scope};
use ulag::pipeline::Model;
use ulag::sim::stream::{LatencySpec, StreamParams, UpdatePolicy};
use ulag::{run_batch, Config, EpisodeRecord, EpisodeSpec, Mode, RunOptions};

const SPECS: [&str; 2] = ["fixed:66", "lognormal:100:0.5"];
const SEEDS: u32 = 5;

/// The rows of the grid, in grid order (mode, policy, spec, seed).
fn stream_rows() -> Vec<EpisodeRecord> {
    let mut specs = Vec::new();
    for mode in [Mode::Nearest, Mode::UarPf] {
        for updates in UpdatePolicy::ALL {
            for latency in SPECS {
                let stream = StreamParams {
                    period_ms: 33.3,
                    latency: LatencySpec::parse(latency).unwrap(),
                    drop_prob: 0.02,
                    hold_prob: 0.0,
                    updates,
                };
                for seed in 0..SEEDS {
                    let spec = EpisodeSpec::new(mode.clone(), 6.0, 0.0, 0, seed);
                    specs.push(spec.with_stream(stream.clone()));
                }
            }
        }
    }
    let model = Model::new(Config::default()).unwrap();
    let (out, _) = run_batch(&model, &CpuBackend, &specs, &RunOptions::default()).unwrap();
    out.into_iter().map(|o| o.record).collect()
}

#[test]
fn a_stream_grids_report_covers_every_camera_axis() {
    let rows = stream_rows();
    let t = tempfile::tempdir().unwrap();
    let r = outputs::write_report(t.path(), &rows).unwrap();
    let s = &r.summary;
    assert!(s.axes.stream && s.axes.updates && s.axes.latency && !s.axes.period_ms);
    let specs: Vec<&str> = s.delays.iter().map(|d| d.latency_cell()).collect();
    assert_eq!(specs, SPECS);
    // 2 modes × 2 policies × 2 specs × 1 shift cells of 5 seeds; a mode overall per policy.
    assert_eq!(s.cells.len(), 8);
    assert!(s.cells.iter().all(|c| c.n == SEEDS as u64));
    assert_eq!(s.overall.len(), 4);
    for o in &s.overall {
        // The pipeline's frame statistics reach the summaries: a frame's age is at least its
        // drawn latency (66 ms or a log-normal draw), and every episode took an update or none.
        assert!(o.frame_age_mean_ms > 30.0, "{o:?}");
        assert!(o.updates_applied_mean >= 0.0);
        if o.camera.updates == UpdatePolicy::Once {
            assert!(o.updates_applied_mean <= 1.0, "{o:?}");
        }
    }
    // uar-pf against nearest, per policy overall and per (policy, spec) cell, each pair one
    // seed of one camera and spec; Holm never lowers a p-value.
    let overall = s
        .paired
        .iter()
        .filter(|p| p.scope == Scope::Overall)
        .count();
    assert_eq!(overall, 2);
    assert_eq!(s.paired.len(), 2 + 4);
    for p in &s.paired {
        let per = if p.scope == Scope::Overall { 2 } else { 1 };
        assert_eq!(p.pairs, per * SEEDS as u64, "{p:?}");
        assert!(p.p_holm >= p.p_value && p.p_holm <= 1.0);
    }
    let csv = std::fs::read_to_string(t.path().join("summary.csv")).unwrap();
    assert!(csv.starts_with("scope,mode,shift_cm,lag_ms,latency,period_ms,updates,"));
    let md = std::fs::read_to_string(t.path().join("summary.md")).unwrap();
    assert!(md.contains("## uar-pf (updates = every-frame): success rate by cell"));
    assert!(report::overall_table(s).starts_with("mode      updates "));
    let figs = t.path().join(outputs::FIGURES_DIR);
    if r.figures == Figures::Drawn {
        for f in outputs::FIGURE_FILES
            .iter()
            .chain(&outputs::STREAM_FIGURE_FILES)
        {
            assert!(figs.join(f).is_file(), "{f}");
        }
    }
}

//! `cargo bench`: wall time of single episodes and batch throughput on the CPU backend.
//! The same measurement as `ulag bench`, with its defaults.

fn main() {
    let model = ulag::Model::new(ulag::Config::default()).expect("default config");
    for mode in ulag::Mode::ALL {
        let r = ulag::bench::bench_episodes(
            &model,
            &ulag::backend::CpuBackend,
            mode,
            6.0,
            200.0,
            50,
            5,
        )
        .expect("bench");
        println!(
            "{:<8} one episode {:.3} ms (median) | batch of {} {:.0} episodes/s | {:.0} cube points per capture",
            mode, r.single_episode_ms_median, r.episodes, r.batch_episodes_per_s, r.mean_cube_points
        );
    }
}

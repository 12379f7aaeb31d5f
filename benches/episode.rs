//! `cargo bench`: wall time of single episodes and batch throughput on the CPU backend (as
//! `ulag bench`), then, per backend (the GPU backend where wgpu finds an adapter) and at 1k,
//! 10k and 100k environments, kernel throughput (as `ulag bench kernels`) and grid
//! episodes per second (as `ulag bench grid`).

fn main() {
    let model = ulag::Model::new(ulag::Config::default()).expect("default config");
    for mode in ulag::Mode::PAPER {
        let cell = ulag::experiment::bench::EpisodeBench {
            mode: mode.clone(),
            shift_cm: 6.0,
            lag_ms: 200.0,
            seeds: 50,
            reps: 5,
        };
        let r = ulag::experiment::bench::bench_episodes(&model, &ulag::backend::CpuBackend, &cell)
            .expect("bench");
        println!(
            "{:<8} one episode {:.3} ms (median) | batch of {} {:.0} episodes/s | {:.0} cube points per capture",
            mode, r.single_episode_ms_median, r.episodes, r.batch_episodes_per_s, r.mean_cube_points
        );
    }
    let mut backends: Vec<Box<dyn ulag::backend::Backend>> =
        vec![Box::new(ulag::backend::CpuBackend)];
    #[cfg(feature = "gpu")]
    match ulag::backend::GpuBackend::new().expect("opening the GPU backend") {
        Some(g) => backends.push(Box::new(g)),
        None => println!("no wgpu adapter: the CPU backend only"),
    }
    #[cfg(not(feature = "gpu"))]
    println!("a build without the GPU backend: the CPU backend only");
    for b in &backends {
        let b = b.as_ref();
        for envs in [1_000, 10_000, 100_000] {
            let r =
                ulag::experiment::bench::bench_kernels(&model, b, envs, 3).expect("kernel bench");
            println!(
                "{:>6} envs: {:.3e} rays/s, {:.3e} particle updates/s, {:.3e} correspondences/s | {}",
                envs, r.rays_per_s, r.particles_per_s, r.correspondences_per_s, r.backend
            );
            let g = ulag::experiment::bench::bench_grid(&model, b, envs, 1).expect("grid bench");
            println!(
                "{:>6} envs: grid {} episodes in {:.2} s, {:.0} episodes/s | {}",
                envs,
                g.episodes,
                g.wall_s,
                g.episodes_per_s,
                b.info()
            );
        }
    }
}

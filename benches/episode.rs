//! `cargo bench`: wall time of single episodes and batch throughput on the CPU backend (as
//! `ulag bench`), then kernel throughput per backend at 1k and 10k environments (as
//! `ulag bench kernels`; the GPU backend where wgpu finds an adapter).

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
    let gpu = ulag::backend::GpuBackend::new().expect("opening the GPU backend");
    let mut backends: Vec<&dyn ulag::backend::Backend> = vec![&ulag::backend::CpuBackend];
    if let Some(g) = &gpu {
        backends.push(g);
    }
    for b in backends {
        for envs in [1_000, 10_000] {
            let r = ulag::bench::bench_kernels(&model, b, envs, 3).expect("kernel bench");
            println!(
                "{:>6} envs: {:.3e} rays/s, {:.3e} particle updates/s, {:.3e} correspondences/s | {}",
                envs, r.rays_per_s, r.particles_per_s, r.correspondences_per_s, r.backend
            );
        }
    }
}

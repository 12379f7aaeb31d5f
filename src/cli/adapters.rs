//! `ulag adapters`: the wgpu adapters this machine offers.

use anyhow::Result;

pub fn run() -> Result<()> {
    // The same quiet compute-only instance the GPU backend probes with.
    let instance = ulag::backend::compute_instance();
    let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
    if adapters.is_empty() {
        println!("no wgpu adapter found");
    }
    for a in adapters {
        let i = a.get_info();
        println!(
            "{} | backend {:?} | type {:?} | driver {} {}",
            i.name, i.backend, i.device_type, i.driver, i.driver_info
        );
    }
    Ok(())
}

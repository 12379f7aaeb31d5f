//! `ulag adapters`: the wgpu adapters this machine offers.

use anyhow::Result;

pub fn run() -> Result<()> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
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

//! Opening a backend by name, and the thread pool the batched stages run on: the choices
//! `ulag --backend`, `--threads` and the Python package offer, made in one place.

use super::{Backend, CpuBackend, GpuBackend};
use crate::error::{Error, Result};

/// Which backend runs the batched stages (also the values of `ulag --backend`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendChoice {
    /// A hardware GPU when wgpu finds one, else the CPU (a software adapter such as Mesa's
    /// lavapipe only when `gpu` is asked for).
    Auto,
    Cpu,
    Gpu,
}

impl std::str::FromStr for BackendChoice {
    type Err = Error;

    /// `auto`, `cpu` or `gpu`.
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(Self::Auto),
            "cpu" => Ok(Self::Cpu),
            "gpu" => Ok(Self::Gpu),
            other => Err(Error::Backend {
                backend: other.to_string(),
                message: "no such backend; expected cpu, gpu or auto".into(),
            }),
        }
    }
}

/// An opened backend, its name (`cpu` or `gpu`) and the adapter it runs on.
pub struct OpenBackend {
    pub backend: Box<dyn Backend>,
    pub name: String,
    pub adapter: String,
    /// Why `auto` chose what it did, where that may surprise (a software adapter passed over).
    pub note: Option<String>,
}

impl OpenBackend {
    fn cpu(note: Option<String>) -> Self {
        Self {
            backend: Box::new(CpuBackend),
            name: "cpu".into(),
            adapter: "cpu (rayon)".into(),
            note,
        }
    }

    fn gpu(g: GpuBackend) -> Self {
        let adapter = g.adapter().to_string();
        Self {
            backend: Box::new(g),
            name: "gpu".into(),
            adapter,
            note: None,
        }
    }
}

/// Open the backend `choice` asks for (see [`BackendChoice`]).
pub fn open_backend(choice: BackendChoice) -> Result<OpenBackend> {
    match choice {
        BackendChoice::Cpu => Ok(OpenBackend::cpu(None)),
        BackendChoice::Gpu => match GpuBackend::new()? {
            Some(g) => Ok(OpenBackend::gpu(g)),
            None => Err(Error::Backend {
                backend: "gpu".into(),
                message: "no wgpu adapter found (WGPU_BACKEND and WGPU_ADAPTER_NAME are honoured); install a GPU driver or Mesa's lavapipe (mesa-vulkan-drivers), or use the cpu backend".into(),
            }),
        },
        BackendChoice::Auto => match GpuBackend::new()? {
            Some(g) if g.adapter().device_type != "Cpu" => Ok(OpenBackend::gpu(g)),
            Some(g) => Ok(OpenBackend::cpu(Some(format!(
                "auto: only the software adapter {} was found; using the CPU backend (the gpu backend uses it)",
                g.adapter()
            )))),
            None => Ok(OpenBackend::cpu(None)),
        },
    }
}

/// The most threads [`thread_pool`] accepts.
pub const MAX_THREADS: usize = 1024;

/// A rayon pool of `threads` (1 ..= [`MAX_THREADS`]; `None`: one per core).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    if let Some(n) = threads.filter(|n| !(1..=MAX_THREADS).contains(n)) {
        return Err(Error::Threads(n));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| Error::Backend {
            backend: "cpu".into(),
            message: format!("could not start a pool of threads: {e}"),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choices_parse_and_bad_ones_are_named() {
        assert_eq!("gpu".parse::<BackendChoice>().unwrap(), BackendChoice::Gpu);
        assert_eq!(
            "auto".parse::<BackendChoice>().unwrap(),
            BackendChoice::Auto
        );
        let e = "cuda".parse::<BackendChoice>().unwrap_err().to_string();
        assert!(
            e.contains("`cuda`") && e.contains("expected cpu, gpu or auto"),
            "{e}"
        );
        let cpu = open_backend(BackendChoice::Cpu).unwrap();
        assert_eq!((cpu.name.as_str(), cpu.note), ("cpu", None));
    }

    #[test]
    fn thread_counts_outside_the_range_are_refused() {
        for n in [0, MAX_THREADS + 1] {
            let e = thread_pool(Some(n)).unwrap_err().to_string();
            assert!(
                e.contains(&format!("{n}")) && e.contains("1 ..= 1024"),
                "{e}"
            );
        }
        assert_eq!(thread_pool(Some(2)).unwrap().current_num_threads(), 2);
    }
}

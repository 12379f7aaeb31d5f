//! Opening a backend by choice, listing the wgpu adapters, and the thread pool the batched
//! stages run on: the choices `ulag --backend`, `--threads` and the Python package offer,
//! made in one place. Without the `gpu` feature, `auto` is the CPU and `gpu` an error that
//! says so.

use super::{AdapterDescription, Backend, BackendKind, CpuBackend};
use crate::error::{Error, Result};

/// Which backend runs the batched stages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackendChoice {
    /// A hardware GPU when wgpu finds one, else the CPU (a software adapter such as Mesa's
    /// lavapipe only when `gpu` is asked for).
    Auto,
    /// The CPU backend.
    Cpu,
    /// The GPU backend on the first adapter wgpu offers, software ones included.
    Gpu,
}

impl BackendChoice {
    /// Every choice, in the order they are offered.
    pub const ALL: [Self; 3] = [Self::Auto, Self::Cpu, Self::Gpu];

    /// `auto`, `cpu` or `gpu`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Cpu => "cpu",
            Self::Gpu => "gpu",
        }
    }
}

impl std::fmt::Display for BackendChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for BackendChoice {
    type Err = Error;

    /// `auto`, `cpu` or `gpu` (as [`BackendChoice::name`] gives them).
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| Error::UnknownBackend(s.to_string()))
    }
}

/// An opened backend (its [`Backend::info`] says which and on what).
pub struct OpenBackend {
    pub backend: Box<dyn Backend>,
    /// Why `auto` chose what it did, where that may surprise (a software adapter passed over).
    pub note: Option<String>,
}

impl OpenBackend {
    fn cpu(note: Option<String>) -> Self {
        Self {
            backend: Box::new(CpuBackend),
            note,
        }
    }
}

/// Open the backend `choice` asks for (see [`BackendChoice`]).
pub fn open_backend(choice: BackendChoice) -> Result<OpenBackend> {
    match choice {
        BackendChoice::Cpu => Ok(OpenBackend::cpu(None)),
        BackendChoice::Gpu => open_gpu(),
        BackendChoice::Auto => open_auto(),
    }
}

#[cfg(feature = "gpu")]
fn open_gpu() -> Result<OpenBackend> {
    match super::GpuBackend::new()? {
        Some(g) => Ok(OpenBackend {
            backend: Box::new(g),
            note: None,
        }),
        None => Err(Error::Backend {
            backend: BackendKind::Gpu,
            message: "no wgpu adapter found (WGPU_BACKEND and WGPU_ADAPTER_NAME are honoured); install a GPU driver or Mesa's lavapipe (mesa-vulkan-drivers), or use the cpu backend".into(),
        }),
    }
}

#[cfg(not(feature = "gpu"))]
fn open_gpu() -> Result<OpenBackend> {
    Err(Error::NoGpuBackend)
}

#[cfg(feature = "gpu")]
fn open_auto() -> Result<OpenBackend> {
    Ok(match super::GpuBackend::new()? {
        Some(g) if g.adapter().device_type != super::DeviceType::Cpu => OpenBackend {
            backend: Box::new(g),
            note: None,
        },
        Some(g) => OpenBackend::cpu(Some(format!(
            "auto: only the software adapter {} was found; using the CPU backend (the gpu backend uses it)",
            g.adapter()
        ))),
        None => OpenBackend::cpu(None),
    })
}

#[cfg(not(feature = "gpu"))]
fn open_auto() -> Result<OpenBackend> {
    Ok(OpenBackend::cpu(None))
}

/// The wgpu adapters this machine offers (honouring `WGPU_BACKEND`), in wgpu's order; probed
/// as the GPU backend probes (quietly). [`Error::NoGpuBackend`] without the `gpu` feature.
pub fn adapters() -> Result<Vec<AdapterDescription>> {
    #[cfg(feature = "gpu")]
    return super::gpu::adapters();
    #[cfg(not(feature = "gpu"))]
    return Err(Error::NoGpuBackend);
}

/// The most threads [`thread_pool`] accepts.
pub const MAX_THREADS: usize = 1024;

/// The cores this process may run on (its CPU affinity and cgroup quota; 1 if unknown).
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// A rayon pool of `threads` (1 ..= [`MAX_THREADS`]; `None`: one per core), capped at
/// [`cores`]: results do not depend on the count, and threads beyond the cores only contend
/// (1,024 threads on 2 cores ran 40 episodes about 200× slower than 2 threads).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    if let Some(n) = threads.filter(|n| !(1..=MAX_THREADS).contains(n)) {
        return Err(Error::Threads {
            threads: n,
            max: MAX_THREADS,
        });
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.map_or(cores(), |n| n.min(cores())))
        .build()
        .map_err(|e| Error::Backend {
            backend: BackendKind::Cpu,
            message: format!("could not start a pool of threads: {e}"),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pools_hold_at_most_one_thread_per_core() {
        let cores = cores();
        assert_eq!(thread_pool(None).unwrap().current_num_threads(), cores);
        assert_eq!(thread_pool(Some(1)).unwrap().current_num_threads(), 1);
        let most = thread_pool(Some(MAX_THREADS)).unwrap();
        assert_eq!(most.current_num_threads(), cores);
        assert!(matches!(
            thread_pool(Some(MAX_THREADS + 1)),
            Err(Error::Threads { .. })
        ));
    }

    #[test]
    fn choices_parse_and_bad_ones_are_named() {
        for c in BackendChoice::ALL {
            assert_eq!(c.to_string().parse::<BackendChoice>().unwrap(), c);
        }
        assert_eq!("gpu".parse::<BackendChoice>().unwrap(), BackendChoice::Gpu);
        let e = "cuda".parse::<BackendChoice>().unwrap_err();
        assert!(
            matches!(&e, Error::UnknownBackend(n) if n == "cuda"),
            "{e:?}"
        );
        let e = e.to_string();
        assert!(
            e.contains("`cuda`") && e.contains("expected cpu, gpu or auto"),
            "{e}"
        );
        let cpu = open_backend(BackendChoice::Cpu).unwrap();
        assert_eq!(
            (cpu.backend.info().kind, cpu.note),
            (BackendKind::Cpu, None)
        );
    }

    /// A build without the `gpu` feature runs `auto` on the CPU and says how to get `gpu`.
    #[cfg(not(feature = "gpu"))]
    #[test]
    fn without_the_gpu_feature_auto_is_the_cpu_and_gpu_says_how_to_build_it() {
        let auto = open_backend(BackendChoice::Auto).unwrap();
        assert_eq!(
            (auto.backend.info().kind, auto.note),
            (BackendKind::Cpu, None)
        );
        for e in [
            open_backend(BackendChoice::Gpu).err().unwrap(),
            adapters().unwrap_err(),
        ] {
            assert!(matches!(e, Error::NoGpuBackend), "{e:?}");
            let e = e.to_string();
            assert!(
                e.contains("no GPU backend") && e.contains("--features gpu"),
                "{e}"
            );
        }
    }

    #[test]
    fn thread_counts_outside_the_range_are_refused() {
        for n in [0, MAX_THREADS + 1] {
            let e = thread_pool(Some(n)).unwrap_err();
            assert!(matches!(e, Error::Threads { threads, max: MAX_THREADS } if threads == n));
            let e = e.to_string();
            assert!(
                e.contains(&format!("{n}")) && e.contains("1 ..= 1024"),
                "{e}"
            );
        }
        assert_eq!(thread_pool(Some(2)).unwrap().current_num_threads(), 2);
    }
}

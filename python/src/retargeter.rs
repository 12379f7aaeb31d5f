//! A Python object with `retarget(self, batch)` as a [`BatchRetargeter`]: one Python call per
//! tick per mode, with the interpreter attached only for that call.

use std::sync::{Arc, Mutex};

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList, PyTuple};

use ulag::pipeline::output::shift_cm_of;
use ulag::retarget::{
    BatchRetargeter, EpisodeState, Goals, Margins, Needs, RetargetDetail, RetargetInput,
    RetargetOutput,
};
use ulag::Config;

/// The first Python exception a retargeter raised in a run, kept so that the error the run
/// ends with can chain it (`__cause__`).
pub type RaisedSlot = Arc<Mutex<Option<PyErr>>>;

/// A Python retargeter: `retarget(batch)` returns an (n, 3, 3) float array of pre, grasp, post
/// goals per environment (world frame, m).
pub struct PyRetargeter {
    obj: Py<PyAny>,
    needs: Needs,
    raised: RaisedSlot,
}

impl PyRetargeter {
    /// Wrap `obj`, reading its optional `needs` attribute: a sequence of `"icp"` (the batched
    /// ICP registration of the stale cloud onto the fresh one) and `"pf"` (the particle
    /// filter's belief, which also turns on the approach captures the filter sees).
    pub fn new(obj: &Bound<'_, PyAny>, raised: RaisedSlot) -> PyResult<Self> {
        if !obj.hasattr("retarget")? {
            return Err(pyo3::exceptions::PyTypeError::new_err(format!(
                "a retargeter needs a method retarget(self, batch); {} has none",
                obj.get_type().name()?
            )));
        }
        let mut needs = Needs {
            retargets: true,
            ..Needs::default()
        };
        if let Some(list) = obj.getattr_opt("needs")? {
            let list: Vec<String> = list.extract().map_err(|_| {
                pyo3::exceptions::PyTypeError::new_err(
                    "a retargeter's `needs` must be a tuple of strings, e.g. (\"icp\",) or (\"pf\",)",
                )
            })?;
            for n in list {
                match n.as_str() {
                    "icp" => {
                        needs.icp_registration = true;
                        needs.approach_captures = true;
                    }
                    "pf" => {
                        needs.pf_belief = true;
                        needs.approach_captures = true;
                    }
                    other => {
                        return Err(pyo3::exceptions::PyValueError::new_err(format!(
                            "a retargeter's `needs` holds {other:?}; expected \"icp\" or \"pf\""
                        )))
                    }
                }
            }
        }
        Ok(Self {
            obj: obj.clone().unbind(),
            needs,
            raised,
        })
    }

    /// Build the batch, call `retarget` once (through `ulag._batch._call`, which checks the
    /// shape) and read the goals back.
    fn call<'py>(
        &self,
        py: Python<'py>,
        cfg: &Config,
        inputs: &[RetargetInput<'_>],
    ) -> PyResult<Vec<Goals>> {
        let fields = batch_fields(py, inputs)?;
        let keys = episode_keys(py, inputs)?;
        let fresh = clouds(py, inputs.iter().map(|i| i.fresh.cloud.as_slice()))?;
        let stale = clouds(py, inputs.iter().map(|i| i.stale.cloud.as_slice()))?;
        let offsets = PyTuple::new(
            py,
            [
                cfg.offsets.hover_m,
                cfg.offsets.approach_m,
                cfg.offsets.lift_m,
            ],
        )?;
        let call = py.import("ulag._batch")?.getattr("_call")?;
        let out = call.call1((
            self.obj.bind(py),
            inputs.len(),
            fields,
            fresh,
            stale,
            cfg.scene.cube_edge_m,
            offsets,
            keys,
        ))?;
        let bytes: Vec<u8> = out.extract()?;
        Ok(bytes
            .chunks_exact(9 * 8)
            .map(|c| {
                let v: Vec<f64> = c
                    .chunks_exact(8)
                    .map(|b| f64::from_ne_bytes(b.try_into().expect("8 bytes")))
                    .collect();
                Goals {
                    pre: [v[0], v[1], v[2]],
                    grasp: [v[3], v[4], v[5]],
                    post: [v[6], v[7], v[8]],
                }
            })
            .collect())
    }
}

impl BatchRetargeter for PyRetargeter {
    fn needs(&self) -> Needs {
        self.needs
    }

    fn retarget_batch(
        &self,
        cfg: &Config,
        inputs: &[RetargetInput<'_>],
        _states: &mut [&mut EpisodeState],
    ) -> Result<Vec<Option<RetargetOutput>>, String> {
        // A Python retargeter keeps its per-episode state itself, keyed by `episode_keys`.
        let goals = Python::attach(|py| {
            self.call(py, cfg, inputs).map_err(|e| {
                let text = traceback_text(py, &e);
                let mut slot = self.raised.lock().unwrap_or_else(|p| p.into_inner());
                slot.get_or_insert(e);
                text
            })
        })?;
        Ok(inputs
            .iter()
            .zip(goals)
            .map(|(input, goals)| Some(output(cfg, input, goals)))
            .collect())
    }
}

/// The answer for one environment: its goals, the estimate the two-stage decision tests the
/// finger paths against (the grasp's x, y at the fresh proxy's height) and the margins the
/// goals imply above that estimate's top (reported, not applied), with the registration or
/// belief the mode asked for (they fill the `icp_*`, `pf_*` columns).
fn output(cfg: &Config, input: &RetargetInput<'_>, goals: Goals) -> RetargetOutput {
    let estimate = [goals.grasp[0], goals.grasp[1], input.fresh.proxy.center[2]];
    let top = estimate[2] + cfg.scene.cube_edge_m / 2.0;
    let detail = match (input.icp, input.belief) {
        (Some(icp), _) => RetargetDetail::Icp(icp.clone()),
        (None, Some(pf)) => RetargetDetail::Pf(*pf),
        (None, None) => RetargetDetail::None,
    };
    RetargetOutput {
        goals,
        estimate,
        margins: Margins {
            hover: goals.pre[2] - top,
            approach: top - goals.grasp[2],
            lift: goals.post[2] - top,
        },
        detail,
    }
}

/// The batch's array fields as native-endian bytes, by name (`ulag._batch` gives them their
/// dtypes and shapes).
fn batch_fields<'py>(
    py: Python<'py>,
    inputs: &[RetargetInput<'_>],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let put = |name: &str, v: Vec<f64>| d.set_item(name, PyBytes::new(py, &f64_bytes(&v)));
    let each = |f: &dyn Fn(&RetargetInput<'_>) -> Vec<f64>| -> Vec<f64> {
        inputs.iter().flat_map(f).collect()
    };
    put("update_index", each(&|i| vec![i.update_index as f64]))?;
    put("now_s", each(&|i| vec![i.now_s]))?;
    put("fresh_capture_s", each(&|i| vec![i.fresh.capture_s]))?;
    put("fresh_arrival_s", each(&|i| vec![i.fresh.arrival_s]))?;
    put("stale_capture_s", each(&|i| vec![i.stale.capture_s]))?;
    put("stale_arrival_s", each(&|i| vec![i.stale.arrival_s]))?;
    put("proxy", each(&|i| i.fresh.proxy.center.to_vec()))?;
    put("sigma_xy", each(&|i| vec![i.fresh.proxy.sigma_xy]))?;
    put("sigma_z", each(&|i| vec![i.fresh.proxy.sigma_z]))?;
    put("n_points", each(&|i| vec![i.fresh.proxy.n as f64]))?;
    put("trusted", each(&|i| i.trusted.center.to_vec()))?;
    put("stale_proxy", each(&|i| i.stale.proxy.center.to_vec()))?;
    put("ee", each(&|i| i.ee.to_vec()))?;
    put(
        "goals",
        each(&|i| [i.current.pre, i.current.grasp, i.current.post].concat()),
    )?;
    if inputs.iter().all(|i| i.icp.is_some()) && !inputs.is_empty() {
        let icp = |i: &RetargetInput<'_>| i.icp.expect("checked").clone();
        put("icp_transform", each(&|i| icp(i).transform.concat()))?;
        put("icp_fitness", each(&|i| vec![icp(i).fitness]))?;
        put("icp_rmse_m", each(&|i| vec![icp(i).inlier_rmse]))?;
        put("icp_iterations", each(&|i| vec![icp(i).iterations as f64]))?;
        put(
            "icp_converged",
            each(&|i| vec![icp(i).converged as u8 as f64]),
        )?;
    }
    if inputs.iter().all(|i| i.belief.is_some()) && !inputs.is_empty() {
        let pf = |i: &RetargetInput<'_>| *i.belief.expect("checked");
        put("pf_mean", each(&|i| pf(i).belief.mean.to_vec()))?;
        put("pf_cov", each(&|i| pf(i).belief.cov.concat()))?;
        put("pf_ess", each(&|i| vec![pf(i).step.ess_before as f64]))?;
        put(
            "pf_reseeded",
            each(&|i| vec![pf(i).step.reseeded as u8 as f64]),
        )?;
    }
    Ok(d)
}

/// Each input's episode as a tuple, in the order of `ulag.EpisodeKey`'s fields: mode,
/// shift_cm, lag_ms, seed, period_ms, latency (`""` on demand), updates, drop_prob,
/// hold_prob, speed_cm_s, seed_base: the cells of its `episodes.csv` key columns, and the run
/// seed.
fn episode_keys<'py>(
    py: Python<'py>,
    inputs: &[RetargetInput<'_>],
) -> PyResult<Bound<'py, PyList>> {
    PyList::new(
        py,
        inputs.iter().map(|i| {
            let (e, s) = (i.episode, &i.episode.stream);
            (
                e.mode.name(),
                shift_cm_of(e.shift_m),
                e.lag_ms,
                e.seed,
                s.period_ms,
                s.latency_cell().unwrap_or_default(),
                s.updates.name(),
                s.drop_prob,
                s.hold_prob,
                e.motion.speed_cm_s(),
                e.seed_base,
            )
        }),
    )
}

/// One bytes object per cloud (x, y, z float32 per point).
fn clouds<'py, 'a>(
    py: Python<'py>,
    clouds: impl Iterator<Item = &'a [[f32; 3]]>,
) -> PyResult<Bound<'py, PyList>> {
    PyList::new(py, clouds.map(|c| PyBytes::new(py, &f32_bytes(c))))
}

fn f64_bytes(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_ne_bytes()).collect()
}

fn f32_bytes(v: &[[f32; 3]]) -> Vec<u8> {
    v.iter().flatten().flat_map(|x| x.to_ne_bytes()).collect()
}

/// A Python exception as Python prints it, traceback included.
pub fn traceback_text(py: Python<'_>, e: &PyErr) -> String {
    let formatted = py.import("traceback").and_then(|tb| {
        let lines = tb.getattr("format_exception")?.call1((
            e.get_type(py),
            e.value(py),
            e.traceback(py),
        ))?;
        let parts: Vec<String> = lines.extract()?;
        Ok(parts.concat())
    });
    match formatted {
        Ok(text) => format!("Python exception in retarget():\n{}", text.trim_end()),
        Err(_) => format!("Python exception in retarget(): {e}"),
    }
}

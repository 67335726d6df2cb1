//! `import tactalign`: the Python side of tactalign, for a lab's control loop.
//!
//! Thin bindings over the library: `read_dataset` (a dataset as numpy arrays),
//! `Encoder`, `Flow`, `Policy` and the real-time `PolicyRunner`. Arrays come in as
//! float32 numpy arrays (a contiguous one copied in one pass, anything else
//! converted) and go out as new numpy arrays that take over the Rust buffers, with
//! no copy; model compute runs with the GIL
//! released; every tactalign error is raised as `tactalign.TactalignError` with its
//! message (the file and the field it names). The type stubs are in
//! `tactalign/_tactalign.pyi`.

// PyO3's macros expand to items without docs and to conversions clippy flags.
#![allow(missing_docs, clippy::needless_pass_by_value)]

use std::path::{Path, PathBuf};
use std::sync::Arc;

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArrayDyn, PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyIndexError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tactalign_data::preprocess::Windows;
use tactalign_data::recording::{Dataset, Frame};
use tactalign_models::align::flow::Flow;
use tactalign_models::encoder::Encoder;
use tactalign_models::policy::Policy;
use tactalign_models::policy::runner::PolicyRunner;
use tactalign_models::{Backend, Device, device};

create_exception!(tactalign, TactalignError, PyException, "A tactalign error: bad input, named by file and field.");

fn raise(err: impl std::fmt::Display) -> PyErr {
    TactalignError::new_err(err.to_string())
}

/// A model loaded from `path` on the CPU, with the GIL released.
fn load<T: Send, E: std::fmt::Display + Send>(
    py: Python<'_>,
    path: &Path,
    load: fn(&Path, &Device) -> Result<T, E>,
) -> PyResult<Arc<T>> {
    let dev = device(Backend::Cpu).map_err(raise)?;
    py.detach(|| load(path, &dev)).map(Arc::new).map_err(raise)
}

/// `(rows, width)` float32 numpy array that takes over `values`.
fn array2<'py>(py: Python<'py>, values: Vec<f32>, width: usize) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let rows = values.len().checked_div(width).unwrap_or(0);
    PyArray1::from_vec(py, values).reshape([rows, width])
}

/// A 1-D float32 array's values: one copy of a contiguous float32 array, or
/// converted from anything else a float sequence extracts from.
fn floats(value: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f32>> {
    if let Ok(array) = value.extract::<PyReadonlyArray1<'_, f32>>()
        && let Ok(slice) = array.as_slice()
    {
        return Ok(slice.to_vec());
    }
    value.extract::<Vec<f32>>().map_err(|_| PyTypeError::new_err(format!("{what}: expected a 1-D float32 array")))
}

/// A LeRobot v3.0 dataset in tactalign's schema, read and checked.
#[pyclass(name = "Dataset", module = "tactalign", frozen)]
struct PyDataset {
    inner: Dataset,
}

#[pymethods]
impl PyDataset {
    /// `"human"` or `"robot"`.
    #[getter]
    fn embodiment(&self) -> &'static str {
        self.inner.spec().embodiment.name()
    }

    /// Frames per second.
    #[getter]
    fn fps(&self) -> u32 {
        self.inner.spec().fps
    }

    /// One name per action dimension.
    #[getter]
    fn action_names(&self) -> Vec<String> {
        self.inner.spec().action_names.clone()
    }

    /// The sensorised fingertips, in feature order.
    #[getter]
    fn fingers(&self) -> Vec<&'static str> {
        self.inner.spec().sensor.fingers.iter().map(|f| f.name()).collect()
    }

    /// The tactile sensor: model, fingers, taxel positions (m), units, contact
    /// threshold and clamp.
    #[getter]
    fn sensor<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.inner.spec().sensor;
        let d = PyDict::new(py);
        d.set_item("model", &s.model)?;
        d.set_item("fingers", self.fingers())?;
        d.set_item(
            "taxel_pos_in_fingertip_m",
            s.taxel_pos_in_fingertip_m.iter().map(|p| p.to_vec()).collect::<Vec<_>>(),
        )?;
        d.set_item("units", &s.units)?;
        d.set_item("contact_threshold", s.contact_threshold)?;
        d.set_item("clamp_abs", s.clamp_abs)?;
        Ok(d)
    }

    fn __len__(&self) -> usize {
        self.inner.episodes().len()
    }

    /// Episode `index`: each feature as a `(T, width)` float32 array under its
    /// dataset name (`observation.tactile`, ..., `action`), and the episode's facts
    /// (`task`, `object`, `category`, `session_id`, `reset_id`, `goal_id`, and
    /// `session_baseline`, an array for the robot and None for the glove).
    fn episode<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyDict>> {
        let count = self.inner.episodes().len();
        let episode = self
            .inner
            .episodes()
            .get(index)
            .ok_or_else(|| PyIndexError::new_err(format!("episode {index}: the dataset holds {count}")))?;
        let (c, m) = (episode.columns(), episode.meta());
        let d = PyDict::new(py);
        for (key, array) in [
            ("observation.tactile", &c.tactile),
            ("observation.fingertip_pos", &c.fingertip_pos),
            ("observation.wrist_pose", &c.wrist_pose),
            ("observation.object_pose", &c.object_pose),
            ("observation.force", &c.force),
            ("action", &c.action),
        ] {
            d.set_item(key, array2(py, array.as_slice().to_vec(), array.width())?)?;
        }
        d.set_item("task", &m.task)?;
        d.set_item("object", &m.object)?;
        d.set_item("category", m.category.name())?;
        d.set_item("session_id", &m.session_id)?;
        d.set_item("reset_id", m.reset_id)?;
        d.set_item("goal_id", m.goal_id)?;
        d.set_item("session_baseline", m.session_baseline.clone().map(|b| PyArray1::from_vec(py, b)))?;
        Ok(d)
    }
}

/// Reads the dataset at `path`, refusing bad input with a message naming the file,
/// the episode and the field.
#[pyfunction]
fn read_dataset(py: Python<'_>, path: PathBuf) -> PyResult<PyDataset> {
    let inner = py.detach(|| tactalign_data::lerobot::read_dataset(&path)).map_err(raise)?;
    Ok(PyDataset { inner })
}

/// A trained tactile encoder.
#[pyclass(name = "Encoder", module = "tactalign", frozen)]
struct PyEncoder {
    inner: Arc<Encoder>,
}

#[pymethods]
impl PyEncoder {
    /// Loads a run directory (its last checkpoint), a checkpoint or a
    /// `pretrained_model` directory.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        Ok(Self { inner: load(py, &path, Encoder::load)? })
    }

    /// `"human"` or `"robot"`.
    #[getter]
    fn embodiment(&self) -> &'static str {
        self.inner.spec.embodiment.name()
    }

    /// `d`, the width of a latent.
    #[getter]
    fn latent_dim(&self) -> usize {
        self.inner.latent_dim()
    }

    /// `(W, n)`: frames per window and taxels per fingertip.
    #[getter]
    fn window_shape(&self) -> (usize, usize) {
        (self.inner.spec.layout.frames, self.inner.spec.layout.taxels)
    }

    /// Latents `(N, d)` of post-processed windows `(N, W, n, 3)` (one fingertip
    /// each; baseline subtracted and clamped as the training data were).
    fn encode<'py>(
        &self,
        py: Python<'py>,
        windows: PyReadonlyArrayDyn<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (frames, taxels) = self.window_shape();
        let shape = windows.shape().to_vec();
        if shape.len() != 4 || shape[1..] != [frames, taxels, 3] {
            return Err(raise(format!("windows: shape {shape:?}, expected (N, {frames}, {taxels}, 3)")));
        }
        let values: Vec<f32> = match windows.as_slice() {
            Ok(contiguous) => contiguous.to_vec(),
            Err(_) => windows.as_array().iter().copied().collect(),
        };
        if values.iter().any(|v| !v.is_finite()) {
            return Err(raise("windows: holds a NaN or infinite value"));
        }
        let batch = Windows { frames, per_finger: taxels * 3, values, index: Vec::new() };
        let encoder = Arc::clone(&self.inner);
        let latents = py.detach(move || encoder.encode_windows(&batch));
        array2(py, latents, self.inner.latent_dim())
    }
}

/// A trained rectified flow from glove latents to the robot's latent space.
#[pyclass(name = "Flow", module = "tactalign", frozen)]
struct PyFlow {
    inner: Arc<Flow>,
}

#[pymethods]
impl PyFlow {
    /// Loads a run, checkpoint or `pretrained_model` directory.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        Ok(Self { inner: load(py, &path, Flow::load)? })
    }

    /// `d`, the width of a latent.
    #[getter]
    fn latent_dim(&self) -> usize {
        self.inner.spec.latent_dim
    }

    /// The Euler steps `align` takes by default (the flow's own, 100 at the
    /// default preset).
    #[getter]
    fn euler_steps(&self) -> usize {
        self.inner.spec.flow.euler_steps
    }

    /// Carries glove latents `(N, d)` into the robot's latent space with `steps`
    /// Euler steps (default the flow's own); fewer is faster.
    #[pyo3(signature = (latents, steps = None))]
    fn align<'py>(
        &self,
        py: Python<'py>,
        latents: PyReadonlyArray2<'py, f32>,
        steps: Option<usize>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let steps = steps.unwrap_or(self.euler_steps());
        let d = self.latent_dim();
        let [_, width] = [latents.shape()[0], latents.shape()[1]];
        if width != d {
            return Err(raise(format!("latents: {width} columns, the flow's latents are {d}-d")));
        }
        if !(1..=10_000).contains(&steps) {
            return Err(raise(format!("steps: {steps} must lie in 1..=10000")));
        }
        let values: Vec<f32> = latents.as_array().iter().copied().collect();
        if values.iter().any(|v| !v.is_finite()) {
            return Err(raise("latents: holds a NaN or infinite value"));
        }
        let flow = Arc::clone(&self.inner);
        let aligned = py.detach(move || flow.align_values(&values, steps));
        array2(py, aligned, d)
    }
}

/// A trained ACT policy.
#[pyclass(name = "Policy", module = "tactalign", frozen)]
struct PyPolicy {
    inner: Arc<Policy>,
}

#[pymethods]
impl PyPolicy {
    /// Loads a run, checkpoint or `pretrained_model` directory.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        Ok(Self { inner: load(py, &path, Policy::load)? })
    }

    /// The task it was trained for.
    #[getter]
    fn task(&self) -> String {
        self.inner.spec.task.name.clone()
    }

    /// One name per action dimension.
    #[getter]
    fn action_names(&self) -> Vec<String> {
        self.inner.spec.action_names.clone()
    }

    /// Rate `PolicyRunner.next_action` is called at, Hz.
    #[getter]
    fn control_hz(&self) -> u32 {
        self.inner.spec.task.control_hz
    }

    /// Rate `PolicyRunner.observe` is called at: the robot's frames per second.
    #[getter]
    fn robot_fps(&self) -> u32 {
        self.inner.spec.robot_fps
    }

    /// Whether it reads tactile latents (then `PolicyRunner` needs the robot encoder).
    #[getter]
    fn uses_tactile(&self) -> bool {
        self.inner.network().uses_tactile()
    }

    /// The robot encoder its latents came from, as recorded, or None.
    #[getter]
    fn robot_encoder(&self) -> Option<PathBuf> {
        self.inner.robot_encoder()
    }
}

/// A policy running on one robot: `observe` every raw frame (a dict of arrays
/// named as the dataset's features), `next_action` at the control rate.
#[pyclass(name = "PolicyRunner", module = "tactalign")]
struct PyPolicyRunner {
    inner: PolicyRunner<Arc<Policy>, Arc<Encoder>>,
}

#[pymethods]
impl PyPolicyRunner {
    /// A runner for `policy` with the session's skin `baseline` `[K * n * 3]` (raw
    /// counts without contact), encoding with `encoder` for a tactile policy, and
    /// with ACT's temporal ensembling of weight decay `temporal_ensemble` if given.
    #[new]
    #[pyo3(signature = (policy, baseline, encoder = None, temporal_ensemble = None))]
    fn new(
        policy: &PyPolicy,
        baseline: &Bound<'_, PyAny>,
        encoder: Option<&PyEncoder>,
        temporal_ensemble: Option<f32>,
    ) -> PyResult<Self> {
        let baseline = floats(baseline, "baseline")?;
        let encoder = encoder.map(|e| Arc::clone(&e.inner));
        let mut inner = PolicyRunner::new(Arc::clone(&policy.inner), encoder, &baseline).map_err(raise)?;
        if let Some(m) = temporal_ensemble {
            inner = inner.with_temporal_ensemble(m).map_err(raise)?;
        }
        Ok(Self { inner })
    }

    /// Takes one raw frame: `observation.tactile` `[K * n * 3]` raw counts,
    /// `observation.fingertip_pos` `[K * 3]` m, `observation.wrist_pose` `[6]`, and
    /// for a privileged policy `observation.object_pose` `[6]` and
    /// `observation.force` `[K * 3]`.
    fn observe(&mut self, frame: &Bound<'_, PyDict>) -> PyResult<()> {
        let get = |key: &str| -> PyResult<Option<Vec<f32>>> {
            frame.get_item(key)?.map(|v| floats(&v, &format!("frame[{key:?}]"))).transpose()
        };
        let required =
            |key: &str| -> PyResult<Vec<f32>> { get(key)?.ok_or_else(|| raise(format!("frame: missing {key:?}"))) };
        let pose = |key: &str, values: Option<Vec<f32>>| -> PyResult<[f32; 6]> {
            values.map_or(Ok([f32::NAN; 6]), |v| {
                let n = v.len();
                v.try_into().map_err(|_| raise(format!("frame[{key:?}]: {n} values, expected 6")))
            })
        };
        let tactile = required("observation.tactile")?;
        let fingertip_pos = required("observation.fingertip_pos")?;
        let wrist_pose = pose("observation.wrist_pose", Some(required("observation.wrist_pose")?))?;
        let object_pose = pose("observation.object_pose", get("observation.object_pose")?)?;
        let force = get("observation.force")?.unwrap_or_else(|| vec![f32::NAN; fingertip_pos.len()]);
        let frame = Frame { tactile, fingertip_pos, wrist_pose, object_pose, force };
        self.inner.observe(&frame).map_err(raise)
    }

    /// The next action `[A]` (absolute targets in the robot base frame); runs the
    /// encoder and the policy, with the GIL released, when its chunk queue is empty.
    fn next_action<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let inner = &mut self.inner;
        let action = py.detach(|| inner.next_action()).map_err(raise)?;
        Ok(PyArray1::from_vec(py, action))
    }

    /// The whole chunk `(C, A)` the policy predicts from the frames so far,
    /// leaving the queue alone.
    fn chunk<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let inner = &self.inner;
        let chunk = py.detach(|| inner.chunk()).map_err(raise)?;
        array2(py, chunk, self.inner.action_dim())
    }

    /// Forgets the history and the queued actions, for a new episode with the
    /// session's skin `baseline`.
    fn reset(&mut self, baseline: &Bound<'_, PyAny>) -> PyResult<()> {
        let baseline = floats(baseline, "baseline")?;
        let expected = self.inner.tactile_dim();
        if baseline.len() != expected {
            return Err(raise(format!("baseline: {} values, expected {expected}", baseline.len())));
        }
        self.inner.reset(&baseline);
        Ok(())
    }

    /// Frames per control period (`next_action` once every `stride` frames).
    #[getter]
    fn stride(&self) -> usize {
        self.inner.stride()
    }
}

#[pymodule]
fn _tactalign(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("TactalignError", m.py().get_type::<TactalignError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(read_dataset, m)?)?;
    m.add_class::<PyDataset>()?;
    m.add_class::<PyEncoder>()?;
    m.add_class::<PyFlow>()?;
    m.add_class::<PyPolicy>()?;
    m.add_class::<PyPolicyRunner>()?;
    Ok(())
}

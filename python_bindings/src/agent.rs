//! [`PyAgent`] (`aifnav.Agent`): the free-energy agent of `aifnav-agent` on
//! a model bank directory written by `aifnav train`.

use std::convert::Infallible;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use aifnav_agent::calibration_file::with_bank_calibrations;
use aifnav_agent::{AgentConfig, AgentError};
use aifnav_env::{Area, Frame};
use aifnav_nn::checkpoint::{ModelKind, TrainingSummary, WorldInfo, new_meta};
use aifnav_nn::classifier::Classifier;
use aifnav_nn::decoder::Decoder;
use aifnav_nn::model_bank::{ClassifierEntry, DEFAULT_DIR, DecoderEntry, ModelBank};
use numpy::prelude::*;
use numpy::{PyArray3, PyUntypedArray};
use pyo3::exceptions::{PyFileNotFoundError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::action::extract_numbers;
use crate::config::load_world;
use crate::errors::Guarded;
use crate::pose_agent::{PoseAgent, PoseRecord};

/// Largest context-memory window `Agent.load` accepts (the thesis uses a
/// few dozen steps).
pub const MAX_MEMORY: usize = 1 << 20;

/// Maps an [`AgentError`]: a missing file -> `FileNotFoundError`, other file
/// or argument problems -> `ValueError`, env errors as in
/// [`crate::errors::env_err`], tensor failures -> `RuntimeError`.
pub fn agent_err(e: AgentError) -> PyErr {
    match e {
        AgentError::File { ref path, .. } if !Path::new(path).exists() => {
            PyFileNotFoundError::new_err(e.to_string())
        }
        AgentError::File { .. } | AgentError::Invalid(_) => PyValueError::new_err(e.to_string()),
        AgentError::Env(env) => crate::errors::env_err(env),
        AgentError::Tensor(_) => PyRuntimeError::new_err(e.to_string()),
    }
}

/// The model bank directory of `path`: the directory itself, or the
/// directory of a `bank.json` given instead.
fn model_dir(path: PathBuf) -> PyResult<PathBuf> {
    if path.is_file() {
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let dir = if dir.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            dir
        };
        if ModelBank::index_path(&dir).file_name() == path.file_name() {
            return Ok(dir);
        }
        return Err(PyValueError::new_err(format!(
            "{} is a file: Agent.load takes a model bank directory (the one holding {}), or that file",
            path.display(),
            ModelBank::index_path(Path::new("")).display()
        )));
    }
    if !path.is_dir() {
        return Err(PyFileNotFoundError::new_err(format!(
            "model directory {} does not exist (`./scripts/reproduce.sh` writes {DEFAULT_DIR}; \
             or train one with `aifnav train --out DIR`)",
            path.display()
        )));
    }
    Ok(path)
}

/// The keys of a serialised struct (its field names).
fn field_names<T: serde::Serialize>(value: &T) -> Vec<String> {
    match serde_json::to_value(value) {
        Ok(serde_json::Value::Object(m)) => m.keys().cloned().collect(),
        _ => Vec::new(),
    }
}

/// The agent's keyword arguments as an [`AgentConfig`]: every field of
/// `AgentConfig` by name, the global mode's settings (`GlobalConfig`) by
/// name too or in a `global` dict, `action_mode="pose"` as an alias of
/// `"absolute"`; errors name the keyword in Python terms.
fn agent_config(py: Python<'_>, config: Option<&Bound<'_, PyDict>>) -> PyResult<AgentConfig> {
    let Some(c) = config.filter(|c| !c.is_empty()) else {
        return Ok(AgentConfig::default());
    };
    let kwargs = PyDict::new(py);
    kwargs.set_item("allow_nan", false)?;
    let json: String = py
        .import("json")?
        .call_method("dumps", (c,), Some(&kwargs))
        .map_err(|e| {
            if e.is_instance_of::<PyValueError>(py) {
                PyValueError::new_err(format!("agent parameters must be finite numbers: {e}"))
            } else {
                PyTypeError::new_err(format!("agent parameters must be plain values: {e}"))
            }
        })?
        .extract()?;
    let serde_json::Value::Object(given) = serde_json::from_str(&json)
        .map_err(|e| PyValueError::new_err(format!("agent parameters: {e}")))?
    else {
        return Err(PyTypeError::new_err(
            "agent parameters must be keyword arguments",
        ));
    };
    let defaults = AgentConfig::default();
    let top = field_names(&defaults);
    let global_keys = field_names(&defaults.global);
    let mut out = serde_json::Map::new();
    let mut global = serde_json::Map::new();
    // Keys given at the top level that belong to the global mode, to name
    // them in errors as the user typed them.
    let mut moved: Vec<String> = Vec::new();
    for (k, v) in given {
        if k == "global" {
            let serde_json::Value::Object(g) = v else {
                return Err(PyTypeError::new_err(
                    "global must be a dict of the global mode's settings (or pass them as keywords, e.g. hypotheses=16)",
                ));
            };
            for (gk, gv) in g {
                if global.insert(gk.clone(), gv).is_some() {
                    return Err(PyValueError::new_err(format!(
                        "{gk} is given both as a keyword and in global"
                    )));
                }
            }
        } else if (k == "context" || k == "policy") && v.is_string() {
            // `context="evidence"`, `policy="expected_free_energy"`: the
            // rule with its default settings.
            out.insert(k, serde_json::json!({ "rule": v }));
        } else if top.contains(&k) {
            // `action_mode="pose"` is read by serde's alias of the mode.
            out.insert(k, v);
        } else if global_keys.contains(&k) {
            if global.insert(k.clone(), v).is_some() {
                return Err(PyValueError::new_err(format!(
                    "{k} is given both as a keyword and in global"
                )));
            }
            moved.push(k);
        } else {
            let mut known: Vec<&String> = top.iter().chain(&global_keys).collect();
            known.sort();
            return Err(PyValueError::new_err(format!(
                "unknown agent parameter {k:?}; the parameters are {}",
                known
                    .iter()
                    .map(|s| s.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
    }
    if !global.is_empty() {
        out.insert("global".into(), serde_json::Value::Object(global));
    }
    serde_path_to_error::deserialize::<_, AgentConfig>(serde_json::Value::Object(out)).map_err(
        |e| {
            let mut name = e.path().to_string();
            if let Some(rest) = name.strip_prefix("global.")
                && moved
                    .iter()
                    .any(|m| rest == m || rest.starts_with(&format!("{m}.")))
            {
                name = rest.to_string();
            }
            python_terms(&name, &e.into_inner().to_string())
        },
    )
}

/// A serde message about parameter `name` as a Python `TypeError` (wrong
/// type) or `ValueError` (anything else), with Python's type names.
fn python_terms(name: &str, msg: &str) -> PyErr {
    let mut m = msg.to_string();
    for (rust, python) in [
        ("expected usize", "expected a non-negative int"),
        ("expected u64", "expected a non-negative int"),
        ("expected u32", "expected a non-negative int"),
        ("expected f64", "expected a real number"),
        ("expected f32", "expected a real number"),
        ("expected a boolean", "expected a bool"),
        ("expected a sequence", "expected a list"),
        ("invalid type: string", "got str"),
        ("invalid type: floating point", "got float"),
        ("invalid type: integer", "got int"),
        ("invalid type: boolean", "got bool"),
        ("invalid type: sequence", "got list"),
        ("invalid type: map", "got dict"),
        ("invalid type: null", "got None"),
        ("invalid value: integer", "got int"),
        ("invalid value: floating point", "got float"),
        ("invalid length", "wrong length"),
        ("unknown field", "unknown key"),
        ("unknown variant", "unknown value"),
    ] {
        m = m.replace(rust, python);
    }
    // serde quotes values in backticks: Python's quotes for strings, none
    // for numbers
    let m: String = m
        .split('`')
        .enumerate()
        .map(|(i, part)| {
            if i % 2 == 0 || part.parse::<f64>().is_ok() {
                part.to_string()
            } else {
                format!("'{part}'")
            }
        })
        .collect();
    if msg.starts_with("invalid type") {
        PyTypeError::new_err(format!("{name}: {m}"))
    } else {
        PyValueError::new_err(format!("{name}: {m}"))
    }
}

/// A serde value as plain Python objects (dicts, lists, floats, ints,
/// bools, strings, `None`).
fn to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => pyo3::types::PyBool::new(py, *b).to_owned().into_any(),
        Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any(),
            (None, Some(u)) => u.into_pyobject(py)?.into_any(),
            _ => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| to_py(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// An `(h, w, 3)` uint8 array as a [`Frame`].
fn frame_from_py(obj: &Bound<'_, PyAny>, what: &str, shape: [usize; 3]) -> PyResult<Frame> {
    let arr = obj.cast::<PyUntypedArray>().map_err(|_| {
        PyTypeError::new_err(format!(
            "{what} must be a uint8 numpy array of shape {shape:?} (a camera frame)"
        ))
    })?;
    let a = arr.cast::<PyArray3<u8>>().map_err(|_| {
        PyTypeError::new_err(format!(
            "{what} has dtype {} and {} dimensions, expected a uint8 array of shape {shape:?}",
            arr.dtype(),
            arr.ndim()
        ))
    })?;
    if a.shape() != shape {
        return Err(PyValueError::new_err(format!(
            "{what} has shape {:?}, the decoders predict {shape:?} (height, width, 3)",
            a.shape()
        )));
    }
    let bytes: Vec<u8> = a.readonly().as_array().iter().copied().collect();
    Frame::from_vec(shape[1], shape[0], bytes)
        .ok_or_else(|| PyValueError::new_err(format!("{what}: bad frame size")))
}

/// A pose `[x, y]` or `[x, y, heading]` (the agent checks which it takes).
fn point(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f64>> {
    let v = extract_numbers(obj, what)?;
    if (2..=3).contains(&v.len()) {
        Ok(v)
    } else {
        Err(PyValueError::new_err(format!(
            "{what} must be [x, y] or [x, y, heading] (metres, radians), got {} numbers",
            v.len()
        )))
    }
}

/// The thesis' free-energy agent (perceptual and active inference, thesis
/// eqs. 3-7, with context switching by a classifier, eqs. 8-9), on a model
/// bank directory written by `aifnav train` (`bank.json`, one decoder per
/// world, optionally the classifier).
///
/// ```python
/// agent = aifnav.Agent.load("runs/quick/models", mode="global")
/// obs, info = env.reset(seed=0)                      # a navigation env
/// agent.reset(info["pose"][:2])                      # the thesis starts at the true pose
/// record = agent.step(obs["image"], goal=obs["goal"])
/// obs, *_ = env.step(record["env_action"])           # env in action_mode="absolute"
/// ```
#[pyclass(name = "Agent", module = "aifnav._core", frozen)]
pub struct PyAgent {
    agent: Guarded<PoseAgent>,
    shape: [usize; 3],
    area: Area,
    worlds: Vec<String>,
    classifier: bool,
}

#[pymethods]
impl PyAgent {
    /// Loads the model bank in `path` (the directory `aifnav train` or
    /// `./scripts/reproduce.sh` wrote, e.g. `runs/quick/models`, or its
    /// `bank.json`) and builds an agent with the thesis' parameters,
    /// overridden by keyword arguments: `sigma_o`, `sigma_mu`, `beta`, `dt`,
    /// `memory`, `action_mode` = `"absolute"` (`"pose"` is accepted as an
    /// alias, the env's old name) | `"delta"`, `action_bounds`, `max_delta`,
    /// `initial_context`, `uncertainty`, `mode` = `"thesis"` | `"global"`,
    /// and the global mode's settings as keywords too: `hypotheses`, `seed`,
    /// `goal_steps`, `max_move_m`, `settle_steps`, `arrive_m`,
    /// `lm_steps_per_frame`, `jacobian` = `"auto"` (AMX tiles where the CPU
    /// has them) | `"f32"`, `lm` and `resample` (dicts); `global={...}` (a
    /// dict of the same) also works. `hypothesis_temperature` and
    /// `hypothesis_filter` (a dict `{"memory": 0.5, "motion_sd_m": 0.15,
    /// "motion_sd_rad": 0.1, "uniform_share": 0.01}`: the weights as a
    /// filter over steps) shape the global mode's weights.
    /// `context` = `"auto"` (the vote in the thesis mode, the evidence
    /// filter in the global mode when the bank's calibrations have their fit
    /// statistics) | `"vote"` | `"evidence"`, or a dict `{"rule":
    /// "evidence", "hazard": 0.01, "unknown": True, ...}`;
    /// `classifier_temperature`. `policy` = `"auto"` (the mode's own) |
    /// `"expected_free_energy"` (global mode, `action_mode="delta"`: the
    /// move of least expected free energy over the hypotheses), or a dict
    /// `{"rule": "expected_free_energy", "horizon": 2, "candidates": [[dx,
    /// dy], ...], "step_m", "beam", "min_weight", "merge_m",
    /// "preference_precision"}`, or `{"rule": "scripted_moves", "moves":
    /// [[dx, dy], ...]}` (moves cycled, blind to the frames). The calibrations the reproduction writes
    /// beside the bank (`calibration-<world>.json` of every decoder,
    /// `calibration-classifier.json`) are used when fitted on these models
    /// and not given.
    ///
    /// ```python
    /// agent = aifnav.Agent.load("runs/quick/models", mode="global", hypotheses=16)
    /// ```
    ///
    /// Raises `FileNotFoundError` (no directory, no `bank.json`, a missing
    /// model file), `ValueError` (corrupt or mismatched files, a file other
    /// than `bank.json`, unknown or out-of-range parameters), `TypeError`
    /// (a parameter of the wrong type).
    #[staticmethod]
    #[pyo3(signature = (path, **config))]
    fn load(py: Python<'_>, path: PathBuf, config: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let config = agent_config(py, config)?;
        if config.memory > MAX_MEMORY {
            // `AgentConfig::validate` does not bound it, and the context
            // memory allocates its window up front (an abort, not an error).
            return Err(PyValueError::new_err(format!(
                "memory = {} exceeds the limit of {MAX_MEMORY} steps",
                config.memory
            )));
        }
        let path = model_dir(path)?;
        let (agent, worlds, classifier, area) = py
            .detach(|| -> Result<_, AgentError> {
                let bank = ModelBank::load(&path)?;
                let worlds = bank
                    .decoders()?
                    .iter()
                    .map(|d| d.meta.worlds[0].name.clone())
                    .collect::<Vec<_>>();
                let classifier = bank.classifier().is_some();
                let area = bank.area()?;
                // The noise models the reproduction fitted beside the bank.
                let config = with_bank_calibrations(config, &path, &bank)?;
                let agent = PoseAgent::from_bank(&bank, config)?;
                Ok((agent, worlds, classifier, area))
            })
            .map_err(agent_err)?;
        let [c, h, w] = agent.image_shape();
        Ok(PyAgent {
            shape: [h, w, c],
            area,
            agent: Guarded::new(agent, "agent"),
            worlds,
            classifier,
        })
    }

    /// The worlds of the decoders, index = context class.
    #[getter]
    fn worlds(&self) -> Vec<String> {
        self.worlds.clone()
    }

    /// Whether the bank has a context classifier (else the context is fixed).
    #[getter]
    fn has_classifier(&self) -> bool {
        self.classifier
    }

    /// `(height, width, 3)` of the observations the decoders predict.
    #[getter]
    fn frame_shape(&self) -> (usize, usize, usize) {
        (self.shape[0], self.shape[1], self.shape[2])
    }

    /// The area beliefs are normalised over, `(x_min, x_max, y_min, y_max)`.
    #[getter]
    fn area(&self) -> (f64, f64, f64, f64) {
        let a = self.area.as_array();
        (a[0], a[1], a[2], a[3])
    }

    /// The number of pose coordinates: 2 (`x, y`) or, on a bank of a world
    /// that samples the heading, 3 (`x, y, heading`).
    #[getter]
    fn pose_dim(&self, py: Python<'_>) -> PyResult<usize> {
        let Ok(d) = self.agent.run(py, |a| Ok::<_, Infallible>(a.pose_dim()))?;
        Ok(d)
    }

    /// The reported belief `(x, y)` in metres, or `(x, y, heading)`.
    #[getter]
    fn belief<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyTuple>> {
        let Ok(b) = self.agent.run(py, |a| Ok::<_, Infallible>(a.belief_m()))?;
        pyo3::types::PyTuple::new(py, b)
    }

    /// Starts a run with the belief (and the action) at `belief` = `[x, y]`
    /// metres, or with several hypotheses `[[x, y], ...]` (the action then
    /// starts at `action`, default the first hypothesis). Empties the
    /// context memory. In the global mode a single `[x, y]` without
    /// `action` starts the `K` hypotheses from the seeded cover of the area
    /// and only the action at `[x, y]` (as the Rust `Agent::reset`).
    #[pyo3(signature = (belief, action = None))]
    fn reset(
        &self,
        py: Python<'_>,
        belief: &Bound<'_, PyAny>,
        action: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let flat = extract_numbers(belief, "belief");
        let one_point = matches!(&flat, Ok(v) if !v.is_empty());
        let beliefs: Vec<Vec<f64>> = match flat {
            Ok(v) if !v.is_empty() => vec![point(belief, "belief")?],
            _ => {
                let rows = belief
                    .try_iter()
                    .map_err(|_| {
                        PyTypeError::new_err(
                            "belief must be a pose ([x, y] or [x, y, heading]) or a sequence of poses",
                        )
                    })?
                    .map(|r| point(&r?, "each belief hypothesis"))
                    .collect::<PyResult<Vec<_>>>()?;
                if rows.is_empty() {
                    return Err(PyValueError::new_err(
                        "at least one belief hypothesis is needed",
                    ));
                }
                rows
            }
        };
        let action = action.map(|a| point(a, "action")).transpose()?;
        // A reset also repairs an agent broken by an internal error. One
        // point without an action is `Agent::reset` (global mode: the beliefs
        // start from the seeded cover, the action at the point).
        let single = one_point && action.is_none();
        self.agent
            .recover(py, |agent| agent.reset(&beliefs, action.as_deref(), single))?
            .map_err(agent_err)
    }

    /// One step on the camera frame `obs` (`(80, 80, 3)` uint8, or a
    /// navigation observation dict whose `"goal"` is used when `goal` is not
    /// given). Without a goal this is perceptual inference (eqs. 3-4) and
    /// returns no action; with one, active inference (eqs. 5-7).
    ///
    /// Returns a dict: `step`, `belief` (normalised) / `belief_m` (metres),
    /// `free_energy` (`sensory`, `goal`, `log_normaliser`, `total`), `mse`,
    /// `goal_mse`, `pose_error_m` (with `truth`), `action` (`None`, or
    /// `{"absolute": {"normalised", "target_m"}}` / `{"delta":
    /// {"normalised", "offset_m"}}`), `env_action` (absolute actions as the
    /// `[-1, 1]^2` action of an env in `action_mode="absolute"`, else `None`),
    /// `context` (`active`, `switched`, `label`, `probabilities`, `ratios`,
    /// and under the evidence filter `evidence`: `posterior` over the
    /// contexts and last `unknown`, `log_evidence` and `mse` per context,
    /// `unknown`, `best_known`), `hypotheses` and `health`. In the global
    /// mode each hypothesis carries its `weight` (its likelihood under the
    /// calibrated noise model, normalised) and the step
    /// `hypothesis_entropy` (nats); under the expected-free-energy policy
    /// `efe` holds `candidates` (each `move_m`, `risk`, `ambiguity`, `g`,
    /// `plan_g`), `chosen`, `horizon` and `modes`.
    #[pyo3(signature = (obs, goal = None, truth = None))]
    fn step<'py>(
        &self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
        goal: Option<&Bound<'py, PyAny>>,
        truth: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (image, goal) = match obs.cast::<PyDict>() {
            Ok(d) => {
                let image = d.get_item("image")?.ok_or_else(|| {
                    PyValueError::new_err("an observation dict needs an \"image\" key")
                })?;
                (image, goal.cloned().or(d.get_item("goal")?))
            }
            Err(_) => (obs.clone(), goal.cloned()),
        };
        let frame = frame_from_py(&image, "obs", self.shape)?;
        let goal = goal
            .map(|g| frame_from_py(&g, "goal", self.shape))
            .transpose()?;
        let truth = truth.map(|t| point(t, "truth")).transpose()?;
        let record = self
            .agent
            .run(py, |agent| {
                agent.step(&frame, goal.as_ref(), truth.as_deref())
            })?
            .map_err(agent_err)?;
        record_dict(py, &record)
    }

    /// What a decoder expects to see at `pose` (`[x, y]` metres, or
    /// `[x, y, heading]` with the heading in radians): an `(h, w, 3)` uint8
    /// frame like an observation. `context` is the decoder's class in the
    /// bank (default: the context of the last step).
    ///
    /// Raises `ValueError` on a pose of the wrong length or non-finite, or
    /// a context the bank lacks.
    #[pyo3(signature = (pose, context = None))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        pose: &Bound<'py, PyAny>,
        context: Option<usize>,
    ) -> PyResult<Bound<'py, numpy::PyArray3<u8>>> {
        let pose = point(pose, "pose")?;
        let shape = self.shape;
        let frame = self
            .agent
            .run(py, |agent| {
                let c = context.unwrap_or_else(|| agent.context());
                agent.predict_at(c, &pose)
            })?
            .map_err(agent_err)?;
        Ok(crate::env::frame_array(py, shape, frame.into_vec()))
    }

    fn __repr__(&self) -> String {
        format!(
            "Agent(worlds={:?}, classifier={}, frame_shape={:?})",
            self.worlds, self.classifier, self.shape
        )
    }
}

impl PyAgent {
    /// The guarded Rust agent.
    pub(crate) fn guarded(&self) -> &Guarded<PoseAgent> {
        &self.agent
    }
}

/// The Python dict of a step record (see `Agent.step`): the record's fields
/// plus `env_action`, the absolute action as the `[-1, 1]` action of an
/// env in `action_mode="absolute"` (`[x, y]`, or `[x, y, heading / pi]`;
/// else `None`).
pub(crate) fn record_dict<'py>(
    py: Python<'py>,
    record: &PoseRecord,
) -> PyResult<Bound<'py, PyDict>> {
    let value = record
        .to_json()
        .map_err(|e| PyRuntimeError::new_err(format!("step record: {e}")))?;
    let d = to_py(py, &value)?.cast_into::<PyDict>()?;
    match record.env_action() {
        Some(a) => d.set_item(
            "env_action",
            numpy::PyArray1::from_vec(py, a.into_iter().map(|x| x as f32).collect()),
        )?,
        None => d.set_item("env_action", py.None())?,
    }
    Ok(d)
}

/// Writes a model bank of *untrained* (randomly initialised, seeded) models
/// for `worlds` into `path`: the decoders, and the classifier when
/// `classifier` is true. For tests and demos of the loading path only: its
/// predictions are noise (train real ones with `aifnav train`).
#[pyfunction]
#[pyo3(signature = (path, worlds, classifier = true, seed = 0))]
pub fn write_untrained_bank(
    py: Python<'_>,
    path: PathBuf,
    worlds: Vec<String>,
    classifier: bool,
    seed: u64,
) -> PyResult<()> {
    if worlds.is_empty() {
        return Err(PyValueError::new_err("at least one world is needed"));
    }
    let loaded = worlds
        .iter()
        .map(|w| load_world(w))
        .collect::<PyResult<Vec<_>>>()?;
    py.detach(|| -> Result<(), AgentError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let infos: Vec<WorldInfo> = loaded
            .iter()
            .enumerate()
            .map(|(class, w)| WorldInfo {
                name: w.name().to_string(),
                class,
                area: *w.area(),
                fingerprint: "untrained".into(),
            })
            .collect();
        let summary = TrainingSummary::untrained(seed);
        let mut bank = ModelBank::new();
        for (info, world) in infos.iter().zip(&loaded) {
            let pose_dim = world.pose_dim();
            let decoder = Decoder::with_pose_dim(pose_dim, &mut rng)?;
            let params = decoder.params().num_elements();
            bank.insert_decoder(DecoderEntry {
                model: Arc::new(decoder),
                meta: new_meta(
                    ModelKind::Decoder,
                    vec![info.clone()],
                    params,
                    summary.clone(),
                )
                .with_pose_dim(pose_dim),
            });
        }
        if classifier {
            let c = Classifier::new(infos.len(), &mut rng)?;
            let params = c.params().num_elements();
            bank.set_classifier(ClassifierEntry {
                model: Arc::new(c),
                meta: new_meta(ModelKind::Classifier, infos, params, summary),
            });
        }
        bank.save(&path)
    })
    .map_err(agent_err)
}

//! `actionspot._native`: the Rust engine for Python (PyO3, abi3). Thin by design: every call
//! goes to the same library function the CLI calls, results cross as JSON text (the CLI's
//! `--json` shapes, so Python and CLI agree by construction) or numpy arrays, the GIL is
//! released while the engine computes, and an engine error becomes `ValueError` (`OSError`
//! for I/O) with the message the CLI prints after `error: `. The Python facade is
//! `actionspot/__init__.py`; the stubs are `actionspot/_native.pyi`.

use actionspot::analysis::recognize::PhaseMode;
use actionspot::backend::search::SearchSpec;
use actionspot::backend::{self, Backend, BackendKind};
use actionspot::data::channels::Channel;
use actionspot::data::dataset::{self, Task};
use actionspot::data::recording::Recording as Rec;
use actionspot::error::{Error, ErrorKind};
use actionspot::evaluate::{self, EvalConfig, Scope};
use actionspot::extract::defaults::defaults;
use actionspot::extract::live::{Final, OwnedLiveExtractor};
use actionspot::extract::pool::PoolConfig;
use actionspot::extract::{Extractor, Method, Ranking};
use actionspot::model::{self, ActionModel};
use actionspot::params::ParamGuard;
use actionspot::train::TrainConfig;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The library names an invalid parameter by its field; a Python caller knows it by its
/// keyword (`params::PARAM_NAMES`, shared with the CLI's flags).
fn keyword_names(e: Error) -> Error {
    actionspot::params::named_for(e, actionspot::params::Surface::Python)
}

fn py_err(e: Error) -> PyErr {
    let e = keyword_names(e);
    match e.kind() {
        ErrorKind::Io => PyOSError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// An error of a call given `path`: a path that does not exist is `FileNotFoundError` (an
/// `OSError`) whatever the library's wording, so Python callers can catch I/O as I/O.
fn path_err(path: &Path, e: Error) -> PyErr {
    if std::fs::symlink_metadata(path).is_err() {
        return PyFileNotFoundError::new_err(keyword_names(e).to_string());
    }
    py_err(e)
}

fn json_err(e: serde_json::Error) -> PyErr {
    PyValueError::new_err(format!("internal: JSON: {e}"))
}

/// One observation (`t`, `events`, `xyz`, labels), immutable and shared without copies.
#[pyclass(frozen, module = "actionspot._native")]
struct Recording {
    rec: Arc<Rec>,
    /// The file it came from, named in errors as the CLI names it.
    path: Option<PathBuf>,
}

impl Recording {
    /// Errors about this recording, worded as the CLI words them for a file.
    fn about(&self, e: Error) -> Error {
        match &self.path {
            Some(p) => e.context(p.display().to_string()),
            None => e,
        }
    }
}

#[pymethods]
impl Recording {
    /// From arrays: `t` (float64, n), `events` (bool, n), `xyz` (float64, n x 3), `labels`
    /// (n entries of str or None, or None for an unlabelled recording).
    /// `channels`: (name, bool array of n) per event channel (the CSV's `event:<name>`).
    #[new]
    #[pyo3(signature = (t, events, xyz, labels=None, channels=None))]
    fn new(
        t: PyReadonlyArray1<'_, f64>,
        events: PyReadonlyArray1<'_, bool>,
        xyz: PyReadonlyArray2<'_, f64>,
        labels: Option<Vec<Option<String>>>,
        channels: Option<Vec<(String, PyReadonlyArray1<'_, bool>)>>,
    ) -> PyResult<Self> {
        let (t, events, xyz) = samples(&t, &events, &xyz)?;
        let labels = labels.unwrap_or_default();
        let refs: Vec<Option<&str>> = labels.iter().map(|l| l.as_deref()).collect();
        let mut rec = Rec::new(t, events, xyz, &refs).map_err(py_err)?;
        if let Some(chans) = channels {
            let chans = chans
                .into_iter()
                .map(|(name, bits)| Channel {
                    name,
                    bits: bits.as_array().to_vec(),
                })
                .collect();
            rec = rec.with_channels(chans).map_err(py_err)?;
        }
        Ok(Recording {
            rec: Arc::new(rec),
            path: None,
        })
    }

    /// The recordings of a Parquet file (`data::parquet`): (name, Recording) in order of
    /// first appearance; one named after the file without a `recording` column.
    #[staticmethod]
    fn load_parquet(py: Python<'_>, path: PathBuf) -> PyResult<Vec<(String, Self)>> {
        let all = py
            .detach(|| actionspot::data::parquet::load_all(&path))
            .map_err(|e| path_err(&path, e))?;
        Ok(all
            .into_iter()
            .map(|(name, rec)| {
                (
                    name,
                    Recording {
                        rec: Arc::new(rec),
                        path: Some(path.clone()),
                    },
                )
            })
            .collect())
    }

    /// Load and validate a recording CSV (docs/data-format.md "Data contract").
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let rec = py
            .detach(|| Rec::load(&path))
            .map_err(|e| path_err(&path, e))?;
        Ok(Recording {
            rec: Arc::new(rec),
            path: Some(path),
        })
    }

    /// Parse CSV text; `name` is used in error messages only.
    #[staticmethod]
    #[pyo3(signature = (text, name="<string>"))]
    fn from_csv(text: &str, name: &str) -> PyResult<Self> {
        let rec = Rec::parse(text.as_bytes(), Path::new(name)).map_err(py_err)?;
        Ok(Recording {
            rec: Arc::new(rec),
            path: None,
        })
    }

    fn to_csv(&self) -> String {
        self.rec.to_csv()
    }

    fn __len__(&self) -> usize {
        self.rec.len()
    }

    #[getter]
    fn t<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.rec.t)
    }

    #[getter]
    fn events<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, &self.rec.event)
    }

    #[getter]
    fn xyz<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows: Vec<Vec<f64>> = self.rec.xyz.iter().map(|p| p.to_vec()).collect();
        PyArray2::from_vec2(py, &rows).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// The event channels: (name, bool array) in column order (empty without channels).
    #[getter]
    fn channels<'py>(&self, py: Python<'py>) -> Vec<(String, Bound<'py, PyArray1<bool>>)> {
        self.rec
            .channels()
            .iter()
            .map(|c| (c.name.clone(), PyArray1::from_slice(py, &c.bits)))
            .collect()
    }

    /// Per sample, the label or None (None for every sample of an unlabelled recording).
    #[getter]
    fn labels(&self) -> Vec<Option<String>> {
        (0..self.rec.len())
            .map(|k| self.rec.label(k).map(str::to_string))
            .collect()
    }

    fn __repr__(&self) -> String {
        format!(
            "Recording({} samples, {} labels{})",
            self.rec.len(),
            self.rec.label_names().len(),
            self.path
                .as_ref()
                .map_or(String::new(), |p| format!(", from {}", p.display()))
        )
    }
}

/// One action model (PSM + PHMM + bounds + calibration), as the model JSON files hold it.
#[pyclass(frozen, module = "actionspot._native")]
struct Model {
    m: ActionModel,
}

#[pymethods]
impl Model {
    /// From the model file's JSON text; `name` is used in error messages only.
    #[staticmethod]
    #[pyo3(signature = (text, name="<string>"))]
    fn from_json(text: &str, name: &str) -> PyResult<Self> {
        let m = ActionModel::from_json(text, Path::new(name)).map_err(py_err)?;
        Ok(Model { m })
    }

    fn to_json(&self) -> String {
        self.m.to_json()
    }

    /// The path below a models directory the CLI writes this model to (`<task>/<action>.json`).
    fn rel_path(&self) -> String {
        self.m.rel_path().display().to_string()
    }

    #[getter]
    fn task(&self) -> String {
        self.m.task.clone()
    }

    #[getter]
    fn action(&self) -> String {
        self.m.action.clone()
    }

    #[getter]
    fn min_len(&self) -> usize {
        self.m.min_len
    }

    #[getter]
    fn max_len(&self) -> usize {
        self.m.max_len
    }

    fn __repr__(&self) -> String {
        format!(
            "Model({}/{}, length {}..{})",
            self.m.task, self.m.action, self.m.min_len, self.m.max_len
        )
    }
}

/// A model file or a models directory (`<dir>/<task>/<action>.json`), as `--models` takes.
#[pyfunction]
fn load_models(py: Python<'_>, path: PathBuf) -> PyResult<Vec<Model>> {
    let ms = py
        .detach(|| model::load_all(&path))
        .map_err(|e| path_err(&path, e))?;
    Ok(ms.into_iter().map(|m| Model { m }).collect())
}

fn backend_of(name: &str) -> PyResult<Box<dyn Backend>> {
    let kind: BackendKind = name.parse().map_err(py_err)?;
    backend::select(kind).map_err(py_err)
}

fn pool_config(pool_size: usize, nms_iou: f64, pool_keep: usize) -> PoolConfig {
    PoolConfig {
        psm_pool: pool_size,
        nms_iou,
        keep_per_block: pool_keep,
        ..Default::default()
    }
}

/// The CLI's `train` for one dataset (all tasks, or `task`), or for in-memory recordings of
/// one task (`recordings`: list of (name, Recording)): the same library call
/// (`train_run::train_dataset`), so two or more tasks get the open-world calibration.
/// `phase`: `train --phase` (None: its default). Returns (models, warnings).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (dataset=None, recordings=None, task=None, psm_states=defaults().psm_states, epsilon=defaults().epsilon,
    phmm_states=defaults().phmm_states, pool_size=defaults().pool_size, nms_iou=defaults().nms_iou, pool_keep=defaults().pool_keep, seed=defaults().seed, backend="cpu",
    calibrate_shift=false, duration_spread=0.0, subject_folds=false, score_norm=false, phase=None))]
fn train(
    py: Python<'_>,
    dataset: Option<PathBuf>,
    recordings: Option<Vec<(String, Py<Recording>)>>,
    task: Option<String>,
    psm_states: usize,
    epsilon: f64,
    phmm_states: usize,
    pool_size: usize,
    nms_iou: f64,
    pool_keep: usize,
    seed: u64,
    backend: &str,
    calibrate_shift: bool,
    duration_spread: f64,
    subject_folds: bool,
    score_norm: bool,
    phase: Option<&str>,
) -> PyResult<(Vec<Model>, Vec<String>)> {
    let cfg = TrainConfig {
        psm_states,
        epsilon,
        phmm_states,
        calibration_shift: calibrate_shift.then_some(actionspot::data::augment::CALIBRATION_SHIFT),
        duration_spread,
        subject_folds,
        score_norm,
        ..Default::default()
    };
    let pool = pool_config(pool_size, nms_iou, pool_keep);
    // Every parameter is refused before anything is read or trained, as the CLI refuses it.
    cfg.check_ref().map_err(py_err)?;
    let pool = pool.check().map_err(py_err)?;
    let phase: PhaseMode = match phase {
        Some(p) => p.parse().map_err(py_err)?,
        None => PhaseMode::default(),
    };
    let be = backend_of(backend)?;
    let mut warnings = Vec::new();
    let tasks: Vec<Task> = match (dataset, recordings) {
        (Some(root), None) => py
            .detach(|| dataset::load(&root, task.as_deref(), &mut |w| warnings.push(w)))
            .map_err(|e| path_err(&root, e))?,
        (None, Some(recs)) => {
            let name = task.ok_or_else(|| {
                PyValueError::new_err("training from recordings needs `task` (its name)")
            })?;
            let recs: Vec<(String, Rec)> = recs
                .into_iter()
                .map(|(n, r)| (n, (*r.get().rec).clone()))
                .collect();
            vec![Task::from_recordings(&name, recs).map_err(py_err)?]
        }
        _ => {
            return Err(PyValueError::new_err(
                "give exactly one of `dataset` (a path) and `recordings`",
            ))
        }
    };
    // Every recording of every task trains, as `actionspot train` without `--recordings`.
    let selected: Vec<Vec<usize>> = tasks
        .iter()
        .map(|t| (0..t.recordings.len()).collect())
        .collect();
    let (models, _) = py
        .detach(|| {
            actionspot::analysis::train_run::train_dataset(
                &*be,
                &tasks,
                &selected,
                &cfg,
                &pool,
                phase,
                seed,
                &mut |w| warnings.push(w),
                &Default::default(),
            )
        })
        .map_err(py_err)?;
    Ok((models.into_iter().map(|m| Model { m }).collect(), warnings))
}

/// The CLI's `extract --json` `actions`: detections as JSON text.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (models, recording, method="combined", k=defaults().k, task=None, min_len=None,
    max_len=None, pool_size=defaults().pool_size, nms_iou=defaults().nms_iou, pool_keep=defaults().pool_keep, backend="cpu", candidates=false,
    truth=false, adapt=None))]
fn extract_json(
    py: Python<'_>,
    models: Vec<PyRef<'_, Model>>,
    recording: PyRef<'_, Recording>,
    method: &str,
    k: usize,
    task: Option<&str>,
    min_len: Option<usize>,
    max_len: Option<usize>,
    pool_size: usize,
    nms_iou: f64,
    pool_keep: usize,
    backend: &str,
    candidates: bool,
    truth: bool,
    adapt: Option<&str>,
) -> PyResult<String> {
    let method = Method::from_name(method, k, task).map_err(py_err)?;
    let adapt = adapt
        .map(actionspot::extract::AdaptOptions::named)
        .transpose()
        .map_err(py_err)?;
    let models: Vec<ActionModel> = models.iter().map(|m| m.m.clone()).collect();
    let be = backend_of(backend)?;
    let rec = recording.rec.clone();
    let pool = pool_config(pool_size, nms_iou, pool_keep);
    // A bad parameter is the call's, not the recording's: refused before the recording is named.
    pool.check_ref().map_err(py_err)?;
    let (dets, names) = py
        .detach(|| {
            let ex = Extractor::new(&models, &*be, pool)?
                .with_lengths(min_len, max_len)
                .with_adapt(adapt);
            let names: Vec<(String, String)> = ex
                .models()
                .iter()
                .map(|m| (m.task.clone(), m.action.clone()))
                .collect();
            ex.run(&rec, &method).map(|d| (d, names))
        })
        .map_err(|e| py_err(recording.about(e)))?;
    // As the CLI: the accepted detections, and the rejected best windows only when asked.
    let shown: Vec<_> = dets.iter().filter(|d| d.accepted || candidates).collect();
    if !truth {
        return serde_json::to_string(&shown).map_err(json_err);
    }
    // `extract --truth --json`: the accepted detections against the recording's own labels.
    let own = actionspot::evaluate::truth::own_task(std::path::Path::new(""), &rec, &names)
        .map_err(|e| PyValueError::new_err(format!("truth: {e}")))?;
    let (rows, total) =
        actionspot::evaluate::truth::score_accepted(&rec, &names, own.as_deref(), &dets);
    serde_json::to_string(&serde_json::json!({
        "actions": shown,
        "truth": { "actions": rows, "total": total },
    }))
    .map_err(json_err)
}

/// `extract_json`'s parameter checks alone (method, `k`, pools), so a batch refuses a bad
/// option once, before any recording runs.
#[pyfunction]
fn check_extract(
    method: &str,
    k: usize,
    task: Option<&str>,
    pool_size: usize,
    nms_iou: f64,
    pool_keep: usize,
) -> PyResult<()> {
    Method::from_name(method, k, task).map_err(py_err)?;
    pool_config(pool_size, nms_iou, pool_keep)
        .check_ref()
        .map_err(py_err)
}

/// The CLI's `search --json` `candidates` (the PSM stage alone) as JSON text.
#[pyfunction]
#[pyo3(signature = (model, recording, k=defaults().k, min_len=None, max_len=None, backend="cpu"))]
fn search_json(
    py: Python<'_>,
    model: PyRef<'_, Model>,
    recording: PyRef<'_, Recording>,
    k: usize,
    min_len: Option<usize>,
    max_len: Option<usize>,
    backend: &str,
) -> PyResult<String> {
    backend::search::check_top_k(k).map_err(py_err)?;
    let be = backend_of(backend)?;
    let m = &model.m;
    let rec = recording.rec.clone();
    let cands = py
        .detach(|| {
            let spec = SearchSpec {
                psm: &m.psm,
                min_len: min_len.unwrap_or(m.min_len),
                max_len: max_len.unwrap_or(m.max_len),
                k,
            };
            be.psm_search(&rec.event, &[spec])
        })
        .map_err(|e| py_err(recording.about(e)))?
        .remove(0);
    serde_json::to_string(&cands).map_err(json_err)
}

/// The CLI's `score --json`: PSM and PHMM log-likelihoods of samples `start..=end`.
#[pyfunction]
#[pyo3(signature = (model, recording, start=None, end=None))]
fn score_json(
    model: PyRef<'_, Model>,
    recording: PyRef<'_, Recording>,
    start: Option<usize>,
    end: Option<usize>,
) -> PyResult<String> {
    let rec = &recording.rec;
    let a = start.unwrap_or(0);
    let b = end.unwrap_or(rec.len().saturating_sub(1));
    if b >= rec.len() || a >= b {
        return Err(py_err(Error::usage(format!(
            "need 0 <= start < end < {} (the recording's samples), found start {a} end {b}",
            rec.len()
        ))));
    }
    let m = &model.m;
    let psm = m.psm.score(&rec.event[a..=b]);
    let xs = &rec.xyz[a..=b];
    let theta = actionspot::model::phmm::theta_of(xs);
    let phmm = m.phmm.forward(xs, theta);
    serde_json::to_string(&serde_json::json!({
        "psm_log_likelihood": psm, "phmm_log_likelihood": phmm, "theta": theta
    }))
    .map_err(json_err)
}

/// The CLI's `evaluate --json`: the split evaluation of a dataset, as JSON text.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (dataset, seed=defaults().seed, k=defaults().k, ranking="raw", mode="full", psm_states=defaults().psm_states,
    epsilon=defaults().epsilon, phmm_states=defaults().phmm_states, pool_size=defaults().pool_size, nms_iou=defaults().nms_iou, pool_keep=defaults().pool_keep, backend="cpu"))]
fn evaluate_json(
    py: Python<'_>,
    dataset: PathBuf,
    seed: u64,
    k: usize,
    ranking: &str,
    mode: &str,
    psm_states: usize,
    epsilon: f64,
    phmm_states: usize,
    pool_size: usize,
    nms_iou: f64,
    pool_keep: usize,
    backend: &str,
) -> PyResult<(String, Vec<String>)> {
    let ranking: Ranking = ranking.parse().map_err(py_err)?;
    let mode: Scope = mode.parse().map_err(py_err)?;
    let train = TrainConfig {
        psm_states,
        epsilon,
        phmm_states,
        ..Default::default()
    };
    // Refused before the dataset is read, as the CLI refuses its flags.
    backend::search::check_top_k(k).map_err(py_err)?;
    train.check_ref().map_err(py_err)?;
    let cfg = EvalConfig {
        seed,
        train,
        k,
        ranking,
        mode,
        pool: pool_config(pool_size, nms_iou, pool_keep)
            .check()
            .map_err(py_err)?,
        adapt: None,
    };
    let be = backend_of(backend)?;
    let mut warnings = Vec::new();
    // As `actionspot evaluate --json`: the per-recording report and, in full mode, the
    // open-world benchmark (one pass of the held-out set) under "mixed".
    let (report, mixed) = py
        .detach(|| {
            let tasks = dataset::load(&dataset, None, &mut |w| warnings.push(w))?;
            evaluate::evaluate_open(
                &*be,
                &tasks,
                &cfg,
                &Default::default(),
                &[1],
                &mut |w| warnings.push(w),
                &mut |_| {},
            )
        })
        .map_err(|e| path_err(&dataset, e))?;
    let mut v = serde_json::to_value(&report).map_err(json_err)?;
    v["mixed"] = serde_json::to_value(&mixed).map_err(json_err)?;
    Ok((v.to_string(), warnings))
}

/// The defaults of every keyword above as JSON (`extract::defaults`: one definition each),
/// which the Python wrappers show as theirs.
#[pyfunction]
fn defaults_json() -> String {
    let mut v = serde_json::to_value(defaults()).unwrap_or_default();
    // `phase` is an analysis-layer choice, so not in `extract::defaults`: its one definition
    // is `PhaseMode`'s default, as the CLI's `--phase` default.
    v["phase"] = serde_json::to_value(PhaseMode::default()).unwrap_or_default();
    v.to_string()
}

/// The CLI's `watch` as an object: samples pushed in chunks, detections returned as JSON text
/// (`watch`'s lines without `wall_s`) the moment they are final. It owns its models (copies of
/// the `Model`s given) and its backend, so it lives as long as Python keeps it.
#[pyclass(module = "actionspot._native")]
struct Stream {
    live: OwnedLiveExtractor,
}

fn finals_json(finals: &[Final]) -> PyResult<String> {
    serde_json::to_string(finals).map_err(json_err)
}

#[pymethods]
impl Stream {
    /// `method`: all, decode (with `task`), open or joint; `period`: seconds per sample of
    /// joint decoding's gap cost; `psm_per_block`: PSM proposals per block of 1,024 starts
    /// (`watch --period`, `--psm-per-block`).
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (models, method="joint", task=None, period=1.0/30.0, psm_per_block=8,
        pool_size=defaults().pool_size, nms_iou=defaults().nms_iou, pool_keep=defaults().pool_keep,
        backend="cpu"))]
    fn new(
        models: Vec<PyRef<'_, Model>>,
        method: &str,
        task: Option<&str>,
        period: f64,
        psm_per_block: usize,
        pool_size: usize,
        nms_iou: f64,
        pool_keep: usize,
        backend: &str,
    ) -> PyResult<Self> {
        let method = Method::from_name(method, 1, task).map_err(py_err)?;
        let models: Vec<ActionModel> = models.iter().map(|m| m.m.clone()).collect();
        let pool = PoolConfig {
            psm_per_block: Some(psm_per_block),
            ..pool_config(pool_size, nms_iou, pool_keep)
        };
        let be: Arc<dyn Backend> = Arc::from(backend_of(backend)?);
        let live = OwnedLiveExtractor::new(models, be, pool, method, period).map_err(py_err)?;
        Ok(Stream { live })
    }

    /// Append samples (`t` float64 n, `events` bool n, `xyz` float64 n x 3): the detections
    /// that became final, as JSON text. A defective chunk is refused whole (`ValueError`
    /// naming the field and the sample, counted from the stream's first); the stream stays
    /// as it was.
    fn push(
        &mut self,
        py: Python<'_>,
        t: PyReadonlyArray1<'_, f64>,
        events: PyReadonlyArray1<'_, bool>,
        xyz: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<String> {
        let (t, events, xyz) = samples(&t, &events, &xyz)?;
        let live = &mut self.live;
        let finals = py.detach(|| live.push(&t, &events, &xyz)).map_err(py_err)?;
        finals_json(&finals)
    }

    /// The end of the stream: every detection not yet final (JSON text); after it, `push`
    /// is refused.
    fn finish(&mut self, py: Python<'_>) -> PyResult<String> {
        let live = &mut self.live;
        let finals = py.detach(|| live.finish()).map_err(py_err)?;
        finals_json(&finals)
    }

    /// The current guess for what is not final yet (JSON text of detections).
    fn provisional(&mut self, py: Python<'_>) -> PyResult<String> {
        let live = &mut self.live;
        let dets = py.detach(|| live.provisional()).map_err(py_err)?;
        serde_json::to_string(&dets).map_err(json_err)
    }

    fn __len__(&self) -> usize {
        self.live.len()
    }

    /// Windows held that are not final yet.
    #[getter]
    fn open_hypotheses(&self) -> usize {
        self.live.open_hypotheses()
    }
}

/// Samples from numpy: times, event flags and an (n, 3) position array, whose width is
/// checked here (the lengths are the recording's or the stream's to check).
type Samples = (Vec<f64>, Vec<bool>, Vec<[f64; 3]>);

fn samples(
    t: &PyReadonlyArray1<'_, f64>,
    events: &PyReadonlyArray1<'_, bool>,
    xyz: &PyReadonlyArray2<'_, f64>,
) -> PyResult<Samples> {
    let xyz = xyz.as_array();
    if xyz.ncols() != 3 {
        return Err(py_err(Error::invalid(
            "xyz",
            format!("must have 3 columns (x, y, z), found {}", xyz.ncols()),
        )));
    }
    Ok((
        t.as_array().to_vec(),
        events.as_array().to_vec(),
        xyz.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect(),
    ))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(defaults_json, m)?)?;
    m.add_class::<Recording>()?;
    m.add_class::<Model>()?;
    m.add_class::<Stream>()?;
    m.add_function(wrap_pyfunction!(load_models, m)?)?;
    m.add_function(wrap_pyfunction!(train, m)?)?;
    m.add_function(wrap_pyfunction!(extract_json, m)?)?;
    m.add_function(wrap_pyfunction!(check_extract, m)?)?;
    m.add_function(wrap_pyfunction!(search_json, m)?)?;
    m.add_function(wrap_pyfunction!(score_json, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_json, m)?)?;
    Ok(())
}

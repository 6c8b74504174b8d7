//! Training an action model from the labelled runs of a task's recordings: PSM (Eq. 8-13),
//! PHMM (parametric Baum-Welch) and the default search bounds
//! `[floor(0.5 * shortest), ceil(1.5 * longest)]`.

use crate::data::augment::Augment;
use crate::data::dataset::Task;
use crate::error::{Error, Result, ResultExt};
use crate::model::channels::ChannelPsms;
use crate::model::phmm::{self, TrainOptions};
use crate::model::psm::Psm;
use crate::model::regularise::Regularisation;
use crate::model::ActionModel;
use crate::params::ParamGuard;

/// How to train the models of a task (and calibrate their extraction): checked with
/// [`ParamGuard::check`] before use.
#[derive(Clone, Debug)]
pub struct TrainConfig {
    /// N_s of the PSM (the paper uses 10).
    pub psm_states: usize,
    /// Clamp of the PSM's event probabilities to [eps, 1 - eps] (the paper's 0.01).
    pub epsilon: f64,
    /// PHMM states (the paper uses 50; reduced automatically for short examples).
    pub phmm_states: usize,
    /// PHMM regularisation for few examples (default: none, the paper's training).
    pub regularisation: Regularisation,
    /// Training augmentation (default: none, `copies` 0).
    pub augment: Augment,
    /// Calibrate on held-out recordings moved to a synthetic new person
    /// (`augment::CALIBRATION_SHIFT`); None: on the recordings as they are.
    pub calibration_shift: Option<Augment>,
    /// Spread of durations between people, in ln(length): added in quadrature to the
    /// training examples' spread in the duration prior (0: the training person's spread).
    pub duration_spread: f64,
    /// Calibration's folds are the training recordings' subjects (`subject_of`) when they
    /// name at least two, so every calibration score is of a person the fold's models never
    /// saw; otherwise (and when false) seeded random folds.
    pub subject_folds: bool,
    /// Acceptance normalised per observation (`extract::norm`): the `--all` threshold and the
    /// open-world verifier are fitted on, and read, quantities normalised over the
    /// observation's own candidates rather than absolute scores.
    pub score_norm: bool,
    /// How the open-world calibration searches the joint decoder's grammar grid.
    pub grammar_search: GrammarSearch,
}

/// How the open-world calibration searches the joint grammar grid (the four cost grids and
/// `extract::open_calibrate::JOINT_KEEPS`) for the best joint-decoding F1 over the training
/// observation. A training parameter: defined here, below `extract` in the layer order.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum GrammarSearch {
    /// Every grammar at every keep (1,470 joint decodes per keep): the grid's optimum, at
    /// about 15 times the ascent's decodes.
    Full,
    /// Per keep, from the simplest grammar: coordinate ascent over the four costs (each
    /// cost's values tried with the others fixed, switch, jump, bonus, gap, the first best
    /// taken only if strictly better, until a round moves nothing), then the switch cost and
    /// the chain bonus tried jointly (42 grammars), and coordinate ascent again wherever that
    /// moved; ties to the earliest grammar asked in the full grid's order. About 80-110
    /// decodes per keep against 1,470: a local optimum of the grid. The default: it chose
    /// the full grid's grammar on 7 of the 8 training observations measured, the shipped
    /// data's among them, and fell 0.005 short of its training F1 on the eighth
    /// (docs/performance.md).
    #[default]
    Ascent,
}

/// PSM bins (Ns) of a default training; also where `tune` starts its search.
pub const DEFAULT_PSM_STATES: usize = 10;
/// PSM epsilon (the paper's floor on the output probabilities B) of a default training; also
/// where `tune` starts its search.
pub const DEFAULT_EPSILON: f64 = 0.01;

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            psm_states: DEFAULT_PSM_STATES,
            epsilon: DEFAULT_EPSILON,
            phmm_states: 50,
            regularisation: Regularisation::default(),
            augment: Augment::default(),
            calibration_shift: None,
            duration_spread: 0.0,
            subject_folds: false,
            score_norm: false,
            grammar_search: GrammarSearch::default(),
        }
    }
}

impl TrainConfig {
    /// How a model was trained beyond the paper, for its file (None: as the paper).
    pub fn record(&self) -> Option<crate::model::Training> {
        let t = crate::model::Training {
            regularisation: self.regularisation,
            augment: (self.augment.copies > 0).then_some(self.augment),
        };
        (!t.regularisation.is_none() || t.augment.is_some()).then_some(t)
    }
}

impl ParamGuard for TrainConfig {
    fn check_ref(&self) -> Result<()> {
        if !(1..=crate::model::phase::MAX_BINS).contains(&self.psm_states) {
            return Err(Error::invalid(
                "psm_states",
                format!(
                    "must be in 1..={}, found {}",
                    crate::model::phase::MAX_BINS,
                    self.psm_states
                ),
            ));
        }
        use crate::model::psm::{MAX_EPSILON, MIN_EPSILON};
        if !(MIN_EPSILON..MAX_EPSILON).contains(&self.epsilon) {
            return Err(Error::invalid(
                "epsilon",
                format!(
                    "must be in [{MIN_EPSILON:e}, {MAX_EPSILON}), found {}",
                    self.epsilon
                ),
            ));
        }
        let max_states = crate::model::limits::MAX_PHMM_STATES;
        if !(1..=max_states).contains(&self.phmm_states) {
            return Err(Error::invalid(
                "phmm_states",
                format!("must be in 1..={max_states}, found {}", self.phmm_states),
            ));
        }
        self.regularisation.check_ref()?;
        if !(self.duration_spread.is_finite() && (0.0..=2.0).contains(&self.duration_spread)) {
            return Err(Error::invalid(
                "duration_spread",
                format!("must be in [0, 2], found {}", self.duration_spread),
            ));
        }
        if let Some(a) = &self.calibration_shift {
            a.check_ref()?;
        }
        self.augment.check_ref()
    }
}

/// Train one action from the recordings listed (indices into `task.recordings`), with their
/// augmented copies if `cfg.augment` asks for them. Returns the model and human-readable
/// warnings.
pub fn train_action(
    task: &Task,
    action: &str,
    recordings: &[usize],
    cfg: &TrainConfig,
) -> Result<(ActionModel, Vec<String>)> {
    cfg.check_ref()?;
    match augmented(task, recordings, cfg)? {
        Some((t, idx)) => train_one(&t, action, &idx, cfg),
        None => train_one(task, action, recordings, cfg),
    }
}

/// The training recordings and their augmented copies as a task of their own, with the
/// indices of all of them; None without augmentation.
fn augmented(
    task: &Task,
    recordings: &[usize],
    cfg: &TrainConfig,
) -> Result<Option<(Task, Vec<usize>)>> {
    if cfg.augment.copies == 0 {
        return Ok(None);
    }
    let t = cfg.augment.task(task, recordings)?;
    let idx = (0..t.recordings.len()).collect();
    Ok(Some((t, idx)))
}

/// `train_action` on recordings already augmented.
fn train_one(
    task: &Task,
    action: &str,
    recordings: &[usize],
    cfg: &TrainConfig,
) -> Result<(ActionModel, Vec<String>)> {
    let examples = task.examples(action, recordings);
    let where_ = || format!("task {:?}, action {:?}", task.name, action);
    if examples.len() < 2 {
        return Err(Error::usage(format!(
            "{}: {} training example(s), at least 2 are needed",
            where_(),
            examples.len()
        )));
    }
    let events: Vec<&[bool]> = examples
        .iter()
        .map(|e| &task.recordings[e.recording].rec.event[e.run.start..=e.run.end])
        .collect();
    let xyz: Vec<&[[f64; 3]]> = examples
        .iter()
        .map(|e| &task.recordings[e.recording].rec.xyz[e.run.start..=e.run.end])
        .collect();
    let psm = Psm::train(&events, cfg.psm_states, cfg.epsilon)?;
    let by_recording: Vec<_> = examples
        .iter()
        .map(|e| (&task.recordings[e.recording].rec, e.run))
        .collect();
    let channels = ChannelPsms::train(&by_recording, cfg.psm_states, cfg.epsilon)?;
    let opts = TrainOptions {
        states: cfg.phmm_states,
        regularisation: cfg.regularisation,
        ..Default::default()
    };
    let (phmm, report) = phmm::train(&xyz, &opts).context(where_)?;
    let shortest = examples.iter().map(|e| e.run.len()).min().unwrap_or(2);
    let longest = examples.iter().map(|e| e.run.len()).max().unwrap_or(2);
    let min_len = (shortest / 2).max(2);
    let max_len = (3 * longest).div_ceil(2).max(min_len);
    let logs: Vec<f64> = examples.iter().map(|e| (e.run.len() as f64).ln()).collect();
    let log_mean = logs.iter().sum::<f64>() / logs.len() as f64;
    let var = logs.iter().map(|l| (l - log_mean).powi(2)).sum::<f64>() / (logs.len() - 1) as f64;
    // A floor on the spread: a handful of examples understates how durations vary.
    let duration = crate::model::Duration {
        log_mean,
        log_sd: {
            let sd = var.sqrt().max(0.05);
            if cfg.duration_spread > 0.0 {
                sd.hypot(cfg.duration_spread)
            } else {
                sd
            }
        },
    };
    let warnings = report
        .warnings
        .into_iter()
        .map(|w| format!("warning: {}: {w}", where_()))
        .collect();
    Ok((
        ActionModel {
            task: task.name.clone(),
            action: action.to_string(),
            min_len,
            max_len,
            psm,
            phmm,
            duration,
            calibration: None,
            training: cfg.record(),
            channels,
        },
        warnings,
    ))
}

/// Every action of the task, in performance order.
pub fn train_task(
    task: &Task,
    recordings: &[usize],
    cfg: &TrainConfig,
) -> Result<(Vec<ActionModel>, Vec<String>)> {
    cfg.check_ref()?;
    let mut actions = Vec::new();
    for r in recordings {
        for a in task.actions() {
            if !task.recordings[*r].rec.runs_of(&a).is_empty() && !actions.contains(&a) {
                actions.push(a);
            }
        }
    }
    if actions.is_empty() {
        return Err(Error::usage(format!(
            "task {:?}: the training recordings have no labelled samples",
            task.name
        )));
    }
    // Augment once for all actions.
    let aug = augmented(task, recordings, cfg)?;
    let (task, recordings) = match &aug {
        Some((t, idx)) => (t, idx.as_slice()),
        None => (task, recordings),
    };
    let results: Vec<Result<(ActionModel, Vec<String>)>> = {
        use rayon::prelude::*;
        actions
            .par_iter()
            .map(|a| train_one(task, a, recordings, cfg))
            .collect()
    };
    let mut models = Vec::new();
    let mut warnings = Vec::new();
    for r in results {
        let (m, w) = r?;
        models.push(m);
        warnings.extend(w);
    }
    Ok((models, warnings))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::dataset::{self, Task};

    /// Training needs no files: the shipped data's task built from in-memory recordings (the
    /// generator's output, never written) gives the same model, to the bit, as the task
    /// loaded from `data/` (which is `synth::generate(2014)` written as CSV).
    #[test]
    fn in_memory_training_equals_training_from_files() {
        let cfg = TrainConfig {
            phmm_states: 6,
            ..Default::default()
        };
        let on_disk = dataset::load(
            std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data")),
            Some("peg_in_hole"),
            &mut |_| {},
        )
        .unwrap()
        .remove(0);
        let recs: Vec<(String, crate::data::recording::Recording)> =
            crate::data::synth::generate(crate::rng::DEFAULT_SEED)
                .into_iter()
                .filter(|r| r.task == "peg_in_hole")
                .map(|r| (r.name, r.rec))
                .collect();
        let in_memory = Task::from_recordings("peg_in_hole", recs).unwrap();
        let idx: Vec<usize> = (0..6).collect();
        let (a, _) = train_task(&on_disk, &idx, &cfg).unwrap();
        let (b, _) = train_task(&in_memory, &idx, &cfg).unwrap();
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.to_json(), y.to_json());
        }
    }

    #[test]
    fn invalid_values_are_refused_by_the_library_naming_the_field() {
        let task = Task::from_recordings(
            "t",
            vec![(
                "r".into(),
                crate::data::recording::Recording::new(vec![0.0], vec![false], vec![[0.0; 3]], &[])
                    .unwrap(),
            )],
        )
        .unwrap();
        let bad = TrainConfig {
            epsilon: 0.7,
            ..Default::default()
        };
        let e = train_task(&task, &[0], &bad).unwrap_err();
        assert_eq!(e.to_string(), "`epsilon` must be in [1e-9, 0.5), found 0.7");
        assert!(TrainConfig::default().check().is_ok());
        let dup = vec![
            ("r".into(), task.recordings[0].rec.clone()),
            ("r".into(), task.recordings[0].rec.clone()),
        ];
        assert!(Task::from_recordings("t", dup).is_err());
    }

    #[test]
    fn duration_spread_widens_every_prior_in_quadrature() {
        let recs: Vec<(String, crate::data::recording::Recording)> =
            crate::data::synth::generate(5)
                .into_iter()
                .filter(|r| r.task == "peg_in_hole")
                .take(4)
                .map(|r| (r.name, r.rec))
                .collect();
        let task = Task::from_recordings("peg_in_hole", recs).unwrap();
        let idx: Vec<usize> = (0..4).collect();
        let cfg = TrainConfig {
            phmm_states: 4,
            ..Default::default()
        };
        let (narrow, _) = train_task(&task, &idx, &cfg).unwrap();
        let wide_cfg = TrainConfig {
            duration_spread: 0.2,
            ..cfg.clone()
        };
        let (wide, _) = train_task(&task, &idx, &wide_cfg).unwrap();
        for (a, b) in narrow.iter().zip(&wide) {
            assert_eq!(a.duration.log_mean, b.duration.log_mean);
            let want = a.duration.log_sd.hypot(0.2);
            assert!((b.duration.log_sd - want).abs() < 1e-12, "{a:?} {b:?}");
            assert_eq!(a.phmm, b.phmm, "only the prior changes");
        }
        let bad = TrainConfig {
            duration_spread: f64::NAN,
            ..cfg
        };
        assert!(bad
            .check_ref()
            .unwrap_err()
            .to_string()
            .contains("duration_spread"));
    }
}

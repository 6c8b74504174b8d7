//! The parameter flags several commands share: model and training parameters (`train`,
//! `evaluate`), the candidate pools (`train`, `extract`, `evaluate`, `watch`), each turned
//! into the library's checked configuration once (`config`).

use super::*;

#[derive(clap::Args, Debug, Clone)]
pub struct TrainArgs {
    /// PSM bins N_s.
    #[arg(long = "states", default_value_t = defaults().psm_states, value_parser = ranges::count::<1, { actionspot::model::phase::MAX_BINS }>)]
    pub states: usize,
    /// PSM probability clamp epsilon.
    #[arg(long, default_value_t = defaults().epsilon)]
    pub epsilon: f64,
    /// PHMM states (reduced automatically for short examples).
    #[arg(long = "phmm-states", default_value_t = defaults().phmm_states, value_parser = PHMM_STATES)]
    pub phmm_states: usize,
    /// PHMM states from the training lengths: median example length / K (at most
    /// --phmm-states). Recorded in the model file.
    #[arg(long = "phmm-samples-per-state", value_name = "K")]
    pub samples_per_state: Option<f64>,
    /// Shrink each PHMM state's covariance toward the pooled one by S in [0, 1] (1: tied).
    #[arg(long = "cov-shrink", default_value_t = 0.0, value_name = "S")]
    pub cov_shrink: f64,
    /// Floor on every PHMM covariance eigenvalue, in squared data units (m^2 for metre data).
    #[arg(long = "cov-floor", default_value_t = 0.0, value_name = "V")]
    pub cov_floor: f64,
    /// Augmented copies per training recording (time warp, scale, rotation about z, event
    /// jitter and drops; docs/generalise.md). 0: none.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub augment: usize,
    /// Seed of the augmentation.
    #[arg(long = "augment-seed", default_value_t = DEFAULT_SEED)]
    pub augment_seed: u64,
    /// Calibrate for a new person: calibration scores its held-out recordings moved to
    /// synthetic people (tempo, scale, rotation, fewer events; docs/generalise.md).
    #[arg(long = "calibrate-shift")]
    pub calibrate_shift: bool,
    /// Spread of durations between people (sd of ln length), added to the training
    /// examples' spread in each duration prior.
    #[arg(long = "duration-spread", default_value_t = 0.0, value_name = "SD")]
    pub duration_spread: f64,
    /// Calibrate with one fold per subject (recording names subject_<N>_...) when the
    /// training recordings name several.
    #[arg(long = "subject-folds")]
    pub subject_folds: bool,
    /// Acceptance for a new person: fit the --all threshold and the open-world verifier on
    /// scores normalised over each observation's own candidates (median, MAD) instead of
    /// absolute scores (docs/generalise.md). Not for `watch`.
    #[arg(long = "score-norm")]
    pub score_norm: bool,
    /// How the open-world calibration searches the joint decoder's grammar grid: ascent (per
    /// keep, coordinate ascent and a joint move of the switch cost and chain bonus; about a
    /// fifteenth of the decodes) or full (every grammar at every keep: the grid's optimum;
    /// docs/performance.md).
    #[arg(long = "grammar-search", value_enum, default_value_t = actionspot::train::GrammarSearch::default())]
    pub grammar_search: actionspot::train::GrammarSearch,
    #[command(flatten)]
    pub pool: PoolArgs,
}

/// `--phmm-states`: what a model may hold (`model::limits`).
pub(crate) const PHMM_STATES: fn(&str) -> std::result::Result<usize, String> =
    ranges::count::<1, { actionspot::model::limits::MAX_PHMM_STATES }>;

/// The model parameters of `recognize`, which trains no pools (so takes no pool flags).
#[derive(clap::Args, Debug, Clone)]
pub struct ModelArgs {
    /// PSM bins N_s.
    #[arg(long = "states", default_value_t = defaults().psm_states, value_parser = ranges::count::<1, { actionspot::model::phase::MAX_BINS }>)]
    pub states: usize,
    /// PSM probability clamp epsilon.
    #[arg(long, default_value_t = defaults().epsilon)]
    pub epsilon: f64,
    /// PHMM states (reduced automatically for short examples).
    #[arg(long = "phmm-states", default_value_t = defaults().phmm_states, value_parser = PHMM_STATES)]
    pub phmm_states: usize,
}

/// Candidate pools of the combined extraction (also used by calibration during training).
/// Options, so a command that does not use them (`extract --mode paper`) can refuse them.
#[derive(clap::Args, Debug, Clone)]
pub struct PoolArgs {
    /// PSM windows kept after non-maximum suppression [default: 200].
    #[arg(long = "pool-size", value_parser = ranges::count::<1, { ranges::MAX_POOL }>)]
    pub pool_size: Option<usize>,
    /// NMS overlap limit (IoU) between kept PSM windows, in (0, 1] [default: 0.5].
    #[arg(long = "nms-iou")]
    pub nms_iou: Option<f64>,
    /// Windows kept per block of 1,024 starts and model: this many best by the combined score,
    /// plus this many best mutually distinct ones. Bounds the memory of long observations;
    /// `--all` and task decoding choose from what is kept [default: 64].
    #[arg(long = "pool-keep", value_parser = ranges::count::<1, { ranges::MAX_POOL }>)]
    pub pool_keep: Option<usize>,
}

impl PoolArgs {
    /// [`PoolArgs::config`], checked: what the library's runs take.
    pub(crate) fn checked(
        &self,
    ) -> Result<actionspot::params::Checked<actionspot::extract::pool::PoolConfig>> {
        actionspot::params::ParamGuard::check(self.config()?)
    }

    pub(crate) fn config(&self) -> Result<actionspot::extract::pool::PoolConfig> {
        let d = actionspot::extract::pool::PoolConfig::default();
        let cfg = actionspot::extract::pool::PoolConfig {
            psm_pool: self.pool_size.unwrap_or(d.psm_pool),
            nms_iou: self.nms_iou.unwrap_or(d.nms_iou),
            keep_per_block: self.pool_keep.unwrap_or(d.keep_per_block),
            ..d
        };
        if !(cfg.nms_iou > 0.0 && cfg.nms_iou <= 1.0) {
            return Err(Error::usage(format!(
                "--nms-iou must be in (0, 1], found {}",
                cfg.nms_iou
            )));
        }
        cfg.check_ref()?;
        Ok(cfg)
    }

    /// Whether any pool flag was given.
    pub(crate) fn given(&self) -> bool {
        self.pool_size.is_some() || self.nms_iou.is_some() || self.pool_keep.is_some()
    }
}

impl TrainArgs {
    pub(crate) fn config(&self) -> Result<TrainConfig> {
        let cfg = TrainConfig {
            psm_states: self.states,
            epsilon: self.epsilon,
            phmm_states: self.phmm_states,
            regularisation: actionspot::model::regularise::Regularisation {
                cov_shrink: self.cov_shrink,
                cov_floor: self.cov_floor,
                samples_per_state: self.samples_per_state,
            },
            augment: actionspot::data::augment::Augment {
                copies: self.augment,
                seed: self.augment_seed,
                ..Default::default()
            },
            calibration_shift: self
                .calibrate_shift
                .then_some(actionspot::data::augment::CALIBRATION_SHIFT),
            duration_spread: self.duration_spread,
            subject_folds: self.subject_folds,
            score_norm: self.score_norm,
            grammar_search: self.grammar_search,
        };
        cfg.check_ref()?;
        self.pool.config()?;
        Ok(cfg)
    }
}

//! What to find in an observation: a [`Method`], the one name for each extraction method,
//! parsed in one place ([`Method::from_name`]) for the CLI, Python and `evaluate`, and run by
//! [`crate::extract::Extractor`]. [`default_method`] is what `extract` runs when none is named.

use crate::error::{Error, Result};
use crate::extract::detection::Detection;
use crate::extract::paper::Ranking;
use crate::model::ActionModel;
use serde::Serialize;

/// What to find in an observation.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "method")]
pub enum Method {
    /// The paper's protocol (Section 3.1): the K best PSM windows, the best by the PHMM under
    /// `ranking` wins. One detection per model.
    Paper {
        /// How the PHMM ranks the K windows.
        ranking: Ranking,
        /// PSM windows per model rescored by the PHMM (the paper's K).
        k: usize,
    },
    /// The best PSM window alone (the paper's first stage). One detection per model.
    PsmOnly,
    /// An NMS-diverse PSM pool, best by the raw PHMM log-likelihood. One per model.
    Diverse,
    /// PSM + PHMM-grid pool, refined, best by the calibrated combined score. One per model,
    /// `accepted` when it passes the model's threshold.
    Combined,
    /// Every non-overlapping occurrence above each model's calibrated threshold.
    All,
    /// Task decoding: the best ordered segmentation of the observation into `task`'s actions
    /// (`decode`), with gaps of unrelated activity.
    Decode {
        /// The task whose models' actions are decoded (its name, as in the model files).
        task: String,
    },
    /// Open world (`openworld`): every model's candidates judged by its verifier (calibrated
    /// with negatives, background likelihood ratio); accepted ones compete across models for
    /// shared time. Needs models with open-world calibration (`train` with several tasks).
    Open,
    /// Joint decoding with every loaded model: the observation as any sequence of any task's
    /// action chains and background (`openworld::JointDecoder`). Needs open-world calibration.
    Joint,
    /// Evaluation ablation (`evaluate`'s open-world table, not in `--help`): `all`, then
    /// competition across models on the calibrated margin (score - threshold) / spread.
    AllCompete,
    /// Evaluation ablation: every model's candidates judged by its verifier, without the
    /// competition across models of `open`. `background: false` uses the verifier fitted
    /// without the background likelihood ratio, which only `evaluate` fits
    /// (`Extractor::with_open_worlds`).
    Verified {
        /// Whether the verifier uses the background likelihood ratio.
        background: bool,
    },
}

impl Method {
    /// The paper's protocol with its K and the paper's ranking.
    pub fn paper() -> Method {
        Method::Paper {
            ranking: crate::extract::DEFAULT_RANKING,
            k: crate::backend::search::DEFAULT_TOP_K,
        }
    }

    /// The method's name in tables and JSON (`paper_raw`, `paper_mean`, `psm_only`, `diverse`,
    /// `combined`, `all`, `decode`).
    pub fn name(&self) -> &'static str {
        match self {
            Method::Paper {
                ranking: Ranking::Raw,
                ..
            } => "paper_raw",
            Method::Paper {
                ranking: Ranking::Mean,
                ..
            } => "paper_mean",
            Method::PsmOnly => "psm_only",
            Method::Diverse => "diverse",
            Method::Combined => "combined",
            Method::All => "all",
            Method::Decode { .. } => "decode",
            Method::Open => "open",
            Method::Joint => "joint",
            Method::AllCompete => "all_compete",
            Method::Verified { background: true } => "verified",
            Method::Verified { background: false } => "verified_nobg",
        }
    }

    /// Whether the method answers one window per model whether or not it passes a threshold
    /// (the paper's, `psm_only`, `diverse`, `combined`); the others answer occurrences.
    pub fn one_per_model(&self) -> bool {
        matches!(
            self,
            Method::Paper { .. } | Method::PsmOnly | Method::Diverse | Method::Combined
        )
    }

    /// Whether the method is an ablation only `evaluate` reports (hidden from `--help`).
    pub fn is_ablation(&self) -> bool {
        matches!(self, Method::AllCompete | Method::Verified { .. })
    }

    /// The score the method ranks its detections by (average precision, overlaps between
    /// labels per frame): the PHMM log-likelihood for the paper's and `diverse`, the PSM
    /// score for `psm_only`, the calibrated score for `combined`, `all` and `decode`, the
    /// verifier margin for the open-world methods.
    pub fn rank_score(&self, d: &Detection) -> f64 {
        let score = d.score.unwrap_or(d.phmm_score);
        match self {
            Method::Paper { .. } | Method::Diverse => d.phmm_score,
            Method::PsmOnly => d.psm_score,
            Method::Combined | Method::All | Method::Decode { .. } => score,
            Method::AllCompete | Method::Verified { .. } | Method::Open | Method::Joint => {
                d.margin.unwrap_or(score)
            }
        }
    }

    /// A method from its name (`paper` is `paper_raw`); `decode` needs the task. The one
    /// parser of method names: the CLI's `--method`, Python's `method=` and `evaluate`.
    pub fn from_name(name: &str, k: usize, task: Option<&str>) -> Result<Method> {
        if matches!(name, "paper" | "paper_raw" | "paper_mean") {
            crate::backend::search::check_top_k(k)?;
        }
        Ok(match name {
            "paper" | "paper_raw" => Method::Paper {
                ranking: Ranking::Raw,
                k,
            },
            "paper_mean" => Method::Paper {
                ranking: Ranking::Mean,
                k,
            },
            "psm_only" => Method::PsmOnly,
            "diverse" => Method::Diverse,
            "combined" => Method::Combined,
            "all" => Method::All,
            "open" => Method::Open,
            "joint" => Method::Joint,
            "all_compete" => Method::AllCompete,
            "verified" => Method::Verified { background: true },
            "verified_nobg" => Method::Verified { background: false },
            "decode" => Method::Decode {
                task: task
                    .ok_or_else(|| Error::usage("method decode needs a task"))?
                    .to_string(),
            },
            other => {
                return Err(Error::usage(format!(
                    "unknown method {other:?} (paper, paper_mean, psm_only, diverse, combined, \
                     all, decode, open, joint)"
                )))
            }
        })
    }
}

/// The method `extract` runs when none is named: joint decoding (`Method::Joint`, the best
/// on a long observation of mixed work: README "Open world") when every model carries
/// open-world calibration, else the best window per model (`Method::Combined`) with the
/// reason it could not decode jointly.
pub fn default_method(models: &[&ActionModel]) -> (Method, Option<String>) {
    match models.iter().find(|m| {
        m.calibration
            .as_ref()
            .and_then(|c| c.open_world.as_ref())
            .is_none()
    }) {
        None if !models.is_empty() => (Method::Joint, None),
        None => (Method::Combined, Some("no models".into())),
        Some(m) => (
            Method::Combined,
            Some(format!(
                "model {}/{} has no open-world calibration (train the tasks together: `actionspot train DATASET`)",
                m.task, m.action
            )),
        ),
    }
}

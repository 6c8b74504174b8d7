//! `actionspot bench --extraction`: the whole extraction of one long observation, stage by
//! stage, on the CPU and (when there is one) the GPU.
//!
//! The observation is the shipped dataset's recordings (`synth --seed 2014`) laid end to end
//! and cut to `samples` (default 54,000 = 30 minutes at 30 Hz); the models are every action of
//! the five tasks (15), trained on all of it. Calibration does not change the work done, so the
//! models are trained without it (default weights) to keep the setup short. Stages:
//! `psm_pass` (tiled PSM search of all models), `pool_building` (NMS, PHMM grid, theta),
//! `phmm_rescoring` (batched forward of the pool), `refinement` (local grid, scored), and
//! `decoding` (the streaming decoder of each task fed every chunk, plus the per-model best and
//! `--all` occurrences), all summed over the chunks of one pass (`Extractor::time_pass`).

use actionspot::backend::Backend;
use actionspot::data::dataset::{NamedRecording, Task};
use actionspot::data::recording::Recording;
use actionspot::error::Result;
use actionspot::extract::pool::PoolConfig;
use actionspot::extract::Extractor;
use actionspot::model::ActionModel;
use actionspot::train::{train_task, TrainConfig};
use serde::Serialize;
use std::time::Instant;

/// 30 minutes at 30 Hz.
pub const DEFAULT_SAMPLES: usize = 54_000;

#[derive(Clone, Debug, Serialize)]
pub struct StageTimes {
    pub backend: String,
    pub samples: usize,
    pub models: usize,
    pub windows_scored: usize,
    /// Windows left in the pools after per-block retention (what decoding sees).
    pub windows_retained: usize,
    pub state_sample_updates: u64,
    pub psm_pass_s: f64,
    pub pool_building_s: f64,
    pub phmm_rescoring_s: f64,
    pub refinement_s: f64,
    pub decoding_s: f64,
    pub total_s: f64,
}

/// The shipped dataset as tasks, and one long observation made of its recordings.
pub fn workload(samples: usize) -> (Vec<Task>, Recording) {
    let mut tasks: Vec<Task> = Vec::new();
    for r in actionspot::data::synth::generate(actionspot::rng::DEFAULT_SEED) {
        let named = NamedRecording {
            name: r.name.clone(),
            path: format!("{}/{}.csv", r.task, r.name).into(),
            rec: r.rec,
        };
        match tasks.iter_mut().find(|t| t.name == r.task) {
            Some(t) => t.recordings.push(named),
            None => tasks.push(Task {
                name: r.task,
                recordings: vec![named],
            }),
        }
    }
    let (mut t, mut ev, mut xyz) = (Vec::new(), Vec::new(), Vec::new());
    'outer: loop {
        for task in &tasks {
            for r in &task.recordings {
                for k in 0..r.rec.len() {
                    if t.len() == samples {
                        break 'outer;
                    }
                    t.push(t.len() as f64 / 30.0);
                    ev.push(r.rec.event[k]);
                    xyz.push(r.rec.xyz[k]);
                }
            }
        }
    }
    let labels = vec![None; t.len()];
    let long = Recording::new(t, ev, xyz, &labels)
        .expect("concatenated shipped recordings meet the data contract");
    (tasks, long)
}

/// Every action model of every task, trained on all recordings (no calibration).
pub fn models(tasks: &[Task], cfg: &TrainConfig) -> Result<Vec<(String, Vec<ActionModel>)>> {
    tasks
        .iter()
        .map(|task| {
            let all: Vec<usize> = (0..task.recordings.len()).collect();
            Ok((task.name.clone(), train_task(task, &all, cfg)?.0))
        })
        .collect()
}

/// Run the whole extraction once, timing each stage.
pub fn run(
    backend: &dyn Backend,
    rec: &Recording,
    by_task: &[(String, Vec<ActionModel>)],
    cfg: &PoolConfig,
) -> Result<StageTimes> {
    let ex = Extractor::new(by_task.iter().flat_map(|(_, ms)| ms), backend, cfg.clone())?;
    let start = Instant::now();
    let pass = ex.time_pass(rec)?;
    let (times, decoding_s) = (pass.pool, pass.decoding_s);

    Ok(StageTimes {
        backend: backend.name(),
        samples: rec.len(),
        models: ex.models().len(),
        windows_scored: times.windows_scored,
        windows_retained: times.windows_retained,
        state_sample_updates: times.state_sample_updates,
        psm_pass_s: times.psm_pass_s,
        pool_building_s: times.pool_building_s,
        phmm_rescoring_s: times.phmm_rescoring_s,
        refinement_s: times.refinement_s,
        decoding_s,
        total_s: start.elapsed().as_secs_f64(),
    })
}

/// A plain-text table of stage times, one column per backend.
pub fn table(rows: &[StageTimes]) -> String {
    let mut s = String::new();
    let Some(first) = rows.first() else {
        return s;
    };
    s.push_str(&format!(
        "Extraction of one observation of {} samples with {} models ({} windows scored, {} retained, {:.3e} state-sample updates)\n\n",
        first.samples, first.models, first.windows_scored, first.windows_retained, first.state_sample_updates as f64
    ));
    s.push_str(&format!("{:<16}", "stage (s)"));
    for r in rows {
        s.push_str(&format!(
            " {:>28}",
            r.backend.chars().take(28).collect::<String>()
        ));
    }
    s.push('\n');
    type Stage = (&'static str, fn(&StageTimes) -> f64);
    let stages: [Stage; 6] = [
        ("psm_pass", |r| r.psm_pass_s),
        ("pool_building", |r| r.pool_building_s),
        ("phmm_rescoring", |r| r.phmm_rescoring_s),
        ("refinement", |r| r.refinement_s),
        ("decoding", |r| r.decoding_s),
        ("total", |r| r.total_s),
    ];
    for (name, f) in stages {
        s.push_str(&format!("{name:<16}"));
        for r in rows {
            s.push_str(&format!(" {:>28.3}", f(r)));
        }
        s.push('\n');
    }
    s
}

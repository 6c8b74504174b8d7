//! Unsupervised adaptation (`extract::adapt`): on an observation made from a training person's
//! recording by a known height change and tempo, the estimator recovers both from the true
//! segments; the prior, the tempo's effect on the models, determinism, and the identity when
//! there is nothing to adapt to. Recordings are passed without labels: the API takes none.
//! Through the first pass's own segments: with open-world models the verified first pass
//! recovers the height where the windows' first pass did not (docs/generalise.md).

use actionspot::backend::cpu::Cpu;
use actionspot::data::dataset::{NamedRecording, Task};
use actionspot::data::recording::Recording;
use actionspot::extract::pool::PoolConfig;
use actionspot::extract::{AdaptOptions, Adaptation, Detection, Extractor, Method};
use actionspot::model::ActionModel;

/// Uncalibrated models of one synthetic task trained on its first four recordings, and two
/// further recordings of the same person, labels stripped.
fn setup() -> (Vec<ActionModel>, Vec<Recording>) {
    let (models, _, held) = setup_labelled();
    (models, held)
}

/// As `setup`, with the held-out recordings' labelled originals (for the tests' own
/// segments; the adaptation never sees them).
fn setup_labelled() -> (Vec<ActionModel>, Vec<Recording>, Vec<Recording>) {
    let synth = actionspot::data::synth::generate(5);
    let cfg = actionspot::train::TrainConfig {
        phmm_states: 8,
        ..Default::default()
    };
    let recs: Vec<NamedRecording> = synth
        .iter()
        .filter(|r| r.task == "milk_pouring")
        .take(6)
        .map(|r| NamedRecording {
            name: r.name.clone(),
            path: "x".into(),
            rec: r.rec.clone(),
        })
        .collect();
    let labelled: Vec<Recording> = recs[4..].iter().map(|r| r.rec.clone()).collect();
    let held: Vec<Recording> = labelled.iter().map(unlabelled).collect();
    let task = Task {
        name: "milk_pouring".into(),
        recordings: recs,
    };
    let models = actionspot::train::train_task(&task, &[0, 1, 2, 3], &cfg)
        .unwrap()
        .0;
    (models, labelled, held)
}

/// Each model's true occurrences in `truth` as segments, `scale` times as long (from the
/// same start), for the estimator alone.
fn segments(models: &[ActionModel], truth: &Recording, scale: f64) -> Vec<Detection> {
    let mut out = Vec::new();
    for (i, m) in models.iter().enumerate() {
        for run in truth.runs_of(&m.action) {
            let start = ((run.start as f64) * scale).round() as usize;
            let end = ((run.end as f64) * scale).round() as usize;
            out.push(Detection {
                task: m.task.clone(),
                action: m.action.clone(),
                model: i,
                start,
                end,
                start_s: 0.0,
                end_s: 0.0,
                psm_score: 0.0,
                phmm_score: 0.0,
                phmm_mean: 0.0,
                channel_score: None,
                score: None,
                margin: None,
                accepted: true,
                confidence: None,
            });
        }
    }
    out
}

#[test]
fn on_the_true_segments_a_known_height_and_tempo_are_recovered() {
    let (models, truth, held) = setup_labelled();
    let refs: Vec<&ActionModel> = models.iter().collect();
    let opts = AdaptOptions {
        prior_samples: 0.0,
        tempo_prior: 0.0,
        ..Default::default()
    };
    // Measured: 4.8-5.0 cm of the 6, and ln 0.7 to within 0.01, relative to what the
    // person's own recording reads (itself up to 11 cm along x, where W is near I and a
    // shift changes little, and -0.10 to +0.15 in tempo).
    for (t, rec) in truth.iter().zip(&held) {
        let own = Adaptation::estimate(&refs, rec, &segments(&models, t, 1.0), &opts);
        let up = shifted(rec, [0.0, 0.0, 0.06]);
        let a = Adaptation::estimate(&refs, &up, &segments(&models, t, 1.0), &opts);
        let fast = faster(rec, 0.7);
        let f = Adaptation::estimate(&refs, &fast, &segments(&models, t, 0.7), &opts);
        assert!(
            (a.shift[2] - own.shift[2] + 0.06).abs() < 0.02,
            "{a:?} {own:?}"
        );
        assert!(
            (f.tempo - own.tempo - 0.7f64.ln()).abs() < 0.05,
            "{f:?} {own:?}"
        );
    }
}

fn unlabelled(r: &Recording) -> Recording {
    Recording::new(r.t.clone(), r.event.clone(), r.xyz.clone(), &[]).unwrap()
}

/// `rec` played `1 / f` times faster (every sample at time i / f of the original, nearest).
fn faster(rec: &Recording, f: f64) -> Recording {
    let n = ((rec.len() as f64) * f).round() as usize;
    let src = |i: usize| (((i as f64) / f).round() as usize).min(rec.len() - 1);
    let t = (0..n).map(|i| rec.t[0] + i as f64 / 30.0).collect();
    // An event anywhere in the samples dropped is kept on the one kept.
    let event = (0..n)
        .map(|i| {
            let (a, b) = (src(i), src(i + 1).max(src(i) + 1).min(rec.len()));
            rec.event[a..b].iter().any(|&e| e)
        })
        .collect();
    let xyz = (0..n).map(|i| rec.xyz[src(i)]).collect();
    Recording::new(t, event, xyz, &[]).unwrap()
}

fn adaptation(models: &[ActionModel], rec: &Recording, opts: AdaptOptions) -> Adaptation {
    Extractor::new(models, &Cpu, PoolConfig::default())
        .unwrap()
        .with_adapt(Some(opts))
        .adaptation(rec)
        .unwrap()
}

/// `rec` with every position moved by `v`.
fn shifted(rec: &Recording, v: [f64; 3]) -> Recording {
    let xyz = rec
        .xyz
        .iter()
        .map(|p| [p[0] + v[0], p[1] + v[1], p[2] + v[2]])
        .collect();
    Recording::new(rec.t.clone(), rec.event.clone(), xyz, &[]).unwrap()
}

#[test]
fn the_tempo_moves_the_duration_prior_and_widens_the_bounds() {
    let (models, _) = setup();
    for tempo in [-0.3, 0.3] {
        let a = Adaptation {
            tempo,
            ..Adaptation::identity()
        };
        for m in &models {
            let b = a.apply_model(m);
            assert!((b.duration.log_mean - m.duration.log_mean - tempo).abs() < 1e-12);
            if tempo < 0.0 {
                assert!(b.min_len < m.min_len && b.max_len == m.max_len, "{b:?}");
            } else {
                assert!(b.min_len == m.min_len && b.max_len > m.max_len, "{b:?}");
            }
        }
    }
}

#[test]
fn the_prior_pulls_toward_the_identity() {
    let (models, held) = setup();
    let obs = shifted(&held[0], [0.0, 0.0, 0.06]);
    let with = |prior_samples, min_samples| {
        adaptation(
            &models,
            &obs,
            AdaptOptions {
                prior_samples,
                min_samples,
                ..Default::default()
            },
        )
        .shift[2]
    };
    let (free, some, heavy) = (with(0.0, 60), with(1000.0, 60), with(1e9, 60));
    assert!(free < -0.01, "{free}");
    assert!(free < some && some < heavy, "{free} {some} {heavy}");
    assert!(heavy.abs() < 1e-3, "{heavy}");
    // Too few samples to trust: the identity.
    assert_eq!(with(0.0, usize::MAX), 0.0);
}

#[test]
fn adapting_is_deterministic_and_a_second_pass_runs_every_method() {
    let (models, held) = setup();
    let ex = Extractor::new(&models, &Cpu, PoolConfig::default())
        .unwrap()
        .with_adapt(Some(AdaptOptions::default()));
    let obs = faster(&shifted(&held[0], [0.0, 0.0, 0.05]), 0.8);
    assert_eq!(ex.adaptation(&obs).unwrap(), ex.adaptation(&obs).unwrap());
    let methods = [Method::Combined, Method::All, Method::paper()];
    let a = ex.run_many(&obs, &methods).unwrap();
    assert_eq!(a, ex.run_many(&obs, &methods).unwrap());
    assert_eq!(a.len(), 3);
    // Adapting changes what the combined windows see.
    let plain = Extractor::new(&models, &Cpu, PoolConfig::default())
        .unwrap()
        .run_many(&obs, &methods)
        .unwrap();
    assert_ne!(a[0], plain[0]);
}

#[test]
fn nothing_to_adapt_to_is_the_identity() {
    let (models, held) = setup();
    let refs: Vec<&ActionModel> = models.iter().collect();
    let rec = &held[0];
    let none = Adaptation::estimate(&refs, rec, &[], &AdaptOptions::default());
    assert!(none.is_identity() && none.segments == 0);
    assert_eq!(none.apply_recording(rec), *rec);
    assert_eq!(none.apply_model(&models[0]), models[0]);
    // A segment past the end or of a model that is not there is skipped, not a panic.
    let ex = Extractor::new(&models, &Cpu, PoolConfig::default()).unwrap();
    let mut d = ex.run(rec, &Method::Combined).unwrap().remove(0);
    d.end = rec.len() + 5;
    let mut e = d.clone();
    e.model = 99;
    let skipped = Adaptation::estimate(&refs, rec, &[d, e], &AdaptOptions::default());
    assert!(skipped.is_identity() && skipped.segments == 0);
    // An observation shorter than a model's shortest window: the extractor's error, adapted
    // or not.
    let short = Recording::new(
        rec.t[..3].to_vec(),
        rec.event[..3].to_vec(),
        rec.xyz[..3].to_vec(),
        &[],
    )
    .unwrap();
    let adapted = ex.with_adapt(Some(AdaptOptions::default()));
    assert!(adapted.run(&short, &Method::Combined).is_err());
    assert!(adapted.adaptation(&short).is_err());
}

/// Models of two synthetic tasks (milk_pouring, box_opening), each trained and calibrated on
/// its first four recordings, then calibrated together with negatives (open world, as `train`
/// with several tasks), and milk_pouring's next two recordings, labelled (for the tests' own
/// truth) and unlabelled (what the adaptation sees).
fn setup_open() -> (Vec<ActionModel>, Vec<Recording>, Vec<Recording>) {
    use actionspot::extract::open_calibrate::{self, TaskTraining};
    use actionspot::params::ParamGuard;
    let synth = actionspot::data::synth::generate(5);
    let cfg = actionspot::train::TrainConfig {
        phmm_states: 8,
        ..Default::default()
    };
    let pool = PoolConfig::default().check().unwrap();
    let tasks: Vec<Task> = ["box_opening", "milk_pouring"]
        .iter()
        .map(|name| {
            let recs = synth
                .iter()
                .filter(|r| r.task == *name)
                .take(6)
                .map(|r| (r.name.clone(), r.rec.clone()))
                .collect();
            Task::from_recordings(name, recs).unwrap()
        })
        .collect();
    let train = [0, 1, 2, 3];
    let trained: Vec<_> = tasks
        .iter()
        .map(|t| {
            actionspot::extract::calibrate::train_calibrated_cv(
                &Cpu,
                t,
                &train,
                &cfg,
                &pool,
                1,
                &mut |_| {},
                &Default::default(),
            )
            .unwrap()
        })
        .collect();
    let training: Vec<TaskTraining> = tasks
        .iter()
        .zip(&trained)
        .map(|(task, (models, _, cv))| TaskTraining {
            task,
            train: &train,
            models,
            cv,
        })
        .collect();
    let fitted = open_calibrate::calibrate(
        &Cpu,
        &training,
        &pool,
        Default::default(),
        1,
        &Default::default(),
    )
    .unwrap();
    let mut models = Vec::new();
    for ((ms, _, _), per_model) in trained.into_iter().zip(fitted) {
        for (mut m, [open, _]) in ms.into_iter().zip(per_model) {
            m.calibration.as_mut().unwrap().open_world = Some(open);
            models.push(m);
        }
    }
    let labelled: Vec<Recording> = tasks[1].recordings[4..]
        .iter()
        .map(|r| r.rec.clone())
        .collect();
    let held = labelled.iter().map(unlabelled).collect();
    (models, labelled, held)
}

/// What an adaptation under `opts` reads on `rec` raised by 6 cm and on `rec` played at
/// x0.7, each relative to `rec` itself, every estimate from `ex`'s own first pass: (rise,
/// ln tempo).
fn recovered(ex: &Extractor, rec: &Recording, opts: &AdaptOptions) -> (f64, f64) {
    let est = |r: &Recording| {
        let s = ex.first_pass(r, opts).unwrap();
        Adaptation::estimate(ex.models(), r, &s, opts)
    };
    let own = est(rec);
    let up = est(&shifted(rec, [0.0, 0.0, 0.06]));
    let fast = est(&faster(rec, 0.7));
    (own.shift[2] - up.shift[2], fast.tempo - own.tempo)
}

#[test]
fn the_verified_first_pass_recovers_a_known_height_where_the_windows_did_not() {
    use actionspot::extract::FirstPass;
    let (models, _, held) = setup_open();
    let ex = Extractor::new(&models, &Cpu, PoolConfig::default()).unwrap();
    let with = |first_pass| AdaptOptions {
        first_pass,
        ..Default::default()
    };
    // Measured (docs/generalise.md): 5.0 and 5.8 cm of the 6, ln tempo -0.15 and -0.13 of
    // -0.36, against 1.3 and 2.4 cm, -0.09 and +0.02 from the windows. The tolerance is the
    // true segments' test's.
    let mut windows_missed = false;
    for rec in &held {
        let (rise, tempo) = recovered(&ex, rec, &with(FirstPass::Verified));
        assert!((rise - 0.06).abs() < 0.02, "{rise}");
        assert!(tempo < 0.0, "{tempo}");
        let (rise, _) = recovered(&ex, rec, &with(FirstPass::Windows));
        windows_missed |= (rise - 0.06).abs() >= 0.02;
    }
    assert!(windows_missed);
}

#[test]
fn without_open_world_calibration_the_first_pass_is_the_windows() {
    use actionspot::extract::FirstPass;
    let (models, held) = setup();
    let ex = Extractor::new(&models, &Cpu, PoolConfig::default()).unwrap();
    let fp = |first_pass| {
        let opts = AdaptOptions {
            first_pass,
            ..Default::default()
        };
        ex.first_pass(&held[0], &opts).unwrap()
    };
    let windows = fp(FirstPass::Windows);
    assert!(!windows.is_empty());
    assert_eq!(fp(FirstPass::Verified), windows);
}

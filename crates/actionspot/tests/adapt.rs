//! Unsupervised adaptation (`extract::adapt`): the map and tempo it estimates on an observation
//! made from a training person's recording by a known map, identity on the person's own data,
//! deterministic, and identity when there is nothing to adapt to. Recordings are passed without
//! labels: the API takes none.

use actionspot::backend::cpu::Cpu;
use actionspot::data::dataset::{NamedRecording, Task};
use actionspot::data::recording::Recording;
use actionspot::extract::pool::PoolConfig;
use actionspot::extract::{AdaptOptions, Adaptation, Extractor, Method};
use actionspot::model::ActionModel;

/// Uncalibrated models of one synthetic task trained on its first four recordings, and two
/// further recordings of the same person, labels stripped.
fn setup() -> (Vec<ActionModel>, Vec<Recording>) {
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
    let held: Vec<Recording> = recs[4..].iter().map(|r| unlabelled(&r.rec)).collect();
    let task = Task {
        name: "milk_pouring".into(),
        recordings: recs,
    };
    let models = actionspot::train::train_task(&task, &[0, 1, 2, 3], &cfg)
        .unwrap()
        .0;
    (models, held)
}

fn unlabelled(r: &Recording) -> Recording {
    Recording::new(r.t.clone(), r.event.clone(), r.xyz.clone(), &[]).unwrap()
}

/// `rec` with positions `o + S (x - o)`, o its mean.
fn mapped(rec: &Recording, s: [[f64; 3]; 3]) -> Recording {
    let n = rec.len() as f64;
    let o = [0, 1, 2].map(|k| rec.xyz.iter().map(|p| p[k]).sum::<f64>() / n);
    let xyz = rec
        .xyz
        .iter()
        .map(|p| {
            let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
            [0, 1, 2].map(|r| o[r] + s[r][0] * d[0] + s[r][1] * d[1] + s[r][2] * d[2])
        })
        .collect();
    Recording::new(rec.t.clone(), rec.event.clone(), xyz, &[]).unwrap()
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

fn rot_scale(deg: f64, s: f64) -> [[f64; 3]; 3] {
    let (sn, c) = deg.to_radians().sin_cos();
    [[s * c, -s * sn, 0.0], [s * sn, s * c, 0.0], [0.0, 0.0, s]]
}

/// Frobenius distance of `a * b` from the identity.
fn off_identity(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> f64 {
    let mut d = 0.0;
    for r in 0..3 {
        for c in 0..3 {
            let v: f64 = (0..3).map(|k| a[r][k] * b[k][c]).sum();
            let want = if r == c { 1.0 } else { 0.0 };
            d += (v - want).powi(2);
        }
    }
    d.sqrt()
}

fn adaptation(models: &[ActionModel], rec: &Recording, opts: AdaptOptions) -> Adaptation {
    Extractor::new(models, &Cpu, PoolConfig::default())
        .unwrap()
        .with_adapt(Some(opts))
        .adaptation(rec)
        .unwrap()
}

#[test]
fn a_known_rotation_and_scale_is_recovered() {
    let (models, held) = setup();
    let opts = AdaptOptions {
        prior_samples: 0.0,
        ..Default::default()
    };
    for rec in &held {
        let own = adaptation(&models, rec, opts);
        let s = rot_scale(20.0, 1.25);
        let a = adaptation(&models, &mapped(rec, s), opts);
        assert!(a.samples >= opts.min_samples, "{a:?}");
        // The estimate undoes the map far better than leaving it alone does (the
        // identity's distance here is about 0.5), to within what the person's own data
        // shows.
        let undone = off_identity(&a.transform, &s);
        let left = off_identity(&Adaptation::identity().transform, &s);
        let own_err = off_identity(&own.transform, &Adaptation::identity().transform);
        assert!(
            undone < 0.12 + own_err && undone < 0.5 * left,
            "undone {undone}, left {left}, own {own_err}: {a:?}"
        );
    }
}

#[test]
fn the_prior_pulls_toward_the_identity() {
    let (models, held) = setup();
    let s = rot_scale(20.0, 1.25);
    let obs = mapped(&held[0], s);
    let free = adaptation(
        &models,
        &obs,
        AdaptOptions {
            prior_samples: 0.0,
            ..Default::default()
        },
    );
    let heavy = adaptation(
        &models,
        &obs,
        AdaptOptions {
            prior_samples: 1e6,
            ..Default::default()
        },
    );
    let i = Adaptation::identity().transform;
    assert!(off_identity(&heavy.transform, &i) < 0.01, "{heavy:?}");
    assert!(off_identity(&free.transform, &i) > 0.1, "{free:?}");
    // Too few samples to trust: the identity.
    let few = adaptation(
        &models,
        &obs,
        AdaptOptions {
            min_samples: usize::MAX,
            ..Default::default()
        },
    );
    assert_eq!(few.transform, i);
}

#[test]
fn a_faster_person_gets_a_negative_tempo_and_the_own_person_about_none() {
    let (models, held) = setup();
    let opts = AdaptOptions {
        tempo_prior: 0.0,
        ..Default::default()
    };
    for rec in &held {
        let own = adaptation(&models, rec, opts);
        let fast = adaptation(&models, &faster(rec, 0.7), opts);
        // ln 0.7 = -0.36; the first pass's windows lean toward the models' own durations.
        assert!(own.tempo.abs() < 0.15, "own {own:?}");
        assert!(
            fast.tempo < own.tempo - 0.15 && fast.tempo > -0.6,
            "fast {fast:?}, own {own:?}"
        );
        let m = fast.apply_model(&models[0]);
        assert!((m.duration.log_mean - models[0].duration.log_mean - fast.tempo).abs() < 1e-12);
        assert!(m.min_len <= models[0].min_len && m.max_len == models[0].max_len);
    }
}

#[test]
fn the_training_person_is_left_about_as_they_are() {
    let (models, held) = setup();
    for rec in &held {
        let a = adaptation(&models, rec, AdaptOptions::default());
        let d = off_identity(&a.transform, &Adaptation::identity().transform);
        assert!(d < 0.15, "{a:?}");
    }
}

#[test]
fn adapting_is_deterministic_and_a_second_pass_runs_every_method() {
    let (models, held) = setup();
    let ex = Extractor::new(&models, &Cpu, PoolConfig::default())
        .unwrap()
        .with_adapt(Some(AdaptOptions::default()));
    let obs = mapped(&held[0], rot_scale(15.0, 1.1));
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

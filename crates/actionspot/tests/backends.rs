//! One test body per kernel property, stamped for every backend by `on_every_backend!`: the
//! CPU (checked against the brute-force definition where inputs are small) and the GPU on the
//! software adapter (checked against the CPU oracle: identical PSM candidates and score bits,
//! PHMM log-likelihoods within `PHMM_REL_TOL`).
//!
//! GPU tests share one device. Without a software adapter they print why and pass, unless
//! `ACTIONSPOT_REQUIRE_GPU=1`. `ACTIONSPOT_TEST_ADAPTER=hardware` runs them on a real GPU
//! instead (see scripts/gpu-check.sh).

use actionspot::backend::cpu::Cpu;
use actionspot::backend::gpu::{psm_search::psm_search_with_budget, Gpu, GpuRequest};
use actionspot::backend::search::{brute_force, Candidate, SearchSpec, TILE_STARTS};
use actionspot::backend::{Backend, EndStates, Window};
use actionspot::error::Error;
use actionspot::model::phmm::{theta_of, Phmm};
use actionspot::model::psm::Psm;
use actionspot::testkit;
use std::sync::OnceLock;

/// Relative tolerance of GPU (f32) vs CPU (f64) forward log-likelihoods, relative to
/// max(|cpu|, 1).
const PHMM_REL_TOL: f64 = 1e-4;

/// A skipped GPU test says so in the normal test output: written to stderr directly, past the
/// test harness's capture (which hides `eprintln!` of a passing test).
fn skipped(test: &str) {
    use std::io::Write;
    let _ = writeln!(
        std::io::stderr(),
        "SKIPPED gpu_software::{test}: no GPU adapter"
    );
}

fn gpu() -> Option<&'static Gpu> {
    static GPU: OnceLock<Option<Gpu>> = OnceLock::new();
    GPU.get_or_init(|| {
        if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
            // lavapipe warns without it; a private directory silences it.
            let dir = std::env::temp_dir().join(format!("actionspot-xdg-{}", std::process::id()));
            if std::fs::create_dir_all(&dir).is_ok() {
                std::env::set_var("XDG_RUNTIME_DIR", dir);
            }
        }
        let req = match std::env::var("ACTIONSPOT_TEST_ADAPTER").as_deref() {
            Ok("hardware") => GpuRequest::Hardware,
            _ => GpuRequest::Software,
        };
        let require = std::env::var("ACTIONSPOT_REQUIRE_GPU").as_deref() == Ok("1");
        match Gpu::new(req) {
            Ok(g) => {
                eprintln!("GPU tests run on {}", g.name());
                Some(g)
            }
            Err(e) if require => panic!("ACTIONSPOT_REQUIRE_GPU=1 but no adapter: {e}"),
            Err(e) => {
                let _ = std::io::Write::write_fmt(
                    &mut std::io::stderr(),
                    format_args!("SKIPPED GPU tests: {e}\n"),
                );
                None
            }
        }
    })
    .as_ref()
}

macro_rules! on_every_backend {
    ($($name:ident),* $(,)?) => {
        mod cpu {
            $(#[test] fn $name() { super::$name(&super::Cpu); })*
        }
        mod gpu_software {
            $(#[test] fn $name() {
                match super::gpu() {
                    Some(g) => super::$name(g),
                    None => super::skipped(stringify!($name)),
                }
            })*
        }
    };
}

on_every_backend!(
    psm_random_inputs,
    psm_ties_everywhere,
    psm_empty_bins_and_fixed_length,
    psm_bounds_and_tiles,
    psm_several_models_one_call,
    psm_k_beyond_subsequences,
    psm_adversarial_patterns,
    psm_errors,
    psm_tiled_pools,
    phmm_ragged_windows,
);

fn key(v: &[Candidate]) -> Vec<(usize, usize, u64)> {
    v.iter()
        .map(|c| (c.start, c.end, c.score.to_bits()))
        .collect()
}

/// `b`'s lists equal the CPU oracle's; on small inputs also the brute-force definition.
fn check(b: &dyn Backend, events: &[bool], specs: &[SearchSpec], what: &str) {
    let got = b
        .psm_search(events, specs)
        .unwrap_or_else(|e| panic!("{what}: {e}"));
    let want = Cpu
        .psm_search(events, specs)
        .unwrap_or_else(|e| panic!("{what}: {e}"));
    assert_eq!(got.len(), specs.len(), "{what}");
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_eq!(
            key(g),
            key(w),
            "{what}: model {i} differs from the CPU oracle"
        );
        if events.len() <= 400 {
            let bf = brute_force(events, &specs[i]);
            assert_eq!(
                key(g),
                key(&bf),
                "{what}: model {i} differs from brute force"
            );
        }
    }
}

fn spec(psm: &Psm, min_len: usize, max_len: usize, k: usize) -> SearchSpec<'_> {
    SearchSpec {
        psm,
        min_len,
        max_len,
        k,
    }
}

fn psm_random_inputs(b: &dyn Backend) {
    for (t, ns, seed) in [(300, 5, 1), (3_000, 10, 2), (2_345, 16, 3)] {
        let ev = testkit::events(t, 0.03, seed);
        let psm = testkit::psm(ns, seed + 10);
        check(
            b,
            &ev,
            &[spec(&psm, 20, 300, 30)],
            &format!("random T={t} Ns={ns}"),
        );
    }
    let ev = testkit::events(300, 0.05, 9);
    let psm = testkit::psm(7, 9);
    check(b, &ev, &[spec(&psm, 2, 300, 100)], "random all lengths");
}

fn psm_ties_everywhere(b: &dyn Backend) {
    let psm = testkit::psm(8, 4);
    for (what, ev) in [
        ("no events", vec![false; 1_000]),
        ("all events", vec![true; 1_000]),
    ] {
        check(b, &ev, &[spec(&psm, 2, 1_000, 50)], what);
        check(b, &ev, &[spec(&psm, 2, 1_000, 256)], what);
    }
    // Equal p in every bin: every mask with the same event count ties.
    let flat = Psm::new(0.01, vec![0.4; 6]).unwrap_or_else(|e| panic!("{e}"));
    check(
        b,
        &testkit::events(700, 0.1, 5),
        &[spec(&flat, 2, 200, 200)],
        "flat psm",
    );
}

fn psm_empty_bins_and_fixed_length(b: &dyn Backend) {
    let ev = testkit::events(500, 0.1, 6);
    let psm = testkit::psm(12, 6);
    check(b, &ev, &[spec(&psm, 2, 11, 40)], "lengths below Ns");
    check(b, &ev, &[spec(&psm, 7, 7, 30)], "min = max");
    check(b, &ev, &[spec(&psm, 2, 2, 30)], "length 2 only");
    check(b, &ev, &[spec(&psm, 500, 500, 5)], "length T only");
}

fn psm_bounds_and_tiles(b: &dyn Backend) {
    // T not a multiple of 256, bounds at 2 and T, several length chunks.
    let ev = testkit::events(777, 0.04, 7);
    let psm = testkit::psm(10, 7);
    check(b, &ev, &[spec(&psm, 2, 777, 64)], "T=777 all lengths");
    check(
        b,
        &ev,
        &[spec(&psm, 2, 10_000, 64)],
        "max above T is clamped",
    );
    let ev = testkit::events(2_100, 0.02, 8);
    check(b, &ev, &[spec(&psm, 2, 2_100, 30)], "T=2100 all lengths");
    // Many start tiles.
    let ev = testkit::events(60_001, 0.03, 9);
    check(b, &ev, &[spec(&psm, 20, 100, 30)], "T=60001");
}

fn psm_several_models_one_call(b: &dyn Backend) {
    let ev = testkit::events(1_500, 0.03, 10);
    let psms: Vec<Psm> = [3, 10, 16, 1, 10]
        .iter()
        .map(|&ns| testkit::psm(ns, ns as u64))
        .collect();
    let specs = [
        spec(&psms[0], 2, 40, 1),
        spec(&psms[1], 20, 600, 30),
        spec(&psms[2], 100, 1_500, 256),
        spec(&psms[3], 2, 1_500, 17),
        spec(&psms[4], 300, 310, 0),
    ];
    check(b, &ev, &specs, "five models");
}

fn psm_k_beyond_subsequences(b: &dyn Backend) {
    let ev = testkit::events(20, 0.2, 11);
    let psm = testkit::psm(4, 11);
    // 190 subsequences, K = 256 (GPU path) and K = 1000 (beyond the GPU's K: CPU twin).
    check(b, &ev, &[spec(&psm, 2, 20, 256)], "K=256 > count");
    check(b, &ev, &[spec(&psm, 2, 20, 1_000)], "K=1000 > count");
    let ev = testkit::events(300, 0.05, 12);
    check(b, &ev, &[spec(&psm, 2, 300, 1_000)], "K=1000");
}

fn psm_adversarial_patterns(b: &dyn Backend) {
    let psm = testkit::psm(9, 13);
    let mut edges = vec![false; 600];
    edges[0] = true;
    edges[599] = true;
    check(b, &edges, &[spec(&psm, 2, 600, 100)], "events at both ends");
    let periodic: Vec<bool> = (0..1_000).map(|k| k % 37 == 0).collect();
    check(b, &periodic, &[spec(&psm, 10, 400, 128)], "periodic");
    let alternating: Vec<bool> = (0..513).map(|k| k % 2 == 0).collect();
    check(b, &alternating, &[spec(&psm, 2, 513, 256)], "alternating");
    // A small out budget forces several dispatches per search (GPU only).
    if let Some(g) = gpu() {
        let ev = testkit::events(5_000, 0.03, 14);
        let psm2 = testkit::psm(10, 14);
        let specs = [spec(&psm, 20, 1_300, 30), spec(&psm2, 2, 200, 256)];
        let got = psm_search_with_budget(g, &ev, &specs, 64 * 1024)
            .unwrap_or_else(|e| panic!("{e}"))
            .0;
        let want = Cpu
            .psm_search(&ev, &specs)
            .unwrap_or_else(|e| panic!("{e}"));
        for (gv, wv) in got.iter().zip(&want) {
            assert_eq!(key(gv), key(wv), "multi-dispatch");
        }
    }
}

fn psm_errors(b: &dyn Backend) {
    let ev = testkit::events(100, 0.1, 15);
    let psm = testkit::psm(5, 15);
    for (lo, hi) in [(1, 10), (20, 10), (101, 200)] {
        assert!(matches!(
            b.psm_search(&ev, &[spec(&psm, lo, hi, 5)]),
            Err(Error::Usage(_))
        ));
    }
    assert!(matches!(
        b.psm_search(&[], &[spec(&psm, 2, 5, 5)]),
        Err(Error::Usage(_))
    ));
    let big = testkit::psm(20, 16);
    let r = b.psm_search(&ev, &[spec(&big, 2, 50, 5)]);
    if b.name().starts_with("gpu") {
        assert!(
            matches!(r, Err(Error::Gpu(_))),
            "Ns = 20 must be a clear GPU error"
        );
    } else {
        assert!(r.is_ok());
    }
}

/// A 7-state model with band 2 and two possible initial states.
/// Per tile of 256 starts, the tile's best K, by definition: brute force over the tile's starts.
fn tiled_by_definition(events: &[bool], spec: &SearchSpec) -> Vec<Candidate> {
    let all = brute_force(
        events,
        &SearchSpec {
            k: usize::MAX,
            ..*spec
        },
    );
    let n_tiles = (events.len() + 1 - spec.min_len).div_ceil(TILE_STARTS);
    (0..n_tiles)
        .flat_map(|i| {
            all.iter()
                .filter(|c| c.start / TILE_STARTS == i)
                .take(spec.k)
                .copied()
                .collect::<Vec<_>>()
        })
        .collect()
}

fn psm_tiled_pools(b: &dyn Backend) {
    for (t, ns, lo, hi, k, seed) in [
        (700, 10, 5, 120, 4, 1),
        (257, 6, 2, 257, 3, 2),
        (600, 10, 40, 40, 1, 3),
        (520, 4, 2, 30, 300, 4),
    ] {
        let ev = testkit::events(t, 0.05, seed);
        let psm = testkit::psm(ns, seed + 20);
        let sp = spec(&psm, lo, hi, k);
        let got = b
            .psm_search_tiled(&ev, &[sp])
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            key(&got[0]),
            key(&tiled_by_definition(&ev, &sp)),
            "tiled T={t} lengths {lo}..{hi} k={k}"
        );
    }
    // Larger: several models in one call against the CPU twin.
    let ev = testkit::events(5_000, 0.03, 7);
    let (p1, p2) = (testkit::psm(10, 1), testkit::psm(12, 2));
    let specs = [spec(&p1, 20, 600, 4), spec(&p2, 50, 900, 8)];
    let got = b
        .psm_search_tiled(&ev, &specs)
        .unwrap_or_else(|e| panic!("{e}"));
    let want = Cpu
        .psm_search_tiled(&ev, &specs)
        .unwrap_or_else(|e| panic!("{e}"));
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(key(g), key(w));
    }
}

fn band2_model() -> Phmm {
    let base = testkit::phmm(7, 21);
    let s = 7;
    let transition = (0..s)
        .map(|i| {
            let mut row = vec![0.0; s];
            let w = [0.6, 0.3, 0.1];
            let tot: f64 = (0..3).filter(|d| i + d < s).map(|d| w[d]).sum();
            for d in 0..3 {
                if i + d < s {
                    row[i + d] = w[d] / tot;
                }
            }
            row
        })
        .collect();
    let mut initial = vec![0.0; s];
    initial[0] = 0.7;
    initial[1] = 0.3;
    Phmm::new(
        initial,
        transition,
        base.w().to_vec(),
        base.b().to_vec(),
        base.cov().to_vec(),
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

fn phmm_ragged_windows(b: &dyn Backend) {
    let xyz = testkit::trajectory(6_000, 31);
    let m50 = testkit::phmm(50, 32);
    let m7 = band2_model();
    let m1 = testkit::phmm(1, 33);
    let models = [&m50, &m7, &m1];
    let mut windows = testkit::windows(&xyz, 60, 100, 300, 3, 34);
    // Both end-state sets: all states (the paper) and the tail (the combined extraction).
    for w in windows.iter_mut().step_by(3) {
        w.end = EndStates::Tail;
    }
    for (model, start, len) in [
        (0, 0, 1),
        (1, 17, 1),
        (2, 5, 1),
        (0, 3, 2),
        (0, 1_000, 5_000),
        (1, 0, 5_000),
        (2, 999, 5_000),
        (0, 5_999, 1),
    ] {
        let x = &xyz[start..start + len];
        for end in [EndStates::All, EndStates::Tail] {
            windows.push(Window {
                end,
                model,
                start,
                len,
                theta: theta_of(x),
            });
        }
    }
    // A theta far from the samples: very negative log-likelihoods.
    windows.push(Window {
        end: EndStates::All,
        model: 0,
        start: 10,
        len: 300,
        theta: [0.3, -0.2, 1.1],
    });
    assert_phmm_close(b, &xyz, &models, &windows);
    // Errors: a window outside the observation, a missing model.
    let bad = [Window {
        end: EndStates::All,
        model: 0,
        start: 5_990,
        len: 20,
        theta: [0.0; 3],
    }];
    assert!(matches!(
        b.phmm_forward(&xyz, &models, &bad),
        Err(Error::Usage(_))
    ));
    let bad = [Window {
        end: EndStates::All,
        model: 3,
        start: 0,
        len: 20,
        theta: [0.0; 3],
    }];
    assert!(matches!(
        b.phmm_forward(&xyz, &models, &bad),
        Err(Error::Usage(_))
    ));
    assert!(b
        .phmm_forward(&xyz, &models, &[])
        .unwrap_or_else(|e| panic!("{e}"))
        .is_empty());
}

/// `b`'s forward log-likelihoods against the CPU oracle's, within `PHMM_REL_TOL` of
/// max(|cpu|, 1); -inf exactly where the oracle says -inf. Prints the worst error.
fn assert_phmm_close(b: &dyn Backend, xyz: &[[f64; 3]], models: &[&Phmm], windows: &[Window]) {
    let got = b
        .phmm_forward(xyz, models, windows)
        .unwrap_or_else(|e| panic!("{e}"));
    // Against the f64 log-space oracle, not the CPU backend (itself a mixed-precision path).
    let want = actionspot::backend::cpu::phmm_forward::phmm_forward_oracle(xyz, models, windows)
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(got.len(), windows.len());
    let mut worst = (0.0f64, 0usize);
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        // A window too short to reach the tail states is impossible on both backends.
        if *w == f64::NEG_INFINITY {
            assert_eq!(*g, f64::NEG_INFINITY, "window {i} {:?}", windows[i]);
            continue;
        }
        let rel = (g - w).abs() / w.abs().max(1.0);
        assert!(
            rel <= PHMM_REL_TOL,
            "window {i} {:?} ({} states): {g} vs cpu {w} (rel {rel:e})",
            windows[i],
            models[windows[i].model].states()
        );
        if rel > worst.0 {
            worst = (rel, i);
        }
    }
    println!(
        "{}: worst PHMM relative error {:.3e} (window len {}), tolerance {PHMM_REL_TOL:e}",
        b.name(),
        worst.0,
        windows[worst.1].len
    );
}

/// Random models of every state count class of the GPU layout (several windows per
/// workgroup, one, every workgroup size, the largest model), bands 0 to 3, windows of 1 to
/// 2,000 samples in random order, end states of both kinds, thetas near and far, and a stretch
/// of the observation 3 m away from every mean.
#[test]
fn gpu_phmm_random_models_every_layout() {
    let Some(g) = gpu() else {
        skipped("gpu_phmm_random_models_every_layout");
        return;
    };
    let mut xyz = testkit::trajectory(4_000, 51);
    for p in &mut xyz[3_000..3_400] {
        p[0] += 3.0;
        p[2] -= 3.0;
    }
    let counts = [1, 2, 3, 7, 13, 50, 63, 64, 65, 100, 129, 257, 512];
    let owned: Vec<Phmm> = counts
        .iter()
        .enumerate()
        .map(|(i, &s)| testkit::random_phmm(s, i % 4, 60 + i as u64))
        .collect();
    let models: Vec<&Phmm> = owned.iter().collect();
    let mut rng = actionspot::rng::Rng::new(52);
    let mut windows = Vec::new();
    for i in 0..600 {
        let model = i % models.len();
        let len = match i % 5 {
            0 => 1 + rng.below(8) as usize,
            4 if models[model].states() <= 64 => 1_000 + rng.below(1_000) as usize,
            _ => 20 + rng.below(300) as usize,
        };
        let start = rng.below((xyz.len() - len + 1) as u64) as usize;
        let theta = if i % 7 == 0 {
            [0, 1, 2].map(|_| rng.range(-2.0, 2.0))
        } else {
            theta_of(&xyz[start..start + len])
        };
        windows.push(Window {
            end: if i % 2 == 0 {
                EndStates::All
            } else {
                EndStates::Tail
            },
            model,
            start,
            len,
            theta,
        });
    }
    assert_phmm_close(g, &xyz, &models, &windows);
    // One state more than the largest workgroup: a GPU error, not a wrong answer.
    let big = testkit::phmm(513, 53);
    let one = [Window {
        end: EndStates::All,
        model: 0,
        start: 0,
        len: 10,
        theta: [0.0; 3],
    }];
    assert!(matches!(
        g.phmm_forward(&xyz, &[&big], &one),
        Err(Error::Gpu(_))
    ));
}

/// T = 10^6 with lengths up to 5,000 (thousands of start tiles): slow on lavapipe in the CPU
/// oracle's debug build, so run it on demand:
/// `cargo test --release --test backends -- --ignored million`.
#[test]
#[ignore = "slow on lavapipe with the debug CPU oracle; run with --release -- --ignored million"]
fn gpu_million_samples() {
    let Some(g) = gpu() else {
        skipped("gpu_million_samples");
        return;
    };
    let ev = testkit::events(1_000_000, 0.03, 41);
    let psms = [testkit::psm(10, 42), testkit::psm(15, 43)];
    let specs = [
        spec(&psms[0], 4_990, 5_000, 30),
        spec(&psms[1], 20, 24, 256),
    ];
    let got = g.psm_search(&ev, &specs).unwrap_or_else(|e| panic!("{e}"));
    let want = Cpu
        .psm_search(&ev, &specs)
        .unwrap_or_else(|e| panic!("{e}"));
    for (gv, wv) in got.iter().zip(&want) {
        assert_eq!(key(gv), key(wv), "T = 10^6");
    }
}

//! How sure the unit refusal is (`extract::sanity::SCALE_REFUSE`), measured on real models:
//! every recording of data/, in metres and converted to millimetres, against the models in
//! `$ACTIONSPOT_MODELS` (`actionspot train data --out DIR`). Ignored by default (it needs
//! trained models): `ACTIONSPOT_MODELS=DIR cargo test --release --test units -- --ignored
//! --nocapture` prints the ranges (docs/extraction.md "Measured").

use actionspot::data::dataset;
use actionspot::extract::sanity::{measure, SCALE_RATIO, SCALE_REFUSE};
use actionspot::model::{self, ActionModel};

#[test]
#[ignore = "needs trained models in $ACTIONSPOT_MODELS: actionspot train data --out DIR"]
fn metres_and_millimetres_are_far_apart_on_the_shipped_data() {
    let Ok(dir) = std::env::var("ACTIONSPOT_MODELS") else {
        eprintln!("ACTIONSPOT_MODELS unset: skipped");
        return;
    };
    let models = model::load_all(dir.as_ref()).unwrap();
    let refs: Vec<&ActionModel> = models.iter().collect();
    let tasks = dataset::load(
        std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data")),
        None,
        &mut |_| {},
    )
    .unwrap();
    let (mut m, mut mm) = (Vec::new(), Vec::new());
    for t in &tasks {
        for r in &t.recordings {
            m.push(measure(&r.rec, &refs, None).scale_ratio);
            let mut x = r.rec.clone();
            x.xyz.iter_mut().for_each(|p| *p = p.map(|c| c * 1000.0));
            mm.push(measure(&x, &refs, None).scale_ratio);
        }
    }
    let range = |v: &[f64]| {
        (
            v.iter().copied().fold(f64::INFINITY, f64::min),
            v.iter().copied().fold(0.0, f64::max),
        )
    };
    let (a, b) = (range(&m), range(&mm));
    eprintln!(
        "{} recordings: metres {:.3}..{:.3}, millimetres {:.1}..{:.1}",
        m.len(),
        a.0,
        a.1,
        b.0,
        b.1
    );
    assert!(
        a.1 < SCALE_RATIO && a.0 > 1.0 / SCALE_RATIO,
        "metres warn: {a:?}"
    );
    assert!(b.0 > SCALE_REFUSE, "millimetres not refused: {b:?}");
}

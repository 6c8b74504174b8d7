//! Every WGSL shader must parse and validate with naga (the compiler inside wgpu), so a shader
//! error fails CI even on machines without any GPU adapter.

use naga::valid::{Capabilities, ValidationFlags, Validator};

fn validate(name: &str, src: &str) {
    let module = naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
    // The kernels need nothing beyond core WGSL (no f64, i64 or subgroups): validate with no
    // optional capabilities, so they run on every adapter, GL included.
    Validator::new(ValidationFlags::all(), Capabilities::empty())
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
    let ep: Vec<_> = module
        .entry_points
        .iter()
        .map(|e| e.name.as_str())
        .collect();
    assert_eq!(ep, ["main"], "{name}: entry points");
}

#[test]
fn psm_search_shader_validates() {
    validate(
        "psm_search.wgsl",
        include_str!("../shaders/psm_search.wgsl"),
    );
}

#[test]
fn phmm_forward_shader_validates() {
    validate(
        "phmm_forward.wgsl",
        include_str!("../shaders/phmm_forward.wgsl"),
    );
}

#[test]
fn workgroup_memory_fits_32_kib() {
    for (name, src) in [
        (
            "psm_search.wgsl",
            include_str!("../shaders/psm_search.wgsl"),
        ),
        (
            "phmm_forward.wgsl",
            include_str!("../shaders/phmm_forward.wgsl"),
        ),
    ] {
        let module = naga::front::wgsl::parse_str(src).unwrap_or_else(|e| panic!("{name}: {e}"));
        let mut layouter = naga::proc::Layouter::default();
        layouter
            .update(module.to_ctx())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let bytes: u32 = module
            .global_variables
            .iter()
            .filter(|(_, g)| g.space == naga::AddressSpace::WorkGroup)
            .map(|(_, g)| layouter[g.ty].size)
            .sum();
        assert!(
            bytes <= 32 * 1024,
            "{name}: {bytes} bytes of workgroup memory"
        );
        println!("{name}: {bytes} bytes of workgroup memory");
    }
}

/// A WGSL `const`'s value, as f64 (the shaders' constants are literals, possibly negated).
fn wgsl_const(module: &naga::Module, name: &str) -> f64 {
    fn eval(module: &naga::Module, h: naga::Handle<naga::Expression>) -> f64 {
        match &module.global_expressions[h] {
            naga::Expression::Literal(l) => match *l {
                naga::Literal::U32(v) => v as f64,
                naga::Literal::I32(v) => v as f64,
                naga::Literal::F32(v) => v as f64,
                naga::Literal::AbstractInt(v) => v as f64,
                naga::Literal::AbstractFloat(v) => v,
                ref other => panic!("unexpected literal {other:?}"),
            },
            naga::Expression::Unary {
                op: naga::UnaryOperator::Negate,
                expr,
            } => -eval(module, *expr),
            other => panic!("not a literal: {other:?}"),
        }
    }
    let (_, c) = module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("no const {name}"));
    eval(module, c.init)
}

/// The element count of a workgroup array.
fn workgroup_len(module: &naga::Module, name: &str) -> u32 {
    let (_, g) = module
        .global_variables
        .iter()
        .find(|(_, g)| g.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("no global {name}"));
    match module.types[g.ty].inner {
        naga::TypeInner::Array {
            size: naga::ArraySize::Constant(n),
            ..
        } => n.get(),
        ref other => panic!("{name}: not a sized array: {other:?}"),
    }
}

/// The constants the shaders repeat equal the Rust ones (`backend::shared`).
#[test]
fn shader_constants_agree_with_rust() {
    use actionspot::backend::shared::{MAX_GPU_STATES, NEG, PHMM_WORKGROUP_SIZES, TILE_STARTS};
    let psm = naga::front::wgsl::parse_str(include_str!("../shaders/psm_search.wgsl")).unwrap();
    assert_eq!(wgsl_const(&psm, "WG"), TILE_STARTS as f64);
    assert_eq!(
        psm.entry_points[0].workgroup_size,
        [TILE_STARTS as u32, 1, 1]
    );

    let fwd = naga::front::wgsl::parse_str(include_str!("../shaders/phmm_forward.wgsl")).unwrap();
    assert_eq!(wgsl_const(&fwd, "MAX_STATES"), MAX_GPU_STATES as f64);
    assert_eq!(workgroup_len(&fwd, "alpha"), 2 * MAX_GPU_STATES as u32);
    // One lane per state: a workgroup never exceeds alpha's half, and the largest holds the
    // largest model; `WG`'s default is the first size (what naga validates above).
    assert_eq!(
        PHMM_WORKGROUP_SIZES.iter().max().copied(),
        Some(MAX_GPU_STATES)
    );
    let (_, wg) = fwd
        .overrides
        .iter()
        .find(|(_, o)| o.name.as_deref() == Some("WG"))
        .expect("override WG");
    let default = match fwd.global_expressions[wg.init.expect("WG has a default")] {
        naga::Expression::Literal(naga::Literal::U32(v)) => v as usize,
        naga::Expression::Literal(naga::Literal::AbstractInt(v)) => v as usize,
        ref other => panic!("WG default: {other:?}"),
    };
    assert_eq!(default, PHMM_WORKGROUP_SIZES[0]);
    assert_eq!(wgsl_const(&fwd, "NEG") as f32, NEG);
    assert_eq!(wgsl_const(&fwd, "HALF_NEG") as f32, NEG / 2.0);
}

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

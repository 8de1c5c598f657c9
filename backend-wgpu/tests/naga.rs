//! Every shader parses and validates with naga (no GPU needed), and each stage's uniform
//! `Params` struct has the size of its `#[repr(C)]` Rust twin.

use naga::valid::{Capabilities, ValidationFlags, Validator};
use spindrift_wgpu::shaders::STAGES;

fn parse(name: &str, src: &str) -> naga::Module {
    match naga::front::wgsl::parse_str(src) {
        Ok(m) => m,
        Err(e) => panic!("{name}.wgsl:\n{}", e.emit_to_string(src)),
    }
}

#[test]
fn every_shader_validates_with_naga() {
    for stage in STAGES {
        let src = stage.module_source();
        let module = parse(stage.name, &src);
        let mut v = Validator::new(ValidationFlags::all(), Capabilities::default());
        if let Err(e) = v.validate(&module) {
            panic!("{}.wgsl:\n{}", stage.name, e.emit_to_string(&src));
        }
        assert!(
            module
                .entry_points
                .iter()
                .any(|e| e.stage == naga::ShaderStage::Compute),
            "{} has no compute entry point",
            stage.name
        );
    }
}

#[test]
fn params_structs_match_their_rust_twins() {
    for stage in STAGES {
        let src = stage.module_source();
        let module = parse(stage.name, &src);
        let span = module
            .types
            .iter()
            .find_map(|(_, t)| match (&t.name, &t.inner) {
                (Some(n), naga::TypeInner::Struct { span, .. }) if n == "Params" => Some(*span),
                _ => None,
            })
            .unwrap_or_else(|| panic!("{} declares no `Params` struct", stage.name));
        assert_eq!(
            span as usize, stage.params_size,
            "{}: WGSL Params is {span} bytes, the Rust twin {}",
            stage.name, stage.params_size
        );
        assert_eq!(
            span % 16,
            0,
            "{}: uniform Params must be 16-byte sized",
            stage.name
        );
    }
}

#[test]
fn every_kernel_sets_the_opaque_one_first() {
    // `opaque()` multiplies by ONE; a kernel that forgot to set it would zero its error
    // terms (and everything else) silently.
    for stage in STAGES {
        let src = stage.module_source();
        let module = parse(stage.name, &src);
        for ep in &module.entry_points {
            let body = src
                .split(&format!("fn {}(", ep.name))
                .nth(1)
                .unwrap_or_else(|| panic!("{}: entry {} not found", stage.name, ep.name));
            let first_statement = body.split('{').nth(1).unwrap_or("").trim_start();
            assert!(
                first_statement.starts_with("ONE = params.one;"),
                "{}::{} must start with `ONE = params.one;`",
                stage.name,
                ep.name
            );
        }
    }
}

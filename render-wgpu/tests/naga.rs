//! Every shader module parses and validates with naga (no GPU needed), has the entry points
//! the pipelines use, and declares a uniform `Params` the size of its `#[repr(C)]` Rust twin.

use naga::valid::{Capabilities, ValidationFlags, Validator};
use spindrift_render_wgpu::shaders::SHADERS;

fn parse(name: &str, src: &str) -> naga::Module {
    match naga::front::wgsl::parse_str(src) {
        Ok(m) => m,
        Err(e) => panic!("{name}.wgsl:\n{}", e.emit_to_string(src)),
    }
}

#[test]
fn every_shader_validates_with_naga() {
    let names: Vec<&str> = SHADERS.iter().map(|s| s.name).collect();
    assert_eq!(
        names,
        [
            "background",
            "splat",
            "smooth",
            "shade",
            "whitewater",
            "composite"
        ]
    );
    for shader in SHADERS {
        let src = shader.source();
        let module = parse(shader.name, &src);
        let mut v = Validator::new(ValidationFlags::all(), Capabilities::default());
        if let Err(e) = v.validate(&module) {
            panic!("{}.wgsl:\n{}", shader.name, e.emit_to_string(&src));
        }
        let has = |stage: naga::ShaderStage, name: &str| {
            module
                .entry_points
                .iter()
                .any(|e| e.stage == stage && e.name == name)
        };
        assert!(
            has(naga::ShaderStage::Vertex, "vs_main"),
            "{}: no vs_main",
            shader.name
        );
        for fs in shader.fragment_entries {
            assert!(
                has(naga::ShaderStage::Fragment, fs),
                "{}: no fragment entry {fs}",
                shader.name
            );
        }
    }
}

#[test]
fn params_structs_match_their_rust_twins() {
    for shader in SHADERS {
        let src = shader.source();
        let module = parse(shader.name, &src);
        let span = module
            .types
            .iter()
            .find_map(|(_, t)| match (&t.name, &t.inner) {
                (Some(n), naga::TypeInner::Struct { span, .. }) if n == "Params" => Some(*span),
                _ => None,
            });
        assert_eq!(
            span.map(|s| s as usize),
            shader.params_size,
            "{}: WGSL Params vs its Rust twin",
            shader.name
        );
        if let Some(s) = span {
            assert_eq!(
                s % 16,
                0,
                "{}: uniform Params must be 16-byte sized",
                shader.name
            );
        }
    }
}

#[test]
fn the_view_struct_is_80_bytes_everywhere() {
    for shader in SHADERS {
        let module = parse(shader.name, &shader.source());
        let span = module
            .types
            .iter()
            .find_map(|(_, t)| match (&t.name, &t.inner) {
                (Some(n), naga::TypeInner::Struct { span, .. }) if n == "View" => Some(*span),
                _ => None,
            });
        assert_eq!(span, Some(80), "{}", shader.name);
    }
}

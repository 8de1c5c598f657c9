// Buffer utilities (twin of `core/src/traits.rs`' `Backend::fill`). Appended to math.wgsl.

struct Params {
    len: u32,
    value: f32,
    one: f32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(64)
fn fill_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.len {
        return;
    }
    dst[i] = params.value;
}

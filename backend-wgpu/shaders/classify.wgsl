// Classification of diffuse particles (twin of `backend-cpu/src/classify.rs` and
// `core/src/classify.rs`): the neighbour count and the kernel-weighted fluid velocity per
// pool particle, in the query order of bin.wgsl, and the class. After math.wgsl and
// grid.wgsl.

// FluidSample::encode per pool particle.
@group(0) @binding(9) var<storage, read_write> samples: array<vec4<f32>>;
// [0..3]: particles per class.
@group(0) @binding(10) var<storage, read_write> class_counts: array<atomic<u32>>;
// The pool indices in cell order (bin.wgsl's `query_scatter`): the queries run in that order.
@group(0) @binding(17) var<storage, read_write> qorder: array<u32>;

@compute @workgroup_size(64)
fn classify_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let j = invocation(gid, nwg);
    if j >= params.n {
        return;
    }
    let i = qorder[j];
    let s = search(pool_position(i), true);
    let cls = class_of(s.count);
    pool[8u * i + 7u] = cls;
    atomicAdd(&class_counts[cls], 1u);
    // FluidSample::from_sums(..).encode()
    let n = f32(s.count);
    if s.w > 0.0 {
        samples[i] = vec4<f32>(s.wv.x / s.w, s.wv.y / s.w, s.wv.z / s.w, n);
    } else {
        samples[i] = vec4<f32>(0.0, 0.0, 0.0, -n - 1.0);
    }
}

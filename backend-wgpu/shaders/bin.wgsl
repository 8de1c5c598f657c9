// Binning of the fluid particles (twin of `backend-cpu/src/bin.rs`): the uniform-
// grid hash built by a counting sort (atomic counts, a prefix sum in scan.wgsl, an atomic
// scatter and a stable re-ordering by input index within each cell), and the same counting
// sort of the pool's queries (unordered within a cell). After math.wgsl and grid.wgsl.

@group(0) @binding(1) var<storage, read> fluid_pos: array<f32>;
@group(0) @binding(2) var<storage, read> fluid_vel: array<f32>;
// Cell of each fluid particle (input order).
@group(0) @binding(3) var<storage, read_write> keys: array<u32>;
// Per cell: particle counts, then the scatter's cursors.
@group(0) @binding(4) var<storage, read_write> counts: array<atomic<u32>>;
// The scatter's (unordered) fluid indices per cell.
@group(0) @binding(6) var<storage, read_write> unordered: array<u32>;
// Classification: the pool particles' cells, counts and starts per cell, and the pool
// indices in cell order (the queries run in that order: neighbouring invocations read the
// same fluid cells; each particle's result depends on its own position only).
@group(0) @binding(14) var<storage, read_write> qkeys: array<u32>;
@group(0) @binding(15) var<storage, read_write> qcounts: array<atomic<u32>>;
@group(0) @binding(16) var<storage, read_write> qstarts: array<u32>;
@group(0) @binding(17) var<storage, read_write> qorder: array<u32>;

fn finite(v: f32) -> bool {
    return (bitcast<u32>(v) & 0x7f800000u) != 0x7f800000u;
}

fn fluid_position(i: u32) -> vec3<f32> {
    return vec3<f32>(fluid_pos[3u * i], fluid_pos[3u * i + 1u], fluid_pos[3u * i + 2u]);
}

// ---- binning: the counting sort ------------------------------------------------------

@compute @workgroup_size(64)
fn bin_count(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.n {
        return;
    }
    let k = cell_index(cell_coords(fluid_position(i)));
    keys[i] = k;
    atomicAdd(&counts[k], 1u);
}

@compute @workgroup_size(64)
fn bin_scatter(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.n {
        return;
    }
    let k = keys[i];
    unordered[starts[k] + atomicAdd(&counts[k], 1u)] = i;
}

// Slot s of the scatter holds fluid particle i of cell c: its place in the stable order is
// starts[c] + #{particles of c with a smaller index}, whatever order the atomics took.
@compute @workgroup_size(64)
fn bin_order(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let s = invocation(gid, nwg);
    if s >= params.n {
        return;
    }
    let i = unordered[s];
    let k = keys[i];
    let a = starts[k];
    let b = starts[k + 1u];
    var rank = 0u;
    for (var t = a; t < b; t++) {
        rank += select(0u, 1u, unordered[t] < i);
    }
    let dst = a + rank;
    var v = vec3<f32>(fluid_vel[3u * i], fluid_vel[3u * i + 1u], fluid_vel[3u * i + 2u]);
    if !(finite(v.x) && finite(v.y) && finite(v.z)) {
        v = vec3<f32>(0.0);
    }
    sorted[2u * dst] = vec4<f32>(fluid_position(i), 0.0);
    sorted[2u * dst + 1u] = vec4<f32>(v, 0.0);
}

// ---- the queries in cell order -------------------------------------------------------

@compute @workgroup_size(64)
fn query_count(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.n {
        return;
    }
    let k = cell_index(cell_coords(pool_position(i)));
    qkeys[i] = k;
    atomicAdd(&qcounts[k], 1u);
}

@compute @workgroup_size(64)
fn query_scatter(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.n {
        return;
    }
    let k = qkeys[i];
    qorder[qstarts[k] + atomicAdd(&qcounts[k], 1u)] = i;
}

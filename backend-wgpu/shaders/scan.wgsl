// Prefix sums and stream compaction of the diffuse stages (twin of the counting sorts of
// `backend-cpu/src/diffuse/grid.rs` and of `DiffusePool::compact`). Appended to math.wgsl.
//
// `scan_up` turns each block of 64 words of `data` into its exclusive prefix sum and writes
// the block's total to `sums`; the host scans `sums` the same way (recursively) and
// `scan_down` adds each block's offset back. Integer sums: exact in any order.
// `compact_flags` / `compact_scatter`: the stable partition of the pool by `t_life > 0`.

struct Params {
    n: u32,
    one: f32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> sums: array<u32>;
// A pool of 8-word particle records (core::particles::DiffuseParticle::to_words).
@group(0) @binding(3) var<storage, read> pool_in: array<u32>;
@group(0) @binding(4) var<storage, read_write> pool_out: array<u32>;

var<workgroup> block: array<u32, 64>;

@compute @workgroup_size(64)
fn scan_up(
    @builtin(local_invocation_index) li: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    ONE = params.one;
    let wg = wid.y * nwg.x + wid.x;
    let i = wg * WORKGROUP + li;
    var v = 0u;
    if i < params.n {
        v = data[i];
    }
    block[li] = v;
    workgroupBarrier();
    for (var off = 1u; off < WORKGROUP; off = off << 1u) {
        var add = 0u;
        if li >= off {
            add = block[li - off];
        }
        workgroupBarrier();
        block[li] = block[li] + add;
        workgroupBarrier();
    }
    if i < params.n {
        data[i] = block[li] - v;
    }
    if li == WORKGROUP - 1u && wg < (params.n + WORKGROUP - 1u) / WORKGROUP {
        sums[wg] = block[li];
    }
}

@compute @workgroup_size(64)
fn scan_down(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.n {
        return;
    }
    data[i] = data[i] + sums[i / WORKGROUP];
}

// DiffuseParticle::is_alive: t_life > 0 (NaN is dead). One flag per particle, and a 0 after
// the last so that the exclusive scan's entry n is the number alive.
@compute @workgroup_size(64)
fn compact_flags(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i > params.n {
        return;
    }
    var alive = 0u;
    // On the bits, so that a subnormal lifetime is alive as on the CPU (no flush to 0).
    if i < params.n {
        let b = pool_in[8u * i + 3u];
        if b != 0u && b <= 0x7f800000u {
            alive = 1u;
        }
    }
    data[i] = alive;
}

// The living particle i moves to its rank among the living (data: the scanned flags).
@compute @workgroup_size(64)
fn compact_scatter(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.n {
        return;
    }
    let r = data[i];
    if data[i + 1u] == r {
        return;
    }
    for (var k = 0u; k < 8u; k++) {
        pool_out[8u * r + k] = pool_in[8u * i + k];
    }
}

// Prefix sums of the diffuse stages (twin of the counting sorts of
// `backend-cpu/src/bin.rs`), a helper that bin, classify, seeding and compact
// dispatch on their own words, and the prelude of compact.wgsl (its `Params` and `data`).
// Appended to math.wgsl.
//
// `scan_up` turns each block of 64 words of `data` into its exclusive prefix sum and writes
// the block's total to `sums`; the host scans `sums` the same way (recursively) and
// `scan_down` adds each block's offset back. Integer sums: exact in any order.

struct Params {
    n: u32,
    one: f32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> sums: array<u32>;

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

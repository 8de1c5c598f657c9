// Stream compaction of the diffuse pool (twin of `DiffusePool::compact`): the stable
// partition of the pool by `t_life > 0`, by a prefix sum (scan.wgsl) over the alive flags
// and a scatter into a second pool. After math.wgsl and scan.wgsl.

// The flags (binding 1, `data`) and `Params` are scan.wgsl's.
// A pool of 8-word particle records (core::particles::DiffuseParticle::to_words).
@group(0) @binding(3) var<storage, read> pool_in: array<u32>;
@group(0) @binding(4) var<storage, read_write> pool_out: array<u32>;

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

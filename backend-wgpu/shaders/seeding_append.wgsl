// Seeding's classification at birth and the append of seeds (twin of
// `backend-cpu/src/seeding.rs` and `core/src/seeding.rs`), over the slots of
// seeding.wgsl: the class from the neighbour count at the candidate, the per-class test,
// and the accepted seeds written at their rank (a prefix sum in scan.wgsl). After
// math.wgsl and grid.wgsl.

// [0..3]: particles per class.
@group(0) @binding(10) var<storage, read_write> class_counts: array<atomic<u32>>;
// Seeding: the slots of seeding.wgsl (4 vec4 each).
@group(0) @binding(11) var<storage, read> slots: array<vec4<f32>>;
// Seeding: the accepted flags (then their exclusive scan; slots + 1 entries).
@group(0) @binding(12) var<storage, read_write> flags: array<u32>;
// Seeding: the class at birth per slot.
@group(0) @binding(13) var<storage, read_write> birth: array<u32>;

// ---- seeding: classification at birth and the append ----------------------------------

// Per slot (and one more, the scan's terminator): accepted ⇔ a candidate with
// u < p·e_class, the class from the neighbour count at the candidate's position.
@compute @workgroup_size(64)
fn seed_classify(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i > params.n {
        return;
    }
    var accepted = 0u;
    var cls = 0u;
    if i < params.n {
        let head = slots[4u * i];
        if head.x >= 2.0 {
            cls = class_of(search(slots[4u * i + 1u].xyz, false).count);
            var e = params.emission0;
            if cls == 1u {
                e = params.emission1;
            } else if cls == 2u {
                e = params.emission2;
            }
            accepted = select(0u, 1u, head.y < head.z * e);
        }
        birth[i] = cls;
    }
    flags[i] = accepted;
}

// Accepted slot i (flags scanned) becomes pool particle base + rank if it fits:
// core::seeding::seed_particle, t_life = |v_f|·L_class.
@compute @workgroup_size(64)
fn seed_write(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.n {
        return;
    }
    let rank = flags[i];
    if flags[i + 1u] == rank {
        return;
    }
    let dst = params.base + rank;
    if dst >= params.capacity {
        return;
    }
    let cls = birth[i];
    let x = slots[4u * i + 1u].xyz;
    let v = slots[4u * i + 2u].xyz;
    let f = slots[4u * i + 3u].xyz;
    var scale = params.life0;
    if cls == 1u {
        scale = params.life1;
    } else if cls == 2u {
        scale = params.life2;
    }
    let speed = sqrt((opaque(f.x * f.x) + opaque(f.y * f.y)) + opaque(f.z * f.z));
    let life = speed * scale;
    let o = 8u * dst;
    pool[o] = bitcast<u32>(x.x);
    pool[o + 1u] = bitcast<u32>(x.y);
    pool[o + 2u] = bitcast<u32>(x.z);
    pool[o + 3u] = bitcast<u32>(life);
    pool[o + 4u] = bitcast<u32>(v.x);
    pool[o + 5u] = bitcast<u32>(v.y);
    pool[o + 6u] = bitcast<u32>(v.z);
    pool[o + 7u] = cls;
    atomicAdd(&class_counts[cls], 1u);
}

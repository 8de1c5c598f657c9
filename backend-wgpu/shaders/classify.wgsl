// Classification of diffuse particles (twin of `backend-cpu/src/diffuse/{grid,classify,
// seeding}.rs` and `core/src/particles.rs`): the uniform-grid hash of the fluid particles
// built by a counting sort (atomic counts, a prefix sum in scan.wgsl, an atomic scatter and
// a stable re-ordering by input index within each cell), the neighbour count and the
// kernel-weighted fluid velocity per diffuse particle, the class, and the classification
// at birth and the append of seeds. Appended to math.wgsl.
//
// Every product that feeds a sum goes through `opaque`, so the driver cannot fuse it into
// an fma: squared distances round exactly as on the CPU, and so do the neighbour counts.

struct Params {
    // Fluid particles (binning), pool particles (classify) or seed slots (seeding).
    n: u32,
    cells: u32,
    dims_x: u32,
    dims_y: u32,
    dims_z: u32,
    // Seeding: the pool's length before the append, and its capacity.
    base: u32,
    capacity: u32,
    fluid: u32,
    origin_x: f32,
    origin_y: f32,
    origin_z: f32,
    inv_x: f32,
    inv_y: f32,
    inv_z: f32,
    r2: f32,
    inv_r2: f32,
    spray_limit: f32,
    bubble_limit: f32,
    emission0: f32,
    emission1: f32,
    emission2: f32,
    life0: f32,
    life1: f32,
    life2: f32,
    one: f32,
    cell_x: f32,
    cell_y: f32,
    cell_z: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> fluid_pos: array<f32>;
@group(0) @binding(2) var<storage, read> fluid_vel: array<f32>;
// Cell of each fluid particle (input order).
@group(0) @binding(3) var<storage, read_write> keys: array<u32>;
// Per cell: particle counts, then the scatter's cursors.
@group(0) @binding(4) var<storage, read_write> counts: array<atomic<u32>>;
// Per cell c: its particles at starts[c]..starts[c + 1] of `sorted` (cells + 1 entries).
@group(0) @binding(5) var<storage, read_write> starts: array<u32>;
// The scatter's (unordered) fluid indices per cell.
@group(0) @binding(6) var<storage, read_write> unordered: array<u32>;
// Sorted fluid particles: (position, 0), (velocity with non-finite read as 0, 0).
@group(0) @binding(7) var<storage, read_write> sorted: array<vec4<f32>>;
// The pool: 8-word records (DiffuseParticle::to_words).
@group(0) @binding(8) var<storage, read_write> pool: array<u32>;
// FluidSample::encode per pool particle.
@group(0) @binding(9) var<storage, read_write> samples: array<vec4<f32>>;
// [0..3]: particles per class.
@group(0) @binding(10) var<storage, read_write> class_counts: array<atomic<u32>>;
// Seeding: the slots of seeding.wgsl (4 vec4 each).
@group(0) @binding(11) var<storage, read> slots: array<vec4<f32>>;
// Seeding: the accepted flags (then their exclusive scan; slots + 1 entries).
@group(0) @binding(12) var<storage, read_write> flags: array<u32>;
// Seeding: the class at birth per slot.
@group(0) @binding(13) var<storage, read_write> birth: array<u32>;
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

// HashGridSpec::coords_inv along one axis: truncation, clamped to the grid (NaN → 0).
fn axis_cell(v: f32, n: u32) -> u32 {
    if !(v > 0.0) {
        return 0u;
    }
    return min(u32(min(v, f32(n - 1u))), n - 1u);
}

fn cell_coords(p: vec3<f32>) -> vec3<u32> {
    let q = vec3<f32>(
        (p.x - params.origin_x) * params.inv_x,
        (p.y - params.origin_y) * params.inv_y,
        (p.z - params.origin_z) * params.inv_z,
    );
    return vec3<u32>(
        axis_cell(q.x, params.dims_x),
        axis_cell(q.y, params.dims_y),
        axis_cell(q.z, params.dims_z),
    );
}

fn cell_index(c: vec3<u32>) -> u32 {
    return c.x + params.dims_x * (c.y + params.dims_y * c.z);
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

// ---- the neighbour search ------------------------------------------------------------

struct Sums {
    count: u32,
    wv: vec3<f32>,
    w: f32,
}

// Squared distance as the CPU forms it: ((dx·dx + dy·dy) + dz·dz), products rounded.
fn dist2(a: vec3<f32>, b: vec3<f32>) -> f32 {
    let d = a - b;
    return (opaque(d.x * d.x) + opaque(d.y * d.y)) + opaque(d.z * d.z);
}

// Relative slack of the conservative pruning (as the CPU grid's SLACK).
const SLACK: f32 = 1e-4;

// Squared distance from coordinate v to the cells c of side h along an axis of n cells;
// the border cells are open outwards (they hold every point beyond the grid).
fn gap2(v: f32, c: u32, n: u32, h: f32) -> f32 {
    let lo = f32(c) * h;
    var g = 0.0;
    if c > 0u && v < lo {
        g = lo - v;
    } else if c + 1u < n && v > lo + h {
        g = v - (lo + h);
    }
    return g * g;
}

// The fluid particles strictly within the radius of p (the 3×3×3 cells around p's clamped
// cell: the cells are at least the radius, and clamping is 1-Lipschitz in cell units) and,
// when `weights`, the poly6 sums Σ w·v, Σ w (core::particles::kernel_weight), summed in the
// order z, y, x of the cells, the sorted order within each row of cells. Rows of cells the
// ball misses are skipped and each row is trimmed to the ball's chord (with slack): only
// cells that cannot hold a particle within the radius are left out, so the sums are those
// of the full 3×3×3 search.
fn search(p: vec3<f32>, weights: bool) -> Sums {
    var out = Sums(0u, vec3<f32>(0.0), 0.0);
    if params.fluid == 0u {
        return out;
    }
    let c = cell_coords(p);
    let q = vec3<f32>(p.x - params.origin_x, p.y - params.origin_y, p.z - params.origin_z);
    let x0 = select(0u, c.x - 1u, c.x > 0u);
    let x1 = min(c.x + 1u, params.dims_x - 1u);
    let y0 = select(0u, c.y - 1u, c.y > 0u);
    let y1 = min(c.y + 1u, params.dims_y - 1u);
    let z0 = select(0u, c.z - 1u, c.z > 0u);
    let z1 = min(c.z + 1u, params.dims_z - 1u);
    let r2 = params.r2;
    let r = sqrt(r2);
    for (var z = z0; z <= z1; z++) {
        let gz = gap2(q.z, z, params.dims_z, params.cell_z);
        for (var y = y0; y <= y1; y++) {
            let d2 = gap2(q.y, y, params.dims_y, params.cell_y) + gz;
            // NaN (a non-finite p) skips nothing: its distances are NaN anyway.
            if d2 >= r2 * (1.0 + SLACK) {
                continue;
            }
            let hx = sqrt(max(r2 - d2, 0.0)) * (1.0 + SLACK) + r * SLACK;
            let xa = max(axis_cell((q.x - hx) * params.inv_x, params.dims_x), x0);
            let xb = min(axis_cell((q.x + hx) * params.inv_x, params.dims_x), x1);
            if xa > xb {
                continue;
            }
            let row = params.dims_x * (y + params.dims_y * z);
            let a = starts[row + xa];
            let b = starts[row + xb + 1u];
            for (var t = a; t < b; t++) {
                let f = sorted[2u * t].xyz;
                let d2 = dist2(f, p);
                if d2 < r2 {
                    out.count += 1u;
                    if weights {
                        let k = (r2 - d2) * params.inv_r2;
                        let w = opaque(k * k * k);
                        let v = sorted[2u * t + 1u].xyz;
                        out.w += w;
                        out.wv += vec3<f32>(opaque(w * v.x), opaque(w * v.y), opaque(w * v.z));
                    }
                }
            }
        }
    }
    return out;
}

// core::diffuse::classify with the limits spray_fraction·bulk and bubble_fraction·bulk.
fn class_of(count: u32) -> u32 {
    let n = f32(count);
    if n < params.spray_limit {
        return 0u;
    }
    if n > params.bubble_limit {
        return 2u;
    }
    return 1u;
}

fn pool_position(i: u32) -> vec3<f32> {
    return vec3<f32>(
        bitcast<f32>(pool[8u * i]),
        bitcast<f32>(pool[8u * i + 1u]),
        bitcast<f32>(pool[8u * i + 2u]),
    );
}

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

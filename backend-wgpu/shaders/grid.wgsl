// The fluid hash of the diffuse-particle stages, shared by bin.wgsl, classify.wgsl and
// seeding_append.wgsl (each compiled as math.wgsl, this file, then its own; twin of
// `backend-cpu/src/bin.rs` and `core/src/bin.rs`): the uniforms, the cell
// arithmetic of the uniform grid, the sorted fluid particles and their per-cell starts, the
// pool, the neighbour search and the class.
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
// Per cell c: its particles at starts[c]..starts[c + 1] of `sorted` (cells + 1 entries).
@group(0) @binding(5) var<storage, read_write> starts: array<u32>;
// Sorted fluid particles: (position, 0), (velocity with non-finite read as 0, 0).
@group(0) @binding(7) var<storage, read_write> sorted: array<vec4<f32>>;
// The pool: 8-word records (DiffuseParticle::to_words).
@group(0) @binding(8) var<storage, read_write> pool: array<u32>;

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

fn pool_position(i: u32) -> vec3<f32> {
    return vec3<f32>(
        bitcast<f32>(pool[8u * i]),
        bitcast<f32>(pool[8u * i + 1u]),
        bitcast<f32>(pool[8u * i + 2u]),
    );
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

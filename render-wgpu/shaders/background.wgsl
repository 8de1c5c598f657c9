// background.rs: the opaque background, ray traced per pixel in a full-screen pass (sky,
// floor, solids, far walls). Writes the linear colour in rgb and the view depth of the
// opaque hit in a (EMPTY for the sky). Needs common.wgsl and optics.wgsl.

// Rust twin: background::Params (128 bytes).
struct Params {
    view: View,
    dom_min: vec3<f32>,
    d_p: f32,
    dom_max: vec3<f32>,
    wall_alpha: f32,
    checker: u32,
    n_solids: u32,
    _pad0: u32,
    _pad1: u32,
}

// scene::Solid (Rust twin: background::GpuSolid, 48 bytes). kind 0: sphere (a = centre,
// radius); 1: box (a.xyz = min, b.xyz = max); 2: terrain (`nx` × `nz` heights from
// `offset` in `heights`, row k along z of samples along x; a.w = the highest sample).
struct Solid {
    kind: u32,
    nx: u32,
    nz: u32,
    offset: u32,
    a: vec4<f32>,
    b: vec4<f32>,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> solids: array<Solid>;
@group(0) @binding(2) var<storage, read> heights: array<f32>;

// The result of background.rs `slab` (`hit` false: None).
struct Slab {
    t0: f32,
    t1: f32,
    a0: u32,
    a1: u32,
    hit: bool,
}

// background.rs `slab`: ray–box slab test, entry and exit distances and their axes.
fn slab(o: vec3<f32>, d: vec3<f32>, lo: vec3<f32>, hi: vec3<f32>) -> Slab {
    var t0 = -BIG;
    var t1 = BIG;
    var a0 = 0u;
    var a1 = 0u;
    for (var a = 0u; a < 3u; a++) {
        let inv = 1.0 / d[a];
        var n = (lo[a] - o[a]) * inv;
        var f = (hi[a] - o[a]) * inv;
        if n > f {
            let s = n;
            n = f;
            f = s;
        }
        if n > t0 {
            t0 = n;
            a0 = a;
        }
        if f < t1 {
            t1 = f;
            a1 = a;
        }
    }
    return Slab(t0, t1, a0, a1, t0 <= t1 && t1 > 0.0);
}

// A hit: distance and normal (`hit` false: None).
struct Hit {
    t: f32,
    n: vec3<f32>,
    hit: bool,
}

fn no_hit() -> Hit {
    return Hit(0.0, vec3<f32>(0.0), false);
}

// background.rs `terrain_height` (the terrain's grid was checked on upload).
fn terrain_height(s: Solid, x: f32, z: f32) -> f32 {
    let dom_min = params.dom_min;
    let dom_max = params.dom_max;
    let nx = s.nx;
    let nz = s.nz;
    let fx = clamp((x - dom_min.x) / (dom_max.x - dom_min.x) * f32(nx - 1u), 0.0, f32(nx - 1u));
    let fz = clamp((z - dom_min.z) / (dom_max.z - dom_min.z) * f32(nz - 1u), 0.0, f32(nz - 1u));
    let i = min(u32(fx), nx - 2u);
    let k = min(u32(fz), nz - 2u);
    let u = fx - f32(i);
    let v = fz - f32(k);
    let row0 = s.offset + k * nx;
    let row1 = row0 + nx;
    let a = heights[row0 + i] * (1.0 - u) + heights[row0 + i + 1u] * u;
    let b = heights[row1 + i] * (1.0 - u) + heights[row1 + i + 1u] * u;
    return a * (1.0 - v) + b * v;
}

// The `above` closure of `hit_terrain`: height of the ray point at t over the terrain.
fn above(s: Solid, o: vec3<f32>, d: vec3<f32>, t: f32) -> f32 {
    let p = o + d * t;
    return p.y - terrain_height(s, p.x, p.z);
}

// background.rs `hit_terrain`: ray marching in steps of ¼ d_p, refined by bisection.
fn hit_terrain(o: vec3<f32>, d: vec3<f32>, s: Solid) -> Hit {
    let top = s.a.w;
    let sl = slab(o, d, params.dom_min, vec3<f32>(params.dom_max.x, top, params.dom_max.z));
    if !sl.hit {
        return no_hit();
    }
    let step = 0.25 * params.d_p;
    var t = max(sl.t0, 0.0);
    var prev = above(s, o, d, t);
    // `((t1 − t) / step).ceil() as usize` saturates (NaN → 0), then `.min(100_000)`.
    var steps_f = ceil((sl.t1 - t) / step);
    if !(steps_f >= 0.0) {
        steps_f = 0.0;
    }
    let n_steps = u32(min(steps_f, 100000.0));
    for (var i = 0u; i < n_steps; i++) {
        let tn = t + step;
        let cur = above(s, o, d, tn);
        if cur <= 0.0 && prev > 0.0 {
            var a = t;
            var b = tn;
            for (var j = 0; j < 12; j++) {
                let m = 0.5 * (a + b);
                if above(s, o, d, m) > 0.0 {
                    a = m;
                } else {
                    b = m;
                }
            }
            let p = o + d * b;
            let e = 0.5 * params.d_p;
            let hx = terrain_height(s, p.x + e, p.z) - terrain_height(s, p.x - e, p.z);
            let hz = terrain_height(s, p.x, p.z + e) - terrain_height(s, p.x, p.z - e);
            return Hit(b, normalize3(vec3<f32>(-hx, 2.0 * e, -hz)), true);
        }
        prev = cur;
        t = tn;
    }
    return no_hit();
}

// background.rs `hit_solid`: the nearest hit of the ray with a solid.
fn hit_solid(o: vec3<f32>, d: vec3<f32>, s: Solid) -> Hit {
    if s.kind == 0u {
        let center = s.a.xyz;
        let radius = s.a.w;
        let oc = o - center;
        let b = dot3(oc, d);
        let disc = b * b - (dot3(oc, oc) - radius * radius);
        if disc < 0.0 {
            return no_hit();
        }
        let t = -b - sqrt(disc);
        if !(t > 0.0) {
            return no_hit();
        }
        return Hit(t, (o + d * t - center) / radius, true);
    }
    if s.kind == 1u {
        let sl = slab(o, d, s.a.xyz, s.b.xyz);
        if !sl.hit || sl.t0 <= 0.0 {
            return no_hit();
        }
        var n = vec3<f32>(0.0);
        // `-d[a0].signum()` (f32::signum is ±1, never 0).
        n[sl.a0] = select(-1.0, 1.0, d[sl.a0] < 0.0);
        return Hit(sl.t0, n, true);
    }
    return hit_terrain(o, d, s);
}

// background.rs `diffuse_shade`: Lambert under the sky and the sun.
fn diffuse_shade(albedo: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    let sun = max(dot3(n, sun_direction()), 0.0);
    return albedo * (0.35 + 0.15 * n.y + 0.75 * sun);
}

// background.rs `trace`: colour (rgb) and view depth (a) of one pixel's ray `d`.
fn trace(d: vec3<f32>) -> vec4<f32> {
    let view = params.view;
    let dom_min = params.dom_min;
    let dom_max = params.dom_max;
    let o = view.eye;
    var best = BIG;
    var any_hit = false;
    var color = sky(d);
    // The floor plane.
    if d.y < 0.0 {
        let t = (dom_min.y - o.y) / d.y;
        if t > 0.0 {
            let p = o + d * t;
            let size = dom_max - dom_min;
            let inside = p.x >= dom_min.x && p.x <= dom_max.x && p.z >= dom_min.z && p.z <= dom_max.z;
            var albedo = vec3<f32>(0.2, 0.21, 0.23);
            if inside {
                let tile = max(size.x, size.z) / 12.0;
                let c = i32(floor((p.x - dom_min.x) / tile)) + i32(floor((p.z - dom_min.z) / tile));
                if params.checker != 0u && (c & 1) == 0 {
                    albedo = vec3<f32>(0.78, 0.76, 0.70);
                } else {
                    albedo = vec3<f32>(0.55, 0.53, 0.50);
                }
            }
            best = t;
            any_hit = true;
            // Fade the ground into the sky with distance (no hard horizon).
            let f = t / (8.0 * length3(size));
            let fog = exp(-(f * f));
            color = lerp3(diffuse_shade(albedo, vec3<f32>(0.0, 1.0, 0.0)), sky(d), 1.0 - fog);
        }
    }
    for (var i = 0u; i < params.n_solids; i++) {
        let s = solids[i];
        let h = hit_solid(o, d, s);
        if h.hit && h.t < best {
            best = h.t;
            any_hit = true;
            var albedo = vec3<f32>(0.8, 0.42, 0.22);
            if s.kind == 2u {
                albedo = vec3<f32>(0.55, 0.47, 0.36);
            }
            color = diffuse_shade(albedo, h.n);
        }
    }
    // The far walls: faint glass where the ray leaves the tank through a side.
    if params.wall_alpha > 0.0 {
        let sl = slab(o, d, dom_min, dom_max);
        if sl.hit && sl.a1 != 1u && sl.t1 < best {
            let p = o + d * sl.t1;
            // Lines along the wall's edges, ~1.5 pixels wide.
            let px = 1.5 * sl.t1 / view.focal;
            var edge = false;
            for (var k = 1u; k < 3u; k++) {
                let a = (sl.a1 + k) % 3u;
                edge = edge || abs(p[a] - dom_min[a]) < px || abs(dom_max[a] - p[a]) < px;
            }
            var alpha = params.wall_alpha;
            if edge {
                alpha = 4.0 * params.wall_alpha;
            }
            color = lerp3(color, vec3<f32>(0.55, 0.65, 0.72), min(alpha, 1.0));
        }
    }
    // View depth (along the axis), not distance along the ray.
    var depth = EMPTY;
    if any_hit {
        depth = best * dot3(d, view.forward);
    }
    return vec4<f32>(color, depth);
}

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    return fullscreen(i);
}

// background.rs `background`: one pixel.
@fragment
fn fs_main(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let d = ray(params.view, pos.x, pos.y);
    return trace(d);
}

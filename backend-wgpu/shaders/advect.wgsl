// Advection of diffuse particles (twin of `core/src/advect.rs`' `advect_and_collide`,
// `core/src/diffuse.rs`' force laws and `backend-cpu/src/advect.rs`), one
// invocation per pool particle, line for line in the core's order of operations. Every
// product that feeds a sum goes through `opaque` (no fma), and `expm1f` is the libm port.
// Appended to math.wgsl.
//
// `mode` 0: the force law only (advect_particle), for a host pass over the solids;
// 1: walls and the finiteness check only (after that pass); 2: both (no solids).

struct Params {
    n: u32,
    mode: u32,
    // 0: DragModel::PerStep { k_d = drag }, 1: DragModel::Rate { c_d = drag } (1/s).
    drag_kind: u32,
    // AdvectParams::open: bit k = side k (x−, x+, y−, y+, z−, z+) is open.
    open: u32,
    gravity_x: f32,
    gravity_y: f32,
    gravity_z: f32,
    k_b: f32,
    drag: f32,
    dt: f32,
    restitution: f32,
    one: f32,
    min_x: f32,
    min_y: f32,
    min_z: f32,
    max_x: f32,
    max_y: f32,
    max_z: f32,
    _pad1: f32,
    _pad2: f32,
}

@group(0) @binding(0) var<uniform> params: Params;
// The pool: 8-word records (DiffuseParticle::to_words).
@group(0) @binding(1) var<storage, read_write> pool: array<u32>;
// FluidSample::encode per particle.
@group(0) @binding(2) var<storage, read> samples: array<vec4<f32>>;
// [0]: particles killed for non-finite state.
@group(0) @binding(3) var<storage, read_write> counters: array<atomic<u32>>;

// libm::expm1f (FreeBSD s_expm1f.c), constants bit for bit.
fn expm1f(x_in: f32) -> f32 {
    var x = x_in;
    let x1p127 = bitcast<f32>(0x7f000000u);
    var hx = bitcast<u32>(x);
    let sign = (hx >> 31u) != 0u;
    hx = hx & 0x7fffffffu;
    if hx >= 0x4195b844u {
        if hx > 0x7f800000u {
            return x;
        }
        if sign {
            return -1.0;
        }
        if hx > 0x42b17217u {
            return x * x1p127;
        }
    }
    var k = 0i;
    var hi = 0.0;
    var lo = 0.0;
    var c = 0.0;
    if hx > 0x3eb17218u {
        if hx < 0x3f851592u {
            if !sign {
                hi = x - 6.9313812256e-01;
                lo = 9.0580006145e-06;
                k = 1i;
            } else {
                hi = x + 6.9313812256e-01;
                lo = -9.0580006145e-06;
                k = -1i;
            }
        } else {
            k = i32(opaque(1.4426950216e+00 * x) + select(0.5, -0.5, sign));
            let t = f32(k);
            hi = x - opaque(t * 6.9313812256e-01);
            lo = opaque(t * 9.0580006145e-06);
        }
        x = opaque(hi - lo);
        c = opaque(hi - x) - lo;
    } else if hx < 0x33000000u {
        return x;
    }
    let hfx = 0.5 * x;
    let hxs = opaque(x * hfx);
    let r1 = 1.0 + opaque(hxs * (-3.3333212137e-2 + opaque(hxs * 1.5807170421e-3)));
    let t = 3.0 - opaque(r1 * hfx);
    var e = hxs * ((r1 - t) / (6.0 - opaque(x * t)));
    if k == 0i {
        return x - (opaque(x * e) - hxs);
    }
    e = opaque(x * (e - c)) - c;
    e = e - hxs;
    if k == -1i {
        return opaque(0.5 * (x - e)) - 0.5;
    }
    if k == 1i {
        if x < -0.25 {
            return -2.0 * (e - (x + 0.5));
        }
        return 1.0 + opaque(2.0 * (x - e));
    }
    let twopk = bitcast<f32>(u32(0x7f + k) << 23u);
    if k < 0i || k > 56i {
        var y = (x - e) + 1.0;
        if k == 128i {
            y = y * 2.0 * x1p127;
        } else {
            y = y * twopk;
        }
        return y - 1.0;
    }
    let uf = bitcast<f32>(u32(0x7f - k) << 23u);
    if k < 23i {
        return opaque((x - e) + (1.0 - uf)) * twopk;
    }
    return opaque((x - (e + uf)) + 1.0) * twopk;
}

fn mul3(a: vec3<f32>, s: f32) -> vec3<f32> {
    return vec3<f32>(opaque(a.x * s), opaque(a.y * s), opaque(a.z * s));
}

fn finite(v: f32) -> bool {
    return (bitcast<u32>(v) & 0x7f800000u) != 0x7f800000u;
}

fn word(i: u32, k: u32) -> f32 {
    return bitcast<f32>(pool[8u * i + k]);
}

@compute @workgroup_size(64)
fn advect_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    ONE = params.one;
    let i = invocation(gid, nwg);
    if i >= params.n {
        return;
    }
    var x = vec3<f32>(word(i, 0u), word(i, 1u), word(i, 2u));
    var life = word(i, 3u);
    var v = vec3<f32>(word(i, 4u), word(i, 5u), word(i, 6u));
    let cls = pool[8u * i + 7u];
    let g = vec3<f32>(params.gravity_x, params.gravity_y, params.gravity_z);
    let dt = params.dt;
    if params.mode != 1u {
        // FluidSample::decode(..).velocity_or(v)
        let s = samples[i];
        var v_f = v;
        if s.w >= 0.0 {
            v_f = s.xyz;
        }
        // core::particles::advect_particle; a cls code outside 0..=2 reads as spray.
        if cls == 1u {
            // foam_step
            life = life - dt;
            x = x + mul3(v_f, dt);
            v = v_f;
        } else if cls == 2u {
            if params.drag_kind == 0u {
                // bubble_velocity_step
                v = (v + mul3(g, -params.k_b * dt)) + mul3(v_f - v, params.drag);
            } else {
                // bubble_velocity_exact
                let c_d = params.drag;
                let cdt = c_d * dt;
                let phi = -expm1f(-cdt);
                var phi_over_c = 0.0;
                if cdt > 1e-6 {
                    phi_over_c = phi / c_d;
                } else {
                    phi_over_c = dt * (1.0 - 0.5 * cdt);
                }
                v = (v + mul3(v_f - v, phi)) + mul3(g, -params.k_b * phi_over_c);
            }
            x = x + mul3(v, dt);
        } else {
            // spray_step
            x = (x + mul3(v, dt)) + mul3(g, 0.5 * dt * dt);
            v = v + mul3(g, dt);
        }
    }
    if params.mode != 0u {
        // collide_walls
        let lo = vec3<f32>(params.min_x, params.min_y, params.min_z);
        let hi = vec3<f32>(params.max_x, params.max_y, params.max_z);
        let e = params.restitution;
        // leaves_open_side, before the walls clamp the particle back in.
        var left = false;
        for (var a = 0u; a < 3u; a++) {
            if (((params.open >> (2u * a)) & 1u) == 1u && x[a] < lo[a])
                || (((params.open >> (2u * a + 1u)) & 1u) == 1u && x[a] > hi[a]) {
                left = true;
            }
        }
        for (var a = 0u; a < 3u; a++) {
            if x[a] <= lo[a] {
                x[a] = lo[a];
                if v[a] < 0.0 {
                    v[a] = v[a] * -e;
                }
            } else if x[a] >= hi[a] {
                x[a] = hi[a];
                if v[a] > 0.0 {
                    v[a] = v[a] * -e;
                }
            }
        }
        if left {
            life = 0.0;
        }
        let ok = finite(x.x) && finite(x.y) && finite(x.z) && finite(v.x) && finite(v.y)
            && finite(v.z) && (bitcast<u32>(life) & 0x7fffffffu) <= 0x7f800000u;
        if !ok {
            life = 0.0;
            x = lo;
            v = vec3<f32>(0.0);
            atomicAdd(&counters[0], 1u);
        }
    }
    let o = 8u * i;
    pool[o] = bitcast<u32>(x.x);
    pool[o + 1u] = bitcast<u32>(x.y);
    pool[o + 2u] = bitcast<u32>(x.z);
    pool[o + 3u] = bitcast<u32>(life);
    pool[o + 4u] = bitcast<u32>(v.x);
    pool[o + 5u] = bitcast<u32>(v.y);
    pool[o + 6u] = bitcast<u32>(v.z);
}

// raster.rs for one sphere: `project_all`'s projection and culling (a sprite per instance
// instead of a list of splats), the disc test of `for_disc_pixels`, and the quad that
// covers the disc. Shared by the splat and whitewater passes.

// raster::Splat (`visible` false: `project_all` dropped it).
struct Splat {
    x: f32,
    y: f32,
    r_px: f32,
    z: f32,
    r: f32,
    weight: f32,
    visible: bool,
}

// raster::project_all for one sphere of world radius `r` at `p`; `min_px` floors the pixel
// radius (0.5 for the fluid, 0.75 for whitewater).
fn project_sphere(v: View, p: vec3<f32>, r: f32, min_px: f32) -> Splat {
    var s = Splat(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, false);
    if !(is_finite(p.x) && is_finite(p.y) && is_finite(p.z)) {
        return s;
    }
    let q = project(v, p);
    if q.z <= max(r, 1e-6) {
        return s;
    }
    let true_px = v.focal * r / q.z;
    let r_px = max(true_px, min_px);
    if q.x + r_px < 0.0 || q.y + r_px < 0.0 || q.x - r_px > v.width || q.y - r_px > v.height {
        return s;
    }
    let ratio = true_px / r_px;
    return Splat(q.x, q.y, r_px, q.z, r, ratio * ratio, true);
}

// Corner `vertex` (0..6, two triangles) of the screen-aligned quad over the disc of `s`:
// its bounding square widened by one pixel, so every pixel centre inside the disc is
// rasterised whatever the rounding; the fragment shader keeps exactly the centres
// `for_disc_pixels` visits (`disc_q(…) < 1`). A dropped sprite gives a degenerate quad.
fn quad_corner(v: View, s: Splat, vertex: u32) -> vec4<f32> {
    if !s.visible {
        return vec4<f32>(-2.0, -2.0, 0.5, 1.0);
    }
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(-1.0, 1.0),
        vec2<f32>(-1.0, 1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
    );
    let e = s.r_px + 1.0;
    let px = vec2<f32>(s.x, s.y) + corners[min(vertex, 5u)] * e;
    return vec4<f32>(px.x / v.width * 2.0 - 1.0, 1.0 - px.y / v.height * 2.0, 0.5, 1.0);
}

// raster::for_disc_pixels's `q = (distance / r_px)²` at the pixel centre `pix` (the
// fragment's position, x + ½ and y + ½) of the disc at (sx, sy) with radius r_px.
fn disc_q(pix: vec2<f32>, sx: f32, sy: f32, r_px: f32) -> f32 {
    let inv = 1.0 / (r_px * r_px);
    let dy = pix.y - sy;
    let dy2 = dy * dy;
    let dx = pix.x - sx;
    return (dx * dx + dy2) * inv;
}

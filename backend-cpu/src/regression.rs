//! Regression kernels (twin of `core::regression` and `shaders/regression.wgsl`): the
//! class-split moments in the fixed order of `core::reduce` (chunks in parallel, then the
//! pairwise tree), and the y update with a max-reduction.

use crate::CpuError;
use rayon::prelude::*;
use spindrift_core::error::check_len;
use spindrift_core::reduce::{chunk_count, tree_combine, CHUNK};
use spindrift_core::regression::{
    accumulate_moment, packed, update_y_pixel, Moments, Theta, YUpdate,
};
use spindrift_core::Dims;

#[inline]
fn feat(f: &[f32], i: usize) -> [f32; 4] {
    [f[4 * i], f[4 * i + 1], f[4 * i + 2], f[4 * i + 3]]
}

pub(crate) fn logistic_moments(
    dims: Dims,
    features: &[f32],
    y: &[f32],
    theta: &Theta<f32>,
    intercept: bool,
    hessian: bool,
) -> Result<Moments<f32>, CpuError> {
    let n = dims.len();
    check_len("features", 4 * n, features.len())?;
    check_len("y", n, y.len())?;
    let chunks = chunk_count(n);
    // Whole chunks four at a time, one chunk per SIMD lane (each lane sums its chunk left to
    // right: the fixed order, bit for bit); the partial last chunk and the last < 4 chunks
    // one by one.
    let full = n / CHUNK;
    let groups = full / LANES;
    let mut partials = vec![Moments::<f32>::default(); chunks];
    let (simd_part, rest) = partials.split_at_mut(groups * LANES);
    simd_part
        .par_chunks_mut(LANES * GROUPS_PER_TASK)
        .enumerate()
        .for_each(|(t, out)| {
            for (g, slots) in out.chunks_mut(LANES).enumerate() {
                let c0 = (t * GROUPS_PER_TASK + g) * LANES;
                let m = match (intercept, hessian) {
                    (false, false) => chunk_lanes::<false, false>(features, y, theta, c0),
                    (false, true) => chunk_lanes::<false, true>(features, y, theta, c0),
                    (true, false) => chunk_lanes::<true, false>(features, y, theta, c0),
                    (true, true) => chunk_lanes::<true, true>(features, y, theta, c0),
                };
                slots.copy_from_slice(&m);
            }
        });
    for (k, acc) in rest.iter_mut().enumerate() {
        let c = groups * LANES + k;
        for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
            accumulate_moment(acc, feat(features, i), y[i], theta, intercept, hessian);
        }
    }
    Ok(tree_combine(
        &mut partials,
        Moments::default(),
        Moments::add,
    ))
}

/// Chunks per SIMD group (one lane each).
const LANES: usize = 4;
/// SIMD groups per rayon task: 16 groups = 4096 pixels, enough work to pay for a task.
const GROUPS_PER_TASK: usize = 16;

/// The partial moments of the four whole chunks `c0..c0 + 4`: `core::regression::
/// accumulate_moment` with one chunk per lane, the same operations in the same order (the
/// libm functions through their bit-exact ports in [`crate::simd`]).
#[inline(never)]
fn chunk_lanes<const INTERCEPT: bool, const HESSIAN: bool>(
    features: &[f32],
    y: &[f32],
    theta: &Theta<f32>,
    c0: usize,
) -> [Moments<f32>; LANES] {
    use crate::simd::{exp_neg, ln_1p_unit, max};
    use wide::{f32x4, CmpEq, CmpGe, CmpGt};
    let zero = f32x4::ZERO;
    let one = f32x4::ONE;
    let th = theta.map(f32x4::splat);
    let mut count = zero;
    let mut mass = [zero; 2];
    let mut cost = [zero; 2];
    let mut grad = [[zero; 4]; 2];
    let mut hess = [[zero; 10]; 2];
    // The four chunks as fixed-size arrays: no bounds checks in the loop.
    let fc: [&[f32; 4 * CHUNK]; LANES] = core::array::from_fn(|l| {
        let c = c0 + l;
        features[4 * c * CHUNK..4 * (c + 1) * CHUNK]
            .try_into()
            .expect("a whole chunk")
    });
    let yc: [&[f32; CHUNK]; LANES] = core::array::from_fn(|l| {
        let c = c0 + l;
        y[c * CHUNK..(c + 1) * CHUNK]
            .try_into()
            .expect("a whole chunk")
    });
    for i in 0..CHUNK {
        let row = |l: usize| {
            let f = fc[l];
            f32x4::from([f[4 * i], f[4 * i + 1], f[4 * i + 2], f[4 * i + 3]])
        };
        let [x1, x2, x3, valid] = f32x4::transpose([row(0), row(1), row(2), row(3)]);
        // A pixel without fluid gets x̂ = 0, y = 0 and class weights 0: its terms are then
        // ±0 (finite factors times 0), and adding ±0 leaves a partial sum unchanged.
        let fluid = valid.cmp_gt(zero);
        if fluid.none() {
            // Every term of the four pixels is ±0: nothing to add.
            continue;
        }
        let yv = f32x4::from([yc[0][i], yc[1][i], yc[2][i], yc[3][i]]) & fluid;
        let xm = [
            x1 & fluid,
            x2 & fluid,
            x3 & fluid,
            if INTERCEPT { -valid & fluid } else { zero },
        ];
        let z = th[0] * xm[0] + th[1] * xm[1] + th[2] * xm[2] + th[3] * xm[3];
        let e = exp_neg(-z.abs());
        // 1/(1 + e) or e/(1 + e): one division of the selected numerator, the same bits.
        let h = z.cmp_ge(zero).blend(one, e) / (one + e);
        let sp = max(z, zero) + ln_1p_unit(e);
        let sp_neg = sp - z;
        let loss = yv * sp_neg + (one - yv) * sp;
        let cls = [yv, (one - yv) & fluid];
        let r = h - yv;
        let curv = h * (one - h);
        count += one & fluid;
        // A class whose weight is 0 in all four lanes adds ±0 everywhere (every factor is
        // finite once z is): skip it. Most pixels are calm, y = 0 exactly.
        let finite = z.is_finite().all();
        for c in 0..2 {
            if finite && cls[c].cmp_eq(zero).all() {
                continue;
            }
            mass[c] += cls[c];
            cost[c] += cls[c] * loss;
            for j in 0..4 {
                grad[c][j] += cls[c] * r * xm[j];
            }
            if HESSIAN {
                for j in 0..4 {
                    for k in j..4 {
                        hess[c][packed(j, k)] += cls[c] * curv * xm[j] * xm[k];
                    }
                }
            }
        }
    }
    let mut out = [Moments::<f32>::default(); LANES];
    let lane = |v: f32x4, l: usize| v.to_array()[l];
    for (l, m) in out.iter_mut().enumerate() {
        m.count = lane(count, l);
        for c in 0..2 {
            m.mass[c] = lane(mass[c], l);
            m.cost[c] = lane(cost[c], l);
            for j in 0..4 {
                m.grad[c][j] = lane(grad[c][j], l);
            }
            for j in 0..10 {
                m.hess[c][j] = lane(hess[c][j], l);
            }
        }
    }
    out
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn update_y(
    dims: Dims,
    features: &[f32],
    y_prev: &[f32],
    theta: &Theta<f32>,
    intercept: bool,
    step: YUpdate<f32>,
    y: &mut [f32],
) -> Result<f32, CpuError> {
    let n = dims.len();
    check_len("features", 4 * n, features.len())?;
    check_len("y_prev", n, y_prev.len())?;
    check_len("y", n, y.len())?;
    // The largest change: a max, so the result does not depend on the split.
    let dmax = y
        .par_chunks_mut(Y_BLOCK)
        .enumerate()
        .map(|(b, yb)| {
            let i0 = b * Y_BLOCK;
            let mut dmax = 0.0f32;
            let quads = yb.len() / 4;
            for k in 0..quads {
                let i = i0 + 4 * k;
                let d = update_y4(
                    features,
                    y_prev,
                    theta,
                    intercept,
                    step,
                    i,
                    &mut yb[4 * k..],
                );
                dmax = d.into_iter().fold(dmax, f32::max);
            }
            for (k, yi) in yb.iter_mut().enumerate().skip(4 * quads) {
                let i = i0 + k;
                let ny = update_y_pixel(feat(features, i), *yi, y_prev[i], theta, intercept, step);
                dmax = dmax.max((ny - *yi).abs());
                *yi = ny;
            }
            dmax
        })
        .reduce(|| 0.0f32, f32::max);
    Ok(dmax)
}

/// Pixels per rayon task of the y update.
const Y_BLOCK: usize = 4096;

/// `core::regression::update_y_pixel` for the four pixels `i..i + 4` (the same operations
/// in the same order lane by lane), writing `y[..4]`; returns the four |Δy|.
#[inline(always)]
fn update_y4(
    features: &[f32],
    y_prev: &[f32],
    theta: &Theta<f32>,
    intercept: bool,
    step: YUpdate<f32>,
    i: usize,
    y: &mut [f32],
) -> [f32; 4] {
    use crate::simd::clamp_to;
    use wide::{f32x4, CmpGt};
    let zero = f32x4::ZERO;
    let one = f32x4::ONE;
    let [x1, x2, x3, valid] = crate::simd::load_transposed(features, 4 * i);
    let x4 = if intercept { -valid } else { zero };
    let th = theta.map(f32x4::splat);
    let z = th[0] * x1 + th[1] * x2 + th[2] * x3 + th[3] * x4;
    let yp: [f32; 4] = y_prev[i..i + 4].try_into().expect("four pixels");
    let yp = f32x4::from(yp);
    let yo: [f32; 4] = y[..4].try_into().expect("four pixels");
    let yo = f32x4::from(yo);
    let ny = match step {
        YUpdate::Exact { inv_two_mu } => clamp_to(yp + z * f32x4::splat(inv_two_mu), zero, one),
        YUpdate::Brier { kappa } => {
            // core::regression::sigmoid lane by lane: e = expf(−|z|), then 1/(1+e) or e/(1+e).
            use wide::CmpGe;
            let e = crate::simd::exp_neg(-z.abs());
            let h = z.cmp_ge(zero).blend(one / (one + e), e / (one + e));
            clamp_to(yp + f32x4::splat(kappa) * (h - yp), zero, one)
        }
        YUpdate::Explicit { alpha2, mu } => {
            let two_mu = f32x4::splat(2.0) * f32x4::splat(mu);
            clamp_to(
                yo - f32x4::splat(alpha2) * (-z + two_mu * (yo - yp)),
                zero,
                one,
            )
        }
    };
    // A pixel without fluid gets 0.
    let ny = ny & valid.cmp_gt(zero);
    y[..4].copy_from_slice(&ny.to_array());
    (ny - yo).abs().to_array()
}

#[cfg(test)]
mod tests {
    use super::*;
    use spindrift_core::reduce::fixed_order_sum;
    use spindrift_core::regression::moment_term;

    fn bits(m: &Moments<f32>) -> Vec<u32> {
        let mut v = vec![m.count.to_bits()];
        for c in 0..2 {
            v.extend([m.mass[c].to_bits(), m.cost[c].to_bits()]);
            v.extend(m.grad[c].iter().map(|x| x.to_bits()));
            v.extend(m.hess[c].iter().map(|x| x.to_bits()));
        }
        v
    }

    /// Features spanning small and huge logits (e^{−|z|} normal, subnormal and 0), 10%
    /// pixels without fluid, labels in [0, 1].
    fn problem(n: usize, seed: u32) -> (Vec<f32>, Vec<f32>) {
        let mut s = seed.wrapping_mul(0x9e37_79b9) | 1;
        let mut u = move || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s as f32 / u32::MAX as f32
        };
        let mut f = vec![0.0f32; 4 * n];
        let mut y = vec![0.0f32; n];
        for i in 0..n {
            if u() < 0.1 {
                continue;
            }
            let scale = [0.01f32, 1.0, 30.0, 300.0][(u() * 4.0) as usize % 4];
            f[4 * i..4 * i + 4].copy_from_slice(&[scale * u(), scale * u(), u(), 1.0]);
            y[i] = if u() < 0.5 { 0.0 } else { u() };
        }
        (f, y)
    }

    #[test]
    fn y_update_is_the_core_per_pixel_function_bit_for_bit() {
        let n = 4 * 2000 + 3;
        let (f, y0) = problem(n, 9);
        let y_prev: Vec<f32> = y0.iter().map(|v| 1.0 - v).collect();
        let dims = Dims::new(n as u32, 1);
        for step in [
            YUpdate::Exact { inv_two_mu: 0.37 },
            YUpdate::Explicit {
                alpha2: 0.05,
                mu: 2.5,
            },
        ] {
            for intercept in [false, true] {
                let theta = [0.3f32, -0.2, 0.05, 1.0];
                let mut y = y0.clone();
                let d = update_y(dims, &f, &y_prev, &theta, intercept, step, &mut y).unwrap();
                let mut dmax = 0.0f32;
                for i in 0..n {
                    let want =
                        update_y_pixel(feat(&f, i), y0[i], y_prev[i], &theta, intercept, step);
                    assert_eq!(y[i].to_bits(), want.to_bits(), "pixel {i} {step:?}");
                    dmax = dmax.max((want - y0[i]).abs());
                }
                assert_eq!(d.to_bits(), dmax.to_bits());
                assert!(d > 0.0);
            }
        }
    }

    fn same(a: &[u32], b: &[u32]) -> bool {
        a.iter()
            .zip(b)
            .all(|(&x, &y)| x == y || (f32::from_bits(x).is_nan() && f32::from_bits(y).is_nan()))
    }

    #[test]
    fn moments_are_the_fixed_order_sum_of_the_core_terms_bit_for_bit() {
        // Whole groups, a partial last chunk, fewer than four chunks, one pixel; and a
        // problem whose first quarter has no fluid and third quarter y = 0 (the groups
        // the kernel skips in part or whole).
        for (n, seed, blocks) in [
            (64 * 4 * 40, 1u32, false),
            (64 * 4 * 40, 5, true),
            (64 * 37 + 13, 2, false),
            (150, 3, false),
            (1, 4, false),
        ] {
            let (mut f, mut y) = problem(n, seed);
            if blocks {
                f[..n].fill(0.0);
                y[n / 2..3 * n / 4].fill(0.0);
            }
            let dims = Dims::new(n as u32, 1);
            // The last θ overflows z to ±∞ on the large features: NaN sums, as in the core.
            for theta in [
                [0.3f32, -0.2, 0.5, 1.0],
                [-2.0, 1.5, 0.1, -0.5],
                [1e37, 0.0, 0.0, 0.0],
            ] {
                for intercept in [false, true] {
                    for hessian in [false, true] {
                        let got =
                            logistic_moments(dims, &f, &y, &theta, intercept, hessian).unwrap();
                        let mut scratch = vec![Moments::default(); chunk_count(n)];
                        let want = fixed_order_sum(
                            n,
                            &mut scratch,
                            Moments::default(),
                            Moments::add,
                            |i| moment_term(feat(&f, i), y[i], &theta, intercept, hessian),
                        );
                        assert!(
                            same(&bits(&got), &bits(&want)),
                            "n {n} θ {theta:?} intercept {intercept} hessian {hessian}: \
                             {got:?} vs {want:?}"
                        );
                    }
                }
            }
        }
    }
}

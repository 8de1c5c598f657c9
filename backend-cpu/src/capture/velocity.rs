//! The velocity pass of the CPU capture (see the parent module's docs, "Velocity"): the
//! cells' heads, each row of them in particle order, splatted by bands of pixel rows, a
//! head's terms into a block of pixels at once: vector lanes, four (a row of four pixels)
//! or, where the CPU has AVX2, eight (two rows of four), with the scalar bits either way
//! ([`SplatLanes`]).

use super::lanes::Lanes;
#[cfg(target_arch = "x86_64")]
use super::lanes::F8;
use super::{reach_cells, CaptureScratch};
use rayon::prelude::*;
use spindrift_core::capture::{surface_point, CaptureParams, FOOTPRINT_SLACK};
use spindrift_core::is_fluid;

/// Pixel rows per band of the velocity splat (a band writes its rows only; a multiple of
/// a block's rows).
const SPLAT_BAND: usize = 4;

/// Pixel columns of a block (its rows: the lanes over `COLS`).
const COLS: usize = 4;

/// A block of pixels of a band, `COLS` columns by `V::LANES / COLS` rows (lane `l` is row
/// `l / COLS`, column `l % COLS`): their surface points' y (NaN: no fluid) and sums
/// (`Σ W·v` per component, `Σ W`), together so that one head's terms touch one block.
#[derive(Clone, Copy)]
struct Block<V> {
    y: V,
    v: [V; 3],
    w: V,
}

impl<V: Lanes> Block<V> {
    fn empty() -> Self {
        Self {
            y: V::splat(f32::NAN),
            v: [V::splat(0.0); 3],
            w: V::splat(0.0),
        }
    }

    /// Adds a head's terms into the block's pixels: surface points `(px, y, ·)`, each
    /// lane's `dz²` given (+∞: the lane's row takes no terms). Lane by lane the same
    /// operations as `velocity_weight(distance2(..))` and the sums' `+=`.
    #[inline(always)]
    fn splat<const FINITE: bool>(&mut self, px: V, hd: &Head<V>, dz2: V, hh: V) {
        let dx = hd.x - px;
        let dy = hd.y - self.y;
        let d2 = (dx * dx + dy * dy) + dz2;
        let q = V::splat(1.0) - d2 / hh;
        let t = q * q * q;
        if FINITE {
            // The weight itself masked (0 where `q ≤ 0`, i.e. no weight, and NaN, i.e. no
            // fluid): `a + 0·v` is `a`, as `0·v` is ±0 for a finite `v` and a sum that
            // starts at +0 is never −0 (x + y = −0 only when both are −0); a weight that
            // underflows to 0 adds nothing either.
            let wm = V::where_positive(q, t);
            for (a, c) in self.v.iter_mut().zip(hd.v) {
                *a = *a + wm * c;
            }
            self.w = self.w + wm;
        } else {
            // As `d2 < h²`, then `velocity_weight > 0` (NaN fails both). 0·∞ is NaN: the
            // lanes without weight keep their sums by selection.
            for (a, c) in self.v.iter_mut().zip(hd.v) {
                *a = V::add_hit(*a, t * c, d2, hh, t);
            }
            self.w = V::add_hit(self.w, t, d2, hh, t);
        }
    }
}

/// A head's centre x and y and velocity in every lane.
struct Head<V> {
    x: V,
    y: V,
    v: [V; 3],
}

/// Which lanes the velocity splat runs on; every choice gives the same bits.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SplatLanes {
    /// Eight lanes (blocks of two rows of four pixels, AVX2) where the CPU has the x86-64
    /// v3 features (AVX2, FMA, BMI; FMA is never formed), four otherwise.
    #[default]
    Best,
    /// Four lanes (blocks of one row of four pixels, SSE2 or NEON) on every CPU.
    Portable,
}

impl SplatLanes {
    /// The lanes this choice runs on, on this CPU: 8 or 4.
    pub fn width(self) -> usize {
        #[cfg(target_arch = "x86_64")]
        if self == Self::Best && pulp::x86::V3::is_available() {
            return 8;
        }
        4
    }
}

/// The velocity pass's per-pixel arrays, kept in [`CaptureScratch`] across layers and
/// frames (fresh pages fault one by one).
#[derive(Clone, Debug, Default)]
pub(super) struct VelocityScratch {
    dmax_rows: Vec<f32>,
    dmax: Vec<f32>,
    /// Per entry of the rows' lists, the head tag: the column of the head's cell plus one,
    /// 0 where none (the pass clears the tags it picks). Between passes all 0; the binning
    /// also holds the keys of its sort by row in this allocation.
    pub(super) mark: Vec<u32>,
}

/// Velocity pass: the kernel-weighted mean velocity at each fluid pixel's surface point
/// (3 floats per pixel, 0 where no fluid).
///
/// A splat of the cells' heads: a particle carries weight only within `h` of a surface
/// point, so in a cell sorted by `g` the particles from the first one with `g − D ≥ M`
/// on carry none — `D` the deepest surface within reach of the cell, `M` the rounding
/// margin at the deepest surface of the layer (the depth pass's bound, with the surface
/// for the sphere). Each row's heads are tagged at their places in the row's list of
/// particles in index order, then picked (and their tags cleared) by reading that list;
/// then each band of pixel rows takes the rows of heads that
/// reach it in order, top to bottom, and adds their terms into its pixels: every pixel
/// sums the terms of the splat of all active particles, in its (row, index) order.
pub(super) fn capture_velocity(
    p: &CaptureParams,
    bins: &CaptureScratch,
    pos: impl Fn(usize) -> [f32; 3] + Sync,
    vel: impl Fn(usize) -> [f32; 3] + Sync,
    depth: &[f32],
    velocity: &mut [f32],
    scratch: &mut VelocityScratch,
) {
    let (w, hgt) = (p.width as usize, p.height as usize);
    let (cam, h) = (p.camera_y, p.kernel_radius);
    let k = reach_cells(p, h);
    let hh = h * h;
    // A row of cells whose nearest point lies at least h from a pixel row's centres holds
    // no particle within h of them (the slack covers the rounding of `z / s`): the row
    // offsets in reach, each side (the own row always is, h being positive).
    let hs = h / p.pixel_size;
    let gap = |o: usize| (o as f32 - 0.5 - FOOTPRINT_SLACK).max(0.0);
    let kz = (1..=k)
        .take_while(|&dz| gap(dz) * gap(dz) < hs * hs * (1.0 + 1e-3))
        .count();
    // The deepest fluid surface within k cells of each cell (−∞ where none): a separable
    // max over rows (of each row padded with k cells of −∞ each side), then columns. (Of
    // equal values, either zero may win: the cut below gives the same for both.)
    let VelocityScratch {
        dmax_rows,
        dmax,
        mark,
    } = scratch;
    dmax_rows.clear();
    dmax_rows.resize(w * hgt, f32::NEG_INFINITY);
    dmax_rows
        .par_chunks_mut(w)
        .enumerate()
        .for_each(|(z, row)| {
            let mut pad = vec![f32::NEG_INFINITY; w + 2 * k];
            for (o, &d) in pad[k..].iter_mut().zip(&depth[z * w..(z + 1) * w]) {
                if is_fluid(d) {
                    *o = d;
                }
            }
            for (x, o) in row.iter_mut().enumerate() {
                *o = pad[x..=x + 2 * k]
                    .iter()
                    .fold(f32::NEG_INFINITY, |a, &d| a.max(d));
            }
        });
    dmax.clear();
    dmax.resize(w * hgt, f32::NEG_INFINITY);
    dmax.par_chunks_mut(w).enumerate().for_each(|(z, row)| {
        let (z0, z1) = (z.saturating_sub(k), (z + k).min(hgt - 1));
        for cz in z0..=z1 {
            for (o, &d) in row.iter_mut().zip(&dmax_rows[cz * w..(cz + 1) * w]) {
                *o = o.max(d);
            }
        }
    });
    // The margin of the gather's test `g − d ≥ m` (no weight), at the largest |d|.
    let dabs = depth
        .iter()
        .filter(|d| is_fluid(**d))
        .fold(0.0f32, |a, d| a.max(d.abs()));
    let margin = h * (1.0 + 1e-3) + 8.0 * f32::EPSILON * (cam.abs() + 2.0 * dabs + 2.0 * h);
    // Each row's heads in particle order: the heads of its cells (the active particles
    // from the top down to the cut) tagged at their places in the row's list of particles
    // in index order with the column of their cell plus one, then picked by reading that
    // list in order, each with its column, and their tags cleared for the next pass (8
    // bytes a head: the splat reads its centre and velocity, in index order). A row's
    // cells hold only the row's particles, so a row task touches only its row's tags.
    let mut rows = Vec::with_capacity(hgt);
    let mut rest = &mut mark[..];
    for z in 0..hgt {
        let span = bins.row_span(z);
        let (tags, tail) = rest.split_at_mut(span.len());
        rows.push((z, span.start, tags));
        rest = tail;
    }
    let heads: Vec<Vec<(u32, u32)>> = rows
        .into_par_iter()
        .map(|(z, base, tags)| {
            for (x, c) in (z * w..(z + 1) * w).enumerate() {
                let top = dmax[c];
                if top == f32::NEG_INFINITY {
                    continue;
                }
                let tag = x as u32 + 1;
                for sl in bins.active(c) {
                    if sl.g(cam) - top >= margin {
                        break;
                    }
                    tags[sl.at as usize - base] = tag;
                }
            }
            let mut out = Vec::new();
            for (j, t) in tags.iter_mut().enumerate() {
                if *t != 0 {
                    out.push((bins.member(base + j) as u32, *t - 1));
                    *t = 0;
                }
            }
            out
        })
        .collect();
    let band = Band {
        p,
        kz,
        heads: &heads,
        k,
        run: (2 * (k + 1) + 2 * COLS - 3) / COLS,
        hh,
        pos: &pos,
        vel: &vel,
        depth,
    };
    let bands = velocity.par_chunks_mut(3 * w * SPLAT_BAND).enumerate();
    #[cfg(target_arch = "x86_64")]
    if bins.lanes == SplatLanes::Best {
        if let Some(v3) = pulp::x86::V3::try_new() {
            // Each band's whole splat inlined into a function compiled with the v3
            // features (the closures rayon calls are compiled without them).
            let spx = band.columns::<F8>();
            bands.for_each(|(b, out)| {
                BLOCKS8.with_borrow_mut(|blocks| {
                    let job = BandJob {
                        band: &band,
                        b,
                        spx: &spx,
                        blocks,
                        out,
                    };
                    pulp::Simd::vectorize(v3, job)
                })
            });
            return;
        }
    }
    let spx = band.columns::<wide::f32x4>();
    bands.for_each_init(Vec::new, |blocks, (b, out)| {
        band.splat_band(b, &spx, blocks, out)
    });
}

#[cfg(target_arch = "x86_64")]
thread_local! {
    /// A band's blocks of eight lanes, kept by each thread (a row of the image's blocks,
    /// 23 KB at 288 pixels): allocated anew for every band, these 32-byte aligned blocks
    /// fragmented the heap (the main job's peak RSS 96 → 98 MB).
    static BLOCKS8: std::cell::RefCell<Vec<Block<F8>>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// One band's splat on eight lanes, for [`pulp::Simd::vectorize`].
#[cfg(target_arch = "x86_64")]
struct BandJob<'a, 'b, P, Q> {
    band: &'a Band<'b, P, Q>,
    b: usize,
    spx: &'a [F8],
    blocks: &'a mut Vec<Block<F8>>,
    out: &'a mut [f32],
}

#[cfg(target_arch = "x86_64")]
impl<P, Q> pulp::WithSimd for BandJob<'_, '_, P, Q>
where
    P: Fn(usize) -> [f32; 3] + Sync,
    Q: Fn(usize) -> [f32; 3] + Sync,
{
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        self.band
            .splat_band(self.b, self.spx, self.blocks, self.out)
    }
}

/// The splat's inputs, shared by the bands.
struct Band<'a, P, Q> {
    p: &'a CaptureParams,
    /// The rows of pixels in reach of a row of cells, each side.
    kz: usize,
    heads: &'a [Vec<(u32, u32)>],
    k: usize,
    /// The blocks of every line of a head's terms: the most that the `2k + 1` columns of
    /// a cell's reach can touch (their first column the last of a block). A line that
    /// ended at the head's last block (2.7 blocks on average, against 3 at the presets'
    /// kernel) mispredicted its end: ≈ 12% of the velocity pass.
    run: usize,
    hh: f32,
    pos: &'a P,
    vel: &'a Q,
    depth: &'a [f32],
}

impl<P, Q> Band<'_, P, Q>
where
    P: Fn(usize) -> [f32; 3] + Sync,
    Q: Fn(usize) -> [f32; 3] + Sync,
{
    /// The pixel centres' x of a row of blocks, with `run` blocks past the image's
    /// columns (no fluid there), so that a run from any block of the image fits.
    fn columns<V: Lanes>(&self) -> Vec<V> {
        let bw = self.p.width as usize / COLS + self.run;
        (0..bw)
            .map(|b| V::from_fn(|l| self.p.pixel_centre((b * COLS + l % COLS) as u32, 0).0))
            .collect()
    }

    /// One band's splat, with the lines' length fixed at compile time where it is at most
    /// four blocks (the loop over a line's blocks unrolled: ≈ 10% of the pass against a
    /// loop of `self.run` blocks).
    #[inline(always)]
    fn splat_band<V: Lanes>(
        &self,
        band: usize,
        spx: &[V],
        blocks: &mut Vec<Block<V>>,
        out: &mut [f32],
    ) {
        match self.run {
            1 => self.splat_runs::<V, 1>(band, spx, blocks, out),
            2 => self.splat_runs::<V, 2>(band, spx, blocks, out),
            3 => self.splat_runs::<V, 3>(band, spx, blocks, out),
            4 => self.splat_runs::<V, 4>(band, spx, blocks, out),
            _ => self.splat_runs::<V, 0>(band, spx, blocks, out),
        }
    }

    /// One band: its blocks' surface points, then the terms of every head row that reaches
    /// it, top to bottom (in a row, particle order), then the means. Every line of a
    /// head's terms runs over `RUN` blocks (0: `self.run`).
    #[inline(always)]
    fn splat_runs<V: Lanes, const RUN: usize>(
        &self,
        band: usize,
        spx: &[V],
        blocks: &mut Vec<Block<V>>,
        out: &mut [f32],
    ) {
        let p = self.p;
        let (w, hgt) = (p.width as usize, p.height as usize);
        let (cam, k, hh) = (p.camera_y, self.k, self.hh);
        let rpb = V::LANES / COLS;
        const { assert!(V::LANES <= 2 * COLS && SPLAT_BAND.is_multiple_of(2)) };
        let bw = spx.len();
        let z_lo = band * SPLAT_BAND;
        let z_hi = (z_lo + SPLAT_BAND).min(hgt);
        // The band's blocks, a row of them per `rpb` pixel rows; the block and lane of a
        // pixel.
        blocks.clear();
        blocks.resize((z_hi - z_lo).div_ceil(rpb) * bw, Block::empty());
        let at = |z: usize, x: usize| {
            let r = z - z_lo;
            ((r / rpb) * bw + x / COLS, (r % rpb) * COLS + x % COLS)
        };
        let mut spz = [0.0f32; SPLAT_BAND];
        for z in z_lo..z_hi {
            spz[z - z_lo] = p.pixel_centre(0, z as u32).1;
            for x in 0..w {
                let d = self.depth[z * w + x];
                if is_fluid(d) {
                    let (px, pz) = p.pixel_centre(x as u32, z as u32);
                    let (b, l) = at(z, x);
                    *blocks[b].y.lane_mut(l) = surface_point(cam, px, pz, d)[1];
                }
            }
        }
        let hhv = V::splat(hh);
        let run = if RUN > 0 { RUN } else { self.run };
        for (cz, row) in self
            .heads
            .iter()
            .enumerate()
            .take((z_hi - 1 + self.kz).min(hgt - 1) + 1)
            .skip(z_lo.saturating_sub(self.kz))
        {
            // The band's rows in reach of the head's row (never none).
            let (r0, r1) = (
                cz.saturating_sub(self.kz).max(z_lo),
                (cz + self.kz).min(z_hi - 1),
            );
            for &(i, cx) in row {
                let (c3, v) = ((self.pos)(i as usize), (self.vel)(i as usize));
                let cx = cx as usize;
                let finite = v.iter().all(|c| c.is_finite());
                let hd = Head {
                    x: V::splat(c3[0]),
                    y: V::splat(c3[1]),
                    v: v.map(V::splat),
                };
                for s in (r0 - z_lo) / rpb..=(r1 - z_lo) / rpb {
                    // Each line holds a row in reach. Its rows in reach take the head's
                    // terms where near: the squared distance is (dx² + dy²) + dz², rounded
                    // at each step, so at least dz² rounded (rounding is monotone), and a
                    // row with dz² ≥ h² has no weight, exactly. Its lanes get dz² = +∞ (no
                    // weight either: q = −∞), as do a row out of reach. Whether a row is
                    // near follows the head's z, and is selected without a branch.
                    let row = |r: usize| {
                        let z = z_lo + s * rpb + r;
                        let dz = c3[2] - spz[z - z_lo];
                        let d = dz * dz;
                        // (NaN is not near.)
                        if (r0..=r1).contains(&z) && d < hh {
                            d
                        } else {
                            f32::INFINITY
                        }
                    };
                    let d0 = row(0);
                    let d1 = if rpb > 1 { row(1) } else { f32::INFINITY };
                    // Built from the rows' values in registers (a vector load of lanes
                    // stored one by one would stall on the store forwarding).
                    let dz2 = V::from_fn(|l| if l < COLS { d0 } else { d1 });
                    // The run of blocks from column cx − k: it holds the columns cx ± k,
                    // all that the head's cell reaches. Its other lanes may take terms too:
                    // a lane's test is exact, and a pixel in reach of no head's cell has
                    // no weight from any particle.
                    let b0 = cx.saturating_sub(k) / COLS;
                    let line = blocks[s * bw + b0..][..run].iter_mut();
                    let line = line.zip(&spx[b0..][..run]);
                    if finite {
                        line.for_each(|(blk, &px)| blk.splat::<true>(px, &hd, dz2, hhv));
                    } else {
                        line.for_each(|(blk, &px)| blk.splat::<false>(px, &hd, dz2, hhv));
                    }
                }
            }
        }
        for z in z_lo..z_hi {
            for x in 0..w {
                let (b, l) = at(z, x);
                let blk = &blocks[b];
                let o = (z - z_lo) * w + x;
                let (s, a) = (blk.w.lane(l), &mut out[3 * o..3 * o + 3]);
                let v = blk.v.map(|c| c.lane(l));
                if s > 0.0 {
                    let inv = 1.0 / s;
                    a.copy_from_slice(&v.map(|c| c * inv));
                } else {
                    a.copy_from_slice(&v);
                }
            }
        }
    }
}

//! The CPU guided filter against the float64 direct-window reference (issue 2).

mod common;
use common::noise;
use spindrift_core::reference;
use spindrift_core::{Dims, EMPTY};
use spindrift_cpu::guided::guided_filter;

#[derive(Clone, Copy, Debug)]
enum Kind {
    Random,
    Smooth,
    StepEdge,
    DepthLike,
}

fn image(kind: Kind, dims: Dims, seed: u32) -> Vec<f32> {
    let (w, h) = (dims.width as usize, dims.height as usize);
    (0..w * h)
        .map(|i| {
            let (x, z) = ((i % w) as f32 / w as f32, (i / w) as f32 / h.max(1) as f32);
            let u = 0.5 + 0.5 * noise(seed, 0, i as u32, 0);
            let v = match kind {
                Kind::Random => u,
                Kind::Smooth => 0.5 + 0.4 * (5.0 * x).sin() * (3.0 * z).cos(),
                Kind::StepEdge => {
                    if x + 0.3 * z > 0.5 {
                        0.9
                    } else {
                        0.1
                    }
                }
                Kind::DepthLike => {
                    0.6 + 0.2 * (4.0 * x).sin() - if x > 0.7 { 0.3 } else { 0.0 } + 0.01 * (u - 0.5)
                }
            };
            v.clamp(0.0, 1.0)
        })
        .collect()
}

fn max_err(dims: Dims, img: &[f32], r: u32, eps: f32) -> f64 {
    let mut out = vec![0.0f32; dims.len()];
    guided_filter(dims, img, r, eps as f64, &mut out).unwrap();
    let p64: Vec<f64> = img
        .iter()
        .map(|&v| if v < 1e38 { v as f64 } else { f64::NAN })
        .collect();
    let q = reference::guided_filter(dims, &p64, r as usize, eps as f64);
    let mut m = 0.0f64;
    for i in 0..dims.len() {
        if img[i] < 1e38 {
            assert!(out[i].is_finite());
            m = m.max((out[i] as f64 - q[i]).abs());
        } else {
            assert_eq!(out[i], EMPTY);
        }
    }
    m
}

#[test]
fn guided_filter_matches_reference() {
    let sizes = [(1, 1), (15, 15), (37, 53), (288, 144)];
    let mut worst = 0.0f64;
    for (w, h) in sizes {
        let dims = Dims::new(w, h);
        for kind in [Kind::Random, Kind::Smooth, Kind::StepEdge, Kind::DepthLike] {
            for r in [2u32, 5, 7] {
                // The 288×144 direct reference is O(r²) per pixel: cover it at r = 7 only.
                if w == 288 && r != 7 {
                    continue;
                }
                let img = image(kind, dims, w * 31 + h);
                let e = max_err(dims, &img, r, 0.01);
                assert!(e <= 1e-6, "{kind:?} {w}x{h} r={r}: max abs error {e:e}");
                worst = worst.max(e);
            }
        }
    }
    eprintln!(
        "guided filter (f32 out, f64 sums): worst max abs error vs float64 reference {worst:e}"
    );
}

#[test]
fn guided_filter_with_masked_pixels_matches_reference() {
    let dims = Dims::new(37, 53);
    let mut img = image(Kind::DepthLike, dims, 5);
    for (i, v) in img.iter_mut().enumerate() {
        if noise(9, 0, i as u32, 0) > 0.6 || (i % 37) < 3 {
            *v = EMPTY;
        }
    }
    for r in [2, 5, 7] {
        let e = max_err(dims, &img, r, 0.01);
        assert!(e <= 1e-6, "r={r}: {e:e}");
    }
}

#[test]
fn constant_image_comes_back_unchanged() {
    for (w, h) in [(1, 1), (1, 9), (15, 15), (37, 53)] {
        let dims = Dims::new(w, h);
        for c in [0.0f32, 0.37, 1.0] {
            for eps in [0.01f32, 1e-30, 0.0] {
                let img = vec![c; dims.len()];
                let mut out = vec![0.0; dims.len()];
                guided_filter(dims, &img, 5, eps as f64, &mut out).unwrap();
                for &q in &out {
                    assert!((q - c).abs() <= 1e-7, "{w}x{h} c={c} eps={eps}: {q}");
                }
            }
        }
    }
}

#[test]
fn tiny_eps_keeps_the_image_and_huge_eps_gives_the_box_mean() {
    let dims = Dims::new(37, 53);
    let img = image(Kind::Random, dims, 3);
    let mut out = vec![0.0; dims.len()];
    guided_filter(dims, &img, 2, 1e-30, &mut out).unwrap();
    for i in 0..dims.len() {
        assert!((out[i] - img[i]).abs() < 1e-5, "{} vs {}", out[i], img[i]);
    }
    // ε → ∞: a = 0, b = mean: q = mean over windows of window means, never NaN.
    guided_filter(dims, &img, 2, 1e30, &mut out).unwrap();
    let mean: f32 = img.iter().sum::<f32>() / img.len() as f32;
    assert!(out.iter().all(|q| q.is_finite() && (q - mean).abs() < 0.3));
}

#[test]
fn large_depths_are_filtered_in_float64_sums() {
    // Unnormalised depths around 1e6: the sums stay in float64, so the output is the
    // input to float32 rounding (relative 1e-7) where the windows are locally constant.
    let dims = Dims::new(15, 15);
    let img: Vec<f32> = (0..dims.len()).map(|i| 1.0e6 + (i % 3) as f32).collect();
    let mut out = vec![0.0; dims.len()];
    guided_filter(dims, &img, 2, 0.01, &mut out).unwrap();
    assert!(out.iter().all(|q| q.is_finite() && (q - 1.0e6).abs() < 4.0));
}

#[test]
fn bad_arguments_are_typed_errors() {
    let dims = Dims::new(4, 4);
    let img = vec![0.5f32; 16];
    let mut short = vec![0.0f32; 15];
    let e = guided_filter(dims, &img, 2, 0.01, &mut short).unwrap_err();
    assert_eq!(
        spindrift_core::Error::kind(&e),
        spindrift_core::ErrorKind::Shape
    );
    let mut out = vec![0.0f32; 16];
    let e = guided_filter(dims, &img, 2, -1.0, &mut out).unwrap_err();
    assert_eq!(
        spindrift_core::Error::kind(&e),
        spindrift_core::ErrorKind::InvalidParameter
    );
    let e = guided_filter(dims, &img, 2, f64::NAN, &mut out).unwrap_err();
    assert_eq!(
        spindrift_core::Error::kind(&e),
        spindrift_core::ErrorKind::InvalidParameter
    );
    // An empty image is fine.
    guided_filter::<f32>(Dims::new(0, 0), &[], 2, 0.01, &mut []).unwrap();
}

#[test]
fn float64_images_match_reference_to_1e12() {
    for (w, h) in [(53, 37), (15, 15)] {
        let dims = Dims::new(w, h);
        let img: Vec<f64> = image(Kind::DepthLike, dims, 3)
            .iter()
            .map(|&v| v as f64)
            .collect();
        for (r, eps) in [(2u32, 0.001f32), (5, 0.01), (7, 1e-6)] {
            let mut out = vec![0.0f64; dims.len()];
            guided_filter(dims, &img, r, eps as f64, &mut out).unwrap();
            let q = reference::guided_filter(dims, &img, r as usize, eps as f64);
            let e = out
                .iter()
                .zip(&q)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(e < 1e-12, "{w}x{h} r={r} eps={eps}: {e:e}");
        }
    }
}

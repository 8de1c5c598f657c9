//! `spindrift filter`: the guided filter of a 2-D `.npy` image, guidance = input.

use crate::backend::BackendChoice;
use anyhow::{bail, Result};
use spindrift_core::{Dims, EMPTY};
use spindrift_pipeline::io::{read_npy, write_npy_f32, write_npy_f64, NpyArray};
use std::path::PathBuf;

/// Arguments of `spindrift filter`.
#[derive(clap::Args)]
pub struct FilterArgs {
    /// Input image: 2-D float32 or float64 `.npy`, shape (h, w); NaN/±inf = no data
    /// (left out of the means, NaN in the output); |value| must be below 1e19.
    #[arg(long)]
    pub input: PathBuf,
    /// Output `.npy` (float32, or float64 for a float64 input).
    #[arg(long)]
    pub output: PathBuf,
    /// Window radius r (window side 2r+1).
    #[arg(long)]
    pub radius: u32,
    /// Regulariser ε, in the image's units squared.
    #[arg(long, default_value_t = 0.01)]
    pub eps: f64,
    /// Backend.
    #[arg(long, value_enum, default_value_t = BackendChoice::Cpu)]
    pub backend: BackendChoice,
}

pub fn main(a: FilterArgs) -> Result<()> {
    let arr = read_npy(&a.input)?;
    let shape = arr.shape().to_vec();
    if shape.len() != 2 {
        bail!(
            "{}: expected a 2-D array (h, w), found shape {:?}",
            a.input.display(),
            shape
        );
    }
    if a.radius == 0 {
        bail!("--radius must be at least 1");
    }
    if !(a.eps.is_finite() && a.eps >= 0.0) {
        bail!("--eps must be a finite value ≥ 0, got {}", a.eps);
    }
    let dims = Dims::new(shape[1] as u32, shape[0] as u32);
    // One rule with `analyze` (spindrift_pipeline::limits::check_values): NaN and ±∞ are pixels
    // without data, left out of the means and written back as NaN.
    match arr {
        NpyArray::F32(img) => {
            spindrift_pipeline::limits::check_values(
                &a.input,
                img.iter().map(|&v| v as f64),
                shape[1],
                1,
            )?;
            let data: Vec<f32> = img
                .iter()
                .map(|&v| if v.is_finite() { v } else { EMPTY })
                .collect();
            drop(img);
            let mut out = filter_f32(a.backend, dims, &data, a.radius, a.eps)?;
            for (o, d) in out.iter_mut().zip(&data) {
                if *d == EMPTY {
                    *o = f32::NAN;
                }
            }
            Ok(write_npy_f32(&a.output, &shape, out)?)
        }
        NpyArray::F64(img) => {
            spindrift_pipeline::limits::check_values(&a.input, img.iter().copied(), shape[1], 1)?;
            if a.backend == BackendChoice::Wgpu {
                bail!("the wgpu backend filters float32 images only; convert the input or use --backend cpu");
            }
            let empty = EMPTY as f64;
            let data: Vec<f64> = img
                .iter()
                .map(|&v| if v.is_finite() { v } else { empty })
                .collect();
            drop(img);
            let mut out = vec![0.0f64; data.len()];
            spindrift_cpu::guided::guided_filter(dims, &data, a.radius, a.eps, &mut out)?;
            for (o, d) in out.iter_mut().zip(&data) {
                if *d == empty {
                    *o = f64::NAN;
                }
            }
            Ok(write_npy_f64(&a.output, &shape, out)?)
        }
    }
}

fn filter_f32(b: BackendChoice, dims: Dims, data: &[f32], r: u32, eps: f64) -> Result<Vec<f32>> {
    let mut out = vec![0.0f32; data.len()];
    match b {
        BackendChoice::Cpu => {
            spindrift_cpu::guided::guided_filter(dims, data, r, eps, &mut out)?;
        }
        BackendChoice::Wgpu => {
            #[cfg(feature = "wgpu")]
            {
                use spindrift_core::traits::{Backend, ImageStages};
                let g = spindrift_wgpu::WgpuBackend::new()?;
                let mut input = g.alloc(data.len())?;
                g.upload(&mut input, data)?;
                let mut o = g.alloc(data.len())?;
                g.guided_filter(dims, &input, r, eps as f32, &mut o)?;
                g.download(&o, &mut out)?;
            }
            #[cfg(not(feature = "wgpu"))]
            {
                return Err(crate::backend::wgpu_unavailable());
            }
        }
    }
    Ok(out)
}

//! Device-level checks of the buffers and the error paths. Under `CI=true` a missing adapter
//! fails; elsewhere these tests print `SKIP: no GPU adapter (…)` and return.

use spindrift_core::traits::{Backend, ImageStages, Regression};
use spindrift_core::{Dims, ErrorKind, EMPTY};
use spindrift_wgpu::WgpuBackend;
use std::sync::OnceLock;

fn gpu() -> Option<&'static WgpuBackend> {
    static GPU: OnceLock<Option<WgpuBackend>> = OnceLock::new();
    GPU.get_or_init(|| match WgpuBackend::new() {
        Ok(b) => Some(b),
        Err(e) if e.is_no_adapter() && std::env::var("CI").as_deref() != Ok("true") => {
            eprintln!("SKIP: {e}");
            None
        }
        Err(e) => panic!("wgpu backend unavailable: {e}"),
    })
    .as_ref()
}

#[test]
fn adapter_has_a_name() {
    let Some(g) = gpu() else { return };
    let info = g.adapter_info();
    eprintln!(
        "adapter: {} ({:?}, {:?}, driver {} {})",
        info.name, info.device_type, info.backend, info.driver, info.driver_info
    );
    assert!(!g.name().trim().is_empty());
    assert_eq!(g.name(), info.name);
}

#[test]
fn buffers_round_trip_fill_and_copy() {
    let Some(g) = gpu() else { return };
    for len in [1usize, 3, 64, 1000, 70_001] {
        let data: Vec<f32> = (0..len).map(|i| i as f32 * 0.5 - 7.0).collect();
        let mut a = g.alloc(len).unwrap();
        assert_eq!(g.len(&a), len);
        let mut back = vec![1.0f32; len];
        g.download(&a, &mut back).unwrap();
        assert!(back.iter().all(|&v| v == 0.0), "alloc is zero-filled");
        g.upload(&mut a, &data).unwrap();
        g.download(&a, &mut back).unwrap();
        assert_eq!(back, data);
        let mut b = g.alloc(len).unwrap();
        g.copy(&a, &mut b).unwrap();
        g.fill(&mut a, EMPTY).unwrap();
        g.download(&b, &mut back).unwrap();
        assert_eq!(back, data);
        g.download(&a, &mut back).unwrap();
        assert!(back.iter().all(|&v| v == EMPTY));
    }
}

#[test]
fn wrong_lengths_and_parameters_are_typed_errors() {
    let Some(g) = gpu() else { return };
    let dims = Dims::new(4, 3);
    let a = g.alloc(12).unwrap();
    let mut short = g.alloc(11).unwrap();
    let e = g.guided_filter(dims, &a, 2, 0.01, &mut short).unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::Shape);
    let mut out = g.alloc(12).unwrap();
    let e = g.guided_filter(dims, &a, 2, -1.0, &mut out).unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::InvalidParameter);
    let e = g
        .logistic_moments(dims, &a, &a, &[1.0; 4], true, true)
        .unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::Shape);
    let mut host = vec![0.0; 5];
    let e = g.download(&a, &mut host).unwrap_err();
    assert_eq!(spindrift_core::Error::kind(&e), ErrorKind::Shape);
}

#[test]
fn guided_filter_of_a_constant_image_is_the_image() {
    let Some(g) = gpu() else { return };
    for (w, h) in [(1u32, 1u32), (1, 9), (17, 1), (40, 23)] {
        let dims = Dims::new(w, h);
        let n = dims.len();
        let mut a = g.alloc(n).unwrap();
        g.upload(&mut a, &vec![0.3f32; n]).unwrap();
        let mut q = g.alloc(n).unwrap();
        for eps in [0.0f32, 1e-30, 0.01, 1e6] {
            g.guided_filter(dims, &a, 3, eps, &mut q).unwrap();
            let mut out = vec![0.0; n];
            g.download(&q, &mut out).unwrap();
            assert!(out.iter().all(|&v| v == 0.3), "{w}x{h} eps {eps}: {out:?}");
        }
    }
}

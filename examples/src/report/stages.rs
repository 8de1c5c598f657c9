//! The float64 and float32 stages of one resolution and setting: the per-stage errors of
//! the error-vs-time sweep.

use super::*;

/// The 4-channel velocity the analyzer uploads (zero where there is no fluid).
pub(super) fn pack_velocity(depth: &[f32], v: &[f32]) -> Vec<f32> {
    let mut o = vec![0.0f32; 4 * depth.len()];
    for i in 0..depth.len() {
        let c = &v[3 * i..3 * i + 3];
        if depth[i].is_finite() && c.iter().all(|x| x.is_finite()) {
            o[4 * i..4 * i + 4].copy_from_slice(&[c[0], c[1], c[2], 1.0]);
        }
    }
    o
}

pub(super) fn to64(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

/// Per-stage rows: each kernel timed alone and compared with its float64 twin given the
/// same (backend-produced) input: the filter (three radii), the surface features, the
/// regression of those features (against the tight float64 regression, carried over the
/// frames like the analysis carries it) and the level features of one layer.
pub(super) fn stages<B: AnalysisBackend>(
    b: &B,
    name: &str,
    p: &AnalysisParams,
    r: &Resolution,
) -> Result<Vec<Row>>
where
    B::Error: std::error::Error + Send + Sync + 'static,
{
    let dims = r.capture.dims();
    let n = dims.len();
    let fs = FeatureScales::from(&r.scales);
    let ls = LevelScales {
        depth_scale: r.scales.depth_scale,
        particle_diameter: r.scales.particle_diameter,
        lambda: r.scales.lambda,
        inv_v_ref: 1.0 / r.scales.v_ref,
    };
    let nl = r.layers;
    let mut depth_b: Vec<B::Buffer> = (0..nl).map(|_| b.alloc(n)).collect::<Result<_, _>>()?;
    let mut vel_b: Vec<B::Buffer> = (0..nl).map(|_| b.alloc(4 * n)).collect::<Result<_, _>>()?;
    let mut prev_vel = b.alloc(4 * n)?;
    let mut q: Vec<B::Buffer> = (0..3).map(|_| b.alloc(n)).collect::<Result<_, _>>()?;
    let mut smooth: Vec<B::Buffer> = (0..nl).map(|_| b.alloc(n)).collect::<Result<_, _>>()?;
    let mut feat = b.alloc(4 * n)?;
    let mut host = vec![0.0f32; 4 * n];
    let mut norm = vec![0.0f32; n];
    let (mut ef, mut es, mut el) = (Err2::default(), Err2::default(), Err2::default());
    let (mut tf, mut ts, mut tl) = (Vec::new(), Vec::new(), Vec::new());
    let mut prev_host: Option<Vec<f32>> = None;
    let (mut y_prev, mut y_b) = (b.alloc(n)?, b.alloc(n)?);
    b.fill(&mut y_prev, 0.0)?;
    let mut state = spindrift_core::regression::RegressionState::default();
    let mut ref_state = spindrift_core::regression::RegressionState::default();
    let mut y_ref_prev = vec![0.0f64; n];
    let (mut er, mut tr) = (Err2::default(), Vec::new());
    for f in &r.frames {
        let mut norms = Vec::with_capacity(nl);
        for l in 0..nl {
            normalise_depth(&f[l].0, r.scales.depth_scale, &mut norm);
            b.upload(&mut depth_b[l], &norm)?;
            b.upload(&mut vel_b[l], &pack_velocity(&f[l].0, &f[l].1))?;
            norms.push(norm.clone());
        }
        // Guided filter (layer 0, the three radii) and surface features.
        let d64 = to64(&norms[0]);
        let t = Instant::now();
        for (k, &rad) in p.radii.iter().enumerate() {
            b.guided_filter(dims, &depth_b[0], rad, p.eps, &mut q[k])?;
        }
        b.download(&q[2], &mut host[..n])?;
        tf.push(t.elapsed().as_secs_f64() * 1e3);
        let mut q64 = Vec::new();
        for (k, &rad) in p.radii.iter().enumerate() {
            b.download(&q[k], &mut host[..n])?;
            let reference =
                spindrift_core::reference::guided_filter(dims, &d64, rad as usize, p.eps as f64);
            for i in 0..n {
                if is_fluid(norms[0][i]) {
                    ef.add(host[i] as f64, reference[i]);
                }
            }
            q64.push(to64(&host[..n]));
        }
        let t = Instant::now();
        let vel = prev_host.as_ref().map(|_| (&vel_b[0], &prev_vel));
        b.surface_features(
            dims,
            &depth_b[0],
            [&q[0], &q[1], &q[2]],
            vel,
            &fs,
            &mut feat,
        )?;
        b.download(&feat, &mut host)?;
        ts.push(t.elapsed().as_secs_f64() * 1e3);
        let v64 = to64(&pack_velocity(&f[0].0, &f[0].1));
        let pv64 = prev_host.as_ref().map(|v| to64(v));
        let sref = spindrift_core::reference::surface_features(
            dims,
            &d64,
            [&q64[0], &q64[1], &q64[2]],
            pv64.as_ref().map(|pv| (v64.as_slice(), pv.as_slice())),
            &fs,
        );
        for i in 0..n {
            if is_fluid(norms[0][i]) {
                for c in 0..3 {
                    es.add(host[4 * i + c] as f64, sref[4 * i + c]);
                }
            }
        }
        // The regression of those features: the backend's schedule against the tight
        // float64 regression of the same features.
        let f64s = to64(&host);
        let t = Instant::now();
        b.regress(dims, &feat, &y_prev, &mut y_b, &mut state, p)?;
        b.download(&y_b, &mut host[..n])?;
        tr.push(t.elapsed().as_secs_f64() * 1e3);
        let (y_ref, _) =
            spindrift_core::reference::regress(&f64s, &y_ref_prev, &mut ref_state, &tight(*p));
        for i in 0..n {
            if is_fluid(norms[0][i]) {
                er.add(host[i] as f64, y_ref[i]);
            }
        }
        y_ref_prev = y_ref;
        b.copy(&y_b, &mut y_prev)?;
        prev_host = Some(pack_velocity(&f[0].0, &f[0].1));
        b.copy(&vel_b[0], &mut prev_vel)?;
        // Level features of layers 1.. on each layer's q_2.
        if nl > 1 {
            let mut s64 = Vec::with_capacity(nl);
            for l in 0..nl {
                b.guided_filter(dims, &depth_b[l], p.radii[0], p.eps, &mut smooth[l])?;
                b.download(&smooth[l], &mut host[..n])?;
                s64.push(to64(&host[..n]));
            }
            let vel64: Vec<Vec<f64>> = (0..nl)
                .map(|l| to64(&pack_velocity(&f[l].0, &f[l].1)))
                .collect();
            for l in 1..nl {
                let t = Instant::now();
                let ds: Vec<&B::Buffer> = smooth.iter().collect();
                let vs: Vec<&B::Buffer> = vel_b.iter().collect();
                b.level_features(dims, l, &ds, Some(&vs), &ls, &mut feat)?;
                b.download(&feat, &mut host)?;
                tl.push(t.elapsed().as_secs_f64() * 1e3);
                let lref = spindrift_reference::level_features(dims, l, &s64, Some(&vel64), &ls);
                for i in 0..n {
                    if lref[4 * i + 3] > 0.0 {
                        for c in 0..3 {
                            el.add(host[4 * i + c] as f64, lref[4 * i + c]);
                        }
                    }
                }
            }
        }
    }
    let row = |stage: &'static str, times: Vec<f64>, e: Err2| Row {
        group: "stage",
        setting: stage.to_string(),
        stage,
        backend: name.to_string(),
        ms: median(times),
        rel_l2: e.rel(),
        max_abs: e.max,
        pixels: e.n,
        mean_y: f64::NAN,
        mean_ref: f64::NAN,
        pareto: false,
    };
    let mut rows = vec![
        row("filter", tf, ef),
        row("features", ts, es),
        row("regression", tr, er),
    ];
    if nl > 1 {
        // Per level (one layer's level features).
        rows.push(row("level", tl, el));
    }
    Ok(rows)
}

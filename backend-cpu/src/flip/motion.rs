//! The FLIP step's particle motion and grid fill-in: the sort by cell, the velocity
//! extrapolation and its rings, gravity, and the advection with its collisions
//! (`collide`: walls, open sides, solids).

use super::*;

impl FlipSolver {
    pub(super) fn sort(&mut self) {
        transfer::sort_by_cell(
            &self.cfg.grid,
            &mut self.pos,
            &mut self.vel,
            &mut self.ids,
            &mut self.keys,
            &mut self.cell_start,
            &mut self.perm,
            &mut self.tmp3,
        );
    }

    pub(super) fn extrapolate(&mut self, layers: u32) {
        // The three components are independent: one task each.
        let g = self.cfg.grid;
        self.u
            .par_iter_mut()
            .zip(self.valid.par_iter_mut())
            .zip(self.extrapolation.par_iter_mut())
            .enumerate()
            .for_each(|(a, ((u, valid), scratch))| {
                transfer::extrapolate(g.face_dims(a), u, valid, layers, scratch);
            });
    }

    /// The extrapolation rings a step of `dt` needs (see `step`).
    pub(super) fn step_rings(&self, dt: f32) -> u32 {
        let max = self.cfg.layers();
        if self.cfg.extrapolation_layers > 0 {
            return max;
        }
        match self.speed_bound() {
            Ok(s) => {
                let cells = (s * dt / self.cfg.grid.dx).ceil();
                if cells.is_finite() {
                    (cells.max(1.0) as u32 + 2).min(max)
                } else {
                    max
                }
            }
            Err(_) => max,
        }
    }

    pub(super) fn add_gravity(&mut self, dt: f32) {
        for a in 0..3 {
            let gv = self.cfg.gravity[a] * dt;
            if gv == 0.0 {
                continue;
            }
            let th = &self.theta[a];
            self.u[a].par_iter_mut().enumerate().for_each(|(f, u)| {
                if th[f] > 0.0 {
                    *u += gv;
                }
            });
        }
    }

    /// RK2 advection, collisions, removal of the particles that left or were lost.
    pub(super) fn advect(&mut self, dt: f32, t1: f32) -> (u32, u32, u32) {
        let g = self.cfg.grid;
        let n = self.pos.len();
        self.flags.resize(n, KEEP);
        let u = [&self.u[0][..], &self.u[1][..], &self.u[2][..]];
        let du = [&self.u_old[0][..], &self.u_old[1][..], &self.u_old[2][..]];
        let avg = self.cfg.mean_velocity_advection;
        let size = g.size();
        let wall = 1e-3 * g.dx;
        let open = self.cfg.open;
        let solids = &self.solids;
        let sm = self.solid_margin();
        let pic = &self.pic;
        self.pos
            .par_iter_mut()
            .zip(self.vel.par_iter_mut())
            .zip(self.flags.par_iter_mut())
            .enumerate()
            .for_each(|(i, ((p, v), fl))| {
                // RK2 (midpoint) in sub-steps of at most a cell (`advection_substeps`: one
                // for all but the fast particles of a step above CFL 1); the first stage
                // u(x) was sampled by grid-to-particle. Walls and solids after each.
                let vel = |q| {
                    if avg {
                        interpolate_mean_velocity(&g, u, du, q)
                    } else {
                        interpolate_velocity(&g, u, q)
                    }
                };
                // k1 = vel(p), sampled by grid-to-particle.
                let n = advection_substeps(pic[i], dt, g.dx);
                let h = if n == 1 { dt } else { dt / n as f32 };
                let mut x = rk2_from(*p, h, pic[i], vel);
                *fl = collide(&mut x, *p, v, size, wall, &open, solids, sm, t1);
                let mut k = 1;
                while k < n && (*fl == KEEP || *fl == PUSHED) {
                    let prev = x;
                    x = rk2(prev, h, vel);
                    match collide(&mut x, prev, v, size, wall, &open, solids, sm, t1) {
                        KEEP => {}
                        f => *fl = f,
                    }
                    k += 1;
                }
                *p = x;
            });
        let (mut left, mut lost, mut pushed) = (0u32, 0u32, 0u32);
        for &f in &self.flags {
            match f {
                LEFT => left += 1,
                LOST => lost += 1,
                PUSHED => pushed += 1,
                _ => {}
            }
        }
        if left + lost > 0 {
            let mut w = 0;
            for r in 0..n {
                if self.flags[r] != LEFT && self.flags[r] != LOST {
                    self.pos[w] = self.pos[r];
                    self.vel[w] = self.vel[r];
                    self.ids[w] = self.ids[r];
                    w += 1;
                }
            }
            self.pos.truncate(w);
            self.vel.truncate(w);
            self.ids.truncate(w);
        }
        (left, lost, pushed)
    }
}

/// Walls and solids for one particle after advection from `prev`; returns KEEP, LEFT,
/// LOST or PUSHED. A particle inside a solid is projected to its surface along the
/// distance gradient (a few Newton steps, enough for concave corners between solids in
/// most cases); if that fails it goes back to `prev` when `prev` is outside every solid,
/// and only if both fail is it lost (and counted).
#[allow(clippy::too_many_arguments)]
#[inline]
fn collide(
    x: &mut [f32; 3],
    prev: [f32; 3],
    v: &mut [f32; 3],
    size: [f32; 3],
    wall: f32,
    open: &[bool; 6],
    solids: &SolidSet,
    margin: f32,
    t: f32,
) -> u8 {
    if !x.iter().all(|c| c.is_finite()) {
        return LOST;
    }
    for a in 0..3 {
        if x[a] < wall {
            if open[2 * a] {
                return LEFT;
            }
            x[a] = wall;
            v[a] = v[a].max(0.0);
        } else if x[a] > size[a] - wall {
            if open[2 * a + 1] {
                return LEFT;
            }
            x[a] = size[a] - wall;
            v[a] = v[a].min(0.0);
        }
    }
    if solids.is_empty() {
        return KEEP;
    }
    let (mut phi, _) = solids.sdf(*x, t);
    if phi >= margin {
        return KEEP;
    }
    for _ in 0..8 {
        let nrm = solids.normal(*x, t);
        let push = margin - phi;
        for a in 0..3 {
            x[a] = (x[a] + push * nrm[a]).clamp(wall, size[a] - wall);
        }
        phi = solids.sdf(*x, t).0;
        if phi >= 0.5 * margin {
            break;
        }
    }
    if phi < 0.0 {
        let (back, vs) = solids.sdf(prev, t);
        if back < 0.0 {
            return LOST;
        }
        *x = prev;
        *v = vs;
        return PUSHED;
    }
    let (_, vs) = solids.sdf(*x, t);
    let nrm = solids.normal(*x, t);
    let vn = (v[0] - vs[0]) * nrm[0] + (v[1] - vs[1]) * nrm[1] + (v[2] - vs[2]) * nrm[2];
    if vn < 0.0 {
        for a in 0..3 {
            v[a] -= vn * nrm[a];
        }
    }
    PUSHED
}

//! The FLIP step's boundaries: open fractions and solid velocities at the step's end
//! (static, moving spheres, emitters), the cell types, the separating walls, the closed
//! faces, and the emitters (their particles and their faces' velocities).

use super::*;

impl FlipSolver {
    pub(super) fn emitter_active(e: &Emitter, t: f32) -> bool {
        t >= e.start && t < e.end
    }

    /// Open fractions and solid velocities at the end of the step: static fractions, the
    /// moving spheres folded in around their bounding boxes, active emitters' faces.
    pub(super) fn prepare_boundaries(&mut self, t0: f32, t1: f32) {
        if !self.dynamic {
            return;
        }
        let g = self.cfg.grid;
        for a in 0..3 {
            self.theta[a].copy_from_slice(&self.theta_base[a]);
            self.u_solid[a].fill(0.0);
        }
        let boxes = self.solids.moving_node_boxes(&g, t1);
        if !boxes.is_empty() {
            self.node_phi.copy_from_slice(&self.node_phi_static);
            let nd = g.node_dims();
            for bx in &boxes {
                for k in bx[2][0]..bx[2][1] {
                    for j in bx[1][0]..bx[1][1] {
                        for i in bx[0][0]..bx[0][1] {
                            let p = [i as f32 * g.dx, j as f32 * g.dx, k as f32 * g.dx];
                            let ni = g.node_index(i, j, k);
                            let mut phi = self.node_phi_static[ni];
                            for s in &self.solids.solids {
                                if let Solid::Sphere(m) = s {
                                    phi = phi.min(sphere_sdf(p, m.centre_at(t1), m.radius));
                                }
                            }
                            self.node_phi[ni] = phi;
                        }
                    }
                }
                for a in 0..3 {
                    let fd = g.face_dims(a);
                    let lim = |ax: usize| {
                        let lo = bx[ax][0];
                        let hi = bx[ax][1].min(fd[ax]);
                        (lo, hi)
                    };
                    let (x0, x1) = lim(0);
                    let (y0, y1) = lim(1);
                    let (z0, z1) = lim(2);
                    for k in z0..z1 {
                        for j in y0..y1 {
                            for i in x0..x1 {
                                let c = [i, j, k];
                                // Faces whose corners leave the node grid do not exist.
                                if (0..3).any(|ax| ax != a && c[ax] + 1 >= nd[ax]) {
                                    continue;
                                }
                                let f = g.face_index(a, i, j, k);
                                let idx = c[a];
                                let n = g.cells()[a];
                                let wall = (idx == 0 && !self.cfg.open[2 * a])
                                    || (idx == n && !self.cfg.open[2 * a + 1]);
                                let th = if wall {
                                    0.0
                                } else {
                                    let cs = face_corners(&g, a, i, j, k);
                                    face_open_fraction(cs.map(|q| self.node_phi[q]))
                                };
                                self.theta[a][f] = th;
                                let fp = g.face_position(a, i, j, k);
                                for s in &self.solids.solids {
                                    if let Solid::Sphere(m) = s {
                                        if sphere_sdf(fp, m.centre_at(t1), m.radius) < g.dx {
                                            self.u_solid[a][f] = m.velocity_at(t1)[a];
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        // Active emitters: closed faces carrying the nozzle velocity.
        let n = g.cells();
        for (ei, es) in self.emitters.iter().enumerate() {
            if !Self::emitter_active(&es.e, t0) {
                continue;
            }
            let v = es.e.velocity;
            for &c in &es.cells {
                let c = c as usize;
                let ijk = [
                    (c % n[0] as usize) as u32,
                    ((c / n[0] as usize) % n[1] as usize) as u32,
                    (c / (n[0] as usize * n[1] as usize)) as u32,
                ];
                for a in 0..3 {
                    for side in 0..2u32 {
                        let mut fi = ijk;
                        fi[a] += side;
                        let f = g.face_index(a, fi[0], fi[1], fi[2]);
                        let sign = if side == 1 { 1.0 } else { -1.0 };
                        let mut nb = ijk;
                        let inside = if side == 1 {
                            nb[a] += 1;
                            nb[a] < n[a]
                        } else if nb[a] > 0 {
                            nb[a] -= 1;
                            true
                        } else {
                            false
                        };
                        let interior = inside
                            && self.emitter_of[g.cell_index(nb[0], nb[1], nb[2])] as usize
                                == ei + 1;
                        self.theta[a][f] = 0.0;
                        self.u_solid[a][f] = if interior || sign * v[a] > 0.0 {
                            v[a]
                        } else {
                            0.0
                        };
                    }
                }
            }
        }
    }

    /// Fills the empty sub-cells of active emitters; returns the number added.
    pub(super) fn emit(&mut self, t0: f32) -> u32 {
        if self.emitters.is_empty() {
            return 0;
        }
        let g = self.cfg.grid;
        let n = self.cfg.particles_per_axis;
        let n3 = n * n * n;
        let nn = g.cells();
        let stream = self.emit_stream.wrapping_add(1);
        self.emit_stream = stream;
        let mut added = 0u32;
        for es in &self.emitters {
            if !Self::emitter_active(&es.e, t0) {
                continue;
            }
            for &c in &es.cells {
                let c = c as usize;
                let ijk = [
                    (c % nn[0] as usize) as u32,
                    ((c / nn[0] as usize) % nn[1] as usize) as u32,
                    (c / (nn[0] as usize * nn[1] as usize)) as u32,
                ];
                let mut occupied = 0u64;
                for p in self.cell_start[c]..self.cell_start[c + 1] {
                    let x = self.pos[p as usize];
                    let mut s = 0u32;
                    let mut mul = 1u32;
                    for a in 0..3 {
                        let local = (x[a] / g.dx - ijk[a] as f32) * n as f32;
                        let si = (local.floor().max(0.0) as u32).min(n - 1);
                        s += si * mul;
                        mul *= n;
                    }
                    occupied |= 1 << s;
                }
                for sub in 0..n3 {
                    if occupied & (1 << sub) == 0 {
                        let p = jittered_position(
                            &g,
                            ijk,
                            n,
                            sub,
                            self.cfg.jitter,
                            self.cfg.seed,
                            stream,
                        );
                        self.pos.push(p);
                        self.vel.push(es.e.velocity);
                        self.ids.push(self.next_id);
                        self.next_id = self.next_id.wrapping_add(1);
                        added += 1;
                    }
                }
            }
        }
        added
    }

    pub(super) fn classify_cells(&mut self, t0: f32) {
        let cs = &self.cell_start;
        let em = &self.emitter_of;
        let active: Vec<bool> = self
            .emitters
            .iter()
            .map(|e| Self::emitter_active(&e.e, t0))
            .collect();
        self.cell_type
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, t)| {
                let e = em[c];
                *t = if e > 0 && active[e as usize - 1] {
                    EMITTER
                } else if cs[c + 1] > cs[c] {
                    FLUID
                } else {
                    AIR
                };
            });
        if self.solids.is_empty() {
            return;
        }
        // The liquid extends into the solids (as Batty et al. extrapolate the liquid level
        // set): an empty cell whose centre is inside a solid is liquid when a face
        // neighbour holds particles, not a free surface (which would be a p = 0 hole in
        // the water next to every obstacle).
        let g = self.cfg.grid;
        let n = g.cells();
        let (np, cs) = (&self.node_phi, &self.cell_start);
        let has = |c: usize| cs[c + 1] > cs[c] && em[c] == 0;
        self.cell_type
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, t)| {
                if *t != AIR {
                    return;
                }
                let i = (c % n[0] as usize) as u32;
                let j = ((c / n[0] as usize) % n[1] as usize) as u32;
                let k = (c / (n[0] as usize * n[1] as usize)) as u32;
                let mut phi = 0.0f32;
                for (di, dj, dk) in CORNERS {
                    phi += np[g.node_index(i + di, j + dj, k + dk)];
                }
                if phi.is_nan() || phi >= 0.0 {
                    return;
                }
                let nb = [
                    (i > 0).then(|| c - 1),
                    (i + 1 < n[0]).then(|| c + 1),
                    (j > 0).then(|| c - n[0] as usize),
                    (j + 1 < n[1]).then(|| c + n[0] as usize),
                    (k > 0).then(|| c - (n[0] * n[1]) as usize),
                    (k + 1 < n[2]).then(|| c + (n[0] * n[1]) as usize),
                ];
                if nb.iter().flatten().any(|&m| has(m)) {
                    *t = FLUID;
                }
            });
    }

    /// The separating-wall rule ([`PressureConfig::separating`]): cells pulled by a wall
    /// become air and the system is solved again, at most [`pressure::SEPARATION_PASSES`]
    /// times. The report keeps the last solve's residual and sums the iterations.
    pub(super) fn separate_walls(&mut self, rep: &mut PressureReport) {
        let g = self.cfg.grid;
        for _ in 0..pressure::SEPARATION_PASSES {
            let threshold = self.cfg.pressure.tolerance * rep.initial;
            let theta = [&self.theta[0][..], &self.theta[1][..], &self.theta[2][..]];
            let cells = self.ps.wall_tension_cells(&g, theta, threshold);
            if cells.is_empty() {
                return;
            }
            for &c in &cells {
                self.cell_type[c as usize] = AIR;
            }
            self.ps.assemble(
                &g,
                &self.cell_type,
                theta,
                [&self.u[0], &self.u[1], &self.u[2]],
                [&self.u_solid[0], &self.u_solid[1], &self.u_solid[2]],
            );
            let again = self.ps.solve(&self.cfg.pressure);
            *rep = PressureReport {
                cells: again.cells,
                iterations: rep.iterations + again.iterations,
                residual: again.residual,
                initial: rep.initial,
                converged: again.converged,
                released: rep.released + cells.len() as u32,
                solves: rep.solves + 1,
            };
        }
    }

    /// Closed faces (θ = 0) take the solid velocity and count as known.
    pub(super) fn close_faces(&mut self) {
        for a in 0..3 {
            let (th, us) = (&self.theta[a], &self.u_solid[a]);
            self.u[a]
                .par_iter_mut()
                .zip(self.valid[a].par_iter_mut())
                .enumerate()
                .for_each(|(f, (u, v))| {
                    if th[f] <= 0.0 {
                        *u = us[f];
                        *v = 1;
                    }
                });
        }
    }

    /// Particles inside active emitters move with the nozzle.
    pub(super) fn emitter_velocities(&mut self, t0: f32) {
        for es in &self.emitters {
            if !Self::emitter_active(&es.e, t0) {
                continue;
            }
            for &c in &es.cells {
                let c = c as usize;
                for p in self.cell_start[c]..self.cell_start[c + 1] {
                    self.vel[p as usize] = es.e.velocity;
                }
            }
        }
    }
}

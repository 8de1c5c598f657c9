//! Host-side bookkeeping of the diffuse pool for exporters (Blender, Houdini): a stable id
//! and the age of every living particle, kept beside the pool rather than in
//! [`DiffuseParticle`], so the 32-byte record the GPU stores and every stage's arithmetic
//! stay as they are.
//!
//! It works because the pool's order is fully determined: seeds are appended at the back
//! in the order of their birth, and compaction is stable (living particles keep their
//! relative order, [`crate::particles`] step 5). So a backend that, per step, calls
//! [`DiffuseTags::born`] with the number of particles appended, [`DiffuseTags::age`] with
//! the step, and [`DiffuseTags::retain_alive`] on the pool just before it compacts, holds
//! the same ids and ages in pool order as every other backend whose pool is the same.
//!
//! Ids are the order of birth: 0, 1, 2, …, never reused (wrapping after 2³² births).

use crate::particles::DiffuseParticle;
use alloc::vec::Vec;

/// Ids and ages of the diffuse particles, in pool order (see the module docs).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DiffuseTags {
    ids: Vec<u32>,
    ages: Vec<f32>,
    next_id: u32,
}

impl DiffuseTags {
    /// No particle, the first id 0; room for `capacity` particles allocated (not touched).
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            ids: Vec::with_capacity(capacity),
            ages: Vec::with_capacity(capacity),
            next_id: 0,
        }
    }

    /// `n` particles appended to the pool: fresh ids, age 0.
    pub fn born(&mut self, n: usize) {
        for _ in 0..n {
            self.ids.push(self.next_id);
            self.next_id = self.next_id.wrapping_add(1);
        }
        self.ages.resize(self.ids.len(), 0.0);
    }

    /// Every particle lived `dt` seconds more (the step's advection).
    pub fn age(&mut self, dt: f32) {
        for a in &mut self.ages {
            *a += dt;
        }
    }

    /// Keeps the tags of the particles of `pool` that compaction keeps
    /// ([`DiffuseParticle::is_alive`]); `pool` is the pool just before compaction, in the
    /// order of these tags (a length mismatch keeps the common prefix's decision and drops
    /// the rest, which a correct backend never sees).
    pub fn retain_alive(&mut self, pool: &[DiffuseParticle]) {
        let mut w = 0;
        for (r, p) in pool.iter().enumerate().take(self.ids.len()) {
            if p.is_alive() {
                self.ids[w] = self.ids[r];
                self.ages[w] = self.ages[r];
                w += 1;
            }
        }
        self.ids.truncate(w);
        self.ages.truncate(w);
    }

    /// Forgets every particle (the next id is kept: ids are never reused).
    pub fn clear(&mut self) {
        self.ids.clear();
        self.ages.clear();
    }

    /// Ids, in pool order.
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }
    /// Ages (seconds since the start of the step that seeded the particle), in pool order.
    pub fn ages(&self) -> &[f32] {
        &self.ages
    }
    /// Particles tagged.
    pub fn len(&self) -> usize {
        self.ids.len()
    }
    /// True without particles.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }
    /// The id the next born particle gets (= births so far, modulo 2³²).
    pub fn next_id(&self) -> u32 {
        self.next_id
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diffuse::Class;
    use glam::Vec3;

    fn p(life: f32) -> DiffuseParticle {
        DiffuseParticle::new(Vec3::ZERO, Vec3::ZERO, life, Class::Foam)
    }

    #[test]
    fn ids_follow_a_stable_compaction_and_are_never_reused() {
        let mut t = DiffuseTags::with_capacity(8);
        t.born(4);
        t.age(0.5);
        assert_eq!((t.ids(), t.ages()), (&[0, 1, 2, 3][..], &[0.5; 4][..]));
        // Particles 1 and 3 die; 0 and 2 keep their order and age.
        t.retain_alive(&[p(1.0), p(0.0), p(2.0), p(-1.0)]);
        assert_eq!((t.ids(), t.ages()), (&[0, 2][..], &[0.5; 2][..]));
        t.born(2);
        t.age(0.25);
        assert_eq!(t.ids(), &[0, 2, 4, 5]);
        assert_eq!(t.ages(), &[0.75, 0.75, 0.25, 0.25]);
        t.clear();
        t.born(1);
        assert_eq!((t.ids(), t.next_id()), (&[6][..], 7));
        // NaN lifetimes die, as compaction removes them.
        t.retain_alive(&[p(f32::NAN)]);
        assert!(t.is_empty());
    }
}

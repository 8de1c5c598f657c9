//! Compaction and the particle pool of paper §6.4 (twin of
//! `backend-wgpu/shaders/compact.wgsl`): a fixed capacity `n_seed·n_node + n_max` allocated
//! once, the living particles at the front, seeds appended after them.
//!
//! Guarantees: the pool never holds more than its capacity (a seed that does not fit is
//! dropped and counted, never written anywhere) and never reallocates after creation;
//! compaction is the paper's partition made stable — living particles keep their relative
//! order, so a seeded run repeats bit for bit.

use crate::classify::ClassifyScratch;
use crate::CpuError;
use spindrift_core::particles::DiffuseParticle;
use spindrift_core::CoreError;

/// A fixed-capacity pool of diffuse particles.
#[derive(Debug)]
pub struct DiffusePool {
    particles: Vec<DiffuseParticle>,
    capacity: usize,
    /// The classification's sort buffers, kept with the pool they sort (reused by every
    /// step).
    scratch: ClassifyScratch,
}

impl Clone for DiffusePool {
    /// A copy with the whole capacity allocated too (a derived clone would allocate only
    /// the living particles, and the next seeds would reallocate).
    fn clone(&self) -> Self {
        let mut particles = Vec::with_capacity(self.capacity);
        particles.extend_from_slice(&self.particles);
        Self {
            particles,
            capacity: self.capacity,
            scratch: self.scratch.clone_with_room(self.capacity),
        }
    }
}

impl DiffusePool {
    /// An empty pool of `capacity` particles, allocated now (an allocation failure is a
    /// [`CoreError::Capacity`] error, not an abort).
    pub fn with_capacity(capacity: usize) -> Result<Self, CpuError> {
        let mut particles = Vec::new();
        particles
            .try_reserve_exact(capacity)
            .map_err(|_| CoreError::Capacity {
                what: "diffuse particle pool",
                capacity,
            })?;
        Ok(Self {
            particles,
            capacity,
            scratch: ClassifyScratch::default(),
        })
    }

    /// The fixed capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Particles in the pool (the paper's `n_now` after compaction).
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// True when the pool holds no particle.
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// Free slots.
    pub fn room(&self) -> usize {
        self.capacity - self.particles.len()
    }

    /// The particles, front to back.
    pub fn as_slice(&self) -> &[DiffuseParticle] {
        &self.particles
    }

    /// The particles, mutably (their number cannot change through this).
    pub fn as_mut_slice(&mut self) -> &mut [DiffuseParticle] {
        &mut self.particles
    }

    /// The particles and the classification's scratch, both mutably.
    pub(crate) fn parts_mut(&mut self) -> (&mut [DiffuseParticle], &mut ClassifyScratch) {
        (&mut self.particles, &mut self.scratch)
    }

    /// Appends as many of `seeds` as fit, in order; returns `(appended, dropped)`.
    pub fn append(&mut self, seeds: &[DiffuseParticle]) -> (usize, usize) {
        let k = seeds.len().min(self.room());
        self.particles.extend_from_slice(&seeds[..k]);
        (k, seeds.len() - k)
    }

    /// Removes every particle with `t_life ≤ 0` (or NaN), keeping the order of the others;
    /// returns how many were removed.
    pub fn compact(&mut self) -> usize {
        let before = self.particles.len();
        self.particles.retain(DiffuseParticle::is_alive);
        before - self.particles.len()
    }

    /// Empties the pool (the capacity stays allocated).
    pub fn clear(&mut self) {
        self.particles.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use spindrift_core::diffuse::Class;

    #[test]
    fn a_clone_keeps_the_whole_capacity() {
        let mut pool = DiffusePool::with_capacity(64).unwrap();
        let p = DiffuseParticle::new(Vec3::ZERO, Vec3::ZERO, 1.0, Class::Foam);
        pool.append(&[p; 10]);
        let mut copy = pool.clone();
        let before = copy.as_slice().as_ptr();
        assert_eq!(copy.append(&[p; 54]), (54, 0));
        assert_eq!(copy.as_slice().as_ptr(), before, "the copy reallocated");
        assert_eq!((copy.len(), copy.room(), pool.len()), (64, 0, 10));
    }
}

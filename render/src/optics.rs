//! The small pure functions of the shading, shared by every pass: they live in the
//! `no_std` core (`spindrift_core::optics`), which the WGSL of `spindrift-render-wgpu`
//! mirrors line for line; here they are re-exported with the CPU's sRGB table.

pub use spindrift_core::optics::{
    beer_lambert, density_opacity, fresnel_schlick, reflect, shoulder, sky, sprite_profile,
    srgb_encode, sun_direction, sun_specular, to_srgb8, WATER_F0,
};

/// [`to_srgb8`] by table: 4096 steps over the shoulder's output [0, 1] (within one 8-bit
/// level of the exact curve).
pub struct SrgbTable([u8; 4097]);

impl Default for SrgbTable {
    fn default() -> Self {
        let mut t = [0u8; 4097];
        for (i, v) in t.iter_mut().enumerate() {
            *v = srgb_encode(i as f32 / 4096.0);
        }
        SrgbTable(t)
    }
}

impl SrgbTable {
    /// The 8-bit sRGB value of linear `x`.
    #[inline]
    pub fn get(&self, x: f32) -> u8 {
        self.0[((shoulder(x) * 4096.0 + 0.5) as usize).min(4096)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_is_within_one_level_of_the_curve() {
        let t = SrgbTable::default();
        for i in 0..3000 {
            let x = i as f32 / 1000.0;
            assert!((t.get(x) as i32 - to_srgb8(x) as i32).abs() <= 1, "{x}");
        }
        assert_eq!(t.get(f32::NAN), 0);
    }
}

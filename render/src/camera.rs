//! The perspective camera: a pinhole at `eye` looking at `target`, y up, vertical field of
//! view `fov_deg`. Pixel centres are at integer + ½; view depth `z` is the distance along
//! the viewing axis (positive in front of the eye).

use crate::RenderError;
use glam::Vec3;

/// A perspective camera and its image size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye position.
    pub eye: Vec3,
    /// Point looked at.
    pub target: Vec3,
    /// Vertical field of view, degrees.
    pub fov_deg: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

/// A camera with its basis and focal length precomputed.
#[derive(Clone, Copy, Debug)]
pub struct View {
    /// The camera.
    pub camera: Camera,
    /// Right, up and forward unit vectors (a right-handed image: x right, y down on screen).
    pub right: Vec3,
    /// Up on screen.
    pub up: Vec3,
    /// Viewing direction.
    pub forward: Vec3,
    /// Focal length in pixels: `(height/2) / tan(fov/2)`.
    pub focal: f32,
    /// Image centre (pixels).
    pub centre: [f32; 2],
}

/// A point projected into the image: pixel coordinates and view depth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projected {
    /// Horizontal pixel coordinate (0 = left edge of the image).
    pub x: f32,
    /// Vertical pixel coordinate (0 = top edge).
    pub y: f32,
    /// View depth (distance along the viewing axis).
    pub z: f32,
}

impl Camera {
    /// A three-quarter view of the box `[min, max]` (y up): from the front-right, above,
    /// looking slightly down at a point a little below the box centre, at a distance that
    /// fits the box in the image.
    pub fn three_quarter(min: Vec3, max: Vec3, width: u32, height: u32) -> Camera {
        let c = 0.5 * (min + max);
        let size = (max - min).max(Vec3::splat(1e-6));
        let radius = 0.5 * size.length();
        let fov_deg = 40.0f32;
        let aspect = width.max(1) as f32 / height.max(1) as f32;
        let half = (0.5 * fov_deg).to_radians().tan() * aspect.min(1.0);
        let dist = 1.02 * radius / half.atan().sin();
        let dir = Vec3::new(0.55, 0.62, 1.0).normalize();
        let mut cam = Camera {
            eye: c + dir * dist,
            target: c,
            fov_deg,
            width,
            height,
        };
        // The bounding sphere leaves the box small in a wide frame: move the camera along
        // its view line and sideways until the projected box is centred and fills
        // `FILL` of the frame in its tighter direction.
        const FILL: f32 = 0.88;
        for _ in 0..48 {
            let Ok(v) = cam.view() else { break };
            let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
            for i in 0..8 {
                let q = v.project(Vec3::new(
                    if i & 1 == 0 { min.x } else { max.x },
                    if i & 2 == 0 { min.y } else { max.y },
                    if i & 4 == 0 { min.z } else { max.z },
                ));
                if q.z <= 0.0 {
                    return cam;
                }
                lo = [lo[0].min(q.x), lo[1].min(q.y)];
                hi = [hi[0].max(q.x), hi[1].max(q.y)];
            }
            let (w, h) = (width as f32, height as f32);
            let off = [
                0.5 * (lo[0] + hi[0]) - 0.5 * w,
                0.5 * (lo[1] + hi[1]) - 0.5 * h,
            ];
            let back = cam.eye - cam.target;
            let s = back.length() / v.focal;
            let shift = v.right * (off[0] * s) - v.up * (off[1] * s);
            let k = ((hi[0] - lo[0]) / (FILL * w)).max((hi[1] - lo[1]) / (FILL * h));
            if !(k.is_finite() && k > 0.0) {
                break;
            }
            cam.target += shift;
            cam.eye = cam.target + back * k.sqrt();
        }
        cam
    }

    /// Checks the camera and precomputes its basis.
    pub fn view(&self) -> Result<View, RenderError> {
        let bad = |what: &str| RenderError::Camera(what.to_string());
        if !(self.eye.is_finite() && self.target.is_finite()) {
            return Err(bad("eye and target must be finite"));
        }
        if !(self.fov_deg.is_finite() && self.fov_deg > 1.0 && self.fov_deg < 170.0) {
            return Err(bad("fov must lie between 1 and 170 degrees"));
        }
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Err(bad("width and height must lie in 1..=16384"));
        }
        let forward = (self.target - self.eye).normalize_or_zero();
        if forward == Vec3::ZERO {
            return Err(bad("eye and target must differ"));
        }
        let world_up = if forward.y.abs() > 0.999 {
            Vec3::Z
        } else {
            Vec3::Y
        };
        let right = forward.cross(world_up).normalize();
        let up = right.cross(forward);
        let focal = 0.5 * self.height as f32 / (0.5 * self.fov_deg).to_radians().tan();
        Ok(View {
            camera: *self,
            right,
            up,
            forward,
            focal,
            centre: [0.5 * self.width as f32, 0.5 * self.height as f32],
        })
    }
}

impl View {
    /// Projects a world point (`z ≤ 0` for points behind the eye; callers skip those).
    pub fn project(&self, p: Vec3) -> Projected {
        let d = p - self.camera.eye;
        let z = d.dot(self.forward);
        let inv = if z > 1e-9 { self.focal / z } else { 0.0 };
        Projected {
            x: self.centre[0] + d.dot(self.right) * inv,
            y: self.centre[1] - d.dot(self.up) * inv,
            z,
        }
    }

    /// The unit ray direction through pixel coordinates `(x, y)` (a pixel's centre is at
    /// `(i + ½, j + ½)`).
    pub fn ray(&self, x: f32, y: f32) -> Vec3 {
        (self.forward * self.focal + self.right * (x - self.centre[0])
            - self.up * (y - self.centre[1]))
            .normalize()
    }

    /// The world point at view depth `z` on the ray through `(x, y)`.
    pub fn unproject(&self, x: f32, y: f32, z: f32) -> Vec3 {
        let d = self.ray(x, y);
        self.camera.eye + d * (z / d.dot(self.forward))
    }

    /// Pixels per world unit at view depth `z`.
    pub fn pixels_per_unit(&self, z: f32) -> f32 {
        self.focal / z.max(1e-9)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unproject_inverts_project() {
        let cam = Camera::three_quarter(Vec3::ZERO, Vec3::new(1.5, 1.0, 0.75), 320, 180);
        let v = cam.view().unwrap();
        for p in [
            Vec3::ZERO,
            Vec3::new(1.5, 1.0, 0.75),
            Vec3::new(0.3, 0.2, 0.6),
        ] {
            let q = v.project(p);
            let back = v.unproject(q.x, q.y, q.z);
            assert!((back - p).length() < 1e-4, "{p} -> {back}");
        }
    }

    #[test]
    fn three_quarter_view_sees_every_corner() {
        let (lo, hi) = (Vec3::new(-1.0, 0.0, 2.0), Vec3::new(2.0, 0.5, 3.0));
        let cam = Camera::three_quarter(lo, hi, 400, 300);
        let v = cam.view().unwrap();
        for i in 0..8 {
            let c = Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            let q = v.project(c);
            assert!(q.z > 0.0 && (0.0..=400.0).contains(&q.x) && (0.0..=300.0).contains(&q.y));
        }
    }

    #[test]
    fn three_quarter_view_fills_and_centres_the_frame() {
        for (lo, hi, w, h) in [
            (Vec3::ZERO, Vec3::new(1.5, 1.0, 0.75), 1280, 720),
            (Vec3::ZERO, Vec3::new(3.0, 1.0, 1.0), 960, 540),
            (
                Vec3::new(-1.0, 0.0, 2.0),
                Vec3::new(2.0, 0.5, 3.0),
                300,
                400,
            ),
        ] {
            let v = Camera::three_quarter(lo, hi, w, h).view().unwrap();
            let (mut a, mut b) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
            for i in 0..8 {
                let q = v.project(Vec3::new(
                    if i & 1 == 0 { lo.x } else { hi.x },
                    if i & 2 == 0 { lo.y } else { hi.y },
                    if i & 4 == 0 { lo.z } else { hi.z },
                ));
                a = [a[0].min(q.x), a[1].min(q.y)];
                b = [b[0].max(q.x), b[1].max(q.y)];
            }
            let (w, h) = (w as f32, h as f32);
            let fill = ((b[0] - a[0]) / w).max((b[1] - a[1]) / h);
            assert!((0.85..=0.9).contains(&fill), "fill {fill}");
            assert!(a[0] >= 0.0 && a[1] >= 0.0 && b[0] <= w && b[1] <= h);
            assert!(((a[0] + b[0]) - w).abs() < 0.02 * w, "{a:?} {b:?}");
            assert!(((a[1] + b[1]) - h).abs() < 0.02 * h, "{a:?} {b:?}");
        }
    }

    #[test]
    fn bad_cameras_are_errors() {
        let mut c = Camera::three_quarter(Vec3::ZERO, Vec3::ONE, 10, 10);
        c.fov_deg = f32::NAN;
        assert!(c.view().is_err());
        c.fov_deg = 40.0;
        c.target = c.eye;
        assert!(c.view().is_err());
        c.target = Vec3::ZERO;
        c.width = 0;
        assert!(c.view().is_err());
    }
}

//! Pinhole cameras and rays in the transforms.json convention (DESIGN §8): camera-to-world
//! matrices with OpenGL axes (the camera looks down −z, y up), pixel (i, j) sampled at its
//! centre, image rows counted from the top.

use glam::{Mat3, Vec3};

/// A ray with unit direction; distances along it are in world units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// World-space start point (the camera centre for primary rays).
    pub origin: Vec3,
    /// Unit direction.
    pub dir: Vec3,
}

impl Ray {
    /// The point at distance `t` along the ray.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.dir * t
    }
}

/// A pinhole camera: intrinsics in pixels and a camera-to-world pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Rows of the 3×4 camera-to-world matrix (rotation | translation), OpenGL axes.
    pub c2w: [[f32; 4]; 3],
    /// Focal length along x, in pixels.
    pub fx: f32,
    /// Focal length along y, in pixels.
    pub fy: f32,
    /// Principal point x, in pixels from the left edge.
    pub cx: f32,
    /// Principal point y, in pixels from the top edge.
    pub cy: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Camera {
    /// A camera from a horizontal field of view (radians), as `camera_angle_x` gives it:
    /// fx = fy = 0.5·w / tan(0.5·angle), principal point at the image centre.
    pub fn from_fov_x(c2w: [[f32; 4]; 3], angle_x: f32, width: u32, height: u32) -> Self {
        let f = 0.5 * width as f32 / (0.5 * angle_x).tan();
        Camera { c2w, fx: f, fy: f, cx: 0.5 * width as f32, cy: 0.5 * height as f32, width, height }
    }

    /// A camera at `eye` looking at `target` with the given world `up` hint.
    pub fn look_at(eye: Vec3, target: Vec3, up: Vec3, angle_x: f32, width: u32, height: u32) -> Self {
        let back = (eye - target).normalize(); // camera +z points away from the view
        let right = up.cross(back).normalize();
        let cam_up = back.cross(right);
        let c2w = [
            [right.x, cam_up.x, back.x, eye.x],
            [right.y, cam_up.y, back.y, eye.y],
            [right.z, cam_up.z, back.z, eye.z],
        ];
        Self::from_fov_x(c2w, angle_x, width, height)
    }

    /// The same camera at `width`×`height` pixels: focal lengths and principal point
    /// scaled per axis, so the view keeps its framing (stretched when the aspect changes).
    pub fn resized(&self, width: u32, height: u32) -> Self {
        let (sx, sy) = (width as f32 / self.width.max(1) as f32, height as f32 / self.height.max(1) as f32);
        Camera { fx: self.fx * sx, fy: self.fy * sy, cx: self.cx * sx, cy: self.cy * sy, width, height, ..*self }
    }

    /// Camera centre in world space.
    pub fn position(&self) -> Vec3 {
        Vec3::new(self.c2w[0][3], self.c2w[1][3], self.c2w[2][3])
    }

    /// Viewing direction (world space) of the camera's −z axis.
    pub fn forward(&self) -> Vec3 {
        -Vec3::new(self.c2w[0][2], self.c2w[1][2], self.c2w[2][2])
    }

    /// The ray through continuous image coordinates (`px`, `py`) in pixels from the
    /// top-left corner; the centre of pixel (i, j) is (i + 0.5, j + 0.5).
    #[inline]
    pub fn ray_through(&self, px: f32, py: f32) -> Ray {
        let d = Vec3::new((px - self.cx) / self.fx, -(py - self.cy) / self.fy, -1.0);
        let m = &self.c2w;
        let w = Vec3::new(
            m[0][0] * d.x + m[0][1] * d.y + m[0][2] * d.z,
            m[1][0] * d.x + m[1][1] * d.y + m[1][2] * d.z,
            m[2][0] * d.x + m[2][1] * d.y + m[2][2] * d.z,
        );
        Ray { origin: self.position(), dir: w.normalize() }
    }

    /// Whether the camera defines rays at all: a finite pose with an invertible rotation,
    /// finite positive focal lengths and a finite principal point. A degenerate camera
    /// (NaN anywhere, a zero or infinite focal length, a collapsed rotation) renders an
    /// empty frame instead of NaN pixels or one ray repeated over the image.
    pub fn is_usable(&self) -> bool {
        let m = &self.c2w;
        let finite = m.iter().flatten().all(|v| v.is_finite()) && self.cx.is_finite() && self.cy.is_finite();
        let focal = [self.fx, self.fy].iter().all(|f| f.is_finite() && *f > 0.0);
        let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
        finite && focal && det.is_finite() && det.abs() > 1e-12
    }

    /// The ray through the centre of pixel (column `i`, row `j`).
    #[inline]
    pub fn pixel_ray(&self, i: u32, j: u32) -> Ray {
        self.ray_through(i as f32 + 0.5, j as f32 + 0.5)
    }
}

impl Camera {
    /// The world → image map of this camera, set up once for many points; `None` when
    /// the camera-to-world rotation is singular.
    pub fn projection(&self) -> Option<Projection> {
        if !self.is_usable() {
            return None;
        }
        let m = &self.c2w;
        let c2w = Mat3::from_cols(
            Vec3::new(m[0][0], m[1][0], m[2][0]),
            Vec3::new(m[0][1], m[1][1], m[2][1]),
            Vec3::new(m[0][2], m[1][2], m[2][2]),
        );
        let w2c = c2w.inverse();
        w2c.is_finite().then_some(Projection { w2c, centre: self.position(), cam: *self })
    }

    /// Continuous pixel coordinates of world point `x` and its distance from the camera
    /// centre; `None` behind the camera. For many points use [`Camera::projection`].
    ///
    /// ```
    /// use glam::Vec3;
    /// use selvedge_types::Camera;
    /// let cam = Camera::look_at(Vec3::new(0.0, 0.0, 2.0), Vec3::ZERO, Vec3::Y, 0.8, 64, 64);
    /// // The ray through a pixel centre and back.
    /// let ray = cam.pixel_ray(10, 20);
    /// let ([x, y], dist) = cam.project(ray.at(1.5)).expect("in front of the camera");
    /// assert!((x - 10.5).abs() < 1e-3 && (y - 20.5).abs() < 1e-3 && (dist - 1.5).abs() < 1e-4);
    /// assert!(cam.project(Vec3::new(0.0, 0.0, 3.0)).is_none()); // behind it
    /// ```
    pub fn project(&self, x: Vec3) -> Option<([f32; 2], f32)> {
        self.projection()?.project(x)
    }
}

/// World → image of one camera (the inverse of [`Camera::ray_through`]): continuous
/// pixel coordinates from the top-left corner, and the distance from the camera centre.
#[derive(Debug, Clone, Copy)]
pub struct Projection {
    w2c: Mat3,
    centre: Vec3,
    cam: Camera,
}

impl Projection {
    /// Pixel coordinates (pixel (i, j)'s centre is (i + 0.5, j + 0.5)) and distance of
    /// `x`; `None` for points on or behind the camera plane and for non-finite input.
    #[inline]
    pub fn project(&self, x: Vec3) -> Option<([f32; 2], f32)> {
        let d = self.w2c * (x - self.centre);
        let z = -d.z;
        let in_front = z > 1e-9; // false for NaN too
        if !in_front {
            return None;
        }
        let px = self.cam.cx + self.cam.fx * d.x / z;
        let py = self.cam.cy - self.cam.fy * d.y / z;
        let dist = (x - self.centre).length();
        (px.is_finite() && py.is_finite() && dist.is_finite()).then_some(([px, py], dist))
    }
}

/// An axis-aligned box: the scene volume the field is defined in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: Vec3,
    /// Maximum corner.
    pub max: Vec3,
}

impl Aabb {
    /// The box between two corners (each coordinate ordered).
    pub fn new(a: Vec3, b: Vec3) -> Self {
        Aabb { min: a.min(b), max: a.max(b) }
    }
    /// Edge lengths.
    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }
    /// Centre point.
    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }
    /// Maps a world point to unit-cube coordinates of the box ([0,1]³ inside).
    #[inline]
    pub fn to_unit(&self, p: Vec3) -> Vec3 {
        (p - self.min) / (self.max - self.min)
    }
    /// Whether the point is inside or on the box.
    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
    /// Entry and exit distances of a ray through the box (slab method), clipped to t ≥ 0;
    /// `None` when the ray misses. Axis-parallel rays (zero direction components) are exact.
    pub fn intersect(&self, ray: &Ray) -> Option<(f32, f32)> {
        let mut t0 = 0.0f32;
        let mut t1 = f32::INFINITY;
        for a in 0..3 {
            let o = ray.origin[a];
            let d = ray.dir[a];
            if d == 0.0 {
                if o < self.min[a] || o > self.max[a] {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / d;
            let (mut ta, mut tb) = ((self.min[a] - o) * inv, (self.max[a] - o) * inv);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
        }
        (t0 <= t1 && t1.is_finite()).then_some((t0, t1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_pixel_looks_down_minus_z() {
        let id = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 2.0]];
        let cam = Camera::from_fov_x(id, 1.0, 4, 4);
        let r = cam.ray_through(2.0, 2.0);
        assert!((r.dir - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-6);
        // Row 0 is the top of the image: its rays point up (+y).
        assert!(cam.pixel_ray(2, 0).dir.y > 0.0);
        assert!(cam.pixel_ray(0, 2).dir.x < 0.0);
        assert_eq!(cam.position(), Vec3::new(0.0, 0.0, 2.0));
    }

    #[test]
    fn projection_inverts_the_pixel_ray() {
        let cam = Camera::look_at(Vec3::new(0.3, -0.2, 2.0), Vec3::ZERO, Vec3::Y, 0.9, 64, 48);
        for (px, py) in [(0.5, 0.5), (31.25, 20.0), (63.5, 47.5)] {
            let r = cam.ray_through(px, py);
            let ([x, y], dist) = cam.project(r.at(1.7)).expect("in front");
            assert!((x - px).abs() < 1e-3 && (y - py).abs() < 1e-3, "({x}, {y}) vs ({px}, {py})");
            assert!((dist - 1.7).abs() < 1e-4);
        }
        assert!(cam.project(cam.position() - 1.0 * cam.forward()).is_none(), "behind");
        assert!(cam.project(Vec3::NAN).is_none());
    }

    #[test]
    fn look_at_points_at_target() {
        let cam = Camera::look_at(Vec3::new(1.0, 2.0, 3.0), Vec3::ZERO, Vec3::Y, 0.8, 8, 6);
        let r = cam.ray_through(4.0, 3.0);
        assert!((r.dir - (-Vec3::new(1.0, 2.0, 3.0).normalize())).length() < 1e-5);
    }

    #[test]
    fn aabb_intersection_handles_axis_parallel_and_misses() {
        let b = Aabb::new(Vec3::splat(-1.0), Vec3::splat(1.0));
        let r = Ray { origin: Vec3::new(0.0, 0.0, 5.0), dir: Vec3::new(0.0, 0.0, -1.0) };
        let (t0, t1) = b.intersect(&r).expect("hits");
        assert!((t0 - 4.0).abs() < 1e-6 && (t1 - 6.0).abs() < 1e-6);
        let miss = Ray { origin: Vec3::new(2.0, 0.0, 5.0), dir: Vec3::new(0.0, 0.0, -1.0) };
        assert!(b.intersect(&miss).is_none());
        let inside = Ray { origin: Vec3::ZERO, dir: Vec3::X };
        assert_eq!(b.intersect(&inside), Some((0.0, 1.0)));
    }
}

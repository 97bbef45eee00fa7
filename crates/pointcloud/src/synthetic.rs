//! An analytic LiDAR frame for tests and benchmarks: a straight drift (floor, two flat walls, a
//! flat roof, optionally a face ahead) and oriented boxes (a bucket, machine parts), seen by a
//! LiDAR at the origin of its frame `L` (x forward, y left, z up) with a regular grid of rays.
//!
//! This is the probe of `paper-notes.md`, not the simulator: it exists so that the pipeline can
//! be tested and benchmarked on frames whose truth is known exactly (which surface each ray hit).

use nalgebra::{Isometry3, Point3, Vector3};

use crate::Point;

/// An oriented box in the LiDAR frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneBox {
    /// Box frame in `L` (the box is centred on its frame's origin).
    pub pose: Isometry3<f64>,
    /// Half extents along the box frame's axes (metres).
    pub half: Vector3<f64>,
}

impl SceneBox {
    /// An axis-aligned box from its corners.
    pub fn aabb(min: [f64; 3], max: [f64; 3]) -> Self {
        let c = Vector3::new(
            (min[0] + max[0]) / 2.0,
            (min[1] + max[1]) / 2.0,
            (min[2] + max[2]) / 2.0,
        );
        SceneBox {
            pose: Isometry3::translation(c.x, c.y, c.z),
            half: Vector3::new(
                (max[0] - min[0]) / 2.0,
                (max[1] - min[1]) / 2.0,
                (max[2] - min[2]) / 2.0,
            ),
        }
    }

    /// Ray parameter of the first hit of `o + t d` (t > 0), slab method in the box frame.
    fn hit(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
        let lo = self.pose.inverse_transform_point(o);
        let ld = self.pose.inverse_transform_vector(d);
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for k in 0..3 {
            if ld[k].abs() < 1e-15 {
                if lo[k].abs() > self.half[k] {
                    return None;
                }
            } else {
                let a = (-self.half[k] - lo[k]) / ld[k];
                let b = (self.half[k] - lo[k]) / ld[k];
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        if t0 <= t1 && t1 > 0.0 {
            Some(if t0 > 0.0 { t0 } else { t1 })
        } else {
            None
        }
    }
}

/// The LiDAR's ray grid and noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lidar {
    /// Rays in azimuth across `[-h_fov/2, h_fov/2]`.
    pub columns: usize,
    /// Rays in elevation across `[-v_fov/2, v_fov/2]`.
    pub rows: usize,
    /// Horizontal field of view (radians).
    pub h_fov: f64,
    /// Vertical field of view (radians).
    pub v_fov: f64,
    /// Returns closer than this are dropped (metres).
    pub min_range: f64,
    /// Returns farther than this are dropped (metres).
    pub max_range: f64,
    /// Standard deviation of the range noise (metres).
    pub range_sigma: f64,
}

impl Default for Lidar {
    /// 480 x 240 rays over 120 x 60 degrees, 0.3 .. 30 m, 1 cm noise (the shared default).
    fn default() -> Self {
        Lidar {
            columns: 480,
            rows: 240,
            h_fov: 120f64.to_radians(),
            v_fov: 60f64.to_radians(),
            min_range: 0.3,
            max_range: 30.0,
            range_sigma: 0.01,
        }
    }
}

/// What a ray hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hit {
    /// Floor, walls, roof or face.
    Environment,
    /// Box number `i` of [`Scene::boxes`].
    Box(usize),
}

/// A drift and boxes in the LiDAR frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Floor plane height `z` (metres, in `L`).
    pub floor_z: f64,
    /// Roof plane height `z`.
    pub roof_z: f64,
    /// Left wall plane `y` (> right wall).
    pub left_wall_y: f64,
    /// Right wall plane `y`.
    pub right_wall_y: f64,
    /// A face (end wall) at this `x`, if any.
    pub face_x: Option<f64>,
    /// Boxes (bucket, machine parts, rocks).
    pub boxes: Vec<SceneBox>,
}

impl Scene {
    /// The probe of `paper-notes.md`: a 5 m drift, the LiDAR 2.6 m above the floor, and a
    /// box-shaped bucket 3 m wide (box 0) whose left side is `gap` metres from the left wall.
    pub fn drift_with_bucket(gap: f64) -> Self {
        let left = 1.5 + gap;
        Scene {
            floor_z: -2.6,
            roof_z: 1.9,
            left_wall_y: left,
            right_wall_y: left - 5.0,
            face_x: None,
            boxes: vec![Self::bucket_box(gap)],
        }
    }

    /// The bucket box of [`Scene::drift_with_bucket`].
    pub fn bucket_box(gap: f64) -> SceneBox {
        let left = 1.5 + gap;
        SceneBox::aabb([3.6, left - gap - 3.0, -1.9], [5.1, left - gap, -0.8])
    }

    /// Casts one ray from the origin; `(range, what)` of the nearest hit.
    pub fn cast(&self, d: &Vector3<f64>) -> Option<(f64, Hit)> {
        let o = Point3::origin();
        let mut best: Option<(f64, Hit)> = None;
        let mut take = |t: f64, h: Hit| {
            if t > 0.0 && best.is_none_or(|b| t < b.0) {
                best = Some((t, h));
            }
        };
        if d.z < 0.0 {
            take(self.floor_z / d.z, Hit::Environment);
        }
        if d.z > 0.0 {
            take(self.roof_z / d.z, Hit::Environment);
        }
        if d.y > 0.0 {
            take(self.left_wall_y / d.y, Hit::Environment);
        }
        if d.y < 0.0 {
            take(self.right_wall_y / d.y, Hit::Environment);
        }
        if let Some(fx) = self.face_x
            && d.x > 0.0
        {
            take(fx / d.x, Hit::Environment);
        }
        for (i, b) in self.boxes.iter().enumerate() {
            if let Some(t) = b.hit(&o, d) {
                take(t, Hit::Box(i));
            }
        }
        best
    }

    /// One frame: every ray of `lidar` with a return in range, range noise from `seed`.
    pub fn scan(&self, lidar: &Lidar, seed: u64) -> Frame {
        let mut rng = SplitMix64(seed);
        let mut frame = Frame::default();
        for r in 0..lidar.rows {
            let el = -lidar.v_fov / 2.0 + (r as f64 + 0.5) * lidar.v_fov / lidar.rows as f64;
            for c in 0..lidar.columns {
                let az = -lidar.h_fov / 2.0 + (c as f64 + 0.5) * lidar.h_fov / lidar.columns as f64;
                let d = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
                let noise = rng.normal() * lidar.range_sigma;
                if let Some((t, hit)) = self.cast(&d) {
                    let t = t + noise;
                    if t >= lidar.min_range && t <= lidar.max_range {
                        let p = d * t;
                        frame.points.push([p.x as f32, p.y as f32, p.z as f32]);
                        frame.hits.push(hit);
                    }
                }
            }
        }
        frame
    }
}

/// A scanned frame with the truth of every point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    /// The returns (metres, in `L`).
    pub points: Vec<Point>,
    /// What each return hit.
    pub hits: Vec<Hit>,
}

/// SplitMix64 with a Box-Muller normal: deterministic noise without a dependency.
#[derive(Debug, Clone)]
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_frame_has_every_ray_and_truth() {
        let s = Scene::drift_with_bucket(0.2);
        let f = s.scan(&Lidar::default(), 1);
        // Every ray hits something within 30 m in a closed drift except far along the axis.
        assert!(f.points.len() > 100_000, "{}", f.points.len());
        assert_eq!(f.points.len(), f.hits.len());
        let bucket = f.hits.iter().filter(|h| **h == Hit::Box(0)).count();
        assert!(bucket > 1000, "bucket returns {bucket}");
        // Every bucket return lies on the bucket box (within the noise).
        let b = Scene::bucket_box(0.2);
        for (p, h) in f.points.iter().zip(&f.hits) {
            if *h == Hit::Box(0) {
                let l = b.pose.inverse_transform_point(&Point3::new(
                    p[0] as f64,
                    p[1] as f64,
                    p[2] as f64,
                ));
                for k in 0..3 {
                    assert!(l[k].abs() <= b.half[k] + 0.06);
                }
            }
        }
    }

    #[test]
    fn ray_box_hit_from_outside_and_inside() {
        let b = SceneBox::aabb([1.0, -1.0, -1.0], [2.0, 1.0, 1.0]);
        let o = Point3::origin();
        assert_eq!(b.hit(&o, &Vector3::x()), Some(1.0));
        assert_eq!(b.hit(&o, &-Vector3::x()), None);
        assert_eq!(b.hit(&Point3::new(1.5, 0.0, 0.0), &Vector3::x()), Some(0.5));
    }
}

//! General serial chains in the standard (distal) Denavit-Hartenberg convention.
//!
//! Link `i` carries frame `i-1` to frame `i` by
//! `T_i = Rz(theta + q_i) * Tz(d) * Tx(a) * Rx(alpha)`: first a rotation about the previous
//! frame's z axis (the joint axis), a shift `d` along it, then a shift `a` along the new x axis
//! (the common normal) and a twist `alpha` about it. All joints are revolute: the joint variable
//! `q_i` adds to `theta`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::KinematicsError;

/// One link in the standard (distal) DH convention. Angles in radians, lengths in metres.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhLink {
    /// Joint angle offset about the previous z axis (the joint variable adds to it).
    pub theta: f64,
    /// Link offset along the previous z axis.
    pub d: f64,
    /// Link length along the new x axis.
    pub a: f64,
    /// Link twist about the new x axis.
    pub alpha: f64,
}

impl DhLink {
    /// The pose of frame `i` in frame `i-1` for joint value `q`:
    /// `Rz(theta + q) * Tz(d) * Tx(a) * Rx(alpha)`.
    ///
    /// # Example
    /// ```
    /// use lhd_kinematics::DhLink;
    /// let link = DhLink { theta: 0.0, d: 0.0, a: 2.0, alpha: 0.0 };
    /// let t = link.transform(std::f64::consts::FRAC_PI_2);
    /// assert!((t.translation.vector - nalgebra::Vector3::new(0.0, 2.0, 0.0)).norm() < 1e-12);
    /// ```
    #[inline]
    pub fn transform(&self, q: f64) -> Isometry3<f64> {
        let th = self.theta + q;
        let (s, c) = th.sin_cos();
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), th)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.alpha);
        Isometry3::from_parts(Translation3::new(self.a * c, self.a * s, self.d), rot)
    }
}

/// A serial chain: a fixed base pose (frame 0 in the chain's reference frame) and its links.
#[derive(Debug, Clone, PartialEq)]
pub struct DhChain {
    /// Frame 0 in the reference frame.
    pub base: Isometry3<f64>,
    /// Links 1..=n.
    pub links: Vec<DhLink>,
}

impl DhChain {
    /// Every frame's pose in the reference frame: `[frame 0, frame 1, ..., frame n]`
    /// (`n + 1` poses). `q` must hold one finite value per link.
    ///
    /// # Example
    /// ```
    /// use lhd_kinematics::{DhChain, DhLink};
    /// let chain = DhChain {
    ///     base: nalgebra::Isometry3::identity(),
    ///     links: vec![DhLink { theta: 0.0, d: 0.0, a: 1.0, alpha: 0.0 }; 2],
    /// };
    /// let frames = chain.frames(&[0.0, std::f64::consts::FRAC_PI_2]).unwrap();
    /// let tip = frames[2].translation.vector;
    /// assert!((tip - nalgebra::Vector3::new(1.0, 1.0, 0.0)).norm() < 1e-12);
    /// ```
    pub fn frames(&self, q: &[f64]) -> Result<Vec<Isometry3<f64>>, KinematicsError> {
        if q.len() != self.links.len() {
            return Err(KinematicsError::JointCount {
                expected: self.links.len(),
                got: q.len(),
            });
        }
        if let Some(v) = q.iter().find(|v| !v.is_finite()) {
            return Err(KinematicsError::NotFinite {
                what: "joint value",
                value: *v,
            });
        }
        let mut out = Vec::with_capacity(q.len() + 1);
        let mut t = self.base;
        out.push(t);
        for (link, &qi) in self.links.iter().zip(q) {
            t *= link.transform(qi);
            out.push(t);
        }
        Ok(out)
    }

    /// The last frame's pose (the end effector).
    pub fn end(&self, q: &[f64]) -> Result<Isometry3<f64>, KinematicsError> {
        let frames = self.frames(q)?;
        Ok(*frames.last().unwrap_or(&self.base))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn link_matches_the_four_elementary_transforms() {
        let link = DhLink {
            theta: 0.3,
            d: 0.7,
            a: 1.1,
            alpha: -0.4,
        };
        let q = 0.2;
        let expect = Isometry3::rotation(Vector3::z() * (0.3 + q))
            * Isometry3::translation(0.0, 0.0, 0.7)
            * Isometry3::translation(1.1, 0.0, 0.0)
            * Isometry3::rotation(Vector3::x() * -0.4);
        let got = link.transform(q);
        for p in [Point3::origin(), Point3::new(1.0, 2.0, 3.0)] {
            assert!((got * p - expect * p).norm() < 1e-12);
        }
    }

    #[test]
    fn planar_two_link_arm() {
        // Textbook planar arm: l1 = 2, l2 = 1.
        let chain = DhChain {
            base: Isometry3::identity(),
            links: vec![
                DhLink {
                    theta: 0.0,
                    d: 0.0,
                    a: 2.0,
                    alpha: 0.0,
                },
                DhLink {
                    theta: 0.0,
                    d: 0.0,
                    a: 1.0,
                    alpha: 0.0,
                },
            ],
        };
        for (q1, q2) in [(0.0, 0.0), (FRAC_PI_2, 0.0), (0.5, -1.2), (-2.0, 3.0)] {
            let f = chain.frames(&[q1, q2]).unwrap();
            assert_eq!(f.len(), 3);
            let x = 2.0 * q1.cos() + (q1 + q2).cos();
            let y = 2.0 * q1.sin() + (q1 + q2).sin();
            assert!((f[2].translation.vector - Vector3::new(x, y, 0.0)).norm() < 1e-12);
            assert!(
                (f[1].translation.vector - Vector3::new(2.0 * q1.cos(), 2.0 * q1.sin(), 0.0))
                    .norm()
                    < 1e-12
            );
        }
    }

    #[test]
    fn wrong_joint_count_and_nan_are_errors() {
        let chain = DhChain {
            base: Isometry3::identity(),
            links: vec![DhLink {
                theta: 0.0,
                d: 0.0,
                a: 1.0,
                alpha: 0.0,
            }],
        };
        assert!(matches!(
            chain.frames(&[]),
            Err(KinematicsError::JointCount { .. })
        ));
        assert!(matches!(
            chain.frames(&[f64::NAN]),
            Err(KinematicsError::NotFinite { .. })
        ));
    }
}

//! SAT against independent oracles: a brute-force edge/box clipping test for the decision,
//! parry's GJK distance and EPA penetration depth for the values.

use super::*;
use crate::exact::{distance_obb_obb, signed_distance_obb_obb};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The 12 edges of a box as segments.
fn edges(b: &Obb) -> [(Point3<Real>, Point3<Real>); 12] {
    let v = b.vertices();
    // Vertex k has bit i set when it is on the + side of axis i.
    let mut out = [(Point3::origin(), Point3::origin()); 12];
    let mut n = 0;
    for k in 0..8usize {
        for bit in [1usize, 2, 4] {
            if k & bit == 0 {
                out[n] = (v[k], v[k | bit]);
                n += 1;
            }
        }
    }
    out
}

/// Does the segment p..q meet box `b`? (Liang-Barsky clipping against the three slabs.)
fn segment_meets_box(p: Point3<Real>, q: Point3<Real>, b: &Obb) -> bool {
    let at = b.axes.transpose();
    let p = at * (p - b.centre);
    let d = at * (q - b.centre) - p;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for i in 0..3 {
        let h = b.half_extents[i];
        if d[i].abs() < 1e-300 {
            if p[i].abs() > h {
                return false;
            }
        } else {
            let mut ta = (-h - p[i]) / d[i];
            let mut tb = (h - p[i]) / d[i];
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// Brute force: two boxes intersect iff an edge of one meets the other (every vertex of their
/// intersection lies on such an edge).
fn brute_force_intersects(a: &Obb, b: &Obb) -> bool {
    edges(a).iter().any(|(p, q)| segment_meets_box(*p, *q, b))
        || edges(b).iter().any(|(p, q)| segment_meets_box(*p, *q, a))
}

fn random_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<Real> {
    // Uniform on SO(3) (Shoemake).
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let tau = std::f64::consts::TAU;
    let q = nalgebra::Quaternion::new(
        (1.0 - u1).sqrt() * (tau * u2).cos(),
        (1.0 - u1).sqrt() * (tau * u2).sin(),
        u1.sqrt() * (tau * u3).sin(),
        u1.sqrt() * (tau * u3).cos(),
    );
    UnitQuaternion::from_quaternion(q)
}

fn random_half(rng: &mut ChaCha8Rng) -> Vector3<Real> {
    Vector3::new(
        rng.random_range(0.05..2.0),
        rng.random_range(0.05..2.0),
        rng.random_range(0.05..2.0),
    )
}

fn obb(t: Vector3<Real>, r: UnitQuaternion<Real>, h: Vector3<Real>) -> Obb {
    Obb::new(&Isometry3::from_parts(Translation3::from(t), r), h)
}

#[derive(Debug, Default)]
struct Stats {
    pairs: usize,
    overlapping: usize,
    separated: usize,
    edge_edge_best: usize,
    face_depth_checked: usize,
    edge_depth_checked: usize,
    epa_failed: usize,
    epa_inconsistent: usize,
    max_face_depth_err: f64,
    max_edge_depth_err: f64,
    skipped_axes_pairs: usize,
}

fn c_is_zero(c: &crate::exact::ExactContact) -> bool {
    c.distance.abs() < 1e-12
}

/// The overlap of the two boxes' projections on the unit direction `n`.
fn overlap_along(a: &Obb, b: &Obb, n: &Vector3<Real>) -> Real {
    let proj = |o: &Obb| {
        let c = o.centre.coords.dot(n);
        let r: f64 = (0..3)
            .map(|i| o.half_extents[i] * o.axes.column(i).dot(n).abs())
            .sum();
        (c - r, c + r)
    };
    let (a0, a1) = proj(a);
    let (b0, b1) = proj(b);
    (a1 - b0).min(b1 - a0)
}

/// Checks one pair against the oracles; panics with the pair on disagreement.
fn check(a: &Obb, b: &Obb, st: &mut Stats) {
    st.pairs += 1;
    let s = sat_obb_obb(a, b);
    let brute = brute_force_intersects(a, b);
    assert_eq!(
        s.intersects(),
        brute,
        "SAT {s:?} vs brute force {brute}\na = {a:?}\nb = {b:?}"
    );
    // The result is symmetric in its value.
    let s2 = sat_obb_obb(b, a);
    assert!(
        (s.value - s2.value).abs() < 1e-9,
        "asymmetric: {} vs {}",
        s.value,
        s2.value
    );
    if s.skipped > 0 {
        st.skipped_axes_pairs += 1;
    }
    if matches!(s.kind, SatAxis::EdgeEdge(..)) {
        st.edge_edge_best += 1;
    }
    let gjk = distance_obb_obb(a, b);
    if s.intersects() {
        st.overlapping += 1;
        assert!(
            gjk <= 1e-9,
            "SAT overlap {} but GJK distance {gjk}",
            s.value
        );
        let depth = -s.value;
        // Brute-force check of the depth along the SAT axis: moving b by a little more than the
        // depth separates the boxes, a little less does not.
        let moved = |d: f64| Obb {
            centre: b.centre + s.axis * d,
            ..*b
        };
        assert!(
            !brute_force_intersects(a, &moved(depth + 1e-7)),
            "depth {depth} too small along its axis"
        );
        if depth > 1e-6 {
            assert!(
                brute_force_intersects(a, &moved(depth - 1e-7)),
                "depth {depth} too large along its axis"
            );
        }
        // EPA (parry) as the independent depth oracle. EPA's answer is only trusted when it is
        // self-consistent: the overlap of the projections on its own normal equals its depth.
        match signed_distance_obb_obb(a, b) {
            Ok(c) if c.distance <= 0.0 && (c.point2 - c.point1).norm() > 1e-9 || c_is_zero(&c) => {
                let epa = -c.distance;
                let n = (c.point2 - c.point1).try_normalize(1e-12);
                let consistent = match n {
                    Some(n) => (overlap_along(a, b, &n) - epa).abs() < 1e-6,
                    None => epa < 1e-9,
                };
                if !consistent {
                    st.epa_inconsistent += 1;
                    return;
                }
                let err = (epa - depth).abs();
                if s.kind.is_face() {
                    st.face_depth_checked += 1;
                    st.max_face_depth_err = st.max_face_depth_err.max(err);
                    assert!(
                        err < 1e-6,
                        "face depth: SAT {depth} vs EPA {epa}\na = {a:?}\nb = {b:?}"
                    );
                } else {
                    st.edge_depth_checked += 1;
                    st.max_edge_depth_err = st.max_edge_depth_err.max(err);
                    assert!(
                        err < 1e-6,
                        "edge depth: SAT {depth} vs EPA {epa}\na = {a:?}\nb = {b:?}"
                    );
                }
            }
            _ => st.epa_failed += 1,
        }
    } else {
        st.separated += 1;
        // Positive: a lower bound of the exact distance.
        assert!(
            s.value <= gjk + 1e-9,
            "SAT {} above exact distance {gjk}",
            s.value
        );
        assert!(
            gjk > 0.0,
            "SAT separated by {} but GJK says touching",
            s.value
        );
        // The separating axis really separates: the projections do not overlap.
        let proj = |o: &Obb| {
            let c = o.centre.coords.dot(&s.axis);
            let r: f64 = (0..3)
                .map(|i| o.half_extents[i] * o.axes.column(i).dot(&s.axis).abs())
                .sum();
            (c - r, c + r)
        };
        let (a0, a1) = proj(a);
        let (b0, b1) = proj(b);
        assert!(
            b0 - a1 > 0.0 || a0 - b1 > 0.0,
            "axis {:?} does not separate",
            s.axis
        );
        assert!(((b0 - a1).max(a0 - b1) - s.value).abs() < 1e-9);
    }
}

#[test]
fn sat_agrees_with_oracles_on_100k_random_pairs() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5a7);
    let mut st = Stats::default();
    // 1. General position: random poses, about half of them overlapping.
    for _ in 0..40_000 {
        let a = obb(
            Vector3::zeros(),
            random_rotation(&mut rng),
            random_half(&mut rng),
        );
        let t = Vector3::new(
            rng.random_range(-4.0..4.0),
            rng.random_range(-4.0..4.0),
            rng.random_range(-4.0..4.0),
        );
        let b = obb(t, random_rotation(&mut rng), random_half(&mut rng));
        check(&a, &b, &mut st);
    }
    // 2. Touching: b just off (or just into) a face of a, gap +-1e-6 .. +-1e-2.
    for _ in 0..15_000 {
        let ra = random_rotation(&mut rng);
        let ha = random_half(&mut rng);
        let hb = random_half(&mut rng);
        let axis = rng.random_range(0..3usize);
        let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
        let gap = 10f64.powf(rng.random_range(-6.0..-2.0))
            * if rng.random::<bool>() { 1.0 } else { -1.0 };
        let mut local = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        // Same orientation (face-face) or spun about the contact normal.
        let spin = if rng.random::<bool>() {
            0.0
        } else {
            rng.random_range(-3.0..3.0)
        };
        let mut n = Vector3::zeros();
        n[axis] = 1.0;
        let rb_local = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(n), spin);
        let hb_proj: f64 = (0..3)
            .map(|k| hb[k] * (rb_local * Vector3::<f64>::ith(k, 1.0))[axis].abs())
            .sum();
        local[axis] = sign * (ha[axis] + hb_proj + gap);
        let a = obb(Vector3::zeros(), ra, ha);
        let b = obb(ra * local, ra * rb_local, hb);
        check(&a, &b, &mut st);
    }
    // 3. Nested: b well inside a.
    for _ in 0..10_000 {
        let ha = random_half(&mut rng) + Vector3::repeat(1.0);
        let a = obb(Vector3::zeros(), random_rotation(&mut rng), ha);
        let hb = Vector3::new(
            rng.random_range(0.01..0.2),
            rng.random_range(0.01..0.2),
            rng.random_range(0.01..0.2),
        );
        let off = a.axes
            * Vector3::new(
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
            );
        let b = obb(off, random_rotation(&mut rng), hb);
        check(&a, &b, &mut st);
        check(&b, &a, &mut st);
    }
    // 4. Edge-edge: two long thin bars crossing at random angles, one above the other.
    for _ in 0..15_000 {
        let angle = rng.random_range(0.05..3.1);
        let ha = Vector3::new(
            2.0,
            rng.random_range(0.05..0.3),
            rng.random_range(0.05..0.3),
        );
        let hb = Vector3::new(
            2.0,
            rng.random_range(0.05..0.3),
            rng.random_range(0.05..0.3),
        );
        // Tilt both bars about their own long axis so their edges, not faces, face each other.
        let tilt_a =
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rng.random_range(0.3..1.2));
        let tilt_b =
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rng.random_range(0.3..1.2));
        let ra = tilt_a;
        let rb = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle) * tilt_b;
        let a = obb(Vector3::zeros(), ra, ha);
        let b0 = obb(Vector3::zeros(), rb, hb);
        let za: f64 = (0..3).map(|k| ha[k] * a.axes.column(k).z.abs()).sum();
        let zb: f64 = (0..3).map(|k| hb[k] * b0.axes.column(k).z.abs()).sum();
        let gap = rng.random_range(-0.05..0.05);
        let t = Vector3::new(
            rng.random_range(-0.3..0.3),
            rng.random_range(-0.3..0.3),
            za + zb + gap,
        );
        let b = obb(t, rb, hb);
        check(&a, &b, &mut st);
    }
    // 5. Nearly parallel: b's axes within 1e-12 .. 1e-3 rad of a's (edge-edge axes degenerate).
    for _ in 0..20_000 {
        let ra = random_rotation(&mut rng);
        let eps = 10f64.powf(rng.random_range(-12.0..-3.0));
        let pert = UnitQuaternion::from_scaled_axis(
            Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ) * eps,
        );
        let ha = random_half(&mut rng);
        let hb = random_half(&mut rng);
        let t = ra
            * Vector3::new(
                (ha.x + hb.x) * rng.random_range(-1.3..1.3),
                (ha.y + hb.y) * rng.random_range(-1.3..1.3),
                (ha.z + hb.z) * rng.random_range(-1.3..1.3),
            );
        let a = obb(Vector3::zeros(), ra, ha);
        let b = obb(t, ra * pert, hb);
        check(&a, &b, &mut st);
    }
    eprintln!("{st:#?}");
    assert!(st.pairs >= 100_000);
    // Every category must actually have produced its case.
    assert!(st.overlapping > 20_000 && st.separated > 20_000, "{st:?}");
    assert!(st.edge_edge_best > 5_000, "{st:?}");
    assert!(st.skipped_axes_pairs > 1_000, "{st:?}");
    assert!(st.face_depth_checked > 20_000, "{st:?}");
    // EPA is the oracle for depths; it gives up on, or returns an answer inconsistent with its
    // own normal for, a few contacts (measured: see the printed stats).
    assert!(
        (st.epa_failed + st.epa_inconsistent) * 500 < st.overlapping,
        "{st:?}"
    );
}

#[test]
fn exactly_touching_boxes_give_zero() {
    let a = Obb::from_min_max(Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 1.0, 1.0));
    let b = Obb::from_min_max(Point3::new(1.0, 0.2, 0.3), Point3::new(2.0, 0.8, 0.9));
    let s = sat_obb_obb(&a, &b);
    assert!(s.value.abs() < 1e-15 && s.intersects());
    assert_eq!(s.kind, SatAxis::FaceA(0));
    assert!((s.axis - Vector3::x()).norm() < 1e-15);
}

#[test]
fn parallel_boxes_skip_all_nine_edge_axes_and_still_separate() {
    let a = Obb::from_min_max(Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 1.0, 1.0));
    let b = Obb::from_min_max(Point3::new(1.2, 1.3, 0.0), Point3::new(2.0, 2.0, 1.0));
    let s = sat_obb_obb(&a, &b);
    // A_i x B_i vanish (3 parallel pairs); A_i x B_j for i != j are the face normals again.
    assert_eq!(s.skipped, 3);
    assert!((s.value - 0.3).abs() < 1e-12);
}

#[test]
fn edge_edge_separation_is_found() {
    // Two unit cubes, b rotated 45 degrees about z and about x, above a's top edge.
    let a = Obb::from_min_max(Point3::new(-1.0, -1.0, -1.0), Point3::new(1.0, 1.0, 1.0));
    let r = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_4);
    let a = Obb::new(
        &Isometry3::from_parts(Translation3::identity(), r),
        a.half_extents,
    );
    let rb = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_4);
    // a's top edge (along y) is at z = sqrt 2; b's bottom edge (along x) at z = c - sqrt 2.
    let c = 2.0 * 2f64.sqrt() + 0.1;
    let b = Obb::new(
        &Isometry3::from_parts(Translation3::new(0.0, 0.0, c), rb),
        Vector3::repeat(1.0),
    );
    let s = sat_obb_obb(&a, &b);
    assert!(matches!(s.kind, SatAxis::EdgeEdge(..)), "{s:?}");
    assert!((s.value - 0.1).abs() < 1e-12, "{s:?}");
    assert!((distance_obb_obb(&a, &b) - 0.1).abs() < 1e-9);
}

/// Where SAT and the exact distance differ: boxes apart along a diagonal. The SAT finds the
/// largest separation along one candidate axis (0.4 here), a lower bound; the exact distance
/// is the diagonal (0.5).
#[test]
fn sat_is_only_a_lower_bound_off_the_axes() {
    let a = Obb::from_min_max(Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 1.0, 1.0));
    let b = Obb::from_min_max(Point3::new(1.3, 1.4, 0.0), Point3::new(2.0, 2.0, 1.0));
    let s = sat_obb_obb(&a, &b);
    assert!((s.value - 0.4).abs() < 1e-12);
    assert!((distance_obb_obb(&a, &b) - 0.5).abs() < 1e-9);
    // Face to face, they agree.
    let c = Obb::from_min_max(Point3::new(1.3, 0.2, 0.0), Point3::new(2.0, 0.8, 1.0));
    assert!((sat_obb_obb(&a, &c).value - 0.3).abs() < 1e-12);
    assert!((distance_obb_obb(&a, &c) - 0.3).abs() < 1e-9);
}

//! Pose math against independent computations: hand-written rotations, and scipy's
//! vectors in `fixtures/pose_vectors.json` (which the Python training code reads too).

use std::f64::consts::FRAC_PI_2;

use dfinenet_runtime::nalgebra::{Isometry3, Matrix4, Point3, Translation3, UnitQuaternion, Vector3};
use dfinenet_runtime::pose::{
    isometry_from_vec6, quaternion_xyzw, rotation_xyz, to_row_major, write_tum_line, Trajectory,
};
use serde::Deserialize;

#[derive(Deserialize)]
struct Case {
    vec6: [f64; 6],
    matrix_row_major: [f64; 16],
    inverse_row_major: [f64; 16],
    quaternion_xyzw: [f64; 4],
    timestamp_s: f64,
    tum_line: String,
}

#[derive(Deserialize)]
struct Chain {
    a_vec6: [f64; 6],
    b_vec6: [f64; 6],
    a_times_b_row_major: [f64; 16],
}

#[derive(Deserialize)]
struct Vectors {
    tolerance: f64,
    cases: Vec<Case>,
    chains: Vec<Chain>,
}

fn vectors() -> Vectors {
    let path = dfinenet_test_support::fixtures_dir().join("pose_vectors.json");
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// The 6-vector goes through f32 (the pose graph's dtype): compare with its rounding in mind.
fn iso(v: &[f64; 6]) -> Isometry3<f64> {
    isometry_from_vec6(&v.map(|x| x as f32))
}
const F32_TOL: f64 = 1e-6;

fn assert_close(a: &[f64], b: &[f64], tol: f64, what: &str) {
    let max = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(max < tol, "{what}: max difference {max} ({a:?} vs {b:?})");
}

#[test]
fn rotations_about_each_axis_follow_the_right_hand_rule() {
    let p = |x, y, z| Point3::new(x, y, z);
    let rx = isometry_from_vec6(&[0.0, 0.0, 0.0, FRAC_PI_2 as f32, 0.0, 0.0]);
    let ry = isometry_from_vec6(&[0.0, 0.0, 0.0, 0.0, FRAC_PI_2 as f32, 0.0]);
    let rz = isometry_from_vec6(&[0.0, 0.0, 0.0, 0.0, 0.0, FRAC_PI_2 as f32]);
    assert!((rx * p(0.0, 1.0, 0.0) - p(0.0, 0.0, 1.0)).norm() < F32_TOL); // y → z
    assert!((ry * p(0.0, 0.0, 1.0) - p(1.0, 0.0, 0.0)).norm() < F32_TOL); // z → x
    assert!((rz * p(1.0, 0.0, 0.0) - p(0.0, 1.0, 0.0)).norm() < F32_TOL); // x → y
                                                                          // translation is applied after rotation: T·p = R·p + t
    let t = isometry_from_vec6(&[1.0, 2.0, 3.0, 0.0, 0.0, FRAC_PI_2 as f32]);
    assert!((t * p(1.0, 0.0, 0.0) - p(1.0, 3.0, 3.0)).norm() < F32_TOL);
}

#[test]
fn euler_order_is_rx_ry_rz() {
    let (a, b, c) = (0.3, -0.5, 0.7);
    let composed = rotation_xyz(a, b, c).to_rotation_matrix().into_inner();
    let rx = |t: f64| {
        Matrix4::new(1.0, 0.0, 0.0, 0.0, 0.0, t.cos(), -t.sin(), 0.0, 0.0, t.sin(), t.cos(), 0.0, 0.0, 0.0, 0.0, 1.0)
    };
    let ry = |t: f64| {
        Matrix4::new(t.cos(), 0.0, t.sin(), 0.0, 0.0, 1.0, 0.0, 0.0, -t.sin(), 0.0, t.cos(), 0.0, 0.0, 0.0, 0.0, 1.0)
    };
    let rz = |t: f64| {
        Matrix4::new(t.cos(), -t.sin(), 0.0, 0.0, t.sin(), t.cos(), 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    };
    let by_hand = rx(a) * ry(b) * rz(c);
    let other_order = rz(c) * ry(b) * rx(a);
    let diff = |m: &Matrix4<f64>| (m.fixed_view::<3, 3>(0, 0) - composed).abs().max();
    assert!(diff(&by_hand) < 1e-12);
    assert!(diff(&other_order) > 0.1, "the test must tell the orders apart");
}

#[test]
fn six_vector_to_matrix_matches_scipy() {
    let v = vectors();
    for c in &v.cases {
        assert_close(&to_row_major(&iso(&c.vec6)), &c.matrix_row_major, F32_TOL, "matrix");
        assert_close(&to_row_major(&iso(&c.vec6).inverse()), &c.inverse_row_major, 1e-5, "inverse");
        // exact (f64) conversion meets scipy's own tolerance
        let exact = Isometry3::from_parts(
            Vector3::new(c.vec6[0], c.vec6[1], c.vec6[2]).into(),
            rotation_xyz(c.vec6[3], c.vec6[4], c.vec6[5]),
        );
        assert_close(&to_row_major(&exact), &c.matrix_row_major, v.tolerance, "matrix (f64)");
    }
}

#[test]
fn quaternion_and_tum_line_round_trip() {
    for c in &vectors().cases {
        let pose = iso(&c.vec6);
        assert_close(&quaternion_xyzw(&pose), &c.quaternion_xyzw, F32_TOL, "quaternion");
        let mut line = heapless::String::<160>::new();
        write_tum_line(&mut line, c.timestamp_s, &pose).unwrap();
        let ours: Vec<f64> = line.split(' ').map(|s| s.parse().unwrap()).collect();
        let theirs: Vec<f64> = c.tum_line.split(' ').map(|s| s.parse().unwrap()).collect();
        assert_eq!(ours.len(), 8);
        assert_close(&ours, &theirs, F32_TOL, "TUM line");
        // and back: the TUM line rebuilds the same pose
        let q = dfinenet_runtime::nalgebra::UnitQuaternion::from_quaternion(
            dfinenet_runtime::nalgebra::Quaternion::new(ours[7], ours[4], ours[5], ours[6]),
        );
        let back = Isometry3::from_parts(Vector3::new(ours[1], ours[2], ours[3]).into(), q);
        assert_close(&to_row_major(&back), &c.matrix_row_major, 1e-6, "TUM line → matrix");
    }
}

#[test]
fn chaining_matches_scipy_and_the_trajectory_accumulates_it() {
    let v = vectors();
    for c in &v.chains {
        let ab = iso(&c.a_vec6) * iso(&c.b_vec6);
        assert_close(&to_row_major(&ab), &c.a_times_b_row_major, 1e-5, "chain");
        let mut t = Trajectory::default();
        t.push(&iso(&c.a_vec6));
        let world = t.push(&iso(&c.b_vec6));
        assert_close(&to_row_major(&world), &c.a_times_b_row_major, 1e-5, "trajectory");
    }
    // inverse and chaining: T · T⁻¹ = I
    for c in &v.cases {
        let p = iso(&c.vec6);
        assert_close(&to_row_major(&(p * p.inverse())), &to_row_major(&Isometry3::identity()), 1e-12, "T·T⁻¹");
    }
}

#[test]
fn a_motion_stretched_keeps_its_velocity() {
    use dfinenet_runtime::pose::stretch_motion;
    let turn = Isometry3::from_parts(Translation3::identity(), rotation_xyz(0.01, -0.02, 0.03));
    let shift = Isometry3::from_parts(Translation3::new(0.01, -0.02, 0.005), UnitQuaternion::identity());
    for m in [turn, shift] {
        let twice = stretch_motion(&m, 2.0);
        let composed = m * m;
        assert!((twice.translation.vector - composed.translation.vector).norm() < 1e-12);
        assert!(twice.rotation.angle_to(&composed.rotation) < 1e-12);
        assert!(
            stretch_motion(&m, 0.0).translation.vector.norm() < 1e-15
                && stretch_motion(&m, 0.0).rotation.angle() < 1e-15
        );
        let same = stretch_motion(&m, 1.0);
        assert!(
            (same.translation.vector - m.translation.vector).norm() < 1e-15
                && same.rotation.angle_to(&m.rotation) < 1e-12
        );
    }
}

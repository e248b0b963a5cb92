//! Rendered depth equals analytic distances for known geometry, to well under 1 mm.

use dfinenet_sim::camera::{camera_pose, Camera};
use dfinenet_sim::geometry::Shape;
use dfinenet_sim::motion::FreeSpace;
use dfinenet_sim::render::{render, Photometric};
use dfinenet_sim::scene::{Light, Object, Scene, SceneKind};
use dfinenet_sim::sequence::encode_depth;
use dfinenet_sim::texture::Texture;
use nalgebra::{Point3, Vector2, Vector3};
use rand::SeedableRng;

fn scene(objects: Vec<Shape>) -> Scene {
    Scene {
        kind: SceneKind::Room,
        objects: objects
            .into_iter()
            .map(|shape| Object {
                shape,
                textures: vec![Texture::Checker { a: [0.2; 3], b: [0.8; 3], size: 0.1 }],
                motion: None,
            })
            .collect(),
        lights: vec![Light::Directional { dir: Vector3::new(0.0, 0.0, -1.0), intensity: [0.5; 3] }],
        ambient: 0.3,
        sky: None,
        free_space: FreeSpace { min: Vector2::new(-1.0, -1.0), max: Vector2::new(1.0, 1.0), z_min: 0.0, z_max: 2.0 },
    }
}

/// Depth and image of `shapes` seen from `pose` by a TUM fr1 camera, no effects, no AA.
fn render_clean(shapes: Vec<Shape>, pose: &nalgebra::Isometry3<f64>) -> dfinenet_sim::render::Rendered {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    render(&scene(shapes), &Camera::TUM_FR1, pose, 0.0, &Photometric::CLEAN, false, &mut rng)
}

/// A large wall in the plane x = `x`.
fn wall(x: f64) -> Shape {
    Shape::Rect { centre: Point3::new(x, 0.0, 0.0), u: Vector3::y(), v: Vector3::z(), half_u: 50.0, half_v: 50.0 }
}

#[test]
fn plane_at_a_known_distance() {
    // camera at the origin looking along world +x; a wall at x = 3.25 m fills the view
    let camera = Camera::TUM_FR1;
    let pose = camera_pose(Vector3::zeros(), 0.0, 0.0, 0.0);
    let r = render_clean(vec![wall(3.25)], &pose);
    let max_err = r.depth_m.iter().map(|&d| (f64::from(d) - 3.25).abs()).fold(0.0, f64::max);
    assert!(max_err < 1e-6, "z-depth of a fronto-parallel plane must be its distance everywhere: {max_err}");
    // the 16-bit encoding at factor 5000 keeps it within 0.1 mm
    let raw = encode_depth(&r.depth_m, 5000.0);
    assert!(raw.iter().all(|&v| v == 16_250));

    // the same plane seen from a camera yawed by 30°: depth follows the analytic formula
    let yaw = 30f64.to_radians();
    let pose = camera_pose(Vector3::zeros(), yaw, 0.0, 0.0);
    let r = render_clean(vec![wall(3.25)], &pose);
    for (v, u) in [(240usize, 320usize), (10, 5), (470, 630), (100, 500)] {
        // world ray of pixel (u, v): d = R·K⁻¹[u,v,1]; hit where x = 3.25 → z-depth = 3.25 / d.x
        let d = pose.rotation * camera.ray_dir(u as f64, v as f64);
        let expected = 3.25 / d.x;
        let got = f64::from(r.depth_m[v * 640 + u]);
        assert!((got - expected).abs() < 1e-4, "pixel ({u},{v}): {got} vs {expected}");
    }
}

#[test]
fn sphere_points_lie_on_the_sphere() {
    let camera = Camera::TUM_FR1;
    let pose = camera_pose(Vector3::new(0.0, 0.0, 1.0), 0.0, 0.0, 0.0);
    let (centre, radius) = (Point3::new(2.5, 0.2, 1.1), 0.6);
    let r = render_clean(vec![Shape::Sphere { centre, radius }], &pose);
    let mut hits = 0;
    for v in 0..480 {
        for u in 0..640 {
            let z = f64::from(r.depth_m[v * 640 + u]);
            if z == 0.0 {
                continue;
            }
            hits += 1;
            // back-project with the intrinsics: P_cam = z·K⁻¹[u,v,1], then into the world
            let p = pose * Point3::from(camera.ray_dir(u as f64, v as f64) * z);
            let err = ((p - centre).norm() - radius).abs();
            assert!(err < 1e-4, "pixel ({u},{v}) is {err} m off the sphere");
        }
    }
    // and the sphere covers about the analytic solid angle: π (f r / d)² pixels
    let d = (centre - Point3::new(0.0, 0.0, 1.0)).norm();
    let expected = std::f64::consts::PI * (517.0 * radius / (d * d - radius * radius).sqrt()).powi(2);
    assert!((hits as f64 / expected - 1.0).abs() < 0.1, "{hits} pixels, expected ≈{expected:.0}");
    // nearest point: the centre pixel's depth equals d − r along the ray
    let (u, v) = camera.project(&(pose.inverse() * centre).coords).unwrap();
    let z = f64::from(r.depth_m[v.round() as usize * 640 + u.round() as usize]);
    assert!((z - (d - radius) * (pose.inverse() * centre).z / d).abs() < 2e-3, "{z}");
}

//! Ray casting: one ray per pixel through the pixel centre, nearest hit, Lambertian shading
//! with point and directional lights and an ambient term (no specular part, so a surface
//! point looks the same from every viewpoint), then optional exposure change, vignetting
//! and sensor noise.
//!
//! Speed: objects are binned into 16×16-pixel tiles by the screen rectangle of their
//! bounding sphere, so each pixel tests only the few objects that can cover it.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::Rng;

use crate::camera::Camera;
use crate::geometry::{Hit, Ray, Shape};
use crate::scene::{Light, Scene};
use crate::texture::Rgb;

const TILE: u32 = 16;

/// `255·x^(1/2.2)` for x in 0..=GAMMA_MAX, tabulated (powf per channel per pixel was the
/// renderer's largest single cost) and linearly interpolated.
struct GammaTable(Vec<f32>);

const GAMMA_STEPS: usize = 4096;
const GAMMA_MAX: f32 = 2.0;

impl GammaTable {
    fn new() -> Self {
        Self(
            (0..=GAMMA_STEPS + 1)
                .map(|i| 255.0 * (i as f32 * GAMMA_MAX / GAMMA_STEPS as f32).powf(1.0 / 2.2))
                .collect(),
        )
    }

    fn encode(&self, x: f32) -> f32 {
        let pos = (x.clamp(0.0, GAMMA_MAX) / GAMMA_MAX) * GAMMA_STEPS as f32;
        let i = pos as usize;
        let frac = pos - i as f32;
        self.0[i] + (self.0[i + 1] - self.0[i]) * frac
    }
}

/// Image-formation effects on top of the ideal Lambertian image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Photometric {
    /// Exposure gain of this frame (1 = nominal).
    pub exposure: f32,
    /// Vignetting strength: brightness × (1 − k·r²), r = distance from the centre / half diagonal.
    pub vignetting: f32,
    /// Gaussian sensor noise, standard deviation in 8-bit levels.
    pub noise_levels: f32,
}

impl Photometric {
    /// No effects: the image is an exact function of the surface (for warp tests).
    pub const CLEAN: Photometric = Photometric { exposure: 1.0, vignetting: 0.0, noise_levels: 0.0 };
}

/// A rendered frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    /// RGB8, packed rows.
    pub rgb: Vec<u8>,
    /// Z-depth (along the optical axis), metres; 0 where no surface (sky).
    pub depth_m: Vec<f32>,
    /// 1 where a moving object is seen.
    pub moving: Vec<u8>,
}

/// Screen-space bins of object indices. Each tile's list is sorted by the nearest z-depth
/// its object's bounding sphere can have, so the search stops once the best hit is nearer
/// than anything left (camera rays have `dir.z_cam = 1`: the ray parameter is z-depth).
struct Bins {
    everywhere: Vec<u16>,
    tiles: Vec<Vec<u16>>,
    tiles_x: u32,
    near_z: Vec<f64>,
}

fn bin_objects(shapes: &[Shape], camera: &Camera, world_from_cam: &Isometry3<f64>) -> Bins {
    let tiles_x = camera.width.div_ceil(TILE);
    let tiles_y = camera.height.div_ceil(TILE);
    let mut bins = Bins {
        everywhere: Vec::new(),
        tiles: vec![Vec::new(); (tiles_x * tiles_y) as usize],
        tiles_x,
        near_z: vec![f64::NEG_INFINITY; shapes.len()],
    };
    let cam_from_world = world_from_cam.inverse();
    // side planes of the view frustum (through the camera centre), inward normals
    let corners = [
        (-0.5, -0.5),
        (f64::from(camera.width) - 0.5, -0.5),
        (f64::from(camera.width) - 0.5, f64::from(camera.height) - 0.5),
        (-0.5, f64::from(camera.height) - 0.5),
    ]
    .map(|(u, v)| camera.ray_dir(u, v));
    let sides: [Vector3<f64>; 4] = core::array::from_fn(|k| corners[k].cross(&corners[(k + 1) % 4]).normalize());
    for (i, shape) in shapes.iter().enumerate() {
        let (centre, radius) = shape.bounds();
        let c = cam_from_world * centre;
        if radius.is_finite() && sides.iter().any(|n| n.dot(&c.coords) < -radius) {
            continue; // entirely outside the field of view
        }
        if !radius.is_finite() || c.z - radius < 0.05 {
            // unbounded, or crossing the camera plane: could be anywhere on screen
            if radius.is_finite() && c.z + radius < 0.0 {
                continue; // entirely behind
            }
            bins.everywhere.push(i as u16);
            continue;
        }
        let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for corner in 0..8 {
            let p = c.coords
                + Vector3::new(
                    if corner & 1 == 0 { -radius } else { radius },
                    if corner & 2 == 0 { -radius } else { radius },
                    if corner & 4 == 0 { -radius } else { radius },
                );
            if let Some((u, v)) = camera.project(&p) {
                u0 = u0.min(u);
                v0 = v0.min(v);
                u1 = u1.max(u);
                v1 = v1.max(v);
            }
        }
        bins.near_z[i] = c.z - radius;
        let (w, h) = (f64::from(camera.width), f64::from(camera.height));
        if u1 < -1.0 || v1 < -1.0 || u0 > w || v0 > h {
            continue; // off screen
        }
        let tile = |x: f64, limit: u32| ((x.max(0.0) as u32) / TILE).min(limit - 1);
        for ty in tile(v0 - 1.0, tiles_y)..=tile(v1 + 1.0, tiles_y) {
            for tx in tile(u0 - 1.0, tiles_x)..=tile(u1 + 1.0, tiles_x) {
                bins.tiles[(ty * tiles_x + tx) as usize].push(i as u16);
            }
        }
    }
    let near = bins.near_z.clone();
    for tile in &mut bins.tiles {
        tile.sort_by(|&a, &b| near[a as usize].total_cmp(&near[b as usize]));
    }
    bins
}

fn nearest(shapes: &[Shape], bins: &Bins, tile: usize, ray: &Ray) -> Option<(usize, Hit)> {
    let mut best: Option<(usize, Hit)> = None;
    let mut t_max = f64::INFINITY;
    for &i in &bins.everywhere {
        if let Some(h) = shapes[i as usize].intersect(ray, t_max) {
            t_max = h.t;
            best = Some((i as usize, h));
        }
    }
    for &i in &bins.tiles[tile] {
        if bins.near_z[i as usize] > t_max {
            break; // sorted: nothing further can be nearer
        }
        if let Some(h) = shapes[i as usize].intersect(ray, t_max) {
            t_max = h.t;
            best = Some((i as usize, h));
        }
    }
    best
}

fn shade(scene: &Scene, albedo: Rgb, p: Point3<f64>, n: Vector3<f64>) -> Rgb {
    let mut light = [scene.ambient; 3];
    for l in &scene.lights {
        let (k, intensity) = match *l {
            Light::Point { position, intensity, falloff_m } => {
                let to = position - p;
                let d2 = to.norm_squared();
                let facing = n.dot(&to);
                if facing <= 0.0 {
                    continue;
                }
                // cos θ / (1 + d²/f²) with one division: the shading loop is latency-bound
                (facing / (d2.sqrt() * (1.0 + d2 / (falloff_m * falloff_m))), intensity)
            }
            Light::Directional { dir, intensity } => ((-n.dot(&dir)).max(0.0), intensity),
        };
        for (acc, i) in light.iter_mut().zip(intensity) {
            *acc += k as f32 * i;
        }
    }
    [albedo[0] * light[0], albedo[1] * light[1], albedo[2] * light[2]]
}

/// Approximately standard-normal noise from a hash of (`key`, `index`).
fn unit_noise(key: u64, index: u64) -> f32 {
    let mut h = key ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    h ^= h >> 30;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 27;
    h = h.wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^= h >> 31;
    let lanes = [h & 0xFFFF, (h >> 16) & 0xFFFF, (h >> 32) & 0xFFFF, h >> 48];
    let sum: f32 = lanes.iter().map(|&l| l as f32 / 65_535.0).sum();
    // sum of 4 U(0,1): mean 2, variance 1/3
    (sum - 2.0) * 3.0f32.sqrt()
}

/// Renders `scene` at time `t_s` from `world_from_cam`; `supersample` turns on adaptive
/// anti-aliasing of the colour image (depth is always the pixel-centre value).
pub fn render(
    scene: &Scene,
    camera: &Camera,
    world_from_cam: &Isometry3<f64>,
    t_s: f64,
    photometric: &Photometric,
    supersample: bool,
    rng: &mut impl Rng,
) -> Rendered {
    let shapes = scene.shapes_at(t_s);
    let bins = bin_objects(&shapes, camera, world_from_cam);
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut out = Rendered { rgb: vec![0; w * h * 3], depth_m: vec![0.0; w * h], moving: vec![0; w * h] };
    // Sensor noise is per pixel and channel, ~900 000 samples a frame: drawn from a hash of
    // (frame key, sample index) as an Irwin–Hall sum of 4 uniforms (mean 0, variance 1,
    // tails cut at ±3.46σ), several times cheaper than a Gaussian from the ChaCha stream.
    let noise_key: u64 = rng.random();
    let sigma = photometric.noise_levels.max(0.0);
    let half_diag2 = ((w * w + h * h) as f32) / 4.0;
    let rotation = world_from_cam.rotation;
    let origin = Point3::from(world_from_cam.translation.vector);
    let gamma = GammaTable::new();
    let tiles_y = camera.height.div_ceil(TILE);
    // One sample through each pixel centre: exact depth there, and a first colour.
    let sample = |x: f64, y: f64| -> (Rgb, Option<(usize, f64)>) {
        let dir = rotation * camera.ray_dir(x, y);
        let ray = Ray { origin, dir };
        let (tx, ty) = ((x.max(0.0) as u32 / TILE).min(bins.tiles_x - 1), (y.max(0.0) as u32 / TILE).min(tiles_y - 1));
        match nearest(&shapes, &bins, (ty * bins.tiles_x + tx) as usize, &ray) {
            Some((i, hit)) => {
                let object = &scene.objects[i];
                let texture = &object.textures[hit.face as usize % object.textures.len()];
                (shade(scene, texture.albedo(hit.uv), ray.at(hit.t), hit.normal), Some((i, hit.t)))
            }
            None => match scene.sky {
                Some((horizon, zenith)) => {
                    let e = (dir.z / dir.norm()).clamp(0.0, 1.0) as f32;
                    ([0, 1, 2].map(|c| horizon[c] + (zenith[c] - horizon[c]) * e), None)
                }
                None => ([0.0; 3], None),
            },
        }
    };
    let mut linear = vec![[0.0f32; 3]; w * h];
    for y in 0..h {
        for x in 0..w {
            let (colour, hit) = sample(x as f64, y as f64);
            linear[y * w + x] = colour;
            if let Some((i, t)) = hit {
                out.depth_m[y * w + x] = t as f32;
                out.moving[y * w + x] = u8::from(scene.objects[i].motion.is_some());
            }
        }
    }
    // Adaptive anti-aliasing: where a pixel differs from a neighbour (texture or object
    // edge), average 4 more samples over the pixel's area (rotated grid), as a camera's
    // pixel integrates light. Point-sampled edges alias, and aliasing breaks brightness
    // constancy between frames.
    if supersample {
        const OFFSETS: [(f64, f64); 4] = [(-0.375, -0.125), (0.125, -0.375), (0.375, 0.125), (-0.125, 0.375)];
        let differs = |a: &Rgb, b: &Rgb| a.iter().zip(b).any(|(p, q)| (p - q).abs() > 0.03);
        let edges: Vec<bool> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let c = &linear[i];
                (x + 1 < w && differs(c, &linear[i + 1]))
                    || (x > 0 && differs(c, &linear[i - 1]))
                    || (y + 1 < h && differs(c, &linear[i + w]))
                    || (y > 0 && differs(c, &linear[i - w]))
            })
            .collect();
        for (i, _) in edges.iter().enumerate().filter(|(_, e)| **e) {
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            let mut acc = linear[i];
            for (dx, dy) in OFFSETS {
                let (c, _) = sample(x + dx, y + dy);
                for (a, v) in acc.iter_mut().zip(c) {
                    *a += v;
                }
            }
            linear[i] = acc.map(|a| a / 5.0);
        }
    }
    for (i, colour) in linear.iter().enumerate() {
        let (x, y) = (i % w, i / w);
        let r2 = ((x as f32 - w as f32 / 2.0).powi(2) + (y as f32 - h as f32 / 2.0).powi(2)) / half_diag2;
        let gain = photometric.exposure * (1.0 - photometric.vignetting * r2);
        for (c, value) in colour.iter().enumerate() {
            // gamma 2.2 encoding, like a camera's output
            let mut v = gamma.encode(value * gain);
            if sigma > 0.0 {
                v += sigma * unit_noise(noise_key, (3 * i + c) as u64);
            }
            out.rgb[3 * i + c] = (v.clamp(0.0, 255.0) + 0.5) as u8;
        }
    }
    out
}

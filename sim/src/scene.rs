//! Scenes: rooms, corridors and an outdoor street, built from a seed. Each scene is a list
//! of textured analytic objects, a few lights and an ambient term. The camera's path is
//! chosen first and objects are kept off it, so the camera never flies through furniture.

use nalgebra::{Point3, Vector2, Vector3};
use rand::Rng;

use crate::geometry::Shape;
use crate::motion::{FreeSpace, Motion, MotionKind};
use crate::texture::{Rgb, Texture};

/// Which kind of place.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SceneKind {
    /// A room 4–8 m wide with furniture, columns, spheres and floor clutter.
    Room,
    /// A long corridor, 2–3 m wide, with doors, posters and benches.
    Corridor,
    /// An outdoor street: facades, cars, poles and trees, far depth and sky.
    Street,
}

impl SceneKind {
    /// All kinds.
    pub const ALL: [SceneKind; 3] = [SceneKind::Room, SceneKind::Corridor, SceneKind::Street];

    /// Parses `room`, `corridor`, `street`.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// CLI name.
    pub fn name(self) -> &'static str {
        match self {
            SceneKind::Room => "room",
            SceneKind::Corridor => "corridor",
            SceneKind::Street => "street",
        }
    }

    /// Depth PNG factor suited to the scene's range: TUM's 5000 (13.1 m) indoors, KITTI's
    /// 256 (256 m) outdoors.
    pub fn default_depth_factor(self) -> f64 {
        match self {
            SceneKind::Street => 256.0,
            _ => 5000.0,
        }
    }
}

/// Back-and-forth motion of a moving object: `offset(t) = axis·amplitude·sin(ωt + φ)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectMotion {
    /// Unit direction.
    pub axis: Vector3<f64>,
    /// Amplitude, m.
    pub amplitude: f64,
    /// Angular frequency, rad/s.
    pub omega: f64,
    /// Phase, rad.
    pub phase: f64,
}

impl ObjectMotion {
    /// Displacement at time `t` seconds.
    pub fn offset(&self, t: f64) -> Vector3<f64> {
        self.axis * (self.amplitude * (self.omega * t + self.phase).sin())
    }
}

/// A textured object. `textures[face % len]` colours each face.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// Geometry at t = 0.
    pub shape: Shape,
    /// One texture per face (cycled).
    pub textures: Vec<Texture>,
    /// Set for moving objects.
    pub motion: Option<ObjectMotion>,
}

/// A light source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Light {
    /// Point light with inverse-square-like falloff beyond `falloff_m`.
    Point {
        /// Position.
        position: Point3<f64>,
        /// Linear RGB intensity.
        intensity: Rgb,
        /// Distance at which intensity halves, m.
        falloff_m: f64,
    },
    /// Directional light (sun), shining along `dir`.
    Directional {
        /// Unit direction the light travels in.
        dir: Vector3<f64>,
        /// Linear RGB intensity.
        intensity: Rgb,
    },
}

/// Everything the renderer needs.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Kind.
    pub kind: SceneKind,
    /// Objects.
    pub objects: Vec<Object>,
    /// Lights.
    pub lights: Vec<Light>,
    /// Ambient term (linear).
    pub ambient: f32,
    /// Sky colours (horizon, zenith) where rays hit nothing; None for closed scenes.
    pub sky: Option<(Rgb, Rgb)>,
    /// Where the camera may go.
    pub free_space: FreeSpace,
}

impl Scene {
    /// The objects at time `t` (moving ones displaced).
    pub fn shapes_at(&self, t: f64) -> Vec<Shape> {
        self.objects
            .iter()
            .map(|o| match o.motion {
                Some(m) => o.shape.translated(m.offset(t)),
                None => o.shape.clone(),
            })
            .collect()
    }
}

/// Options for building a scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneOptions {
    /// Kind of place.
    pub kind: SceneKind,
    /// Number of moving objects.
    pub moving_objects: usize,
}

fn colour(rng: &mut impl Rng, lo: f32, hi: f32) -> Rgb {
    [rng.random_range(lo..hi), rng.random_range(lo..hi), rng.random_range(lo..hi)]
}

/// A random texture of any kind; `allow_low_texture` lets plain surfaces appear.
pub fn random_texture(rng: &mut impl Rng, allow_low_texture: bool) -> Texture {
    let seed = rng.random();
    let kinds = if allow_low_texture { 8 } else { 7 };
    match rng.random_range(0..kinds) {
        0 => Texture::Noise {
            a: colour(rng, 0.05, 0.5),
            b: colour(rng, 0.4, 0.95),
            scale: rng.random_range(0.05..0.6),
            seed,
        },
        1 => Texture::Wood {
            light: [rng.random_range(0.55..0.8), rng.random_range(0.35..0.55), rng.random_range(0.15..0.3)],
            dark: [rng.random_range(0.25..0.4), rng.random_range(0.12..0.25), rng.random_range(0.05..0.12)],
            ring: rng.random_range(0.02..0.08),
            seed,
        },
        2 => Texture::Brick {
            brick: [rng.random_range(0.45..0.75), rng.random_range(0.15..0.35), rng.random_range(0.1..0.25)],
            mortar: colour(rng, 0.6, 0.8),
            size: [rng.random_range(0.2..0.3), rng.random_range(0.06..0.1)],
            seed,
        },
        3 => Texture::Tiles {
            tile: colour(rng, 0.3, 0.95),
            grout: colour(rng, 0.1, 0.4),
            size: rng.random_range(0.1..0.6),
            seed,
        },
        4 => Texture::Poster { cell: rng.random_range(0.2..0.8), seed },
        5 => Texture::Text {
            paper: colour(rng, 0.8, 0.98),
            ink: colour(rng, 0.02, 0.2),
            line: rng.random_range(0.02..0.06),
            seed,
        },
        6 => Texture::Checker { a: colour(rng, 0.0, 0.4), b: colour(rng, 0.6, 1.0), size: rng.random_range(0.05..0.4) },
        _ => Texture::Plain { colour: colour(rng, 0.3, 0.9), grain: rng.random_range(0.0..0.03), seed },
    }
}

/// Keeps objects off the camera path: true when a disc of `radius` at `xy` is clear.
fn clear_of_path(path: &[Vector2<f64>], xy: Vector2<f64>, radius: f64) -> bool {
    path.iter().all(|p| (p - xy).norm() > radius + 0.6)
}

struct Builder<'a, R: Rng> {
    rng: &'a mut R,
    objects: Vec<Object>,
    path: Vec<Vector2<f64>>,
}

impl<R: Rng> Builder<'_, R> {
    fn add(&mut self, shape: Shape, faces: usize) {
        let textures = (0..faces).map(|_| random_texture(self.rng, true)).collect();
        self.objects.push(Object { shape, textures, motion: None });
    }

    /// Tries to place a vertical object of footprint radius `r` at a random spot in
    /// `[min, max]`, clear of the path; calls `make` with the spot.
    fn place(
        &mut self,
        min: Vector2<f64>,
        max: Vector2<f64>,
        r: f64,
        tries: usize,
        make: impl Fn(&mut R, Vector2<f64>) -> (Shape, usize),
    ) {
        for _ in 0..tries {
            let xy = Vector2::new(self.rng.random_range(min.x..max.x), self.rng.random_range(min.y..max.y));
            if clear_of_path(&self.path, xy, r) {
                let (shape, faces) = make(self.rng, xy);
                self.add(shape, faces);
                return;
            }
        }
    }

    fn furniture(&mut self, min: Vector2<f64>, max: Vector2<f64>, count: usize, clutter: usize) {
        for _ in 0..count {
            let (hx, hy, hz): (f64, f64, f64) =
                (self.rng.random_range(0.2..0.9), self.rng.random_range(0.2..0.6), self.rng.random_range(0.2..1.0));
            self.place(min, max, hx.max(hy) * 1.42, 40, |rng, xy| {
                let yaw = rng.random_range(-0.6..0.6);
                (Shape::cuboid(Point3::new(xy.x, xy.y, hz), Vector3::new(hx, hy, hz), yaw), 6)
            });
        }
        for _ in 0..count / 2 {
            let (r, h) = (self.rng.random_range(0.1..0.35), self.rng.random_range(0.4..2.5));
            self.place(min, max, r, 40, |_, xy| {
                (Shape::Cylinder { base: Point3::new(xy.x, xy.y, 0.0), radius: r, height: h }, 3)
            });
        }
        for _ in 0..count / 2 {
            let r = self.rng.random_range(0.15..0.5);
            let z = self.rng.random_range(r..1.6);
            self.place(min, max, r, 40, |_, xy| (Shape::Sphere { centre: Point3::new(xy.x, xy.y, z), radius: r }, 1));
        }
        for _ in 0..clutter {
            let h: Vector3<f64> = Vector3::new(
                self.rng.random_range(0.04..0.2),
                self.rng.random_range(0.04..0.2),
                self.rng.random_range(0.03..0.15),
            );
            self.place(min, max, h.x.max(h.y) * 1.42, 20, |rng, xy| {
                let yaw = rng.random_range(-3.1..3.1);
                (Shape::cuboid(Point3::new(xy.x, xy.y, h.z), h, yaw), 6)
            });
        }
    }

    fn moving(&mut self, min: Vector2<f64>, max: Vector2<f64>, count: usize) {
        for _ in 0..count {
            let r = self.rng.random_range(0.15..0.35);
            let amplitude = self.rng.random_range(0.3..1.0);
            let angle: f64 = self.rng.random_range(0.0..std::f64::consts::TAU);
            let axis = Vector3::new(angle.cos(), angle.sin(), 0.0);
            let omega = self.rng.random_range(0.5..2.0);
            let phase = self.rng.random_range(0.0..std::f64::consts::TAU);
            let z = self.rng.random_range(r..1.5);
            for _ in 0..40 {
                let xy = Vector2::new(self.rng.random_range(min.x..max.x), self.rng.random_range(min.y..max.y));
                if clear_of_path(&self.path, xy, r + amplitude) {
                    let textures = vec![random_texture(self.rng, false)];
                    let shape = Shape::Sphere { centre: Point3::new(xy.x, xy.y, z), radius: r };
                    self.objects.push(Object {
                        shape,
                        textures,
                        motion: Some(ObjectMotion { axis, amplitude, omega, phase }),
                    });
                    break;
                }
            }
        }
    }
}

/// Builds a scene and the camera motion through it.
pub fn build(options: SceneOptions, motion_kind: MotionKind, rng: &mut impl Rng) -> (Scene, Motion) {
    match options.kind {
        SceneKind::Room | SceneKind::Corridor => indoor(options, motion_kind, rng),
        SceneKind::Street => street(options, motion_kind, rng),
    }
}

fn indoor(options: SceneOptions, motion_kind: MotionKind, rng: &mut impl Rng) -> (Scene, Motion) {
    let (w, d) = match options.kind {
        SceneKind::Corridor => (rng.random_range(2.0..3.0), rng.random_range(12.0..20.0)),
        _ => (rng.random_range(4.0..8.0), rng.random_range(4.0..8.0)),
    };
    let h = rng.random_range(2.5..3.2);
    let (min, max) = (Point3::new(-w / 2.0, -d / 2.0, 0.0), Point3::new(w / 2.0, d / 2.0, h));
    let margin = if options.kind == SceneKind::Corridor { 0.6 } else { 1.0 };
    let free_space = FreeSpace {
        min: Vector2::new(min.x + margin, min.y + margin),
        max: Vector2::new(max.x - margin, max.y - margin),
        z_min: 0.4,
        z_max: h - 0.5,
    };
    let motion = Motion::new(motion_kind, free_space, rng);
    let mut b = Builder { rng, objects: Vec::new(), path: motion.path_samples(400) };
    // room shell: walls may be low-texture, floor and ceiling too (the hard case for depth)
    b.add(Shape::RoomInterior { min, max }, 6);
    // posters and doors flat on the walls (a few mm in front)
    for _ in 0..(w * d / 6.0).ceil() as usize + 2 {
        let along_x = b.rng.random_bool(0.5);
        let (hu, hv) = (b.rng.random_range(0.3..0.9), b.rng.random_range(0.3..1.0));
        let z = b.rng.random_range(hv + 0.05..(h - 0.1).max(hv + 0.06));
        let side = if b.rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let shape = if along_x {
            let x = b.rng.random_range(min.x + hu..(max.x - hu).max(min.x + hu + 0.01));
            Shape::Rect {
                centre: Point3::new(x, side * (d / 2.0 - 0.005), z),
                u: Vector3::x(),
                v: Vector3::z(),
                half_u: hu,
                half_v: hv,
            }
        } else {
            let y = b.rng.random_range(min.y + hu..(max.y - hu).max(min.y + hu + 0.01));
            Shape::Rect {
                centre: Point3::new(side * (w / 2.0 - 0.005), y, z),
                u: Vector3::y(),
                v: Vector3::z(),
                half_u: hu,
                half_v: hv,
            }
        };
        b.add(shape, 1);
    }
    let inner = (Vector2::new(min.x + 0.3, min.y + 0.3), Vector2::new(max.x - 0.3, max.y - 0.3));
    let count = ((w * d) / 4.0).clamp(4.0, 14.0) as usize;
    b.furniture(inner.0, inner.1, count, 2 * count);
    b.moving(inner.0, inner.1, options.moving_objects);
    let objects = b.objects;
    let lights = (0..rng.random_range(2..=4))
        .map(|_| Light::Point {
            position: Point3::new(rng.random_range(min.x..max.x), rng.random_range(min.y..max.y), h - 0.2),
            intensity: {
                let k = rng.random_range(0.5..0.9);
                [k, k * rng.random_range(0.85..1.0), k * rng.random_range(0.7..1.0)]
            },
            falloff_m: rng.random_range(2.5..4.5),
        })
        .collect();
    let scene =
        Scene { kind: options.kind, objects, lights, ambient: rng.random_range(0.15..0.3), sky: None, free_space };
    (scene, motion)
}

fn street(options: SceneOptions, motion_kind: MotionKind, rng: &mut impl Rng) -> (Scene, Motion) {
    let half_width = rng.random_range(5.0..9.0);
    let length = 120.0;
    let (z_min, z_max) = match motion_kind {
        MotionKind::Aerial => (2.0, 8.0),
        _ => (0.4, 2.0),
    };
    let free_space = FreeSpace {
        min: Vector2::new(-40.0, -half_width + 2.0),
        max: Vector2::new(40.0, half_width - 2.0),
        z_min,
        z_max,
    };
    let motion = Motion::new(motion_kind, free_space, rng);
    let mut b = Builder { rng, objects: Vec::new(), path: motion.path_samples(600) };
    // ground: asphalt-like noise, a huge rectangle
    let asphalt = Texture::Noise { a: [0.12, 0.12, 0.13], b: [0.35, 0.35, 0.36], scale: 0.15, seed: b.rng.random() };
    b.objects.push(Object {
        shape: Shape::Rect {
            centre: Point3::new(0.0, 0.0, 0.0),
            u: Vector3::x(),
            v: Vector3::y(),
            half_u: 400.0,
            half_v: 400.0,
        },
        textures: vec![asphalt],
        motion: None,
    });
    // facades on both sides, with gaps (far depth through them) and a second row behind
    for side in [-1.0, 1.0] {
        let mut x = -length / 2.0;
        while x < length / 2.0 {
            let bw = b.rng.random_range(6.0..16.0);
            let depth = b.rng.random_range(6.0..12.0);
            let height = b.rng.random_range(6.0..25.0);
            let setback = b.rng.random_range(0.0..3.0);
            if b.rng.random_bool(0.8) {
                let y = side * (half_width + setback + depth / 2.0);
                b.add(
                    Shape::cuboid(
                        Point3::new(x + bw / 2.0, y, height / 2.0),
                        Vector3::new(bw / 2.0, depth / 2.0, height / 2.0),
                        0.0,
                    ),
                    6,
                );
            }
            if b.rng.random_bool(0.5) {
                let y = side * (half_width + 25.0 + b.rng.random_range(0.0..40.0));
                let tall = b.rng.random_range(10.0..50.0);
                b.add(
                    Shape::cuboid(
                        Point3::new(x + bw / 2.0, y, tall / 2.0),
                        Vector3::new(bw / 2.0, 8.0, tall / 2.0),
                        0.0,
                    ),
                    6,
                );
            }
            x += bw + b.rng.random_range(0.5..6.0);
        }
    }
    let lane = (Vector2::new(-length / 2.0, -half_width + 0.5), Vector2::new(length / 2.0, half_width - 0.5));
    // parked cars, poles and trees along the kerbs
    for _ in 0..20 {
        let (hx, hy, hz) = (b.rng.random_range(1.8..2.4), b.rng.random_range(0.8..1.0), b.rng.random_range(0.6..0.9));
        b.place(lane.0, lane.1, 2.5, 40, |_, xy| {
            (Shape::cuboid(Point3::new(xy.x, xy.y, hz), Vector3::new(hx, hy, hz), 0.0), 6)
        });
    }
    for _ in 0..16 {
        let h = b.rng.random_range(3.0..8.0);
        b.place(lane.0, lane.1, 0.15, 40, |_, xy| {
            (Shape::Cylinder { base: Point3::new(xy.x, xy.y, 0.0), radius: 0.08, height: h }, 3)
        });
    }
    for _ in 0..12 {
        let (trunk, crown) = (b.rng.random_range(2.0..4.0), b.rng.random_range(1.2..2.5));
        let spot = (0..40)
            .map(|_| Vector2::new(b.rng.random_range(lane.0.x..lane.1.x), b.rng.random_range(lane.0.y..lane.1.y)))
            .find(|xy| clear_of_path(&b.path, *xy, crown));
        if let Some(xy) = spot {
            let bark =
                Texture::Wood { light: [0.35, 0.25, 0.15], dark: [0.15, 0.1, 0.05], ring: 0.03, seed: b.rng.random() };
            let leaves = Texture::Noise { a: [0.05, 0.2, 0.05], b: [0.3, 0.55, 0.2], scale: 0.2, seed: b.rng.random() };
            b.objects.push(Object {
                shape: Shape::Cylinder { base: Point3::new(xy.x, xy.y, 0.0), radius: 0.2, height: trunk },
                textures: vec![bark],
                motion: None,
            });
            b.objects.push(Object {
                shape: Shape::Sphere { centre: Point3::new(xy.x, xy.y, trunk + crown * 0.8), radius: crown },
                textures: vec![leaves],
                motion: None,
            });
        }
    }
    b.moving(lane.0, lane.1, options.moving_objects);
    let objects = b.objects;
    let sun_elevation: f64 = rng.random_range(0.3..1.2);
    let sun_azimuth: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let sun = Vector3::new(
        sun_azimuth.cos() * sun_elevation.cos(),
        sun_azimuth.sin() * sun_elevation.cos(),
        sun_elevation.sin(),
    );
    let lights = vec![Light::Directional { dir: -sun, intensity: [0.75, 0.72, 0.65] }];
    let scene = Scene {
        kind: SceneKind::Street,
        objects,
        lights,
        ambient: rng.random_range(0.25..0.4),
        sky: Some(([0.75, 0.82, 0.9], [0.35, 0.5, 0.8])),
        free_space,
    };
    (scene, motion)
}

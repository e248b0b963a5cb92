//! Ray–primitive intersection for the analytic scenes: planar rectangles, yaw-rotated
//! boxes, the inside of a room box, spheres and vertical capped cylinders. World frame:
//! z up. All in f64 so rendered depth matches analytic distances far below 1 mm.

use nalgebra::{Point3, Vector2, Vector3};

/// A ray `origin + t·dir`. `dir` need not be unit length: camera rays use `dir.z_cam = 1`
/// so that `t` is the z-depth directly.
#[derive(Debug, Clone, Copy)]
pub struct Ray {
    /// Start point, world frame.
    pub origin: Point3<f64>,
    /// Direction, world frame.
    pub dir: Vector3<f64>,
}

impl Ray {
    /// The point at parameter `t`.
    pub fn at(&self, t: f64) -> Point3<f64> {
        self.origin + self.dir * t
    }
}

/// Where a ray meets a surface.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    /// Ray parameter (z-depth for camera rays).
    pub t: f64,
    /// Unit normal, facing the ray's origin.
    pub normal: Vector3<f64>,
    /// Surface coordinates in metres, for texturing.
    pub uv: Vector2<f64>,
    /// Which face of a multi-face shape (selects the face's material).
    pub face: u8,
}

/// Smallest accepted ray parameter (avoids self-hits).
pub const T_MIN: f64 = 1e-6;

/// A surface the renderer can hit.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Rectangle centred at `centre`, spanned by unit axes `u`, `v`; half sizes may be infinite.
    Rect {
        /// Centre point.
        centre: Point3<f64>,
        /// First in-plane unit axis.
        u: Vector3<f64>,
        /// Second in-plane unit axis.
        v: Vector3<f64>,
        /// Half extent along `u`, metres.
        half_u: f64,
        /// Half extent along `v`, metres.
        half_v: f64,
    },
    /// Box with a vertical axis, rotated about z; build with [`Shape::cuboid`].
    Cuboid {
        /// Centre point.
        centre: Point3<f64>,
        /// Half extents in the box frame, metres.
        half: Vector3<f64>,
        /// cos and sin of the rotation about the world z axis (cached: hot path).
        yaw_cos_sin: (f64, f64),
    },
    /// The inside of an axis-aligned box (a room seen from within): faces 0–5 are
    /// −x, +x, −y, +y, floor (−z), ceiling (+z).
    RoomInterior {
        /// Minimum corner.
        min: Point3<f64>,
        /// Maximum corner.
        max: Point3<f64>,
    },
    /// Sphere.
    Sphere {
        /// Centre point.
        centre: Point3<f64>,
        /// Radius, metres.
        radius: f64,
    },
    /// Vertical cylinder with caps, standing on `base`.
    Cylinder {
        /// Centre of the bottom cap.
        base: Point3<f64>,
        /// Radius, metres.
        radius: f64,
        /// Height, metres.
        height: f64,
    },
}

impl Shape {
    /// A box with a vertical axis, rotated by `yaw` radians about z.
    pub fn cuboid(centre: Point3<f64>, half: Vector3<f64>, yaw: f64) -> Shape {
        Shape::Cuboid { centre, half, yaw_cos_sin: (yaw.cos(), yaw.sin()) }
    }

    /// A bounding sphere (centre, radius); infinite radius for unbounded shapes.
    pub fn bounds(&self) -> (Point3<f64>, f64) {
        match *self {
            Shape::Rect { centre, half_u, half_v, .. } => (centre, (half_u * half_u + half_v * half_v).sqrt()),
            Shape::Cuboid { centre, half, .. } => (centre, half.norm()),
            Shape::RoomInterior { min, max } => (nalgebra::center(&min, &max), f64::INFINITY),
            Shape::Sphere { centre, radius } => (centre, radius),
            Shape::Cylinder { base, radius, height } => {
                (base + Vector3::z() * (height / 2.0), (radius * radius + height * height / 4.0).sqrt())
            }
        }
    }

    /// Moves the shape by `offset`.
    pub fn translated(&self, offset: Vector3<f64>) -> Shape {
        let mut s = self.clone();
        match &mut s {
            Shape::Rect { centre, .. } | Shape::Cuboid { centre, .. } | Shape::Sphere { centre, .. } => {
                *centre += offset
            }
            Shape::Cylinder { base, .. } => *base += offset,
            Shape::RoomInterior { min, max } => {
                *min += offset;
                *max += offset;
            }
        }
        s
    }

    /// The nearest hit with `T_MIN < t < t_max`.
    pub fn intersect(&self, ray: &Ray, t_max: f64) -> Option<Hit> {
        match *self {
            Shape::Rect { centre, u, v, half_u, half_v } => rect(ray, t_max, centre, u, v, half_u, half_v),
            Shape::Cuboid { centre, half, yaw_cos_sin } => cuboid(ray, t_max, centre, half, yaw_cos_sin),
            Shape::RoomInterior { min, max } => room(ray, t_max, min, max),
            Shape::Sphere { centre, radius } => sphere(ray, t_max, centre, radius),
            Shape::Cylinder { base, radius, height } => cylinder(ray, t_max, base, radius, height),
        }
    }
}

fn facing(normal: Vector3<f64>, dir: &Vector3<f64>) -> Vector3<f64> {
    if normal.dot(dir) > 0.0 {
        -normal
    } else {
        normal
    }
}

fn rect(
    ray: &Ray,
    t_max: f64,
    centre: Point3<f64>,
    u: Vector3<f64>,
    v: Vector3<f64>,
    half_u: f64,
    half_v: f64,
) -> Option<Hit> {
    let n = u.cross(&v);
    let denom = n.dot(&ray.dir);
    if denom.abs() < 1e-15 {
        return None;
    }
    let t = n.dot(&(centre - ray.origin)) / denom;
    if !(T_MIN..t_max).contains(&t) {
        return None;
    }
    let local = ray.at(t) - centre;
    let (a, b) = (local.dot(&u), local.dot(&v));
    (a.abs() <= half_u && b.abs() <= half_v).then(|| Hit {
        t,
        normal: facing(n, &ray.dir),
        uv: Vector2::new(a, b),
        face: 0,
    })
}

fn rotate_z(v: Vector3<f64>, cos: f64, sin: f64) -> Vector3<f64> {
    Vector3::new(cos * v.x - sin * v.y, sin * v.x + cos * v.y, v.z)
}

/// Slab test in the box frame. Face index: 0/1 = ∓x, 2/3 = ∓y, 4/5 = ∓z.
fn cuboid(ray: &Ray, t_max: f64, centre: Point3<f64>, half: Vector3<f64>, (cos, sin): (f64, f64)) -> Option<Hit> {
    let o = rotate_z(ray.origin - centre, cos, -sin);
    let d = rotate_z(ray.dir, cos, -sin);
    let (mut t_near, mut t_far) = (f64::NEG_INFINITY, f64::INFINITY);
    let (mut near_axis, mut near_sign) = (0usize, 0.0f64);
    for axis in 0..3 {
        let (oa, da, ha) = (o[axis], d[axis], half[axis]);
        if da.abs() < 1e-15 {
            if oa.abs() > ha {
                return None;
            }
            continue;
        }
        let (t0, t1) = ((-ha - oa) / da, (ha - oa) / da);
        let (lo, hi, sign) = if t0 < t1 { (t0, t1, -1.0) } else { (t1, t0, 1.0) };
        if lo > t_near {
            t_near = lo;
            near_axis = axis;
            near_sign = sign;
        }
        t_far = t_far.min(hi);
        if t_near > t_far {
            return None;
        }
    }
    if !(T_MIN..t_max).contains(&t_near) {
        return None; // inside the box, or behind, or beyond t_max
    }
    let mut n_local = Vector3::zeros();
    n_local[near_axis] = near_sign;
    let p = o + d * t_near;
    let (a, b) = match near_axis {
        0 => (p.y, p.z),
        1 => (p.x, p.z),
        _ => (p.x, p.y),
    };
    let face = 2 * near_axis as u8 + u8::from(near_sign > 0.0);
    Some(Hit { t: t_near, normal: rotate_z(n_local, cos, sin), uv: Vector2::new(a, b), face })
}

/// The exit point of a ray that starts inside an axis-aligned box.
fn room(ray: &Ray, t_max: f64, min: Point3<f64>, max: Point3<f64>) -> Option<Hit> {
    let (mut t_exit, mut axis_exit, mut positive) = (f64::INFINITY, 0usize, false);
    for axis in 0..3 {
        let d = ray.dir[axis];
        if d.abs() < 1e-15 {
            continue;
        }
        let (bound, pos) = if d > 0.0 { (max[axis], true) } else { (min[axis], false) };
        let t = (bound - ray.origin[axis]) / d;
        if t < t_exit {
            t_exit = t;
            axis_exit = axis;
            positive = pos;
        }
    }
    if !(T_MIN..t_max).contains(&t_exit) {
        return None;
    }
    let p = ray.at(t_exit);
    let mut normal = Vector3::zeros();
    normal[axis_exit] = if positive { -1.0 } else { 1.0 };
    let uv = match axis_exit {
        0 => Vector2::new(p.y, p.z),
        1 => Vector2::new(p.x, p.z),
        _ => Vector2::new(p.x, p.y),
    };
    Some(Hit { t: t_exit, normal, uv, face: 2 * axis_exit as u8 + u8::from(positive) })
}

fn sphere(ray: &Ray, t_max: f64, centre: Point3<f64>, radius: f64) -> Option<Hit> {
    let oc = ray.origin - centre;
    let a = ray.dir.norm_squared();
    let half_b = oc.dot(&ray.dir);
    let c = oc.norm_squared() - radius * radius;
    let disc = half_b * half_b - a * c;
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    let t = [(-half_b - sq) / a, (-half_b + sq) / a].into_iter().find(|t| (T_MIN..t_max).contains(t))?;
    let n = (ray.at(t) - centre) / radius;
    let uv = Vector2::new(n.y.atan2(n.x) * radius, n.z.clamp(-1.0, 1.0).asin() * radius);
    Some(Hit { t, normal: facing(n, &ray.dir), uv, face: 0 })
}

fn cylinder(ray: &Ray, t_max: f64, base: Point3<f64>, radius: f64, height: f64) -> Option<Hit> {
    let o = ray.origin - base;
    let d = ray.dir;
    let mut best: Option<Hit> = None;
    let mut consider = |h: Hit| {
        if best.is_none_or(|b| h.t < b.t) {
            best = Some(h);
        }
    };
    // side
    let a = d.x * d.x + d.y * d.y;
    if a > 1e-15 {
        let half_b = o.x * d.x + o.y * d.y;
        let c = o.x * o.x + o.y * o.y - radius * radius;
        let disc = half_b * half_b - a * c;
        if disc >= 0.0 {
            let sq = disc.sqrt();
            for t in [(-half_b - sq) / a, (-half_b + sq) / a] {
                let z = o.z + t * d.z;
                if (T_MIN..t_max).contains(&t) && (0.0..=height).contains(&z) {
                    let n = Vector3::new(o.x + t * d.x, o.y + t * d.y, 0.0) / radius;
                    let uv = Vector2::new(n.y.atan2(n.x) * radius, z);
                    consider(Hit { t, normal: facing(n, &d), uv, face: 0 });
                    break;
                }
            }
        }
    }
    // caps
    if d.z.abs() > 1e-15 {
        for (zc, face) in [(0.0, 1u8), (height, 2u8)] {
            let t = (zc - o.z) / d.z;
            let (x, y) = (o.x + t * d.x, o.y + t * d.y);
            if (T_MIN..t_max).contains(&t) && x * x + y * y <= radius * radius {
                consider(Hit { t, normal: facing(Vector3::z(), &d), uv: Vector2::new(x, y), face });
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f64; 3], d: [f64; 3]) -> Ray {
        Ray { origin: Point3::from(o), dir: Vector3::from(d) }
    }

    #[test]
    fn sphere_distance_is_analytic() {
        let s = Shape::Sphere { centre: Point3::new(0.0, 5.0, 0.0), radius: 1.5 };
        let h = s.intersect(&ray([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]), f64::INFINITY).unwrap();
        assert!((h.t - 3.5).abs() < 1e-12);
        assert!((h.normal - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn rotated_cuboid_faces() {
        let b = Shape::cuboid(Point3::new(4.0, 0.0, 0.0), Vector3::new(1.0, 0.5, 0.5), std::f64::consts::FRAC_PI_2);
        // rotated by 90°, the box's 0.5 half-extent now lies along x
        let h = b.intersect(&ray([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), f64::INFINITY).unwrap();
        assert!((h.t - 3.5).abs() < 1e-12, "{}", h.t);
        assert!((h.normal - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn room_interior_exit_and_cylinder_caps() {
        let r = Shape::RoomInterior { min: Point3::new(-2.0, -3.0, 0.0), max: Point3::new(2.0, 3.0, 2.5) };
        let h = r.intersect(&ray([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]), f64::INFINITY).unwrap();
        assert_eq!(h.face, 4);
        assert!((h.t - 1.0).abs() < 1e-12);
        let c = Shape::Cylinder { base: Point3::new(0.0, 0.0, 0.0), radius: 0.5, height: 1.0 };
        let h = c.intersect(&ray([0.1, 0.0, 3.0], [0.0, 0.0, -1.0]), f64::INFINITY).unwrap();
        assert_eq!(h.face, 2);
        assert!((h.t - 2.0).abs() < 1e-12);
        let h = c.intersect(&ray([-3.0, 0.0, 0.5], [1.0, 0.0, 0.0]), f64::INFINITY).unwrap();
        assert!((h.t - 2.5).abs() < 1e-12);
    }
}

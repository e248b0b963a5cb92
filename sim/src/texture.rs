//! Procedural textures: albedo (linear RGB in 0..1) as a function of surface coordinates in
//! metres. Pure functions of (texture, uv): the same surface point has the same colour from
//! every viewpoint, which is what makes the photometric warp between frames exact.

use nalgebra::Vector2;

/// Linear RGB albedo.
pub type Rgb = [f32; 3];

/// A texture and its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Texture {
    /// Smooth multi-octave value noise between two colours; `scale` is the feature size, m.
    Noise {
        /// Colour at noise 0.
        a: Rgb,
        /// Colour at noise 1.
        b: Rgb,
        /// Feature size, metres.
        scale: f32,
        /// Hash seed.
        seed: u32,
    },
    /// Wood grain: stretched, perturbed rings.
    Wood {
        /// Light colour.
        light: Rgb,
        /// Dark colour.
        dark: Rgb,
        /// Ring spacing, metres.
        ring: f32,
        /// Hash seed.
        seed: u32,
    },
    /// Running-bond brick with mortar joints.
    Brick {
        /// Brick base colour.
        brick: Rgb,
        /// Mortar colour.
        mortar: Rgb,
        /// Brick width and height, metres.
        size: [f32; 2],
        /// Hash seed.
        seed: u32,
    },
    /// Square tiles with grout, each tile slightly different.
    Tiles {
        /// Tile base colour.
        tile: Rgb,
        /// Grout colour.
        grout: Rgb,
        /// Tile side, metres.
        size: f32,
        /// Hash seed.
        seed: u32,
    },
    /// Poster-like blocks of saturated colours with discs.
    Poster {
        /// Cell size, metres.
        cell: f32,
        /// Hash seed.
        seed: u32,
    },
    /// Text-like rows of dark glyph blocks on paper.
    Text {
        /// Paper colour.
        paper: Rgb,
        /// Ink colour.
        ink: Rgb,
        /// Line height, metres.
        line: f32,
        /// Hash seed.
        seed: u32,
    },
    /// Nearly uniform (low-texture) surface with a faint noise.
    Plain {
        /// Colour.
        colour: Rgb,
        /// Noise amplitude (0..1).
        grain: f32,
        /// Hash seed.
        seed: u32,
    },
    /// Checkerboard.
    Checker {
        /// First colour.
        a: Rgb,
        /// Second colour.
        b: Rgb,
        /// Square side, metres.
        size: f32,
    },
}

fn hash(x: i64, y: i64, seed: u32) -> u32 {
    // A small integer hash (xorshift-multiply); stable across platforms and releases.
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h ^= u64::from(seed).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    h = h.wrapping_mul(0xC4CE_B9FE_1A85_EC53);
    h ^= h >> 33;
    h as u32
}

/// floor() without a libm call (the default x86-64 target has no SSE4.1 `roundss`).
#[inline]
fn floor(x: f32) -> f32 {
    let t = x as i64 as f32;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

fn unit(h: u32) -> f32 {
    (h >> 8) as f32 / (1u32 << 24) as f32
}

fn value_noise(x: f32, y: f32, seed: u32) -> f32 {
    let (xi, yi) = (floor(x), floor(y));
    let (fx, fy) = (x - xi, y - yi);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let (ix, iy) = (xi as i64, yi as i64);
    let v = |dx, dy| unit(hash(ix + dx, iy + dy, seed));
    let top = v(0, 0) + (v(1, 0) - v(0, 0)) * sx;
    let bottom = v(0, 1) + (v(1, 1) - v(0, 1)) * sx;
    top + (bottom - top) * sy
}

/// Fractal value noise in 0..1.
pub fn fbm(x: f32, y: f32, seed: u32, octaves: u32) -> f32 {
    let (mut sum, mut amp, mut freq, mut norm) = (0.0, 0.5, 1.0, 0.0);
    for o in 0..octaves {
        sum += amp * value_noise(x * freq, y * freq, seed.wrapping_add(o * 1013));
        norm += amp;
        amp *= 0.5;
        freq *= 2.03;
    }
    sum / norm
}

fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

fn scale(c: Rgb, k: f32) -> Rgb {
    [c[0] * k, c[1] * k, c[2] * k]
}

/// A saturated colour from a hash (poster palettes).
fn palette(h: u32) -> Rgb {
    const P: [Rgb; 8] = [
        [0.80, 0.10, 0.10],
        [0.10, 0.45, 0.80],
        [0.95, 0.75, 0.10],
        [0.10, 0.60, 0.25],
        [0.90, 0.90, 0.85],
        [0.08, 0.08, 0.10],
        [0.70, 0.20, 0.60],
        [0.95, 0.45, 0.10],
    ];
    P[(h % 8) as usize]
}

impl Texture {
    /// Albedo at surface coordinates `uv` (metres).
    pub fn albedo(&self, uv: Vector2<f64>) -> Rgb {
        let (u, v) = (uv.x as f32, uv.y as f32);
        match *self {
            Texture::Noise { a, b, scale: s, seed } => mix(a, b, fbm(u / s, v / s, seed, 4)),
            Texture::Wood { light, dark, ring, seed } => {
                let warp = 0.8 * fbm(u * 0.5, v * 4.0, seed, 3);
                let r = ((v / ring + warp * 3.0 + 0.15 * (u * 1.7).sin()).fract() - 0.5).abs() * 2.0;
                let fine = 0.85 + 0.15 * fbm(u * 40.0, v * 2.0, seed ^ 7, 2);
                scale(mix(dark, light, r.powf(0.6)), fine)
            }
            Texture::Brick { brick, mortar, size: [bw, bh], seed } => {
                let row = floor(v / bh);
                let offset = if (row as i64).rem_euclid(2) == 1 { 0.5 * bw } else { 0.0 };
                let col = floor((u + offset) / bw);
                let (fu, fv) = ((u + offset) / bw - col, v / bh - row);
                let joint = 0.012;
                if fu * bw < joint || fv * bh < joint {
                    return scale(mortar, 0.9 + 0.2 * value_noise(u * 60.0, v * 60.0, seed));
                }
                let h = hash(col as i64, row as i64, seed);
                let tint = 0.75 + 0.35 * unit(h);
                scale(brick, tint * (0.9 + 0.15 * fbm(u * 25.0, v * 25.0, seed ^ 3, 2)))
            }
            Texture::Tiles { tile, grout, size, seed } => {
                let (cu, cv) = (floor(u / size), floor(v / size));
                let (fu, fv) = (u / size - cu, v / size - cv);
                let g = 0.04;
                if fu < g || fv < g {
                    return grout;
                }
                let h = hash(cu as i64, cv as i64, seed);
                scale(tile, 0.85 + 0.25 * unit(h))
            }
            Texture::Poster { cell, seed } => {
                let (cu, cv) = (floor(u / cell), floor(v / cell));
                let (fu, fv) = (u / cell - cu, v / cell - cv);
                let h = hash(cu as i64, cv as i64, seed);
                let background = palette(h);
                let (dx, dy) = (fu - 0.3 - 0.4 * unit(h.rotate_left(7)), fv - 0.3 - 0.4 * unit(h.rotate_left(13)));
                let radius = 0.1 + 0.2 * unit(h.rotate_left(21));
                if dx * dx + dy * dy < radius * radius {
                    palette(h.rotate_left(3) ^ 5)
                } else if (fv * 6.0).fract() < 0.2 && unit(h.rotate_left(17)) > 0.5 {
                    palette(h ^ 0x55)
                } else {
                    background
                }
            }
            Texture::Text { paper, ink, line, seed } => {
                let row = floor(v / line);
                let fv = v / line - row;
                if !(0.2..0.75).contains(&fv) {
                    return paper;
                }
                let glyph = line * 0.55;
                let col = floor(u / glyph);
                let h = hash(col as i64, row as i64, seed);
                let fu = u / glyph - col;
                let is_space = h.is_multiple_of(6);
                let stroke = (fu * 3.0).fract() < 0.45 || (fv - 0.47).abs() < 0.08;
                if !is_space && fu < 0.8 && stroke {
                    ink
                } else {
                    paper
                }
            }
            Texture::Plain { colour, grain, seed } => {
                scale(colour, 1.0 - grain + 2.0 * grain * fbm(u * 3.0, v * 3.0, seed, 2))
            }
            Texture::Checker { a, b, size } => {
                if (floor(u / size) as i64 + floor(v / size) as i64).rem_euclid(2) == 0 {
                    a
                } else {
                    b
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn textures_are_deterministic_and_in_range() {
        let textures = [
            Texture::Noise { a: [0.1; 3], b: [0.9; 3], scale: 0.3, seed: 1 },
            Texture::Wood { light: [0.7, 0.5, 0.3], dark: [0.3, 0.2, 0.1], ring: 0.05, seed: 2 },
            Texture::Brick { brick: [0.6, 0.25, 0.2], mortar: [0.7; 3], size: [0.25, 0.08], seed: 3 },
            Texture::Tiles { tile: [0.8; 3], grout: [0.3; 3], size: 0.3, seed: 4 },
            Texture::Poster { cell: 0.5, seed: 5 },
            Texture::Text { paper: [0.9; 3], ink: [0.1; 3], line: 0.04, seed: 6 },
            Texture::Plain { colour: [0.5; 3], grain: 0.02, seed: 7 },
            Texture::Checker { a: [0.0; 3], b: [1.0; 3], size: 0.1 },
        ];
        for t in textures {
            for i in 0..500 {
                let uv = Vector2::new(i as f64 * 0.0137 - 3.0, i as f64 * 0.0071 + 1.0);
                let c = t.albedo(uv);
                assert_eq!(c, t.albedo(uv));
                assert!(c.iter().all(|v| (0.0..=1.2).contains(v)), "{t:?} {c:?}");
            }
        }
    }
}

//! The demo's pictures: a panel per sampled frame (RGB | sparse input | our depth | ground
//! truth | error, with colour bars) and a top view of the trajectory (ground truth vs
//! estimate). Images are composited into an RGB buffer; text, bars and the trajectory chart
//! are drawn by plotters into the same buffer; png writes it.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

/// DejaVu Sans Mono (Bitstream Vera licence, assets/fonts/DejaVu-LICENSE.txt), embedded so
/// that labels render on machines without fonts.
const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSansMono.ttf");
const FAMILY: &str = "sans-serif";

fn ensure_font() -> Result<(), String> {
    static ONCE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    ONCE.get_or_init(|| {
        register_font(FAMILY, FontStyle::Normal, FONT).map_err(|_| "embedded font is invalid".to_owned())
    })
    .clone()
}

/// A packed RGB8 canvas.
pub struct Canvas {
    pub w: u32,
    pub h: u32,
    pub rgb: Vec<u8>,
}

impl Canvas {
    pub fn new(w: u32, h: u32) -> Self {
        Self { w, h, rgb: vec![255; (w * h * 3) as usize] }
    }

    /// Copies a packed RGB8 `iw`×`ih` image with its top-left corner at (x, y).
    pub fn blit(&mut self, x: u32, y: u32, iw: u32, ih: u32, img: &[u8]) {
        for row in 0..ih.min(self.h.saturating_sub(y)) {
            let cols = iw.min(self.w.saturating_sub(x)) as usize;
            let src = (row * iw) as usize * 3;
            let dst = (((y + row) * self.w + x) as usize) * 3;
            self.rgb[dst..dst + cols * 3].copy_from_slice(&img[src..src + cols * 3]);
        }
    }

    pub fn save(&self, path: &Path) -> Result<(), String> {
        dfinenet_sim::tum::write_rgb8(path, self.w, self.h, &self.rgb).map_err(|e| e.to_string())
    }
}

/// Turbo colour of `v` in 0..1.
fn turbo(v: f64) -> [u8; 3] {
    let c = colorous::TURBO.eval_continuous(v.clamp(0.0, 1.0));
    [c.r, c.g, c.b]
}

/// Depth (metres) → colours over `0..max_m`; missing (0) is black.
pub fn colorize(depth: &[f32], max_m: f32, dilate: bool, w: u32, h: u32) -> Vec<u8> {
    let mut out = vec![0u8; depth.len() * 3];
    let paint = |out: &mut Vec<u8>, i: usize, d: f32| {
        out[i * 3..i * 3 + 3].copy_from_slice(&turbo(f64::from(d / max_m)));
    };
    for (i, &d) in depth.iter().enumerate() {
        if !(d.is_finite() && d > 0.0) {
            continue;
        }
        if dilate {
            // sparse samples drawn as 3×3 dots so a 7 % pattern is visible at panel scale
            let (x, y) = ((i as u32 % w) as i64, (i as u32 / w) as i64);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (xx, yy) = (x + dx, y + dy);
                    if xx >= 0 && yy >= 0 && (xx as u32) < w && (yy as u32) < h {
                        paint(&mut out, (yy as u32 * w + xx as u32) as usize, d);
                    }
                }
            }
        } else {
            paint(&mut out, i, d);
        }
    }
    out
}

/// Halves an RGB8 image (2×2 box) to keep panels a sensible size.
pub fn half(img: &[u8], w: u32, h: u32) -> Vec<u8> {
    let (hw, hh) = (w / 2, h / 2);
    let mut out = vec![0u8; (hw * hh * 3) as usize];
    for y in 0..hh {
        for x in 0..hw {
            for c in 0..3 {
                let at = |xx: u32, yy: u32| u32::from(img[((yy * w + xx) * 3 + c) as usize]);
                let s = at(2 * x, 2 * y) + at(2 * x + 1, 2 * y) + at(2 * x, 2 * y + 1) + at(2 * x + 1, 2 * y + 1);
                out[((y * hw + x) * 3 + c) as usize] = ((s + 2) / 4) as u8;
            }
        }
    }
    out
}

/// One frame's panel.
pub struct PanelInput<'a> {
    pub title: String,
    pub w: u32,
    pub h: u32,
    pub rgb: &'a [u8],
    pub sparse: &'a [f32],
    pub ours: &'a [f32],
    pub gt: &'a [f32],
    pub rmse_mm: Option<f64>,
    /// Depth-boundary F1 of `ours` (design §7), when the ground truth has boundaries.
    pub edge_f1: Option<f64>,
}

pub fn panel(p: &PanelInput<'_>, path: &Path) -> Result<(), String> {
    ensure_font()?;
    let max_m = p.gt.iter().copied().filter(|d| d.is_finite()).fold(0.5f32, f32::max);
    let err: Vec<f32> =
        p.ours.iter().zip(p.gt).map(|(o, g)| if *g > 0.0 { (o - g).abs().max(1e-6) } else { 0.0 }).collect();
    let err_max = 1.0f32;
    let tiles = [
        ("RGB".to_owned(), p.rgb.to_vec()),
        ("sparse input".to_owned(), colorize(p.sparse, max_m, true, p.w, p.h)),
        (
            format!(
                "DFineNet{}{}",
                p.rmse_mm.map(|r| format!("  RMSE {r:.0} mm")).unwrap_or_default(),
                p.edge_f1.map(|f| format!("  edge F1 {f:.2}")).unwrap_or_default()
            ),
            colorize(p.ours, max_m, false, p.w, p.h),
        ),
        ("ground truth".to_owned(), colorize(p.gt, max_m, false, p.w, p.h)),
        ("|error|".to_owned(), colorize(&err, err_max, false, p.w, p.h)),
    ];
    let (tw, th) = (p.w / 2, p.h / 2);
    let (top, bar_h, gap) = (34u32, 56u32, 6u32);
    let mut canvas = Canvas::new(tiles.len() as u32 * (tw + gap) + gap, top + th + bar_h);
    for (i, (_, img)) in tiles.iter().enumerate() {
        canvas.blit(gap + i as u32 * (tw + gap), top, tw, th, &half(img, p.w, p.h));
    }
    let (cw, ch) = (canvas.w, canvas.h);
    {
        let root = BitMapBackend::with_buffer(&mut canvas.rgb, (cw, ch)).into_drawing_area();
        let font = (FAMILY, 15).into_font();
        root.draw(&Text::new(p.title.clone(), (gap as i32, 4), font.clone())).map_err(|e| e.to_string())?;
        for (i, (label, _)) in tiles.iter().enumerate() {
            let x = (gap + i as u32 * (tw + gap)) as i32;
            root.draw(&Text::new(label.clone(), (x, 18), (FAMILY, 13).into_font())).map_err(|e| e.to_string())?;
        }
        // colour bars: depth under the first four tiles, error under the last
        let y0 = (top + th + 8) as i32;
        let bar = |x0: i32, width: i32, max: f32, unit: &str| -> Result<(), String> {
            for x in 0..width {
                let [r, g, b] = turbo(f64::from(x) / f64::from(width - 1));
                root.draw(&Rectangle::new([(x0 + x, y0), (x0 + x + 1, y0 + 14)], RGBColor(r, g, b).filled()))
                    .map_err(|e| e.to_string())?;
            }
            for k in 0..=4 {
                let x = x0 + k * (width - 1) / 4;
                let label = format!("{:.1}", max * k as f32 / 4.0);
                // first label left-aligned, last right-aligned, so neighbouring bars' labels never touch
                let dx = match k {
                    0 => 0,
                    4 => -24,
                    _ => -10,
                };
                root.draw(&Text::new(label, (x + dx, y0 + 17), (FAMILY, 12).into_font())).map_err(|e| e.to_string())?;
            }
            root.draw(&Text::new(unit.to_owned(), (x0, y0 + 32), (FAMILY, 12).into_font())).map_err(|e| e.to_string())
        };
        bar(gap as i32 + (tw + gap) as i32, (3 * (tw + gap) - gap) as i32, max_m, "depth, m (black: missing)")?;
        bar(gap as i32 + 4 * (tw + gap) as i32, tw as i32, err_max, "|error|, m (clipped at 1 m)")?;
        root.present().map_err(|e| e.to_string())?;
    }
    canvas.save(path)
}

/// Top view (x right, z forward) of the ground truth and the estimate, both T_world←cam.
pub fn trajectory_plot(gt: &[(f64, f64)], est: &[(f64, f64)], title: &str, path: &Path) -> Result<(), String> {
    ensure_font()?;
    let (w, h) = (640u32, 560u32);
    let mut canvas = Canvas::new(w, h);
    {
        let root = BitMapBackend::with_buffer(&mut canvas.rgb, (w, h)).into_drawing_area();
        let all = gt.iter().chain(est);
        let (mut x0, mut x1, mut z0, mut z1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, z) in all {
            x0 = x0.min(x);
            x1 = x1.max(x);
            z0 = z0.min(z);
            z1 = z1.max(z);
        }
        let pad = 0.05 + 0.1 * (x1 - x0).max(z1 - z0);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FAMILY, 16).into_font())
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(52)
            .build_cartesian_2d((x0 - pad)..(x1 + pad), (z0 - pad)..(z1 + pad))
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("z (m)")
            .label_style((FAMILY, 12).into_font())
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(gt.iter().copied(), BLACK.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label("ground truth")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(2)));
        chart
            .draw_series(LineSeries::new(est.iter().copied(), RED.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label("DFineNet (aligned)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RED.stroke_width(2)));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((FAMILY, 12).into_font())
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    canvas.save(path)
}

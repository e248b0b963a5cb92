//! PNG reading and writing (the `png` crate): RGB8 colour images and 16-bit depth.

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;

use super::TumError;

fn image_err(path: &Path, e: impl std::fmt::Display) -> TumError {
    TumError::Image { path: path.to_path_buf(), message: e.to_string() }
}

fn encoder(
    path: &Path,
    w: u32,
    h: u32,
    colour: png::ColorType,
    depth: png::BitDepth,
) -> Result<png::Writer<BufWriter<File>>, TumError> {
    let file = File::create(path).map_err(|source| TumError::Io { path: path.to_path_buf(), source })?;
    let mut enc = png::Encoder::new(BufWriter::new(file), w, h);
    enc.set_color(colour);
    enc.set_depth(depth);
    // fast deflate: the simulator writes several PNGs per frame
    enc.set_compression(png::Compression::Fast);
    enc.write_header().map_err(|e| image_err(path, e))
}

/// Writes packed RGB8.
pub fn write_rgb8(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<(), TumError> {
    let mut writer = encoder(path, w, h, png::ColorType::Rgb, png::BitDepth::Eight)?;
    writer.write_image_data(rgb).map_err(|e| image_err(path, e))
}

/// Writes 8-bit greyscale (masks).
pub fn write_gray8(path: &Path, w: u32, h: u32, data: &[u8]) -> Result<(), TumError> {
    let mut writer = encoder(path, w, h, png::ColorType::Grayscale, png::BitDepth::Eight)?;
    writer.write_image_data(data).map_err(|e| image_err(path, e))
}

/// Writes 16-bit greyscale (depth).
pub fn write_gray16(path: &Path, w: u32, h: u32, data: &[u16]) -> Result<(), TumError> {
    let mut writer = encoder(path, w, h, png::ColorType::Grayscale, png::BitDepth::Sixteen)?;
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_be_bytes()).collect();
    writer.write_image_data(&bytes).map_err(|e| image_err(path, e))
}

/// A decoded image: `channels` interleaved samples per pixel, widened to u16.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// 1 (grey) or 3 (RGB).
    pub channels: usize,
    /// Bits per sample in the file (8 or 16).
    pub bit_depth: u8,
    /// Samples, row-major.
    pub samples: Vec<u16>,
}

/// Reads a PNG of any common kind (palette and grey+alpha expanded, alpha dropped).
pub fn read(path: &Path) -> Result<Image, TumError> {
    let file = File::open(path).map_err(|source| TumError::Io { path: path.to_path_buf(), source })?;
    let mut decoder = png::Decoder::new(BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(|e| image_err(path, e))?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or_else(|| image_err(path, "image too large"))?];
    let info = reader.next_frame(&mut buf).map_err(|e| image_err(path, e))?;
    let bytes = &buf[..info.buffer_size()];
    let (in_channels, keep) = match info.color_type {
        png::ColorType::Grayscale => (1, 1),
        png::ColorType::GrayscaleAlpha => (2, 1),
        png::ColorType::Rgb => (3, 3),
        png::ColorType::Rgba => (4, 3),
        png::ColorType::Indexed => return Err(image_err(path, "palette image was not expanded")),
    };
    let wide = info.bit_depth == png::BitDepth::Sixteen;
    let values: Vec<u16> = if wide {
        bytes.chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]])).collect()
    } else {
        bytes.iter().map(|&b| u16::from(b)).collect()
    };
    let samples = values.chunks_exact(in_channels).flat_map(|px| px[..keep].to_vec()).collect();
    Ok(Image { width: info.width, height: info.height, channels: keep, bit_depth: if wide { 16 } else { 8 }, samples })
}

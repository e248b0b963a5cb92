//! Image reading and writing: PNG (the `png` crate) for colour and 16-bit depth, and JPEG
//! colour images (the `zune-jpeg` crate), which recorded datasets and robot logs often hold.
//! The format is told by the file's first bytes, not its name.

use std::fs::File;
use std::io::BufWriter;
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

const JPEG_MAGIC: [u8; 3] = [0xFF, 0xD8, 0xFF];

/// Reads a PNG of any common kind (palette and grey+alpha expanded, alpha dropped) or an
/// 8-bit JPEG (grey or colour; CMYK and YCCK converted to RGB).
pub fn read(path: &Path) -> Result<Image, TumError> {
    let bytes = std::fs::read(path).map_err(|source| TumError::Io { path: path.to_path_buf(), source })?;
    if bytes.starts_with(&JPEG_MAGIC) {
        return read_jpeg(path, &bytes);
    }
    read_png(path, &bytes)
}

fn read_jpeg(path: &Path, bytes: &[u8]) -> Result<Image, TumError> {
    use zune_jpeg::zune_core::bytestream::ZCursor;
    use zune_jpeg::zune_core::colorspace::ColorSpace;
    use zune_jpeg::zune_core::options::DecoderOptions;

    let mut probe = zune_jpeg::JpegDecoder::new(ZCursor::new(bytes));
    probe.decode_headers().map_err(|e| image_err(path, e))?;
    let grey = probe.input_colorspace() == Some(ColorSpace::Luma);
    let out = if grey { ColorSpace::Luma } else { ColorSpace::RGB };
    let options = DecoderOptions::default().jpeg_set_out_colorspace(out);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), options);
    let pixels = decoder.decode().map_err(|e| image_err(path, e))?;
    let info = decoder.info().ok_or_else(|| image_err(path, "no JPEG header"))?;
    let channels = if grey { 1 } else { 3 };
    let (width, height) = (u32::from(info.width), u32::from(info.height));
    if pixels.len() != width as usize * height as usize * channels {
        return Err(image_err(path, format!("decoded {} bytes for {width}×{height}×{channels}", pixels.len())));
    }
    Ok(Image { width, height, channels, bit_depth: 8, samples: pixels.into_iter().map(u16::from).collect() })
}

fn read_png(path: &Path, bytes: &[u8]) -> Result<Image, TumError> {
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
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

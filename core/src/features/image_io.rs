//! Frame images: colour (JPEG or PNG, 8-bit RGB) and depth (16-bit greyscale PNG, in units of
//! `1 / depth_scale` metres — millimetres for ScanNet, `depth_scale = 1000`).

use std::path::Path;

use image::{DynamicImage, ImageBuffer, Luma, Rgb};

use crate::{Error, Result};

/// An 8-bit RGB image, row-major, 3 bytes per pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct ColorImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub data: Vec<u8>,
}

/// A depth image in metres, row-major; 0 marks a pixel without a measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` depths in metres.
    pub data: Vec<f32>,
}

impl DepthImage {
    /// The depth at pixel `(u, v)` (column, row).
    pub fn at(&self, u: u32, v: u32) -> f32 {
        self.data[(v * self.width + u) as usize]
    }
}

fn open(path: &Path) -> Result<DynamicImage> {
    image::ImageReader::open(path)
        .map_err(|e| Error::io(path, e))?
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?
        .decode()
        .map_err(|e| Error::format(path, format!("cannot decode the image: {e}")))
}

/// Reads a colour frame (any 8-bit colour or greyscale JPEG/PNG; alpha is dropped).
pub fn read_color(path: &Path) -> Result<ColorImage> {
    let img = open(path)?;
    let rgb = img.to_rgb8();
    Ok(ColorImage {
        width: rgb.width(),
        height: rgb.height(),
        data: rgb.into_raw(),
    })
}

/// The `(width, height)` of an image file, read from its header only.
pub fn image_size(path: &Path) -> Result<(u32, u32)> {
    image::image_dimensions(path)
        .map_err(|e| Error::format(path, format!("cannot read the image header: {e}")))
}

/// Reads a 16-bit greyscale depth PNG and divides by `depth_scale` (1000: millimetres).
/// Anything but a 16-bit single-channel image is refused: an 8-bit depth map has lost its
/// precision, and a colour image is the wrong file.
pub fn read_depth(path: &Path, depth_scale: f32) -> Result<DepthImage> {
    if !(depth_scale.is_finite() && depth_scale > 0.0) {
        return Err(Error::invalid(format!(
            "depth scale {depth_scale} (must be a positive number of units per metre)"
        )));
    }
    match open(path)? {
        DynamicImage::ImageLuma16(img) => Ok(DepthImage {
            width: img.width(),
            height: img.height(),
            data: img
                .into_raw()
                .into_iter()
                .map(|d| d as f32 / depth_scale)
                .collect(),
        }),
        other => Err(Error::format(
            path,
            format!(
                "depth frames must be 16-bit greyscale PNG, this one is {:?}",
                other.color()
            ),
        )),
    }
}

/// Writes a colour image (format from the extension: `.png`, `.jpg`/`.jpeg`).
pub fn write_color(path: &Path, img: &ColorImage) -> Result<()> {
    let buf: ImageBuffer<Rgb<u8>, Vec<u8>> =
        ImageBuffer::from_raw(img.width, img.height, img.data.clone()).ok_or_else(|| {
            Error::invalid(format!(
                "colour image {}×{} with {} bytes",
                img.width,
                img.height,
                img.data.len()
            ))
        })?;
    buf.save(path)
        .map_err(|e| Error::format(path, format!("cannot write the image: {e}")))
}

/// Writes a depth image as a 16-bit PNG of `round(depth · depth_scale)` (clamped to 0..65535).
pub fn write_depth(path: &Path, img: &DepthImage, depth_scale: f32) -> Result<()> {
    let raw: Vec<u16> = img
        .data
        .iter()
        .map(|&d| (d * depth_scale).round().clamp(0.0, 65535.0) as u16)
        .collect();
    let buf: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(img.width, img.height, raw)
        .ok_or_else(|| {
        Error::invalid(format!(
            "depth image {}×{} with {} values",
            img.width,
            img.height,
            img.data.len()
        ))
    })?;
    buf.save(path)
        .map_err(|e| Error::format(path, format!("cannot write the image: {e}")))
}

//! Grey images and the kernels that work on them: integral image, Bradley–Roth
//! adaptive threshold, connected components.
//!
//! Pixels are stored as `u16` at full 16-bit scale: 8-bit captures are widened
//! by ×257 on load, so one type serves both depths without losing precision.

pub mod box_filters;
mod components;
pub mod edges;
pub mod fill;
mod integral;
pub mod morphology;
mod threshold;

pub use components::{Components, label_components, largest_component};
pub use integral::IntegralImage;
pub use threshold::{BinaryImage, BradleyRoth, bradley_roth, bradley_roth_reference};

use crate::{FeatureError, Result};

/// Largest pixel value.
pub const FULL_SCALE: u16 = u16::MAX;

/// A grey image, row-major, `u16` at full 16-bit scale.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage {
    width: usize,
    height: usize,
    data: Vec<u16>,
}

impl GrayImage {
    /// Wraps row-major pixels; `data.len()` must be `width * height` and both
    /// sides non-zero.
    pub fn new(width: usize, height: usize, data: Vec<u16>) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(FeatureError::Image { width, height, problem: "image has no pixels".into() });
        }
        if width.checked_mul(height) != Some(data.len()) {
            return Err(FeatureError::Image {
                width,
                height,
                problem: format!("expected {} pixels, got {}", width.saturating_mul(height), data.len()),
            });
        }
        Ok(Self { width, height, data })
    }

    /// A black image.
    pub fn zeros(width: usize, height: usize) -> Result<Self> {
        Self::new(width, height, vec![0; width.saturating_mul(height)])
    }

    /// Widens 8-bit pixels to full scale (×257).
    pub fn from_u8(width: usize, height: usize, data: &[u8]) -> Result<Self> {
        Self::new(width, height, data.iter().map(|&p| u16::from(p) * 257).collect())
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// All pixels, row-major.
    pub fn data(&self) -> &[u16] {
        &self.data
    }

    /// All pixels, row-major, mutable.
    pub fn data_mut(&mut self) -> &mut [u16] {
        &mut self.data
    }

    /// Row `v`, or `None` past the bottom.
    pub fn row(&self, v: usize) -> Option<&[u16]> {
        let start = v.checked_mul(self.width)?;
        self.data.get(start..start + self.width)
    }

    /// Pixel at column `u`, row `v`, or `None` outside.
    pub fn get(&self, u: usize, v: usize) -> Option<u16> {
        if u >= self.width {
            return None;
        }
        self.data.get(v.checked_mul(self.width)? + u).copied()
    }

    /// The pixel buffer, row-major (to reuse it for another size).
    pub fn into_data(self) -> Vec<u16> {
        self.data
    }

    /// Narrows to 8 bits (rounding), for writing 8-bit files.
    pub fn to_u8(&self) -> Vec<u8> {
        self.data.iter().map(|&p| ((u32::from(p) + 128) / 257) as u8).collect()
    }
}

//! Image densities: an image's luminance stretched over the world rectangle.
//!
//! Conventions: the image's top row lies along `y1` (images are stored top-down, the world
//! is y-up); pixel `(u, v)` has its centre at `x0 + (u + 0.5) W / width`,
//! `y1 - (v + 0.5) H / height`; between pixel centres the luminance is bilinearly
//! interpolated and outside them it is clamped to the edge pixels.

use crate::error::{Error, Result};
use crate::world::World;
use glam::DVec2;
use std::path::Path;
use std::sync::Arc;

/// An image's luminance in [0, 1] (Rec. 709 weights on the decoded values), times `scale`,
/// mapped onto the world rectangle.
#[derive(Clone, Debug)]
pub struct ImageField {
    width: u32,
    height: u32,
    luminance: Arc<Vec<f32>>,
    max_luminance: f32,
    scale: f64,
    world: World,
    path: String,
}

impl PartialEq for ImageField {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.luminance, &other.luminance)
            && self.scale == other.scale
            && self.world == other.world
    }
}

impl ImageField {
    /// Reads any format the `image` crate decodes and converts it to luminance. `world` is
    /// the rectangle the image is stretched over (normally the simulation's world).
    pub fn open(path: impl AsRef<Path>, scale: f64, world: World) -> Result<ImageField> {
        let path_ref = path.as_ref();
        let shown = path_ref.display().to_string();
        let img = image::open(path_ref).map_err(|e| Error::Image {
            path: shown.clone(),
            reason: e.to_string(),
        })?;
        let luma = img.to_luma32f();
        let (width, height) = luma.dimensions();
        ImageField::from_luminance(width, height, luma.into_raw(), scale, world)
            .map(|f| f.with_path(shown))
    }

    /// An image field from raw luminance values (row-major, top row first).
    pub fn from_luminance(
        width: u32,
        height: u32,
        luminance: Vec<f32>,
        scale: f64,
        world: World,
    ) -> Result<ImageField> {
        if width == 0 || height == 0 || luminance.len() != width as usize * height as usize {
            return Err(Error::InvalidDensity(format!(
                "image of {width}x{height} pixels needs {} luminance values, got {}",
                width as usize * height as usize,
                luminance.len()
            )));
        }
        if let Some(bad) = luminance.iter().find(|v| !v.is_finite() || **v < 0.0) {
            return Err(Error::InvalidDensity(format!(
                "image luminance must be finite and >= 0, found {bad}"
            )));
        }
        world.validate()?;
        let max_luminance = luminance.iter().copied().fold(0.0f32, f32::max);
        Ok(ImageField {
            width,
            height,
            luminance: Arc::new(luminance),
            max_luminance,
            scale,
            world,
            path: String::from("<memory>"),
        })
    }

    fn with_path(mut self, path: String) -> ImageField {
        self.path = path;
        self
    }

    /// The multiplier applied to luminance.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Pixel dimensions.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The path it was read from, or `<memory>`.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The luminance values, row-major, top row first.
    pub fn luminance(&self) -> &[f32] {
        &self.luminance
    }

    /// The world rectangle the image covers.
    pub fn world(&self) -> World {
        self.world
    }

    /// The largest luminance value.
    pub fn max_luminance(&self) -> f32 {
        self.max_luminance
    }

    /// `scale * luminance` at `q` (m), bilinear between pixel centres, in f64.
    pub fn sample(&self, q: DVec2) -> f64 {
        let w = self.world;
        let u = (q.x - w.x0) / w.width() * self.width as f64 - 0.5;
        let v = (w.y1 - q.y) / w.height() * self.height as f64 - 0.5;
        let u = u.clamp(0.0, (self.width - 1) as f64);
        let v = v.clamp(0.0, (self.height - 1) as f64);
        let (u0, v0) = (u.floor(), v.floor());
        let (fu, fv) = (u - u0, v - v0);
        let (u0, v0) = (u0 as u32, v0 as u32);
        let u1 = (u0 + 1).min(self.width - 1);
        let v1 = (v0 + 1).min(self.height - 1);
        let at = |x: u32, y: u32| self.luminance[(y * self.width + x) as usize] as f64;
        let top = at(u0, v0) * (1.0 - fu) + at(u1, v0) * fu;
        let bottom = at(u0, v1) * (1.0 - fu) + at(u1, v1) * fu;
        self.scale * (top * (1.0 - fv) + bottom * fv)
    }
}

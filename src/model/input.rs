//! Images to the network's input: resized by the config's input scale,
//! RGB / 255 normalised with ImageNet's mean and std, zero-padded at the
//! right and bottom to a common size that is a multiple of 32 (ROPE-SPEC
//! section 1; torchvision's GeneralizedRCNNTransform).

use image::{imageops::FilterType, RgbImage};

use crate::error::{shape_err, Result};
use crate::gpu::Gpu;
use crate::tensor::Tensor;

const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
const STD: [f32; 3] = [0.229, 0.224, 0.225];

/// A batch ready for the backbone.
pub struct NetworkInput {
    /// [N, 3, H, W], H and W multiples of 32.
    pub pixels: Tensor,
    /// Each image's (width, height) in network pixels, before padding.
    pub sizes: Vec<(usize, usize)>,
    /// Network pixels per original pixel.
    pub scale: f64,
}

/// The image at `scale` (a triangle filter, which averages when shrinking).
pub fn rescale(image: &RgbImage, scale: f64) -> RgbImage {
    if scale == 1.0 {
        return image.clone();
    }
    let w = ((image.width() as f64 * scale).round() as u32).max(1);
    let h = ((image.height() as f64 * scale).round() as u32).max(1);
    image::imageops::resize(image, w, h, FilterType::Triangle)
}

/// Uploads `images` (any sizes) as one batch at `scale`.
pub fn prepare(gpu: &Gpu, images: &[&RgbImage], scale: f64) -> Result<NetworkInput> {
    if images.is_empty() || !(scale > 0.0 && scale.is_finite()) {
        return shape_err(
            "network_input",
            format!("{} images at scale {scale}", images.len()),
        );
    }
    let scaled: Vec<RgbImage> = images.iter().map(|im| rescale(im, scale)).collect();
    let sizes: Vec<(usize, usize)> = scaled
        .iter()
        .map(|im| (im.width() as usize, im.height() as usize))
        .collect();
    let pad = |v: usize| v.div_ceil(32) * 32;
    let w = pad(sizes.iter().map(|s| s.0).max().unwrap_or(0));
    let h = pad(sizes.iter().map(|s| s.1).max().unwrap_or(0));
    let mut data = vec![0.0f32; images.len() * 3 * h * w];
    for (im, out) in scaled.iter().zip(data.chunks_exact_mut(3 * h * w)) {
        for (x, y, p) in im.enumerate_pixels() {
            for c in 0..3 {
                let v = (p.0[c] as f32 / 255.0 - MEAN[c]) / STD[c];
                out[(c * h + y as usize) * w + x as usize] = v;
            }
        }
    }
    Ok(NetworkInput {
        pixels: Tensor::from_f32(gpu, &data, &[images.len(), 3, h, w])?,
        sizes,
        scale,
    })
}

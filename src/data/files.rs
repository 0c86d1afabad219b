//! File helpers shared by the readers and writers: every error names the
//! file, and every write goes to a temporary file first so that a crash never
//! leaves a half-written file under the final name.

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use image::{GrayImage, ImageFormat, RgbImage};
use serde::de::DeserializeOwned;
use serde::Serialize;

use super::error::{DataError, Result};

/// Reads a whole file.
pub fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    fs::read(path).map_err(|e| DataError::io(path, e))
}

/// Reads and parses a JSON file.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = read_bytes(path)?;
    serde_json::from_slice(&bytes).map_err(|e| DataError::json(path, e))
}

/// Writes `path` through `path.tmp` and a rename.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<fs::File>) -> std::io::Result<()>,
) -> Result<()> {
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
    }
    let tmp = temp_path(path);
    let written = fs::File::create(&tmp).and_then(|file| {
        let mut out = BufWriter::new(file);
        write(&mut out)?;
        out.flush()
    });
    written.and_then(|()| fs::rename(&tmp, path)).map_err(|e| {
        let _ = fs::remove_file(&tmp);
        DataError::io(path, e)
    })
}

/// Writes a value as pretty JSON.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    write_atomic(path, |out| {
        serde_json::to_writer_pretty(&mut *out, value).map_err(std::io::Error::other)?;
        out.write_all(b"\n")
    })
}

fn temp_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Decodes a colour image (gray and RGBA files are converted to RGB).
pub fn load_rgb(path: &Path) -> Result<RgbImage> {
    Ok(load_image(path)?.into_rgb8())
}

/// Decodes a single-channel image (a BOP mask).
pub fn load_gray(path: &Path) -> Result<GrayImage> {
    Ok(load_image(path)?.into_luma8())
}

fn load_image(path: &Path) -> Result<image::DynamicImage> {
    let bytes = read_bytes(path)?;
    let format = ImageFormat::from_path(path)
        .or_else(|_| image::guess_format(&bytes))
        .map_err(|e| DataError::image(path, e))?;
    image::load_from_memory_with_format(&bytes, format).map_err(|e| DataError::image(path, e))
}

/// Encodes an image in the format its extension names (png or jpg).
pub fn save_image<P, C>(path: &Path, image: &image::ImageBuffer<P, C>) -> Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    let format = ImageFormat::from_path(path).map_err(|e| DataError::image(path, e))?;
    let mut encoded = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut encoded), format)
        .map_err(|e| DataError::image(path, e))?;
    write_atomic(path, |out| out.write_all(&encoded))
}

//! Tests of the data module; fixtures live in `src/data/fixtures`.

mod augment;
mod bop;
mod builtin;
mod crop;
mod fuzz;
mod loader;
mod mesh;
mod targets;

use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn fixture(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("src/data/fixtures")
        .join(relative)
}

/// A fresh, empty folder for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join("rope-gpu-data-tests")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// An image with texture everywhere, so that copies and warps show.
fn noisy_image(width: u32, height: u32, seed: u64) -> RgbImage {
    let mut rng = rng(seed);
    RgbImage::from_fn(width, height, |_, _| {
        Rgb([rng.gen_range(1..=255), rng.gen(), rng.gen()])
    })
}

/// Copies a fixture folder so that a test may damage it.
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let target = to.join(path.file_name().unwrap());
        if path.is_dir() {
            copy_dir(&path, &target);
        } else {
            std::fs::copy(&path, &target).unwrap();
        }
    }
}

/// Asserts that an error's message names the file and says `what`.
fn assert_names(err: crate::data::DataError, file: &Path, what: &str) {
    let message = err.to_string();
    assert!(
        message.contains(&file.display().to_string()),
        "{message:?} does not name {}",
        file.display()
    );
    assert!(
        message.to_lowercase().contains(&what.to_lowercase()),
        "{message:?} does not say {what:?}"
    );
}

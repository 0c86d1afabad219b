//! Random and mutated bytes into the PLY and JSON readers: errors, never panics.

use rand::Rng;

use super::{copy_dir, fixture, rng, scratch};
use crate::data::bop::{BopDataset, Filter};
use crate::data::mesh::parse_ply;

fn mutate(bytes: &[u8], rng: &mut impl Rng) -> Vec<u8> {
    let mut out = bytes.to_vec();
    for _ in 0..rng.gen_range(1..8) {
        match rng.gen_range(0..3) {
            0 if !out.is_empty() => {
                let i = rng.gen_range(0..out.len());
                out[i] = rng.gen();
            }
            1 => out.truncate(rng.gen_range(0..=out.len())),
            _ => {
                let i = rng.gen_range(0..=out.len());
                out.insert(i, b"0123456789 -.\n"[rng.gen_range(0..14)]);
            }
        }
    }
    out
}

#[test]
fn ply_reader_never_panics() {
    let seeds = [
        std::fs::read(fixture("ply/cube_ascii.ply")).unwrap(),
        std::fs::read(fixture("ply/cube_binary.ply")).unwrap(),
    ];
    let mut rng = rng(7);
    for i in 0..3000 {
        let bytes = match i % 3 {
            0 => (0..rng.gen_range(0..400)).map(|_| rng.gen()).collect(),
            _ => mutate(&seeds[i % 2], &mut rng),
        };
        let _ = parse_ply(&bytes, "fuzz.ply".as_ref());
    }
}

#[test]
fn json_readers_never_panic() {
    let root = scratch("fuzz-json");
    copy_dir(&fixture("bop_mini"), &root);
    let files = [
        "test/000001/scene_gt.json",
        "test/000001/scene_gt_info.json",
        "test/000001/scene_camera.json",
        "models/models_info.json",
    ];
    let originals: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(root.join(f)).unwrap())
        .collect();
    let mut rng = rng(8);
    for i in 0..400 {
        let which = i % files.len();
        let bytes = if i % 5 == 0 {
            (0..rng.gen_range(0..64)).map(|_| rng.gen()).collect()
        } else {
            mutate(&originals[which], &mut rng)
        };
        std::fs::write(root.join(files[which]), bytes).unwrap();
        if let Ok(dataset) = BopDataset::open(&root) {
            let _ = dataset.split(
                "test",
                &Filter {
                    visib_fract: Some(0.5..=1.0),
                    ..Filter::default()
                },
            );
        }
        std::fs::write(root.join(files[which]), &originals[which]).unwrap();
    }
}

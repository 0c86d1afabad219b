//! BOP toolkit results CSV: `scene_id,im_id,obj_id,score,R,t,time`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use thiserror::Error;

use super::atomic::write_atomically;
use crate::geometry::Pose;

/// The header line the BOP toolkit expects.
pub const BOP_CSV_HEADER: &str = "scene_id,im_id,obj_id,score,R,t,time";

/// Why a results CSV could not be written or read.
#[derive(Debug, Error)]
pub enum BopCsvError {
    /// Reading or writing the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The first line is not the BOP header.
    #[error("{path}: first line is {found:?}, expected the header {BOP_CSV_HEADER:?}")]
    Header {
        /// The file.
        path: PathBuf,
        /// What the first line held.
        found: String,
    },
    /// A data line is malformed.
    #[error("{path}:{line}: {reason}")]
    Line {
        /// The file.
        path: PathBuf,
        /// One-based line number.
        line: usize,
        /// What is wrong with it.
        reason: String,
    },
}

/// One pose estimate, as one CSV row.
#[derive(Clone, Debug, PartialEq)]
pub struct BopResult {
    /// Scene id (for LINEMOD's test split, the object's folder).
    pub scene_id: u32,
    /// Image id within the scene.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// Confidence; higher is better.
    pub score: f64,
    /// Estimated model-to-camera pose, mm.
    pub pose: Pose,
    /// Seconds spent on the image, or -1 if unknown.
    pub time_s: f64,
}

/// The CSV text: header, then one row per result. Floats print in Rust's shortest
/// round-trip form, so reading back gives the same numbers.
pub fn to_bop_csv(results: &[BopResult]) -> String {
    let mut out = format!("{BOP_CSV_HEADER}\n");
    for r in results {
        let (rotation, translation) = r.pose.to_bop();
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{}",
            r.scene_id,
            r.im_id,
            r.obj_id,
            r.score,
            join(&rotation),
            join(&translation),
            r.time_s
        );
    }
    out
}

/// Parses CSV text; `source` names the file in errors. Blank lines are skipped.
pub fn parse_bop_csv(text: &str, source: &Path) -> Result<Vec<BopResult>, BopCsvError> {
    let mut lines = text.lines().enumerate();
    let header = lines.next().map_or("", |(_, l)| l.trim());
    if header != BOP_CSV_HEADER {
        return Err(BopCsvError::Header {
            path: source.to_path_buf(),
            found: header.to_string(),
        });
    }
    lines
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(index, l)| {
            parse_row(l.trim()).map_err(|reason| BopCsvError::Line {
                path: source.to_path_buf(),
                line: index + 1,
                reason,
            })
        })
        .collect()
}

/// Writes the CSV atomically (temporary file, then rename).
pub fn write_bop_csv(path: &Path, results: &[BopResult]) -> Result<(), BopCsvError> {
    write_atomically(path, to_bop_csv(results).as_bytes()).map_err(|e| BopCsvError::Io {
        path: path.to_path_buf(),
        source: e,
    })
}

/// Reads a CSV written by [`write_bop_csv`] or by any BOP method.
pub fn read_bop_csv(path: &Path) -> Result<Vec<BopResult>, BopCsvError> {
    let text = std::fs::read_to_string(path).map_err(|e| BopCsvError::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    parse_bop_csv(&text, path)
}

fn join(values: &[f64]) -> String {
    values
        .iter()
        .map(f64::to_string)
        .collect::<Vec<_>>()
        .join(" ")
}

fn parse_row(line: &str) -> Result<BopResult, String> {
    let fields: Vec<&str> = line.split(',').collect();
    let [scene_id, im_id, obj_id, score, rotation, translation, time] = fields[..] else {
        return Err(format!("{} fields, expected 7", fields.len()));
    };
    let id = |name: &str, v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| format!("{name} {v:?} is not an id"))
    };
    let number = |name: &str, v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("{name} {v:?} is not a number"))
    };
    let rotation: [f64; 9] = floats(rotation).ok_or("R needs 9 numbers")?;
    let translation: [f64; 3] = floats(translation).ok_or("t needs 3 numbers")?;
    Ok(BopResult {
        scene_id: id("scene_id", scene_id)?,
        im_id: id("im_id", im_id)?,
        obj_id: id("obj_id", obj_id)?,
        score: number("score", score)?,
        pose: Pose::from_bop(&rotation, &translation),
        time_s: number("time", time)?,
    })
}

/// Exactly `N` space-separated numbers.
fn floats<const N: usize>(field: &str) -> Option<[f64; N]> {
    let values: Vec<f64> = field
        .split_whitespace()
        .map(str::parse)
        .collect::<Result<_, _>>()
        .ok()?;
    values.try_into().ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn sample() -> Vec<BopResult> {
        let pose = Pose::from_rotation_vector(
            &Vector3::new(0.1, -2.0, 0.7),
            Vector3::new(-12.5, 33.0, 801.25),
        );
        vec![
            BopResult {
                scene_id: 2,
                im_id: 1234,
                obj_id: 8,
                score: 0.987654321,
                pose,
                time_s: 0.0421,
            },
            BopResult {
                scene_id: 48,
                im_id: 0,
                obj_id: 21,
                score: 1.0,
                pose: Pose::identity(),
                time_s: -1.0,
            },
        ]
    }

    #[test]
    fn file_round_trip_is_exact() {
        let dir = std::env::temp_dir().join(format!("rope-bop-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("rope_lmo-test.csv");
        write_bop_csv(&path, &sample()).unwrap();
        assert_eq!(read_bop_csv(&path).unwrap(), sample());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn rows_look_like_the_toolkit_writes_them() {
        let text = to_bop_csv(&sample()[1..]);
        assert_eq!(
            text,
            "scene_id,im_id,obj_id,score,R,t,time\n48,0,21,1,1 0 0 0 1 0 0 0 1,0 0 0,-1\n"
        );
    }

    #[test]
    fn malformed_files_are_reported_with_file_and_line() {
        let path = Path::new("results.csv");
        let err = parse_bop_csv("scene_id,im_id\n", path).unwrap_err();
        assert!(err.to_string().starts_with("results.csv: first line is"));
        let text = format!("{BOP_CSV_HEADER}\n\n1,2,3,0.5,1 0 0 0 1 0 0 0,0 0 1,-1\n");
        let err = parse_bop_csv(&text, path).unwrap_err();
        assert_eq!(err.to_string(), "results.csv:3: R needs 9 numbers");
        let text = format!("{BOP_CSV_HEADER}\n1,x,3,0.5,1 0 0 0 1 0 0 0 1,0 0 1,-1\n");
        let err = parse_bop_csv(&text, path).unwrap_err();
        assert_eq!(err.to_string(), "results.csv:2: im_id \"x\" is not an id");
        assert!(read_bop_csv(Path::new("/nonexistent/r.csv")).is_err());
        assert_eq!(
            parse_bop_csv(&format!("{BOP_CSV_HEADER}\n"), path).unwrap(),
            vec![]
        );
    }
}

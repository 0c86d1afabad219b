//! Object diameters and symmetries from BOP's `models_info.json`, and the datasets' names.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use thiserror::Error;

/// LINEMOD's object ids and names (3 and 7 are not evaluated).
pub const LINEMOD_OBJECTS: [(u32, &str); 13] = [
    (1, "ape"),
    (2, "benchvise"),
    (4, "camera"),
    (5, "can"),
    (6, "cat"),
    (8, "driller"),
    (9, "duck"),
    (10, "eggbox"),
    (11, "glue"),
    (12, "holepuncher"),
    (13, "iron"),
    (14, "lamp"),
    (15, "phone"),
];

/// Objects that ROPE evaluates with ADD-S on LINEMOD and LM-O: eggbox, glue.
pub const LINEMOD_SYMMETRIC: [u32; 2] = [10, 11];

/// Objects evaluated with ADD-S on YCB-V (BOP ids).
pub const YCBV_SYMMETRIC: [u32; 8] = [1, 13, 14, 16, 18, 19, 20, 21];

/// Why `models_info.json` could not be read.
#[derive(Debug, Error)]
pub enum ModelsInfoError {
    /// The file could not be read.
    #[error("{path}: cannot read models info: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a models-info JSON object.
    #[error("{path}: not a BOP models_info.json: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: serde_json::Error,
    },
    /// A key is not a decimal object id.
    #[error("{path}: key {key:?} is not an object id")]
    BadKey {
        /// The file.
        path: PathBuf,
        /// The offending key.
        key: String,
    },
}

pub use crate::data::bop::{ContinuousSymmetry, ModelInfo};

/// Parses the text of a `models_info.json`; `source` names it in errors.
pub fn parse_models_info(
    json: &str,
    source: &Path,
) -> Result<BTreeMap<u32, ModelInfo>, ModelsInfoError> {
    let raw: BTreeMap<String, ModelInfo> =
        serde_json::from_str(json).map_err(|e| ModelsInfoError::Json {
            path: source.to_path_buf(),
            source: e,
        })?;
    raw.into_iter()
        .map(|(key, info)| match key.parse() {
            Ok(id) => Ok((id, info)),
            Err(_) => Err(ModelsInfoError::BadKey {
                path: source.to_path_buf(),
                key,
            }),
        })
        .collect()
}

/// Reads and parses a `models_info.json`.
pub fn load_models_info(path: &Path) -> Result<BTreeMap<u32, ModelInfo>, ModelsInfoError> {
    let text = std::fs::read_to_string(path).map_err(|e| ModelsInfoError::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    parse_models_info(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = r#"{
        "1": {"diameter": 102.1, "min_x": -37.9, "size_x": 75.9},
        "10": {"diameter": 164.6, "symmetries_discrete": [[-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]},
        "11": {"diameter": 175.9, "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}
    }"#;

    #[test]
    fn reads_diameters_and_symmetries() {
        let info = parse_models_info(SAMPLE, Path::new("models_info.json")).unwrap();
        assert_eq!(info.len(), 3);
        assert_eq!(info[&1].diameter, 102.1);
        assert!(!info[&1].is_symmetric());
        assert!(info[&10].is_symmetric() && info[&11].is_symmetric());
        let symmetric: Vec<u32> = info
            .iter()
            .filter(|(_, i)| i.is_symmetric())
            .map(|(id, _)| *id)
            .collect();
        assert_eq!(symmetric, LINEMOD_SYMMETRIC);
    }

    #[test]
    fn errors_name_the_file() {
        let err = parse_models_info(
            "{\"x\": {\"diameter\": 1}}",
            Path::new("a/models_info.json"),
        )
        .unwrap_err();
        assert_eq!(
            err.to_string(),
            "a/models_info.json: key \"x\" is not an object id"
        );
        let err = parse_models_info("[", Path::new("b.json")).unwrap_err();
        assert!(err
            .to_string()
            .starts_with("b.json: not a BOP models_info.json"));
        let err = load_models_info(Path::new("/nonexistent/models_info.json")).unwrap_err();
        assert!(err
            .to_string()
            .starts_with("/nonexistent/models_info.json: cannot read"));
    }
}

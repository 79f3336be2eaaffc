//! OpenCV's left chessboard set (`tests/data/opencv_calib`): OpenCV 4.6's frozen
//! `findChessboardCorners` + `cornerSubPix` corners of 13 images (702 corners, 9 × 6 inner
//! corners of unit squares), as a calibration input with OpenCV's 5-parameter model
//! (`calibrateCamera` flags 0). Shared by the tests (module `left_set`) and
//! `benches/figueroa.rs` (included with `#[path]`).

use boresight::calib::{
    CalibrationInput, CalibrationOptions, ImageObservations, ModelFamily, ObjectPoint, Observation,
    PointStatus,
};

/// A file of `tests/data/opencv_calib`, parsed as JSON.
pub fn left_json(name: &str) -> serde_json::Value {
    let path = format!(
        "{}/tests/data/opencv_calib/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The 702 corners with image σ `sigma_px`, the board (label `9·row + col` at
/// `(col, row, 0)`), 640 × 480, `ModelFamily::OpenCv(5)`, default options.
pub fn left_set_input(sigma_px: f64) -> CalibrationInput {
    let corners = left_json("left_corners.json");
    let images = corners["images"]
        .as_array()
        .expect("images")
        .iter()
        .map(|im| ImageObservations {
            name: im["name"].as_str().expect("name").to_string(),
            observations: im["corners"]
                .as_array()
                .expect("corners")
                .iter()
                .enumerate()
                .map(|(k, c)| Observation {
                    label: k as u64,
                    x_px: c[0].as_f64().expect("x"),
                    y_px: c[1].as_f64().expect("y"),
                    sigma_px,
                })
                .collect(),
        })
        .collect();
    let object_points = (0..54u64)
        .map(|k| ObjectPoint {
            label: k,
            xyz: [(k % 9) as f64, (k / 9) as f64, 0.0],
            status: PointStatus::Fixed,
        })
        .collect();
    CalibrationInput {
        model: ModelFamily::OpenCv(5),
        width_px: corners["meta"]["width"].as_u64().expect("width") as u32,
        height_px: corners["meta"]["height"].as_u64().expect("height") as u32,
        images,
        object_points,
        options: CalibrationOptions::default(),
    }
}

//! COLMAP `cameras.txt`: one camera per line, `CAMERA_ID MODEL WIDTH HEIGHT PARAMS…`, `#`
//! comments. COLMAP puts the centre of the top-left pixel at (0.5, 0.5), so
//! cx_opencv = cx_colmap − 0.5 (and cy likewise) on reading, + 0.5 on writing.
//!
//! | COLMAP model | parameters | boresight lens |
//! | --- | --- | --- |
//! | `SIMPLE_PINHOLE` | f, cx, cy | pinhole, fx = fy = f |
//! | `PINHOLE` | fx, fy, cx, cy | pinhole |
//! | `SIMPLE_RADIAL` | f, cx, cy, k | OpenCV 4: k1 = k |
//! | `RADIAL` | f, cx, cy, k1, k2 | OpenCV 4: k1, k2 |
//! | `OPENCV` | fx, fy, cx, cy, k1, k2, p1, p2 | OpenCV 4 |
//! | `FULL_OPENCV` | fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6 | OpenCV 8 |
//! | `OPENCV_FISHEYE` | fx, fy, cx, cy, k1, k2, k3, k4 | Kannala–Brandt |
//! | `SIMPLE_RADIAL_FISHEYE` | f, cx, cy, k | Kannala–Brandt, k1 = k |
//! | `RADIAL_FISHEYE` | f, cx, cy, k1, k2 | Kannala–Brandt, k1, k2 |
//!
//! Writing picks `PINHOLE`, `OPENCV` (4 coefficients, or 5 with k3 = 0), `FULL_OPENCV`
//! (otherwise, when s1..τy are zero) or `OPENCV_FISHEYE`.

use super::{
    check_lossy, dropped_dist, join_f64, kb_lens, model_label, opencv_lens, CameraFile,
    CameraFileError, CameraFormat, WriteOptions, WrittenCamera,
};
use crate::camera::{AnyLens, Camera};
use std::fmt::Write as _;

const MODELS: &str = "SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV, OPENCV_FISHEYE, SIMPLE_RADIAL_FISHEYE, RADIAL_FISHEYE";

pub(crate) fn read(text: &str, file: &str) -> Result<Vec<CameraFile>, CameraFileError> {
    let mut out: Vec<CameraFile> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.trim_start_matches('\u{feff}');
        if content.trim().is_empty() || content.trim_start().starts_with('#') {
            continue;
        }
        // Tokens with their 1-based character columns.
        let mut tokens: Vec<(usize, &str)> = Vec::new();
        let mut start = None;
        for (k, (b, ch)) in content.char_indices().enumerate() {
            if ch.is_whitespace() {
                if let Some((s, sc)) = start.take() {
                    tokens.push((sc, &content[s..b]));
                }
            } else if start.is_none() {
                start = Some((b, k + 1));
            }
        }
        if let Some((s, sc)) = start {
            tokens.push((sc, &content[s..]));
        }
        let end_col = content.chars().count() + 1;
        let syntax = |col: usize, expected: &str, found: String| CameraFileError::Syntax {
            file: file.to_string(),
            line,
            column: col,
            expected: expected.to_string(),
            found,
        };
        let tok = |k: usize, expected: &str| -> Result<(usize, &str), CameraFileError> {
            tokens
                .get(k)
                .copied()
                .ok_or_else(|| syntax(end_col, expected, "end of line".into()))
        };
        let (c, t) = tok(0, "a camera id")?;
        let id: u32 = t
            .parse()
            .map_err(|_| syntax(c, "a camera id (a non-negative integer)", format!("`{t}`")))?;
        let (mc, model) = tok(1, "a camera model name")?;
        let (c, t) = tok(2, "the image width")?;
        let width: u32 = t.parse().map_err(|_| {
            syntax(
                c,
                "the image width (a non-negative integer)",
                format!("`{t}`"),
            )
        })?;
        let (c, t) = tok(3, "the image height")?;
        let height: u32 = t.parse().map_err(|_| {
            syntax(
                c,
                "the image height (a non-negative integer)",
                format!("`{t}`"),
            )
        })?;
        let n = match model {
            "SIMPLE_PINHOLE" => 3,
            "PINHOLE" => 4,
            "SIMPLE_RADIAL" | "SIMPLE_RADIAL_FISHEYE" => 4,
            "RADIAL" | "RADIAL_FISHEYE" => 5,
            "OPENCV" | "OPENCV_FISHEYE" => 8,
            "FULL_OPENCV" => 12,
            _ => {
                return Err(CameraFileError::UnsupportedModel {
                    file: format!("{file}:{line}:{mc}"),
                    model: model.to_string(),
                    supported: MODELS.into(),
                })
            }
        };
        let mut p = Vec::with_capacity(n);
        for k in 0..n {
            let (c, t) = tok(4 + k, &format!("{n} parameters for {model}"))?;
            let v: f64 = t
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| syntax(c, "a finite number", format!("`{t}`")))?;
            p.push(v);
        }
        if let Some((c, t)) = tokens.get(4 + n) {
            return Err(syntax(
                *c,
                &format!("the end of the line after {n} parameters for {model}"),
                format!("`{t}`"),
            ));
        }
        let lens = match model {
            "SIMPLE_PINHOLE" => opencv_lens(p[0], p[0], p[1] - 0.5, p[2] - 0.5, Vec::new()),
            "PINHOLE" => opencv_lens(p[0], p[1], p[2] - 0.5, p[3] - 0.5, Vec::new()),
            "SIMPLE_RADIAL" => opencv_lens(
                p[0],
                p[0],
                p[1] - 0.5,
                p[2] - 0.5,
                vec![p[3], 0.0, 0.0, 0.0],
            ),
            "RADIAL" => opencv_lens(
                p[0],
                p[0],
                p[1] - 0.5,
                p[2] - 0.5,
                vec![p[3], p[4], 0.0, 0.0],
            ),
            "OPENCV" => opencv_lens(p[0], p[1], p[2] - 0.5, p[3] - 0.5, p[4..8].to_vec()),
            "FULL_OPENCV" => opencv_lens(p[0], p[1], p[2] - 0.5, p[3] - 0.5, p[4..12].to_vec()),
            "OPENCV_FISHEYE" => {
                kb_lens(p[0], p[1], p[2] - 0.5, p[3] - 0.5, [p[4], p[5], p[6], p[7]])
            }
            "SIMPLE_RADIAL_FISHEYE" => {
                kb_lens(p[0], p[0], p[1] - 0.5, p[2] - 0.5, [p[3], 0.0, 0.0, 0.0])
            }
            // RADIAL_FISHEYE: the only model left after the match on `n` above.
            _ => kb_lens(p[0], p[0], p[1] - 0.5, p[2] - 0.5, [p[3], p[4], 0.0, 0.0]),
        };
        if out.iter().any(|c| c.id == Some(id)) {
            return Err(syntax(1, "each camera id once", format!("id {id} again")));
        }
        out.push(CameraFile {
            camera: Camera {
                lens,
                width_px: width,
                height_px: height,
            },
            cam_from_ref_rt: None,
            id: Some(id),
            lost: Vec::new(),
        });
    }
    if out.is_empty() {
        return Err(CameraFileError::NoCamera {
            file: file.to_string(),
        });
    }
    Ok(out)
}

fn line_for(
    cam: &Camera,
    id: u32,
    opts: &WriteOptions,
) -> Result<(String, Vec<String>), CameraFileError> {
    let (model, params, lost): (&str, Vec<f64>, Vec<String>) = match &cam.lens {
        AnyLens::Pinhole(p) => (
            "PINHOLE",
            vec![p.fx, p.fy, p.cx + 0.5, p.cy + 0.5],
            Vec::new(),
        ),
        AnyLens::OpenCv(o) => {
            let d = |i: usize| o.dist.get(i).copied().unwrap_or(0.0);
            let opencv = o.dist.len() <= 4 || (o.dist.len() == 5 && d(4) == 0.0);
            let (model, keep) = if opencv {
                ("OPENCV", 4)
            } else {
                ("FULL_OPENCV", 8)
            };
            let lost = check_lossy(
                &model_label(&cam.lens),
                &format!("COLMAP {model}"),
                dropped_dist(&o.dist, keep),
                opts.allow_lossy,
            )?;
            let mut p = vec![o.fx, o.fy, o.cx + 0.5, o.cy + 0.5];
            p.extend((0..keep).map(d));
            (model, p, lost)
        }
        AnyLens::KannalaBrandt(k) => {
            let mut p = vec![k.fx, k.fy, k.cx + 0.5, k.cy + 0.5];
            p.extend(k.k);
            ("OPENCV_FISHEYE", p, Vec::new())
        }
        AnyLens::BrownFraser(_) => {
            return Err(CameraFileError::Unrepresentable {
                model: model_label(&cam.lens),
                format: CameraFormat::Colmap,
                why: "COLMAP has no photogrammetric (Brown–Fraser) model; write JSON to keep it"
                    .into(),
            })
        }
    };
    Ok((
        format!(
            "{id} {model} {} {} {}\n",
            cam.width_px,
            cam.height_px,
            join_f64(&params, " ")
        ),
        lost,
    ))
}

pub(crate) fn write(
    cams: &[CameraFile],
    opts: &WriteOptions,
) -> Result<WrittenCamera, CameraFileError> {
    let mut s = String::from(
        "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n",
    );
    let _ = writeln!(s, "# Number of cameras: {}", cams.len());
    let mut lost = Vec::new();
    for (i, c) in cams.iter().enumerate() {
        let id = c.id.unwrap_or(u32::try_from(i + 1).unwrap_or(u32::MAX));
        let (line, l) = line_for(&c.camera, id, opts)?;
        s.push_str(&line);
        lost.extend(l);
    }
    Ok(WrittenCamera { text: s, lost })
}

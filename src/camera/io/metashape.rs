//! Agisoft Metashape / PhotoScan calibration XML (`<calibration>`).
//!
//! Metashape's frame model (manual, Appendix C), with x = X/Z, y = Y/Z, r² = x² + y²:
//! x' = x(1 + K1r² + K2r⁴ + K3r⁶ + K4r⁸) + P1(r² + 2x²) + 2P2xy,
//! y' = y(1 + …) + P2(r² + 2y²) + 2P1xy,
//! u = w/2 + cx + x'(f + B1) + y'B2, v = h/2 + cy + y'f,
//! with the pixel origin at the *corner* of the top-left pixel and cx, cy offsets from the
//! image centre. In OpenCV's terms: fx = f + B1, fy = f, skew = B2,
//! cx_opencv = w/2 + cx − 0.5, cy_opencv = h/2 + cy − 0.5, OpenCV p1 = Metashape P2,
//! OpenCV p2 = Metashape P1, k1..k3 unchanged. Metashape's K4 (an r⁸ term) and B2 (skew) have
//! no place in boresight's OpenCV model: a file with either non-zero is refused unless
//! `allow_lossy`. Older PhotoScan files carry absolute `fx`, `fy`, `cx`, `cy` (same pixel
//! origin) and `skew`; they are read too. Only `projection` `frame` is supported.

use super::{
    check_lossy, dropped_dist, fmt_f64, model_label, opencv_lens, CameraFile, CameraFileError,
    CameraFormat, ReadOptions, WriteOptions, WrittenCamera,
};
use crate::camera::{AnyLens, Camera};

/// The numbers of a Metashape calibration as written in the file (Metashape's conventions).
#[derive(Debug, Clone, Default, PartialEq)]
struct Calib {
    width: u32,
    height: u32,
    f: f64,
    cx: f64,
    cy: f64,
    b1: f64,
    b2: f64,
    k: [f64; 4],
    p1: f64,
    p2: f64,
}

pub(crate) fn read(
    text: &str,
    file: &str,
    opts: &ReadOptions,
) -> Result<CameraFile, CameraFileError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| {
        let pos = e.pos();
        CameraFileError::Syntax {
            file: file.to_string(),
            line: pos.row as usize,
            column: pos.col as usize,
            expected: "well-formed XML".into(),
            found: e.to_string(),
        }
    })?;
    let root = doc.root_element();
    // A Metashape project's sensor holds <calibration> inside; accept a bare one or the first.
    let calib = if root.tag_name().name() == "calibration" {
        Some(root)
    } else {
        root.descendants()
            .find(|n| n.is_element() && n.tag_name().name() == "calibration")
    };
    let Some(calib) = calib else {
        let pos = doc.text_pos_at(root.range().start);
        return Err(CameraFileError::Syntax {
            file: file.to_string(),
            line: pos.row as usize,
            column: pos.col as usize,
            expected: "a <calibration> element".into(),
            found: format!("<{}>", root.tag_name().name()),
        });
    };
    let child = |name: &str| {
        calib
            .children()
            .find(|n| n.is_element() && n.tag_name().name().eq_ignore_ascii_case(name))
    };
    let text_of = |n: roxmltree::Node<'_, '_>| n.text().unwrap_or("").trim().to_string();
    let line_of = |n: roxmltree::Node<'_, '_>| doc.text_pos_at(n.range().start).row as usize;
    let bad = |n: roxmltree::Node<'_, '_>, key: &str, expected: &str| CameraFileError::BadValue {
        file: file.to_string(),
        line: Some(line_of(n)),
        key: key.to_string(),
        expected: expected.to_string(),
        found: format!("`{}`", text_of(n)),
    };
    let num = |name: &str, required: bool| -> Result<Option<f64>, CameraFileError> {
        match child(name) {
            None if required => Err(CameraFileError::MissingKey {
                file: file.to_string(),
                key: format!("<{name}>"),
                expected: "a number".into(),
            }),
            None => Ok(None),
            Some(n) => match super::tree::parse_f64(&text_of(n)) {
                Some(v) if v.is_finite() => Ok(Some(v)),
                _ => Err(bad(n, &format!("<{name}>"), "a finite number")),
            },
        }
    };
    let int = |name: &str| -> Result<u32, CameraFileError> {
        let n = child(name).ok_or_else(|| CameraFileError::MissingKey {
            file: file.to_string(),
            key: format!("<{name}>"),
            expected: "the image size in pixels".into(),
        })?;
        text_of(n)
            .parse::<u32>()
            .map_err(|_| bad(n, &format!("<{name}>"), "a non-negative integer"))
    };
    if let Some(p) = child("projection") {
        let proj = text_of(p);
        if proj != "frame" {
            return Err(CameraFileError::UnsupportedModel {
                file: file.to_string(),
                model: format!("projection {proj}"),
                supported: "projection frame".into(),
            });
        }
    }
    let width = int("width")?;
    let height = int("height")?;
    let z = |name: &str| num(name, false).map(|v| v.unwrap_or(0.0));
    let (w2, h2) = (f64::from(width) / 2.0, f64::from(height) / 2.0);
    let c = if child("f").is_some() {
        Calib {
            width,
            height,
            f: num("f", true)?.unwrap_or(0.0),
            cx: z("cx")?,
            cy: z("cy")?,
            b1: z("b1")?,
            b2: z("b2")?,
            k: [z("k1")?, z("k2")?, z("k3")?, z("k4")?],
            p1: z("p1")?,
            p2: z("p2")?,
        }
    } else if child("fx").is_some() {
        // Old PhotoScan: absolute fx, fy, cx, cy (origin at the pixel corner) and skew.
        let fx = num("fx", true)?.unwrap_or(0.0);
        let fy = num("fy", true)?.unwrap_or(0.0);
        Calib {
            width,
            height,
            f: fy,
            cx: num("cx", true)?.unwrap_or(0.0) - w2,
            cy: num("cy", true)?.unwrap_or(0.0) - h2,
            b1: fx - fy,
            b2: z("skew")?,
            k: [z("k1")?, z("k2")?, z("k3")?, z("k4")?],
            p1: z("p1")?,
            p2: z("p2")?,
        }
    } else {
        return Err(CameraFileError::MissingKey {
            file: file.to_string(),
            key: "<f>".into(),
            expected: "the focal length in pixels (or <fx>/<fy> in old PhotoScan files)".into(),
        });
    };
    let mut lost = Vec::new();
    if c.k[3] != 0.0 {
        lost.push(format!("K4 = {}", c.k[3]));
    }
    if c.b2 != 0.0 {
        lost.push(format!("B2 (skew) = {}", c.b2));
    }
    let lost = check_lossy(
        "Metashape frame calibration",
        "boresight's OpenCV model",
        lost,
        opts.allow_lossy,
    )?;
    let fx = c.f + c.b1;
    let fy = c.f;
    let cx = w2 + c.cx - 0.5;
    let cy = h2 + c.cy - 0.5;
    let dist = vec![c.k[0], c.k[1], c.p2, c.p1, c.k[2]];
    Ok(CameraFile {
        camera: Camera {
            lens: opencv_lens(fx, fy, cx, cy, dist),
            width_px: width,
            height_px: height,
        },
        cam_from_ref_rt: None,
        id: None,
        lost,
    })
}

pub(crate) fn write(
    camera: &Camera,
    opts: &WriteOptions,
) -> Result<WrittenCamera, CameraFileError> {
    let (fx, fy, cx, cy, dist, lost) = match &camera.lens {
        AnyLens::Pinhole(p) => (p.fx, p.fy, p.cx, p.cy, vec![0.0; 5], Vec::new()),
        AnyLens::OpenCv(o) => {
            let lost = check_lossy(
                &model_label(&camera.lens),
                "Metashape frame calibration",
                dropped_dist(&o.dist, 5),
                opts.allow_lossy,
            )?;
            let d: Vec<f64> = (0..5)
                .map(|i| o.dist.get(i).copied().unwrap_or(0.0))
                .collect();
            (o.fx, o.fy, o.cx, o.cy, d, lost)
        }
        AnyLens::KannalaBrandt(_) | AnyLens::BrownFraser(_) => {
            return Err(CameraFileError::Unrepresentable {
                model: model_label(&camera.lens),
                format: CameraFormat::Metashape,
                why: "only Metashape's frame projection is written; write JSON to keep it".into(),
            })
        }
    };
    let (w2, h2) = (
        f64::from(camera.width_px) / 2.0,
        f64::from(camera.height_px) / 2.0,
    );
    let fields = [
        ("f", fy),
        ("cx", cx + 0.5 - w2),
        ("cy", cy + 0.5 - h2),
        ("b1", fx - fy),
        ("b2", 0.0),
        ("k1", dist[0]),
        ("k2", dist[1]),
        ("k3", dist[4]),
        ("k4", 0.0),
        ("p1", dist[3]),
        ("p2", dist[2]),
    ];
    let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<calibration>\n");
    s.push_str("  <projection>frame</projection>\n");
    s.push_str(&format!(
        "  <width>{}</width>\n  <height>{}</height>\n",
        camera.width_px, camera.height_px
    ));
    for (k, v) in fields {
        s.push_str(&format!("  <{k}>{}</{k}>\n", fmt_f64(v)));
    }
    s.push_str("</calibration>\n");
    Ok(WrittenCamera { text: s, lost })
}

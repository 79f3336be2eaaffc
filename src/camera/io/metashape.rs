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
//! `allow_lossy`.
//!
//! `projection` `fisheye` (Metashape's equidistant fisheye, same appendix): the normalised
//! point is first bent, x ← x·atan(r)/r, y ← y·atan(r)/r, then distorted and mapped to pixels
//! as above. With P1 = P2 = B2 = 0 that is exactly OpenCV's fisheye (Kannala–Brandt) model with
//! k1..k4 = K1..K4, fx = f + B1, fy = f; non-zero P1, P2 or B2 are refused unless
//! `allow_lossy`. (Written from the manual's formula; no file written by Metashape was at hand
//! to check it against, unlike the frame model.)
//!
//! A Metashape project's `doc.xml` (or any XML holding `<calibration>` elements) is read
//! too: the `adjusted` calibration if there is one, else the first; there the size is
//! `<resolution width=… height=…/>` and the projection the `type` attribute.
//!
//! Older PhotoScan / Agisoft Lens files carry absolute `fx`, `fy`, `cx`, `cy` (same pixel
//! origin) and `skew`. Agisoft Lens' manual (0.4.0, as quoted on the Agisoft forum, topic
//! 6437) writes their distortion with P2 multiplying (r² + 2x²), i.e. OpenCV's own order, so
//! their P1, P2 are taken as OpenCV's p1, p2 without the swap.

use super::{
    check_lossy, dropped_dist, fmt_f64, kb_lens, model_label, opencv_lens, CameraFile,
    CameraFileError, CameraFormat, ReadOptions, WriteOptions, WrittenCamera,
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
    fisheye: bool,
}

pub(crate) fn read(
    text: &str,
    file: &str,
    opts: &ReadOptions,
) -> Result<CameraFile, CameraFileError> {
    let doc = super::parse_xml(text, file)?;
    let root = doc.root_element();
    // A Metashape project's sensor holds <calibration> inside; accept a bare one or the first.
    let calib = if root.tag_name().name() == "calibration" {
        Some(root)
    } else {
        // In a project's `doc.xml` a sensor may hold an `initial` and an `adjusted`
        // calibration: prefer the adjusted one.
        let all: Vec<_> = root
            .descendants()
            .filter(|n| n.is_element() && n.tag_name().name() == "calibration")
            .collect();
        all.iter()
            .find(|n| n.attribute("class") == Some("adjusted"))
            .or_else(|| all.first())
            .copied()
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
    // `<projection>` in exported files, the `type` attribute in project files.
    let projection = child("projection")
        .map(text_of)
        .or_else(|| calib.attribute("type").map(str::to_string));
    let fisheye = match projection.as_deref() {
        None | Some("frame") => false,
        Some("fisheye") => true,
        Some(proj) => {
            return Err(CameraFileError::UnsupportedModel {
                file: file.to_string(),
                model: format!("projection {proj}"),
                supported: "projection frame, fisheye".into(),
            })
        }
    };
    // `<width>`/`<height>` in exported files, `<resolution width= height=/>` in project files.
    let resolution = child("resolution");
    let (width, height) = match (resolution, child("width")) {
        (Some(r), None) => {
            let attr = |name: &str| -> Result<u32, CameraFileError> {
                r.attribute(name)
                    .and_then(|t| t.trim().parse::<u32>().ok())
                    .ok_or_else(|| CameraFileError::BadValue {
                        file: file.to_string(),
                        line: Some(line_of(r)),
                        key: format!("<resolution {name}=…>"),
                        expected: "a non-negative integer".into(),
                        found: format!("{:?}", r.attribute(name)),
                    })
            };
            (attr("width")?, attr("height")?)
        }
        _ => (int("width")?, int("height")?),
    };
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
            fisheye,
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
            // Agisoft Lens order = OpenCV's: store swapped so that the common code below
            // (OpenCV p1 = P2) gives OpenCV p1 = the file's P1.
            p1: z("p2")?,
            p2: z("p1")?,
            fisheye,
        }
    } else {
        return Err(CameraFileError::MissingKey {
            file: file.to_string(),
            key: "<f>".into(),
            expected: "the focal length in pixels (or <fx>/<fy> in old PhotoScan files)".into(),
        });
    };
    let mut lost = Vec::new();
    if c.k[3] != 0.0 && !c.fisheye {
        lost.push(format!("K4 = {}", c.k[3]));
    }
    if c.b2 != 0.0 {
        lost.push(format!("B2 (skew) = {}", c.b2));
    }
    if c.fisheye {
        for (name, v) in [("P1", c.p1), ("P2", c.p2)] {
            if v != 0.0 {
                lost.push(format!("{name} = {v}"));
            }
        }
    }
    let (from, to) = if c.fisheye {
        (
            "Metashape fisheye calibration",
            "boresight's Kannala–Brandt model",
        )
    } else {
        ("Metashape frame calibration", "boresight's OpenCV model")
    };
    let lost = check_lossy(from, to, lost, opts.allow_lossy)?;
    let fx = c.f + c.b1;
    let fy = c.f;
    let cx = w2 + c.cx - 0.5;
    let cy = h2 + c.cy - 0.5;
    let lens = if c.fisheye {
        kb_lens(fx, fy, cx, cy, c.k)
    } else {
        opencv_lens(fx, fy, cx, cy, vec![c.k[0], c.k[1], c.p2, c.p1, c.k[2]])
    };
    Ok(CameraFile {
        camera: Camera {
            lens,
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
    let mut projection = "frame";
    let mut k4 = 0.0;
    let (fx, fy, cx, cy, dist, lost) = match &camera.lens {
        AnyLens::Pinhole(p) => (p.fx, p.fy, p.cx, p.cy, vec![0.0; 5], Vec::new()),
        AnyLens::KannalaBrandt(k) => {
            projection = "fisheye";
            k4 = k.k[3];
            // [k1, k2, p1, p2, k3] with no tangential terms.
            (k.fx, k.fy, k.cx, k.cy, vec![k.k[0], k.k[1], 0.0, 0.0, k.k[2]], Vec::new())
        }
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
        AnyLens::BrownFraser(_) => {
            return Err(CameraFileError::Unrepresentable {
                model: model_label(&camera.lens),
                format: CameraFormat::Metashape,
                why: "Metashape's model applies distortion to ideal coordinates, Brown–Fraser corrects measured ones; write JSON to keep it".into(),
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
        ("k4", k4),
        ("p1", dist[3]),
        ("p2", dist[2]),
    ];
    let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<calibration>\n");
    s.push_str(&format!("  <projection>{projection}</projection>\n"));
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

//! OpenCV `cv::FileStorage` YAML and XML, and ROS `camera_info` YAML.
//!
//! Keys (matched without regard to case, `_` or `-`, so `Camera_Matrix`, `camera_matrix` and
//! `cameraMatrix` are the same): `camera_matrix` (3×3, `!!opencv-matrix` with rows, cols, dt,
//! data; or ROS's `{rows, cols, data}`; or a plain list of 9), `distortion_coefficients`
//! (likewise; absent or empty: pinhole), `image_width`, `image_height`, and optionally
//! `distortion_model` as ROS writes it: `plumb_bob` and `rational_polynomial` are OpenCV's
//! radial-tangential model, `equidistant` (also `fisheye`, `kannala_brandt`) the fisheye
//! model k1..k4. Without `distortion_model` the number of coefficients picks the OpenCV
//! model (4, 5, 8, 12 or 14). Pixel origin: OpenCV's, so no conversion.

use super::tree::{Node, Value};
use super::{
    check_lossy, join_f64, kb_lens, model_label, opencv_lens, yaml, CameraFile, CameraFileError,
    CameraFormat, ReadOptions, WriteOptions, WrittenCamera,
};
use crate::camera::{AnyLens, Camera};

const K_KEYS: &[&str] = &["camera_matrix", "K", "intrinsic_matrix", "intrinsics"];
const D_KEYS: &[&str] = &[
    "distortion_coefficients",
    "dist_coeffs",
    "distortion",
    "D",
    "distortion_coeffs",
];
const W_KEYS: &[&str] = &["image_width", "width"];
const H_KEYS: &[&str] = &["image_height", "height"];

pub(crate) fn read_yaml(
    text: &str,
    file: &str,
    opts: &ReadOptions,
) -> Result<CameraFile, CameraFileError> {
    let root = yaml::parse(text, file)?;
    from_tree(&root, file, opts)
}

pub(crate) fn read_xml(
    text: &str,
    file: &str,
    opts: &ReadOptions,
) -> Result<CameraFile, CameraFileError> {
    let doc = super::parse_xml(text, file)?;
    let root = doc.root_element();
    if root.tag_name().name() != "opencv_storage" {
        let pos = doc.text_pos_at(root.range().start);
        return Err(CameraFileError::Syntax {
            file: file.to_string(),
            line: pos.row as usize,
            column: pos.col as usize,
            expected: "the root element <opencv_storage>".into(),
            found: format!("<{}>", root.tag_name().name()),
        });
    }
    let tree = xml_node(&doc, root, 0);
    from_tree(&tree, file, opts)
}

/// Converts an XML element into the shared tree. Matrices (`type_id="opencv-matrix"`) get
/// their `data` text split into a sequence; other leaf elements are scalars.
fn xml_node(doc: &roxmltree::Document<'_>, el: roxmltree::Node<'_, '_>, depth: usize) -> Node {
    let pos = doc.text_pos_at(el.range().start);
    let (line, col) = (pos.row as usize, pos.col as usize);
    let children: Vec<_> = el.children().filter(roxmltree::Node::is_element).collect();
    let is_matrix = el
        .attribute("type_id")
        .is_some_and(|t| t.starts_with("opencv-matrix") || t.starts_with("opencv-nd-matrix"));
    let mut node = if children.is_empty() || depth > 32 {
        let text: String = el
            .children()
            .filter(roxmltree::Node::is_text)
            .filter_map(|t| t.text())
            .collect();
        let t = text.trim();
        let quoted = t.len() >= 2 && t.starts_with('"') && t.ends_with('"');
        let t = if quoted { &t[1..t.len() - 1] } else { t };
        Node::new(
            Value::Scalar {
                text: t.to_string(),
                quoted,
            },
            line,
            col,
        )
    } else {
        let entries = children
            .iter()
            .map(|c| {
                let mut n = xml_node(doc, *c, depth + 1);
                if is_matrix && c.tag_name().name() == "data" {
                    if let Value::Scalar { text, .. } = &n.value {
                        let items = text
                            .split_whitespace()
                            .map(|t| {
                                Node::new(
                                    Value::Scalar {
                                        text: t.to_string(),
                                        quoted: false,
                                    },
                                    n.line,
                                    n.col,
                                )
                            })
                            .collect();
                        n.value = Value::Seq(items);
                    }
                }
                (c.tag_name().name().to_string(), n)
            })
            .collect();
        Node::new(Value::Map(entries), line, col)
    };
    if is_matrix {
        node.tag = Some("opencv-matrix".into());
    }
    node
}

/// Reads a matrix: `{rows, cols, dt?, data}` or a plain list. Returns (rows, cols, data).
fn matrix(node: &Node, file: &str, key: &str) -> Result<(usize, usize, Vec<f64>), CameraFileError> {
    match &node.value {
        Value::Seq(_) => {
            let data = node.as_f64_list(file, key)?;
            Ok((1, data.len(), data))
        }
        Value::Map(_) => {
            let need = |k: &str| {
                node.get(&[k])
                    .map(|(_, n)| n)
                    .ok_or_else(|| CameraFileError::MissingKey {
                        file: file.to_string(),
                        key: format!("{key}.{k}"),
                        expected: "an OpenCV matrix has rows, cols and data".into(),
                    })
            };
            let rows = need("rows")?.as_u32(file, &format!("{key}.rows"))? as usize;
            let cols = need("cols")?.as_u32(file, &format!("{key}.cols"))? as usize;
            let data_node = need("data")?;
            let data = match &data_node.value {
                // `data: []` or an empty XML element.
                Value::Scalar { text, .. } if text.trim().is_empty() => Vec::new(),
                Value::Null => Vec::new(),
                _ => data_node.as_f64_list(file, &format!("{key}.data"))?,
            };
            if rows.checked_mul(cols) != Some(data.len()) {
                return Err(CameraFileError::BadValue {
                    file: file.to_string(),
                    line: Some(data_node.line),
                    key: format!("{key}.data"),
                    expected: format!("rows × cols = {rows} × {cols} numbers"),
                    found: format!("{} numbers", data.len()),
                });
            }
            Ok((rows, cols, data))
        }
        _ => Err(CameraFileError::BadValue {
            file: file.to_string(),
            line: Some(node.line),
            key: key.to_string(),
            expected: "an OpenCV matrix (rows, cols, data) or a list of numbers".into(),
            found: node.describe(),
        }),
    }
}

fn required<'a>(
    root: &'a Node,
    keys: &[&str],
    file: &str,
    expected: &str,
) -> Result<(String, &'a Node), CameraFileError> {
    root.get(keys)
        .map(|(k, n)| (k.to_string(), n))
        .ok_or_else(|| CameraFileError::MissingKey {
            file: file.to_string(),
            key: keys[0].to_string(),
            expected: expected.to_string(),
        })
}

fn from_tree(root: &Node, file: &str, opts: &ReadOptions) -> Result<CameraFile, CameraFileError> {
    if !matches!(root.value, Value::Map(_)) {
        return Err(CameraFileError::BadValue {
            file: file.to_string(),
            line: Some(root.line),
            key: "(document)".into(),
            expected: "a mapping of keys".into(),
            found: root.describe(),
        });
    }
    let (kkey, knode) = required(root, K_KEYS, file, "the 3×3 camera matrix")?;
    let (_, _, k) = matrix(knode, file, &kkey)?;
    let bad_k = |expected: &str, found: String| CameraFileError::BadValue {
        file: file.to_string(),
        line: Some(knode.line),
        key: kkey.clone(),
        expected: expected.to_string(),
        found,
    };
    if k.len() != 9 {
        return Err(bad_k(
            "a 3×3 matrix (9 numbers)",
            format!("{} numbers", k.len()),
        ));
    }
    if k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 {
        return Err(bad_k(
            "a camera matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]]",
            format!(
                "last rows [{}, {}, {}], [{}, {}, {}]",
                k[3], k[4], k[5], k[6], k[7], k[8]
            ),
        ));
    }
    let mut lost = Vec::new();
    if k[1] != 0.0 {
        lost = check_lossy(
            "a camera matrix with skew",
            "boresight's OpenCV model (no skew)",
            vec![format!("skew K[0][1] = {}", k[1])],
            opts.allow_lossy,
        )?;
    }
    let (fx, cx, fy, cy) = (k[0], k[2], k[4], k[5]);
    let (wkey, wnode) = required(root, W_KEYS, file, "the image width in pixels")?;
    let (hkey, hnode) = required(root, H_KEYS, file, "the image height in pixels")?;
    let width_px = wnode.as_u32(file, &wkey)?;
    let height_px = hnode.as_u32(file, &hkey)?;

    let (dist, dline, dkey) = match root.get(D_KEYS) {
        None => (Vec::new(), None, D_KEYS[0].to_string()),
        Some((key, n)) => {
            let (_, _, d) = match &n.value {
                Value::Null => (0, 0, Vec::new()),
                _ => matrix(n, file, key)?,
            };
            (d, Some(n.line), key.to_string())
        }
    };
    let model = match root.get(&["distortion_model"]) {
        None => None,
        Some((key, n)) => Some((n.as_str(file, key)?.to_ascii_lowercase(), n.line)),
    };
    let bad_count = |expected: &str| CameraFileError::BadValue {
        file: file.to_string(),
        line: dline,
        key: dkey.clone(),
        expected: expected.to_string(),
        found: format!("{} coefficients", dist.len()),
    };
    let lens = match model.as_ref().map(|(m, l)| (m.as_str(), *l)) {
        Some(("equidistant" | "fisheye" | "kannala_brandt" | "kannala-brandt", _)) => {
            let [k1, k2, k3, k4] = dist[..] else {
                return Err(bad_count("4 fisheye coefficients k1..k4"));
            };
            kb_lens(fx, fy, cx, cy, [k1, k2, k3, k4])
        }
        Some(("plumb_bob" | "rational_polynomial" | "radtan" | "opencv", _)) | None => {
            match dist.len() {
                // Zero coefficients (absent or empty): pinhole.
                0 => opencv_lens(fx, fy, cx, cy, Vec::new()),
                4 | 5 | 8 | 12 | 14 => opencv_lens(fx, fy, cx, cy, dist.clone()),
                _ => return Err(bad_count("0, 4, 5, 8, 12 or 14 OpenCV coefficients")),
            }
        }
        Some((other, _)) => {
            return Err(CameraFileError::UnsupportedModel {
                file: file.to_string(),
                model: other.to_string(),
                supported: "distortion_model plumb_bob, rational_polynomial, equidistant".into(),
            });
        }
    };
    Ok(CameraFile {
        camera: Camera {
            lens,
            width_px,
            height_px,
        },
        cam_from_ref_rt: None,
        id: None,
        lost,
    })
}

/// (fx, fy, cx, cy, coefficients, distortion_model to write).
type OpenCvParts = (f64, f64, f64, f64, Vec<f64>, Option<&'static str>);

fn parts(camera: &Camera, format: CameraFormat) -> Result<OpenCvParts, CameraFileError> {
    match &camera.lens {
        AnyLens::Pinhole(p) => Ok((p.fx, p.fy, p.cx, p.cy, Vec::new(), None)),
        AnyLens::OpenCv(o) => Ok((o.fx, o.fy, o.cx, o.cy, o.dist.clone(), None)),
        AnyLens::KannalaBrandt(k) => {
            Ok((k.fx, k.fy, k.cx, k.cy, k.k.to_vec(), Some("equidistant")))
        }
        AnyLens::BrownFraser(_) => Err(CameraFileError::Unrepresentable {
            model: model_label(&camera.lens),
            format,
            why: "OpenCV files hold OpenCV-convention pixel models only; write JSON to keep it"
                .into(),
        }),
    }
}

pub(crate) fn write_yaml(
    camera: &Camera,
    _opts: &WriteOptions,
) -> Result<WrittenCamera, CameraFileError> {
    let (fx, fy, cx, cy, dist, model) = parts(camera, CameraFormat::OpenCvYaml)?;
    let mut s = String::from("%YAML:1.0\n---\n");
    s.push_str("# written by boresight; pixel origin: centre of the top-left pixel at (0, 0)\n");
    s.push_str(&format!(
        "image_width: {}\nimage_height: {}\n",
        camera.width_px, camera.height_px
    ));
    let mat = |name: &str, rows: usize, cols: usize, data: &[f64]| {
        format!(
            "{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {} ]\n",
            join_f64(data, ", ")
        )
    };
    s.push_str(&mat(
        "camera_matrix",
        3,
        3,
        &[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
    ));
    if let Some(m) = model {
        s.push_str(&format!("distortion_model: {m}\n"));
    }
    if !dist.is_empty() {
        s.push_str(&mat("distortion_coefficients", 1, dist.len(), &dist));
    }
    Ok(WrittenCamera {
        text: s,
        lost: Vec::new(),
    })
}

pub(crate) fn write_xml(
    camera: &Camera,
    _opts: &WriteOptions,
) -> Result<WrittenCamera, CameraFileError> {
    let (fx, fy, cx, cy, dist, model) = parts(camera, CameraFormat::OpenCvXml)?;
    let mut s = String::from("<?xml version=\"1.0\"?>\n<opencv_storage>\n");
    s.push_str(
        "<!-- written by boresight; pixel origin: centre of the top-left pixel at (0, 0) -->\n",
    );
    s.push_str(&format!(
        "<image_width>{}</image_width>\n<image_height>{}</image_height>\n",
        camera.width_px, camera.height_px
    ));
    let mat = |name: &str, rows: usize, cols: usize, data: &[f64]| {
        format!(
            "<{name} type_id=\"opencv-matrix\">\n  <rows>{rows}</rows>\n  <cols>{cols}</cols>\n  <dt>d</dt>\n  <data>\n    {}</data></{name}>\n",
            join_f64(data, " ")
        )
    };
    s.push_str(&mat(
        "camera_matrix",
        3,
        3,
        &[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
    ));
    if let Some(m) = model {
        s.push_str(&format!("<distortion_model>{m}</distortion_model>\n"));
    }
    if !dist.is_empty() {
        s.push_str(&mat("distortion_coefficients", 1, dist.len(), &dist));
    }
    s.push_str("</opencv_storage>\n");
    Ok(WrittenCamera {
        text: s,
        lost: Vec::new(),
    })
}

//! mrcal `.cameramodel`: a Python dict literal with `lensmodel`, `intrinsics`
//! (fx, fy, cx, cy, then the distortion in OpenCV's order), `imagersize` [w, h], and the
//! extrinsics `rt_cam_ref` (mrcal ≥ 2.5) or `extrinsics` (the same rt, older files). Other
//! keys (`valid_intrinsics_region`, `icam_intrinsics`, the base-85 `optimization_inputs`, …)
//! are parsed and ignored. Legacy key names (`distortion_model`, `lens_model`) and the
//! `DISTORTION_` model prefix are accepted, as mrcal itself does.
//!
//! Models: `LENSMODEL_PINHOLE`, `LENSMODEL_OPENCV4`, `_OPENCV5`, `_OPENCV8`, `_OPENCV12`.
//! mrcal's pixel origin is OpenCV's (centre of the top-left pixel at (0, 0)): no conversion.

use super::tree::{Node, Value};
use super::{
    check_lossy, dropped_dist, join_f64, model_label, opencv_lens, pylit, CameraFile,
    CameraFileError, CameraFormat, WriteOptions, WrittenCamera,
};
use crate::camera::{AnyLens, Camera};

const SUPPORTED: &str = "LENSMODEL_PINHOLE, LENSMODEL_OPENCV4, LENSMODEL_OPENCV5, LENSMODEL_OPENCV8, LENSMODEL_OPENCV12";

pub(crate) fn read(text: &str, file: &str) -> Result<CameraFile, CameraFileError> {
    let root = pylit::parse(text, file)?;
    if !matches!(root.value, Value::Map(_)) {
        return Err(CameraFileError::BadValue {
            file: file.to_string(),
            line: Some(root.line),
            key: "(file)".into(),
            expected: "a Python dict { 'lensmodel': …, 'intrinsics': …, … }".into(),
            found: root.describe(),
        });
    }
    let missing = |key: &str, expected: &str| CameraFileError::MissingKey {
        file: file.to_string(),
        key: key.to_string(),
        expected: expected.to_string(),
    };
    // Exact key names, as mrcal matches them (not normalised).
    let get = |keys: &[&str]| -> Option<(&str, &Node)> {
        let Value::Map(entries) = &root.value else {
            return None;
        };
        keys.iter()
            .find_map(|k| entries.iter().find(|(e, _)| e == k))
            .map(|(k, n)| (k.as_str(), n))
    };
    let (mkey, mnode) = get(&["lensmodel", "distortion_model", "lens_model"])
        .ok_or_else(|| missing("lensmodel", "the lens model, e.g. 'LENSMODEL_OPENCV8'"))?;
    let model = mnode.as_str(file, mkey)?.replace("DISTORTION", "LENSMODEL");
    let n_dist = match model.as_str() {
        "LENSMODEL_PINHOLE" => 0,
        "LENSMODEL_OPENCV4" => 4,
        "LENSMODEL_OPENCV5" => 5,
        "LENSMODEL_OPENCV8" => 8,
        "LENSMODEL_OPENCV12" => 12,
        _ => {
            return Err(CameraFileError::UnsupportedModel {
                file: file.to_string(),
                model,
                supported: SUPPORTED.into(),
            })
        }
    };
    let (ikey, inode) = get(&["intrinsics"]).ok_or_else(|| {
        missing(
            "intrinsics",
            "fx, fy, cx, cy and the distortion coefficients",
        )
    })?;
    let intr = inode.as_f64_list(file, ikey)?;
    if intr.len() != 4 + n_dist {
        return Err(CameraFileError::BadValue {
            file: file.to_string(),
            line: Some(inode.line),
            key: "intrinsics".into(),
            expected: format!("{} numbers for {model}", 4 + n_dist),
            found: format!("{} numbers", intr.len()),
        });
    }
    let (skey, snode) =
        get(&["imagersize"]).ok_or_else(|| missing("imagersize", "[width, height] in pixels"))?;
    let size = match &snode.value {
        Value::Seq(items) if items.len() == 2 => {
            [items[0].as_u32(file, skey)?, items[1].as_u32(file, skey)?]
        }
        _ => {
            return Err(CameraFileError::BadValue {
                file: file.to_string(),
                line: Some(snode.line),
                key: skey.to_string(),
                expected: "[width, height]".into(),
                found: snode.describe(),
            })
        }
    };
    let rt = match get(&["rt_cam_ref", "extrinsics"]) {
        None => None,
        Some((k, n)) => {
            let v = n.as_f64_list(file, k)?;
            let arr: [f64; 6] = v
                .as_slice()
                .try_into()
                .map_err(|_| CameraFileError::BadValue {
                    file: file.to_string(),
                    line: Some(n.line),
                    key: k.to_string(),
                    expected: "6 numbers (Rodrigues r, then t)".into(),
                    found: format!("{} numbers", v.len()),
                })?;
            if arr.iter().any(|x| !x.is_finite()) {
                return Err(CameraFileError::BadValue {
                    file: file.to_string(),
                    line: Some(n.line),
                    key: k.to_string(),
                    expected: "finite numbers".into(),
                    found: format!("{arr:?}"),
                });
            }
            Some(arr)
        }
    };
    let lens = opencv_lens(intr[0], intr[1], intr[2], intr[3], intr[4..].to_vec());
    Ok(CameraFile {
        camera: Camera {
            lens,
            width_px: size[0],
            height_px: size[1],
        },
        cam_from_ref_rt: rt,
        id: None,
        lost: Vec::new(),
    })
}

pub(crate) fn write(
    file: &CameraFile,
    opts: &WriteOptions,
) -> Result<WrittenCamera, CameraFileError> {
    let cam = &file.camera;
    let (model, intr, lost) = match &cam.lens {
        AnyLens::Pinhole(p) => (
            "LENSMODEL_PINHOLE",
            vec![p.fx, p.fy, p.cx, p.cy],
            Vec::new(),
        ),
        AnyLens::OpenCv(o) => {
            let n = o.dist.len();
            let (model, keep) = match n {
                0..=4 => ("LENSMODEL_OPENCV4", 4),
                5 => ("LENSMODEL_OPENCV5", 5),
                6..=8 => ("LENSMODEL_OPENCV8", 8),
                _ => ("LENSMODEL_OPENCV12", 12),
            };
            let lost = check_lossy(
                &model_label(&cam.lens),
                &format!("mrcal {model}"),
                dropped_dist(&o.dist, keep),
                opts.allow_lossy,
            )?;
            let mut intr = vec![o.fx, o.fy, o.cx, o.cy];
            intr.extend((0..keep).map(|i| o.dist.get(i).copied().unwrap_or(0.0)));
            (model, intr, lost)
        }
        AnyLens::KannalaBrandt(_) | AnyLens::BrownFraser(_) => {
            return Err(CameraFileError::Unrepresentable {
                model: model_label(&cam.lens),
                format: CameraFormat::Mrcal,
                why: format!("mrcal files hold {SUPPORTED} here; write JSON to keep it"),
            })
        }
    };
    let rt = file.cam_from_ref_rt.unwrap_or([0.0; 6]);
    let mut s = String::from(
        "# written by boresight; pixel origin: centre of the top-left pixel at (0, 0)\n{\n",
    );
    s.push_str(&format!("    'lensmodel':  '{model}',\n\n"));
    s.push_str("    # intrinsics are fx,fy,cx,cy,distortion0,distortion1,....\n");
    s.push_str(&format!(
        "    'intrinsics': [ {},],\n\n",
        join_f64(&intr, ", ")
    ));
    s.push_str("    # rt_cam_ref: Rodrigues r (rad), then t; p_cam = R(r) p_ref + t\n");
    s.push_str(&format!(
        "    'rt_cam_ref': [ {},],\n\n",
        join_f64(&rt, ", ")
    ));
    s.push_str("    # extrinsics are rt_fromref (the same, for mrcal < 2.5)\n");
    s.push_str(&format!(
        "    'extrinsics': [ {},],\n\n",
        join_f64(&rt, ", ")
    ));
    s.push_str(&format!(
        "    'imagersize': [ {}, {},],\n}}\n",
        cam.width_px, cam.height_px
    ));
    Ok(WrittenCamera { text: s, lost })
}

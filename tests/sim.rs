//! Tests: the simulator (`boresight::sim`) checked against independent computations: the
//! area centroid of a rendered dot, the POS written and read back through `geom` and `pos`,
//! truth projections against projecting the cage, determinism, EXIF read back.

use boresight::camera::{AnyLens, LensModel, OpenCv, Pinhole};
use boresight::geom;
use boresight::sim::dataset::{
    pos_records, render_exposure, write_dataset, ImageFormat, WriteOptions,
};
use boresight::sim::hazards::scenario_prints;
use boresight::sim::render::{
    render_image, Carrier, Print, PrintPattern, RenderOptions, RenderPose,
};
use boresight::sim::{build_scenario, Hazards, Scenario, ScenarioConfig};
use boresight::targets::{Polarity, TargetPattern};
use nalgebra::{Matrix3, Point2, Vector3};
use serde_json::Value;

/// A realistic OpenCV-5 lens scaled to `w × h` (the 3000 × 2000 camera has fx = 2333 px).
fn lens(w: u32, h: u32) -> AnyLens {
    let s = f64::from(w) / 3000.0;
    AnyLens::OpenCv(
        OpenCv::new(
            2333.3 * s,
            2333.3 * s,
            (f64::from(w) - 1.0) / 2.0 + 3.2 * s,
            (f64::from(h) - 1.0) / 2.0 - 2.1 * s,
            vec![-0.08, 0.05, 1e-4, -5e-5, -0.01],
        )
        .unwrap(),
    )
}

fn small_terrestrial(images: usize) -> Scenario<AnyLens> {
    let mut c = ScenarioConfig::terrestrial(lens(600, 400), 600, 400);
    c.max_images = Some(images);
    build_scenario(c).unwrap()
}

fn centroid_of_dot(exact: bool, psf: f64, centre: Vector3<f64>) -> (Point2<f64>, Point2<f64>) {
    let lens = AnyLens::Pinhole(Pinhole::new(1000.0, 1000.0, 299.5, 199.5).unwrap());
    let r = 0.006;
    let print = Print {
        centre,
        normal: Vector3::new(0.0, 0.0, -1.0),
        x_axis: Vector3::x(),
        y_axis: -Vector3::y(),
        pattern: PrintPattern::Target(TargetPattern::uncoded(Polarity::BlackOnWhite, r)),
        carrier: Carrier::Disc(3.0 * r),
    };
    let o = RenderOptions {
        exact_rays: exact,
        psf_sigma_px: psf,
        background: 0.9,
        ..RenderOptions::ideal()
    };
    let pose = RenderPose {
        cam_from_world: Matrix3::identity(),
        centre_world_m: Vector3::zeros(),
    };
    let img = render_image(&lens, 600, 400, &pose, &[print], &o, [0.0, 0.0], 7, 1);
    let light = img.data.iter().copied().max().unwrap() as f64;
    let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for y in 0..400usize {
        for x in 0..600usize {
            let wgt = light - f64::from(img.data[y * 600 + x]);
            sw += wgt;
            sx += wgt * x as f64;
            sy += wgt * y as f64;
        }
    }
    let truth = lens.project(&centre).unwrap();
    (Point2::new(sx / sw, sy / sw), truth)
}

#[test]
fn frontal_dot_area_centroid_is_the_true_centre() {
    for (exact, psf) in [(false, 0.0), (true, 0.0), (false, 1.2)] {
        for c in [
            Vector3::new(0.01234, -0.00711, 1.0),
            Vector3::new(-0.0503, 0.02266, 1.0),
            Vector3::new(0.0, 0.0, 1.0),
        ] {
            let (got, want) = centroid_of_dot(exact, psf, c);
            let e = (got - want).norm();
            assert!(
                e <= 0.003,
                "exact {exact} psf {psf}: centroid {got} vs {want}: {e} px"
            );
        }
    }
}

#[test]
fn sbet_read_back_gives_true_poses_through_boresight_and_lever_arm() {
    let mut c = ScenarioConfig::terrestrial(lens(3000, 2000), 3000, 2000);
    c.noise.enabled = false;
    c.max_images = Some(6);
    let s = build_scenario(c).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let opts = WriteOptions {
        render: false,
        force: false,
        format: ImageFormat::Png,
        extra_files: vec![],
    };
    write_dataset(&s, dir.path(), &opts, |_, _| {}).unwrap();
    let sbet = boresight::pos::sbet::read_sbet(&dir.path().join("pos/sbet.out")).unwrap();
    assert_eq!(sbet.len(), s.trajectory.len());
    let truth: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("truth.json")).unwrap()).unwrap();
    let o = &truth["world_origin"];
    let frame = geom::LocalTangentFrame::new(geom::Geodetic::new(
        o[0].as_f64().unwrap().to_radians(),
        o[1].as_f64().unwrap().to_radians(),
        o[2].as_f64().unwrap(),
    ));
    let b = &truth["boresight_deg"];
    let angles = geom::BoresightAngles::new(
        b[0].as_f64().unwrap().to_radians(),
        b[1].as_f64().unwrap().to_radians(),
        b[2].as_f64().unwrap().to_radians(),
    );
    let mat = |v: &Value| Matrix3::from_fn(|i, j| v[i][j].as_f64().unwrap());
    let vec3 = |v: &Value| {
        Vector3::new(
            v[0].as_f64().unwrap(),
            v[1].as_f64().unwrap(),
            v[2].as_f64().unwrap(),
        )
    };
    let m = mat(&truth["nominal_mount"]);
    let lever = vec3(&truth["lever_arm_body_m"]);
    let body_from_cam = geom::body_from_cam(&angles, &m);
    assert!((body_from_cam - mat(&truth["body_from_cam"])).norm() < 1e-15);
    let images = truth["images"].as_array().unwrap();
    assert_eq!(images.len(), 6);
    for im in images {
        let t = im["time_s"].as_f64().unwrap();
        let r = sbet
            .iter()
            .find(|r| r.time_s == t)
            .expect("an SBET record at the exposure time");
        let g = geom::Geodetic::new(r.lat_rad, r.lon_rad, r.height_m);
        let p_imu = frame.enu_from_geodetic(&g);
        let world_from_body =
            frame.map_from_body(&g, r.roll_rad, r.pitch_rad, r.true_heading_rad());
        let centre = geom::camera_position(&p_imu, &world_from_body, &lever);
        let cam_from_world = (world_from_body * body_from_cam).transpose();
        let r_true = mat(&im["cam_from_world"]["rotation"]);
        let t_true = vec3(&im["cam_from_world"]["translation"]);
        let d = cam_from_world * r_true.transpose();
        let ang = ((d.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
        let ang = if ang.is_nan() { 0.0 } else { ang };
        // acos loses precision near 0; use the skew part as well.
        let skew = Vector3::new(
            d[(2, 1)] - d[(1, 2)],
            d[(0, 2)] - d[(2, 0)],
            d[(1, 0)] - d[(0, 1)],
        )
        .norm()
            / 2.0;
        assert!(
            skew <= 1e-9 && ang <= 1e-7,
            "{}: rotation differs by {skew} rad",
            im["name"]
        );
        let c_true = -(r_true.transpose() * t_true);
        assert!(
            (centre - c_true).norm() <= 1e-6,
            "{}: centre differs by {} m",
            im["name"],
            (centre - c_true).norm()
        );
        assert!((p_imu - vec3(&im["body"]["p_imu_world_m"])).norm() <= 1e-6);
    }
}

#[test]
fn truth_projections_agree_with_projecting_the_cage() {
    let mut c = ScenarioConfig::terrestrial(lens(3000, 2000), 3000, 2000);
    c.max_images = Some(8);
    let s = build_scenario(c).unwrap();
    let prints = scenario_prints(&s);
    let truth = boresight::sim::dataset::dataset_truth(&s, &prints);
    let json: Value = serde_json::to_value(&truth).unwrap();
    let mat = |v: &Value| Matrix3::from_fn(|i, j| v[i][j].as_f64().unwrap());
    let vec3 = |v: &Value| {
        Vector3::new(
            v[0].as_f64().unwrap(),
            v[1].as_f64().unwrap(),
            v[2].as_f64().unwrap(),
        )
    };
    let wc_r = mat(&json["world_from_cage"]["rotation"]);
    let wc_t = vec3(&json["world_from_cage"]["translation"]);
    let lens = lens(3000, 2000);
    let mut total = 0;
    for im in json["images"].as_array().unwrap() {
        let r = mat(&im["cam_from_world"]["rotation"]);
        let t = vec3(&im["cam_from_world"]["translation"]);
        let targets = im["targets"].as_array().unwrap();
        assert!(
            targets.len() >= 40,
            "{}: only {} targets in view",
            im["name"],
            targets.len()
        );
        for tj in targets {
            let label = tj["id"].as_u64().unwrap() as u32;
            let ct = s.config.cage.target(label).unwrap();
            let p_cam = r * (wc_r * ct.xyz_m + wc_t) + t;
            let q = lens.project(&p_cam).unwrap();
            let (x, y) = (tj["x"].as_f64().unwrap(), tj["y"].as_f64().unwrap());
            assert!(
                (q.x - x).abs() < 1e-6 && (q.y - y).abs() < 1e-6,
                "label {label}: {q} vs ({x}, {y})"
            );
            // Radius: focal length × dot radius / distance, roughly (viewing angle shrinks it).
            let approx = 2333.3 * ct.dot_radius_m / p_cam.norm();
            let rp = tj["radius_px"].as_f64().unwrap();
            assert!(
                rp > 0.6 * approx && rp < 1.2 * approx,
                "label {label}: radius {rp} vs ~{approx}"
            );
            total += 1;
        }
    }
    assert!(total > 300);
}

#[test]
fn rendering_is_deterministic_for_a_seed() {
    let s = small_terrestrial(2);
    let prints = scenario_prints(&s);
    let a = render_exposure(&s, &prints, 0).unwrap();
    let b = render_exposure(&s, &prints, 0).unwrap();
    assert_eq!(a, b);
    let mut c = s.config.clone();
    c.seed = 2;
    let s2 = build_scenario(c).unwrap();
    let d = render_exposure(&s2, &scenario_prints(&s2), 0).unwrap();
    assert_ne!(a.data, d.data, "another seed gives other noise");
    // Whole datasets, byte for byte.
    let (d1, d2) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let opts = WriteOptions {
        render: true,
        force: false,
        format: ImageFormat::Png,
        extra_files: vec![],
    };
    let w1 = write_dataset(&s, d1.path(), &opts, |_, _| {}).unwrap();
    let w2 = write_dataset(&small_terrestrial(2), d2.path(), &opts, |_, _| {}).unwrap();
    assert_eq!(w1, w2);
    assert_eq!(w1.images, 2);
    for f in &w1.files {
        assert_eq!(
            std::fs::read(d1.path().join(f)).unwrap(),
            std::fs::read(d2.path().join(f)).unwrap(),
            "{f:?}"
        );
    }
    // Existing files are not overwritten without force.
    assert!(write_dataset(&s, d1.path(), &opts, |_, _| {}).is_err());
}

#[test]
fn rendered_targets_are_dark_at_their_true_centres_and_exif_has_the_time() {
    let mut c = ScenarioConfig::terrestrial(lens(1200, 800), 1200, 800);
    c.max_images = Some(2);
    // Larger prints, so that dots are a few pixels wide at this image size.
    for t in &mut c.cage.targets {
        t.dot_radius_m *= 2.5;
    }
    let s = build_scenario(c).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let opts = WriteOptions {
        render: true,
        force: false,
        format: ImageFormat::Png,
        extra_files: vec![],
    };
    write_dataset(&s, dir.path(), &opts, |_, _| {}).unwrap();
    let truth: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("truth.json")).unwrap()).unwrap();
    for im in truth["images"].as_array().unwrap() {
        let path = dir.path().join("images").join(im["name"].as_str().unwrap());
        let img = image::open(&path).unwrap().to_luma8();
        let mut checked = 0;
        for t in im["targets"].as_array().unwrap() {
            let r = t["radius_px"].as_f64().unwrap();
            if t["occluded"].as_bool().unwrap()
                || t["cut_by_border"].as_bool().unwrap()
                || t["kind"] != "uncoded"
                || t["viewing_angle_deg"].as_f64().unwrap() > 40.0
            {
                continue;
            }
            let (x, y) = (t["x"].as_f64().unwrap(), t["y"].as_f64().unwrap());
            let v = f64::from(img.get_pixel(x.round() as u32, y.round() as u32).0[0]);
            // In the white quiet zone, two dot radii to the left and right.
            let l = f64::from(
                img.get_pixel((x - 2.0 * r).round() as u32, y.round() as u32)
                    .0[0],
            );
            let rr = f64::from(
                img.get_pixel((x + 2.0 * r).round() as u32, y.round() as u32)
                    .0[0],
            );
            assert!(
                v + 50.0 < l.min(rr),
                "{}: target {} at ({x}, {y}): centre {v}, sides {l} {rr}",
                im["name"],
                t["id"]
            );
            checked += 1;
        }
        assert!(checked >= 8, "{checked}");
        // EXIF: DateTimeOriginal + SubSecTimeOriginal = the truth's UTC.
        let file = std::fs::File::open(&path).unwrap();
        let exif = exif::Reader::new()
            .read_from_container(&mut std::io::BufReader::new(file))
            .unwrap();
        let dt = exif
            .get_field(exif::Tag::DateTimeOriginal, exif::In::PRIMARY)
            .unwrap();
        let ss = exif
            .get_field(exif::Tag::SubSecTimeOriginal, exif::In::PRIMARY)
            .unwrap();
        let got = format!(
            "{}.{}",
            dt.display_value().to_string().replace('-', ":"),
            ss.display_value().to_string().trim_matches('"')
        );
        assert_eq!(got, im["utc"].as_str().unwrap());
    }
}

#[test]
fn pos_noise_has_its_sigma_and_heading_sigma_improves_in_loops() {
    let s = small_terrestrial(33);
    let (sbet, smr) = pos_records(&s);
    // Position errors against the truth, north component, over the whole run.
    let mut sum2 = 0.0;
    let mut n = 0.0;
    for (r, t) in sbet.iter().zip(&s.trajectory).step_by(200) {
        let (lat, _, _) = s.tangent.geodetic_from_enu(&t.p_imu_world_m);
        sum2 += ((r.lat_rad - lat) * 6_367_000.0).powi(2);
        n += 1.0;
    }
    let rms = (sum2 / n).sqrt();
    assert!(
        rms > 0.005 && rms < 0.06,
        "north error RMS {rms} m for σ 2 cm"
    );
    // The σ file: heading σ starts high (4 × 0.02°) and improves during the loops (Figure 7).
    let h0 = smr[0].sigma.heading_rad.to_degrees();
    let hmin = smr
        .iter()
        .map(|r| r.sigma.heading_rad.to_degrees())
        .fold(f64::MAX, f64::min);
    assert!((h0 - 0.08).abs() < 1e-9, "{h0}");
    assert!(hmin < 0.035, "{hmin}");
    assert!((smr[0].sigma.roll_rad.to_degrees() - 0.005).abs() < 1e-12);
    // Noise off: the written POS is the truth.
    let mut c = s.config.clone();
    c.noise.enabled = false;
    let s0 = build_scenario(c).unwrap();
    let (sbet0, _) = pos_records(&s0);
    let (lat, lon, _) = s0
        .tangent
        .geodetic_from_enu(&s0.trajectory[1000].p_imu_world_m);
    assert_eq!((sbet0[1000].lat_rad, sbet0[1000].lon_rad), (lat, lon));
}

#[test]
fn airborne_scenario_has_two_days_crossing_strips_and_marks_in_view() {
    let mut c = ScenarioConfig::airborne(lens(600, 400), 600, 400);
    c.noise.enabled = false;
    let s = build_scenario(c).unwrap();
    let groups: std::collections::BTreeSet<&str> =
        s.exposures.iter().map(|e| e.group.as_str()).collect();
    assert_eq!(groups.len(), 10, "{groups:?}");
    assert!(s.exposures.len() >= 60, "{}", s.exposures.len());
    let prints = scenario_prints(&s);
    let truth = boresight::sim::dataset::dataset_truth(&s, &prints);
    let seen: usize = truth.images.iter().map(|i| i.targets.len()).sum();
    assert!(seen > 2 * s.exposures.len(), "{seen} mark images");
    // Flying heights: day 1 about 500 m, day 2 about 800 m above the field.
    for im in &truth.images {
        let h = im.camera_centre_world_m[2];
        let want = if im.group.starts_with("day 1") {
            500.0
        } else {
            800.0
        };
        assert!((h - want).abs() < 10.0, "{}: {h}", im.group);
    }
}

#[test]
fn hazards_are_rendered_and_marked() {
    let mut c = ScenarioConfig::terrestrial(lens(600, 400), 600, 400);
    c.max_images = Some(3);
    c.hazards = Hazards {
        occlusions: 10,
        distractors: true,
        border_cuts: true,
        ..Hazards::default()
    };
    let s = build_scenario(c).unwrap();
    let prints = scenario_prints(&s);
    let truth = boresight::sim::dataset::dataset_truth(&s, &prints);
    let kinds: std::collections::BTreeSet<String> = truth
        .images
        .iter()
        .flat_map(|i| i.distractors.iter().map(|d| d.kind.clone()))
        .collect();
    for k in [
        "plain_circle",
        "invalid_code",
        "other_family",
        "no_centre_dot",
        "misprinted_sector",
        "checkerboard",
        "text",
        "occluder",
    ] {
        assert!(kinds.contains(k), "{k} missing from {kinds:?}");
    }
    // Text distractors: id null in truth, and one print per text role among the prints.
    let texts: Vec<_> = truth
        .images
        .iter()
        .flat_map(|i| &i.distractors)
        .filter(|d| d.kind == "text")
        .collect();
    assert!(texts.iter().all(|d| d.id.is_none() && d.family.is_none()));
    let n_text_prints = prints
        .iter()
        .filter(|(p, _)| matches!(p.pattern, PrintPattern::Text { .. }))
        .count();
    assert!(n_text_prints >= 1);
    let occluded = truth
        .images
        .iter()
        .flat_map(|i| &i.targets)
        .filter(|t| t.occluded)
        .count();
    assert!(occluded > 0);
    let cut = truth
        .images
        .iter()
        .flat_map(|i| &i.targets)
        .filter(|t| t.cut_by_border)
        .count();
    assert!(cut >= 1, "{cut} targets cut by the border");
    // The off-centre exposure (index 11 of 33, odd) sees only part of the cage.
    let n_in_view: Vec<usize> = truth.images.iter().map(|i| i.targets.len()).collect();
    assert!(
        n_in_view[1] + 15 < n_in_view[0].min(n_in_view[2]),
        "{n_in_view:?}"
    );
    let img = render_exposure(&s, &prints, 0).unwrap();
    assert_eq!(img.data.len(), 600 * 400);
    // Each unoccluded text distractor of image 0 is rendered: in its box (±radius_px, about
    // 4.5 font pixels, around the projected centre) the image is clearly darker than the same
    // exposure with the text erased (same carrier, empty string), the ink of the glyph cells.
    let blank: Vec<_> = prints
        .iter()
        .map(|(p, r)| {
            let mut p = *p;
            if let PrintPattern::Text { cell_m, .. } = p.pattern {
                p.pattern = PrintPattern::Text { text: "", cell_m };
            }
            (p, *r)
        })
        .collect();
    let img_blank = render_exposure(&s, &blank, 0).unwrap();
    let mut n_checked = 0;
    for d in truth.images[0]
        .distractors
        .iter()
        .filter(|d| d.kind == "text" && !d.occluded && !d.cut_by_border)
    {
        let r = d.radius_px.max(1.0);
        let (mut sum_t, mut sum_b, mut n) = (0.0, 0.0, 0.0);
        for y in (d.y - r).round() as i64..=(d.y + r).round() as i64 {
            for x in (d.x - r).round() as i64..=(d.x + r).round() as i64 {
                if (0..600).contains(&x) && (0..400).contains(&y) {
                    let k = y as usize * 600 + x as usize;
                    sum_t += f64::from(img.data[k]);
                    sum_b += f64::from(img_blank.data[k]);
                    n += 1.0;
                }
            }
        }
        let (mt, mb) = (sum_t / n, sum_b / n);
        eprintln!(
            "text at ({:.1}, {:.1}) r {r:.1}: mean {mt:.1} vs blank {mb:.1}",
            d.x, d.y
        );
        assert!(
            mt < 0.9 * mb,
            "text at ({:.1}, {:.1}): mean {mt:.1}, erased {mb:.1}",
            d.x,
            d.y
        );
        n_checked += 1;
    }
    assert!(n_checked >= 1, "no text distractor checked in image 0");
    // Motion blur and low contrast: marked per image, and they change the image.
    let mut c = s.config.clone();
    c.hazards.motion_blur_px = 4.0;
    c.hazards.low_contrast = true;
    let s2 = build_scenario(c).unwrap();
    let t2 = boresight::sim::dataset::dataset_truth(&s2, &prints);
    assert!(t2
        .images
        .iter()
        .all(|i| i.hazards.low_contrast && i.hazards.motion_blur_px == 4.0));
    let img2 = render_exposure(&s2, &prints, 0).unwrap();
    let range = |d: &[u16]| d.iter().max().unwrap() - d.iter().min().unwrap();
    assert!(
        range(&img2.data) < range(&img.data),
        "low contrast lowers the range"
    );
}

/// Test's own 5 × 7 glyphs (rows top first, bit 4 = leftmost column), independent of the
/// simulator's font table.
fn test_glyph(c: char) -> [u8; 7] {
    match c {
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        _ => [0; 7],
    }
}

#[test]
fn text_distractor_glyph_cells_are_dark_where_they_project() {
    // A "TL7" label on a plane tilted 35° about the camera's y axis, 1 m away; font pixels of
    // 6 mm (about 5–6 px). Each font cell centre projected through the lens must be dark when
    // the glyph has that pixel set and light otherwise (blank columns between glyphs too).
    let lens = AnyLens::Pinhole(Pinhole::new(1000.0, 1000.0, 299.5, 199.5).unwrap());
    let (w, h) = (600u32, 400u32);
    let a = 35f64.to_radians();
    let cell = 0.006;
    let text = "TL7";
    let x_axis = Vector3::new(a.cos(), 0.0, -a.sin());
    let y_axis = -Vector3::y();
    let normal = Vector3::new(-a.sin(), 0.0, -a.cos());
    let centre = Vector3::new(0.01, 0.005, 1.0);
    let cols = 6 * text.len() - 1;
    let (hw, hh) = (cols as f64 * cell / 2.0, 3.5 * cell);
    let print = Print {
        centre,
        normal,
        x_axis,
        y_axis,
        pattern: PrintPattern::Text { text, cell_m: cell },
        carrier: Carrier::Rect(hw + cell, hh + cell),
    };
    let o = RenderOptions {
        background: 0.45,
        ..RenderOptions::ideal()
    };
    let pose = RenderPose {
        cam_from_world: Matrix3::identity(),
        centre_world_m: Vector3::zeros(),
    };
    let img = render_image(&lens, w, h, &pose, &[print], &o, [0.0, 0.0], 7, 1);
    let px = |p: Point2<f64>| -> f64 {
        f64::from(img.data[p.y.round() as usize * w as usize + p.x.round() as usize])
    };
    let full = f64::from((1u32 << o.bit_depth) - 1);
    let (dark, light) = (o.dark * full, o.light * full);
    let mid = (dark + light) / 2.0;
    let (mut n_dark, mut n_light) = (0, 0);
    for (ci, c) in text.chars().enumerate() {
        let g = test_glyph(c);
        for col in 0..6 {
            for (row, bits) in g.iter().enumerate() {
                let i = ci * 6 + col;
                if i >= cols {
                    continue;
                }
                let u = -hw + (i as f64 + 0.5) * cell;
                let v = hh - (row as f64 + 0.5) * cell;
                let q = lens.project(&(centre + x_axis * u + y_axis * v)).unwrap();
                let set = col < 5 && bits & (0x10 >> col) != 0;
                let val = px(q);
                if set {
                    assert!(val < mid, "{c} row {row} col {col}: {val} not dark");
                    n_dark += 1;
                } else {
                    assert!(val > mid, "{c} row {row} col {col}: {val} not light");
                    n_light += 1;
                }
            }
        }
    }
    assert_eq!(n_dark, 11 + 11 + 11);
    assert!(n_light > 60);
    // The margin of the carrier (one cell around the text) is light, the background outside
    // is the background level.
    let q = lens
        .project(&(centre + x_axis * (hw + 0.5 * cell)))
        .unwrap();
    let margin = px(q);
    assert!(margin > mid);
    // (Exposure scales all levels alike: compare ratios.)
    let q = lens
        .project(&(centre + x_axis * (hw + 3.0 * cell)))
        .unwrap();
    let ratio = px(q) / margin;
    assert!((ratio - o.background / o.light).abs() < 0.02, "{ratio}");
}

//! POS output with errors, and writing a whole dataset to a folder.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::Serialize;

use super::frames::{rph_from_ned_from_body, wrap_pi};
use super::hazards::{scenario_prints, PrintRole};
use super::render::{render_image, Print, RenderOptions, RenderPose, RenderedImage};
use super::rng::Rng;
use super::scenario::{utc_of_gps, Scenario};
use super::truth::{image_truth, ImageTruth, RigidTruth};
use super::SimError;
use crate::camera::LensModel;
use crate::io_util::write_atomic;
use crate::pos::{PosSigma, SbetRecord, SmrmsgRecord};

/// The POS as written: SBET records at 200 Hz (truth plus errors when enabled) and the σ
/// actually used, at 1 Hz.
///
/// SBET fields: latitude, longitude, ellipsoidal height of the IMU; velocity east, north, up;
/// roll, pitch, true heading (wander angle 0, so platform heading = true heading), radians;
/// accelerations and angular rates are not simulated and are 0.
#[must_use]
pub fn pos_records<L>(s: &Scenario<L>) -> (Vec<SbetRecord>, Vec<SmrmsgRecord>) {
    let nz = &s.config.noise;
    let mut rng = Rng::new(s.config.seed, 0x9057);
    let mut sbet = Vec::with_capacity(s.trajectory.len());
    let mut smr = Vec::new();
    let mut state = [0.0f64; 6];
    let mut factor = nz.heading_max_factor.max(1.0);
    let mut prev: Option<(f64, f64)> = None; // (time, heading)
    let mut last_sigma_t = f64::NEG_INFINITY;
    for smp in &s.trajectory {
        let (lat, lon, h) = s.tangent.geodetic_from_enu(&smp.p_imu_world_m);
        let world_from_ned = s.tangent.world_from_ned_at(lat, lon);
        let (roll, pitch, heading) =
            rph_from_ned_from_body(&(world_from_ned.transpose() * smp.world_from_body));
        let (dt, dpsi, restart) = match prev {
            Some((t, psi)) if smp.time_s - t < 1.0 => {
                (smp.time_s - t, wrap_pi(heading - psi), false)
            }
            _ => (0.0, 0.0, true),
        };
        prev = Some((smp.time_s, heading));
        if restart {
            factor = nz.heading_max_factor.max(1.0);
        } else {
            factor +=
                dt * (nz.heading_max_factor - factor) / 300.0 - dpsi.abs() * 0.5 * (factor - 1.0);
            factor = factor.clamp(1.0, nz.heading_max_factor.max(1.0));
        }
        let sig = [
            nz.position_sigma_m,
            nz.position_sigma_m,
            nz.position_sigma_m,
            nz.roll_pitch_sigma_rad,
            nz.roll_pitch_sigma_rad,
            nz.heading_sigma_rad * factor,
        ];
        if nz.enabled {
            let phi = if restart {
                0.0
            } else {
                (-dt / nz.correlation_time_s.max(1e-9)).exp()
            };
            let q = (1.0 - phi * phi).max(0.0).sqrt();
            for k in 0..6 {
                state[k] = phi * state[k] + q * sig[k] * rng.normal();
            }
        }
        let (e_ned, e_att) = if nz.enabled {
            (
                Vector3::new(state[0], state[1], state[2]),
                [state[3], state[4], state[5]],
            )
        } else {
            (Vector3::zeros(), [0.0; 3])
        };
        let p = smp.p_imu_world_m + world_from_ned * e_ned;
        let (lat_n, lon_n, h_n) = if nz.enabled {
            s.tangent.geodetic_from_enu(&p)
        } else {
            (lat, lon, h)
        };
        // Velocity in the ENU frame at the vehicle.
        let v_enu = s.tangent.world_from_ned_at(lat, lon).transpose() * smp.vel_world_mps;
        let v_enu = Vector3::new(v_enu.y, v_enu.x, -v_enu.z);
        sbet.push(SbetRecord {
            time_s: smp.time_s,
            lat_rad: lat_n,
            lon_rad: lon_n,
            height_m: h_n,
            vel_east_m_s: v_enu.x,
            vel_north_m_s: v_enu.y,
            vel_up_m_s: v_enu.z,
            roll_rad: roll + e_att[0],
            pitch_rad: pitch + e_att[1],
            platform_heading_rad: (heading + e_att[2]).rem_euclid(std::f64::consts::TAU),
            wander_rad: 0.0,
            acc_body_m_s2: Vector3::zeros(),
            rate_body_rad_s: Vector3::zeros(),
        });
        if smp.time_s - last_sigma_t >= 1.0 - 1e-9 || restart {
            last_sigma_t = smp.time_s;
            smr.push(SmrmsgRecord {
                time_s: smp.time_s,
                sigma: PosSigma {
                    north_m: sig[0],
                    east_m: sig[1],
                    down_m: sig[2],
                    vel_north_m_s: nz.velocity_sigma_mps,
                    vel_east_m_s: nz.velocity_sigma_mps,
                    vel_down_m_s: nz.velocity_sigma_mps,
                    roll_rad: sig[3],
                    pitch_rad: sig[4],
                    heading_rad: sig[5],
                },
            });
        }
    }
    (sbet, smr)
}

/// The whole truth file.
#[derive(Debug, Clone, Serialize)]
pub struct DatasetTruth<'a, L> {
    /// `terrestrial` or `airborne`.
    pub scenario: super::scenario::ScenarioKind,
    /// Seed.
    pub seed: u64,
    /// Conventions, in words.
    pub conventions: &'static str,
    /// Image size, px.
    pub width_px: u32,
    /// See `width_px`.
    pub height_px: u32,
    /// The true lens.
    pub lens: &'a L,
    /// Boresight angles Θx, Θy, Θz, degrees.
    pub boresight_deg: [f64; 3],
    /// Nominal mount `M`, rows.
    pub nominal_mount: [[f64; 3]; 3],
    /// `body_from_cam = R_c^b · M`, rows.
    pub body_from_cam: [[f64; 3]; 3],
    /// Lever arm in the body frame, metres.
    pub lever_arm_body_m: [f64; 3],
    /// World frame origin (ENU tangent point): latitude, longitude (degrees), height (m).
    pub world_origin: [f64; 3],
    /// `p_world = R · p_cage + t`.
    pub world_from_cage: RigidTruth,
    /// POS error model.
    pub pos_noise: &'a super::scenario::PosNoise,
    /// Rendering options.
    pub render: &'a RenderOptions,
    /// Hazards.
    pub hazards: &'a super::hazards::Hazards,
    /// Per image.
    pub images: Vec<ImageTruth>,
}

const CONVENTIONS: &str = "pixels: OpenCV (centre of the top-left pixel is (0,0)); camera frame x right, y down, z forward; world: ENU tangent frame at world_origin (WGS84); p_cam = cam_from_world.rotation * p_world + cam_from_world.translation; body x forward, y right, z down; C_ned_from_body = Rz(heading) Ry(pitch) Rx(roll); times: GPS seconds of week; UTC = GPS - 18 s";

fn rows(m: &nalgebra::Matrix3<f64>) -> [[f64; 3]; 3] {
    RigidTruth::new(m, &Vector3::zeros()).rotation
}

/// The truth of every image.
#[must_use]
pub fn dataset_truth<'a, L: LensModel + Serialize>(
    s: &'a Scenario<L>,
    prints: &[(Print, PrintRole)],
) -> DatasetTruth<'a, L> {
    let c = &s.config;
    let images = (0..s.exposures.len())
        .filter_map(|i| image_truth(s, prints, i))
        .collect();
    DatasetTruth {
        scenario: c.kind,
        seed: c.seed,
        conventions: CONVENTIONS,
        width_px: c.width_px,
        height_px: c.height_px,
        lens: &c.lens,
        boresight_deg: c.mount.boresight_rad.map(f64::to_degrees),
        nominal_mount: rows(&c.mount.nominal_mount),
        body_from_cam: rows(&c.mount.body_from_cam()),
        lever_arm_body_m: [
            c.mount.lever_arm_body_m.x,
            c.mount.lever_arm_body_m.y,
            c.mount.lever_arm_body_m.z,
        ],
        world_origin: [
            s.tangent.lat_rad.to_degrees(),
            s.tangent.lon_rad.to_degrees(),
            s.tangent.h_m,
        ],
        world_from_cage: RigidTruth::new(
            &s.world_from_cage_rotation,
            &s.world_from_cage_translation_m,
        ),
        pos_noise: &c.noise,
        render: &c.render,
        hazards: &c.hazards,
        images,
    }
}

/// The effective render options of a scenario (hazards applied).
#[must_use]
pub fn effective_render_options<L>(s: &Scenario<L>) -> RenderOptions {
    let mut o = s.config.render.clone();
    if s.config.hazards.low_contrast {
        o.light = 0.5;
        o.dark = 0.35;
        o.background = 0.42;
    }
    o
}

/// Renders exposure `i`; `None` when out of range.
#[must_use]
pub fn render_exposure<L: LensModel + Sync>(
    s: &Scenario<L>,
    prints: &[(Print, PrintRole)],
    i: usize,
) -> Option<RenderedImage> {
    let pose = s.camera_pose(i)?;
    let c = &s.config;
    let only: Vec<Print> = prints.iter().map(|(p, _)| *p).collect();
    let m = c.hazards.motion_blur_px;
    let (ms, mc) = c.hazards.motion_direction_rad.sin_cos();
    Some(render_image(
        &c.lens,
        c.width_px,
        c.height_px,
        &RenderPose {
            cam_from_world: pose.cam_from_world,
            centre_world_m: pose.centre_world_m,
        },
        &only,
        &effective_render_options(s),
        [m * mc, m * ms],
        c.seed,
        i as u64 + 1,
    ))
}

/// Image file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// PNG with an `eXIf` chunk.
    Png,
    /// TIFF (no EXIF).
    Tiff,
}

/// Encodes an image as PNG with the given EXIF bytes.
///
/// # Errors
/// [`SimError::Encode`] when the encoder fails.
pub fn encode_png(img: &RenderedImage, exif: Vec<u8>) -> Result<Vec<u8>, SimError> {
    use image::ImageEncoder;
    let mut buf = Vec::new();
    let mut enc = image::codecs::png::PngEncoder::new_with_quality(
        &mut buf,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    );
    let enc_err = |e: image::ImageError| SimError::Encode {
        message: e.to_string(),
    };
    enc.set_exif_metadata(exif).map_err(|e| SimError::Encode {
        message: format!("{e:?}"),
    })?;
    if img.bit_depth == 16 {
        let bytes: Vec<u8> = img.data.iter().flat_map(|v| v.to_ne_bytes()).collect();
        enc.write_image(&bytes, img.width, img.height, image::ExtendedColorType::L16)
            .map_err(enc_err)?;
    } else {
        let bytes: Vec<u8> = img.data.iter().map(|&v| v.min(255) as u8).collect();
        enc.write_image(&bytes, img.width, img.height, image::ExtendedColorType::L8)
            .map_err(enc_err)?;
    }
    Ok(buf)
}

/// Encodes an image as TIFF.
///
/// # Errors
/// [`SimError::Encode`] when the encoder fails.
pub fn encode_tiff(img: &RenderedImage) -> Result<Vec<u8>, SimError> {
    use image::ImageEncoder;
    let mut cur = std::io::Cursor::new(Vec::new());
    let enc = image::codecs::tiff::TiffEncoder::new(&mut cur);
    let r = if img.bit_depth == 16 {
        let bytes: Vec<u8> = img.data.iter().flat_map(|v| v.to_ne_bytes()).collect();
        enc.write_image(&bytes, img.width, img.height, image::ExtendedColorType::L16)
    } else {
        let bytes: Vec<u8> = img.data.iter().map(|&v| v.min(255) as u8).collect();
        enc.write_image(&bytes, img.width, img.height, image::ExtendedColorType::L8)
    };
    r.map_err(|e| SimError::Encode {
        message: e.to_string(),
    })?;
    Ok(cur.into_inner())
}

/// Options of [`write_dataset`].
#[derive(Debug, Clone)]
pub struct WriteOptions {
    /// Render and write the images (false: only POS, cage, camera, truth).
    pub render: bool,
    /// Overwrite existing files.
    pub force: bool,
    /// Image format.
    pub format: ImageFormat,
    /// Extra files to write (relative path, bytes), e.g. camera files in other formats.
    pub extra_files: Vec<(PathBuf, Vec<u8>)>,
}

/// What [`write_dataset`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetSummary {
    /// Images written.
    pub images: usize,
    /// Files written, relative to the output folder.
    pub files: Vec<PathBuf>,
}

/// Writes a dataset: `images/img_NNNN.png` (or `.tif`), `pos/sbet.out`, `pos/smrmsg.out`,
/// `pos/trajectory.csv` (200 Hz), `pos/events.csv` (image, exposure time), `cage.toml`,
/// `camera.json` (the true camera: size and lens in the crate's serde form), any
/// `extra_files`, and `truth.json`. Every file is written atomically.
///
/// # Errors
/// [`SimError::Output`] when a file exists and `force` is false or cannot be written;
/// [`SimError::Encode`] when an image cannot be encoded.
pub fn write_dataset<L: LensModel + Serialize + Sync>(
    s: &Scenario<L>,
    out: &Path,
    opts: &WriteOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<DatasetSummary, SimError> {
    let c = &s.config;
    let mut files = Vec::new();
    let mut put = |rel: PathBuf, bytes: &[u8]| -> Result<(), SimError> {
        write_atomic(&out.join(&rel), bytes, opts.force)?;
        files.push(rel);
        Ok(())
    };
    let prints = scenario_prints(s);
    let truth = dataset_truth(s, &prints);
    let json = serde_json::to_vec_pretty(&truth).map_err(|e| SimError::Encode {
        message: e.to_string(),
    })?;
    let (sbet, smr) = pos_records(s);
    put(
        PathBuf::from("pos/sbet.out"),
        &crate::pos::sbet::encode_sbet(&sbet),
    )?;
    put(
        PathBuf::from("pos/smrmsg.out"),
        &crate::pos::smrmsg::encode_smrmsg(&smr),
    )?;
    let mut csv = String::from("time_s,lat_deg,lon_deg,h_m,roll_deg,pitch_deg,heading_deg,vel_east_m_s,vel_north_m_s,vel_up_m_s\n");
    for r in &sbet {
        csv.push_str(&format!(
            "{:.3},{:.10},{:.10},{:.4},{:.6},{:.6},{:.6},{:.4},{:.4},{:.4}\n",
            r.time_s,
            r.lat_rad.to_degrees(),
            r.lon_rad.to_degrees(),
            r.height_m,
            r.roll_rad.to_degrees(),
            r.pitch_rad.to_degrees(),
            r.true_heading_rad().to_degrees(),
            r.vel_east_m_s,
            r.vel_north_m_s,
            r.vel_up_m_s
        ));
    }
    put(PathBuf::from("pos/trajectory.csv"), csv.as_bytes())?;
    let ext = match opts.format {
        ImageFormat::Png => "png",
        ImageFormat::Tiff => "tif",
    };
    let name_of = |n: &str| {
        n.strip_suffix(".png")
            .map_or_else(|| n.to_string(), |b| format!("{b}.{ext}"))
    };
    let mut ev = String::from("image,time_s,gps_week,utc\n");
    for e in &s.exposures {
        let (utc, ms) = utc_of_gps(s.gps_week, e.time_s);
        ev.push_str(&format!(
            "{},{:.3},{},{utc}.{ms:03}\n",
            name_of(&e.name),
            e.time_s,
            s.gps_week
        ));
    }
    put(PathBuf::from("pos/events.csv"), ev.as_bytes())?;
    put(
        PathBuf::from("cage.toml"),
        crate::cage::cage_to_toml(&c.cage).as_bytes(),
    )?;
    #[derive(Serialize)]
    struct CameraFile<'a, L> {
        width_px: u32,
        height_px: u32,
        lens: &'a L,
    }
    let cam = serde_json::to_vec_pretty(&CameraFile {
        width_px: c.width_px,
        height_px: c.height_px,
        lens: &c.lens,
    })
    .map_err(|e| SimError::Encode {
        message: e.to_string(),
    })?;
    put(PathBuf::from("camera.json"), &cam)?;
    for (rel, bytes) in &opts.extra_files {
        put(rel.clone(), bytes)?;
    }
    let mut n_img = 0;
    if opts.render {
        let n = s.exposures.len();
        for (i, e) in s.exposures.iter().enumerate() {
            progress(i, n);
            let Some(img) = render_exposure(s, &prints, i) else {
                continue;
            };
            let bytes = match opts.format {
                ImageFormat::Png => {
                    let (dt, ms) = utc_of_gps(s.gps_week, e.time_s);
                    encode_png(
                        &img,
                        super::exif::exif_bytes(
                            &dt,
                            &format!("{ms:03}"),
                            "simulated 3k x 2k frame camera",
                            None,
                        ),
                    )?
                }
                ImageFormat::Tiff => encode_tiff(&img)?,
            };
            put(PathBuf::from("images").join(name_of(&e.name)), &bytes)?;
            n_img += 1;
        }
        progress(n, n);
    }
    put(PathBuf::from("truth.json"), &json)?;
    Ok(DatasetSummary {
        images: n_img,
        files,
    })
}

/// The true camera in the interchange formats that can hold it exactly: `camera.yml`
/// (OpenCV YAML) and `camera.cameramodel` (mrcal), each only when the format represents the
/// lens without loss (e.g. no Brown–Fraser in either). For [`WriteOptions::extra_files`].
#[must_use]
pub fn camera_files(camera: &crate::camera::Camera) -> Vec<(PathBuf, Vec<u8>)> {
    use crate::camera::io::{write_camera, CameraFormat, WriteOptions as CamWrite};
    let mut out = Vec::new();
    for (name, format) in [
        ("camera.yml", CameraFormat::OpenCvYaml),
        ("camera.cameramodel", CameraFormat::Mrcal),
    ] {
        if let Ok(w) = write_camera(camera, format, &CamWrite::default()) {
            out.push((PathBuf::from(name), w.text.into_bytes()));
        }
    }
    out
}

//! Outputs of a system calibration for other tools: exterior orientations as ω-φ-κ CSV
//! (Metashape's and Pix4D's import) and the mount in the arc-minute form of Applanix tools.

use std::fmt::Write as _;

use crate::calib::result::SystemCalibration;
use crate::geom::{cam_photo_from_cam, opk_from_map_from_cam_photo};
use crate::georef::CameraPose;

/// ω, φ, κ (rad) of a camera pose: `map_from_cam_photo = Rx(ω)·Ry(φ)·Rz(κ)` with the
/// photogrammetric camera frame (x right, y up, z backward):
/// `map_from_cam_photo = map_from_cam · cam_from_cam_photo`.
#[must_use]
pub fn opk_of_pose(pose: &CameraPose) -> (f64, f64, f64) {
    opk_from_map_from_cam_photo(&(pose.map_from_cam() * cam_photo_from_cam()))
}

/// The exterior orientations as CSV: `image,x_m,y_m,z_m,omega_deg,phi_deg,kappa_deg` with the
/// perspective centre in the map frame (local ENU at the project origin, m; Metashape's
/// "Local Coordinates (m)", Pix4D's arbitrary coordinate system) and ω-φ-κ of
/// [`opk_of_pose`] in degrees relative to the same axes.
#[must_use]
pub fn opk_csv<'a>(poses: impl IntoIterator<Item = (&'a str, &'a CameraPose)>) -> String {
    let mut s = String::from("image,x_m,y_m,z_m,omega_deg,phi_deg,kappa_deg\n");
    for (name, p) in poses {
        let (o, f, k) = opk_of_pose(p);
        let c = p.centre_map_m;
        let _ = writeln!(
            s,
            "{name},{:.4},{:.4},{:.4},{:.6},{:.6},{:.6}",
            c.x,
            c.y,
            c.z,
            o.to_degrees(),
            f.to_degrees(),
            k.to_degrees()
        );
    }
    s
}

/// The mount in the arc-minute form that Applanix tools (POSPac, CalQC) use: the boresight
/// angles Θx, Θy, Θz of seed Eq. (1) (`R_c^b = R1(Θx)·R2(Θy)·R3(Θz)`, the c frame being the
/// camera frame turned by the nominal mount M so that c = body at Θ = 0) in arc-minutes with
/// their σ, the lever arm in metres (body axes x forward, y right, z down) with σ, the
/// nominal mount M and the full `body_from_cam` matrix.
#[must_use]
pub fn mount_arcmin_text(c: &SystemCalibration) -> String {
    let sig = c.sigma();
    let th = [
        c.angles.theta_x_rad,
        c.angles.theta_y_rad,
        c.angles.theta_z_rad,
    ];
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# boresight mount{}: seed Eq. (1), R_c^b = R1(tx)*R2(ty)*R3(tz), body_from_cam = R_c^b * M",
        c.camera_id
            .as_deref()
            .map_or(String::new(), |id| format!(" of camera {id}"))
    );
    for (k, n) in ["tx", "ty", "tz"].iter().enumerate() {
        let v = th[k].to_degrees() * 60.0;
        match sig {
            Some(sg) => {
                let _ = writeln!(
                    s,
                    "boresight_{n}_arcmin = {v:.4}  # sigma {:.4}",
                    sg[k].to_degrees() * 60.0
                );
            }
            None => {
                let _ = writeln!(s, "boresight_{n}_arcmin = {v:.4}");
            }
        }
    }
    for (k, n) in ["x", "y", "z"].iter().enumerate() {
        let v = c.lever_arm_body_m[k];
        match sig {
            Some(sg) => {
                let _ = writeln!(s, "lever_arm_{n}_m = {v:.4}  # sigma {:.4}", sg[3 + k]);
            }
            None => {
                let _ = writeln!(s, "lever_arm_{n}_m = {v:.4}");
            }
        }
    }
    for (name, m) in [
        ("nominal_mount_M", &c.mount),
        ("body_from_cam", &c.body_from_cam),
    ] {
        let _ = writeln!(s, "# {name} (rows)");
        for r in 0..3 {
            let _ = writeln!(
                s,
                "#   {:+.9} {:+.9} {:+.9}",
                m[(r, 0)],
                m[(r, 1)],
                m[(r, 2)]
            );
        }
    }
    s
}

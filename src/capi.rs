//! The C ABI: target detection in an in-memory 8-bit grey image, and camera files for
//! projection and unprojection (undistortion), for acquisition software written in C, C++ or
//! any language with a C FFI. The header is `include/boresight.h` (generated from this file by
//! cbindgen; the test `capi::header_is_up_to_date` fails when it is stale); the library is
//! `libboresight.so` (`cargo build --release` puts it in `target/release/`).
//!
//! ## Contract
//! - Every function returns a status code (`BS_OK` = 0, else one of the `BS_ERR_*` codes) and
//!   writes its results through out-pointers; on failure, [`bs_last_error_message`] gives a
//!   human-readable message (naming the argument, file, line or key at fault) until the next
//!   `bs_*` call on the same thread. The message is per thread: no global state is shared
//!   between threads.
//! - No Rust panic crosses the boundary: an internal error is caught and reported as
//!   `BS_ERR_INTERNAL`.
//! - Memory returned by the library is freed by the library: detections with
//!   [`bs_detections_free`], cameras with [`bs_camera_free`]. Input buffers are only read during
//!   the call and never kept.
//! - A [`bs_camera`] is immutable after loading: it may be used from several threads at once.
//!
//! ## Conventions
//! - Pixels: OpenCV's convention, the centre of the top-left pixel is (0, 0), x right, y down
//!   (camera files with another origin, COLMAP and Metashape, are converted on loading).
//! - Camera frame: x right, y down, z forward (the point in front of the camera has z > 0).
//! - Unprojection returns normalised coordinates (x/z, y/z) of the ray: what OpenCV's
//!   `undistortPoints` returns without a new camera matrix.
//!
//! ## Colour images: the caller picks the channel
//! The C API detects in one 8-bit grey buffer held by the caller and reads no image files,
//! so it has no counterpart of `boresight detect --channel` and needs none: the caller passes
//! the channel to be measured as the grey buffer ([`bs_detect_u8`] shows how, and what each
//! `--channel` computes).

// The C names (`bs_detection`, …) are the API; Rust naming rules do not apply to them.
#![allow(non_camel_case_types)]

use crate::camera::io::{read_camera, ReadOptions};
use crate::camera::{Camera, LensModel};
use crate::detect::batch::{detect_in_gray, BatchOptions};
use crate::detect::{ChessboardOptions, CodeBook, DetectOptions, DetectionKind, ImageView};
use crate::targets::{Family, Polarity};
use nalgebra::{Point2, Vector3};
use std::cell::RefCell;
use std::ffi::{c_char, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

/// Success.
pub const BS_OK: i32 = 0;
/// A required pointer argument was NULL.
pub const BS_ERR_NULL_POINTER: i32 = 1;
/// An argument is out of range (option value, family name, count, image size or stride).
pub const BS_ERR_INVALID_ARGUMENT: i32 = 2;
/// A file cannot be read or parsed (missing, unknown format, syntax error, bad value).
pub const BS_ERR_FILE: i32 = 3;
/// One or more points could not be projected or unprojected (behind the camera, outside the
/// model's valid region, non-finite); their outputs are NaN, the others are valid.
pub const BS_ERR_POINT: i32 = 4;
/// An internal error (a bug): the call was abandoned, no output was written.
pub const BS_ERR_INTERNAL: i32 = 5;

/// Detection kind: a ring-coded target with a decoded id.
pub const BS_KIND_CODED: i32 = 0;
/// Detection kind: a dot without a code ring (`id` = -1).
pub const BS_KIND_UNCODED: i32 = 1;
/// Detection kind: a chessboard inner corner (`id` = row-major corner index, OpenCV order).
pub const BS_KIND_CHESSBOARD: i32 = 2;
/// Detection kind: a ground mark measured around its predicted position (never produced by
/// `bs_detect_u8`, which has no poses; listed for completeness).
pub const BS_KIND_GROUNDMARK: i32 = 3;

/// Polarity option: detect both black-on-white and white-on-black targets.
pub const BS_POLARITY_ANY: i32 = 0;
/// Polarity option: black dots on white (the usual print).
pub const BS_POLARITY_BLACK_ON_WHITE: i32 = 1;
/// Polarity option: white dots on black (retro-reflective targets).
pub const BS_POLARITY_WHITE_ON_BLACK: i32 = 2;

/// One detection. Pixel coordinates in the OpenCV convention (centre of the top-left pixel at
/// (0, 0)).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct bs_detection {
    /// Target id (1-based as printed) for coded targets, row-major corner index for chessboard
    /// corners, -1 for uncoded dots.
    pub id: i64,
    /// `BS_KIND_CODED`, `BS_KIND_UNCODED` or `BS_KIND_CHESSBOARD`.
    pub kind: i32,
    /// Image of the target centre (eccentricity-corrected for coded targets), px.
    pub x: f64,
    /// See `x`, px.
    pub y: f64,
    /// Standard error of x and of y, px (0 for chessboard corners: no estimate yet).
    pub sigma_px: f64,
    /// Dot radius, px (0 for chessboard corners).
    pub radius_px: f64,
    /// Confidence in 0..1.
    pub confidence: f64,
}

/// What [`bs_detect_u8`] looks for. Fill it with [`bs_detect_options_init`] first (the
/// defaults), then change the fields you need.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct bs_detect_options {
    /// Non-zero: detect ring-coded targets and dots (default 1).
    pub detect_dots: i32,
    /// Coded-target family (`"metashape12"`, `"metashape14"`, `"metashape16"`,
    /// `"metashape20"`, `"aicon12"`, `"aicon14"`); NULL detects dots only, every dot uncoded
    /// (default NULL). Read during the call only.
    pub family: *const c_char,
    /// Non-zero: also report dots without a code ring (default 1).
    pub report_uncoded: i32,
    /// `BS_POLARITY_ANY` (default), `BS_POLARITY_BLACK_ON_WHITE` or `BS_POLARITY_WHITE_ON_BLACK`.
    pub polarity: i32,
    /// Smallest dot radius, px, at least 2 (default 3).
    pub min_dot_radius_px: f64,
    /// Largest dot radius, px, at most 1000 (default 80).
    pub max_dot_radius_px: f64,
    /// Minimum dot/background contrast, 8-bit grey levels, in (0, 255) (default 12).
    pub min_contrast: f64,
    /// Chessboard inner corners per row (OpenCV `patternSize.width`); 0 = no chessboard
    /// (default 0).
    pub chessboard_cols: u32,
    /// Chessboard inner corners per column (OpenCV `patternSize.height`); 0 = no chessboard.
    pub chessboard_rows: u32,
}

/// A loaded camera (opaque): lens model and image size. Immutable; may be shared between
/// threads.
#[derive(Debug)]
pub struct bs_camera {
    camera: Camera,
    model: CString,
}

/// A status code with its message.
struct Failure {
    code: i32,
    message: String,
}

fn fail(code: i32, message: impl Into<String>) -> Failure {
    Failure {
        code,
        message: message.into(),
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(message: &str) {
    // Interior NULs cannot occur in our messages, but a file name could hold one.
    let c = CString::new(message.replace('\0', "\\0")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = c);
}

/// Runs `f`, catching panics, recording the message of a failure for
/// [`bs_last_error_message`] and clearing it on success.
fn guard(f: impl FnOnce() -> Result<(), Failure>) -> i32 {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => {
            set_last_error("");
            BS_OK
        }
        Ok(Err(e)) => {
            set_last_error(&e.message);
            e.code
        }
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            set_last_error(&format!(
                "internal error (please report it as a bug): {what}"
            ));
            BS_ERR_INTERNAL
        }
    }
}

/// The library version, e.g. `"0.1.0"` (static, never freed).
#[no_mangle]
pub extern "C" fn bs_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

/// The message of the last failed `bs_*` call on this thread, or `""` after a successful
/// call. The string belongs to the library and stays valid until the next `bs_*` call on the
/// same thread; copy it to keep it.
#[no_mangle]
pub extern "C" fn bs_last_error_message() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// Fills `options` with the defaults (dots and coded targets without a family, both
/// polarities, dot radius 3–80 px, contrast 12, no chessboard).
///
/// # Safety
/// `options` must be NULL or point to writable memory for one `bs_detect_options`.
#[no_mangle]
pub unsafe extern "C" fn bs_detect_options_init(options: *mut bs_detect_options) -> i32 {
    guard(|| {
        if options.is_null() {
            return Err(fail(BS_ERR_NULL_POINTER, "options is NULL"));
        }
        let d = DetectOptions::default();
        let value = bs_detect_options {
            detect_dots: 1,
            family: std::ptr::null(),
            report_uncoded: i32::from(d.report_uncoded),
            polarity: BS_POLARITY_ANY,
            min_dot_radius_px: d.min_dot_radius_px,
            max_dot_radius_px: d.max_dot_radius_px,
            min_contrast: f64::from(d.min_contrast),
            chessboard_cols: 0,
            chessboard_rows: 0,
        };
        // SAFETY: non-null and writable by the caller's contract.
        unsafe { options.write(value) };
        Ok(())
    })
}

/// The library's batch options from the C options.
///
/// # Safety
/// `o.family` must be NULL or a NUL-terminated string.
unsafe fn batch_options(o: &bs_detect_options) -> Result<BatchOptions, Failure> {
    let invalid = |m: String| fail(BS_ERR_INVALID_ARGUMENT, m);
    let coded = if o.detect_dots != 0 {
        let codebook = if o.family.is_null() {
            None
        } else {
            // SAFETY: NUL-terminated by the caller's contract.
            let name = unsafe { CStr::from_ptr(o.family) };
            let name = name
                .to_str()
                .map_err(|_| invalid("options.family is not UTF-8".into()))?;
            let family =
                Family::from_name(name).map_err(|e| invalid(format!("options.family: {e}")))?;
            Some(CodeBook::from_family(family))
        };
        let polarity = match o.polarity {
            BS_POLARITY_ANY => None,
            BS_POLARITY_BLACK_ON_WHITE => Some(Polarity::BlackOnWhite),
            BS_POLARITY_WHITE_ON_BLACK => Some(Polarity::WhiteOnBlack),
            p => {
                return Err(invalid(format!(
                    "options.polarity = {p}: expected BS_POLARITY_ANY (0), \
                     BS_POLARITY_BLACK_ON_WHITE (1) or BS_POLARITY_WHITE_ON_BLACK (2)"
                )))
            }
        };
        let d = DetectOptions {
            codebook,
            polarity,
            min_dot_radius_px: o.min_dot_radius_px,
            max_dot_radius_px: o.max_dot_radius_px,
            min_contrast: o.min_contrast as f32,
            report_uncoded: o.report_uncoded != 0,
            ..DetectOptions::default()
        };
        d.validate().map_err(|e| invalid(format!("options: {e}")))?;
        Some(d)
    } else {
        None
    };
    let chessboard = match (o.chessboard_cols, o.chessboard_rows) {
        (0, 0) => None,
        (c, r) if c >= 2 && r >= 2 => Some(ChessboardOptions::new(c as usize, r as usize)),
        (c, r) => {
            return Err(invalid(format!(
                "options.chessboard_cols x chessboard_rows = {c} x {r}: expected both 0 \
                 (no chessboard) or both at least 2"
            )))
        }
    };
    Ok(BatchOptions {
        coded,
        chessboard,
        ..BatchOptions::default()
    })
}

fn kind_code(k: DetectionKind) -> i32 {
    match k {
        DetectionKind::Coded => BS_KIND_CODED,
        DetectionKind::Uncoded => BS_KIND_UNCODED,
        DetectionKind::Chessboard => BS_KIND_CHESSBOARD,
        DetectionKind::Groundmark => BS_KIND_GROUNDMARK,
    }
}

/// Detects targets in an 8-bit grey image held in memory: ring-coded targets and dots
/// (`options.detect_dots`), then the inner corners of one chessboard (`options.chessboard_*`).
///
/// Colour frames: the caller picks the channel and passes it as the grey image (there is no
/// channel option; the C API reads no files). For an interleaved 8-bit RGB frame with
/// `rgb_stride` bytes per row, the green channel, as `boresight detect --channel green`
/// measures it (PhotoModeler's default; one channel keeps lateral chromatic aberration out
/// of the centres), is
/// ```c
/// for (size_t r = 0; r < height; r++)
///     for (size_t c = 0; c < width; c++)
///         grey[r * width + c] = rgb[r * rgb_stride + 3 * c + 1]; /* red: + 0, blue: + 2 */
/// rc = bs_detect_u8(grey, width, height, width, &options, &detections, &count);
/// ```
/// (in BGR frames, OpenCV's, green is byte 1 too, red byte 2). `--channel mean` is
/// `(R + G + B + 1) / 3` in integer arithmetic; `--channel luma` (the default) is
/// `(2126 R + 7152 G + 722 B + 5000) / 10000` for PNG and TIFF files (Rec. 709, integer
/// arithmetic) and the file's own Y channel for JPEG. The detections then equal those of
/// `boresight detect --channel C` on a PNG of the same pixels.
///
/// The image is `height` rows of `width` pixels, row `r` starting at `data + r * stride`
/// (`stride >= width` bytes; `data` holds at least `stride * (height - 1) + width` bytes).
/// On success `*out_detections` is an array of `*out_count` detections (NULL when there are
/// none) that the caller frees with [`bs_detections_free`]; coded targets and dots come
/// first, then chessboard corners in OpenCV's order. On failure both outputs are set to
/// NULL and 0.
///
/// # Errors
/// `BS_ERR_NULL_POINTER` for a NULL `data` or out-pointer; `BS_ERR_INVALID_ARGUMENT` for a
/// zero width or height, `stride < width`, or an invalid option (the message names it).
///
/// # Safety
/// `data` must point to at least `stride * (height - 1) + width` readable bytes; `options`
/// must be NULL (defaults) or point to a `bs_detect_options` whose `family` is NULL or a
/// NUL-terminated string; `out_detections` and `out_count` must be writable.
#[no_mangle]
pub unsafe extern "C" fn bs_detect_u8(
    data: *const u8,
    width: usize,
    height: usize,
    stride: usize,
    options: *const bs_detect_options,
    out_detections: *mut *mut bs_detection,
    out_count: *mut usize,
) -> i32 {
    guard(|| {
        if out_detections.is_null() || out_count.is_null() {
            return Err(fail(
                BS_ERR_NULL_POINTER,
                "out_detections or out_count is NULL",
            ));
        }
        // SAFETY: both writable by the caller's contract.
        unsafe {
            out_detections.write(std::ptr::null_mut());
            out_count.write(0);
        }
        if data.is_null() {
            return Err(fail(BS_ERR_NULL_POINTER, "data is NULL"));
        }
        let len = if width == 0 || height == 0 || stride < width {
            0
        } else {
            stride
                .checked_mul(height - 1)
                .and_then(|v| v.checked_add(width))
                .ok_or_else(|| {
                    fail(
                        BS_ERR_INVALID_ARGUMENT,
                        format!("image size {width} x {height} with stride {stride} overflows"),
                    )
                })?
        };
        if len == 0 {
            return Err(fail(
                BS_ERR_INVALID_ARGUMENT,
                format!(
                    "image {width} x {height} with stride {stride}: expected width >= 1, \
                     height >= 1, stride >= width"
                ),
            ));
        }
        let opts = if options.is_null() {
            let mut d = std::mem::MaybeUninit::<bs_detect_options>::uninit();
            // SAFETY: `d` is writable; init always writes it for a non-null pointer.
            unsafe {
                bs_detect_options_init(d.as_mut_ptr());
                d.assume_init()
            }
        } else {
            // SAFETY: readable by the caller's contract.
            unsafe { *options }
        };
        // SAFETY: `family` is NULL or NUL-terminated by the caller's contract.
        let batch = unsafe { batch_options(&opts) }?;
        // SAFETY: `len` bytes readable by the caller's contract.
        let bytes = unsafe { std::slice::from_raw_parts(data, len) };
        let gray = ImageView::U8 {
            data: bytes,
            width,
            height,
            stride,
        }
        // Copied as 8-bit (one byte per pixel; detection never widens it to f32).
        .to_gray_any()
        .map_err(|e| fail(BS_ERR_INVALID_ARGUMENT, e.to_string()))?;
        let result = detect_in_gray(&gray, &batch, Path::new("<buffer>"))
            .map_err(|e| fail(BS_ERR_INVALID_ARGUMENT, e.to_string()))?;
        let dets: Vec<bs_detection> = result
            .targets
            .iter()
            .map(|d| bs_detection {
                id: d.id.map_or(-1, i64::from),
                kind: kind_code(d.kind),
                x: d.x,
                y: d.y,
                sigma_px: d.sigma_px,
                radius_px: d.radius_px,
                confidence: d.confidence,
            })
            .collect();
        let n = dets.len();
        if n > 0 {
            let ptr = Box::into_raw(dets.into_boxed_slice()).cast::<bs_detection>();
            // SAFETY: both writable by the caller's contract.
            unsafe {
                out_detections.write(ptr);
                out_count.write(n);
            }
        }
        Ok(())
    })
}

/// Frees an array returned by [`bs_detect_u8`]. NULL is ignored.
///
/// # Safety
/// `detections` must be NULL or an array returned by `bs_detect_u8` with its `count`, not
/// freed before.
#[no_mangle]
pub unsafe extern "C" fn bs_detections_free(detections: *mut bs_detection, count: usize) {
    if detections.is_null() {
        return;
    }
    // SAFETY: allocated by `bs_detect_u8` as a boxed slice of `count` elements.
    drop(unsafe { Box::from_raw(std::ptr::slice_from_raw_parts_mut(detections, count)) });
}

/// Loads a camera file: OpenCV YAML/XML (and ROS `camera_info`), mrcal `.cameramodel`,
/// Metashape XML, COLMAP `cameras.txt` or boresight JSON, the format detected from the
/// content and extension. `camera_id` picks a camera in a file with several (COLMAP
/// `CAMERA_ID`); pass -1 for a file holding exactly one. A file whose model cannot be held
/// exactly (e.g. Metashape with `B2` skew) is refused. On success `*out_camera` is a camera to
/// free with [`bs_camera_free`]; on failure it is set to NULL.
///
/// # Errors
/// `BS_ERR_NULL_POINTER`; `BS_ERR_INVALID_ARGUMENT` for a path that is not UTF-8 or an id
/// below -1; `BS_ERR_FILE` when the file cannot be read or parsed (the message names the
/// file and the line or key).
///
/// # Safety
/// `path` must be a NUL-terminated string; `out_camera` must be writable.
#[no_mangle]
pub unsafe extern "C" fn bs_camera_load(
    path: *const c_char,
    camera_id: i64,
    out_camera: *mut *mut bs_camera,
) -> i32 {
    guard(|| {
        if out_camera.is_null() {
            return Err(fail(BS_ERR_NULL_POINTER, "out_camera is NULL"));
        }
        // SAFETY: writable by the caller's contract.
        unsafe { out_camera.write(std::ptr::null_mut()) };
        if path.is_null() {
            return Err(fail(BS_ERR_NULL_POINTER, "path is NULL"));
        }
        // SAFETY: NUL-terminated by the caller's contract.
        let path = unsafe { CStr::from_ptr(path) }
            .to_str()
            .map_err(|_| fail(BS_ERR_INVALID_ARGUMENT, "path is not UTF-8"))?;
        let camera_id = match camera_id {
            -1 => None,
            id => Some(u32::try_from(id).map_err(|_| {
                fail(
                    BS_ERR_INVALID_ARGUMENT,
                    format!("camera_id = {id}: expected -1 or 0..=4294967295"),
                )
            })?),
        };
        let opts = ReadOptions {
            allow_lossy: false,
            camera_id,
        };
        let file =
            read_camera(Path::new(path), &opts).map_err(|e| fail(BS_ERR_FILE, format!("{e:#}")))?;
        let model = CString::new(file.camera.lens.model_name()).unwrap_or_default();
        let cam = Box::new(bs_camera {
            camera: file.camera,
            model,
        });
        // SAFETY: writable by the caller's contract.
        unsafe { out_camera.write(Box::into_raw(cam)) };
        Ok(())
    })
}

/// Frees a camera returned by [`bs_camera_load`]. NULL is ignored.
///
/// # Safety
/// `camera` must be NULL or a camera from `bs_camera_load`, not freed before.
#[no_mangle]
pub unsafe extern "C" fn bs_camera_free(camera: *mut bs_camera) {
    if !camera.is_null() {
        // SAFETY: allocated by `bs_camera_load` as a Box.
        drop(unsafe { Box::from_raw(camera) });
    }
}

/// The camera's lens model name (`pinhole`, `opencv4` … `opencv14`, `brown_fraser`,
/// `kannala_brandt`), valid while the camera lives; `""` for a NULL camera.
///
/// # Safety
/// `camera` must be NULL or a live camera from `bs_camera_load`.
#[no_mangle]
pub unsafe extern "C" fn bs_camera_model(camera: *const bs_camera) -> *const c_char {
    // SAFETY: live camera by the caller's contract.
    match unsafe { camera.as_ref() } {
        Some(c) => c.model.as_ptr(),
        None => c"".as_ptr(),
    }
}

/// The camera's image size, px.
///
/// # Errors
/// `BS_ERR_NULL_POINTER` for a NULL argument.
///
/// # Safety
/// `camera` must be NULL or a live camera; `width` and `height` must be NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn bs_camera_image_size(
    camera: *const bs_camera,
    width: *mut u32,
    height: *mut u32,
) -> i32 {
    guard(|| {
        // SAFETY: live camera by the caller's contract.
        let Some(c) = (unsafe { camera.as_ref() }) else {
            return Err(fail(BS_ERR_NULL_POINTER, "camera is NULL"));
        };
        if width.is_null() || height.is_null() {
            return Err(fail(BS_ERR_NULL_POINTER, "width or height is NULL"));
        }
        // SAFETY: writable by the caller's contract.
        unsafe {
            width.write(c.camera.width_px);
            height.write(c.camera.height_px);
        }
        Ok(())
    })
}

/// Shared body of project/unproject: `n` points of `dim_in` values to `n` pixels/rays of 2.
///
/// # Safety
/// As [`bs_camera_project`].
unsafe fn map_points(
    camera: *const bs_camera,
    input: *const f64,
    count: usize,
    output: *mut f64,
    dim_in: usize,
    what: &str,
    f: impl Fn(&Camera, &[f64]) -> Result<[f64; 2], String>,
) -> i32 {
    guard(|| {
        // SAFETY: live camera by the caller's contract.
        let Some(c) = (unsafe { camera.as_ref() }) else {
            return Err(fail(BS_ERR_NULL_POINTER, "camera is NULL"));
        };
        if count == 0 {
            return Ok(());
        }
        if input.is_null() || output.is_null() {
            return Err(fail(BS_ERR_NULL_POINTER, "points or output is NULL"));
        }
        let too_many = || {
            fail(
                BS_ERR_INVALID_ARGUMENT,
                format!("count = {count} is too large"),
            )
        };
        let n_in = count.checked_mul(dim_in).ok_or_else(too_many)?;
        let n_out = count.checked_mul(2).ok_or_else(too_many)?;
        // SAFETY: sizes by the caller's contract; the two arrays may not overlap.
        let (inp, out) = unsafe {
            (
                std::slice::from_raw_parts(input, n_in),
                std::slice::from_raw_parts_mut(output, n_out),
            )
        };
        let mut first_bad: Option<(usize, String)> = None;
        let mut bad = 0usize;
        for (i, (p, q)) in inp
            .chunks_exact(dim_in)
            .zip(out.chunks_exact_mut(2))
            .enumerate()
        {
            match f(&c.camera, p) {
                Ok(v) => q.copy_from_slice(&v),
                Err(e) => {
                    q.copy_from_slice(&[f64::NAN, f64::NAN]);
                    bad += 1;
                    first_bad.get_or_insert((i, e));
                }
            }
        }
        match first_bad {
            None => Ok(()),
            Some((i, e)) => Err(fail(
                BS_ERR_POINT,
                format!("{bad} of {count} points could not be {what}; the first, index {i}: {e}"),
            )),
        }
    })
}

/// Projects `count` points of the camera frame (x right, y down, z forward; `points_cam` holds
/// x, y, z for each point, any unit) to pixels (`out_px` receives u, v for each point, px,
/// OpenCV convention). Inverse of [`bs_camera_unproject`] for points with z > 0.
///
/// # Errors
/// `BS_ERR_NULL_POINTER`; `BS_ERR_POINT` when some points cannot be projected (behind the
/// camera, outside the model's valid region, non-finite): their pixels are NaN, the others
/// are written, and the message names the first failed index.
///
/// # Safety
/// `camera` must be a live camera; `points_cam` must hold `3 * count` readable doubles and
/// `out_px` `2 * count` writable doubles, not overlapping.
#[no_mangle]
pub unsafe extern "C" fn bs_camera_project(
    camera: *const bs_camera,
    points_cam: *const f64,
    count: usize,
    out_px: *mut f64,
) -> i32 {
    // SAFETY: forwarded contract.
    unsafe {
        map_points(camera, points_cam, count, out_px, 3, "projected", |c, p| {
            c.lens
                .project(&Vector3::new(p[0], p[1], p[2]))
                .map(|q| [q.x, q.y])
                .map_err(|e| e.to_string())
        })
    }
}

/// Unprojects (undistorts) `count` pixels (`pixels` holds u, v for each, px, OpenCV
/// convention) to normalised coordinates of their rays (`out_normalised` receives x/z, y/z:
/// the ray is (x/z, y/z, 1) in the camera frame). Inverse of [`bs_camera_project`].
///
/// # Errors
/// `BS_ERR_NULL_POINTER`; `BS_ERR_POINT` when some pixels cannot be unprojected (outside the
/// model's valid region, no convergence, non-finite): their outputs are NaN, the others are
/// written.
///
/// # Safety
/// `camera` must be a live camera; `pixels` must hold `2 * count` readable doubles and
/// `out_normalised` `2 * count` writable doubles, not overlapping.
#[no_mangle]
pub unsafe extern "C" fn bs_camera_unproject(
    camera: *const bs_camera,
    pixels: *const f64,
    count: usize,
    out_normalised: *mut f64,
) -> i32 {
    // SAFETY: forwarded contract.
    unsafe {
        map_points(
            camera,
            pixels,
            count,
            out_normalised,
            2,
            "unprojected",
            |c, q| {
                c.lens
                    .unproject(&Point2::new(q[0], q[1]))
                    .map(|r| [r.x, r.y])
                    .map_err(|e| e.to_string())
            },
        )
    }
}

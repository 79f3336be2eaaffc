/* The C ABI exercised from C: detection in an in-memory 8-bit image with a padded stride,
 * checked against the simulator's truth, and camera loading, projection and unprojection,
 * checked against values computed by the Rust library. Run by tests/capi.rs:
 *
 *   test_capi IMAGE.raw WIDTH HEIGHT STRIDE FAMILY TRUTH.txt CAMERA1 CAMERA2 EXPECTED.txt
 *
 * IMAGE.raw: HEIGHT rows of STRIDE bytes (the first WIDTH are pixels).
 * TRUTH.txt: lines "id x y": true image positions of the coded targets that are fully
 *            visible (not occluded, not cut by the border), px, OpenCV convention.
 * CAMERA1, CAMERA2: the same camera in two file formats.
 * EXPECTED.txt: lines "P X Y Z U V" (camera-frame point and its pixel) and
 *               "U u v x y" (pixel and its normalised ray x/z, y/z), from the Rust library.
 *
 * CHESS.raw ... CORNERS.txt (optional): a chessboard image (as IMAGE.raw), its inner corner
 *            counts, and OpenCV's corners "x y" per line in OpenCV's order.
 *
 * Prints every detection as "DET id kind x y sigma_px radius_px confidence" (%.17g) for the
 * Rust side to compare with the library's own result, then "OK" and exits 0, or prints
 * "FAIL: ..." lines and exits 1. */
#include "boresight.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int failures = 0;

#define CHECK(cond, ...)                                                                      \
    do {                                                                                      \
        if (!(cond)) {                                                                        \
            printf("FAIL: %s:%d: ", __FILE__, __LINE__);                                      \
            printf(__VA_ARGS__);                                                              \
            printf(" [last error: %s]\n", bs_last_error_message());                          \
            failures++;                                                                       \
        }                                                                                     \
    } while (0)

static unsigned char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *buf = malloc(n > 0 ? (size_t)n : 1);
    if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) {
        free(buf);
        buf = NULL;
    }
    fclose(f);
    *len = (size_t)n;
    return buf;
}

typedef struct {
    long id;
    double x, y;
} truth_t;

static void test_detection(const char *raw_path, size_t w, size_t h, size_t stride,
                           const char *family, const char *truth_path) {
    size_t len = 0;
    unsigned char *img = read_file(raw_path, &len);
    CHECK(img != NULL && len == stride * h, "image file %s: %zu bytes", raw_path, len);
    if (!img) return;

    truth_t truth[4096];
    size_t n_truth = 0;
    FILE *t = fopen(truth_path, "r");
    CHECK(t != NULL, "cannot open %s", truth_path);
    if (!t) return;
    while (n_truth < 4096 &&
           fscanf(t, "%ld %lf %lf", &truth[n_truth].id, &truth[n_truth].x, &truth[n_truth].y) == 3)
        n_truth++;
    fclose(t);
    CHECK(n_truth >= 10, "only %zu true targets", n_truth);

    bs_detect_options opts;
    CHECK(bs_detect_options_init(&opts) == BS_OK, "options init");
    CHECK(opts.detect_dots == 1 && opts.min_dot_radius_px == 3.0 && opts.family == NULL,
          "default options");
    opts.family = family;

    bs_detection *dets = NULL;
    size_t n = 0;
    int rc = bs_detect_u8(img, w, h, stride, &opts, &dets, &n);
    CHECK(rc == BS_OK, "bs_detect_u8 returned %d", rc);
    CHECK(strcmp(bs_last_error_message(), "") == 0, "error message after success");

    size_t matched = 0, wrong = 0, coded = 0;
    double max_err = 0.0;
    for (size_t i = 0; i < n; i++) {
        const bs_detection *d = &dets[i];
        printf("DET %lld %d %.17g %.17g %.17g %.17g %.17g\n", (long long)d->id, d->kind, d->x,
               d->y, d->sigma_px, d->radius_px, d->confidence);
        CHECK(d->kind == BS_KIND_CODED || d->kind == BS_KIND_UNCODED, "kind %d", d->kind);
        CHECK(d->confidence >= 0.0 && d->confidence <= 1.0, "confidence %g", d->confidence);
        CHECK(d->sigma_px > 0.0 && d->sigma_px < 1.0, "sigma_px %g", d->sigma_px);
        if (d->kind != BS_KIND_CODED) {
            CHECK(d->id == -1, "uncoded dot with id %lld", (long long)d->id);
            continue;
        }
        coded++;
        int found = 0;
        for (size_t k = 0; k < n_truth; k++) {
            if (truth[k].id != d->id) continue;
            double e = hypot(d->x - truth[k].x, d->y - truth[k].y);
            if (e > max_err) max_err = e;
            found = e < 1.0;
        }
        if (found)
            matched++;
        else
            wrong++;
    }
    printf("detections %zu, coded %zu, matched %zu of %zu true, wrong %zu, max error %.4f px\n",
           n, coded, matched, n_truth, wrong, max_err);
    CHECK(wrong == 0, "%zu coded detections with a wrong id or position", wrong);
    /* The truth holds every visible coded target, down to 2 px dots at grazing angles that
     * cannot be decoded; more than half are. */
    CHECK(matched * 2 > n_truth, "matched only %zu of %zu", matched, n_truth);
    CHECK(max_err < 0.3, "max error %g px", max_err);
    bs_detections_free(dets, n);

    /* Error paths: messages name the problem, outputs are cleared. */
    dets = (bs_detection *)1;
    n = 99;
    rc = bs_detect_u8(img, w, h, w - 1, &opts, &dets, &n);
    CHECK(rc == BS_ERR_INVALID_ARGUMENT && dets == NULL && n == 0, "stride < width: %d", rc);
    CHECK(strstr(bs_last_error_message(), "stride") != NULL, "message names the stride");
    rc = bs_detect_u8(img, 0, h, stride, &opts, &dets, &n);
    CHECK(rc == BS_ERR_INVALID_ARGUMENT, "zero width: %d", rc);
    rc = bs_detect_u8(NULL, w, h, stride, &opts, &dets, &n);
    CHECK(rc == BS_ERR_NULL_POINTER, "NULL data: %d", rc);
    opts.family = "nosuchfamily";
    rc = bs_detect_u8(img, w, h, stride, &opts, &dets, &n);
    CHECK(rc == BS_ERR_INVALID_ARGUMENT && strstr(bs_last_error_message(), "nosuchfamily"),
          "unknown family: %d", rc);
    opts.family = family;
    opts.min_dot_radius_px = 1.0;
    rc = bs_detect_u8(img, w, h, stride, &opts, &dets, &n);
    CHECK(rc == BS_ERR_INVALID_ARGUMENT && strstr(bs_last_error_message(), "min_dot_radius_px"),
          "bad option: %d", rc);
    CHECK(bs_detect_options_init(NULL) == BS_ERR_NULL_POINTER, "init NULL");

    /* A 1x1 image and default options (NULL): no detections, no error. */
    unsigned char one = 128;
    rc = bs_detect_u8(&one, 1, 1, 1, NULL, &dets, &n);
    CHECK(rc == BS_OK && n == 0 && dets == NULL, "1x1 image: %d, %zu", rc, n);
    bs_detections_free(NULL, 0);
    free(img);
}

/* A chessboard with known inner corners (OpenCV's findChessboardCorners + cornerSubPix). */
static void test_chessboard(const char *raw_path, size_t w, size_t h, size_t stride,
                            uint32_t cols, uint32_t rows, const char *corners_path) {
    size_t len = 0;
    unsigned char *img = read_file(raw_path, &len);
    CHECK(img != NULL && len == stride * h, "image file %s: %zu bytes", raw_path, len);
    if (!img) return;
    double ref[2 * 1024];
    size_t n_ref = 0;
    FILE *f = fopen(corners_path, "r");
    CHECK(f != NULL, "cannot open %s", corners_path);
    if (!f) return;
    while (n_ref < 1024 && fscanf(f, "%lf %lf", &ref[2 * n_ref], &ref[2 * n_ref + 1]) == 2) n_ref++;
    fclose(f);

    bs_detect_options opts;
    bs_detect_options_init(&opts);
    opts.detect_dots = 0;
    opts.chessboard_cols = cols;
    opts.chessboard_rows = rows;
    bs_detection *dets = NULL;
    size_t n = 0;
    int rc = bs_detect_u8(img, w, h, stride, &opts, &dets, &n);
    CHECK(rc == BS_OK, "chessboard: %d", rc);
    CHECK(n == (size_t)cols * rows && n == n_ref, "%zu corners, expected %u x %u = %zu", n, cols,
          rows, n_ref);
    double max_err = 0.0;
    for (size_t i = 0; i < n && i < n_ref; i++) {
        CHECK(dets[i].kind == BS_KIND_CHESSBOARD && dets[i].id == (int64_t)i, "corner %zu", i);
        double e = hypot(dets[i].x - ref[2 * i], dets[i].y - ref[2 * i + 1]);
        if (e > max_err) max_err = e;
    }
    printf("chessboard: %zu corners, max difference to OpenCV %.4f px\n", n, max_err);
    CHECK(max_err < 0.2, "corner differs from OpenCV by %g px", max_err);
    bs_detections_free(dets, n);

    opts.chessboard_rows = 1;
    rc = bs_detect_u8(img, w, h, stride, &opts, &dets, &n);
    CHECK(rc == BS_ERR_INVALID_ARGUMENT && strstr(bs_last_error_message(), "chessboard"),
          "1-row chessboard: %d", rc);
    free(img);
}

static void test_camera(const char *camera_path, const char *expected_path) {
    bs_camera *cam = NULL;
    int rc = bs_camera_load(camera_path, -1, &cam);
    CHECK(rc == BS_OK && cam != NULL, "load %s: %d", camera_path, rc);
    if (!cam) return;
    printf("camera model %s\n", bs_camera_model(cam));
    uint32_t w = 0, h = 0;
    CHECK(bs_camera_image_size(cam, &w, &h) == BS_OK && w > 0 && h > 0, "image size");

    FILE *f = fopen(expected_path, "r");
    CHECK(f != NULL, "cannot open %s", expected_path);
    if (!f) return;
    char tag[4];
    size_t n_p = 0, n_u = 0;
    double max_dp = 0.0, max_du = 0.0;
    while (fscanf(f, "%3s", tag) == 1) {
        if (strcmp(tag, "P") == 0) {
            double p[3], q[2], out[2];
            if (fscanf(f, "%lf %lf %lf %lf %lf", &p[0], &p[1], &p[2], &q[0], &q[1]) != 5) break;
            CHECK(bs_camera_project(cam, p, 1, out) == BS_OK, "project");
            double e = hypot(out[0] - q[0], out[1] - q[1]);
            if (e > max_dp) max_dp = e;
            n_p++;
        } else if (strcmp(tag, "U") == 0) {
            double q[2], r[2], out[2];
            if (fscanf(f, "%lf %lf %lf %lf", &q[0], &q[1], &r[0], &r[1]) != 4) break;
            CHECK(bs_camera_unproject(cam, q, 1, out) == BS_OK, "unproject");
            double e = hypot(out[0] - r[0], out[1] - r[1]);
            if (e > max_du) max_du = e;
            n_u++;
        }
    }
    fclose(f);
    printf("camera %s: %zu projections (max diff %.3g px), %zu unprojections (max diff %.3g)\n",
           camera_path, n_p, max_dp, n_u, max_du);
    CHECK(n_p >= 10 && n_u >= 10, "expected values read: %zu %zu", n_p, n_u);
    CHECK(max_dp < 1e-9, "projection differs by %g px", max_dp);
    CHECK(max_du < 1e-12, "unprojection differs by %g", max_du);

    /* A batch with one point behind the camera: BS_ERR_POINT, NaN there, the rest written;
     * unprojecting the projections gives back x/z, y/z. */
    double pts[9] = {0.1, -0.2, 2.0, 0.0, 0.0, -1.0, -0.3, 0.25, 3.0};
    double px[6], back[6];
    rc = bs_camera_project(cam, pts, 3, px);
    CHECK(rc == BS_ERR_POINT, "behind camera: %d", rc);
    CHECK(strstr(bs_last_error_message(), "index 1") != NULL, "message names index 1");
    CHECK(isnan(px[2]) && isnan(px[3]) && !isnan(px[0]) && !isnan(px[4]), "NaN only at 1");
    double ok_px[4] = {px[0], px[1], px[4], px[5]};
    CHECK(bs_camera_unproject(cam, ok_px, 2, back) == BS_OK, "unproject batch");
    CHECK(fabs(back[0] - 0.05) < 1e-10 && fabs(back[1] + 0.1) < 1e-10, "round trip 0: %g %g",
          back[0], back[1]);
    CHECK(fabs(back[2] + 0.1) < 1e-10 && fabs(back[3] - 0.25 / 3.0) < 1e-10,
          "round trip 2: %g %g", back[2], back[3]);
    CHECK(bs_camera_project(cam, pts, 0, px) == BS_OK, "empty batch");
    CHECK(bs_camera_project(NULL, pts, 1, px) == BS_ERR_NULL_POINTER, "NULL camera");
    bs_camera_free(cam);

    /* Loading errors. */
    cam = (bs_camera *)1;
    rc = bs_camera_load("/nonexistent/camera.yml", -1, &cam);
    CHECK(rc == BS_ERR_FILE && cam == NULL, "missing file: %d", rc);
    CHECK(strstr(bs_last_error_message(), "/nonexistent/camera.yml") != NULL,
          "message names the file");
    CHECK(bs_camera_load(NULL, -1, &cam) == BS_ERR_NULL_POINTER, "NULL path");
    CHECK(bs_camera_load(camera_path, -7, &cam) == BS_ERR_INVALID_ARGUMENT, "bad id");
    bs_camera_free(NULL);
}

int main(int argc, char **argv) {
    if (argc != 10 && argc != 17) {
        fprintf(stderr,
                "usage: %s IMAGE.raw WIDTH HEIGHT STRIDE FAMILY TRUTH.txt CAMERA1 CAMERA2 "
                "EXPECTED.txt [CHESS.raw WIDTH HEIGHT STRIDE COLS ROWS CORNERS.txt]\n",
                argv[0]);
        return 2;
    }
    printf("boresight %s\n", bs_version());
    size_t w = strtoul(argv[2], NULL, 10), h = strtoul(argv[3], NULL, 10),
           stride = strtoul(argv[4], NULL, 10);
    test_detection(argv[1], w, h, stride, argv[5], argv[6]);
    test_camera(argv[7], argv[9]);
    test_camera(argv[8], argv[9]);
    if (argc == 17)
        test_chessboard(argv[10], strtoul(argv[11], NULL, 10), strtoul(argv[12], NULL, 10),
                        strtoul(argv[13], NULL, 10), (uint32_t)strtoul(argv[14], NULL, 10),
                        (uint32_t)strtoul(argv[15], NULL, 10), argv[16]);
    if (failures) {
        printf("%d failures\n", failures);
        return 1;
    }
    printf("OK\n");
    return 0;
}

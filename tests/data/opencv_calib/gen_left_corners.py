#!/usr/bin/python3
"""Freeze OpenCV's own chessboard corners and calibrateCamera result for the classic
left01..14.jpg set (13 images, 9x6 inner corners), as OpenCV's python test does.

Run once from this folder with /usr/bin/python3 (cv2 4.6):
    /usr/bin/python3 gen_left_corners.py /work/shared/data/opencv_calib/stereo_chessboard_9x6
Writes left_corners.json (corners, OpenCV pixel convention: centre of top-left pixel = (0,0))
and left_calibrate.json (calibrateCamera with flags 0).
"""
import json
import sys

import cv2
import numpy as np

src = sys.argv[1]
names = ["left%02d.jpg" % i for i in (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14)]
pattern = (9, 6)
objp = np.zeros((9 * 6, 3), np.float32)
objp[:, :2] = np.indices(pattern).T.reshape(-1, 2)
crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.1)
images, objs, imgs = [], [], []
size = None
for n in names:
    g = cv2.imread(src + "/" + n, cv2.IMREAD_GRAYSCALE)
    size = (g.shape[1], g.shape[0])
    ok, c = cv2.findChessboardCorners(g, pattern)
    if not ok:
        raise SystemExit("no board in " + n)
    cv2.cornerSubPix(g, c, (5, 5), (-1, -1), crit)
    c = c.reshape(-1, 2)
    images.append({"name": n, "corners": [[float(x), float(y)] for x, y in c]})
    objs.append(objp)
    imgs.append(c.astype(np.float32))
rms, K, d, rv, tv = cv2.calibrateCamera(objs, imgs, size, None, None, flags=0)
meta = {"opencv_version": cv2.__version__, "pattern_size": list(pattern), "square_size": 1.0,
        "object_points": "(i, j, 0) row-major, i (x) fastest, corner index = j*9 + i",
        "corner_subpix": {"win": [5, 5], "zero_zone": [-1, -1], "criteria": "EPS+COUNT, 30, 0.1"},
        "width": size[0], "height": size[1]}
with open("left_corners.json", "w") as f:
    json.dump({"meta": meta, "images": images}, f, indent=1)
with open("left_calibrate.json", "w") as f:
    json.dump({"opencv_version": cv2.__version__, "flags": 0, "rms": rms,
               "camera_matrix": K.tolist(), "dist_coeffs": d.ravel().tolist(),
               "rvecs": [r.ravel().tolist() for r in rv], "tvecs": [t.ravel().tolist() for t in tv]},
              f, indent=1)
print(rms, K.tolist(), d.ravel().tolist())

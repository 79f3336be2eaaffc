#!/usr/bin/python3
"""Freeze OpenCV's chessboard corners for the left*.jpg set (boresight tests/detect.rs).

Run from this folder with Debian's python3-opencv 4.6:  /usr/bin/python3 gen_opencv_corners.py
For each stereo_chessboard_9x6/leftNN.jpg: cv2.findChessboardCorners(img, (9, 6)) with the
default flags, then cv2.cornerSubPix(img, corners, (5, 5), (-1, -1),
(EPS + COUNT, 30, 0.1)) exactly as OpenCV's modules/python/test/test_calibration.py does.
Writes opencv_left_corners.json: {"opencv": version, "pattern": [9, 6], "images":
{name: [[x, y], ... 54 corners in OpenCV's order]}}, pixel centres at integers.
"""
import json, glob, os
import cv2

out = {"opencv": cv2.__version__, "pattern": [9, 6],
       "call": "findChessboardCorners(img,(9,6)) + cornerSubPix(img,c,(5,5),(-1,-1),(EPS+COUNT,30,0.1))",
       "images": {}}
crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.1)
for path in sorted(glob.glob("stereo_chessboard_9x6/left*.jpg")):
    img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    found, c = cv2.findChessboardCorners(img, (9, 6))
    if not found:
        print("not found", path)
        continue
    c = cv2.cornerSubPix(img, c, (5, 5), (-1, -1), crit)
    out["images"][os.path.basename(path)] = [[float(p[0][0]), float(p[0][1])] for p in c]
with open("opencv_left_corners.json", "w") as f:
    json.dump(out, f, indent=1)
print(len(out["images"]), "images")

#!/usr/bin/python3
"""OpenCV calibrateCamera on the observations written by benches/figueroa.rs.

Usage: opencv_calibrate.py INPUT.json OUTPUT.json

INPUT: {"width", "height", "flags": ["rational", "guess"], "guess": [fx, fy, cx, cy] or null,
        "repeats": n, "object_points": {label: [x, y, z]}, "images": [[[label, x, y], ...], ...]}
OUTPUT: {"opencv_version", "times_s": [...] (wall, calibrateCamera only), "cpu_s": [...], "threads", "rms", "intrinsics": [fx, fy, cx, cy, dist...]}
Run with Debian's /usr/bin/python3 (python3-opencv).
"""
import json
import sys
import time

import cv2
import numpy as np

inp = json.load(open(sys.argv[1]))
obj = {int(k): v for k, v in inp["object_points"].items()}
opts, ipts = [], []
for im in inp["images"]:
    opts.append(np.array([obj[int(l)] for l, _, _ in im], np.float32))
    ipts.append(np.array([[x, y] for _, x, y in im], np.float32))
flags = 0
if "rational" in inp["flags"]:
    flags |= cv2.CALIB_RATIONAL_MODEL
k0, d0 = None, None
if inp.get("guess"):
    fx, fy, cx, cy = inp["guess"]
    flags |= cv2.CALIB_USE_INTRINSIC_GUESS
times, cpu = [], []
for _ in range(int(inp.get("repeats", 1))):
    k0 = None if not inp.get("guess") else np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], np.float64)
    d0 = None if not inp.get("guess") else np.zeros(8 if "rational" in inp["flags"] else 5)
    t, c = time.perf_counter(), time.process_time()
    rms, k, d, _, _ = cv2.calibrateCamera(opts, ipts, (inp["width"], inp["height"]), k0, d0, flags=flags)
    times.append(time.perf_counter() - t)
    cpu.append(time.process_time() - c)
d = d.ravel().tolist()
json.dump({"opencv_version": cv2.__version__, "times_s": times, "cpu_s": cpu, "threads": cv2.getNumThreads(), "rms": rms,
           "intrinsics": [k[0, 0], k[1, 1], k[0, 2], k[1, 2]] + d}, open(sys.argv[2], "w"))

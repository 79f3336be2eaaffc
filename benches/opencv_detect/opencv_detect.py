#!/usr/bin/python3
"""OpenCV peer for benches/detect.rs: dot detection on the same image file.

Pipelines (cv2 4.6, /usr/bin/python3):
  plain:    imread(GRAYSCALE) -> adaptiveThreshold(mean, 51 px block, C = 8, inverted)
            -> findContours(RETR_LIST, CHAIN_APPROX_NONE) -> fitEllipse on every contour of
            >= 8 points, kept if area 20..(2*80)^2 px^2, axis ratio >= 0.3 and contour
            area / ellipse area in 0.8..1.2 (dark, filled, elliptic blobs).
  accurate: plain + a grey-value (intensity-weighted) centroid of each kept dot inside its
            ellipse grown by 1.5x, background = max of that window, weights = bg - I.
No ids: OpenCV has no AICON decoder; the count is of elliptic dark blobs.

Usage: opencv_detect.py IMAGE plain|accurate [REPS]
Prints one line: decode_s, after_decode_s (median over REPS, wall), after_decode_cpu_s (median,
process CPU time of all threads, time.process_time), dots.
Wrap in /usr/bin/time -v with REPS = 1 for whole-process wall time and peak RSS.
"""
import sys
import time

import cv2
import numpy as np


def plain(g):
    bw = cv2.adaptiveThreshold(g, 255, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY_INV, 51, 8)
    contours, _ = cv2.findContours(bw, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    out = []
    for c in contours:
        if len(c) < 8:
            continue
        (cx, cy), (a, b), ang = cv2.fitEllipse(c)
        if not (a > 0 and b > 0):
            continue
        ea = np.pi * a * b / 4.0
        if ea < 20 or ea > (2 * 80) ** 2:
            continue
        if min(a, b) / max(a, b) < 0.3:
            continue
        fill = cv2.contourArea(c) / ea
        if fill < 0.8 or fill > 1.2:
            continue
        out.append((cx, cy, a, b, ang))
    return out


def accurate(g):
    ells = plain(g)
    h, w = g.shape
    out = []
    for cx, cy, a, b, ang in ells:
        r = 0.75 * max(a, b)
        x0, x1 = max(int(cx - r), 0), min(int(cx + r) + 2, w)
        y0, y1 = max(int(cy - r), 0), min(int(cy + r) + 2, h)
        win = g[y0:y1, x0:x1].astype(np.float32)
        if win.size == 0:
            continue
        mask = np.zeros(win.shape, np.uint8)
        cv2.ellipse(mask, ((cx - x0, cy - y0), (1.5 * a, 1.5 * b), ang), 255, -1)
        wt = (win.max() - win) * (mask > 0)
        s = wt.sum()
        if s <= 0:
            continue
        ys, xs = np.mgrid[y0:y1, x0:x1]
        out.append((float((wt * xs).sum() / s), float((wt * ys).sum() / s)))
    return out


def main():
    path, mode = sys.argv[1], sys.argv[2]
    reps = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    fn = {"plain": plain, "accurate": accurate}[mode]
    cv2.setNumThreads(2)
    t0 = time.perf_counter()
    g = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    t1 = time.perf_counter()
    if g is None:
        sys.exit(f"cannot read {path}")
    times = []
    cpus = []
    n = 0
    for _ in range(reps):
        ta = time.perf_counter()
        ca = time.process_time()
        n = len(fn(g))
        times.append(time.perf_counter() - ta)
        cpus.append(time.process_time() - ca)
    times.sort()
    cpus.sort()
    print(f"opencv-{mode} decode_s={t1 - t0:.4f} after_decode_s={times[len(times) // 2]:.4f} "
          f"after_decode_cpu_s={cpus[len(cpus) // 2]:.2f} dots={n}")


if __name__ == "__main__":
    main()

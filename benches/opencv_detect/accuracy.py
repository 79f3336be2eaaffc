#!/usr/bin/python3
"""Centre accuracy of the OpenCV peer (opencv_detect.py) and of `boresight detect` against the
simulator's truth, and their time on a 24-MP frame (task peeracc, issue 4 deliverable 7).

Usage (from the crate root; cv2 4.6 with Debian's /usr/bin/python3):
  cargo bench --bench peeracc_scenes --no-run && cargo build --release --bin boresight
  /usr/bin/python3 benches/opencv_detect/accuracy.py [--dir DIR] [--seeds 21,22] [--reps 5]
      [--time-image IMAGE ...] [--no-time]
DIR (default target/peeracc-scenes) gets the scenes if it has none: the bench binary
`target/release/deps/peeracc_scenes-*` renders the "centre-r5" scenes of
benches/detect_accuracy/scenes.rs (terrestrial cage, every hazard, dot radius ~5-10 px, PSF
sigma 0.8 px, noise 2 DN, 8-bit PNG): two 2400x1600 exposures per seed and one 6000x4000
(24 MP) exposure of the first seed, each with <name>.truth.json. Then:
  - pipelines on every image: OpenCV plain (fitEllipse centre) and accurate (grey-value
    centroid) imported from opencv_detect.py unchanged; the variants defined here
    (`centroid-bg`: a grey-value centroid with a local background level from an annulus,
    weights clipped at 0, window re-centred twice); and
    `target/release/boresight detect` (default options: metashape12, ring eccentricity
    correction; uncoded dots are plain ellipse centres) on the same files;
  - population: cage targets (coded and uncoded) with true dot radius 5-10 px, viewing angle
    <= 60 deg, not cut by the border, not occluded, no other print (target, distractor or
    occluder) within 4 a + its reach (a = semi-major axis), as detect_accuracy's
    crowding rule;
  - matching: the nearest detection within max(0.8 r, 2) px of the true projected centre
    (simulator: OpenCV pixel convention, centre of the top-left pixel (0, 0); cv2 contours
    and our output use the same, so no shift);
  - table: per pipeline, matched / population, centre error |d| RMS, median, 95 %.
  - time on the 24-MP frame (and on each --time-image): decoding, then median over REPS of
    wall (perf_counter) and CPU (process_time, all threads) after decoding for each OpenCV
    pipeline (cv2.setNumThreads(2)); ours from `peeracc_scenes --time IMAGE REPS` (the
    library's load_gray + detect_coded_targets with the CLI's defaults).
Prints Markdown tables.
"""
import argparse
import glob
import json
import math
import os
import subprocess
import sys
import time

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import opencv_detect  # noqa: E402  (the peer, unchanged)

ROOT = os.path.dirname(os.path.dirname(HERE))


# ---------------------------------------------------------------- variants of the peer


def centroid_bg(g, ells=None):
    """Grey-value centroid with a local background estimate.

    For each plain ellipse (centre c, full axes a, b, angle): the background level is the
    median of the annulus 1.6..2.0 x the ellipse (in the ellipse's normalised radius, i.e.
    1.6-2.0 dot radii: inside the quiet zone of a Metashape ring at 2.25 radii); weights =
    max(bg - I, 0) inside 1.45 x the ellipse (the dot plus ~3 sigma of a 0.8 px PSF), so the
    window's flat part adds nothing; the window is re-centred on the centroid twice.
    """
    if ells is None:
        ells = opencv_detect.plain(g)
    h, w = g.shape
    out = []
    for cx, cy, a, b, ang in ells:
        ra, rb = a / 2.0, b / 2.0
        r = 2.05 * max(ra, rb)
        t = math.radians(ang)
        ct, st = math.cos(t), math.sin(t)
        x, y = cx, cy
        ok = True
        for _ in range(3):
            x0, x1 = int(math.floor(x - r)), int(math.ceil(x + r)) + 1
            y0, y1 = int(math.floor(y - r)), int(math.ceil(y + r)) + 1
            if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
                ok = False
                break
            win = g[y0:y1, x0:x1].astype(np.float32)
            xs = np.arange(x0, x1, dtype=np.float32)[None, :] - x
            ys = np.arange(y0, y1, dtype=np.float32)[:, None] - y
            u = (xs * ct + ys * st) / ra
            v = (-xs * st + ys * ct) / rb
            rho = np.sqrt(u * u + v * v)
            ann = (rho >= 1.6) & (rho <= 2.0)
            if not ann.any():
                ok = False
                break
            bg = float(np.median(win[ann]))
            wt = np.clip(bg - win, 0.0, None) * (rho <= 1.45)
            s = float(wt.sum())
            if s <= 0:
                ok = False
                break
            x = float((wt * (xs + x)).sum() / s)
            y = float((wt * (ys + y)).sum() / s)
        if ok:
            out.append((x, y))
    return out


def plain_xy(g):
    return [(cx, cy) for cx, cy, _, _, _ in opencv_detect.plain(g)]


PIPELINES = {
    "OpenCV plain (fitEllipse)": plain_xy,
    "OpenCV accurate (opencv_detect.py centroid)": opencv_detect.accurate,
    "variant centroid-bg": centroid_bg,
}


# ---------------------------------------------------------------- truth and matching


def semi_major(t):
    c = min(max(math.cos(math.radians(t["viewing_angle_deg"])), 0.05), 1.0)
    return t["radius_px"] * 2.0 / (1.0 + c)


def reach(t):
    a = semi_major(t)
    k = t["kind"]
    if k in ("coded", "invalid_code", "other_family", "no_centre_dot", "misprinted_sector"):
        return 3.5 * a
    if k in ("uncoded", "plain_circle"):
        return a
    if k == "occluder":
        return 2.6 * t["radius_px"]
    return 1.5 * t["radius_px"]


def population(truth):
    w, h = truth["width"], truth["height"]
    ts = truth["targets"]
    others = ts + truth["distractors"]
    pop = []
    for t in ts:
        if t["kind"] not in ("coded", "uncoded"):
            continue
        if not (5.0 <= t["radius_px"] <= 10.0 and t["viewing_angle_deg"] <= 60.0):
            continue
        if t["cut_by_border"] or t["occluded"]:
            continue
        a = semi_major(t)
        m = (4.5 if t["kind"] == "coded" else 2.0) * a + 2.0
        if t["x"] < m or t["y"] < m or t["x"] > w - 1 - m or t["y"] > h - 1 - m:
            continue
        crowded = any(
            q is not t and math.hypot(q["x"] - t["x"], q["y"] - t["y"]) < 4.0 * a + reach(q) + 1.0
            for q in others
        )
        if not crowded:
            pop.append(t)
    return pop


def match(pop, xy):
    """Error vectors (dx, dy) of the nearest detection within max(0.8 r, 2) px, or None."""
    if len(xy) == 0:
        return [None] * len(pop)
    arr = np.asarray(xy, np.float64).reshape(-1, 2)
    out = []
    for t in pop:
        d = np.hypot(arr[:, 0] - t["x"], arr[:, 1] - t["y"])
        i = int(np.argmin(d))
        out.append((arr[i, 0] - t["x"], arr[i, 1] - t["y"]) if d[i] <= max(0.8 * t["radius_px"], 2.0) else None)
    return out


def stats(errs):
    e = np.array([math.hypot(*v) for v in errs if v is not None])
    if e.size == 0:
        return float("nan"), float("nan"), float("nan"), 0
    return float(np.sqrt(np.mean(e * e))), float(np.median(e)), float(np.percentile(e, 95)), int(e.size)


# ---------------------------------------------------------------- running


def release_bin(pattern):
    c = [p for p in glob.glob(os.path.join(ROOT, pattern)) if not p.endswith(".d")]
    if not c:
        sys.exit(f"missing {pattern}: build it first (see the usage at the top)")
    return max(c, key=os.path.getmtime)


def ours(pngs, tmp):
    out = os.path.join(tmp, "boresight_detect.json")
    bin_ = os.path.join(ROOT, "target/release/boresight")
    if not os.path.exists(bin_):
        sys.exit("missing target/release/boresight: cargo build --release --bin boresight")
    subprocess.run([bin_, "detect", *pngs, "--out", out, "--force", "-q"], check=True)
    res = json.load(open(out))
    by = {}
    for im in res["images"]:
        by[os.path.basename(im["path"])] = [
            (t["x"], t["y"]) for t in im["targets"] if t["kind"] in ("coded", "uncoded")
        ]
    return by


def time_peer(fn, g, reps):
    walls, cpus, n = [], [], 0
    for _ in range(reps):
        ta, ca = time.perf_counter(), time.process_time()
        n = len(fn(g))
        walls.append(time.perf_counter() - ta)
        cpus.append(time.process_time() - ca)
    return sorted(walls)[len(walls) // 2], sorted(cpus)[len(cpus) // 2], n


def load():
    return os.popen("uptime").read().strip().split("load average:")[-1].strip()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dir", default=os.path.join(ROOT, "target/peeracc-scenes"))
    ap.add_argument("--seeds", default="21,22")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--time-image", action="append", default=[])
    ap.add_argument("--no-time", action="store_true")
    a = ap.parse_args()
    cv2.setNumThreads(2)
    if not glob.glob(os.path.join(a.dir, "*.truth.json")):
        subprocess.run([release_bin("target/release/deps/peeracc_scenes-*"), "--write", a.dir, a.seeds], check=True)
    truths = sorted(glob.glob(os.path.join(a.dir, "*.truth.json")))
    pngs = [t.replace(".truth.json", ".png") for t in truths]
    print(f"# {time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())} nproc={os.cpu_count()} load average {load()}")
    print(f"# {len(pngs)} images in {a.dir}")
    det_ours = ours(pngs, a.dir)
    names = list(PIPELINES) + ["boresight detect"]
    errs = {n: {"all": [], "coded": [], "uncoded": []} for n in names}
    n_pop = {"all": 0, "coded": 0, "uncoded": 0}
    for tp, png in zip(truths, pngs):
        truth = json.load(open(tp))
        pop = population(truth)
        g = cv2.imread(png, cv2.IMREAD_GRAYSCALE)
        for n in names:
            xy = det_ours[os.path.basename(png)] if n == "boresight detect" else PIPELINES[n](g)
            for t, e in zip(pop, match(pop, xy)):
                errs[n]["all"].append(e)
                errs[n][t["kind"]].append(e)
        for t in pop:
            n_pop["all"] += 1
            n_pop[t["kind"]] += 1
    print()
    print("| pipeline | matched / population | centre RMS px | median px | 95 % px "
          "| coded: matched, RMS px | uncoded: matched, RMS px |")
    print("|---|---|---|---|---|---|---|")
    for n in names:
        rms, med, p95, m = stats(errs[n]["all"])
        _, _, _, mc = rc = stats(errs[n]["coded"])
        _, _, _, mu = ru = stats(errs[n]["uncoded"])
        print(f"| {n} | {m} / {n_pop['all']} | {rms:.4f} | {med:.4f} | {p95:.4f} "
              f"| {mc} / {n_pop['coded']}, {rc[0]:.4f} | {mu} / {n_pop['uncoded']}, {ru[0]:.4f} |")
    if a.no_time:
        return
    images = [p for p in pngs if "big24mp" in os.path.basename(p)] + a.time_image
    scenes_bin = release_bin("target/release/deps/peeracc_scenes-*")
    for img in images:
        print()
        print(f"## time: {os.path.relpath(img, ROOT)}, median of {a.reps}, load average before {load()}")
        print("| pipeline | decode s | after decoding: wall s | after decoding: CPU s | found |")
        print("|---|---|---|---|---|")
        r = subprocess.run([scenes_bin, "--time", img, str(a.reps)], check=True, capture_output=True, text=True)
        kv = dict(f.split("=") for f in r.stdout.split()[1:])
        print(f"| boresight (load_gray + detect_coded_targets) | {float(kv['decode_s']):.3f} | {float(kv['after_decode_s']):.3f} "
              f"| {float(kv['after_decode_cpu_s']):.2f} | {kv['targets']} |")
        t0 = time.perf_counter()
        g = cv2.imread(img, cv2.IMREAD_GRAYSCALE)
        dec = time.perf_counter() - t0
        for n, fn in PIPELINES.items():
            wall, cpu, cnt = time_peer(fn, g, a.reps)
            print(f"| {n} | {dec:.3f} | {wall:.3f} | {cpu:.2f} | {cnt} |")
        print(f"(load average after {load()})")


if __name__ == "__main__":
    main()

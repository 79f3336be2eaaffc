#!/usr/bin/python3
"""Freezes mrcal.projection_diff outputs for tests/compare.rs.

Run from the crate root with Debian's mrcal 2.2:  /usr/bin/python3 tests/data/compare/gen.py
Writes tests/data/compare/*.cameramodel (perturbed models) and tests/data/compare/reference.json.

Every case calls
    mrcal.projection_diff((A, B), gridn_width=GW, gridn_height=GH,
                          intrinsics_only=IO, distance=None,
                          use_uncertainties=False, focus_radius=FR)
i.e. observations at infinity (a rotation-only fit), no uncertainty weighting (the figueroa
model carries optimization_inputs; boresight never weights by uncertainty), focus centre the
imager centre. FR = -1 is mrcal's default min(W,H)/6. "intrinsics_only" (identity Rt10) is
what boresight does for --focus-radius 0.
"""
import json
import os
import sys

import numpy as np
import mrcal

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.dirname(HERE)


def perturbed(model, d_intrinsics, name):
    lensmodel, intr = model.intrinsics()
    intr = intr.copy() + np.asarray(d_intrinsics, dtype=float)
    m = mrcal.cameramodel(intrinsics=(lensmodel, intr), imagersize=model.imagersize())
    path = os.path.join(HERE, name)
    m.write(path, note="perturbed copy written by tests/data/compare/gen.py, mrcal 2.2")
    return m, os.path.relpath(path, DATA)


def load(rel):
    return mrcal.cameramodel(os.path.join(DATA, rel)), rel


def case(name, a, b, gw=60, gh=None, fr=-1.0, intrinsics_only=False):
    (ma, pa), (mb, pb) = a, b
    np.random.seed(0)  # implied_Rt10__from_unprojections starts from a random rotation
    difflen, diff, q0, rt10 = mrcal.projection_diff(
        (ma, mb), gridn_width=gw, gridn_height=gh, intrinsics_only=intrinsics_only,
        distance=None, use_uncertainties=False, focus_radius=fr)
    nan = lambda x: None if not np.isfinite(x) else float("%.10g" % x)
    return dict(
        name=name, a=pa, b=pb, gridn_width=gw, gridn_height=gh,
        focus_radius=(None if fr < 0 else fr), intrinsics_only=intrinsics_only,
        grid_shape=list(difflen.shape),
        r10=mrcal.r_from_R(rt10[:3, :]).tolist(),
        # the grid of mrcal.sample_imager, kept for the first case only (size)
        q0=[[float(v) for v in q] for q in q0.reshape(-1, 2)] if name == "figueroa_perturbed" else None,
        diff=[[nan(v) for v in d] for d in diff.reshape(-1, 2)],
        mean_px=float(np.nanmean(difflen)),
        rms_px=float(np.sqrt(np.nanmean(difflen ** 2))),
        max_px=float(np.nanmax(difflen)),
    )


fig = load("mrcal/opencv8-0.cameramodel")
o4 = load("mrcal/built-opencv4.mrcal22.cameramodel")
ph = load("mrcal/built-pinhole.mrcal22.cameramodel")

fig_p = perturbed(fig[0], [2.0, -1.5, 3.0, -2.0, 0.002, -0.001, 2e-5, -1e-5, 1e-5, 0.003, 0.001, 0.0],
                  "figueroa-opencv8-perturbed.cameramodel")
o4_p = perturbed(o4[0], [1.5, 0.5, -4.0, 2.5, 0.004, -0.003, 1e-4, -5e-5],
                 "built-opencv4-perturbed.cameramodel")
ph_cx = perturbed(ph[0], [0.0, 0.0, 6.0, -4.0], "built-pinhole-ppshift.cameramodel")
ph_f = perturbed(ph[0], [8.0, 8.0, 0.0, 0.0], "built-pinhole-focal.cameramodel")

# A different model family on the same imager: OPENCV4 built from the pinhole + distortion.
lm, intr = ph[0].intrinsics()
m = mrcal.cameramodel(intrinsics=("LENSMODEL_OPENCV4", np.r_[intr, [-0.05, 0.01, 2e-4, -1e-4]]),
                      imagersize=ph[0].imagersize())
p = os.path.join(HERE, "built-pinhole-as-opencv4.cameramodel")
m.write(p, note="written by tests/data/compare/gen.py, mrcal 2.2")
ph_o4 = (m, os.path.relpath(p, DATA))

cases = [
    case("figueroa_perturbed", fig, fig_p),
    case("figueroa_perturbed_gridn30_r800", fig, fig_p, gw=30, fr=800.0),
    case("opencv4_perturbed", o4, o4_p),
    case("opencv4_perturbed_nofit", o4, o4_p, fr=0.0, intrinsics_only=True),
    case("pinhole_ppshift", ph, ph_cx),
    case("pinhole_focal", ph, ph_f, gw=40, gh=25),
    case("pinhole_vs_opencv4", ph, ph_o4),
]
out = dict(
    generator="tests/data/compare/gen.py",
    mrcal_version="2.2 (Debian python3-mrcal)",
    numpy_version=np.__version__,
    pixel_convention="centre of the top-left pixel at (0,0); grids row-major, top row first",
    cases=cases,
)
with open(os.path.join(HERE, "reference.json"), "w") as f:
    json.dump(out, f, separators=(',', ':'))
    f.write("\n")
for c in cases:
    print(c["name"], c["grid_shape"], "mean", c["mean_px"], "max", c["max_px"], "r10", c["r10"])

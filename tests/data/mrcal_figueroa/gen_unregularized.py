#!/usr/bin/python3
"""Re-solves mrcal's figueroa problem with mrcal itself, with and without its regularisation.

Run with Debian's /usr/bin/python3 (python3-mrcal 2.2) and OPENBLAS_NUM_THREADS=1, from this folder:
    OPENBLAS_NUM_THREADS=1 /usr/bin/python3 gen_unregularized.py ../mrcal/opencv8-0.cameramodel > mrcal_resolved.json
Starts from the stored optimization_inputs (the stored solution), outlier rejection off, every
other setting as stored; writes the solved intrinsics, warp and RMS of both solves, and mrcal's own
projection difference of each to the stored model (use_uncertainties=False, default grid/focus).
"""
import json
import sys

import mrcal
import numpy as np

m = mrcal.cameramodel(sys.argv[1])
oi = m.optimization_inputs()
out = {"mrcal_version": getattr(mrcal, "__version__", "2.2 (Debian python3-mrcal 2.2-4+b1)"),
       "source": "opencv8-0.cameramodel optimization_inputs", "solves": {}}
for reg in (True, False):
    o = dict(oi)
    o["do_apply_outlier_rejection"] = False
    o["do_apply_regularization"] = reg
    o["verbose"] = False
    st = mrcal.optimize(**o)
    m2 = mrcal.cameramodel(optimization_inputs=o, icam_intrinsics=0)
    diff = mrcal.projection_diff((m, m2), use_uncertainties=False)[0]
    out["solves"]["regularized" if reg else "unregularized"] = {
        "intrinsics": [float(x) for x in o["intrinsics"][0]],
        "calobject_warp": [float(x) for x in o["calobject_warp"]],
        "rms_reproj_error__pixels": float(st["rms_reproj_error__pixels"]),
        "projection_diff_to_stored_mean_px": float(np.nanmean(diff)),
        "projection_diff_to_stored_max_px": float(np.nanmax(diff)),
    }
json.dump(out, sys.stdout, indent=1)
print()

"""OpenCV's camera calibration on a weldsight target set, beside weldsight's
(`weldsight calibrate camera`) and the set's truth (issue 16's comparison).

OpenCV runs its own chain: findChessboardCorners (adaptive threshold,
normalise) and cornerSubPix (11×11 window), then calibrateCamera with the
same five coefficients k1 k2 p1 p2 k3 (no flags). Both results are judged
the same way against the truth: the pixel map difference over a 16 px grid
of the image, each grid pixel taken through the truth's undistortion to its
ray and projected back with the estimate (mean and max, px). This is not
weldsight's error field of FORMATS.md §5 (which also lets the estimate's
extrinsics absorb what they can); it is a plain, stricter figure that
treats both estimates alike.

Usage:
  target/fasttest/weldsight simulate target --count 20 --seed 7 --out /tmp/t7
  target/fasttest/weldsight calibrate camera /tmp/t7 --out /tmp/t7-ws.toml
  python3 -m pip install opencv-python-headless numpy
  python3 benches/opencv_calib_compare.py /tmp/t7 /tmp/t7-ws.toml
Prints one line per estimate (frames used, RMS reprojection error, fx fy cx
cy, k1 k2 p1 p2 k3, the pixel map difference) and the wall time of each.
"""
import glob
import os
import sys
import time
import tomllib

import cv2
import numpy as np

GRID_PX = 16
# cornerSubPix half-window (px): OpenCV's sample uses 11, too wide for these boards' 15–25 px squares
# (it reaches the next corners); overridden by the third argument.
WIN = int(sys.argv[3]) if len(sys.argv) > 3 else 7


def camera(path):
    with open(path, "rb") as f:
        c = tomllib.load(f)["camera"]
    k = np.array([[c["fx"], 0, c["cx"]], [0, c["fy"], c["cy"]], [0, 0, 1]], dtype=np.float64)
    d = np.zeros(5)
    d[: len(c.get("distortion", []))] = c.get("distortion", [])[:5]
    return k, d, (int(c["width"]), int(c["height"]))


def map_difference(truth, est, size):
    (kt, dt), (ke, de) = truth, est
    w, h = size
    us, vs = np.meshgrid(np.arange(0, w, GRID_PX, dtype=np.float64), np.arange(0, h, GRID_PX, dtype=np.float64))
    px = np.stack([us.ravel(), vs.ravel()], axis=1).reshape(-1, 1, 2)
    rays = cv2.undistortPoints(px, kt, dt).reshape(-1, 2)
    pts = np.hstack([rays, np.ones((len(rays), 1))])
    back, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), ke, de)
    err = np.linalg.norm(back.reshape(-1, 2) - px.reshape(-1, 2), axis=1)
    return err.mean(), err.max()


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    d, ws_calib = sys.argv[1], sys.argv[2]
    with open(os.path.join(d, "target.toml"), "rb") as f:
        t = tomllib.load(f)
    (nx, ny), sq = t["inner_corners"], t["square_mm"]
    obj = np.zeros((nx * ny, 3), np.float32)
    obj[:, :2] = np.mgrid[0:nx, 0:ny].T.reshape(-1, 2) * sq
    kt, dt, size = camera(os.path.join(d, "truth-calib.toml"))
    start = time.perf_counter()
    objs, imgs, skipped = [], [], 0
    frames = sorted(glob.glob(os.path.join(d, "*_ambient.png")) + glob.glob(os.path.join(d, "*_ambient.jpg")))
    for p in frames:
        g = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
        ok, c = cv2.findChessboardCorners(g, (nx, ny), cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not ok:
            skipped += 1
            continue
        c = cv2.cornerSubPix(g, c, (WIN, WIN), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4))
        objs.append(obj)
        imgs.append(c)
    if len(imgs) < 3:
        sys.exit(f"OpenCV found the board in {len(imgs)} of {len(frames)} frames")
    rms, k, dist, _, _ = cv2.calibrateCamera(objs, imgs, size, None, None)
    cv_s = time.perf_counter() - start
    dist = dist.ravel()[:5]
    kw, dw, _ = camera(ws_calib)

    def line(name, used, rms_px, k, dd, secs):
        mean, mx = map_difference((kt, dt), (k, dd), size)
        coeffs = " ".join(f"{x:+.5f}" for x in dd)
        rms_txt = f"rms {rms_px:.4f} px, " if rms_px is not None else ""
        print(
            f"{name:>9}: {used} frames, {rms_txt}fx {k[0, 0]:.3f} fy {k[1, 1]:.3f} cx {k[0, 2]:.3f} cy {k[1, 2]:.3f}, "
            f"k {coeffs}; pixel map vs truth mean {mean:.4f} px, max {mx:.4f} px{secs}"
        )

    line("truth", len(frames), None, kt, dt, "")
    line("OpenCV", len(imgs), rms, k, dist, f"; {cv_s:.2f} s ({skipped} frames without the board)")
    line("weldsight", "(calibrate camera says how many)", None, kw, dw, "")


if __name__ == "__main__":
    main()

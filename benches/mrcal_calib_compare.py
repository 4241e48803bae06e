"""mrcal's camera calibration on weldsight's corners, beside weldsight's, both
judged by the error field of FORMATS.md §5 against the set's truth (issue
16's comparison).

weldsight calibrates the set and writes the corners it detected in mrcal's
corners file (`calibrate camera --corners`); `mrcal-calibrate-cameras` then
solves on those same corners with `LENSMODEL_OPENCV5` (the same five
coefficients k1 k2 p1 p2 k3), its own outlier rejection and board-warp
estimate, seeded with weldsight's focal length (the glob `*`: every frame of
the corners file). mrcal's intrinsics are
written as an OpenCV FileStorage YAML, which weldsight reads, and both
estimates are judged by the same code (`weldsight evaluate calibration`).

Usage (Debian's mrcal, run by the system Python that has its module):
  apt-get install mrcal python3-mrcal
  target/fasttest/weldsight simulate target --count 20 --seed 7 --out /tmp/t7
  /usr/bin/python3 benches/mrcal_calib_compare.py target/fasttest/weldsight /tmp/t7 [/tmp/t8 ...]
Prints, per set: frames used, RMS reprojection error, outliers, the error
field (mean / max px) and the wall time of each calibration.
"""
import json
import os
import subprocess
import sys
import tempfile
import time
import tomllib

import mrcal


def run(cmd, cwd=None):
    t = time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
    return p.stdout + p.stderr, time.perf_counter() - t


def judge(ws, calib, truth):
    out, _ = run([ws, "evaluate", "calibration", calib, "--truth", truth, "--format", "json"])
    j = json.loads(out.strip().splitlines()[-1])
    return j["mean_px"], j["max_px"]


def opencv_yaml(intrinsics, size, path):
    fx, fy, cx, cy, k1, k2, p1, p2, k3 = intrinsics
    with open(path, "w") as f:
        f.write(
            "%YAML:1.0\n---\n"
            f"image_width: {size[0]}\nimage_height: {size[1]}\n"
            "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
            f"   data: [ {fx!r}, 0., {cx!r}, 0., {fy!r}, {cy!r}, 0., 0., 1. ]\n"
            "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n"
            f"   data: [ {k1!r}, {k2!r}, {p1!r}, {p2!r}, {k3!r} ]\n"
        )


def compare(ws, d):
    with open(os.path.join(d, "target.toml"), "rb") as f:
        t = tomllib.load(f)
    nx, ny = t["inner_corners"]
    square = t["square_mm"]
    truth = os.path.join(d, "truth-calib.toml")
    work = tempfile.mkdtemp(prefix="mrcal-compare-")
    ws_calib, corners = os.path.join(work, "ws.toml"), os.path.join(work, "corners.vnl")
    out, ws_s = run([ws, "calibrate", "camera", d, "--out", ws_calib, "--corners", corners, "--format", "json"])
    summary = json.loads(out.strip().splitlines()[-1])
    fx = summary["camera"]["fx"]
    mr_out = os.path.join(work, "mrcal")
    os.makedirs(mr_out)
    log, mr_s = run(
        ["mrcal-calibrate-cameras", "--corners-cache", corners, "--lensmodel", "LENSMODEL_OPENCV5",
         "--focal", str(int(fx)), "--object-spacing", str(square), "--object-width-n", str(nx),
         "--object-height-n", str(ny), "--outdir", mr_out, "*"],
        cwd=d,
    )
    model = mrcal.cameramodel(os.path.join(mr_out, "camera-0.cameramodel"))
    lens, intr = model.intrinsics()
    assert lens == "LENSMODEL_OPENCV5", lens
    size = [int(v) for v in model.imagersize()]
    mr_yaml = os.path.join(work, "mrcal.yml")
    opencv_yaml([float(v) for v in intr], size, mr_yaml)
    used = model.optimization_inputs()["observations_board"].shape[0]
    # The last solve's RMS (the first lines are the seeding solves').
    rms_lines = [l.split(":")[1].strip() for l in log.splitlines() if l.startswith("## RMS error")]
    mr_rms = rms_lines[-1] if rms_lines else "nan"
    mr_out_line = next((l for l in log.splitlines() if l.startswith("Noutliers")), "")
    ws_field, mr_field = judge(ws, ws_calib, truth), judge(ws, mr_yaml, truth)
    name = os.path.basename(os.path.normpath(d))
    print(f"{name} {size[0]}x{size[1]}:")
    print(
        f"  weldsight: {len(summary['frames'])} frames, RMS {summary['rms_px']:.4f} px, "
        f"{summary['outliers']} outliers, error field {ws_field[0]:.4f} / {ws_field[1]:.4f} px "
        f"(expected from its corner noise {summary['expected_error_px']['mean']:.4f} / "
        f"{summary['expected_error_px']['max']:.4f}), {ws_s:.2f} s "
        f"(calibration {summary['seconds']['total']:.2f} s)"
    )
    print(
        f"  mrcal:     {used} frames, RMS {float(mr_rms):.4f} px, {mr_out_line.split(':')[1].split(',')[0].strip() if mr_out_line else '?'}, "
        f"error field {mr_field[0]:.4f} / {mr_field[1]:.4f} px, {mr_s:.2f} s"
    )


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    for d in sys.argv[2:]:
        compare(sys.argv[1], d)


if __name__ == "__main__":
    main()

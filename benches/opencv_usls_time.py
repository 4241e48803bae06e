"""OpenCV's time for the paper's USLS groove steps (Zeng et al. 2016 §2.2) on
the frames `cargo bench --bench narrow_butt` uses, for comparison with
weldsight's `usls_paper_full_frame` / `usls_paper_roi` (the same steps) and
its default `usls_first_full_frame` / `usls_roi_tracking`.

The steps, with weldsight's paper-chain parameters: Gaussian blur σ 1.4 and
Canny (40, 100, L2 gradient), closing with a 41×41 square (radius 20),
holes filled from the border, 8-connected components, the five largest of at
least 600 px, minimum area-to-perimeter ratio (perimeter: region pixels with
a 4-neighbour outside), the region's mid-span per row. On the first frame
the whole image, then a half-size ROI centred on the groove found.

Usage:
  target/fasttest/weldsight simulate narrow-butt --frames 4 --seed 11 --out /tmp/nb11
  python3 -m pip install opencv-python-headless numpy
  python3 benches/opencv_usls_time.py /tmp/nb11 [REPEATS]
Prints median milliseconds per frame, single thread (cv2.setNumThreads(1))
and with OpenCV's default threads.
"""
import json
import os
import statistics
import sys
import time

import cv2
import numpy as np


def usls_frame(d):
    for name in sorted(os.listdir(d)):
        if name.endswith(".json") and name != "calib.json":
            with open(os.path.join(d, name)) as f:
                side = json.load(f)
            if side.get("light") == "usls":
                png = os.path.join(d, name[:-5] + ".png")
                img = cv2.imread(png, cv2.IMREAD_UNCHANGED)
                if img.dtype == np.uint16:
                    img = (img.astype(np.float32) / 257.0 + 0.5).astype(np.uint8)
                return img, side
    sys.exit(f"{d}: no USLS frame (sidecar light = usls)")


KERNEL = cv2.getStructuringElement(cv2.MORPH_RECT, (41, 41))
CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


def groove(img):
    """The paper's chain on one (cropped) frame: the groove's centre per row."""
    blur = cv2.GaussianBlur(img, (0, 0), 1.4)
    edges = cv2.Canny(blur, 40, 100, L2gradient=True)
    closed = cv2.morphologyEx(edges, cv2.MORPH_CLOSE, KERNEL, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    # Holes: background not reached from the border.
    h, w = closed.shape
    padded = cv2.copyMakeBorder(closed, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    mask = np.zeros((h + 4, w + 4), np.uint8)
    cv2.floodFill(padded, mask, (0, 0), 255)
    filled = closed | cv2.bitwise_not(padded[1:-1, 1:-1])
    n, labels, stats, _ = cv2.connectedComponentsWithStats(filled, connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    order = [i + 1 for i in np.argsort(-areas, kind="stable") if areas[i] >= 600][:5]
    if not order:
        return None
    inner = cv2.erode(filled, CROSS, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    boundary = labels[(filled > 0) & (inner == 0)]
    perim = np.bincount(boundary, minlength=n)
    best = min(order, key=lambda l: stats[l, cv2.CC_STAT_AREA] / max(perim[l], 1))
    region = labels == best
    rows = np.flatnonzero(region.any(axis=1))
    first = region.argmax(axis=1)
    last = w - 1 - region[:, ::-1].argmax(axis=1)
    return rows, (first[rows] + last[rows]) / 2.0


def median_ms(f, repeats):
    f()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    img, side = usls_frame(sys.argv[1])
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 50
    h, w = img.shape
    found = groove(img)
    if found is None:
        sys.exit("OpenCV's chain found no groove on the full frame")
    rows, centres = found
    u = float(np.median(centres))
    # Half-size ROI centred on the groove, as the tracker keeps it.
    rw, rh = w // 2, h // 2
    u0 = int(min(max(u - rw / 2, 0), w - rw))
    v0 = (h - rh) // 2
    roi = img[v0 : v0 + rh, u0 : u0 + rw]
    truth = side.get("truth", {}).get("groove_u_px")
    if truth:
        err = [abs(c - truth[r]) for r, c in zip(rows, centres) if r < len(truth)]
        print(f"OpenCV {cv2.__version__}, {w}x{h}: groove centre error vs truth, median {statistics.median(err):.2f} px, max {max(err):.2f} px over {len(err)} rows")
    for threads, label in ((1, "single thread"), (-1, "default threads")):
        cv2.setNumThreads(threads)
        full = median_ms(lambda: groove(img), repeats)
        part = median_ms(lambda: groove(roi), repeats)
        print(f"OpenCV paper chain ({label}, {cv2.getNumThreads()} threads): full frame {full:.2f} ms, half-size ROI {part:.2f} ms")


if __name__ == "__main__":
    main()

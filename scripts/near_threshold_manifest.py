#!/usr/bin/env python3
"""Builds a training manifest (FORMATS.md §3) rich in joints near the
alignment threshold, from simulated butt-joint directories with sidecar truth.

Every capture with LO <= |misalignment| <= HI from any directory is taken,
and the rest of COUNT is drawn (seeded) from the other captures of the
--far directories. Paths in the manifest are relative to its directory.

    python3 scripts/near_threshold_manifest.py --out train/manifest.csv \
        --near tr_9500 ... tr_9521 --far tr_9500 ... tr_9507 --count 4000 --seed 0
"""
import argparse, glob, json, os, random, sys


def captures(d):
    for side in sorted(glob.glob(os.path.join(d, "joint_*.json"))):
        truth = json.load(open(side))["truth"]
        images = [p for p in glob.glob(side[:-5] + ".*") if not p.endswith(".json")]
        if len(images) != 1:
            sys.exit(f"{side}: expected one image beside the sidecar, found {len(images)}")
        yield images[0], truth


def main():
    a = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument("--out", required=True)
    a.add_argument("--near", nargs="+", required=True, help="directories whose near-threshold captures are all taken")
    a.add_argument("--far", nargs="+", required=True, help="directories the other captures are drawn from")
    a.add_argument("--count", type=int, default=4000)
    a.add_argument("--lo", type=float, default=0.75)
    a.add_argument("--hi", type=float, default=1.25)
    a.add_argument("--seed", type=int, default=0)
    o = a.parse_args()
    random.seed(o.seed)
    root = os.path.dirname(os.path.abspath(o.out))
    near_set = set()
    near, far = [], []
    for d in dict.fromkeys(o.near + o.far):
        for img, t in captures(d):
            is_near = o.lo <= abs(t["misalignment_mm"]) <= o.hi
            row = (os.path.relpath(os.path.abspath(img), root), t["label"])
            if is_near and d in o.near:
                near.append(row)
            elif not is_near and d in o.far:
                far.append(row)
    if len(near) > o.count:
        sys.exit(f"{len(near)} near-threshold captures, more than --count {o.count}")
    if len(far) < o.count - len(near):
        sys.exit(f"only {len(far)} other captures for {o.count - len(near)} places")
    pick = near + random.sample(far, o.count - len(near))
    random.shuffle(pick)
    with open(o.out, "w") as f:
        f.write("path,label\n")
        for p, l in pick:
            f.write(f"{p},{l}\n")
    print(f"{o.out}: {len(pick)} captures, {len(near)} with {o.lo} <= |m| <= {o.hi}")


if __name__ == "__main__":
    main()

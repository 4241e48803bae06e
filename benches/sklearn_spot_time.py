"""scikit-learn's time for the spot-weld ensemble's 8 machines (3 gates, 5
one-against-one) on the rows `WELDSIGHT_SPOT_ROWS=FILE cargo bench --bench
spot` writes, with the same standardisation, kernel, C and Lin-Wang
memberships as sample_weight. Usage: python3 benches/sklearn_spot_time.py FILE [N]."""
import sys, time
import numpy as np
from sklearn.svm import SVC
rows = [l.strip().split(",") for l in open(sys.argv[1])]
n = int(sys.argv[2]) if len(sys.argv) > 2 else len(rows)
rows = rows[:n]
y = np.array([r[0] for r in rows]); x = np.array([[float(v) for v in r[1:]] for r in rows])
x = (x - x.mean(0)) / np.where(x.std(0) > 1e-12, x.std(0), 1.0)
groups = [["deformed", "skidding"], ["normal", "expulsion"], ["blowhole", "pitting", "crack"]]
def memb(x, t):
    s = np.ones(len(t))
    for c in (1, -1):
        idx = t == c; d = np.linalg.norm(x[idx] - x[idx].mean(0), axis=1); s[idx] = np.clip(1 - d / (d.max() + 0.1), 1e-3, 1)
    return s
jobs = []
for g in groups:
    jobs.append((x, np.where(np.isin(y, g), 1, -1)))
    for i in range(len(g)):
        for j in range(i + 1, len(g)):
            m = np.isin(y, [g[i], g[j]]); jobs.append((x[m], np.where(y[m] == g[i], 1, -1)))
t = time.perf_counter()
for xs, ys in jobs:
    SVC(C=10, kernel="rbf", gamma=1 / x.shape[1]).fit(xs, ys, sample_weight=memb(xs, ys))
print(f"scikit-learn: {len(rows)} rows, 8 machines, {time.perf_counter() - t:.3f} s (single thread)")

"""Reference for weldsight's FSVM parity test: scikit-learn's SVC with
sample_weight (C_i = C * s_i) on the data the test wrote. Reads train.csv
(y, s, x...) and test.csv (x...), prints one decision value per test row."""
import sys

import numpy as np
from sklearn.svm import SVC

d = sys.argv[1]
c, gamma, kernel = float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
train = np.loadtxt(f"{d}/train.csv", delimiter=",")
test = np.loadtxt(f"{d}/test.csv", delimiter=",")
y, s, x = train[:, 0].copy(), np.ascontiguousarray(train[:, 1]), np.ascontiguousarray(train[:, 2:])
kw = dict(C=c, kernel=kernel, gamma=gamma, tol=1e-8, cache_size=200)
if kernel == "poly":
    kw.update(degree=3, coef0=1.0)
m = SVC(**kw).fit(x, y, sample_weight=s)
# classes_ is [-1, 1]: decision_function is positive for +1.
for v in m.decision_function(test):
    print(repr(float(v)))

#!/usr/bin/env python3
"""scikit-learn's RandomForestRegressor on the matrices bench/forest_bench exported, with the same
hyper-parameters: 100 trees, max_features 1/3, min_samples_leaf 1, bootstrap, n_jobs=2."""
import sys
import time

import numpy as np
from sklearn.ensemble import RandomForestRegressor

d = sys.argv[1]
repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
trees = int(sys.argv[3]) if len(sys.argv) > 3 else 100
xtr, ytr = np.load(f"{d}/x_train.npy"), np.load(f"{d}/y_train.npy")
xte, yte = np.load(f"{d}/x_test.npy"), np.load(f"{d}/y_test.npy")
times = []
mse = 0.0
for r in range(repeats):  # each repeat its own seed; the MSE is the mean over those forests
    m = RandomForestRegressor(n_estimators=trees, max_features=1 / 3, min_samples_leaf=1, bootstrap=True,
                              n_jobs=2, random_state=r + 1)
    t0 = time.perf_counter()
    m.fit(xtr, ytr)
    times.append(time.perf_counter() - t0)
    mse += float(np.mean(np.sum((m.predict(xte) - yte) ** 2, axis=1))) / repeats
times.sort()
m.set_params(n_jobs=1)
lat = []
for i in range(min(300, len(xte))):
    row = xte[i : i + 1]
    t0 = time.perf_counter()
    m.predict(row)
    lat.append((time.perf_counter() - t0) * 1e6)
lat.sort()
t0 = time.perf_counter()
m.predict(xte)
batch = (time.perf_counter() - t0) / len(xte) * 1e6
print(f"scikit-learn forest: training {times[len(times) // 2]:.2f} s (median of {repeats}, n_jobs=2), held-out MSE {mse:.4f} (mean over seeds 1..{repeats})")
print(f"scikit-learn predict: one row median {lat[len(lat) // 2]:.1f} us, p99 {lat[len(lat) * 99 // 100]:.1f} us; "
      f"batch {batch:.2f} us/frame")
print(f"RESULT sk_train_s={times[len(times) // 2]:.4f} sk_mse={mse:.6f} sk_one_median_us={lat[len(lat) // 2]:.3f} "
      f"sk_one_p99_us={lat[len(lat) * 99 // 100]:.3f} sk_batch_us={batch:.3f}")

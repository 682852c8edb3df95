"""Times scikit-learn's DBSCAN on the workloads that `cargo bench --bench dbscan` dumps.

Usage: python dbscan_sklearn.py DIR   (DIR as given to FOUNDOBJ_DBSCAN_DUMP). For each
`<name>.eps<E>_min<M>.txt` it prints the median of 10 runs of
`DBSCAN(eps=E, min_samples=M, algorithm="kd_tree").fit(points)`, the fixture's settings.
"""
import pathlib
import re
import sys
import time

import numpy as np
from sklearn.cluster import DBSCAN

for path in sorted(pathlib.Path(sys.argv[1]).glob("*.txt")):
    m = re.match(r"(.+)\.eps([0-9.e-]+)_min(\d+)\.txt$", path.name)
    if not m:
        continue
    name, eps, min_samples = m.group(1), float(m.group(2)), int(m.group(3))
    pts = np.loadtxt(path, dtype=np.float64).reshape(-1, 3)
    model = DBSCAN(eps=eps, min_samples=min_samples, algorithm="kd_tree")
    times = []
    for _ in range(10):
        t = time.perf_counter()
        labels = model.fit(pts).labels_
        times.append(time.perf_counter() - t)
    clusters = int(labels.max()) + 1
    print(f"{name}: {len(pts)} points, {clusters} clusters, "
          f"{int((labels < 0).sum())} noise, median {1e3 * float(np.median(times)):.3f} ms")

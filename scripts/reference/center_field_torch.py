"""Times the centre-field verification written the reference's way (PyTorch network +
scikit-learn DBSCAN) on the candidates that `cargo bench --bench center_field` dumps.

Usage: python center_field_torch.py CHECKPOINT DIR THREADS   (DIR as given to
FOUNDOBJ_CF_DUMP). The network is the PyTorch statement of the tensor-layout test
(models/tests/center_field_reference.py) loaded with CHECKPOINT's weights. Per batch of
candidates, as `CenterField::verify_batch` and the reference's CFE: normalise to the unit cube,
occupancy grid, batched encoder and self-attention, each candidate's queries attending to its
own tokens, the gate, the shift and DBSCAN(eps, min_samples = max(0.3 n, 50), kd_tree). Prints
the median of 10 runs per batch size and whether each candidate's verdict equals the one the
Rust bench wrote (`verdicts.txt`).
"""
import math
import pathlib
import sys
import time

import numpy as np
import torch
from sklearn.cluster import DBSCAN

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2] / "models" / "tests"))
import center_field_reference as ref  # noqa: E402

EPS, FRACTION, FLOOR, GATE_POINTS, GATE_NORM = 0.05, 0.3, 50, 50, 0.1


def normalise(points):
    lo, hi = points.min(0), points.max(0)
    return ((points - (lo + hi) * 0.5) / (hi - lo).max()).astype(np.float32)


def occupancy(sets, grid):
    occ = np.zeros((len(sets), 1, grid, grid, grid), dtype=np.float32)
    for i, p in enumerate(sets):
        c = np.clip(np.floor((p + 0.5) * grid).astype(np.int64), 0, grid - 1)
        occ[i, 0, c[:, 0], c[:, 1], c[:, 2]] = 1.0
    return torch.from_numpy(occ)


def verify(net, grid, candidates, clock=None):
    """Verdicts `(pass, clusters)`; adds the seconds spent in DBSCAN to `clock[0]`."""
    sets = [normalise(c) for c in candidates]
    verdicts = []
    with torch.no_grad():
        k, v = net.decoder.keys_values(net.encoder(occupancy(sets, grid)))
        for i, p in enumerate(sets):
            c = net.decoder.query(k[i : i + 1], v[i : i + 1], torch.from_numpy(p)[None])[0].numpy()
            if int((np.linalg.norm(c, axis=1) > GATE_NORM).sum()) <= GATE_POINTS:
                verdicts.append((False, 0))
                continue
            n = len(p)
            t = time.perf_counter()
            labels = DBSCAN(eps=EPS, min_samples=max(math.floor(FRACTION * n), FLOOR), algorithm="kd_tree").fit(p - c).labels_
            if clock is not None:
                clock[0] += time.perf_counter() - t
            clusters = int(labels.max()) + 1
            verdicts.append((clusters == 1, clusters))
    return verdicts


def main():
    checkpoint, dump, threads = sys.argv[1], pathlib.Path(sys.argv[2]), int(sys.argv[3])
    torch.set_num_threads(threads)
    net = ref.load(checkpoint).eval()
    _, meta = ref.read_safetensors(checkpoint)
    grid = int(ref.json.loads(meta["center_field_config"])["grid"])
    files = sorted(dump.glob("candidate_*.txt"))
    candidates = [np.loadtxt(f, dtype=np.float32).reshape(-1, 3) for f in files]
    rust = [line.split() for line in (dump / "verdicts.txt").read_text().splitlines()]
    mean = sum(len(c) for c in candidates) // len(candidates)
    print(f"== PyTorch {torch.__version__} + scikit-learn, {threads} thread(s), {mean} points per candidate")
    for batch in (1, len(candidates)):
        verify(net, grid, candidates[:batch])  # warm-up
        times, dbscan = [], []
        for _ in range(10):
            clock = [0.0]
            t = time.perf_counter()
            verify(net, grid, candidates[:batch], clock)
            times.append(time.perf_counter() - t)
            dbscan.append(clock[0])
        ms, db = 1e3 * float(np.median(times)), 1e3 * float(np.median(dbscan))
        print(f"batch {batch}: median {ms:.1f} ms per batch, {ms / batch:.2f} ms per candidate "
              f"(DBSCAN {db / batch:.2f}, the rest {(ms - db) / batch:.2f})")
    verdicts = verify(net, grid, candidates)
    same = sum((str(p).lower() == r[0] and str(c) == r[1]) for (p, c), r in zip(verdicts, rust))
    print(f"verdicts (pass, clusters) equal to the Rust bench's: {same}/{len(candidates)}")


if __name__ == "__main__":
    main()

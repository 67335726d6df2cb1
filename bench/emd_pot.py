"""POT reference for `cargo bench -p tactalign-models --bench emd`.

`ot.emd2` with uniform weights and the Euclidean cost (`ot.dist(metric='euclidean')`),
cost matrix included, on two clouds of the same shapes (sums of four uniforms,
offset by 0.5 along every axis). One thread.

    python bench/emd_pot.py        # needs pot and numpy
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import time  # noqa: E402

import numpy as np  # noqa: E402
import ot  # noqa: E402


def main() -> None:
    rng = np.random.default_rng(0)
    print(f"POT {ot.__version__}")
    for n, dim, runs in [(1000, 128, 5), (2000, 128, 3), (1000, 2, 5), (2000, 2, 3)]:
        def cloud(offset: float) -> np.ndarray:
            return rng.random((n, dim, 4), dtype=np.float32).sum(axis=2) - 2.0 + offset

        a, b = cloud(0.0), cloud(0.5)
        w = np.full(n, 1.0 / n)
        secs, value = [], 0.0
        for _ in range(runs):
            start = time.perf_counter()
            cost = ot.dist(a.astype(np.float64), b.astype(np.float64), metric="euclidean")
            value = ot.emd2(w, w, cost, numItermax=10_000_000)
            secs.append(time.perf_counter() - start)
        secs.sort()
        print(f"emd {n} x {n}, dim {dim:>3}: median {secs[runs // 2]:.3f} s over {runs} runs (W1 = {value:.4f})")


if __name__ == "__main__":
    main()

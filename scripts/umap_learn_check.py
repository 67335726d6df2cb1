"""The 2-D EMD reduction of `eval-alignment` recomputed with umap-learn itself.

A cross-check of `tactalign eval-alignment`'s `emd_2d` (SPEC 1.7) against the
reference UMAP implementation, on the same protocol: latents standardised by the
robot latents' per-dimension mean and std; per seeded subsample, n glove latents H,
their aligned g(H), and 2 n robot latents split into R_a and R_b, embedded together
(n_neighbors 15, min_dist 0.1), coordinates scaled to the unit box per axis; exact
EMD (POT, Euclidean ground cost, uniform weights); reduction = 1 - EMD(g(H), R_a) /
EMD(H, R_a). The subsamples are numpy's, not tactalign's, so single seeds differ;
means over seeds are comparable.

    tactalign align --flow RUN/flow --latents RUN/latents/alignment_human.safetensors \\
        --out RUN/latents/alignment_aligned.safetensors
    python scripts/umap_learn_check.py RUN --seeds 20      # needs umap-learn, pot

Prints each subsample's figures and, per init, the reduction of the mean EMDs (as
`eval-alignment` reports it) and the mean of the per-seed reductions with its
standard error.
"""

import argparse
from pathlib import Path

import numpy as np
import ot
import umap

from latent_file import load_latents


def emd(a: np.ndarray, b: np.ndarray) -> float:
    """Exact W1 between two point sets with uniform weights, Euclidean cost."""
    wa, wb = np.full(len(a), 1 / len(a)), np.full(len(b), 1 / len(b))
    return float(ot.emd2(wa, wb, ot.dist(a, b, metric="euclidean"), numItermax=10_000_000))


def embed_2d(points: np.ndarray, init: str, seed: int) -> np.ndarray:
    """umap-learn's 2-D embedding of `points` (15 neighbours, min_dist 0.1), scaled to the unit box per axis."""
    flat = umap.UMAP(n_neighbors=15, min_dist=0.1, init=init, random_state=seed).fit_transform(points)
    return (flat - flat.min(0)) / (flat.max(0) - flat.min(0))


def run_parser(doc: str) -> argparse.ArgumentParser:
    """The arguments these scripts share: a run directory, its aligned latents, subsample size and seeds."""
    parser = argparse.ArgumentParser(description=doc.split("\n")[0])
    parser.add_argument("run", type=Path, help="a `tactalign pipeline` run directory")
    parser.add_argument("--aligned", type=Path, help="aligned glove latents (default: RUN/latents/alignment_aligned.safetensors)")
    parser.add_argument("--samples", type=int, default=1000, help="points per side (default 1000, as eval-alignment)")
    parser.add_argument("--seeds", type=int, default=5, help="seeded subsamples (default 5, as eval-alignment)")
    return parser


def main() -> None:
    parser = run_parser(__doc__)
    parser.add_argument("--init", default="spectral,pca", help="umap-learn inits, comma-separated (default spectral,pca)")
    args = parser.parse_args()

    human, robot, aligned = (
        load_latents(path)["latents"].astype(np.float64)
        for path in (
            args.run / "latents" / "alignment_human.safetensors",
            args.run / "latents" / "alignment_robot.safetensors",
            args.aligned or args.run / "latents" / "alignment_aligned.safetensors",
        )
    )
    if aligned.shape != human.shape:
        raise SystemExit(f"aligned latents {aligned.shape} do not match the glove latents {human.shape}")
    mean, std = robot.mean(0), np.maximum(robot.std(0), 1e-6)
    human, robot, aligned = ((x - mean) / std for x in (human, robot, aligned))
    n = min(args.samples, len(human), len(robot) // 2)

    for init in args.init.split(","):
        reductions, sums = [], np.zeros(2)
        for seed in range(args.seeds):
            rng = np.random.default_rng(seed)
            h = rng.choice(len(human), n, replace=False)
            r = rng.choice(len(robot), 2 * n, replace=False)
            points = np.concatenate([human[h], aligned[h], robot[r[:n]], robot[r[n:]]])
            flat = embed_2d(points, init, seed)
            hs, gs, ra, rb = flat[:n], flat[n : 2 * n], flat[2 * n : 3 * n], flat[3 * n :]
            before, after, floor = emd(hs, ra), emd(gs, ra), emd(rb, ra)
            reductions.append(1 - after / before)
            sums += before, after
            print(f"{init:8} seed {seed:2}: EMD {before:.4f} -> {after:.4f} (floor {floor:.4f}), "
                  f"reduction {100 * reductions[-1]:.1f} %", flush=True)
        r = np.array(reductions)
        se = r.std(ddof=1) / np.sqrt(len(r)) if len(r) > 1 else float("nan")
        print(f"{init}: EMD {sums[0] / len(r):.4f} -> {sums[1] / len(r):.4f} over {len(r)} seeds, "
              f"reduction {100 * (1 - sums[1] / sums[0]):.1f} % (as eval-alignment: of the means); "
              f"per seed {100 * r.mean():.1f} % +- {100 * se:.1f} (mean, standard error)", flush=True)


if __name__ == "__main__":
    main()

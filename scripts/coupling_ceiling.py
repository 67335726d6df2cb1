"""What the flow would reach if it carried the glove latents exactly onto its pairs.

Rectified flow preserves the coupling's marginals: a flow that fitted its velocity
field exactly would carry the glove latents onto the distribution of their robot
partners. This script measures that target against what the trained flow delivers,
on the glove windows that have at least one pseudo-pair:

- flow: each glove latent h replaced by g(h), the trained flow's output;
- coupling: each glove latent replaced by one of its robot partners, drawn at random.

It also prints where the glove latents sit in the robot-standardised units the flow
worked in before each side had its own statistics.

Both are compared with the robot latents as `eval-alignment` compares them (latents
standardised by the robot latents; n glove windows and 2 n robot latents per seeded
subsample; the 2-D figure embeds H, the mapped set, R_a and R_b together with
umap-learn, n_neighbors 15, min_dist 0.1, PCA start, unit box; exact EMD by POT).

    tactalign align --flow RUN/flow --latents RUN/latents/alignment_human.safetensors \\
        --out RUN/latents/alignment_aligned.safetensors
    python scripts/coupling_ceiling.py RUN --seeds 5      # needs umap-learn, pot
"""

import numpy as np
from safetensors.numpy import load_file

from latent_file import load_latents
from umap_learn_check import embed_2d, emd, run_parser


def rows_of(tensors: dict, prefix: str = "") -> list:
    """(episode, frame, fingertip) of each row of a latent file, or of one side of a pairs file."""
    names = [f"{prefix}_episode", f"{prefix}_frame", f"{prefix}_fingertip"] if prefix else [
        "episode_index", "frame_index", "fingertip"]
    return list(zip(*(tensors[name].tolist() for name in names)))


def main() -> None:
    args = run_parser(__doc__).parse_args()

    human = load_latents(args.run / "latents" / "alignment_human.safetensors")
    robot = load_latents(args.run / "latents" / "alignment_robot.safetensors")
    aligned = load_latents(args.aligned or args.run / "latents" / "alignment_aligned.safetensors")
    pairs_path = args.run / "pairs.safetensors"
    try:
        pairs = load_file(pairs_path)
    except FileNotFoundError:
        raise SystemExit(f"{pairs_path}: not found") from None
    h_row = {k: i for i, k in enumerate(rows_of(human))}
    r_row = {k: i for i, k in enumerate(rows_of(robot))}
    partners: dict = {}
    try:
        for h, r in zip(rows_of(pairs, "human"), rows_of(pairs, "robot")):
            partners.setdefault(h_row[h], []).append(r_row[r])
    except KeyError as missing:
        raise SystemExit(f"{pairs_path}: pair names window {missing}, which is not in the latent files") from None
    paired = np.array(sorted(partners))
    used = len({r for rs in partners.values() for r in rs})
    print(f"{len(paired)} of {len(h_row)} glove windows have a pair; they use {used} of {len(r_row)} robot latents")

    h, r, g = (x["latents"].astype(np.float64) for x in (human, robot, aligned))
    if g.shape != h.shape:
        raise SystemExit(f"aligned latents {g.shape} do not match the glove latents {h.shape}")
    mean, std = r.mean(0), np.maximum(r.std(0), 1e-6)
    h, r, g = ((x - mean) / std for x in (h, r, g))
    spread = h.std(0)
    print(f"glove latents in robot-standardised units: mean {np.linalg.norm(h.mean(0)):.1f} from the robot's; "
          f"per-dimension std {spread.min():.2f} to {spread.max():.2f} (median {np.median(spread):.2f})")
    n = min(args.samples, len(paired), len(r) // 2)
    sums = {name: np.zeros(3) for name in ("flow", "coupling")}
    for seed in range(args.seeds):
        rng = np.random.default_rng(seed)
        hi = rng.choice(paired, n, replace=False)
        ti = np.array([rng.choice(partners[i]) for i in hi])
        ri = rng.choice(len(r), 2 * n, replace=False)
        ra, rb = r[ri[:n]], r[ri[n:]]
        for name, mapped in (("flow", g[hi]), ("coupling", r[ti])):
            f = embed_2d(np.concatenate([h[hi], mapped, ra, rb]), "pca", seed)
            figures = np.array([emd(f[:n], f[2 * n : 3 * n]), emd(f[n : 2 * n], f[2 * n : 3 * n]), emd(mapped, ra)])
            sums[name] += figures
            print(f"seed {seed:2} {name:8}: 2-D EMD {figures[0]:.4f} -> {figures[1]:.4f}, latent EMD {figures[2]:.3f}",
                  flush=True)
    floor = np.mean([emd(r[i[:n]], r[i[n:]]) for i in (np.random.default_rng(s).choice(len(r), 2 * n, replace=False)
                                                      for s in range(args.seeds))])
    for name, (before, after, latent) in sums.items():
        before, after, latent = before / args.seeds, after / args.seeds, latent / args.seeds
        print(f"{name}: 2-D EMD {before:.4f} -> {after:.4f}, reduction {100 * (1 - after / before):.1f} %; "
              f"latent EMD to R {latent:.3f} (floor {floor:.3f})")


if __name__ == "__main__":
    main()

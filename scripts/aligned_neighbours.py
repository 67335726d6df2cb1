"""Where aligned glove latents sit among the robot's, by contact state.

Why the 2-D (UMAP) EMD reduction lags the latent-space one: UMAP links each point
to its 15 nearest neighbours, so a set that overlaps the robot latents in bulk but
not point by point is drawn as an island of its own. This script measures both
scales in the latent space standardised by the robot latents (as `eval-alignment`
does), separately for windows without and with ground-truth contact force:

- bulk: the distance between the centroids of g(H) and R, against R's rms radius;
- point by point: the median distance from a robot latent to its nearest other
  robot latent, and from an aligned glove latent to its nearest robot latent
  (queries up to 5,000 per set, against a disjoint reference of up to 30,000
  robot latents);
- the tail: the 99th percentile of |R|, of |g(H)| and of g(H)'s jump between
  consecutive frames of one fingertip.

    tactalign align --flow RUN/flow --latents RUN/latents/alignment_human.safetensors \\
        --out RUN/latents/alignment_aligned.safetensors
    python scripts/aligned_neighbours.py RUN       # needs numpy, pyarrow, safetensors

`--glove cotrain_light_bulb_human --aligned FILE` measures a co-training set's glove
latents instead (`RUN/latents/<glove>.safetensors`, with its dataset `RUN/<glove>`),
and `--robot cotrain_pivoting_robot` measures them against another robot set.
"""

import argparse
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from latent_file import load_latents


def force_norms(dataset: Path, latents: dict) -> np.ndarray:
    """|F| (newtons) of each latent's window: its fingertip at its frame; NaN where unknown."""
    files = sorted((dataset / "data").rglob("*.parquet"))
    if not files:
        raise SystemExit(f"{dataset}/data: no parquet files")
    tables = [pq.read_table(f, columns=["episode_index", "frame_index", "observation.force"]) for f in files]
    episode = np.concatenate([t["episode_index"].to_numpy() for t in tables])
    frame = np.concatenate([t["frame_index"].to_numpy() for t in tables])
    force = np.concatenate([np.stack(t["observation.force"].to_numpy(zero_copy_only=False)) for t in tables])
    fingers = force.shape[1] // 3
    row = {(int(e), int(f)): i for i, (e, f) in enumerate(zip(episode, frame))}
    try:
        rows = np.array([row[(int(e), int(f))] for e, f in zip(latents["episode_index"], latents["frame_index"])])
    except KeyError as missing:
        raise SystemExit(f"{dataset}: no frame {missing} (episode, frame) that the latents name") from None
    tip = latents["fingertip"].astype(int)
    return np.linalg.norm(force[rows].reshape(-1, fingers, 3)[np.arange(len(rows)), tip], axis=1)


def nearest(queries: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Euclidean distance from each query to its nearest reference point."""
    ref_sq = (reference**2).sum(1)
    out = []
    for chunk in np.array_split(queries, max(1, len(queries) // 500)):
        d2 = (chunk**2).sum(1)[:, None] + ref_sq[None, :] - 2 * chunk @ reference.T
        out.append(np.sqrt(np.maximum(d2.min(1), 0)))
    return np.concatenate(out)


def p99_norm(x: np.ndarray) -> float:
    """The 99th percentile of the rows' Euclidean norms."""
    return float(np.percentile(np.linalg.norm(x, axis=1), 99))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run", type=Path, help="a `tactalign pipeline` run directory")
    parser.add_argument("--aligned", type=Path, help="aligned glove latents (default: RUN/latents/alignment_aligned.safetensors)")
    parser.add_argument("--glove", default="alignment_human", help="the glove latents' name (default: alignment_human)")
    parser.add_argument("--robot", default="alignment_robot", help="the robot latents' name (default: alignment_robot)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    human = load_latents(args.run / "latents" / f"{args.glove}.safetensors")
    robot = load_latents(args.run / "latents" / f"{args.robot}.safetensors")
    aligned = load_latents(args.aligned or args.run / "latents" / "alignment_aligned.safetensors")["latents"]
    if aligned.shape != human["latents"].shape:
        raise SystemExit(f"aligned latents {aligned.shape} do not match the glove latents {human['latents'].shape}")
    r = robot["latents"].astype(np.float64)
    mean, std = r.mean(0), np.maximum(r.std(0), 1e-6)
    r, g = (r - mean) / std, (aligned.astype(np.float64) - mean) / std
    f_robot = force_norms(args.run / args.robot, robot)
    f_human = force_norms(args.run / args.glove, human)

    rng = np.random.default_rng(args.seed)
    print("windows      | robot   glove | centroid offset  R rms radius | nearest robot: from R  from g(H)")
    for name, state in [("no contact", lambda f: f == 0), ("contact", lambda f: f > 0)]:
        rs, gs = r[state(f_robot)], g[state(f_human)]
        if len(rs) < 2 or len(gs) == 0:
            print(f"{name:12} | {len(rs):7} {len(gs):6} | too few windows")
            continue
        order = rng.permutation(len(rs))
        n_ref = min(30_000, len(rs) // 2)
        reference, queries = rs[order[:n_ref]], rs[order[n_ref : n_ref + 5_000]]
        g_queries = gs[rng.permutation(len(gs))[:5_000]]
        centre = rs.mean(0)
        offset = np.linalg.norm(gs.mean(0) - centre)
        radius = np.sqrt(((rs - centre) ** 2).sum(1).mean())
        from_r, from_g = np.median(nearest(queries, reference)), np.median(nearest(g_queries, reference))
        print(f"{name:12} | {len(rs):7} {len(gs):6} | {offset:15.3f} {radius:13.3f} | {from_r:21.3f} {from_g:10.3f}")

    # The tail: how long the latents get, and how far g(H) jumps between consecutive
    # frames of one fingertip in one episode.
    order = np.lexsort((human["frame_index"], human["fingertip"], human["episode_index"]))
    ep, tip, gg = human["episode_index"][order], human["fingertip"][order], g[order]
    same = (ep[1:] == ep[:-1]) & (tip[1:] == tip[:-1])
    jump = (gg[1:] - gg[:-1])[same]
    print(f"99th percentile: |R| {p99_norm(r):.1f}, |g(H)| {p99_norm(g):.1f}, g(H) frame to frame {p99_norm(jump):.1f}")


if __name__ == "__main__":
    main()

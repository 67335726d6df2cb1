"""How far apart in ground-truth force the two windows of each pseudo-pair are.

The flow can at best carry a glove latent onto its robot partners, so the force its
output encodes can only be as close to the glove window's force as its partners'
forces are. For every pair (glove window h, robot window r) of RUN/pairs.safetensors
this prints the mean per-axis |F(h) - F(r)| (newtons, each fingertip's sensor frame,
the recordings' ground truth, `observation.force`), over all pairs and over the pairs
whose glove window is in contact (|F(h)| above 0.05 N); beside it the same for the
oracle coupling (RUN/pairs_oracle.safetensors, matched by force: the floor) and for
robot partners drawn at random from the same fingertip's frames (chance). A second
table splits the pseudo-pairs whose glove window is in contact by task (the recording's
`task_index`) and fingertip: the mean |Fz| of the glove windows and of their robot
partners, and the mean of their signed difference beside its absolute value (an offset
that is most of the gap is a difference between the two hands' demonstrations, not a
pairing error). A third table gives, per
side and fingertip, the rank correlation in contact between the tactile norm (taken
against each episode's first frame, close to the pipeline's baseline removal) and the
fingertip's |F|: how well a side's own touch tells how hard it presses. Each
`--also FILE` adds a row for another pairs file of the same recordings (for example
one written with `pairs --level-tolerance`).

    python scripts/pair_forces.py RUN [--also RUN/pairs_level.safetensors]   # numpy, pyarrow, safetensors
"""

import argparse
import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from safetensors.numpy import load_file

CONTACT_N = 0.05


def forces(dataset: Path) -> tuple[dict, np.ndarray, np.ndarray]:
    """Row of each (episode, frame), the (rows, fingertips, 3) forces and the task index of each row."""
    files = sorted((dataset / "data").glob("*/*.parquet"))
    if not files:
        raise SystemExit(f"{dataset}: no data/*/*.parquet")
    table = pa.concat_tables([pq.read_table(f, columns=["episode_index", "frame_index", "task_index", "observation.force"])
                              for f in files])
    force = np.array(table.column("observation.force").to_pylist(), dtype=np.float64)
    if force.ndim != 2 or force.shape[1] % 3:
        raise SystemExit(f"{dataset}: observation.force has shape {force.shape}, expected (frames, 3 K)")
    keys = zip(table.column("episode_index").to_pylist(), table.column("frame_index").to_pylist())
    task = np.array(table.column("task_index").to_pylist())
    return {k: i for i, k in enumerate(keys)}, force.reshape(len(force), -1, 3), task


def sides(pairs: dict, prefix: str) -> tuple:
    return tuple(pairs[f"{prefix}_{name}"].astype(np.int64) for name in ("episode", "frame", "fingertip"))


def rows(index: dict, episode: np.ndarray, frame: np.ndarray, path: Path) -> np.ndarray:
    try:
        return np.array([index[(e, f)] for e, f in zip(episode.tolist(), frame.tolist())])
    except KeyError as missing:
        raise SystemExit(f"{path}: a pair names frame {missing}, which the recording does not have") from None


def report(name: str, f_h: np.ndarray, f_r: np.ndarray) -> None:
    diff = np.abs(f_h - f_r)
    touch = np.linalg.norm(f_h, axis=1) > CONTACT_N
    cells = [f"{diff[m].mean(axis=0)[a]:.3f}" if m.any() else "" for m in (np.ones(len(diff), bool), touch)
             for a in range(3)]
    print(f"| {name} | {len(diff):,} | {touch.mean():.1%} | " + " | ".join(cells) + " |")


def rank(x: np.ndarray) -> np.ndarray:
    out = np.empty(len(x))
    out[np.argsort(x, kind="stable")] = np.arange(len(x))
    return out


def touch_follows_force(dataset: Path, threshold: float) -> None:
    """Rank correlation in contact between each fingertip's tactile norm and its |F|."""
    files = sorted((dataset / "data").glob("*/*.parquet"))
    table = pa.concat_tables([pq.read_table(f, columns=["episode_index", "observation.tactile", "observation.force"])
                              for f in files])
    tactile = np.array(table.column("observation.tactile").to_pylist(), dtype=np.float64)
    force = np.array(table.column("observation.force").to_pylist(), dtype=np.float64)
    episode = np.array(table.column("episode_index").to_pylist())
    fingers = force.shape[1] // 3
    first = {e: i for i, e in reversed(list(enumerate(episode.tolist())))}
    delta = tactile - tactile[[first[e] for e in episode.tolist()]]
    norm = np.linalg.norm(delta.reshape(len(delta), fingers, -1), axis=2)
    magnitude = np.linalg.norm(force.reshape(len(force), fingers, 3), axis=2)
    for k in range(fingers):
        touch = norm[:, k] >= threshold
        if touch.sum() < 10:
            continue
        r = np.corrcoef(rank(norm[touch, k]), rank(magnitude[touch, k]))[0, 1]
        print(f"| {dataset.name} | {k} | {touch.mean():.1%} | {r:.3f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="a pipeline run directory (runs/bench)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random partners")
    parser.add_argument("--also", type=Path, action="append", default=[], help="another pairs file to compare")
    args = parser.parse_args()
    h_index, h_force, h_task = forces(args.run / "alignment_human")
    r_index, r_force, _ = forces(args.run / "alignment_robot")
    rng = np.random.default_rng(args.seed)
    print("| pairs | pairs | glove window in contact | all: Fx | Fy | Fz | glove in contact: Fx | Fy | Fz |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    split = None
    files = [("pseudo-pairs", args.run / "pairs.safetensors"), ("oracle (by force)", args.run / "pairs_oracle.safetensors")]
    for name, path in files + [(str(p), p) for p in args.also]:
        if not path.exists():
            print(f"| {name} | {path} not found | | | | | | | |")
            continue
        pairs = load_file(path)
        he, hf, hk = sides(pairs, "human")
        re, rf, rk = sides(pairs, "robot")
        h_rows = rows(h_index, he, hf, path)
        f_h = h_force[h_rows, hk]
        f_r = r_force[rows(r_index, re, rf, path), rk]
        report(name, f_h, f_r)
        if path == args.run / "pairs.safetensors":
            report("random robot frames, same fingertip", f_h, r_force[rng.integers(0, len(r_force), len(rk)), rk])
            split = (h_task[h_rows], hk, f_h, f_r)
    if split is not None:
        by_fingertip(*split)
    print()
    print("| recording | fingertip | frames in contact | rank correlation of tactile norm and \\|F\\| |")
    print("|---|---:|---:|---:|")
    for side in ("alignment_human", "alignment_robot"):
        info = json.loads((args.run / side / "meta" / "info.json").read_text())
        touch_follows_force(args.run / side, info["tactalign"]["sensor"]["contact_threshold"])


def by_fingertip(task: np.ndarray, fingertip: np.ndarray, f_h: np.ndarray, f_r: np.ndarray) -> None:
    touch = np.linalg.norm(f_h, axis=1) > CONTACT_N
    print()
    print("| task index, fingertip (pseudo-pairs, glove in contact) | pairs | glove \\|Fz\\| | robot partners \\|Fz\\| "
          "| signed mean | mean \\|difference\\| |")
    print("|---|---:|---:|---:|---:|---:|")
    for t, k in sorted({(int(t), int(k)) for t, k in zip(task, fingertip)}):
        m = touch & (task == t) & (fingertip == k)
        if not m.any():
            continue
        h, r = np.abs(f_h[m, 2]), np.abs(f_r[m, 2])
        print(f"| {t}, {k} | {m.sum():,} | {h.mean():.3f} | {r.mean():.3f} | {(h - r).mean():+.3f} | {np.abs(h - r).mean():.3f} |")


if __name__ == "__main__":
    main()

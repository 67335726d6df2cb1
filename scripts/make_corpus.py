#!/usr/bin/env python3
"""Writes the data layer's test corpus with pyarrow alone, no tactalign involved.

    python scripts/make_corpus.py crates/tactalign-data/tests/corpus

- `good_python/`: a small glove dataset in our LeRobot v3.0 schema, written the way a
  lab's own Python converter would; tactalign must read it.
- `bad/<case>/`: copies with one defect each; tactalign must refuse each with an
  error naming the file, the episode and the field. `bad/<case>/EXPECT` holds the
  substrings the error message must contain, one per line.
"""

import json
import shutil
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

FINGERS = ["thumb", "index", "middle", "ring"]
FPS = 30
LENGTHS = [4, 5]
TACTILE = 12  # K * n * 3 for the glove (n = 1)
K3 = 12


def features():
    xyz = ["x", "y", "z"]
    tactile_names = [f"{f}.t0.{a}" for f in FINGERS for a in xyz]
    f32 = lambda n, names: {"dtype": "float32", "shape": [n], "names": names}
    scalar = lambda d: {"dtype": d, "shape": [1], "names": None}
    return {
        "observation.tactile": f32(TACTILE, tactile_names),
        "observation.fingertip_pos": f32(K3, [f"{f}.pos.{a}" for f in FINGERS for a in xyz]),
        "observation.wrist_pose": f32(6, ["wrist.pos.x", "wrist.pos.y", "wrist.pos.z", "wrist.rotvec.x", "wrist.rotvec.y", "wrist.rotvec.z"]),
        "observation.object_pose": f32(6, ["object.pos.x", "object.pos.y", "object.pos.z", "object.rotvec.x", "object.rotvec.y", "object.rotvec.z"]),
        "observation.force": f32(K3, [f"{f}.force.{a}" for f in FINGERS for a in xyz]),
        "action": f32(6, ["index.x", "index.y", "index.z", "wrist.rx", "wrist.ry", "wrist.rz"]),
        "timestamp": scalar("float32"),
        "frame_index": scalar("int64"),
        "episode_index": scalar("int64"),
        "index": scalar("int64"),
        "task_index": scalar("int64"),
    }


def info(total_frames):
    return {
        "codebase_version": "v3.0",
        "robot_type": None,
        "total_episodes": len(LENGTHS),
        "total_frames": total_frames,
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": FPS,
        "splits": {"train": f"0:{len(LENGTHS)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": None,
        "features": features(),
        "tactalign": {
            "format_version": 1,
            "embodiment": "human",
            "sensor": {
                "model": "osmo-like glove",
                "fingers": FINGERS,
                "taxel_pos_in_fingertip_m": [[0.0, 0.0, 0.0]],
                "units": "counts",
                "contact_threshold": 1200.0,
                "clamp_abs": 60000.0,
            },
        },
    }


def fixed(rows, width):
    flat = pa.array([v for row in rows for v in row], pa.float32())
    return pa.FixedSizeListArray.from_arrays(flat, width)


def data_table():
    cols = {k: [] for k in ["tactile", "tip", "wrist", "obj", "force", "action", "ts", "frame", "ep", "index", "task"]}
    g = 0
    for e, n in enumerate(LENGTHS):
        for t in range(n):
            touching = 0 < t < n - 1
            cols["tactile"].append([20000.0 + 100 * i + (3000.0 if touching else 0.0) for i in range(TACTILE)])
            cols["tip"].append([0.01 * i + 0.001 * t for i in range(K3)])
            cols["wrist"].append([0.1, 0.2, 0.3, 0.0, 0.0, 0.01 * t])
            cols["obj"].append([0.5, 0.0, 0.0, 0.0, 0.0, 0.02 * t] if e == 0 else [float("nan")] * 6)
            cols["force"].append([0.0, 0.0, -1.5 if touching else 0.0] * 4)
            cols["action"].append([0.01 * t] * 6)
            cols["ts"].append(t / FPS)
            cols["frame"].append(t)
            cols["ep"].append(e)
            cols["index"].append(g)
            cols["task"].append(0)
            g += 1
    return pa.table({
        "observation.tactile": fixed(cols["tactile"], TACTILE),
        "observation.fingertip_pos": fixed(cols["tip"], K3),
        "observation.wrist_pose": fixed(cols["wrist"], 6),
        "observation.object_pose": fixed(cols["obj"], 6),
        "observation.force": fixed(cols["force"], K3),
        "action": fixed(cols["action"], 6),
        "timestamp": pa.array(cols["ts"], pa.float32()),
        "frame_index": pa.array(cols["frame"], pa.int64()),
        "episode_index": pa.array(cols["ep"], pa.int64()),
        "index": pa.array(cols["index"], pa.int64()),
        "task_index": pa.array(cols["task"], pa.int64()),
    })


def episodes_table():
    starts = [sum(LENGTHS[:i]) for i in range(len(LENGTHS))]
    n = len(LENGTHS)
    return pa.table({
        "episode_index": pa.array(range(n), pa.int64()),
        "tasks": pa.array([["pivoting"]] * n, pa.list_(pa.string())),
        "length": pa.array(LENGTHS, pa.int64()),
        "data/chunk_index": pa.array([0] * n, pa.int64()),
        "data/file_index": pa.array([0] * n, pa.int64()),
        "dataset_from_index": pa.array(starts, pa.int64()),
        "dataset_to_index": pa.array([s + l for s, l in zip(starts, LENGTHS)], pa.int64()),
        "meta/episodes/chunk_index": pa.array([0] * n, pa.int64()),
        "meta/episodes/file_index": pa.array([0] * n, pa.int64()),
        "tactalign/object": pa.array(["box", "box"]),
        "tactalign/category": pa.array(["seen_by_both", "human_only"]),
        "tactalign/session_id": pa.array(["s0", "s0"]),
        "tactalign/reset_id": pa.array([0, 0], pa.int64()),
        "tactalign/goal_id": pa.array([0, 1], pa.int64()),
        "tactalign/session_baseline": pa.array([None, None], pa.list_(pa.float32())),
    })


def write(root: Path, info_json=None, data=None, episodes=None):
    data = data if data is not None else data_table()
    (root / "meta/episodes/chunk-000").mkdir(parents=True, exist_ok=True)
    (root / "data/chunk-000").mkdir(parents=True, exist_ok=True)
    info_json = info_json if info_json is not None else info(data.num_rows)
    (root / "meta/info.json").write_text(json.dumps(info_json, indent=2) + "\n")
    (root / "meta/stats.json").write_text("{}\n")
    # Like LeRobot: a pandas DataFrame of task_index indexed by the task string.
    import pandas as pd
    tasks = pd.DataFrame({"task_index": [0]}, index=["pivoting"])
    pq.write_table(pa.Table.from_pandas(tasks), root / "meta/tasks.parquet")
    pq.write_table(episodes if episodes is not None else episodes_table(), root / "meta/episodes/chunk-000/file-000.parquet")
    pq.write_table(data, root / "data/chunk-000/file-000.parquet")


def replace(table, name, array):
    return table.set_column(table.schema.get_field_index(name), name, array)


def main(out: Path):
    if out.exists():
        shutil.rmtree(out)
    write(out / "good_python")
    bad = out / "bad"
    data = data_table()
    cases = {}

    i = info(data.num_rows); del i["features"]["observation.force"]
    cases["missing_feature"] = (dict(info_json=i), ["features.observation.force", "meta/info.json"])

    cases["missing_column"] = (dict(data=data.drop_columns(["observation.force"])),
                               ["observation.force", "data/chunk-000/file-000.parquet"])

    i = info(data.num_rows); i["features"]["observation.tactile"]["shape"] = [13]
    cases["wrong_feature_shape"] = (dict(info_json=i), ["features.observation.tactile", "shape [12]", "meta/info.json"])

    short = pa.FixedSizeListArray.from_arrays(pa.array([1.0] * (11 * data.num_rows), pa.float32()), 11)
    cases["wrong_column_shape"] = (dict(data=replace(data, "observation.tactile", short)),
                                   ["observation.tactile", "fixed-size list of 11", "data/chunk-000/file-000.parquet"])

    for case, value in [("nan_tactile", float("nan")), ("inf_tactile", float("inf"))]:
        rows = data.column("observation.tactile").to_pylist()
        rows[LENGTHS[0] + 2][5] = value  # episode 1, frame 2
        cases[case] = (dict(data=replace(data, "observation.tactile", fixed(rows, TACTILE))),
                       ["episode 1, frame 2", "observation.tactile", "non-finite", "data/chunk-000/file-000.parquet"])

    ts = data.column("timestamp").to_pylist(); ts[3] += 0.004  # episode 0, frame 3
    cases["off_grid_timestamp"] = (dict(data=replace(data, "timestamp", pa.array(ts, pa.float32()))),
                                   ["episode 0, frame 3", "timestamp", "data/chunk-000/file-000.parquet"])

    fi = data.column("frame_index").to_pylist(); fi[2] = 3
    cases["frame_index_gap"] = (dict(data=replace(data, "frame_index", pa.array(fi, pa.int64()))),
                                ["episode 0, frame 2", "frame_index", "data/chunk-000/file-000.parquet"])

    ep = episodes_table()
    cases["episode_index_gap"] = (dict(episodes=replace(ep, "episode_index", pa.array([0, 2], pa.int64()))),
                                  ["episode_index", "is 2, expected 1", "meta/episodes/chunk-000/file-000.parquet"])

    cases["unknown_category"] = (dict(episodes=replace(ep, "tactalign/category", pa.array(["seen_by_both", "seen"]))),
                                 ["episode 1", "tactalign/category", "meta/episodes/chunk-000/file-000.parquet"])

    baselines = pa.array([[1.0], None], pa.list_(pa.float32()))
    cases["short_session_baseline"] = (dict(episodes=replace(ep, "tactalign/session_baseline", baselines)),
                                       ["episode 0", "tactalign/session_baseline", "has 1 values, expected 12",
                                        "meta/episodes/chunk-000/file-000.parquet"])

    i = info(data.num_rows); i["codebase_version"] = "v2.1"
    cases["unknown_version"] = (dict(info_json=i), ["v2.1", "meta/info.json"])

    i = info(data.num_rows); del i["tactalign"]
    cases["missing_tactalign_block"] = (dict(info_json=i), ["tactalign", "meta/info.json"])

    for case, (kwargs, expect) in cases.items():
        write(bad / case, **kwargs)
        (bad / case / "EXPECT").write_text("\n".join(expect) + "\n")

    # File-level damage: a truncated and a garbage data file.
    for case, damage in [("truncated_parquet", lambda b: b[: len(b) // 2]), ("corrupt_parquet", lambda b: b"PAR1" + b"\x00" * 64 + b"PAR1")]:
        write(bad / case)
        f = bad / case / "data/chunk-000/file-000.parquet"
        f.write_bytes(damage(f.read_bytes()))
        (bad / case / "EXPECT").write_text("Parquet\ndata/chunk-000/file-000.parquet\n")
    print(f"wrote {out}/good_python and {len(cases) + 2} bad datasets")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "crates/tactalign-data/tests/corpus"))

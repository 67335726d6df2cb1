"""Rebuild tactalign's learned models in PyTorch and check them against tactalign.

The tactile encoders, the rectified flow and the ACT policy are rebuilt as
`torch.nn.Module`s from their checkpoints (`RUN/checkpoints/last/pretrained_model/`:
`config.json`, `model.safetensors` and the statistics files beside them), run on
recorded episodes, and compared with what tactalign itself computes:

1. encoders (robot skin and glove): torch latents of every window of the pivoting
   (and, for the glove, light bulb) co-training recordings against the latents files
   `tactalign encode` writes;
2. flow: the torch flow on those glove latents, with the flow's own number of Euler
   steps, against `tactalign align`;
3. policies: PolicyRunner (runner.rs) rebuilt on the torch encoder and policy and
   replayed frame by frame on robot episode 0, against `tactalign replay`. Five tiny
   policies are trained for it from the latents of 1 and 2 (a few seconds):
   pivoting robot-only, without touch, the full method, and robot-only with a
   proprioception history of 3 control periods and relative actions (skin, wrist,
   10 Hz, 4 actions a chunk); the light bulb with the full method (human
   demonstrations only, 30 Hz, 12 actions a chunk, no wrist; replayed on a pivoting
   recording).

Each check prints the largest absolute difference between torch and tactalign (and,
for scale, the largest magnitude among tactalign's values); the script exits
non-zero when one exceeds 1e-5 or when shapes, row indices or step counts differ.

    python scripts/torch_check.py --tactalign target/debug/tactalign --work DIR
    python scripts/torch_check.py --work DIR --run RUN --dtype float64

Without `--run` it runs `tactalign pipeline --preset tiny --out DIR/run` once (about
a minute in a debug build; `--run RUN` takes any finished tiny pipeline run, with or
without `--policies`: its encoders, flow and benchmark are used). What it compares
goes to `DIR/check/`, the policies to `DIR/policies/` (both rewritten each time).
Needs torch, numpy, pyarrow and safetensors. `--dtype float64` runs the torch
networks in float64 (inputs, statistics and tactalign's outputs stay float32): the
differences left are then tactalign's own float32 rounding.

Tensor names (`model.safetensors`, float32) are burn's module paths:

- `Linear`: `<path>.weight` `[d_in, d_out]`, the transpose of `torch.nn.Linear`'s,
  and `<path>.bias` `[d_out]`; `LayerNorm`: `<path>.gamma`, `<path>.beta` (torch's
  `weight`, `bias`; epsilon 1e-5 as torch's);
- `MultiHeadAttention`: four separate linears `query`, `key`, `value`, `output`
  (torch packs the first three into `in_proj_weight`); scores
  `q k^T / sqrt(d_model / n_heads)`, ordinary softmax (no quiet softmax, no mask);
- transformer layers `<stack>.layers.<i>`, all pre-norm, no dropout, exact (erf) GELU
  between `pwff.linear_inner` and `pwff.linear_outer`. A pre-norm burn layer applies
  its norms out of name order: encoder layer `x += mha(norm_2(x))`, then
  `x += pwff(norm_1(x))`; decoder layer `x += self_attn(norm_3(x))`, then
  `x += cross_attn(norm_1(x), memory)`, then `x += pwff(norm_2(x))` (torch's
  `norm_first` layers number them `norm1`, `norm2`, `norm3` in the order applied).

Encoder (`online.*`; `target.*`, `predictor.*`, `decoder.*` are training heads):
post-processed windows `(W, n, 3)` frame-major, each frame standardised per channel
(`normalization.json`, `n * 3` columns); tokens: skin (`n > 1`) one per taxel holding
its `W x 3` values, glove (`n = 1`) one per (frame, axis) holding one value;
`embed.value(tokens) + embed.position(features)`, the features being the taxel
positions divided by their largest absolute coordinate (skin) or one-hot frame and
axis (glove), fixed, not stored; `blocks`, then `norm`; `pool`: the learned
`pool.query` `(1, 1, D)` cross-attends (`pool.attn`) to the tokens, then `pool.norm`
and `pool.proj` to the latent `d`. Post-processing: the robot subtracts the episode's
`tactalign/session_baseline`, the glove subtracts the median of its first and last
0.2 s and takes the absolute value; both clamp to the sensor's `clamp_abs`. The first
`W - 1` frames of an episode repeat frame 0.

Flow (`layers.<i>`): `v(x, t)` is an MLP on `cat(x, t)` `(d + 1)` with SiLU between
layers; `x` is the glove latent standardised by `glove_standardizer.json` (by
`standardizer.json` where a flow has no glove file); Euler
`x += v(x, i / steps) / steps` for `i = 0 .. steps - 1`; the result is mapped back
with the robot latents' `standardizer.json`.

Policy (`vae.*` is the training-only CVAE encoder): tokens
`[latent(z = 0), proprio(p), tactile(l_1) .. tactile(l_F)] + pos[:, :2 + F]`, `blocks`,
`norm` -> memory; the `queries` `(1, C, D)` go through `decoder` (cross-attending to
the memory), `decoder_norm`, `head` -> `(C, A)`. `p` is the fingertip positions of the
policy's fingers (and the wrist rotation vector for wrist tasks) of `history` frames
one control period apart, newest first; `p`, the latents and the actions are
standardised by `normalization.json` (`proprio`, `tactile`, `action`; relative
actions have `C * A` action columns and are added to the hand's current state).
The runner takes raw 100 fps frames: it subtracts the session baseline from the
skin and clamps it, keeps the last 0.1 s of skin frames (repeating the oldest at the
episode's start) and the raw, unsmoothed fingertip positions and wrist rotation
(training read Savitzky-Golay smoothed ones), and every `robot_fps / control_hz` frames
takes the next action from its queue, running the encoder and the policy when the
queue is empty and queueing the chunk's first `actions_per_chunk` actions.
"""

import argparse
import json
import math
import shutil
import subprocess
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch
from safetensors.numpy import load_file
from torch import nn

TOLERANCE = 1e-5
PRETRAINED = Path("checkpoints/last/pretrained_model")
FINGERS = ["thumb", "index", "middle", "ring"]
# What the runner reads of `SensorLayout::skin()`, its sensor for a policy trained
# without robot demonstrations (`robot_sensor` null: the light bulb): fingertips,
# taxels per fingertip, clamp.
SKIN = (FINGERS, 30, 20000.0)


# --- tactalign's outputs and inputs ---------------------------------------------------


def tactalign(binary: Path, *args: object) -> None:
    """Runs one tactalign command; its failure ends the script with its output."""
    done = subprocess.run([str(binary), *map(str, args)], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"tactalign {args[0]} failed ({done.returncode}):\n{done.stdout}{done.stderr}")


def pretrained(run: Path) -> Path:
    """The `pretrained_model` directory of a run's last checkpoint."""
    path = run / PRETRAINED
    if not (path / "config.json").is_file():
        raise SystemExit(f"{run}: no {PRETRAINED}/config.json")
    return path


def read_json(path: Path) -> dict:
    """The JSON file at `path`."""
    return json.loads(path.read_text())


def resolve_recorded(recorded: str, run: Path) -> Path:
    """Where a path that `run` recorded lies now (`fs::resolve_recorded`): under the run
    directory, or as recorded where an earlier build recorded it as given."""
    moved = run / recorded
    return moved if moved.exists() or not Path(recorded).exists() else Path(recorded)


def fixed_lists(table: pa.Table, name: str) -> np.ndarray:
    """A fixed-size list column as a float32 `(rows, width)` array."""
    column = table.column(name).combine_chunks()
    return column.flatten().to_numpy().astype(np.float32).reshape(len(column), column.type.list_size)


@dataclass
class Episode:
    """One recorded episode, raw: `T` frames."""

    tactile: np.ndarray  # (T, K * n * 3), counts
    fingertip_pos: np.ndarray  # (T, K * 3), m
    wrist_pose: np.ndarray  # (T, 6): position, rotation vector
    session_baseline: np.ndarray | None  # (K * n * 3,), robot only


@dataclass
class Recording:
    """A LeRobot v3.0 dataset as tactalign writes it."""

    embodiment: str
    fps: int
    sensor: dict
    episodes: list[Episode]


def read_recording(root: Path) -> Recording:
    """The episodes of the dataset at `root`, in episode order."""
    info = read_json(root / "meta/info.json")
    meta = pa.concat_tables(pq.read_table(p) for p in sorted(root.glob("meta/episodes/*/*.parquet")))
    columns = ["episode_index", "frame_index", "observation.tactile", "observation.fingertip_pos",
               "observation.wrist_pose"]
    data = pa.concat_tables(pq.read_table(p, columns=columns) for p in sorted(root.glob("data/*/*.parquet")))
    data = data.sort_by([("episode_index", "ascending"), ("frame_index", "ascending")])
    episode_of = data.column("episode_index").to_numpy()
    tactile, fingertips, wrist = (fixed_lists(data, c) for c in columns[2:])
    baselines = dict(zip(meta.column("episode_index").to_pylist(),
                         meta.column("tactalign/session_baseline").to_pylist()))
    episodes = []
    for e in range(len(baselines)):
        rows = episode_of == e
        baseline = baselines[e]
        episodes.append(Episode(tactile[rows], fingertips[rows], wrist[rows],
                                None if baseline is None else np.asarray(baseline, dtype=np.float32)))
    ours = info["tactalign"]
    return Recording(ours["embodiment"], info["fps"], ours["sensor"], episodes)


def load_latents(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The latents `(N, d)` of a latents file and their `(episode, frame, fingertip)` rows `(N, 3)`."""
    tensors = load_file(path)
    rows = np.stack([tensors[k] for k in ("episode_index", "frame_index", "fingertip")], axis=1)
    return tensors["latents"], rows


# --- post-processing and windows (tactalign-data preprocess) --------------------------


def round_half_away(x: float) -> int:
    """Rust's `f32::round` / `f64::round` of a non-negative value."""
    return math.floor(x + 0.5)


def window_frames(fps: int) -> int:
    """`W`: frames in a 0.1 s window."""
    return max(round_half_away(0.1 * fps), 1)


def glove_baseline(tactile: np.ndarray, fps: int, edge_secs: float) -> np.ndarray:
    """Per-channel median of the first and last `edge_secs` of frames (all frames if
    the episode is shorter than both edges together)."""
    frames = len(tactile)
    edge = max(round_half_away(float(np.float32(edge_secs) * np.float32(fps))), 1)
    rows = np.arange(frames) if frames <= 2 * edge else np.r_[0:edge, frames - edge:frames]
    values = np.sort(tactile[rows], axis=0)
    n = len(rows)
    if n % 2:
        return values[n // 2]
    return np.float32(0.5) * (values[n // 2 - 1] + values[n // 2])


def processed_tactile(recording: Recording, episode: Episode, glove_edge_secs: float) -> np.ndarray:
    """`process_episode`'s tactile values: baseline removed (absolute for the glove), clamped."""
    if recording.embodiment == "robot" and episode.session_baseline is not None:
        baseline = episode.session_baseline
    else:
        baseline = glove_baseline(episode.tactile, recording.fps, glove_edge_secs)
    values = episode.tactile - baseline
    if recording.embodiment == "human":
        values = np.abs(values)
    clamp = np.float32(recording.sensor["clamp_abs"])
    return np.clip(values, -clamp, clamp)


def episode_windows(tactile: np.ndarray, per_finger: int, frames: int) -> np.ndarray:
    """`(T * K, W * per_finger)`: the window of every fingertip ending at every frame,
    frame-major then fingertip, the first frames edge-padded (`Windows::push_episode`)."""
    t = len(tactile)
    index = np.maximum(np.arange(t)[:, None] - (frames - 1) + np.arange(frames)[None, :], 0)  # (T, W)
    windows = tactile.reshape(t, -1, per_finger)[index]  # (T, W, K, per_finger)
    return windows.transpose(0, 2, 1, 3).reshape(-1, frames * per_finger)


@dataclass
class Standardizer:
    """`(v - mean[c]) / std[c]` over rows of `len(mean)` columns (norm.rs), in float32."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def of(cls, stats: dict) -> "Standardizer":
        """From a `{"mean": [..], "std": [..]}` object."""
        return cls(np.asarray(stats["mean"], dtype=np.float32), np.asarray(stats["std"], dtype=np.float32))

    def apply(self, values: np.ndarray) -> np.ndarray:
        rows = values.reshape(-1, len(self.mean))
        return ((rows - self.mean) / self.std).reshape(values.shape)

    def unapply(self, values: np.ndarray) -> np.ndarray:
        rows = values.reshape(-1, len(self.mean))
        return (rows * self.std + self.mean).reshape(values.shape)


# --- burn's building blocks in torch --------------------------------------------------


def burn_state(path: Path, prefix: str = "", drop: str | None = None) -> dict[str, torch.Tensor]:
    """The tensors of `model.safetensors` under `prefix` (without it, and without those
    under `drop`) as a torch state dict: LayerNorm `gamma`/`beta` renamed `weight`/`bias`,
    Linear weights transposed to torch's `[d_out, d_in]`."""
    state = {}
    for name, value in load_file(path).items():
        if not name.startswith(prefix) or (drop and name.startswith(drop)):
            continue
        name = name[len(prefix):]
        if name.endswith(".gamma"):
            name = name.removesuffix(".gamma") + ".weight"
        elif name.endswith(".beta"):
            name = name.removesuffix(".beta") + ".bias"
        elif name.endswith(".weight") and value.ndim == 2:
            value = value.T
        state[name] = torch.from_numpy(np.ascontiguousarray(value))
    return state


class Attention(nn.Module):
    """burn's `MultiHeadAttention` without masks or dropout."""

    def __init__(self, d_model: int, n_heads: int) -> None:
        super().__init__()
        self.n_heads = n_heads
        self.query, self.key, self.value, self.output = (nn.Linear(d_model, d_model) for _ in range(4))

    def heads(self, x: torch.Tensor, linear: nn.Linear) -> torch.Tensor:
        b, n, d = x.shape
        return linear(x).reshape(b, n, self.n_heads, d // self.n_heads).transpose(1, 2)

    def forward(self, x: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        q, k, v = self.heads(x, self.query), self.heads(memory, self.key), self.heads(memory, self.value)
        weights = torch.softmax(q @ k.transpose(2, 3) / math.sqrt(d // self.n_heads), dim=3)
        return self.output((weights @ v).transpose(1, 2).reshape(b, n, d))


class FeedForward(nn.Module):
    """burn's `PositionWiseFeedForward` with its default exact GELU."""

    def __init__(self, d_model: int, d_ff: int) -> None:
        super().__init__()
        self.linear_inner = nn.Linear(d_model, d_ff)
        self.linear_outer = nn.Linear(d_ff, d_model)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.linear_outer(nn.functional.gelu(self.linear_inner(x)))


class EncoderLayer(nn.Module):
    """burn's `TransformerEncoderLayer`, pre-norm."""

    def __init__(self, d_model: int, d_ff: int, n_heads: int) -> None:
        super().__init__()
        self.mha = Attention(d_model, n_heads)
        self.pwff = FeedForward(d_model, d_ff)
        self.norm_1, self.norm_2 = nn.LayerNorm(d_model), nn.LayerNorm(d_model)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.norm_2(x)
        x = x + self.mha(h, h)
        return x + self.pwff(self.norm_1(x))


class DecoderLayer(nn.Module):
    """burn's `TransformerDecoderLayer`, pre-norm."""

    def __init__(self, d_model: int, d_ff: int, n_heads: int) -> None:
        super().__init__()
        self.self_attn, self.cross_attn = Attention(d_model, n_heads), Attention(d_model, n_heads)
        self.pwff = FeedForward(d_model, d_ff)
        self.norm_1, self.norm_2, self.norm_3 = (nn.LayerNorm(d_model) for _ in range(3))

    def forward(self, x: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        h = self.norm_3(x)
        x = x + self.self_attn(h, h)
        x = x + self.cross_attn(self.norm_1(x), memory)
        return x + self.pwff(self.norm_2(x))


class Encoder(nn.Module):
    """burn's `TransformerEncoder`: its `layers` in turn."""

    def __init__(self, d_model: int, d_ff: int, n_heads: int, n_layers: int) -> None:
        super().__init__()
        self.layers = nn.ModuleList(EncoderLayer(d_model, d_ff, n_heads) for _ in range(n_layers))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.layers:
            x = layer(x)
        return x


class Decoder(nn.Module):
    """burn's `TransformerDecoder`: its `layers` in turn, each attending to `memory`."""

    def __init__(self, d_model: int, d_ff: int, n_heads: int, n_layers: int) -> None:
        super().__init__()
        self.layers = nn.ModuleList(DecoderLayer(d_model, d_ff, n_heads) for _ in range(n_layers))

    def forward(self, x: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        for layer in self.layers:
            x = layer(x, memory)
        return x


def loaded(module: nn.Module, state: dict[str, torch.Tensor], dtype: torch.dtype) -> nn.Module:
    """`module` with `state` (every parameter, nothing else), in `dtype`, for inference."""
    module.load_state_dict(state, strict=True)
    return module.to(dtype).eval()


# --- the tactile encoder (encoder/tokens.rs, model.rs) --------------------------------


def position_features(layout: dict) -> np.ndarray:
    """`(N, pos_dim)`: taxel positions scaled to [-1, 1] (skin), or one-hot frame and axis (glove)."""
    frames, taxels = layout["frames"], layout["taxels"]
    if taxels > 1:
        positions = np.asarray(layout["taxel_pos_in_fingertip_m"], dtype=np.float32)
        return positions / max(np.abs(positions).max(), np.float32(1e-6))
    features = np.zeros((frames * 3, frames + 3), dtype=np.float32)
    for frame in range(frames):
        for axis in range(3):
            features[frame * 3 + axis, [frame, frames + axis]] = 1.0
    return features


class TokenEmbed(nn.Module):
    """Window values and fixed position features to `d_model`-wide tokens."""

    def __init__(self, layout: dict, d_model: int) -> None:
        super().__init__()
        self.frames, self.taxels = layout["frames"], layout["taxels"]
        features = torch.from_numpy(position_features(layout))
        self.value = nn.Linear(self.frames * 3 if self.taxels > 1 else 1, d_model)
        self.position = nn.Linear(features.shape[1], d_model)
        self.register_buffer("features", features, persistent=False)

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        b = windows.shape[0]
        if self.taxels > 1:  # skin: one token per taxel, its W x 3 values
            tokens = windows.reshape(b, self.frames, self.taxels, 3).transpose(1, 2).reshape(b, self.taxels, -1)
        else:  # glove: one token per (frame, axis)
            tokens = windows.reshape(b, self.frames * 3, 1)
        return self.value(tokens) + self.position(self.features)[None]


class AttentionPool(nn.Module):
    """One learned query cross-attending to the tokens, then `norm` and `proj`."""

    def __init__(self, d_model: int, n_heads: int, latent_dim: int) -> None:
        super().__init__()
        self.query = nn.Parameter(torch.zeros(1, 1, d_model))
        self.attn = Attention(d_model, n_heads)
        self.norm = nn.LayerNorm(d_model)
        self.proj = nn.Linear(d_model, latent_dim)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        b, _, d = tokens.shape
        pooled = self.attn(self.query.expand(b, 1, d), tokens)
        return self.proj(self.norm(pooled.reshape(b, d)))


class TactileEncoder(nn.Module):
    """Normalised windows `(B, W * n * 3)` to latents `(B, d)`."""

    def __init__(self, layout: dict, cfg: dict) -> None:
        super().__init__()
        d = cfg["d_model"]
        self.embed = TokenEmbed(layout, d)
        self.blocks = Encoder(d, d * cfg["ff_mult"], cfg["n_heads"], cfg["n_layers"])
        self.norm = nn.LayerNorm(d)
        self.pool = AttentionPool(d, cfg["n_heads"], cfg["latent_dim"])

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        return self.pool(self.norm(self.blocks(self.embed(windows))))


@dataclass
class TorchEncoder:
    """An encoder checkpoint: its spec, window normalisation and network."""

    spec: dict
    norm: Standardizer
    net: TactileEncoder
    dtype: torch.dtype

    @classmethod
    def load(cls, run: Path, dtype: torch.dtype) -> "TorchEncoder":
        path = pretrained(run)
        spec = read_json(path / "config.json")
        net = TactileEncoder(spec["layout"], spec["encoder"])
        state = burn_state(path / "model.safetensors", prefix="online.")
        return cls(spec, Standardizer.of(read_json(path / "normalization.json")), loaded(net, state, dtype), dtype)

    def encode(self, windows: np.ndarray) -> np.ndarray:
        """Latents `(N, d)` of post-processed windows `(N, W * n * 3)`."""
        x = torch.from_numpy(self.norm.apply(windows)).to(self.dtype)
        return self.net(x).numpy()

    def encode_recording(self, recording: Recording) -> np.ndarray:
        """`Encoder::encode_dataset`: every fingertip at every frame of every episode."""
        frames = self.spec["layout"]["frames"]
        per_finger = self.spec["layout"]["taxels"] * 3
        edge = self.spec["signal"]["glove_edge_secs"]
        windows = [episode_windows(processed_tactile(recording, e, edge), per_finger, frames)
                   for e in recording.episodes]
        return self.encode(np.concatenate(windows))


def latent_rows(recording: Recording) -> np.ndarray:
    """`(episode, frame, fingertip)` of each latent `encode_recording` returns."""
    fingertips = np.arange(len(recording.sensor["fingers"]))[None]
    rows = [np.stack(np.broadcast_arrays(e, np.arange(len(episode.tactile))[:, None], fingertips), -1)
            for e, episode in enumerate(recording.episodes)]
    return np.concatenate([r.reshape(-1, 3) for r in rows])


# --- the flow (align/flow.rs) ---------------------------------------------------------


class VelocityField(nn.Module):
    """`v(x, t)`: an MLP on `cat(x, t)` with SiLU between its layers."""

    def __init__(self, dim: int, hidden: int, layers: int) -> None:
        super().__init__()
        widths = [dim + 1] + [hidden] * layers + [dim]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths, widths[1:]))

    def forward(self, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        h = torch.cat([x, t], 1)
        for i, layer in enumerate(self.layers):
            h = layer(h)
            if i < len(self.layers) - 1:
                h = nn.functional.silu(h)
        return h


def torch_align(run: Path, latents: np.ndarray, dtype: torch.dtype) -> tuple[np.ndarray, int]:
    """Glove latents `(N, d)` carried into the robot latent space by the flow of `run`
    with its own Euler steps, and that number of steps."""
    path = pretrained(run)
    spec = read_json(path / "config.json")
    cfg = spec["flow"]
    field = loaded(VelocityField(spec["latent_dim"], cfg["hidden"], cfg["layers"]),
                   burn_state(path / "model.safetensors"), dtype)
    robot = Standardizer.of(read_json(path / "standardizer.json"))
    glove_file = path / "glove_standardizer.json"
    glove = Standardizer.of(read_json(glove_file)) if glove_file.exists() else robot
    steps = max(cfg["euler_steps"], 1)
    x = torch.from_numpy(glove.apply(latents)).to(dtype)
    dt = 1.0 / steps
    for i in range(steps):
        x = x + field(x, torch.full((len(x), 1), i * dt, dtype=dtype)) * dt
    return robot.unapply(x.numpy().astype(np.float32)), steps


# --- the policy (policy/act.rs, mod.rs, data.rs, runner.rs) ---------------------------


class Act(nn.Module):
    """ACT's policy network at inference: `z = 0`, no CVAE encoder."""

    def __init__(self, cfg: dict, proprio_dim: int, fingers: int, latent_dim: int, action_dim: int) -> None:
        super().__init__()
        d, d_ff, heads = cfg["d_model"], cfg["d_model"] * cfg["ff_mult"], cfg["n_heads"]
        self.z_dim = cfg["latent_dim"]
        self.latent = nn.Linear(self.z_dim, d)
        self.proprio = nn.Linear(proprio_dim, d)
        self.tactile = nn.Linear(latent_dim, d) if latent_dim else None
        self.pos = nn.Parameter(torch.zeros(1, 2 + (fingers if latent_dim else 0), d))
        self.blocks = Encoder(d, d_ff, heads, cfg["encoder_layers"])
        self.norm = nn.LayerNorm(d)
        self.queries = nn.Parameter(torch.zeros(1, cfg["chunk"], d))
        self.decoder = Decoder(d, d_ff, heads, cfg["decoder_layers"])
        self.decoder_norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, action_dim)

    def forward(self, proprio: torch.Tensor, tactile: torch.Tensor | None) -> torch.Tensor:
        """Normalised chunk `(B, C, A)` for `proprio` `(B, P)` and latents `(B, F, d)`."""
        b = proprio.shape[0]
        z = torch.zeros(b, self.z_dim, dtype=proprio.dtype)
        tokens = [self.latent(z)[:, None], self.proprio(proprio)[:, None]]
        if self.tactile is not None:
            tokens.append(self.tactile(tactile))
        x = torch.cat(tokens, 1)
        x = x + self.pos[:, : x.shape[1]]
        memory = self.norm(self.blocks(x))
        out = self.decoder(self.queries.expand(b, -1, -1), memory)
        return self.head(self.decoder_norm(out))


def quat(rotvec: np.ndarray) -> np.ndarray:
    """`Quat::from_scaled_axis`, `[x, y, z, w]`."""
    angle = np.linalg.norm(rotvec)
    if angle == 0.0:
        return np.array([0.0, 0.0, 0.0, 1.0])
    return np.r_[rotvec / angle * math.sin(angle / 2), math.cos(angle / 2)]


def rotvec(q: np.ndarray) -> np.ndarray:
    """`Quat::to_scaled_axis` of the short way round (`w >= 0`)."""
    q = -q if q[3] < 0 else q
    length = np.linalg.norm(q[:3])
    if length < 1e-8:
        return np.zeros(3)
    return q[:3] / length * (2 * math.atan2(length, q[3]))


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The Hamilton product `a * b` (`Quat::mul_quat`)."""
    (x0, y0, z0, w0), (x1, y1, z1, w1) = a, b
    return np.array([
        w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
        w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1,
        w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1,
        w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1,
    ])


def to_absolute(has_wrist: bool, current: np.ndarray, action: np.ndarray) -> np.ndarray:
    """`data::to_absolute`: positions plus the current ones, the wrist rotation composed
    onto the current one (in float64)."""
    out = action.astype(np.float64)
    positions = 3 if has_wrist else len(action)
    out[:positions] += current[:positions]
    if has_wrist:
        out[3:6] = rotvec(quat_mul(quat(current[3:6].astype(np.float64)), quat(out[3:6])))
    return out.astype(np.float32)


@dataclass
class TorchPolicy:
    """A policy checkpoint: its spec, normalisation and network."""

    spec: dict
    proprio: Standardizer
    tactile: Standardizer | None
    action: Standardizer
    net: Act
    dtype: torch.dtype

    @classmethod
    def load(cls, run: Path, dtype: torch.dtype) -> "TorchPolicy":
        path = pretrained(run)
        spec = read_json(path / "config.json")
        cfg = spec["policy"]
        if cfg["privileged"]:
            raise SystemExit(f"{run}: a privileged policy reads simulator state; this script replays deployable ones")
        norm = read_json(path / "normalization.json")
        net = Act(cfg, spec["proprio_dim"], len(spec["fingers"]), spec["latent_dim"], len(spec["action_names"]))
        state = burn_state(path / "model.safetensors", drop="vae.")
        tactile = Standardizer.of(norm["tactile"]) if norm["tactile"] else None
        return cls(spec, Standardizer.of(norm["proprio"]), tactile, Standardizer.of(norm["action"]),
                   loaded(net, state, dtype), dtype)

    def act(self, proprio: np.ndarray, latents: np.ndarray | None, current: np.ndarray) -> np.ndarray:
        """`Policy::act`: the chunk `(C, A)` of absolute actions."""
        p = torch.from_numpy(self.proprio.apply(proprio)[None]).to(self.dtype)
        t = None if self.tactile is None else torch.from_numpy(self.tactile.apply(latents)[None]).to(self.dtype)
        normalised = self.net(p, t)[0].numpy().astype(np.float32)
        chunk = self.action.unapply(normalised.reshape(-1)).reshape(normalised.shape)
        if self.spec["policy"]["relative_actions"]:
            has_wrist = self.spec["task"]["action"] == "index_and_wrist"
            chunk = np.stack([to_absolute(has_wrist, current, a) for a in chunk])
        return chunk


def action_fingers(task: dict) -> list[str]:
    """`ActionSpace::fingers` of a config's `task.action` (task.rs): the fingertips
    whose positions the actions command."""
    action = task["action"]
    if action == "index_and_wrist":
        return ["index"]
    return action["fingertips"] if isinstance(action, dict) else []


def hand_state(has_wrist: bool, fingertip_pos: np.ndarray, slots: list[int], wrist: np.ndarray) -> np.ndarray:
    """`data::hand_state`: the positions of the fingertips at `slots`, then the wrist
    rotation vector for wrist tasks."""
    parts = [fingertip_pos[3 * k: 3 * k + 3] for k in slots] + ([wrist] if has_wrist else [])
    return np.concatenate(parts)


class Runner:
    """`PolicyRunner` (runner.rs) without temporal ensembling: raw robot frames in,
    actions out at the control rate."""

    def __init__(self, policy: TorchPolicy, encoder: TorchEncoder | None, baseline: np.ndarray) -> None:
        spec, sensor = policy.spec, policy.spec["robot_sensor"]
        fingers, taxels, clamp = SKIN if sensor is None else (
            sensor["fingers"], len(sensor["taxel_pos_in_fingertip_m"]), sensor["clamp_abs"])
        self.policy, self.encoder, self.baseline = policy, encoder, baseline
        self.clamp = np.float32(clamp)
        self.per_finger = taxels * 3
        task, fps = spec["task"], spec["robot_fps"]
        self.control_hz, self.execute = task["control_hz"], task["actions_per_chunk"]
        self.has_wrist = task["action"] == "index_and_wrist"
        self.slots = [fingers.index(f) for f in spec["fingers"]]
        self.action_slots = [fingers.index(f) for f in action_fingers(task)]
        self.stride = max(round_half_away(fps / self.control_hz), 1)
        self.history = spec["policy"]["history"]
        self.window = window_frames(fps)
        self.skin: deque[np.ndarray] = deque(maxlen=self.window)
        self.proprio: deque[np.ndarray] = deque(maxlen=(self.history - 1) * self.stride + 1)
        self.current = np.zeros(0, dtype=np.float32)
        self.queue: deque[np.ndarray] = deque()

    def observe(self, tactile: np.ndarray, fingertip_pos: np.ndarray, wrist_pose: np.ndarray) -> None:
        """One raw frame: the skin post-processed and kept, the proprioception of this frame."""
        self.skin.append(np.clip(tactile - self.baseline, -self.clamp, self.clamp))
        wrist = wrist_pose[3:6]
        self.proprio.append(hand_state(self.has_wrist, fingertip_pos, self.slots, wrist))
        self.current = hand_state(self.has_wrist, fingertip_pos, self.action_slots, wrist)

    def chunk(self) -> np.ndarray:
        """The chunk `(C, A)` for the frames observed so far."""
        latents = None
        if self.encoder is not None:
            # Edge padding at the start of an episode: the oldest frame repeated.
            frames = [self.skin[0]] * (self.window - len(self.skin)) + list(self.skin)
            windows = np.stack([np.concatenate([f[k * self.per_finger: (k + 1) * self.per_finger] for f in frames])
                                for k in self.slots])
            latents = self.encoder.encode(windows)
        newest = len(self.proprio) - 1
        past = [max(newest - round_half_away(h * self.stride), 0) for h in range(self.history)]
        proprio = np.concatenate([self.proprio[i] for i in past])
        chunk = self.policy.act(proprio, latents, self.current)
        if not np.isfinite(chunk).all():
            raise SystemExit("the torch policy's actions are not finite")
        return chunk

    def next_action(self) -> np.ndarray:
        """The next action `[A]`, running the encoder and the policy when the queue is empty."""
        if not self.queue:
            self.queue.extend(self.chunk()[: self.execute])
        return self.queue.popleft()

    def replay(self, episode: Episode) -> np.ndarray:
        """`PolicyRunner::replay`: the actions `(steps, A)` at frames `0, stride, 2 stride, ..`."""
        actions = []
        for t in range(len(episode.tactile)):
            self.observe(episode.tactile[t], episode.fingertip_pos[t], episode.wrist_pose[t])
            if t % self.stride == 0:
                actions.append(self.next_action())
        return np.stack(actions)


# --- the checks -----------------------------------------------------------------------


class Checks:
    """Collects and prints the comparisons."""

    def __init__(self) -> None:
        self.failed: list[str] = []

    def fail(self, name: str, why: str) -> None:
        """Records check `name` as failed, saying `why`."""
        print(f"FAIL  {name}: {why}")
        self.failed.append(name)

    def compare(self, name: str, what: str, ours: np.ndarray, theirs: np.ndarray) -> None:
        """`ours` (torch) against `theirs` (tactalign), element by element."""
        if ours.shape != theirs.shape:
            self.fail(name, f"torch gives {ours.shape}, tactalign {theirs.shape}")
            return
        diff = float(np.abs(ours.astype(np.float64) - theirs.astype(np.float64)).max())
        scale = float(np.abs(theirs).max())
        ok = diff <= TOLERANCE
        print(f"{'ok   ' if ok else 'FAIL '} {name}: {what}: max |torch - tactalign| = {diff:.1e} "
              f"(largest |value| {scale:.3g})")
        if not ok:
            self.failed.append(name)


def check_encoder(checks: Checks, binary: Path, encoder: Path, dataset: Path, out: Path,
                  dtype: torch.dtype) -> Path:
    """Torch latents of every window of `dataset` against those `tactalign encode` writes
    to `out`; returns `out`."""
    tactalign(binary, "encode", "--encoder", encoder, "--dataset", dataset, "--out", out)
    theirs, rows = load_latents(out)
    recording = read_recording(dataset)
    name = f"encoder {recording.embodiment} on {dataset.name}"
    if not np.array_equal(rows, latent_rows(recording)):
        checks.fail(name, f"{out}: rows are not every fingertip at every frame in order")
    else:
        ours = TorchEncoder.load(encoder, dtype).encode_recording(recording)
        checks.compare(name, f"{theirs.shape[0]} latents x {theirs.shape[1]}", ours, theirs)
    return out


def check_flow(checks: Checks, binary: Path, flow: Path, glove_latents: Path, out: Path, dtype: torch.dtype) -> Path:
    """The torch flow against `tactalign align` (writing `out`) on the same glove
    latents; returns `out`."""
    tactalign(binary, "align", "--flow", flow, "--latents", glove_latents, "--out", out)
    theirs, _ = load_latents(out)
    ours, steps = torch_align(flow, load_latents(glove_latents)[0], dtype)
    checks.compare(f"flow on {glove_latents.name}", f"{theirs.shape[0]} latents, {steps} Euler steps", ours, theirs)
    return out


def check_policy(checks: Checks, binary: Path, policy_run: Path, dataset: Path, out: Path,
                 dtype: torch.dtype) -> None:
    """The torch runner against `tactalign replay` on episode 0 of the robot recording `dataset`."""
    tactalign(binary, "replay", "--policy", policy_run, "--dataset", dataset, "--episode", 0, "--out", out)
    theirs = read_json(out)
    policy = TorchPolicy.load(policy_run, dtype)
    spec = policy.spec
    encoder = None
    if spec["latent_dim"]:
        encoder = TorchEncoder.load(resolve_recorded(spec["robot_encoder"], policy_run), dtype)
    episode = read_recording(dataset).episodes[0]
    runner = Runner(policy, encoder, episode.session_baseline)
    name = f"policy {policy_run.name} on {dataset.name} episode 0"
    if (theirs["frames_per_step"], theirs["control_hz"]) != (runner.stride, runner.control_hz):
        checks.fail(name, f"tactalign steps every {theirs['frames_per_step']} frames at {theirs['control_hz']} Hz, "
                          f"torch every {runner.stride} at {runner.control_hz} Hz")
        return
    ours = runner.replay(episode)
    cfg = spec["policy"]
    what = (f"{len(ours)} steps x {ours.shape[1]}, "
            f"{'touch' if encoder else 'no touch'}, history {cfg['history']}, "
            f"{'relative' if cfg['relative_actions'] else 'absolute'}")
    checks.compare(name, what, ours, np.asarray(theirs["actions"], dtype=np.float32))


def train_policies(binary: Path, run: Path, latents: dict[str, Path], out: Path) -> list[Path]:
    """Trains the policies to replay (tiny preset) under `out`, replacing earlier ones:
    pivoting (robot skin and wrist, 4 actions a chunk) robot-only, without touch, the
    full method, and robot-only with a history of 3 and relative actions; the light bulb
    (human demonstrations only, 30 Hz, 12 actions a chunk, no wrist) with the full method."""
    robot = ["--robot-latents", latents["robot"]]
    plans = {
        "pivoting_robot_only": ["pivoting", "robot_only", *robot],
        "pivoting_no_tactile": ["pivoting", "no_tactile"],
        "pivoting_full": ["pivoting", "full", *robot, "--human-latents", latents["pivoting"]],
        "pivoting_robot_only_relative_history3": ["pivoting", "robot_only", *robot, "--history", 3,
                                                  "--relative-actions"],
        "light_bulb_full": ["light_bulb", "full", "--robot-encoder", run / "encoder_robot",
                            "--human-latents", latents["light_bulb"]],
    }
    runs = []
    for name, (task, variant, *flags) in plans.items():
        policy_run = out / name
        shutil.rmtree(policy_run, ignore_errors=True)
        tactalign(binary, "train-policy", "--data", run, "--task", task, "--variant", variant, *flags,
                  "--preset", "tiny", "--out", policy_run)
        runs.append(policy_run)
    return runs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tactalign", type=Path, default=Path("target/debug/tactalign"), help="the tactalign binary")
    parser.add_argument("--work", type=Path, required=True, help="directory for the run and what is compared")
    parser.add_argument("--run", type=Path, help="a finished `pipeline --preset tiny` run (default: WORK/run, made "
                                                 "if not there)")
    parser.add_argument("--dtype", choices=["float32", "float64"], default="float32",
                        help="what the torch networks compute in (default float32, as tactalign)")
    args = parser.parse_args()
    torch.set_num_threads(2)
    dtype = getattr(torch, args.dtype)
    binary = args.tactalign.resolve()
    work = args.work.resolve()
    run = args.run.resolve() if args.run else work / "run"
    check = work / "check"
    check.mkdir(parents=True, exist_ok=True)

    if not args.run and not (run / "report" / "alignment.json").is_file():
        print(f"tactalign pipeline --preset tiny --out {run}", flush=True)
        start = time.perf_counter()
        tactalign(binary, "pipeline", "--preset", "tiny", "--out", run)
        print(f"  took {time.perf_counter() - start:.0f} s", flush=True)
    manifest = read_json(run / "manifest.json")
    cotrain = {(d["embodiment"], d["task"]): run / d["path"] for d in manifest["datasets"] if d["role"] == "cotrain"}

    start = time.perf_counter()
    checks = Checks()
    print(f"torch {torch.__version__}, {args.dtype}, {torch.get_num_threads()} threads; tolerance {TOLERANCE:g}")
    with torch.inference_mode():
        latents = {"robot": check_encoder(checks, binary, run / "encoder_robot", cotrain["robot", "pivoting"],
                                          check / "pivoting_robot.safetensors", dtype)}
        for task in ("pivoting", "light_bulb"):
            glove = check_encoder(checks, binary, run / "encoder_human", cotrain["human", task],
                                  check / f"{task}_human.safetensors", dtype)
            latents[task] = check_flow(checks, binary, run / "flow", glove,
                                       check / f"{task}_human_aligned.safetensors", dtype)
        for policy_run in train_policies(binary, run, latents, work / "policies"):
            task = read_json(pretrained(policy_run) / "config.json")["task"]["name"]
            # The light bulb has no robot demonstrations: it replays a pivoting recording.
            dataset = cotrain.get(("robot", task), cotrain["robot", "pivoting"])
            check_policy(checks, binary, policy_run, dataset, check / f"replay_{policy_run.name}.json", dtype)
    print(f"checks took {time.perf_counter() - start:.1f} s")
    if checks.failed:
        raise SystemExit(f"{len(checks.failed)} checks over {TOLERANCE:g} or inconsistent: {', '.join(checks.failed)}")
    print("all checks within tolerance")


if __name__ == "__main__":
    main()

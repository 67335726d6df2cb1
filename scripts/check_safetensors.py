"""Load what tactalign writes as safetensors with Python's `safetensors`.

    python scripts/check_safetensors.py weights ENCODER/checkpoints/last/pretrained_model/model.safetensors
    python scripts/check_safetensors.py policy POLICY/checkpoints/last/pretrained_model/model.safetensors
    python scripts/check_safetensors.py latents LATENTS.safetensors

`weights` / `policy`: every tensor is finite float32 and the encoder's (the
policy's) tensor names are present. `latents`: the four tensors of the latents
contract (README) with matching row counts.
"""

import sys

import numpy as np
from safetensors import safe_open
from safetensors.numpy import load_file


ENCODER_NAMES = ("online.pool.query", "online.pool.proj.weight", "online.embed.value.weight")
POLICY_NAMES = ("queries", "head.weight", "vae.cls", "decoder.layers.0.cross_attn.query.weight")


def check_weights(path, required=ENCODER_NAMES):
    tensors = load_file(path)
    assert tensors, f"{path}: no tensors"
    for name, t in tensors.items():
        assert t.dtype == np.float32, f"{path}: {name} is {t.dtype}"
        assert np.isfinite(t).all(), f"{path}: {name} holds non-finite values"
    for name in required:
        assert name in tensors, f"{path}: {name} missing (have {sorted(tensors)[:5]} ...)"
    print(f"{path}: {len(tensors)} tensors, {sum(t.size for t in tensors.values())} parameters")


def check_latents(path):
    tensors = load_file(path)
    latents = tensors["latents"]
    assert latents.dtype == np.float32 and latents.ndim == 2, latents.shape
    for name in ("episode_index", "frame_index", "fingertip"):
        col = tensors[name]
        assert col.dtype == np.int64 and col.shape == (latents.shape[0],), (name, col.shape)
    with safe_open(path, framework="numpy") as f:
        meta = f.metadata()
    assert meta["embodiment"] in ("human", "robot"), meta
    assert tensors["fingertip"].max() < len(meta["fingers"].split(",")), meta
    print(f"{path}: {latents.shape[0]} latents of dimension {latents.shape[1]} ({meta['embodiment']})")


if __name__ == "__main__":
    kind, path = sys.argv[1], sys.argv[2]
    checks = {"weights": check_weights, "policy": lambda p: check_weights(p, POLICY_NAMES), "latents": check_latents}
    checks[kind](path)

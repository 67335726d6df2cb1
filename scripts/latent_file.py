"""Reading the latent files of `tactalign encode` and `tactalign align`.

A latent file is safetensors: `latents` `(N, d)` with `episode_index`, `frame_index`
and `fingertip` per row (SPEC 3). Imported by the scripts beside it.
"""

from pathlib import Path

from safetensors.numpy import load_file


def load_latents(path: Path) -> dict:
    """Every tensor of the latent file at `path`, by name."""
    try:
        tensors = load_file(path)
    except FileNotFoundError:
        raise SystemExit(f"{path}: not found (see the script's docstring for the align step)") from None
    if "latents" not in tensors:
        raise SystemExit(f"{path}: no `latents` tensor")
    return tensors

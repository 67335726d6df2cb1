"""PyTorch eager reference for `cargo bench -p tactalign-models --bench policy_step`.

The same networks at the default preset's shapes, on one CPU thread, in
inference mode:

- robot path: subtract the session baseline from one raw skin frame, build the
  4 fingertip windows (10 x 30 x 3), encode them (taxel tokens, 2 pre-norm layers,
  d_model 64, 4 heads, cross-attention pooling to 128), run ACT (d_model 64,
  2 encoder layers, 1 decoder layer, 32 queries) at z = 0;
- human path: 4 glove windows (3 x 1 x 3, 9 tokens) through the glove encoder,
  the flow (MLP 129 -> 3 x 1024 -> 128, SiLU) with 100 Euler steps (and with the
  4-step fast path), then ACT.

Weights are random: latency depends on the shapes only.

    python bench/policy_step_torch.py        # needs torch and numpy
"""

import time

import numpy as np
import torch
from torch import nn

D_MODEL, HEADS, FF, LATENT, CHUNK, ACTION, FINGERS = 64, 4, 256, 128, 32, 6, 4


def stack(layers: int) -> nn.TransformerEncoder:
    layer = nn.TransformerEncoderLayer(D_MODEL, HEADS, FF, dropout=0.0, activation="gelu", batch_first=True, norm_first=True)
    return nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)


class TactileEncoder(nn.Module):
    def __init__(self, tokens: int, token_dim: int) -> None:
        super().__init__()
        self.tokens, self.token_dim = tokens, token_dim
        self.value = nn.Linear(token_dim, D_MODEL)
        self.position = nn.Linear(3, D_MODEL)
        self.positions = torch.randn(tokens, 3)
        self.blocks = stack(2)
        self.norm = nn.LayerNorm(D_MODEL)
        self.query = nn.Parameter(torch.randn(1, 1, D_MODEL) * 0.02)
        self.attn = nn.MultiheadAttention(D_MODEL, HEADS, batch_first=True)
        self.pool_norm = nn.LayerNorm(D_MODEL)
        self.proj = nn.Linear(D_MODEL, LATENT)

    def forward(self, windows: torch.Tensor) -> torch.Tensor:  # (B, W * n * 3) -> (B, d)
        b = windows.shape[0]
        if self.token_dim == 1:  # glove: one token per (frame, axis)
            tokens = windows.reshape(b, self.tokens, 1)
        else:  # skin: one token per taxel, its W x 3 values
            tokens = windows.reshape(b, -1, self.tokens, 3).permute(0, 2, 1, 3).reshape(b, self.tokens, self.token_dim)
        x = self.value(tokens) + self.position(self.positions)
        x = self.norm(self.blocks(x))
        pooled, _ = self.attn(self.query.expand(b, -1, -1), x, x, need_weights=False)
        return self.proj(self.pool_norm(pooled[:, 0]))


class Act(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.latent = nn.Linear(32, D_MODEL)
        self.proprio = nn.Linear(15, D_MODEL)
        self.tactile = nn.Linear(LATENT, D_MODEL)
        self.pos = nn.Parameter(torch.randn(1, 2 + FINGERS, D_MODEL) * 0.02)
        self.blocks = stack(2)
        self.norm = nn.LayerNorm(D_MODEL)
        self.queries = nn.Parameter(torch.randn(1, CHUNK, D_MODEL) * 0.02)
        layer = nn.TransformerDecoderLayer(D_MODEL, HEADS, FF, dropout=0.0, activation="gelu", batch_first=True, norm_first=True)
        self.decoder = nn.TransformerDecoder(layer, 1)
        self.decoder_norm = nn.LayerNorm(D_MODEL)
        self.head = nn.Linear(D_MODEL, ACTION)

    def forward(self, proprio: torch.Tensor, tactile: torch.Tensor) -> torch.Tensor:  # -> (B, C, A)
        b = proprio.shape[0]
        z = torch.zeros(b, 32)
        tokens = torch.cat([self.latent(z)[:, None], self.proprio(proprio)[:, None], self.tactile(tactile)], 1) + self.pos
        memory = self.norm(self.blocks(tokens))
        return self.head(self.decoder_norm(self.decoder(self.queries.expand(b, -1, -1), memory)))


class Flow(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        dims = [LATENT + 1, 1024, 1024, 1024, LATENT]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims, dims[1:]))

    def velocity(self, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        h = torch.cat([x, t], 1)
        for i, layer in enumerate(self.layers):
            h = layer(h)
            if i < len(self.layers) - 1:
                h = nn.functional.silu(h)
        return h

    def forward(self, x: torch.Tensor, steps: int = 100) -> torch.Tensor:
        dt = 1.0 / steps
        for i in range(steps):
            x = x + dt * self.velocity(x, torch.full((x.shape[0], 1), i * dt))
        return x


def percentiles(ms: list[float]) -> tuple[float, float]:
    s = sorted(ms)
    return s[len(s) // 2], s[len(s) * 99 // 100]


def main() -> None:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    skin, glove, act, flow = TactileEncoder(30, 30), TactileEncoder(9, 1), Act(), Flow()
    for m in (skin, glove, act, flow):
        m.eval()
    baseline = np.full(FINGERS * 30 * 3, 100.0, dtype=np.float32)
    frame = (100.0 + np.arange(FINGERS * 90) % 17).astype(np.float32)
    proprio = torch.full((1, 15), 0.05)
    robot_ms, human_ms = [], []
    with torch.inference_mode():
        for i in range(2050):
            start = time.perf_counter()
            processed = np.clip(frame - baseline, -1e5, 1e5)
            # Edge padding at an episode's start: the frame repeated 10 times.
            windows = np.repeat(processed.reshape(FINGERS, 1, 90), 10, axis=1).reshape(FINGERS, 900)
            latents = skin(torch.from_numpy(windows))
            chunk = act(proprio, latents[None])
            _ = chunk.numpy()
            if i >= 50:
                robot_ms.append(1e3 * (time.perf_counter() - start))
        glove_windows = torch.arange(FINGERS * 9, dtype=torch.float32).reshape(FINGERS, 9) * 40.0 + 500.0
        human_ms = {100: [], 4: []}
        for steps, ms in human_ms.items():
            for i in range(510):
                start = time.perf_counter()
                aligned = flow(glove(glove_windows), steps)
                _ = act(proprio, aligned[None]).numpy()
                if i >= 10:
                    ms.append(1e3 * (time.perf_counter() - start))
    print(f"torch {torch.__version__}, 1 thread, eager, inference_mode")
    p50, p99 = percentiles(robot_ms)
    print(f"robot path (skin frame -> 4 windows -> encoder -> ACT): p50 {p50:.2f} ms, p99 {p99:.2f} ms ({len(robot_ms)} steps)")
    for steps, ms in human_ms.items():
        p50, p99 = percentiles(ms)
        print(f"human path (4 glove windows -> encoder -> flow, {steps} Euler steps -> ACT): p50 {p50:.2f} ms, p99 {p99:.2f} ms ({len(ms)} steps)")


if __name__ == "__main__":
    main()

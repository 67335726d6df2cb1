"""PyTorch eager reference for `cargo bench -p tactalign-models --bench flow`.

The default preset's velocity MLP (129 -> 3 x 1024 -> 128, SiLU) on one CPU thread:

- training: steps per second at batch 512 and 4096 (x_t = (1 - t) h + t r, MSE to
  r - h, backward, AdamW with gradient-norm clipping at 1.0);
- alignment of 4 latents with 100, 16, 8, 4, 2 and 1 Euler steps, inference mode.

Weights and data are random: speed depends on the shapes only.

    python bench/flow_torch.py        # needs torch
"""

import time

import torch
from torch import nn

LATENT, HIDDEN = 128, 1024


class Velocity(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        dims = [LATENT + 1, HIDDEN, HIDDEN, HIDDEN, LATENT]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims, dims[1:]))

    def forward(self, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        h = torch.cat([x, t], 1)
        for i, layer in enumerate(self.layers):
            h = layer(h)
            if i < len(self.layers) - 1:
                h = nn.functional.silu(h)
        return h


def align(v: Velocity, x: torch.Tensor, steps: int) -> torch.Tensor:
    dt = 1.0 / steps
    for i in range(steps):
        x = x + dt * v(x, torch.full((x.shape[0], 1), i * dt))
    return x


def training(batch: int, steps: int) -> float:
    torch.manual_seed(0)
    v = Velocity()
    opt = torch.optim.AdamW(v.parameters(), lr=2e-4, weight_decay=0.0)
    h, r = torch.rand(8192, LATENT) - 0.5, torch.rand(8192, LATENT) - 0.5

    def step() -> None:
        idx = torch.randint(0, 8192, (batch,))
        hb, rb = h[idx], r[idx]
        t = torch.rand(batch, 1)
        loss = (v((1 - t) * hb + t * rb, t) - (rb - hb)).square().mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(v.parameters(), 1.0)
        opt.step()

    step()  # warm-up
    start = time.perf_counter()
    for _ in range(steps):
        step()
    return steps / (time.perf_counter() - start)


def main() -> None:
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, 1 thread, eager")
    for batch, steps in [(512, 40), (4096, 8)]:
        rate = training(batch, steps)
        print(f"flow train batch {batch}: {rate:.2f} steps/s ({rate * batch:.0f} pairs/s, {steps} steps)")
    v = Velocity().eval()
    x = ((torch.arange(4 * LATENT) % 37).float().reshape(4, LATENT) - 18.0) / 10.0
    with torch.inference_mode():
        for steps in [100, 16, 8, 4, 2, 1]:
            iters = min(max(2000 // steps, 100), 1000)
            ms = []
            for i in range(iters + 5):
                start = time.perf_counter()
                align(v, x, steps)
                if i >= 5:
                    ms.append(1e3 * (time.perf_counter() - start))
            ms.sort()
            p50, p99 = ms[len(ms) // 2], ms[len(ms) * 99 // 100]
            print(f"flow align 4 latents, {steps:>3} Euler steps: p50 {p50:.3f} ms, p99 {p99:.3f} ms ({iters} runs)")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""PyTorch twin of the Rust denoisers, timed the same way, for the Rust/PyTorch speed ratio.

Builds the same networks as `src/diffusion/burn_net.rs` from the same config (A = 10, T_p = 16,
cond = 60; U-Net down_dims [64, 128, 256], kernel 5, step-embedding 128; residual MLP hidden 256,
3 blocks, step-embedding 64), checks that the parameter counts agree with the Rust figures, and
times with the same protocol as `benches/diffusion.rs` in JSON mode:
- train step at batch 128: forward, weighted ε-MSE, backward, global grad-norm clip 5, AdamW
  (1e-4, (0.95, 0.999), wd 1e-6), EMA update; median of 10 (U-Net) / 50 (MLP) after 2 warm-ups;
  and the MLP's at batch 64 (the quick study's shape): median of 100 after 2 warm-ups;
- DDIM chunk inference (16 steps, eta 0) at batch 1 and 50: median of 10 after 2 warm-ups.

Usage (not part of the test suite; needs `pip install torch` from PyPI):

    XDIFF_BENCH_JSON=/tmp/rust.json RAYON_NUM_THREADS=2 cargo bench --bench diffusion
    python3 benches/reference/torch_ref.py --rust-json /tmp/rust.json --threads 2

It prints one JSON object with the PyTorch figures and the Rust/PyTorch ratio per figure
(< 1 means Rust is faster).
"""

import argparse
import json
import math
import statistics
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

A, T, COND = 10, 16, 60
K = 100


def sinusoidal(k, dim):
    half = dim // 2
    f = torch.exp(torch.arange(half, dtype=torch.float32) * -(math.log(10000.0) / (half - 1)))
    e = k.float()[:, None] * f[None, :]
    return torch.cat([e.sin(), e.cos()], dim=1)


class ConvBlock(nn.Module):
    def __init__(self, i, o, k):
        super().__init__()
        self.conv = nn.Conv1d(i, o, k, padding=k // 2)
        self.gn = nn.GroupNorm(8, o)

    def forward(self, x):
        return F.mish(self.gn(self.conv(x)))


class ResBlock(nn.Module):
    def __init__(self, i, o, cd, k):
        super().__init__()
        self.b1, self.b2 = ConvBlock(i, o, k), ConvBlock(o, o, k)
        self.cond = nn.Linear(cd, 2 * o)
        self.res = nn.Conv1d(i, o, 1) if i != o else nn.Identity()
        self.o = o

    def forward(self, x, c):
        h = self.b1(x)
        e = self.cond(F.mish(c)).reshape(c.shape[0], 2 * self.o, 1)
        h = self.b2(h * e[:, : self.o] + e[:, self.o :])
        return h + self.res(x)


class Unet1d(nn.Module):
    def __init__(self, down_dims=(64, 128, 256), k=5, dsed=128):
        super().__init__()
        cd = dsed + COND
        self.dsed = dsed
        self.step1, self.step2 = nn.Linear(dsed, 4 * dsed), nn.Linear(4 * dsed, dsed)
        all_dims = [A] + list(down_dims)
        in_out = list(zip(all_dims[:-1], all_dims[1:]))
        self.down = nn.ModuleList()
        for i, (di, do) in enumerate(in_out):
            last = i + 1 == len(in_out)
            self.down.append(nn.ModuleList([
                ResBlock(di, do, cd, k), ResBlock(do, do, cd, k),
                nn.Conv1d(do, do, 3, stride=2, padding=1) if not last else nn.Identity()]))
        m = all_dims[-1]
        self.mid = nn.ModuleList([ResBlock(m, m, cd, k), ResBlock(m, m, cd, k)])
        self.up = nn.ModuleList()
        for di, do in reversed(in_out[1:]):
            self.up.append(nn.ModuleList([
                ResBlock(2 * do, di, cd, k), ResBlock(di, di, cd, k),
                nn.ConvTranspose1d(di, di, 4, stride=2, padding=1)]))
        self.final_block = ConvBlock(down_dims[0], down_dims[0], k)
        self.final_conv = nn.Conv1d(down_dims[0], A, 1)

    def forward(self, x, k, cond):
        se = self.step2(F.mish(self.step1(sinusoidal(k, self.dsed))))
        g = torch.cat([se, cond], 1)
        x = x.transpose(1, 2)
        skips = []
        for r1, r2, ds in self.down:
            x = r2(r1(x, g), g)
            skips.append(x)
            x = ds(x)
        for m in self.mid:
            x = m(x, g)
        for r1, r2, us in self.up:
            x = torch.cat([x, skips.pop()], 1)
            x = us(r2(r1(x, g), g))
        return self.final_conv(self.final_block(x)).transpose(1, 2)


class MlpBlock(nn.Module):
    def __init__(self, h, cd):
        super().__init__()
        self.l1, self.n1 = nn.Linear(h, h), nn.LayerNorm(h)
        self.film, self.l2 = nn.Linear(cd, 2 * h), nn.Linear(h, h)
        self.h = h

    def forward(self, x, c):
        y = F.mish(self.n1(self.l1(x)))
        e = self.film(F.mish(c))
        y = y * e[:, : self.h] + y + e[:, self.h :]
        return x + self.l2(y)


class Mlp(nn.Module):
    def __init__(self, hidden=256, blocks=3, dsed=64):
        super().__init__()
        cd = dsed + COND
        self.dsed = dsed
        self.step1, self.step2 = nn.Linear(dsed, 2 * dsed), nn.Linear(2 * dsed, dsed)
        self.inp = nn.Linear(T * A + cd, hidden)
        self.blocks = nn.ModuleList([MlpBlock(hidden, cd) for _ in range(blocks)])
        self.out = nn.Linear(hidden, T * A)

    def forward(self, x, k, cond):
        b = x.shape[0]
        se = self.step2(F.mish(self.step1(sinusoidal(k, self.dsed))))
        c = torch.cat([se, cond], 1)
        h = self.inp(torch.cat([x.reshape(b, -1), c], 1))
        for blk in self.blocks:
            h = blk(h, c)
        return self.out(F.mish(h)).reshape(b, T, A)


def batch(b, m, s):
    i = torch.arange(b * m, dtype=torch.float32)
    return torch.sin(i * 0.37 + s)


def median_ms(f, warm, iters):
    """Medians of (wall, process CPU) ms per call, as benches/diffusion.rs measures them."""
    for _ in range(warm):
        f()
    ts, cs = [], []
    for _ in range(iters):
        t, c = time.perf_counter(), time.process_time()
        f()
        ts.append((time.perf_counter() - t) * 1e3)
        cs.append((time.process_time() - c) * 1e3)
    return statistics.median(ts), statistics.median(cs)


def put(out, key, ms):
    out[f"{key}_ms"], out[f"{key}_cpu_ms"] = ms


def cosine_alpha_bar():
    f = lambda s: math.cos((s + 0.008) / 1.008 * math.pi / 2) ** 2
    betas = [min(1 - f((i + 1) / K) / f(i / K), 0.999) for i in range(K)]
    ab, acc = [], 1.0
    for b in betas:
        acc *= 1 - b
        ab.append(acc)
    return ab


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rust-json", help="figures written by XDIFF_BENCH_JSON=... cargo bench --bench diffusion")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    ab = cosine_alpha_bar()
    out = {"torch": torch.__version__, "threads": args.threads}
    for name, net in [("unet", Unet1d()), ("mlp", Mlp())]:
        out[f"{name}_params"] = sum(p.numel() for p in net.parameters())
        ema = [p.detach().clone() for p in net.parameters()]
        opt = torch.optim.AdamW(net.parameters(), lr=1e-4, betas=(0.95, 0.999), eps=1e-8, weight_decay=1e-6)

        def make_step(b):
            x = batch(b, T * A, 0.0).reshape(b, T, A)
            e = batch(b, T * A, 1.0).reshape(b, T, A)
            c = batch(b, COND, 2.0).reshape(b, COND)
            k = torch.arange(b) % K
            w = torch.ones(b) / b

            def step():
                opt.zero_grad(set_to_none=True)
                mse = ((net(x, k, c) - e) ** 2).reshape(b, -1).mean(1)
                (mse * w).sum().backward()
                torch.nn.utils.clip_grad_norm_(net.parameters(), 5.0)
                opt.step()
                with torch.no_grad():
                    for q, p in zip(ema, net.parameters()):
                        q.mul_(0.99).add_(p, alpha=0.01)

            return step

        iters = 10 if name == "unet" else 50
        put(out, f"{name}_train_b128", median_ms(make_step(128), 2, iters))
        if name == "mlp":
            # The quick study's training shape.
            put(out, "mlp_train_b64", median_ms(make_step(64), 2, 100))

        def infer(bb):
            cond = batch(bb, COND, 2.0).reshape(bb, COND)
            g = torch.Generator().manual_seed(0)
            xx = torch.randn(bb, T, A, generator=g)
            ts = list(range(90, -1, -6))
            with torch.no_grad():
                for t in ts:
                    eps = net(xx, torch.full((bb,), t), cond)
                    a_t, a_p = ab[t], (ab[t - 6] if t - 6 >= 0 else 1.0)
                    x0 = ((xx - math.sqrt(1 - a_t) * eps) / math.sqrt(a_t)).clamp(-1, 1)
                    xx = math.sqrt(a_p) * x0 + math.sqrt(1 - a_p) * eps
            return xx

        for bb in (1, 50):
            put(out, f"{name}_ddim16_b{bb}", median_ms(lambda: infer(bb), 2, 10))
    if args.rust_json:
        with open(args.rust_json) as f:
            rust = json.load(f)
        out["rust"] = rust
        out["ratio_rust_over_torch"] = {
            key: rust[key] / out[key] for key in out if key.endswith("_ms") and key in rust
        }
        for name in ("unet", "mlp"):
            if rust.get(f"{name}_params") != out[f"{name}_params"]:
                out[f"{name}_params_mismatch"] = [rust.get(f"{name}_params"), out[f"{name}_params"]]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

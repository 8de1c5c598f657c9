#!/usr/bin/env python3
"""spindrift's guided filter against OpenCV's (cv2.ximgproc.guidedFilter) on the same images,
in one run: time ratio and each one's error against a float64 reference.

    python3 -m pip install numpy opencv-contrib-python-headless
    cargo build --release -p spindrift-examples
    python3 scripts/compare_opencv.py [--bin target/release/spindrift] [--repeat 200]

OpenCV pads with BORDER_REFLECT and works in float32 with an approximate reciprocal, so its
error is measured in the interior (2r from the border); spindrift's is given both in the
interior and on the whole image (it clips windows at the border, as docs/DESIGN.md §3.2 fixes). Times
are medians over --repeat calls in-process (OpenCV through Python, spindrift through
`spindrift bench filter --input`), on the whole image, one thread count (the default) each.
"""
import argparse
import os
import subprocess
import tempfile
import time

import numpy as np
import cv2


def box_mean(a, r):
    """Mean over the (2r+1)^2 window clipped at the border, float64, via cumulative sums."""
    h, w = a.shape
    s = np.zeros((h + 1, w + 1))
    s[1:, 1:] = np.cumsum(np.cumsum(a, axis=0), axis=1)
    z = np.arange(h)
    x = np.arange(w)
    z0 = np.clip(z - r, 0, h)
    z1 = np.clip(z + r + 1, 0, h)
    x0 = np.clip(x - r, 0, w)
    x1 = np.clip(x + r + 1, 0, w)
    tot = s[z1][:, x1] - s[z0][:, x1] - s[z1][:, x0] + s[z0][:, x0]
    cnt = (z1 - z0)[:, None] * (x1 - x0)[None, :]
    return tot / cnt


def reference(p, r, eps):
    p = p.astype(np.float64)
    c = p.mean()
    q = p - c  # shift: exact in float64 for these magnitudes, keeps the variance clean
    mu = box_mean(q, r)
    var = np.maximum(box_mean(q * q, r) - mu * mu, 0.0)
    a = var / (var + eps)
    b = mu - a * mu
    return box_mean(a, r) * q + box_mean(b, r) + c


def images(seed, h, w):
    rng = np.random.default_rng(seed)
    x = np.linspace(0, 1, w)[None, :]
    z = np.linspace(0, 1, h)[:, None]
    yield "random", rng.random((h, w)).astype(np.float32)
    yield "smooth", (0.5 + 0.4 * np.sin(5 * x) * np.cos(3 * z)).astype(np.float32)
    step = np.where(x + 0.3 * z > 0.5, 0.9, 0.1)
    yield "step", np.broadcast_to(step, (h, w)).astype(np.float32).copy()
    depth = 0.6 + 0.2 * np.sin(4 * x) - 0.3 * (x > 0.7) + 0.01 * (rng.random((h, w)) - 0.5)
    yield "depth-like", np.clip(depth, 0, 1).astype(np.float32)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/spindrift")
    ap.add_argument("--repeat", type=int, default=200)
    ap.add_argument("--eps", type=float, default=0.01)
    ap.add_argument("--sizes", default="288x144,2048x2048")
    args = ap.parse_args()
    print("size       image       r  opencv_us  spindrift_us  ratio  opencv_err(int)  spindrift_err(int)  spindrift_err(all)")
    with tempfile.TemporaryDirectory() as d:
        for size in args.sizes.split(","):
            w, h = (int(v) for v in size.split("x"))
            reps = args.repeat if w * h <= 500_000 else max(5, args.repeat // 20)
            for name, img in images(7, h, w):
                inp = os.path.join(d, "in.npy")
                out = os.path.join(d, "out.npy")
                np.save(inp, img)
                for r in (2, 5, 7):
                    ref = reference(img, r, args.eps)
                    cvq = cv2.ximgproc.guidedFilter(guide=img, src=img, radius=r, eps=args.eps, dDepth=-1)
                    ts = []
                    for _ in range(reps):
                        t = time.perf_counter()
                        cv2.ximgproc.guidedFilter(guide=img, src=img, radius=r, eps=args.eps, dDepth=-1)
                        ts.append(time.perf_counter() - t)
                    cv_us = float(np.median(ts)) * 1e6
                    subprocess.run([args.bin, "filter", "--input", inp, "--output", out,
                                    "--radius", str(r), "--eps", str(args.eps)], check=True)
                    sq = np.load(out)
                    b = subprocess.run([args.bin, "bench", "filter", "--input", inp, "--radius", str(r),
                                        "--eps", str(args.eps), "--repeat", str(reps)],
                                       check=True, capture_output=True, text=True).stdout
                    sp_us = float(b.strip().splitlines()[-1].split("=")[1])
                    m = 2 * r
                    inner = (slice(m, h - m), slice(m, w - m))
                    e_cv = np.abs(cvq.astype(np.float64) - ref)[inner].max()
                    e_sp_in = np.abs(sq.astype(np.float64) - ref)[inner].max()
                    e_sp = np.abs(sq.astype(np.float64) - ref).max()
                    print(f"{w}x{h:<5} {name:<11} {r}  {cv_us:9.1f}  {sp_us:12.1f}  {sp_us / cv_us:5.2f}  "
                          f"{e_cv:15.2e}  {e_sp_in:18.2e}  {e_sp:18.2e}", flush=True)


if __name__ == "__main__":
    main()

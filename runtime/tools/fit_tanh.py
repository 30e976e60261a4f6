"""Fits the rational tanh of `src/activation.rs`: x·P(x²)/Q(x²), P of degree 4, monic Q of degree 3,
on [0, 7.905311] (the clamp), minimising the maximum absolute error.

Method: a linearised least-squares fit of x·P(t) − tanh(x)·Q(t) ≈ 0 (t = x²), reweighted by 1/Q
(Sanathanan–Koerner) and by the error's magnitude (Lawson), iterated towards the minimax solution;
then Q is scaled to be monic and the coefficients rounded to f32. Prints the coefficients and the f32
error on a dense grid; `cargo test -p pgmorl-runtime --test tanh` checks every f32.

    python3 -m venv /tmp/fit && /tmp/fit/bin/pip install numpy && /tmp/fit/bin/python runtime/tools/fit_tanh.py
"""
import numpy as np
from numpy.polynomial import polynomial as poly

CLAMP = np.float32(7.905311)
DP, DQ = 4, 3

x = np.unique(np.concatenate([np.linspace(0, float(CLAMP), 40000), float(CLAMP) - np.geomspace(1e-7, 1, 4000)]))
t, y = x * x, np.tanh(x)
weights, q_at, best = np.ones_like(x), np.ones_like(x), None
for _ in range(400):
    a = np.hstack([x[:, None] * t[:, None] ** np.arange(DP + 1), -(y[:, None] * t[:, None] ** np.arange(1, DQ + 1))])
    w = weights / q_at
    sol, *_ = np.linalg.lstsq(a * w[:, None], y * w, rcond=None)
    p, q = sol[: DP + 1], np.concatenate([[1.0], sol[DP + 1 :]])
    q_at = poly.polyval(t, q)
    err = x * poly.polyval(t, p) / q_at - y
    if best is None or np.abs(err).max() < best[0]:
        best = (np.abs(err).max(), p.copy(), q.copy())
    weights = weights * (np.abs(err) + 1e-300) ** 0.3
    weights = np.maximum(weights / weights.max(), 1e-14)

worst, p, q = best
p, q = (p / q[-1]).astype(np.float32), (q / q[-1]).astype(np.float32)


def tanh32(xs):
    """The Rust function's operations, in f32 and in the same order."""
    xs = np.clip(xs.astype(np.float32), -CLAMP, CLAMP)
    x2 = xs * xs
    pp = np.full_like(xs, p[-1])
    for c in p[-2::-1]:
        pp = pp * x2 + c
    qq = x2 + q[-2]
    for c in q[-3::-1]:
        qq = qq * x2 + c
    return xs * pp / qq


grid = np.linspace(0, 12, 4_000_001).astype(np.float32)
e = np.abs(tanh32(grid).astype(np.float64) - np.tanh(grid.astype(np.float64)))
print(f"f64 fit max error {worst:.3g}; f32 evaluation max error {e.max():.3g} at x = {grid[e.argmax()]}")
print("P (highest degree first):", [repr(float(v)) for v in p[::-1]])
print("Q (highest degree first):", [repr(float(v)) for v in q[::-1]])

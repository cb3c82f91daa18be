#!/usr/bin/env python3
"""The baseline a user would otherwise reach for: a plain per-point fit with scipy.

For every lit point of a Lucent run file (docs/run-file.md) and every channel, fits Eq. 1 with
n terms, Rd(r) = sum_k c_k exp(-d_k r), to the point's stored samples by
scipy.optimize.least_squares on the log objective of Eq. 4, residual ln(Rd(r_i) / s_i), with
c_k = exp(a_k) and d_k = exp(b_k) so both stay positive. The same samples Lucent fitted (read
back from /samples), no outlier rejection, no term dropping: what a first script would do.

Times the fitting loop alone (perf_counter; reading the file is left out) and reports, over the
points that both fitted, the pooled RMS of the log residual of the scipy fit and of Lucent's
model of --variant (an iso per-channel variant: /variants/NAME/params) on the same samples.

    scripts/scipy_fit.py RUN.h5 [--variant iso_channel] [--terms 3] [--out RESULT.json]

Needs Debian's python3-numpy, python3-scipy and python3-h5py (scripts/setup.sh installs them);
`lucent bench` runs it on one run file per sweep (apps/bench_command.cc).
"""

import argparse
import json
import os
import sys
import time

# One thread, as Lucent's baseline run: BLAS threads only fight over 6 x 100 matrices.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import h5py
import numpy as np
from scipy.optimize import least_squares


def start_values(r, s, n):
    """Fall-offs spread geometrically over the sampled distances; scales from the nearest."""
    r_min = max(float(r.min()), 1e-3)
    r_max = max(float(r.max()), 2 * r_min)
    d = np.geomspace(3.0 / r_min, 1.0 / r_max, n) if n > 1 else np.array([1.0 / np.mean(r)])
    near = s[np.argmin(r)]
    c = np.full(n, near / n) * np.exp(d * r_min)
    return np.concatenate([np.log(c), np.log(d)])


def model(x, r, n):
    c = np.exp(x[:n])
    d = np.exp(x[n:])
    return np.exp(-np.outer(r, d)) @ c


def fit_channel(r, s, n):
    """Eq. 4 by least_squares (trust-region reflective, analytic Jacobian, 100 evaluations)."""
    x0 = start_values(r, s, n)
    log_s = np.log(s)

    def residual(x):
        m = model(x, r, n)
        return np.log(np.maximum(m, 1e-300)) - log_s

    def jacobian(x):
        terms = np.exp(x[:n])[None, :] * np.exp(-np.outer(r, np.exp(x[n:])))
        share = terms / np.maximum(terms.sum(axis=1, keepdims=True), 1e-300)
        return np.hstack([share, -share * np.outer(r, np.exp(x[n:]))])

    result = least_squares(residual, x0, jac=jacobian, method="trf", max_nfev=100)
    return result.fun


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run", help="run file written by `lucent fit`")
    parser.add_argument("--variant", default="iso_channel", help="Lucent variant to compare")
    parser.add_argument("--terms", type=int, default=3, help="exponential terms n")
    parser.add_argument("--out", help="write the result as JSON here")
    args = parser.parse_args()

    with h5py.File(args.run, "r") as f:
        fmt = f.attrs["format"]
        if not (fmt.decode() if isinstance(fmt, bytes) else str(fmt)).startswith("lucent-run/"):
            sys.exit(f"scipy_fit.py: {args.run}: not a Lucent run file")
        group = f"variants/{args.variant}"
        if group not in f:
            sys.exit(f"scipy_fit.py: {args.run}: no variant {args.variant}")
        if int(f[group].attrs["num_segments"]) != 1 or int(f[group].attrs["shared_falloff"]):
            sys.exit(f"scipy_fit.py: {args.variant}: not an isotropic per-channel variant")
        index = f["samples/index"][:]
        rows = f["samples/rows"][:]
        params = f[f"{group}/params"][:]
        state = f[f"{group}/state"][:]

    points = []
    for p, (first, count, _) in enumerate(index):
        if first < 0 or count == 0 or state[p]["status"] != 1 or not params[p]["has_model"]:
            continue
        points.append((p, rows[first : first + count]))

    scipy_sq = 0.0
    lucent_sq = 0.0
    scored = 0
    start = time.perf_counter()
    fits = []
    for p, samples in points:
        r = samples["r_mm"].astype(np.float64)
        values = samples["value"].astype(np.float64)
        for ch in range(values.shape[1]):
            s = values[:, ch]
            ok = s > 0
            if ok.sum() < 2 * args.terms:
                continue
            fits.append((p, ch, ok, fit_channel(r[ok], s[ok], args.terms)))
    fit_seconds = time.perf_counter() - start

    by_point = dict(points)
    for p, ch, ok, res in fits:
        samples = by_point[p]
        r = samples["r_mm"].astype(np.float64)[ok]
        s = samples["value"].astype(np.float64)[ok, ch]
        n = int(params[p]["num_terms"][0, ch])
        c = params[p]["c"][0, ch, :n]
        d = params[p]["falloff_per_mm"][0, ch, :n]
        lucent = np.exp(-np.outer(r, d)) @ c
        e = np.log(np.maximum(lucent, 1e-300) / s)
        scipy_sq += float(np.sum(res**2))
        lucent_sq += float(np.sum(e**2))
        scored += len(s)

    result = {
        "run": args.run,
        "variant": args.variant,
        "terms": args.terms,
        "points": len(points),
        "channel_fits": len(fits),
        "samples": scored,
        "fit_seconds": fit_seconds,
        "scipy_log_rms": (scipy_sq / scored) ** 0.5 if scored else float("nan"),
        "lucent_log_rms": (lucent_sq / scored) ** 0.5 if scored else float("nan"),
    }
    text = json.dumps(result, indent=1)
    if args.out:
        with open(args.out, "w") as out:
            out.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()

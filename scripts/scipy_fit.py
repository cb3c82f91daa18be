#!/usr/bin/env python3
"""The baseline a user would otherwise reach for: a plain per-point fit with scipy.

Two modes.

Run-file mode (`lucent bench` runs it on one run file per sweep, apps/bench_command.cc): for
every lit point of a Lucent run file (docs/run-file.md) and every channel, fits Eq. 1 with
n terms, Rd(r) = sum_k c_k exp(-d_k r), to the point's stored samples by
scipy.optimize.least_squares on the log objective of Eq. 4, residual ln(Rd(r_i) / s_i), with
c_k = exp(a_k) and d_k = exp(b_k) so both stay positive. The same samples Lucent fitted (read
back from /samples), no outlier rejection, no term dropping: what a first script would do.
Times the fitting loop alone (perf_counter; reading the file is left out) and reports, over the
points that both fitted, the pooled RMS of the log residual of the scipy fit and of Lucent's
model of --variant (an iso per-channel variant: /variants/NAME/params) on the same samples.

    scripts/scipy_fit.py RUN.h5 [--variant iso_channel] [--terms 3] [--out RESULT.json]

Sweep mode: the whole straightforward pipeline from a sweep directory (SPEC.md section 2), judged
on the sweep's held-out spots (section 4) and, with --lucent-predictions, Lucent's renders of the
same spots judged by the same scorer:

    scripts/scipy_fit.py --sweep SWEEP --out RESULT.json [--lucent-predictions DIR]
                         [--terms 3] [--segments 8] [--texture | --no-texture]

  1. sweep.yaml and the frames (scripts/exr.py); noise floor from sweep.yaml, else estimated
     (estimate_noise_floor: fourth differences far from the spot, MAD).
  2. Spot per frame: the intensity-weighted centroid of the blob above half maximum of the
     channel mean; a frame whose peak is not 10 floors above its median has no spot (skipped).
  3. Best-centred frame per pixel: the frame whose spot lies in the pixel nearest its centre.
  4. Per lit pixel and channel, the samples are the pixels of its frame above 3 noise floors in
     THAT channel, below saturation, outside the lit pixel (r_mm, theta from the spot). Fit:
     3 exponentials with least_squares(method='lm') (analytic Jacobian) on ln(model / s), then
     Eq. 3 with 8 hat-blended direction segments (SPEC.md section 1), every segment started from
     that isotropic fit (2 L n = 48 parameters; with fewer samples the isotropic fit is kept).
  5. Texture rho(xo) by Eq. 6: mean of s / Rd over the valid samples of all lit points at xo.
  6. Each truth/heldout.csv spot predicted as rho(xo) sum_j w_j Rd_j(xo - spot) over the fitted
     lit points at the four pixel centres around the spot (bilinear weights, renormalised; else
     the first of the 3 x 3 pixels around it), as Lucent does (nodes/predict.h), and scored
     against truth/heldout/NNNN.exr: RMS of ln(pred / true) over the pixels and channels whose
     truth lies in [3 noise floors, saturation) at >= 1.5 px from the spot (a prediction <= 0
     counts ln 1e4). Reported per channel and overall, as the mean over spots of the per-spot
     RMS and as the RMS pooled over all spots.
Prints one line (scipy, lucent, ratio lucent / scipy, fit time); RESULT.json has every number.

Needs Debian's python3-numpy, python3-scipy, python3-yaml (sweep mode) and python3-h5py (run-file
mode); scripts/setup.sh installs them.
"""

import argparse
import json
import math
import os
import sys
import time

# One thread, as Lucent's baseline run: BLAS threads only fight over 6 x 100 matrices.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np
from scipy.optimize import least_squares

# exr.py sits beside this script (also when it is run from elsewhere or imported).
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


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


def run_file_main(argv):
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n")[0],
        epilog="The sweep mode: scipy_fit.py --sweep SWEEP --out RESULT.json [...] (--sweep --help)")
    parser.add_argument("run", help="run file written by `lucent fit`")
    parser.add_argument("--variant", default="iso_channel", help="Lucent variant to compare")
    parser.add_argument("--terms", type=int, default=3, help="exponential terms n")
    parser.add_argument("--out", help="write the result as JSON here")
    args = parser.parse_args(argv)

    import h5py  # only the run-file mode needs it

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


# ---------------------------------------------------------------------------------------------
# Sweep mode: the whole baseline pipeline from a sweep directory (SPEC.md section 2) to the
# held-out error (section 4), so that Lucent and scipy are judged by one scorer.

LOG_BAD_PREDICTION = math.log(1e4)  # a held-out pixel predicted <= 0 (model/error_metric.h)
HELDOUT_NOISE_FLOORS = 3.0
HELDOUT_MIN_SPOT_DISTANCE_PX = 1.5
SPOT_MIN_SNR = 10.0  # a frame whose peak stands less than this many floors above its median
MAX_TEXTURE_RATIO = 2.0**32  # ratios s / Rd at or above it (an underflowed Rd) are left out
# LM's stopping tolerances. least_squares' defaults (ftol = xtol = 1e-8) spend most of their
# evaluations wandering along the flat directions of 48 parameters (a term that died, two terms
# that merged): on a 10 x 10 px Monte Carlo sweep (docs/performance.md) the baseline's held-out
# error was 0.2002 in 193 s at the defaults, 0.2001 in 22 s at 1e-6 and 0.2002 in 5.1 s at 1e-4.
LM_OPTIONS = {"ftol": 1e-4, "xtol": 1e-4}


def fail(message):
    sys.exit(f"scipy_fit.py: error: {message}")


def per_channel(value, channels, what):
    """A scalar or a per-channel list as one float per channel."""
    if isinstance(value, (list, tuple)):
        if len(value) != len(channels):
            fail(f"sweep.yaml: {what}: {len(value)} values for {len(channels)} channels")
        return np.array([float(v) for v in value])
    return np.full(len(channels), float(value))


def load_sweep(sweep_dir):
    """sweep.yaml (lucent-sweep/1) and every frame: a dict with the frames as (F, H, W, C)."""
    import glob

    import yaml
    from exr import ExrError, read_exr

    path = os.path.join(sweep_dir, "sweep.yaml")
    try:
        with open(path) as f:
            manifest = yaml.safe_load(f)
    except (OSError, yaml.YAMLError) as e:
        fail(f"{path}: {e}")
    if not isinstance(manifest, dict) or manifest.get("format") != "lucent-sweep/1":
        fail(f"{path}: format: expected lucent-sweep/1")
    for key in ("pixel_pitch_mm", "channels", "frames"):
        if key not in manifest:
            fail(f"{path}: {key}: missing")
    channels = [str(c) for c in manifest["channels"]]
    frames = manifest["frames"]
    if isinstance(frames, str):
        names = sorted(glob.glob(os.path.join(sweep_dir, frames)))
    else:
        names = [os.path.join(sweep_dir, str(f)) for f in frames]
    if not names:
        fail(f"{path}: frames: no frame files")
    data = []
    kept = []
    skipped = {}
    window = None
    for name in names:
        try:
            planes, origin = read_exr(name)
        except (ExrError, OSError) as e:
            skipped[name] = str(e)
            continue
        missing = [c for c in channels if c not in planes]
        if missing:
            skipped[name] = f"missing channel '{missing[0]}'"
            continue
        frame = np.stack([planes[c] for c in channels], axis=-1)
        if window is None:
            window = (origin, frame.shape)
        elif window != (origin, frame.shape):
            skipped[name] = "another data window"
            continue
        data.append(frame)
        kept.append(name)
    if not data:
        fail(f"{path}: no readable frame")
    saturation = manifest.get("saturation")
    return {
        "dir": sweep_dir,
        "pitch_mm": float(manifest["pixel_pitch_mm"]),
        "channels": channels,
        "noise_floor": manifest.get("noise_floor"),
        "saturation": math.inf if saturation is None else float(saturation),
        "frames": np.stack(data),
        "names": kept,
        "unreadable": skipped,
    }


def estimate_noise_floor(frames, spots, saturation):
    """Per-channel robust noise sigma from fourth differences far from the spot.

    e = I(x-2) - 4 I(x-1) + 6 I(x) - 4 I(x+1) + I(x+2) along rows and columns (white noise of
    sigma gives var(e) = 70 sigma^2; an offset or a cubic trend gives 0), of the stencils whose
    five pixels are finite, unsaturated and at least 12 px from the frame's spot (6 px when that
    leaves fewer than 1000 residuals per channel, as on a 16 x 16 field); sigma = 1.4826 MAD(e) /
    sqrt(70). The same estimator as Lucent's nodes/noise_floor.h, without its subsampling.
    """
    _, h, w, nc = frames.shape
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    for min_distance in (12.0, 6.0, 3.0):
        residuals = [[] for _ in range(nc)]
        for f, spot in enumerate(spots):
            if spot is None:
                continue
            far = np.hypot(xx - spot[0], yy - spot[1]) >= min_distance
            img = frames[f]
            ok = far[..., None] & np.isfinite(img) & (img < saturation)
            for axis in (0, 1):
                n = img.shape[axis]
                if n < 5:
                    continue
                sl = [slice(None)] * 3

                def part(i, sl=sl, axis=axis, n=n):
                    sl[axis] = slice(i, n - 4 + i)
                    return tuple(sl)

                e = (img[part(0)] - 4 * img[part(1)] + 6 * img[part(2)] - 4 * img[part(3)]
                     + img[part(4)])
                good = ok[part(0)] & ok[part(1)] & ok[part(2)] & ok[part(3)] & ok[part(4)]
                for c in range(nc):
                    residuals[c].append(e[..., c][good[..., c]])
        pooled = [np.concatenate(r) if r else np.zeros(0) for r in residuals]
        if min(len(r) for r in pooled) >= 1000 or min_distance == 3.0:
            break
    sigma = np.zeros(nc)
    for c, e in enumerate(pooled):
        if len(e):
            sigma[c] = 1.4826 * np.median(np.abs(e - np.median(e))) / math.sqrt(70.0)
    return sigma, min_distance


def detect_spot(frame, noise):
    """The baseline's centroid spot: the intensity-weighted centroid (weights I - median) of the
    8-connected blob above half maximum of the channel mean that holds the peak, in SPEC.md
    section 1 pixel units; None when the peak is not SPOT_MIN_SNR floors above the median."""
    from scipy import ndimage

    img = frame.mean(axis=-1)
    finite = np.isfinite(img)
    if not finite.any():
        return None
    img = np.where(finite, img, -np.inf)
    background = float(np.median(img[finite]))
    peak_index = np.unravel_index(np.argmax(img), img.shape)
    peak = float(img[peak_index])
    if peak - background <= SPOT_MIN_SNR * noise:
        return None
    labels, _ = ndimage.label(img >= background + 0.5 * (peak - background),
                              structure=np.ones((3, 3)))
    blob = labels == labels[peak_index]
    rows, cols = np.nonzero(blob)
    weight = img[rows, cols] - background
    total = weight.sum()
    return (float((weight * (cols + 0.5)).sum() / total), float((weight * (rows + 0.5)).sum() / total))


def select_frames(spots, width, height):
    """Best-centred frame per pixel: among the frames whose spot lies in the pixel, the one
    nearest its centre (ties to the lower frame index); -1 where none."""
    best = np.full((height, width), -1)
    dist = np.full((height, width), np.inf)
    for f, spot in enumerate(spots):
        if spot is None:
            continue
        c, r = math.floor(spot[0]), math.floor(spot[1])
        if not (0 <= c < width and 0 <= r < height):
            continue
        d = math.hypot(spot[0] - c - 0.5, spot[1] - r - 0.5)
        if d < dist[r, c]:
            dist[r, c] = d
            best[r, c] = f
    return best


def hat_weights(theta, num_segments):
    """Segments l0, l1 = l0 + 1 (mod L) and their hat weights (SPEC.md section 1)."""
    u = theta * num_segments / (2 * math.pi)
    base = np.floor(u)
    w1 = u - base
    l0 = base.astype(np.int64) % num_segments
    if num_segments == 1:
        return l0, l0, np.ones_like(u), np.zeros_like(u)
    return l0, (l0 + 1) % num_segments, 1.0 - w1, w1


def offsets(width, height, spot, pitch_mm):
    """Distance (mm) and direction of every pixel centre from a spot: (H, W) arrays."""
    yy, xx = np.mgrid[0:height, 0:width] + 0.5
    dx = xx - spot[0]
    dy = yy - spot[1]
    theta = np.mod(np.arctan2(dy, dx), 2 * math.pi)
    return pitch_mm * np.hypot(dx, dy), theta


def hat_matrix(theta, num_segments):
    """The hat weights as a dense (N, L) matrix: w_l(theta_i), two nonzero per row."""
    l0, l1, w0, w1 = hat_weights(theta, num_segments)
    weights = np.zeros((len(theta), num_segments))
    rows = np.arange(len(theta))
    weights[rows, l0] += w0
    weights[rows, l1] += w1
    return weights


def segment_terms(x, r, n):
    """c_lk exp(-d_lk r_i) for every sample and segment: (N, L, n), and d (L, n);
    x = [a (L x n), b (L x n)] with c = exp(a), d = exp(b)."""
    ab = x.reshape(2, -1, n)
    # Clipped so that a term LM sends off to a huge scale or fall-off stays finite (a sum of
    # three terms of e^300 and its squares in MINPACK do not overflow).
    d = np.exp(np.clip(ab[1], -30.0, 30.0))
    return np.exp(np.clip(ab[0][None] - d[None] * r[:, None, None], -300.0, 300.0)), d


def segment_model(x, r, weights, n):
    """Eq. 3: Rd = sum_l w_l(theta) sum_k c_kl exp(-d_kl r); weights from hat_matrix."""
    terms, _ = segment_terms(x, r, n)
    return np.einsum("il,ilk->i", weights, terms)


def fit_segments(r, s, theta, n, num_segments, x_iso):
    """Eq. 4 over the hat-blended segments, by least_squares(method='lm') with the analytic
    Jacobian, every segment started from the isotropic fit x_iso:
        d ln Rd / d a_kl = w_l c_kl e^(-d_kl r) / Rd,   d ln Rd / d b_kl = -r d_kl (the same).
    Returns the parameters, or None when LM ended on a non-finite point."""
    weights = hat_matrix(theta, num_segments)
    log_s = np.log(s)
    cache = {}

    def evaluate(x):
        key = x.tobytes()
        if cache.get("key") != key:
            terms, d = segment_terms(x, r, n)
            weighted = weights[:, :, None] * terms
            m = np.maximum(weighted.sum(axis=(1, 2)), 1e-300)
            cache.update(key=key, d=d, weighted=weighted, m=m)
        return cache

    def residual(x):
        return np.log(evaluate(x)["m"]) - log_s

    def jacobian(x):
        e = evaluate(x)
        share = e["weighted"] / e["m"][:, None, None]
        return np.concatenate([share.reshape(len(r), -1),
                               (-share * e["d"][None] * r[:, None, None]).reshape(len(r), -1)],
                              axis=1)

    x0 = np.concatenate([np.tile(x_iso[:n], num_segments), np.tile(x_iso[n:], num_segments)])
    x = least_squares(residual, x0, jac=jacobian, method="lm", **LM_OPTIONS).x
    return x if np.all(np.isfinite(x)) else None


def fit_isotropic(r, s, n):
    """Eq. 4 with one segment: the start of every segment (and the model where too few samples
    for the segments' 2 L n parameters). (x, True), or (the start values, False) when LM ended
    on a non-finite point."""
    x0 = start_values(r, s, n)
    x = fit_segments(r, s, np.zeros_like(r), n, 1, x0)
    return (x0, False) if x is None else (x, True)


def lit_samples(sweep, frame, spot, floors):
    """One frame's samples of its lit point: r_mm, theta, values (H, W, C) and the per-channel
    valid mask (finite, above 3 floors in that channel, below saturation, outside the lit
    pixel)."""
    img = sweep["frames"][frame]
    h, w, _ = img.shape
    r_mm, theta = offsets(w, h, spot, sweep["pitch_mm"])
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(img) & (img > 3.0 * floors) & (img < sweep["saturation"])
    valid[math.floor(spot[1]), math.floor(spot[0]), :] = False
    return r_mm, theta, img, valid


def fit_sweep(sweep, spots, best, floors, n, num_segments, texture):
    """Every lit point and channel fitted; rho by Eq. 6. Returns (params, rho, counters)."""
    h, w = best.shape
    nc = len(sweep["channels"])
    params = {}
    counts = {"channel_fits": 0, "isotropic_only": 0, "isotropic_failed": 0,
              "too_few_samples": 0, "samples": 0}
    for (y, x), frame in np.ndenumerate(best):
        if frame < 0:
            continue
        r_mm, theta, img, valid = lit_samples(sweep, frame, spots[frame], floors)
        per_channel_params = []
        for c in range(nc):
            ok = valid[..., c]
            r, s, th = r_mm[ok], img[..., c][ok], theta[ok]
            if len(s) < 2 * n:
                counts["too_few_samples"] += 1
                per_channel_params.append(None)
                continue
            x_iso, converged = fit_isotropic(r, s, n)
            counts["isotropic_failed"] += int(not converged)
            if num_segments > 1 and len(s) >= 2 * n * num_segments:
                xs = fit_segments(r, s, th, n, num_segments, x_iso)
            else:
                xs = None
            if xs is None:
                counts["isotropic_only"] += int(num_segments > 1)
                xs = np.concatenate([np.tile(x_iso[:n], num_segments),
                                     np.tile(x_iso[n:], num_segments)])
            per_channel_params.append(xs)
            counts["channel_fits"] += 1
            counts["samples"] += len(s)
        params[(y, x)] = per_channel_params
    rho = np.ones((h, w, nc))
    if texture:
        # Eq. 6: rho(xo) = mean over the lit points of s / Rd, over their valid samples.
        total = np.zeros((h, w, nc))
        count = np.zeros((h, w, nc))
        for (y, x), per in params.items():
            frame = best[y, x]
            r_mm, theta, img, valid = lit_samples(sweep, frame, spots[frame], floors)
            weights = hat_matrix(theta.ravel(), num_segments)
            for c, xs in enumerate(per):
                if xs is None:
                    continue
                rd = segment_model(xs, r_mm.ravel(), weights, n).reshape(h, w)
                with np.errstate(divide="ignore", invalid="ignore"):
                    ratio = img[..., c] / rd
                ok = valid[..., c] & np.isfinite(ratio) & (ratio < MAX_TEXTURE_RATIO)
                total[..., c][ok] += ratio[ok]
                count[..., c][ok] += 1
        rho = np.where(count > 0, total / np.maximum(count, 1), 1.0)
    return params, rho, counts


def spot_neighbours(params, c, x_px, y_px, width, height):
    """The fitted lit points of channel c around a spot with their bilinear weights (as
    nodes/predict.h: the four surrounding pixel centres, renormalised over the fitted ones;
    else the first fitted point of the 3 x 3 pixels around the spot's pixel)."""
    c0 = math.floor(x_px - 0.5)
    r0 = math.floor(y_px - 0.5)
    fx = x_px - 0.5 - c0
    fy = y_px - 0.5 - r0
    out = []
    for dr, wy in ((0, 1 - fy), (1, fy)):
        for dc, wx in ((0, 1 - fx), (1, fx)):
            px, py = c0 + dc, r0 + dr
            wgt = wx * wy
            if wgt > 0 and 0 <= px < width and 0 <= py < height:
                per = params.get((py, px))
                if per is not None and per[c] is not None:
                    out.append(((py, px), wgt))
    total = sum(wgt for _, wgt in out)
    if out:
        return [(p, wgt / total) for p, wgt in out]
    sc, sr = math.floor(x_px), math.floor(y_px)
    for py in range(sr - 1, sr + 2):
        for px in range(sc - 1, sc + 2):
            per = params.get((py, px))
            if per is not None and per[c] is not None:
                return [((py, px), 1.0)]
    return []


def predict_spot(params, rho, spot, pitch_mm, n, num_segments):
    """rho(xo) sum_j w_j Rd_j(xo - spot) for every pixel and channel: (H, W, C), NaN where no
    lit point is near."""
    h, w, nc = rho.shape
    r_mm, theta = offsets(w, h, spot, pitch_mm)
    weights = hat_matrix(theta.ravel(), num_segments)
    pred = np.full((h, w, nc), np.nan)
    for c in range(nc):
        neighbours = spot_neighbours(params, c, spot[0], spot[1], w, h)
        if not neighbours:
            continue
        rd = np.zeros(h * w)
        for point, wgt in neighbours:
            rd += wgt * segment_model(params[point][c], r_mm.ravel(), weights, n)
        pred[..., c] = rho[..., c] * rd.reshape(h, w)
    return pred


def read_heldout(sweep_dir):
    """truth/heldout.csv as [(id, x_px, y_px)]."""
    import csv

    path = os.path.join(sweep_dir, "truth", "heldout.csv")
    try:
        with open(path) as f:
            return [(int(row["id"]), float(row["x_px"]), float(row["y_px"]))
                    for row in csv.DictReader(f)]
    except (OSError, KeyError, ValueError) as e:
        fail(f"{path}: {e}")


def score_spot(pred, truth, spot, noise_floor, saturation):
    """SPEC.md section 4 for one held-out spot: squared log errors per channel and their count
    over the pixels whose truth lies in [3 floors, saturation) and whose centre is at least
    1.5 px from the spot; a prediction <= 0 or not finite enters as ln 1e4 and is counted."""
    h, w, nc = truth.shape
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    far = np.hypot(xx - spot[0], yy - spot[1]) >= HELDOUT_MIN_SPOT_DISTANCE_PX
    with np.errstate(invalid="ignore", divide="ignore"):
        scored = (far[..., None] & np.isfinite(truth) & (truth > 0)
                  & (truth >= HELDOUT_NOISE_FLOORS * noise_floor) & (truth < saturation))
        good = np.isfinite(pred) & (pred > 0)
        e = np.where(good, np.log(np.where(good, pred, 1.0) / np.where(scored, truth, 1.0)),
                     LOG_BAD_PREDICTION)
    sq = np.where(scored, e * e, 0.0).reshape(-1, nc).sum(axis=0)
    count = scored.reshape(-1, nc).sum(axis=0)
    bad = (scored & ~good).sum()
    return sq, count, int(bad)


def summarise(per_spot, channels):
    """Mean over spots of the per-spot RMS and the pooled RMS, per channel and overall."""
    def rms(sq, count):
        return math.sqrt(sq / count) if count else float("nan")

    def mean(values):
        values = [v for v in values if not math.isnan(v)]
        return sum(values) / len(values) if values else float("nan")

    out = {
        "spots": len(per_spot),
        "scored": int(sum(s["count"].sum() for s in per_spot)),
        "bad_predictions": sum(s["bad"] for s in per_spot),
        "mean_spot_rms": mean([rms(s["sq"].sum(), s["count"].sum()) for s in per_spot]),
        "pooled_rms": rms(sum(s["sq"].sum() for s in per_spot),
                          sum(s["count"].sum() for s in per_spot)),
        "channels": {},
        "per_spot": [{"id": s["id"], "rms": rms(s["sq"].sum(), s["count"].sum()),
                      "scored": int(s["count"].sum())} for s in per_spot],
    }
    for c, name in enumerate(channels):
        out["channels"][name] = {
            "mean_spot_rms": mean([rms(s["sq"][c], s["count"][c]) for s in per_spot]),
            "pooled_rms": rms(sum(s["sq"][c] for s in per_spot),
                              sum(s["count"][c] for s in per_spot)),
        }
    return out


def score_heldout(sweep, heldout, noise_floor, predict):
    """Scores predict(id, spot) -> (H, W, C) against truth/heldout/NNNN.exr."""
    from exr import ExrError, read_channels

    per_spot = []
    for spot_id, x_px, y_px in heldout:
        path = os.path.join(sweep["dir"], "truth", "heldout", f"{spot_id:04d}.exr")
        try:
            truth = read_channels(path, sweep["channels"])
        except (ExrError, OSError) as e:
            fail(str(e))
        pred = predict(spot_id, (x_px, y_px))
        if pred.shape != truth.shape:
            fail(f"{path}: {truth.shape[1]} x {truth.shape[0]} px, the prediction "
                 f"{pred.shape[1]} x {pred.shape[0]}")
        sq, count, bad = score_spot(pred, truth, (x_px, y_px), noise_floor, sweep["saturation"])
        per_spot.append({"id": spot_id, "sq": sq, "count": count, "bad": bad})
    return summarise(per_spot, sweep["channels"])


def sweep_main(argv):
    parser = argparse.ArgumentParser(
        description="The scipy baseline on a sweep directory, scored on its held-out spots")
    parser.add_argument("--sweep", required=True, help="sweep directory (SPEC.md section 2)")
    parser.add_argument("--out", required=True, help="write the result as JSON here")
    parser.add_argument("--lucent-predictions", metavar="DIR",
                        help="also score DIR/NNNN.exr (`lucent render RUN.h5 --spots ...`)")
    parser.add_argument("--terms", type=int, default=3, help="exponential terms n")
    parser.add_argument("--segments", type=int, default=8, help="direction segments L")
    parser.add_argument("--texture", action=argparse.BooleanOptionalAction, default=True,
                        help="estimate the modulation texture rho (Eq. 6)")
    args = parser.parse_args(argv)
    if args.terms < 1 or args.segments < 1:
        fail("--terms and --segments must be >= 1")

    wall_start = time.perf_counter()
    sweep = load_sweep(args.sweep)
    frames = sweep["frames"]
    num_frames, h, w, nc = frames.shape
    heldout = read_heldout(args.sweep)

    # Noise floor: sweep.yaml's, else the robust estimate (spots found with a provisional floor
    # first: the median absolute deviation of each frame's channel mean).
    if sweep["noise_floor"] is not None:
        floors = per_channel(sweep["noise_floor"], sweep["channels"], "noise_floor")
        floor_source = "sweep.yaml"
        spots = [detect_spot(frames[f], floors.max()) for f in range(num_frames)]
    else:
        mean = frames.mean(axis=-1)
        provisional = [1.4826 * np.nanmedian(np.abs(m - np.nanmedian(m))) for m in mean]
        spots = [detect_spot(frames[f], provisional[f]) for f in range(num_frames)]
        floors, distance = estimate_noise_floor(frames, spots, sweep["saturation"])
        floor_source = f"estimated (fourth differences >= {distance:g} px from the spot)"
        spots = [detect_spot(frames[f], floors.max()) for f in range(num_frames)]
    noise_floor = float(floors.max())  # the held-out scorer's, as Lucent's run file holds one
    best = select_frames(spots, w, h)

    fit_start = time.perf_counter()
    params, rho, counts = fit_sweep(sweep, spots, best, floors, args.terms, args.segments,
                                    args.texture)
    fit_seconds = time.perf_counter() - fit_start

    scipy_score = score_heldout(
        sweep, heldout, noise_floor,
        lambda _, spot: predict_spot(params, rho, spot, sweep["pitch_mm"], args.terms,
                                     args.segments))
    result = {
        "sweep": args.sweep,
        "terms": args.terms,
        "segments": args.segments,
        "texture": args.texture,
        "width": w,
        "height": h,
        "channels": sweep["channels"],
        "noise_floor": noise_floor,
        "noise_floor_per_channel": [float(v) for v in floors],
        "noise_floor_source": floor_source,
        "frames": num_frames,
        "frames_unreadable": len(sweep["unreadable"]),
        "frames_without_spot": sum(s is None for s in spots),
        "lit_points": len(params),
        **counts,
        "fit_seconds": fit_seconds,
        "scipy": scipy_score,
    }
    if args.lucent_predictions:
        from exr import ExrError, read_channels

        def lucent_frame(spot_id, _):
            path = os.path.join(args.lucent_predictions, f"{spot_id:04d}.exr")
            try:
                return read_channels(path, sweep["channels"])
            except (ExrError, OSError) as e:
                fail(str(e))

        result["lucent"] = score_heldout(sweep, heldout, noise_floor, lucent_frame)
        result["ratio_lucent_over_scipy"] = {
            key: result["lucent"][key] / result["scipy"][key]
            for key in ("mean_spot_rms", "pooled_rms")
        }
    result["wall_seconds"] = time.perf_counter() - wall_start
    with open(args.out, "w") as out:
        out.write(json.dumps(result, indent=1) + "\n")
    line = (f"scipy_fit.py: {args.sweep}: {len(params)} lit points, {len(heldout)} held-out spots;"
            f" scipy {scipy_score['mean_spot_rms']:.4f} (pooled {scipy_score['pooled_rms']:.4f})")
    if "lucent" in result:
        ratio = result["ratio_lucent_over_scipy"]
        line += (f", lucent {result['lucent']['mean_spot_rms']:.4f} (pooled "
                 f"{result['lucent']['pooled_rms']:.4f}), ratio lucent/scipy "
                 f"{ratio['mean_spot_rms']:.3f} (pooled {ratio['pooled_rms']:.3f})")
    line += f"; fit {fit_seconds:.2f} s, wall {result['wall_seconds']:.2f} s"
    print(line)


def main():
    if "--sweep" in sys.argv[1:]:
        sweep_main(sys.argv[1:])
    else:
        run_file_main(sys.argv[1:])


if __name__ == "__main__":
    main()

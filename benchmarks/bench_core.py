"""Speed of the crossing-estimate core, next to filterpy in the same process.

    python benchmarks/bench_core.py            # full run (a few minutes)
    python benchmarks/bench_core.py --quick    # small sizes, seconds (used by a smoke test)

For each method of :func:`hrnav_env.estimate_crossing`, 2 inputs (headings noisy) and 6
inputs (headings and positions noisy), and N problems per call, it reports the median
wall time per call over several repeats and the throughput in problems/s. The reference
is filterpy's ``MerweScaledSigmaPoints`` + ``unscented_transform`` (one call per problem,
with our vectorised crossing function), single and looped over N, timed in the same run;
ratios are against it. The scalar fast path the environment uses (no validation) is
timed separately. Machines here are shared and noisy: medians, not minima or means.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _timing import median_time

from hrnav_env.cli import check_output_dir
from hrnav_env.core import (
    METHODS,
    crossing_point,
    estimate_crossing,
    fastpath,
)
from hrnav_env.core.sigma_points import point_weights

PAPER = np.array([1.78, 3.69, 2.0, 0.0, 4.0, 10.0])


def problems(n: int, n_inputs: int, rng: np.random.Generator):
    """``n`` perturbed copies of the paper's scenario and their covariances."""
    mean = PAPER + rng.normal(scale=[0.1, 0.1, 0.5, 0.5, 0.5, 0.5], size=(n, 6))
    var = [0.02**2] * 2 + ([0.02**2] * 4 if n_inputs == 6 else [0.0] * 4)
    cov = np.broadcast_to(np.diag(var), (n, 6, 6)).copy()
    if n == 1:
        return mean[0], cov[0]
    return mean, cov


def filterpy_reference(mean, cov, n_inputs):
    from filterpy.kalman import MerweScaledSigmaPoints, unscented_transform

    idx = [0, 1] if n_inputs == 2 else list(range(6))
    sp = MerweScaledSigmaPoints(len(idx), alpha=1e-3, beta=2.0, kappa=0.0)

    def one(m, c):
        pts = sp.sigma_points(m[idx], c[np.ix_(idx, idx)])
        full = np.tile(m, (pts.shape[0], 1))
        full[:, idx] = pts
        return unscented_transform(crossing_point(full).point, sp.Wm, sp.Wc)

    return one


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, few repeats")
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args(argv)
    if args.json:
        try:  # before the benchmark runs, not after
            check_output_dir(args.json.parent, "--json")
        except ValueError as exc:
            parser.error(str(exc))
    sizes = [1, 100] if args.quick else [1, 100, 10_000, 1_000_000]
    repeats = 3 if args.quick else 7
    methods = list(METHODS)
    rng = np.random.default_rng(0)
    rows = []
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}")
    print(f"{'inputs':>6} {'method':<22} {'N':>9} {'median/call':>13} {'problems/s':>12} "
          f"{'vs filterpy':>11}")
    for n_inputs in (2, 6):
        ref_single = None
        for n in sizes:
            mean, cov = problems(n, n_inputs, rng)
            fp = filterpy_reference(mean, cov, n_inputs)
            if n == 1:
                t_ref = median_time(lambda fp=fp, m=mean, c=cov: fp(m, c), repeats)
                ref_single = t_ref
                label = "filterpy (single call)"
            elif n <= 10_000:
                t_ref = median_time(lambda fp=fp, m=mean, c=cov: [fp(m[i], c[i])
                                                                for i in range(len(m))],
                                    max(1, repeats // 2), min_time=0.0)
                label = "filterpy (looped)"
            else:
                t_ref = ref_single * n  # looping 1e6 filterpy calls would take about a minute
                label = "filterpy (single x N)"
            rows.append({"inputs": n_inputs, "method": label, "N": n, "seconds": t_ref,
                         "per_s": n / t_ref, "vs_ref": 1.0})
            print(f"{n_inputs:>6} {label:<22} {n:>9} {t_ref * 1e6:>11.1f}us {n / t_ref:>12.3g} "
                  f"{1.0:>10.2f}x")
            for method in methods:
                if method == "monte_carlo" and n > 100:
                    continue  # 1e4 samples per problem: a reference, not a fast path
                if method.startswith("fuzzy") and n > 10_000:
                    continue  # ~30 s per call at 1e6: measured up to 1e4
                params = {"n_samples": 10_000} if method == "monte_carlo" else {}
                t = median_time(lambda m=mean, c=cov, k=method, p=params:
                                estimate_crossing(m, c, k, **p), repeats)
                rows.append({"inputs": n_inputs, "method": method, "N": n, "seconds": t,
                             "per_s": n / t, "vs_ref": t_ref / t})
                print(f"{n_inputs:>6} {method:<22} {n:>9} {t * 1e6:>11.1f}us {n / t:>12.3g} "
                      f"{t_ref / t:>10.2f}x")
        # the environment's path: plain floats, covariance PSD by construction
        mean, cov = problems(1, n_inputs, rng)
        m = tuple(mean.tolist())
        C, L, active = fastpath.check_cov_scalar(cov.tolist())
        c, w, wc_sum = point_weights(len(active), "merwe", 1e-3, 2.0, 0.0)
        fast = (
            ("fastpath.linearize", lambda m=m, C=C, a=active: fastpath.linearize_scalar(m, C, a)),
            ("fastpath.sigma_point", lambda m=m, L=L, a=active, c=c, s=wc_sum, w=w:
                fastpath.sigma_point_scalar(m, L, a, c, s, w)),
            ("fastpath.check_cov", lambda cov=cov: fastpath.check_cov_scalar(cov.tolist())),
        )
        for label, fn in fast:
            t = median_time(fn, repeats)
            rows.append({"inputs": n_inputs, "method": label, "N": 1, "seconds": t,
                         "per_s": 1 / t, "vs_ref": ref_single / t})
            print(f"{n_inputs:>6} {label:<22} {1:>9} {t * 1e6:>11.2f}us {1 / t:>12.3g} "
                  f"{ref_single / t:>10.2f}x")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

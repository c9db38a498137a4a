"""Print the paper's scenario estimated by every method: ``python -m hrnav_env.demo``.

The scenario of Palm & Lilienthal (2024), Section 6: robot at (2, 0) m heading 1.78 rad,
human at (4, 10) m heading 3.69 rad, heading noise 0.02 rad; with position noise 0.02 m
for the 6-input rows.
"""

from __future__ import annotations

import argparse
import time

from .core import METHODS, estimate_crossing
from .paper.scenario import PAPER_INPUT, input_cov


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--heading-std", type=float, default=0.02, help="rad (paper: 0.02)")
    parser.add_argument("--position-std", type=float, default=0.02,
                        help="m, for the 6-input rows (paper: 0.02)")
    args = parser.parse_args(argv)

    print("Paper scenario: x_R=(2,0) phi_R=1.78, x_H=(4,10) phi_H=3.69")
    header = f"{'inputs':>6}  {'method':<20} {'x_c':>7} {'y_c':>7} {'std_xc':>7} " \
             f"{'std_yc':>7} {'rho':>6} {'valid':>5} {'time':>9}"
    print(header)
    print("-" * len(header))
    for n_in, pos_std in ((2, 0.0), (6, args.position_std)):
        for method in METHODS:
            t0 = time.perf_counter()
            try:
                est = estimate_crossing(PAPER_INPUT, input_cov(args.heading_std, pos_std),
                                        method)
            except ValueError as exc:  # bad --heading-std / --position-std: exit 2
                parser.error(str(exc))
            dt = time.perf_counter() - t0
            print(f"{n_in:>6}  {method:<20} {est.mean[0]:7.3f} {est.mean[1]:7.3f} "
                  f"{est.std[0]:7.3f} {est.std[1]:7.3f} {float(est.rho):6.3f} "
                  f"{bool(est.valid)!s:>5} {dt * 1e3:7.2f}ms")
    print("\nPaper (Table 2): std 0.145/0.126 (2 inputs, sigma points), "
          "0.144/0.124 (statistical linearization)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

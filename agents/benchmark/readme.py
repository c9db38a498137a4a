"""The README's benchmark tables, generated from a ``results.json``.

    python -m agents.benchmark.readme docs/benchmark/results.json README.md

replaces the text between the ``<!-- benchmark:start -->`` and ``<!-- benchmark:end -->``
lines of the README with :func:`readme_tables` of the results (the markers stay), so the
README's numbers are always those of the committed run.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .report import TABLE_METRICS, _cell, _diff, _p
from .variants import VARIANTS

START, END = "<!-- benchmark:start -->", "<!-- benchmark:end -->"
#: (metric, column title, scale) of the README's tables: the report's main columns but the
#: minimum distance.
README_METRICS = tuple(c for c in TABLE_METRICS if c[0] != "min_distance")


def readme_tables(results: dict) -> str:
    """Markdown: the settings line, one IQM [95 % CI] table per env and the mean-only
    comparison of each env."""
    st = results["settings"]
    steps = ", ".join(f"{m} {n:,}" for m, n in st["timesteps"].items())
    out = [f"*Generated from `{st.get('out', 'results.json')}`* — {st['seeds']} seeds per "
           f"variant (PPO training seeds 0, {st['train_seed_stride']}, …), {st['episodes']} "
           f"held-out episodes per seed (seeds from {st['eval_seed_start']:,}), PPO steps per "
           f"model: {steps}; wall time of its last invocation {st['wall_time_s'] / 60:.1f} min "
           f"on {st['workers']} workers (a resumed run redoes only what is missing). Cells: "
           "IQM over seeds [stratified bootstrap 95 % CI]."]
    for env_id, agg in results["aggregate"].items():
        head = ["variant", *(t for _, t, _ in README_METRICS)]
        out += ["", f"**{env_id}**", "", "| " + " | ".join(head) + " |",
                "|---" + "|--:" * len(README_METRICS) + "|"]
        for v in (v for v in VARIANTS if v in agg):
            out.append(f"| {v} | " + " | ".join(_cell(agg[v][m], sc)
                                                  for m, _, sc in README_METRICS) + " |")
        pair = results.get("paired", {}).get(env_id, {}).get("mean_only - risk_aware")
        if pair:
            c = pair["metrics"]
            out += ["", f"Mean-only − risk-aware on {env_id} (paired over "
                    f"{c['collision_rate']['n_seeds']} seeds): collisions "
                    f"{_diff(c['collision_rate']['mean_diff'], 100)} points (p "
                    f"{_p(c['collision_rate']['p_value'])}), success "
                    f"{_diff(c['success_rate']['mean_diff'], 100)} points (p "
                    f"{_p(c['success_rate']['p_value'])}), time to goal "
                    f"{_diff(c['time_to_goal']['mean_diff'], 1)} s (p "
                    f"{_p(c['time_to_goal']['p_value'])})."]
    return "\n".join(out)


def replace_block(text: str, block: str, start: str = START, end: str = END) -> str:
    """``text`` with the lines between the markers ``start`` and ``end`` replaced by
    ``block``; ValueError if the markers are missing or out of order."""
    try:
        a = text.index(start) + len(start)
        b = text.index(end, a)
    except ValueError:
        raise ValueError(f"the README needs the lines {start} and {end} (in that order)") \
            from None
    return text[:a] + "\n" + block.strip("\n") + "\n" + text[b:]


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m agents.benchmark.readme RESULTS_JSON README", file=sys.stderr)
        return 2
    results_path, readme = Path(args[0]), Path(args[1])
    try:
        results = json.loads(results_path.read_text(encoding="utf-8"))
        results["settings"].setdefault("out", str(results_path.parent))
        text = replace_block(readme.read_text(encoding="utf-8"), readme_tables(results))
    except (OSError, ValueError, KeyError) as exc:
        print(f"python -m agents.benchmark.readme: error: {exc}", file=sys.stderr)
        return 2
    readme.write_text(text, encoding="utf-8")
    print(f"updated {readme} from {results_path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

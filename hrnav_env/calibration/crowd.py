"""Calibration of HRCrowd-v0's cost: is ``1 - prod_k (1 - p_k)`` the probability of at least
one conflict?

The crowd cost combines the pedestrians' risks as if their conflicts were independent
events. This study checks that, and each pedestrian's risk on its own:

* **combined**: each step's ``info["cost"]`` against the event "some pedestrian's gap
  falls below ``risk.margin`` at this step or within ``risk.horizon``" (the OR over ``k``
  of :func:`hrnav_env.safety.risk.conflict_event`, the one definition);
* **per pedestrian**: each step's ``p_k`` against pedestrian ``k``'s own event, pooled over
  pedestrians, where that event is known (a collision with another pedestrian ends the
  episode and censors the rest);
* **max**: ``max_k p_k`` against the combined event, the baseline that ignores that
  several pedestrians add up (a lower bound of the probability of a union).

Rollouts are non-reactive (:data:`hrnav_env.calibration.study.POLICIES`: the policy looks
at the goal only) on the held-out seeds ``TEST_SEED_START + i``; steps within the horizon
of a time-limit cut are dropped, as in the main study.

    python -m hrnav_env.calibration.crowd --episodes 300 --out docs/calibration/crowd
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from ..cli import check_output_dir, jsonable
from ..safety.risk import conflict_event, event_known
from ..world.config import BEHAVIOURS
from .metrics import speed_scores, summarize_probabilities
from .study import FIT_SEED_START, POLICIES, TEST_SEED_START, scheduled_action

#: ``estimator.tracker_speed_rate_std`` values of the crowd's fit (m/s/sqrt(s)).
TRACKER_SPEED_NOISES = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4)

#: Which predictions are scored against which event (module docstring).
SCORES = ("combined", "max", "per_pedestrian")


def crowd_rollouts(episodes: int, seed_start: int = TEST_SEED_START, policy: str = "go_to_goal",
                   **env_kwargs) -> dict[str, np.ndarray]:
    """Roll out ``episodes`` HRCrowd-v0 episodes (seeds ``seed_start + i``); per kept step:
    ``cost`` (N,), ``risk`` (N, K), ``event`` (N, K) per pedestrian, ``known`` (N, K)
    whether that pedestrian's event is known (not censored by the episode's end),
    ``episode`` (N,), and the tracker's speed ``speed`` with its variance ``speed_var``
    against the true ``true_speed`` (N, K; 0 once a pedestrian stands at its goal)."""
    import gymnasium as gym

    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {sorted(POLICIES)}; got {policy!r}")
    env = gym.make("HRCrowd-v0", **env_kwargs)
    base = env.unwrapped
    pol = POLICIES[policy]
    cfg = base.config
    margin, horizon = cfg.risk.margin, cfg.risk.horizon
    window = math.ceil(horizon / base.control_dt)
    pad = np.zeros(4, np.float32)  # policy_action reads the goal bearing (entries 1-2) only
    rows = {"cost": [], "risk": [], "event": [], "known": [], "episode": [], "speed": [],
            "speed_var": [], "true_speed": []}
    collisions = 0
    for ep in range(episodes):
        obs, info = env.reset(seed=seed_start + ep)
        gaps = [info["pedestrians"]["separation"]]
        costs, risks, speeds = [], [], []
        terminated = truncated = False
        while not (terminated or truncated):
            a = scheduled_action(pol, np.concatenate([obs[:5], pad]),
                                 len(costs) * base.control_dt, cfg.robot.max_omega)
            obs, _, terminated, truncated, info = env.step(a)
            costs.append(info["cost"])
            risks.append(info["pedestrians"]["risk"])
            peds = info["pedestrians"]
            speeds.append((peds["estimate"][:, 3], peds["speed_var"], peds["true"][:, 3]))
            gaps.append(info["pedestrians"]["separation"])
        collisions += bool(info["collision"])
        g = np.array(gaps)  # (steps + 1, K)
        events = np.array([conflict_event(g[:, k].tolist(), margin, window)
                           for k in range(g.shape[1])]).T[1:]
        seen = event_known(len(costs), base.control_dt, horizon)
        # An episode cut by the time limit leaves every later conflict unknown. One ended
        # by a collision leaves the *other* pedestrians' later conflicts unknown; the
        # collision is a conflict, so the combined event and the hit pedestrian's are
        # known. Selecting on "known" must not look at the other pedestrians' outcomes
        # (keeping their steps only when a conflict happened would inflate the rate).
        collided = bool(info["collision"])
        keep = seen | (not truncated)
        known = np.repeat(seen[:, None], g.shape[1], axis=1)
        if not truncated:
            if collided:
                known[:, int(np.argmin(g[-1]))] = True
            else:
                known[:] = True
        known = known[keep]
        rows["cost"].append(np.array(costs)[keep])
        rows["risk"].append(np.array(risks)[keep])
        rows["event"].append(events[keep])
        rows["known"].append(known)
        rows["episode"].append(np.full(int(keep.sum()), ep))
        speeds = np.array(speeds)  # (steps, 3, K)
        for i, name in enumerate(("speed", "speed_var", "true_speed")):
            rows[name].append(speeds[:, i][keep])
    env.close()
    out = {k: np.concatenate(v) for k, v in rows.items()}
    out["collisions"] = collisions
    out["episodes"] = episodes
    return out


def score_crowd(r: dict) -> dict:
    """The three scores of the module docstring from :func:`crowd_rollouts`' records."""
    any_event = r["event"].any(axis=1)
    k = r["risk"].shape[1]
    known = r["known"]
    groups = r["episode"]
    return {
        "combined": summarize_probabilities(r["cost"], any_event, groups),
        "max": summarize_probabilities(r["risk"].max(axis=1), any_event, groups),
        "per_pedestrian": summarize_probabilities(r["risk"][known], r["event"][known],
                                                  np.repeat(groups[:, None], k, 1)[known]),
    }


def fit_tracker_speed_noise(episodes: int, scenario: str, n_peds: int = 5,
                            noises=TRACKER_SPEED_NOISES, log=print, **env_kwargs) -> dict:
    """Grid-fit HRCrowd-v0's ``estimator.tracker_speed_rate_std`` on the fit seeds
    (:data:`~hrnav_env.calibration.study.FIT_SEED_START` + i) of ``scenario``, as the main
    study fits HRCrossing-v0's (:func:`hrnav_env.calibration.report.fit_tracker_speed_noise`):
    by the Gaussian NLL of the tracked speed (:func:`.metrics.speed_scores`) over the steps
    where a pedestrian walks. The crowd's pedestrians change speed as they repel each other,
    so their value differs. Returns ``rows`` (NLL, z-score std walking and standing, and
    the combined cost's ECE and Brier) and ``best``. ``env_kwargs``: further HRCrowd-v0
    options (e.g. ``behaviour``)."""
    rows = []
    for q in noises:
        r = crowd_rollouts(episodes, seed_start=FIT_SEED_START, n_peds=n_peds,
                           scenario=scenario, estimator={"tracker_speed_rate_std": q},
                           **env_kwargs)
        walking = r["true_speed"] > 0.0
        w = speed_scores(r["speed"][walking], r["speed_var"][walking], r["true_speed"][walking])
        st = speed_scores(r["speed"][~walking], r["speed_var"][~walking],
                          r["true_speed"][~walking])
        c = score_crowd(r)["combined"]
        rows.append(dict(speed_noise=q, nll_walking=w["nll"], z_std_walking=w["z_std"],
                         z_std_standing=st["z_std"], standing_share=float(np.mean(~walking)),
                         ece=c["ece"], brier=c["brier"]))
        log(f"  {scenario} tracker_speed_rate_std={q:g}: speed NLL {w['nll']:.4f} (z std "
            f"{w['z_std']:.2f}) walking, cost ECE {c['ece']:.3f}")
    best = min(rows, key=lambda r: r["nll_walking"])
    return {"scenario": scenario, "episodes": episodes, "rows": rows,
            "best": best["speed_noise"]}


LABELS = {"combined": "cost 1 − ∏(1 − p_k) vs any conflict",
          "max": "max_k p_k vs any conflict",
          "per_pedestrian": "p_k vs pedestrian k's conflict"}


def to_markdown(res: dict) -> str:
    s = res["settings"]
    lines = [
        "# HRCrowd-v0 cost calibration",
        "",
        f"Generated by `python -m hrnav_env.calibration.crowd --episodes {s['episodes']} "
        f"--scenarios {','.join(s['scenarios'])}"
        + ("" if s["policy"] == "go_to_goal" else f" --policy {s['policy']}")
        + ("" if s.get("behaviour") is None else f" --behaviour {s['behaviour']}")
        + (" --fit" if res.get("fit") else "")
        + f"` ({res['runtime_s']:.0f} s). Policy "
        f"`{s['policy']}` (non-reactive), K = {s['n_peds']} pedestrians"
        + ("" if s.get("behaviour") is None else f" walking by `{s['behaviour']}`")
        + ", held-out seeds "
        f"{s['seed_start']} + i. Max bin gap: over bins holding at least 200 steps.",
        "",
    ]
    for name, sc in res["scenarios"].items():
        lines += [
            f"## `{name}`: {sc['steps']} scored steps, {sc['collisions']} collisions in "
            f"{s['episodes']} episodes",
            "",
            "| prediction vs event | steps | base rate | ECE [95 % CI] | max bin gap | Brier | "
            "AUROC |",
            "|---|---|---|---|---|---|---|",
        ]
        for key in SCORES:
            m = sc["scores"][key]
            lo, hi = m["ece_ci"]
            lines.append(f"| {LABELS[key]} | {m['n']} | {m['base_rate']:.3f} | "
                         f"{m['ece']:.3f} [{lo:.3f}, {hi:.3f}] | {m['max_bin_gap']:.3f} | "
                         f"{m['brier']:.4f} | {m['auroc']:.3f} |")
        lines.append("")
    fit = res.get("fit")
    if fit:
        lines += [f"## Fit of `estimator.tracker_speed_rate_std` (`{fit['scenario']}`, "
                  f"{fit['episodes']} episodes on the fit seeds {FIT_SEED_START} + i)", "",
                  "The tracked speed's Gaussian NLL and z-score std (1 = an honest "
                  "variance) where a pedestrian walks, its z std where it stands at its "
                  "goal, and the combined cost's scores:", "",
                  "| speed noise (m/s/√s) | speed NLL, walking | z std, walking | "
                  "z std, standing | cost ECE | cost Brier |", "|---|---|---|---|---|---|"]
        for r in fit["rows"]:
            lines.append(f"| {r['speed_noise']:g} | {r['nll_walking']:.4f} | "
                         f"{r['z_std_walking']:.2f} | {r['z_std_standing']:.2f} | "
                         f"{r['ece']:.3f} | {r['brier']:.4f} |")
        lines += ["", f"Chosen: {fit['best']:g} (smallest speed NLL); HRCrossing-v0's "
                  "pedestrians keep their speed and fit a smaller value "
                  "(docs/calibration/report.md).", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from ..cli import int_at_least

    parser = argparse.ArgumentParser(
        prog="python -m hrnav_env.calibration.crowd",
        description="Calibration of HRCrowd-v0's combined cost (writes report.md, "
                    "reliability_<scenario>.png and report.json).")
    parser.add_argument("--episodes", type=int_at_least(1), default=300,
                        help="held-out episodes per scenario (default 300)")
    parser.add_argument("--n-peds", type=int_at_least(1), default=5)
    parser.add_argument("--scenarios", default=None,
                        help="comma-separated scenarios (default: HRCrowd-v0's)")
    parser.add_argument("--policy", default="go_to_goal", choices=sorted(POLICIES))
    parser.add_argument("--behaviour", default=None, choices=BEHAVIOURS,
                        help="the pedestrians' model (default: HRCrowd-v0's, ou_walker with "
                             "the crowd force); orca needs pip install 'hrnav[orca]'")
    parser.add_argument("--out", type=Path, default=Path("runs/calibration_crowd"))
    parser.add_argument("--no-figures", action="store_true")
    parser.add_argument("--fit", action="store_true",
                        help="also fit estimator.tracker_speed_rate_std on the fit seeds of "
                             "the first scenario (as many episodes per value)")
    args = parser.parse_args(argv)
    try:
        import gymnasium as gym

        import hrnav_env  # noqa: F401  (registers HRCrowd-v0)

        names = ([n.strip() for n in args.scenarios.split(",") if n.strip()]
                 if args.scenarios else
                 [gym.make("HRCrowd-v0").unwrapped.config.scenario.name])
        extra = {} if args.behaviour is None else {"behaviour": args.behaviour}
        for name in names:  # validates every name (and n_peds with it) before any rollout
            gym.make("HRCrowd-v0", n_peds=args.n_peds, scenario=name, **extra).close()
        out = check_output_dir(args.out, "--out")
    except (ValueError, ImportError) as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    t0 = time.perf_counter()
    res = {
        "settings": {"episodes": args.episodes, "n_peds": args.n_peds, "scenarios": names,
                     "policy": args.policy, "behaviour": args.behaviour,
                     "seed_start": TEST_SEED_START},
        "scenarios": {},
    }
    for name in names:
        r = crowd_rollouts(args.episodes, policy=args.policy, n_peds=args.n_peds,
                           scenario=name, **extra)
        res["scenarios"][name] = {"steps": int(r["cost"].size),
                                  "collisions": int(r["collisions"]),
                                  "scores": score_crowd(r)}
    res["runtime_s"] = time.perf_counter() - t0
    if args.fit:
        res["fit"] = fit_tracker_speed_noise(args.episodes, names[0], args.n_peds, **extra)
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json.dumps(jsonable(res), indent=1), encoding="utf-8")
    (out / "report.md").write_text(to_markdown(res), encoding="utf-8")
    if not args.no_figures:
        from .plots import reliability_diagram

        for name, sc in res["scenarios"].items():
            reliability_diagram({LABELS[k]: sc["scores"][k]["reliability"] for k in SCORES},
                                out / f"reliability_{name}.png",
                                title=f"HRCrowd-v0 cost reliability ({name})")
    for name, sc in res["scenarios"].items():
        for key in SCORES:
            m = sc["scores"][key]
            print(f"{name:>16} {key:>15}: ECE {m['ece']:.3f}  Brier {m['brier']:.4f}  "
                  f"AUROC {m['auroc']:.3f}")
    print(f"wrote {out / 'report.md'} ({res['runtime_s']:.0f} s)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

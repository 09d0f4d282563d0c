"""Gymnasium users: Reacher-v5 and Pusher-v5 driven to full stretch, with and without mjcbf's
torque-level singularity filter.

A scripted policy (no training) PD-drives the arm to its stretched, singular pose while the
other joints get random torques. The same policy runs once on the environment as is and once
through ``mjcbf.integrations.gymnasium.SingularityFilter``; both start from the same seeded
reset (the wrapper's safe reset: Reacher-v5 and Pusher-v5 start at or near full stretch).

    pip install 'mjcbf[gymnasium]'
    MUJOCO_GL=egl python examples/gymnasium_stretch.py                 # side-by-side MP4s
    python examples/gymnasium_stretch.py --measure 100 --json out.json # the acceptance numbers

``--measure N`` runs N seeded episodes of each environment and reports the least sigma_min of
the task Jacobian over every physics substep (replayed on a copy before each step), with and
without the filter, and whether every filtered action lay inside the action space.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

ENVS = ("Reacher-v5", "Pusher-v5")


def stretch_policy(name: str, data, rng: np.random.Generator, t: int) -> np.ndarray:
    """The scripted policy: the stretched pose by PD, random torques on the other joints."""
    if name.startswith("Reacher"):
        q, qd = data.qpos[:2], data.qvel[:2]
        shoulder = rng.uniform(-1.0, 1.0)
        return np.clip([shoulder, 5.0 * (0.0 - q[1]) - 0.3 * qd[1]], -1.0, 1.0)
    q, qd = data.qpos[:7], data.qvel[:7]
    target = np.array([0.4 * np.sin(0.06 * t), 0.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    a = 4.0 * (target - q) - 0.5 * qd  # elbow_flex and wrist_flex to 0: straight
    a[[2, 4, 6]] += rng.uniform(-1.0, 1.0, 3)
    return np.clip(a, -2.0, 2.0)


def episode(name: str, seed: int, filtered: bool, render: bool = False) -> dict:
    """One seeded episode; the least substep sigma_min, the filter's counts, frames."""
    import gymnasium as gym

    from mjcbf.integrations.gymnasium import SingularityFilter

    kwargs = {"render_mode": "rgb_array", "width": 400, "height": 400} if render else {}
    env = SingularityFilter(gym.make(name, **kwargs))
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    data = env.unwrapped.data
    worst, acted, relaxed, inside, steps, frames = np.inf, 0, 0, True, 0, []
    while True:
        nominal = stretch_policy(name, data, rng, steps)
        action = env.filter_action(nominal) if filtered else nominal.astype(np.float32)
        worst = min(worst, float(env.substep_sigma(action).min()))
        if filtered:
            res = env.last_result
            acted += bool(res.acted)
            relaxed += res.status == "relaxed"
            inside &= bool(env.action_space.contains(action))
        # the unfiltered environment, stepped with the action chosen above
        _, _, terminated, truncated, _ = env.env.step(action)
        if render:
            frames.append(env.render())
        steps += 1
        if terminated or truncated:
            break
    env.close()
    return {
        "sigma_min": worst,
        "acted": acted,
        "relaxed": relaxed,
        "inside": inside,
        "steps": steps,
        "frames": frames,
        "eps": env.eps,
    }


def measure(episodes: int) -> dict:
    out = {}
    for name in ENVS:
        row = {}
        for filtered in (False, True):
            t0 = time.perf_counter()
            runs = [episode(name, seed, filtered) for seed in range(episodes)]
            row["filtered" if filtered else "nominal"] = {
                "min_sigma_min": min(r["sigma_min"] for r in runs),
                "episodes_below_0.01": sum(r["sigma_min"] < 0.01 for r in runs),
                "steps": sum(r["steps"] for r in runs),
                "steps_acted": sum(r["acted"] for r in runs),
                "steps_relaxed": sum(r["relaxed"] for r in runs),
                "actions_inside": all(r["inside"] for r in runs),
                "wall_s": round(time.perf_counter() - t0, 2),
            }
        row["sqrt_eps"] = float(np.sqrt(runs[0]["eps"]))
        row["episodes"] = episodes
        out[name] = row
        print(
            f"{name}, {episodes} episodes: min sigma_min over every substep, nominal "
            f"{row['nominal']['min_sigma_min']:.2e}, filtered "
            f"{row['filtered']['min_sigma_min']:.4f} (sqrt(eps) {row['sqrt_eps']:.4f})"
        )
        print(json.dumps(row, indent=1))
    return out


def video(out_dir: Path) -> None:
    import imageio

    out_dir.mkdir(parents=True, exist_ok=True)
    for name in ENVS:
        plain = episode(name, 0, False, render=True)
        safe = episode(name, 0, True, render=True)
        path = out_dir / f"gymnasium_{name.split('-')[0].lower()}.mp4"
        with imageio.get_writer(path, fps=25, macro_block_size=8) as writer:
            for a, b in zip(plain["frames"], safe["frames"], strict=True):
                writer.append_data(np.concatenate([a, b], axis=1))
        print(
            f"{path}: min sigma_min over the substeps, left nominal {plain['sigma_min']:.2e}, "
            f"right filtered {safe['sigma_min']:.4f} (sqrt(eps) {np.sqrt(safe['eps']):.4f})"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--measure", type=int, metavar="N", help="N seeded episodes each")
    parser.add_argument("--json", type=Path, help="write the measurement here")
    parser.add_argument("--out", type=Path, default=Path("videos"), help="video folder")
    args = parser.parse_args()
    if args.measure:
        result = measure(args.measure)
        if args.json:
            args.json.write_text(json.dumps(result, indent=2) + "\n")
    else:
        os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen (Mesa works without a GPU)
        video(args.out)


if __name__ == "__main__":
    main()

"""Regenerate the golden trajectories in tests/golden/ (run by hand, never by the tests).

    python tests/regenerate_goldens.py

Rerun it only after a deliberate change of the method's numbers, and say why in the commit.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GOLDEN_DIR = Path(__file__).resolve().parent / "golden"
STRIDE = 5  # keep every 5th control step

#: golden name -> (scenario file, overrides)
GOLDENS = {
    "two_link_singularity": (ROOT / "scenarios" / "two_link_singularity.yaml", []),
    # The first 20 s of the suture: approach, two stitches and the barrier's tilt at 14-18 s.
    "needle_suture": (ROOT / "scenarios" / "needle_suture.yaml", ["simulation.duration=20.0"]),
}


def compute_golden(name: str, extra_overrides: list[str] | None = None) -> dict[str, np.ndarray]:
    """The arrays stored for golden ``name``: t, x, u, h of the filtered run, subsampled."""
    from mjcbf.app.runner import simulate_scenario
    from mjcbf.scenario import load_scenario

    path, overrides = GOLDENS[name]
    scn = load_scenario(path, [*overrides, *(extra_overrides or [])])
    rollout, metrics, _ = simulate_scenario(scn, cbf=True)
    if not rollout.complete:
        raise RuntimeError(f"{name}: run stopped early: {rollout.stop_reason}")
    return golden_arrays(rollout)


def golden_arrays(rollout: Any, steps: int | None = None) -> dict[str, np.ndarray]:
    """The golden's arrays of a filtered rollout's first ``steps`` steps (default: all)."""
    steps = rollout.steps if steps is None else steps
    keep = slice(None, steps, STRIDE)
    return {
        "t": rollout.t[keep],
        "x": rollout.x[keep],
        "u": rollout.u[keep],
        "h": rollout.h[keep],
        "steps": np.array(steps),
        "stride": np.array(STRIDE),
        "dt": np.array(rollout.dt),
    }


def golden_path(name: str) -> Path:
    return GOLDEN_DIR / f"{name}.npz"


def main() -> int:
    import mujoco
    import proxsuite

    import mjcbf

    GOLDEN_DIR.mkdir(parents=True, exist_ok=True)
    for name in GOLDENS:
        arrays = compute_golden(name)
        arrays["versions"] = np.array(
            f"mjcbf {mjcbf.__version__}, mujoco {mujoco.__version__}, "
            f"proxsuite {proxsuite.__version__}, numpy {np.__version__}"
        )
        path = golden_path(name)
        np.savez_compressed(path, **arrays)
        print(f"wrote {path} ({path.stat().st_size} bytes, {len(arrays['t'])} samples)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

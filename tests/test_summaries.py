"""Printed summaries that tell what the filter changed: `mjcbf run` (spike ratio only where the
nominal spiked, steps below the threshold, steps outside a joint range, peak input against its
limit) and `mjcbf compare` (position [m] and orientation [rad] apart, no acceptance wording).
Synthetic numbers: nothing is simulated."""

from __future__ import annotations

import numpy as np

from mjcbf.app.cli import effect_lines
from mjcbf.app.compare import markdown_table
from mjcbf.sim.metrics import effect_metrics
from mjcbf.sim.rollout import Rollout


def test_effect_metrics_counts_what_the_filter_changes() -> None:
    r = Rollout.allocate(4, 2, 2, 2, [], 2, 0.01)
    r.sigma_min[:] = [0.3, 0.05, 0.01, 0.3]
    r.x[:] = [[0.0, 0.0], [1.2, 0.0], [0.0, -1.5], [0.0, 0.0]]  # two steps out of [-1, 1]
    r.u[:] = [[0.5, 0.0], [3.0, 0.1], [0.0, 0.2], [0.0, 0.0]]
    m = effect_metrics(r, 0.1, (np.array([-1.0, -1.0]), np.array([1.0, 1.0])), np.array([2.0, 1.0]))
    assert m["steps_below_threshold"] == 2
    assert m["state_limit_violation_steps"] == 2
    assert m["max_state_limit_violation"] == 0.5
    assert m["peak_input_over_limit"] == 1.5
    assert effect_metrics(r, None, None, None) == {}


def _metrics(ratio: list[float]) -> dict:
    return {
        "steps": 5000,
        "max_abs_u": [2.0, 1.0],
        "singular_threshold": 0.1,
        "steps_below_threshold": 0,
        "state_limit_violation_steps": 0,
        "max_state_limit_violation": 0.0,
        "peak_input_over_limit": 1.0,
        "comparison": {
            "spike_ratio": ratio,
            "nominal_max_abs_u": [2.0 * ratio[0], 1.0 * ratio[1]],
            "nominal_steps_below_threshold": 2245,
            "nominal_state_limit_violation_steps": 2003,
            "nominal_max_state_limit_violation": 0.303,
            "nominal_peak_input_over_limit": 2.21,
        },
    }


def test_run_summary_tells_the_story_without_reading_as_worse() -> None:
    text = "\n".join(effect_lines(_metrics([0.2, 1.1])))  # the Panda: no spike to speak of
    assert "spike ratio" not in text and "no input spike without CBF" in text
    assert "steps outside a joint range: 2003 -> 0 (largest excursion 0.303 -> 0)" in text
    assert "steps with sigma_min < 0.1 (singular threshold): 2245 -> 0 of 5000" in text
    assert "peak input / its limit: 2.21 -> 1" in text
    spiked = "\n".join(effect_lines(_metrics([102.2, 85.3])))  # the 2-link arm
    assert "the nominal spiked 102x" in spiked and "peak |u_1| 204 -> 2" in spiked


def test_compare_table_splits_position_and_orientation_and_states_no_bound() -> None:
    def entry(label: str, pos: float, rot: float, sigma: float) -> dict:
        return {
            "label": label,
            "max_abs_u": [1.0],
            "rms_task_error": pos + rot,
            "final_task_error": 0.0,
            "rms_position_error": pos,
            "rms_orientation_error": rot,
            "final_position_error": pos / 2,
            "final_orientation_error": rot / 2,
            "min_sigma": sigma,
            "time_below_threshold_s": 0.0,
            "step_time_us_median": 50.0,
            "complete": True,
        }

    result = {
        "scenario": "s",
        "duration": 1.0,
        "control_dt": 0.01,
        "threshold_sigma": 0.1,
        "eps": 0.01,
        "components": ["x", "y", "z", "rx", "ry", "rz"],
        "methods": {
            "pinv": entry("pseudo-inverse", 0.10, 0.46, 1e-4),
            "cbf": entry("CBF filter", 0.14, 0.53, 0.102),
        },
        "summary": {"cbf_min_sigma": 0.102, "cbf_above_threshold": True},
    }
    md = markdown_table(result)
    head = md.splitlines()[2]
    assert "RMS position error [m]" in head and "RMS orientation error [rad]" in head
    assert "RMS task error" not in head  # metres and radians are not added
    assert "bound" not in md and "holds" not in md
    assert "CBF RMS position error 0.14 m: 1.4 x the best baseline's" in md
    assert "CBF RMS orientation error 0.53 rad" in md

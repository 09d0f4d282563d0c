"""Safe on real physics: the arms' actuated plant (their own servos, inertia, gravity, damping at
the model's timestep), the barriers checked at every physics substep, the sampled-data margin."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjcbf.app.runner import simulate_scenario
from mjcbf.exceptions import ScenarioError
from mjcbf.scenario import load_scenario
from mjcbf.sim.rollout import Rollout

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def _joint_ranges(scn) -> tuple[np.ndarray, np.ndarray]:
    """The chosen joints' ranges read from the MJCF itself (not from mjcbf)."""
    model = mujoco.MjModel.from_xml_path(str(scn.system.model))
    jids = [model.joint(n).id for n in scn.system.chosen_joints]
    limited = model.jnt_limited[jids].astype(bool)
    lo = np.where(limited, model.jnt_range[jids, 0], -np.inf)
    hi = np.where(limited, model.jnt_range[jids, 1], np.inf)
    return lo, hi


ACTUATED = [
    # scenario, overrides beyond plant=actuated. The 6-D arms run their first targets only: on
    # the actuated plant the filtered run's closest approach to sqrt(eps) is at t = 4.03 s (UR
    # arm, end of the wrist target), 7.998 s (UR5e) and 4.998 s (Panda), and each nominal run is
    # below 0.6 sqrt(eps) before 2.1 s; the later targets only repeat the check, at 2-3x the cost.
    pytest.param("two_link_singularity.yaml", [], id="two_link"),
    pytest.param(
        "ur_singularities.yaml",
        ["barrier.sample_margin=0.003", "simulation.duration=8.0"],  # wrist and elbow targets
        id="ur_arm",
        marks=pytest.mark.slow,
    ),
    pytest.param(
        "ur5e_singularities.yaml", ["simulation.duration=8.0"], id="ur5e", marks=pytest.mark.slow
    ),
    pytest.param(
        "panda_singularities.yaml", ["simulation.duration=6.0"], id="panda", marks=pytest.mark.slow
    ),
]


@pytest.mark.parametrize(("name", "extra"), ACTUATED)
def test_actuated_plant_keeps_sigma_over_every_substep(name: str, extra: list[str]) -> None:
    scn = load_scenario(SCENARIOS / name, ["system.plant=actuated", *extra])
    threshold = np.sqrt(scn.barrier.eps)
    r, m, setup = simulate_scenario(scn, cbf=True)
    assert r.complete and m["qp"]["failed"] == 0
    k = r.substep_min_sigma.shape
    assert k == (r.steps,) and r.substep_min_h.shape[0] == r.steps
    # the substeps include the samples, so they can only be lower
    assert np.all(r.substep_min_sigma <= r.sigma_min + 1e-12)
    assert m["min_sigma_substeps"] >= threshold, m["min_sigma_substeps"]
    lo, hi = _joint_ranges(scn)
    assert np.all(r.x >= lo - 1e-9) and np.all(r.x <= hi + 1e-9)
    assert m["max_tracking_lag"] > 0  # the servos really lag: this is not the kinematic plant
    # the nominal run on the same physics still reaches the singularity
    _, mn, _ = simulate_scenario(scn, cbf=False)
    assert mn["min_sigma_substeps"] < 0.6 * threshold


def test_actuated_plant_is_dynamics_not_kinematics() -> None:
    """The same commands on the two plants give different states: the servos lag the integral
    of u, and a kinematic run has no substeps of its own (its substep values are the samples')."""
    path = SCENARIOS / "two_link_singularity.yaml"
    kin = load_scenario(path, ["simulation.duration=0.5"])
    act = load_scenario(path, ["simulation.duration=0.5", "system.plant=actuated"])
    rk, mk, _ = simulate_scenario(kin, cbf=True)
    ra, ma, _ = simulate_scenario(act, cbf=True)
    assert np.abs(rk.x - ra.x).max() > 1e-3
    assert np.array_equal(rk.substep_min_sigma, rk.sigma_min)
    assert "max_tracking_lag" not in mk and ma["max_tracking_lag"] > 1e-4


def test_substep_fields_are_written_to_rollout_npz(tmp_path: Path) -> None:
    scn = load_scenario(
        SCENARIOS / "two_link_singularity.yaml",
        ["simulation.duration=0.2", "system.plant=actuated"],
    )
    r, _, _ = simulate_scenario(scn, cbf=True)
    r.save(tmp_path / "rollout.npz")
    back = Rollout.load(tmp_path / "rollout.npz")
    with np.load(tmp_path / "rollout.npz") as raw:
        assert raw["substep_min_h"].shape == (r.steps, r.h.shape[1])
    assert np.array_equal(back.substep_min_h, r.substep_min_h)
    assert np.array_equal(back.substep_min_sigma, r.substep_min_sigma)


@pytest.mark.slow
def test_sample_margin_moves_the_constraint_and_zero_changes_nothing() -> None:
    path = SCENARIOS / "ur_singularities.yaml"
    base = ["system.plant=actuated", "simulation.duration=1.5"]
    # a zero margin is the continuous-time rows alone (the default learns one instead)
    r0, m0, _ = simulate_scenario(load_scenario(path, [*base, "barrier.sample_margin=0"]), True)
    assert m0["filter"]["sampled_data"] is None
    _, m_auto, _ = simulate_scenario(load_scenario(path, base), cbf=True)
    assert m_auto["filter"]["sampled_data"]["observed_steps"] > 0
    r1, m1, _ = simulate_scenario(
        load_scenario(path, [*base, "barrier.sample_margin=0.003"]), cbf=True
    )
    assert m1["min_sigma_substeps"] > m0["min_sigma_substeps"]


def test_plant_key_errors_name_the_key_and_the_choices(tmp_path: Path) -> None:
    path = SCENARIOS / "two_link_singularity.yaml"
    with pytest.raises(ScenarioError, match=r"system\.plant.*kinematic.*actuated"):
        load_scenario(path, ["system.plant=dynamic"])
    with pytest.raises(ScenarioError, match=r"barrier\.sample_margin"):
        load_scenario(path, ["barrier.sample_margin=-1"])


NEEDLE_NEAR = [  # the near-singular start of tests/test_reliability.py
    "system.initial_state=[0.0022, 0.003, 1.5707963267948966]",
    "controller.path.points=[[0.0022, 0.003], [-0.003, 0.003]]",
    "controller.path.start_time=0.0",
]


@pytest.mark.slow
@pytest.mark.parametrize(("margin", "safe"), [(0.0, False), (1e-4, True)])
def test_needle_started_inside_the_margin_stays_safe_between_samples(
    margin: float, safe: bool
) -> None:
    """Started inside the barrier's margin, the needle recovers; between samples its rows dip
    below 0 again after recovery unless the sampled-data margin is on.

    The first 4 s of the 34 s scenario: it recovers at 1.2-1.4 s, and without the margin every
    dip after recovery lies in 2.2-2.3 s (with it there is none over the whole run)."""
    scn = load_scenario(
        SCENARIOS / "needle_suture.yaml",
        [*NEEDLE_NEAR, f"barrier.sample_margin={margin}", "simulation.duration=4.0"],
    )
    r, m, _ = simulate_scenario(scn, cbf=True)
    assert r.complete and m["qp"]["failed"] == 0
    assert m["initial_min_barrier"] < 0
    rec = m["recovered_at_s"]
    assert isinstance(rec, float)
    after = r.substep_min_h[r.t >= rec].min()
    assert (after >= 0) == safe, after

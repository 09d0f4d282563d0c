"""The fault layer (``faults:``): seeded measurement noise, a control delay of k steps, actuator
saturation, and a plant that differs from the filter's model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mjcbf.app.runner import simulate_scenario
from mjcbf.exceptions import ScenarioError
from mjcbf.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
TWO_LINK = ROOT / "scenarios" / "two_link_singularity.yaml"
NEEDLE = ROOT / "scenarios" / "needle_suture.yaml"
SHORT = ["simulation.duration=2.0"]


def _run(path: Path, overrides: list[str], cbf: bool = True):
    return simulate_scenario(load_scenario(path, overrides), cbf=cbf)


def test_seeded_noise_is_deterministic_and_the_seed_matters() -> None:
    noisy = [*SHORT, "faults.measurement_noise=0.01"]
    a, ma, _ = _run(TWO_LINK, [*noisy, "faults.seed=4"])
    b, _, _ = _run(TWO_LINK, [*noisy, "faults.seed=4"])
    c, _, _ = _run(TWO_LINK, [*noisy, "faults.seed=5"])
    clean, _, _ = _run(TWO_LINK, SHORT)
    # The same seed: the same run (to rounding: a stated tolerance, not bit equality).
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-12)
    # Another seed, or none: inputs apart by far more than rounding (noise 0.01 rad moves the
    # filtered input by ~0.1 rad/s; each difference is ~0.07-0.09 here).
    assert np.abs(a.u - c.u).max() > 1e-3
    assert np.abs(a.u - clean.u).max() > 1e-3
    assert ma["faults"]["measurement_noise"] == [0.01, 0.01] and ma["faults"]["seed"] == 4


def test_noise_reaches_the_filter_not_the_record() -> None:
    """The recorded state is the plant's: integrating the applied inputs of the kinematic arm
    from the start gives it back exactly, noise or not."""
    r, _, _ = _run(TWO_LINK, [*SHORT, "faults.measurement_noise=0.05"])
    q = r.x[0] + np.cumsum(r.u[:-1] * r.dt, axis=0)
    assert np.allclose(r.x[1:], q, atol=1e-9)


@pytest.mark.parametrize("k", [1, 3])
def test_a_delay_of_k_steps_shifts_the_applied_input_by_k(k: int) -> None:
    r, _, _ = _run(TWO_LINK, [*SHORT, f"faults.control_delay={k}"])
    assert r.u_command.shape == r.u.shape
    assert np.array_equal(r.u[k:], r.u_command[:-k])
    assert not r.u[:k].any()  # nothing was commanded before the first step
    assert np.abs(r.u_command).max() > 0


def test_saturation_clips_what_the_plant_applies() -> None:
    r, _, _ = _run(TWO_LINK, [*SHORT, "faults.actuator_limit=[0.5, 0.2]"])
    assert np.array_equal(r.u, np.clip(r.u_command, [-0.5, -0.2], [0.5, 0.2]))
    assert np.abs(r.u_command[:, 1]).max() > 0.2  # it did clip
    assert np.abs(r.u[:, 1]).max() == 0.2


def test_arm_link_mismatch_moves_a_longer_arm_than_the_filter_assumes() -> None:
    scn = load_scenario(TWO_LINK, [*SHORT, "faults.model_mismatch.link_scale=1.2"])
    r, m, setup = simulate_scenario(scn, cbf=True)
    assert setup.plant is not None and setup.plant is not setup.system
    x = r.x[-1]
    # the record's task point is the plant's: 1.2 times the model's reach at the same joints
    assert np.allclose(r.z[-1], 1.2 * setup.system.task(x))
    assert np.isclose(r.sigma_min[-1], 1.2 * np.linalg.svd(setup.system.compute_phi(x))[1][-1])
    assert m["faults"]["model_mismatch"] == {"link_scale": 1.2}


def test_needle_coil_moment_and_drag_mismatch_change_the_plant_only() -> None:
    base = ["simulation.duration=0.5", "system.dynamics=first_order"]
    r1, _, s1 = _run(NEEDLE, base)
    r2, _, s2 = _run(NEEDLE, [*base, "faults.model_mismatch.coil_moment_scale=0.5"])
    r3, _, _ = _run(NEEDLE, [*base, "faults.model_mismatch.drag_scale=2.0"])
    # same first command (same state, same model), half the velocity on the plant
    np.testing.assert_allclose(r2.u[0], r1.u[0], rtol=1e-12, atol=0)
    v1, v2, v3 = ((r.x[1] - r.x[0]) / r.dt for r in (r1, r2, r3))
    assert np.allclose(v2, 0.5 * v1, rtol=1e-3, atol=1e-12)
    assert np.allclose(v3, 0.5 * v1, rtol=1e-3, atol=1e-12)
    phi1, phi2 = (s.system.compute_phi(r1.x[0]) for s in (s1, s2))
    np.testing.assert_allclose(phi2, phi1, rtol=1e-12, atol=0)


def test_no_faults_section_records_no_command() -> None:
    r, m, _ = _run(TWO_LINK, SHORT)
    assert r.u_command.shape == (0, 2) and "faults" not in m


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("faults.control_delay=-1", r"faults\.control_delay: must be >= 0, got -1"),
        ("faults.control_delay=1.5", r"faults\.control_delay: must be an integer"),
        ("faults.measurement_noise=[0.1, 0.1, 0.1]", r"faults\.measurement_noise: must have 2"),
        ("faults.actuator_limit=0", r"faults\.actuator_limit: entries must be > 0"),
        ("faults.model_mismatch.link_scale=0", r"faults\.model_mismatch\.link_scale: must be > 0"),
        ("faults.model_mismatch.coil_moment_scale=0.7", r"faults\.model_mismatch.*unknown key"),
        (
            "faults.nosie=0.1",
            r"faults\.nosie: unknown key; allowed: \['actuator_limit', 'control_delay', ",
        ),
    ],
)
def test_fault_key_errors_name_the_key_and_what_is_allowed(override: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        load_scenario(TWO_LINK, [override])


@pytest.mark.slow
def test_robustness_table_regenerates_from_the_shipped_sweep(tmp_path: Path) -> None:
    """python -m mjcbf.app.robustness --only two_link: the sweep runs, its table replaces the
    one between the markers (prose kept), every fault at every size is a row, and the three
    fault-free runs (differing only in the unused seed) agree."""
    import csv

    from mjcbf.app import robustness

    doc = tmp_path / "robustness.md"
    doc.write_text(
        "intro\n<!-- robustness:two_link -->\nold\n<!-- /robustness:two_link -->\n"
        "<!-- robustness:needle -->\nkept\n<!-- /robustness:needle -->\nend\n"
    )
    out = tmp_path / "runs"
    assert robustness.main(["--only", "two_link", "--out", str(out), "--doc", str(doc)]) == 0
    page = doc.read_text()
    assert page.startswith("intro\n") and "\nkept\n" in page and "\nold\n" not in page
    rows = [
        r for r in page.splitlines() if r.startswith("| ") and "fault" not in r and "---" not in r
    ]
    faults = [r.split(" | ")[0].lstrip("| ") for r in rows]
    kinds = ("measurement_noise", "control_delay", "actuator_limit", "link_scale")
    assert faults == ["none"] + [f for f in kinds for _ in range(3)]
    with open(out / "robustness_two_link" / "results.csv", newline="") as fh:
        none = [r for r in csv.DictReader(fh) if r["fault"] == "none"]
    keys = ("min_barrier", "min_sigma", "rms_task_error", "final_task_error")
    assert len(none) == 3 and all(r[k] == none[0][k] for r in none for k in keys)
    assert "links x 0.9" in page and "10 steps (100 ms)" in page


def test_compare_holds_every_method_to_the_same_faults() -> None:
    """mjcbf compare under a saturation fault: the applied inputs of every method are clipped."""
    from mjcbf.app.compare import compare_scenario

    three_link = ROOT / "scenarios" / "three_link_singularity.yaml"
    scn = load_scenario(three_link, ["simulation.duration=2.0", "faults.actuator_limit=0.3"])
    result = compare_scenario(scn, ["pinv", "cbf"])
    for method in ("pinv", "cbf"):
        rollout, _ = result["_rollouts"][method]
        assert np.abs(rollout.u).max() <= 0.3 and rollout.u_command.shape == rollout.u.shape
    assert np.abs(result["_rollouts"]["pinv"][0].u_command).max() > 0.3  # it did clip


def test_live_viewer_session_applies_the_faults() -> None:
    """mjcbf view's live loop (no display needed for the session itself) delays the command."""
    from mjcbf.app.view import LiveSession
    from mjcbf.scenario.build import build

    scn = load_scenario(TWO_LINK, ["faults.control_delay=5"])
    session = LiveSession(build(scn), duration=1.0)
    x0 = session.setup.system.state()
    for _ in range(5):
        session.step()
    # 5 steps of the zero command: x + 0 * dt is x
    np.testing.assert_allclose(session.setup.system.state(), x0, rtol=0, atol=1e-15)
    session.step()
    assert np.abs(session.setup.system.state() - x0).max() > 1e-9

"""The needle's coils as finite windings: magpylib's field, its cached map, the scenario keys,
the plant/filter split and a run of a point-dipole filter on a solenoid plant."""

from __future__ import annotations

import json
import sys
from importlib.util import find_spec
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjcbf.app.cli import main
from mjcbf.cases.needle import field_map as fm
from mjcbf.cases.needle.config import SolenoidConfig
from mjcbf.cases.needle.field_map import FieldGrid, FieldMap, build_field_map, field_map_key
from mjcbf.cases.needle.magnetics import CoilArray, DipoleField, compute_field
from mjcbf.cases.needle.solenoid import (
    Winding,
    compute_solenoid_field,
    compute_solenoid_fields,
    winding_moment_per_amp,
)
from mjcbf.exceptions import ScenarioError
from mjcbf.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "needle_suture.yaml"
MODEL = ROOT / "assets" / "magnetic_needle.xml"
R = 0.0175  # the shipped workspace radius [m]
NEEDLE_MOMENT = 0.0383  # [A m^2]

needs_magpylib = pytest.mark.skipif(find_spec("magpylib") is None, reason="magpylib missing")


@pytest.fixture(scope="module")
def shipped_map() -> FieldMap:
    """The map the shipped rig gets with coil_model: solenoid (default winding and spacing)."""
    sol = SolenoidConfig()
    return build_field_map(CoilArray.planar_ring(), sol.winding, sol.grid(R))


def _relative(a: np.ndarray, b: np.ndarray, axis: int) -> np.ndarray:
    return np.linalg.norm(a - b, axis=axis) / np.linalg.norm(b, axis=axis)


# --- the winding's field --------------------------------------------------------------------
@needs_magpylib
def test_quadrature_agrees_with_an_independent_magpylib_winding() -> None:
    """The field against a winding built here of 32 x 8 loops at midpoints (magpylib direct):
    catches a wrong loop placement, weight, orientation or current sign."""
    import magpylib as magpy
    from scipy.spatial.transform import Rotation

    w, coil = Winding(), CoilArray.planar_ring(count=1)  # at (0.08, 0, 0), axis -x
    za = (np.arange(32) + 0.5) / 32 - 0.5
    ra = w.inner_radius + (np.arange(8) + 0.5) / 8 * (w.outer_radius - w.inner_radius)
    rot = Rotation.from_euler("y", -90, degrees=True)  # z -> -x
    np.testing.assert_allclose(rot.apply([0, 0, 1]), [-1, 0, 0], atol=1e-15)
    loops = [
        magpy.current.Circle(
            current=w.turns / 256,
            diameter=2 * r,
            position=(0.08 - z * w.length, 0, 0),
            orientation=rot,
        )
        for z in za
        for r in ra
    ]
    rng = np.random.default_rng(3)
    pts = np.zeros((40, 3))
    pts[:, :2] = rng.uniform(-R, R, (40, 2))
    reference = magpy.getB(magpy.Collection(*loops), pts)
    ours = compute_solenoid_field(coil, w, pts)[:, 0]
    assert _relative(ours, reference, 1).max() < 1e-4  # midpoint rule error ~5e-5
    assert ours[0, 0] < 0  # a positive current's field at the centre points away from the coil


@needs_magpylib
def test_dipole_and_solenoid_agree_far_from_a_coil() -> None:
    """Far away a winding is a dipole of moment N pi <r^2>; the difference falls like 1/d^2
    (the next multipole over the dipole)."""
    w = Winding()
    axis = CoilArray(positions=np.zeros((1, 3)), moments_per_amp=np.array([[1.0, 0.0, 0.0]]))
    dipole = CoilArray(axis.positions, axis.moments_per_amp * winding_moment_per_amp(w))
    errors = []
    for d in (0.5, 1.0):
        pts = d * np.array([[0.6, 0.8, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        errors.append(
            _relative(compute_solenoid_field(axis, w, pts), compute_field(dipole, pts), -1)
        )
    assert errors[1].max() < 3e-3  # 0.14-0.23 % at 1 m
    np.testing.assert_allclose(errors[0] / errors[1], 4.0, rtol=0.1)
    # The defaults were chosen for this: the winding's moment is the dipole default's.
    assert winding_moment_per_amp(w) == pytest.approx(4.26, rel=1e-3)
    assert SolenoidConfig().winding == w  # the scenario's defaults are the winding's


@needs_magpylib
def test_gradient_is_the_derivative_of_the_field() -> None:
    """The gradient's central differences against a wider 4th-order stencil, and curl-free."""
    coils, w = CoilArray.planar_ring(), Winding()
    xy = np.array([[0.004, -0.011], [-0.015, 0.002]])
    f = compute_solenoid_fields(coils, w, xy)
    h = 2e-4
    for axis, rows in ((0, (2, 3)), (1, (3, 4))):  # d/dx: dBx/dx, dBy/dx; d/dy: dBx/dy, dBy/dy
        step = np.zeros(3)
        step[axis] = h
        pts = np.zeros((len(xy), 3))
        pts[:, :2] = xy
        b = [compute_solenoid_field(coils, w, pts + k * step) for k in (-2, -1, 1, 2)]
        d = (b[0] - 8 * b[1] + 8 * b[2] - b[3]) / (12 * h)  # (n, k, 3)
        np.testing.assert_allclose(f[:, rows[0]], d[:, :, 0], rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(f[:, rows[1]], d[:, :, 1], rtol=1e-6, atol=1e-9)


# --- the map ----------------------------------------------------------------------------------
@needs_magpylib
def test_shipped_map_agrees_with_direct_magpylib_to_1e3(shipped_map: FieldMap) -> None:
    """Acceptance: B and its gradient from the map (the shipped 2 mm lattice) against direct
    magpylib at random points of the map's square, and the needle's force and torque."""
    assert shipped_map.grid.spacing <= 0.002
    rng = np.random.default_rng(7)
    e = shipped_map.grid.half_width
    xy = rng.uniform(-e, e, (300, 2))
    direct = compute_solenoid_fields(shipped_map.coils, shipped_map.winding, xy)
    mapped = shipped_map.fields(xy)
    assert _relative(mapped[:, :2], direct[:, :2], 1).max() < 1e-3  # B, per coil
    assert _relative(mapped[:, 2:], direct[:, 2:], 1).max() < 1e-3  # gradient, per coil
    assert shipped_map.outside_evaluations == 0
    poses = np.column_stack([xy, rng.uniform(-np.pi, np.pi, len(xy))])
    g_map = shipped_map.actuation_matrix(poses, NEEDLE_MOMENT)
    n = NEEDLE_MOMENT * np.stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])], -1)
    force = np.stack(
        [
            n[:, :1] * direct[:, 2] + n[:, 1:] * direct[:, 3],
            n[:, :1] * direct[:, 3] + n[:, 1:] * direct[:, 4],
        ],
        1,
    )
    torque = n[:, :1] * direct[:, 1] - n[:, 1:] * direct[:, 0]
    scale = np.linalg.norm(direct[:, 2:], axis=1) * NEEDLE_MOMENT  # force scale per coil
    assert (np.abs(g_map[:, :2] - force).max(axis=1) / scale).max() < 1e-3
    tscale = np.linalg.norm(direct[:, :2], axis=1) * NEEDLE_MOMENT
    assert (np.abs(g_map[:, 2] - torque) / tscale).max() < 1e-3
    # the control loop's single-pose path gives the batched answer
    for pose, g in zip(poses[:20], g_map[:20], strict=True):
        np.testing.assert_allclose(
            shipped_map.actuation_matrix_at(pose, NEEDLE_MOMENT), g, atol=1e-18
        )


@needs_magpylib
def test_force_pulls_an_aligned_needle_toward_the_coil(shipped_map: FieldMap) -> None:
    """The sign only a force test catches; torque zero when aligned. Weaker than the dipole's:
    the finite winding's central field and gradient are lower."""
    pose = np.array([0.005, 0.0, np.pi])  # coil 0 at +x; its field there points along -x
    g = shipped_map.actuation_matrix_at(pose, NEEDLE_MOMENT)
    assert g[0, 0] > 0 and abs(g[2, 0]) < 1e-12 * abs(g[0, 0])
    g_dip = DipoleField(CoilArray.planar_ring()).actuation_matrix_at(pose, NEEDLE_MOMENT)
    assert 0.3 < g[0, 0] / g_dip[0, 0] < 0.8


@needs_magpylib
def test_outside_the_map_the_field_is_computed_directly(shipped_map: FieldMap) -> None:
    e = shipped_map.grid.half_width
    pose = np.array([e * 1.1, 0.0, 0.3])
    before = shipped_map.outside_evaluations
    g = shipped_map.actuation_matrix_at(pose, NEEDLE_MOMENT)
    assert shipped_map.outside_evaluations == before + 1
    direct = compute_solenoid_fields(shipped_map.coils, shipped_map.winding, pose[None, :2])[0]
    np.testing.assert_allclose(
        g[2], NEEDLE_MOMENT * (np.cos(0.3) * direct[1] - np.sin(0.3) * direct[0])
    )


@needs_magpylib
def test_field_map_cache_hits_and_heals(tmp_path: Path, monkeypatch) -> None:
    coils, w = CoilArray.planar_ring(), Winding(axial_loops=2, radial_loops=2)
    grid = FieldGrid(0.02, 6)
    warnings: list[str] = []
    first = build_field_map(coils, w, grid, cache_dir=tmp_path, warn=warnings.append)
    (entry,) = tmp_path.glob("field_map-*.npz")

    def no_magpylib(*args, **kwargs):
        raise AssertionError("a cache hit must not compute")

    with monkeypatch.context() as m:
        m.setattr(fm, "compute_solenoid_fields", no_magpylib)
        hit = build_field_map(coils, w, grid, cache_dir=tmp_path, warn=warnings.append)
    np.testing.assert_array_equal(hit.values, first.values)
    assert hit.key == first.key and warnings == []
    entry.write_bytes(entry.read_bytes()[:200])  # truncated
    healed = build_field_map(coils, w, grid, cache_dir=tmp_path, warn=warnings.append)
    # computed again: equal to rounding (a cache hit above is the stored bits themselves)
    scale = np.abs(first.values).max()
    np.testing.assert_allclose(healed.values, first.values, rtol=1e-12, atol=1e-12 * scale)
    assert len(warnings) == 1 and warnings[0].startswith(f"{entry}: ")
    assert "not a complete .npz file" in warnings[0] and warnings[0].endswith("; rebuilt")
    assert FieldMap.load(entry).key == first.key
    assert sorted(p.name for p in tmp_path.iterdir()) == [entry.name]  # no temp files left


def test_field_map_key_changes_with_every_input() -> None:
    coils, w, grid = CoilArray.planar_ring(), Winding(), FieldGrid(0.02, 10)
    base = field_map_key(coils, w, grid)
    variants = [
        field_map_key(CoilArray.planar_ring(radius=0.09), w, grid),
        field_map_key(CoilArray.planar_ring(angles_deg=[0, 90, 180, 271]), w, grid),
        field_map_key(coils, w, FieldGrid(0.021, 10)),
        field_map_key(coils, w, FieldGrid(0.02, 11)),
        *(
            field_map_key(coils, Winding(**(w.as_dict() | {name: value})), grid)
            for name, value in [
                ("turns", 600.0),
                ("length", 0.05),
                ("inner_radius", 0.036),
                ("outer_radius", 0.055),
                ("axial_loops", 5),
                ("radial_loops", 2),
            ]
        ),
    ]
    assert len({base, *variants}) == len(variants) + 1
    # the dipole moment's magnitude is not an input of the winding's field
    assert field_map_key(CoilArray.planar_ring(moment_per_amp=1.0), w, grid) == base


# --- the scenario -------------------------------------------------------------------------------
def test_defaults_leave_the_shipped_scenario_on_point_dipoles() -> None:
    from mjcbf.cases.needle.maps import scenario_map_key
    from mjcbf.cases.needle.singular_map import map_cache_key

    scn = load_scenario(SCENARIO)
    assert (scn.system.coil_model, scn.system.filter_coil_model) == ("dipole", "dipole")
    cfg, mc = scn.system, scn.barrier.map
    from mjcbf.cases.needle.maps import map_grid

    # the dipole's singular-map key is the one of before the solenoid model: caches stay valid
    assert scenario_map_key(scn) == map_cache_key(
        cfg.coils, cfg.needle_moment, cfg.c_t, cfg.c_r, map_grid(scn), mc.threshold
    )
    same = load_scenario(SCENARIO, ["system.coil_model=solenoid"])
    assert same.system.filter_coil_model == "solenoid"  # follows coil_model by default


@pytest.mark.parametrize("key", ["coil_model", "filter_coil_model"])
def test_solenoid_without_magpylib_is_one_line(key: str, capsys, monkeypatch, tmp_path) -> None:
    monkeypatch.setitem(sys.modules, "magpylib", None)  # import magpylib -> ImportError
    out = tmp_path / "out"
    code = main(
        ["run", str(SCENARIO), "--no-video", "--out", str(out), "--set", f"system.{key}=solenoid"]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert err == (
        f"mjcbf: error: {SCENARIO}: system.{key}: 'solenoid' needs magpylib, which is not "
        "installed: pip install 'mjcbf[solenoid]'\n"
    )
    assert not out.exists()


def test_map_spacing_too_fine_is_refused() -> None:
    load_scenario(SCENARIO, ["system.solenoid.map_spacing=1e-6"])  # no model uses it
    with pytest.raises(ScenarioError) as info:
        load_scenario(SCENARIO, ["system.coil_model=solenoid", "system.solenoid.map_spacing=1e-6"])
    assert str(info.value) == (
        f"{SCENARIO}: system.solenoid.map_spacing: gives 4.38e+04 nodes a side over the field "
        "map's +-0.021875 m; at most 1001 are allowed (map_spacing >= 4.38e-05 m)"
    )


@needs_magpylib
def test_plant_moves_by_its_model_and_the_filter_sees_its_own(shipped_map: FieldMap) -> None:
    """coil_model drives the needle, filter_coil_model is phi: a first-order step moves the
    needle by the solenoid's V u while input_matrix is the dipole's."""
    from mjcbf.cases.needle.system import MagneticNeedle

    coils = CoilArray.planar_ring()
    s = MagneticNeedle(
        mujoco.MjModel.from_xml_path(str(MODEL)),
        coils,
        NEEDLE_MOMENT,
        0.151,
        7e-7,
        dynamics="first_order",
        plant_field=shipped_map,
        filter_field=DipoleField(coils),
    )
    x = np.array([0.003, -0.004, 0.9])
    s.set_state(x)
    u = np.array([0.2, -0.1, 0.05, 0.3])
    inv_c = np.array([1 / 0.151, 1 / 0.151, 1 / 7e-7])
    v_plant = (shipped_map.actuation_matrix_at(x, NEEDLE_MOMENT) @ u) * inv_c
    v_filter = (DipoleField(coils).actuation_matrix_at(x, NEEDLE_MOMENT) @ u) * inv_c
    np.testing.assert_allclose(s.input_matrix(x) @ u, v_filter)
    s.step(u, 1e-3)
    np.testing.assert_allclose((s.state() - x) / 1e-3, v_plant, rtol=1e-2)
    assert np.linalg.norm(v_plant - v_filter) > 0.2 * np.linalg.norm(v_filter)


@needs_magpylib
def test_singular_map_is_the_filters_model(tmp_path: Path, capsys) -> None:
    from mjcbf.cases.needle.maps import filter_field, scenario_map_key, scenario_singular_map
    from mjcbf.cases.needle.singular_map import compute_sigma_min

    small = ["barrier.map.nx=21", "barrier.map.ny=21", "barrier.map.ntheta=12"]
    dip = load_scenario(SCENARIO, small)
    sol = load_scenario(SCENARIO, [*small, "system.filter_coil_model=solenoid"])
    smap = scenario_singular_map(sol)
    assert smap.key == scenario_map_key(sol) != scenario_map_key(dip)
    assert smap.parameters["coil_model"] == "solenoid"
    cfg = sol.system
    field = filter_field(sol)
    sigma = compute_sigma_min(
        cfg.coils, smap.points, cfg.needle_moment, cfg.c_t, cfg.c_r, field=field
    )
    np.testing.assert_allclose(sigma, smap.sigma, rtol=1e-12)
    assert len(smap.points) > len(scenario_singular_map(dip).points)  # weaker: thicker set
    # mjcbf map --coil-model both: the two maps and the figure side by side
    out = tmp_path / "map"
    args = ["map", str(SCENARIO), "--out", str(out), "--coil-model", "both"]
    assert main([*args, *(a for s in small for a in ("--set", s))]) == 0
    printed = capsys.readouterr().out
    assert "singular_points_dipole.npz" in printed and "singular_points_solenoid.npz" in printed
    with np.load(out / "singular_points_solenoid.npz") as d:
        np.testing.assert_array_equal(d["points"], smap.points)
    assert (out / "singular_points_compare.png").stat().st_size > 1000


@needs_magpylib
def test_inspect_reports_both_models(capsys) -> None:
    state = ["--state", "0.002", "0.001", "1.2"]
    assert (
        main(
            [
                "inspect",
                str(SCENARIO),
                *state,
                "--json",
                "--set",
                "system.coil_model=solenoid",
                "--set",
                "system.filter_coil_model=dipole",
            ]
        )
        == 0
    )
    info = json.loads(capsys.readouterr().out)
    assert (info["coil_model"], info["filter_coil_model"]) == ("solenoid", "dipole")
    G, Gp = np.array(info["actuation_matrix"]), np.array(info["plant_actuation_matrix"])
    assert G.shape == Gp.shape == (3, 4) and not np.allclose(G, Gp, rtol=0.1)


@pytest.mark.slow
@needs_magpylib
def test_dipole_filter_on_a_solenoid_plant_completes() -> None:
    """The realistic mismatch: the run completes past the x = 0 crossing (t ~ 16 s) with every
    QP solved; the full run's numbers are in README (the needle enters the set the filter
    believes singular: min distance barrier -2e-4)."""
    from mjcbf.app.runner import simulate_scenario

    scn = load_scenario(
        SCENARIO,
        [
            "system.coil_model=solenoid",
            "system.filter_coil_model=dipole",
            "simulation.duration=18.0",
        ],
    )
    rollout, metrics, _ = simulate_scenario(scn, cbf=True)
    assert metrics["complete"] and metrics["steps"] == 1800
    assert metrics["qp"]["failed"] == 0
    assert np.isfinite(rollout.x).all() and np.isfinite(rollout.u).all()
    assert metrics["max_current_A"] <= 4.0 + 1e-9
    assert np.isfinite(metrics["min_distance_barrier"])

"""What a video shows and how it is made fast: the scene added around a model that ships none
(floor, light; the file's joints, bodies and sites unchanged), meshes simplified for the 'fast'
preset, and a video rendered in parts by several processes equal to one rendered whole."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjcbf.app.scene import cluster_mesh, has_floor, scene_model

ROOT = Path(__file__).resolve().parents[1]


def test_cluster_mesh_merges_close_vertices_and_drops_collapsed_faces() -> None:
    # two triangles sharing an edge; the second one's far corner lies in the cell of vertex 1
    # of a 1 mm grid, so it collapses; coordinates mid-cell, away from the cells' edges
    v = np.array([[0.5, 0.5, 0.5], [10.5, 0.5, 0.5], [0.5, 10.5, 0.5], [10.7, 0.6, 0.5]]) * 1e-3
    f = np.array([[0, 1, 2], [0, 3, 1]])
    merged, faces = cluster_mesh(v, f, 0.001)
    assert len(merged) == 3 and len(faces) == 1
    corners = merged[faces[0]]
    np.testing.assert_allclose(corners[0], v[0])
    np.testing.assert_allclose(corners[1], 0.5 * (v[1] + v[3]))  # the merged cell's mean
    np.testing.assert_allclose(corners[2], v[2])  # winding kept: 0, 1, 2


def test_menagerie_arm_gets_a_floor_and_lighter_meshes() -> None:
    mjcbf = pytest.importorskip("mjcbf")
    try:
        path = mjcbf.menagerie_path("universal_robots_ur5e/ur5e.xml")
    except Exception as exc:  # noqa: BLE001 - the model files are an extra
        pytest.skip(f"no Menagerie UR5e here: {exc}")
    original = mujoco.MjModel.from_xml_path(str(path))
    assert not has_floor(mujoco.MjSpec.from_file(str(path)))
    shown = scene_model(path, simplify=True)
    assert shown is not None
    # a rollout's qpos and the arm's ids hold in the shown model
    for attr in ("nq", "nbody", "nsite", "njnt"):
        assert getattr(shown, attr) == getattr(original, attr), attr
    floor = mujoco.mj_name2id(shown, mujoco.mjtObj.mjOBJ_GEOM, "mjcbf_floor")
    assert floor >= 0 and shown.geom_type[floor] == mujoco.mjtGeom.mjGEOM_PLANE
    assert shown.nlight == original.nlight + 1
    assert shown.nmeshface < 0.5 * original.nmeshface  # 120 k triangles: the render's cost
    # the simplified meshes stay where the file's are: every geom's box centre within 5 mm
    d0, d1 = mujoco.MjData(original), mujoco.MjData(shown)
    mujoco.mj_forward(original, d0)
    mujoco.mj_forward(shown, d1)
    np.testing.assert_allclose(d1.xpos, d0.xpos, atol=1e-12)  # the bodies: the file's
    others = [g for g in range(shown.ngeom) if g != floor]  # the file's geoms, in order

    def box_centres(model: mujoco.MjModel, data: mujoco.MjData, geoms: list[int]) -> np.ndarray:
        rot = data.geom_xmat[geoms].reshape(-1, 3, 3)
        return data.geom_xpos[geoms] + np.einsum("gij,gj->gi", rot, model.geom_aabb[geoms, :3])

    # each simplified surface where the file's is: bounding-box centres within a grid cell
    far = box_centres(shown, d1, others) - box_centres(original, d0, list(range(original.ngeom)))
    assert np.abs(far).max() < 5e-3
    assert scene_model(path, simplify=False) is not None  # the floor alone
    assert scene_model(ROOT / "assets" / "two_link.xml", simplify=True) is None  # has a floor


@pytest.mark.slow
def test_video_rendered_in_parts_equals_one_rendered_whole(tmp_path: Path) -> None:
    """Two forked renderers (a fresh process: none may hold a GL context) and one: the same
    frames, joined without re-encoding."""
    script = textwrap.dedent(
        f"""
        import io, sys
        import numpy as np, imageio.v2 as iio
        from mjcbf.scenario import load_scenario
        from mjcbf.app.runner import simulate_scenario
        from mjcbf.app.presenters.base import presenter_for
        scn = load_scenario({str(ROOT / "scenarios" / "two_link_singularity.yaml")!r},
                            ["simulation.duration=4", "video.width=160", "video.height=120",
                             "video.fps=25"])
        r, _, setup = simulate_scenario(scn, True)
        p = presenter_for(scn.case)
        from mjcbf.app import render
        for name, workers in (("parts", 2), ("whole", 1)):
            render.render_workers = lambda frames, w=workers: w
            p.render_video(scn, setup, r, __import__("pathlib").Path(sys.argv[1]) / f"{{name}}.mp4",
                           io.StringIO())
        """
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path)], env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr[-2000:]
    import imageio.v2 as iio

    parts = [f.astype(int) for f in iio.get_reader(tmp_path / "parts.mp4")]
    whole = [f.astype(int) for f in iio.get_reader(tmp_path / "whole.mp4")]
    assert len(parts) == len(whole) == 100
    diff = max(np.abs(a - b).mean() for a, b in zip(parts, whole, strict=True))
    assert diff < 1.5, diff  # the same pictures, up to the encoder's choices at the join

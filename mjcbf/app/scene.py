"""The scene a model is shown in (videos, the viewer): the user's model file as it is, with a
floor, a light and lighter meshes added around it where it ships none, through ``mujoco.MjSpec``
(the file itself is never edited).

Menagerie's arm files carry no scene (their ``scene.xml`` beside them adds it): alone they render
on black with nothing to stand on. The added scene changes no joint, body or site, so a
rollout's ``qpos`` and the arm's site and body ids hold in the shown model as in the simulated
one. For the 'fast' video preset, meshes of many triangles are simplified by vertex clustering
on a grid of about two pixels of the frame: software rasterization pays per triangle, and the
Menagerie arms carry 120-135 thousand.
"""

from __future__ import annotations

import copy
from pathlib import Path

import mujoco
import numpy as np

__all__ = ["FLOOR_RGBA", "cluster_mesh", "has_floor", "model_in_scene", "scene_model"]

#: the added floor's colour: mid grey-blue, against which both a white and a dark arm stand out
FLOOR_RGBA = (0.30, 0.32, 0.36, 1.0)
#: meshes with more triangles than this are simplified for 'fast' videos
MESH_FACES_FAST = 400
#: the clustering grid's cell [m]: under 2 pixels of a 640 x 480 frame of a 1 m arm
MESH_CELL_M = 0.005


def has_floor(spec: mujoco.MjSpec) -> bool:
    """Whether the world body holds a plane (a floor the model ships)."""
    return any(g.type == mujoco.mjtGeom.mjGEOM_PLANE for g in spec.worldbody.geoms)


def cluster_mesh(
    vertices: np.ndarray, faces: np.ndarray, cell: float
) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: vertices (V, 3) [m] merged per grid cell of ``cell`` [m] (their mean),
    faces (F, 3) re-indexed, collapsed and repeated faces dropped (winding kept)."""
    keys = np.floor(vertices / cell).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    merged = np.column_stack(
        [np.bincount(inverse, weights=vertices[:, k]) / counts for k in range(3)]
    )
    f = inverse[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[keep]
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    return merged, f[np.sort(first)]


def _simplify_meshes(spec: mujoco.MjSpec, model: mujoco.MjModel, cell: float) -> None:
    """Replace each mesh of more than MESH_FACES_FAST triangles by its clustered copy, in the
    mesh's own file frame (MuJoCo re-centres it when compiling)."""
    for i, mesh in enumerate(spec.meshes):
        nface = int(model.mesh_facenum[i])
        if nface <= MESH_FACES_FAST or model.mesh_vertnum[i] == 0:
            continue
        v0, f0 = int(model.mesh_vertadr[i]), int(model.mesh_faceadr[i])
        verts = np.array(model.mesh_vert[v0 : v0 + model.mesh_vertnum[i]], dtype=float)
        faces = np.array(model.mesh_face[f0 : f0 + nface], dtype=np.int64)
        # back to the file's frame: the compiled vertices are centred and aligned
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, np.asarray(model.mesh_quat[i], dtype=float))
        verts = verts @ rot.reshape(3, 3).T + model.mesh_pos[i]
        scale = np.asarray(mesh.scale, dtype=float)
        verts = verts / np.where(scale != 0, scale, 1.0)
        merged, simple = cluster_mesh(verts, faces, cell / float(np.max(np.abs(scale))))
        if len(simple) < 4:
            continue
        mesh.file = ""
        mesh.content_type = ""
        mesh.uservert = merged.ravel().tolist()
        mesh.userface = simple.ravel().tolist()
        mesh.usernormal = []
        mesh.userfacenormal = []
        mesh.usertexcoord = []
        mesh.userfacetexcoord = []


def _add_floor(spec: mujoco.MjSpec, model: mujoco.MjModel) -> None:
    """A floor under the model's lowest point at rest, a light above, a headlight that fills."""
    data = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_kinematics(model, data)
    low, reach = 0.0, 0.5
    if model.ngeom:
        centre = data.geom_xpos + np.einsum(
            "gij,gj->gi", data.geom_xmat.reshape(-1, 3, 3), model.geom_aabb[:, :3]
        )
        half = np.abs(data.geom_xmat.reshape(-1, 3, 3)) @ model.geom_aabb[:, 3:, None]
        low = min(0.0, float(np.min(centre[:, 2] - half[:, 2, 0])))
        reach = max(
            reach, float(np.max(np.linalg.norm(centre[:, :2], axis=1) + half[:, :2, 0].max(axis=1)))
        )
    size = 25.0 * reach + 5.0  # to the horizon of a camera 30 degrees above
    spec.worldbody.add_geom(
        name="mjcbf_floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[size, size, size / 20.0],  # [2]: the rendering grid's spacing (a coarse grid)
        pos=[0.0, 0.0, low],
        rgba=list(FLOOR_RGBA),
        contype=0,
        conaffinity=0,
    )
    spec.worldbody.add_light(
        name="mjcbf_light",
        pos=[0.0, 0.0, low + 3.0],
        dir=[0.0, 0.0, -1.0],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        diffuse=[0.55, 0.55, 0.55],
        castshadow=False,
    )
    head = spec.visual.headlight
    head.ambient = [0.35, 0.35, 0.35]
    head.diffuse = [0.45, 0.45, 0.45]


def _needs(model: mujoco.MjModel, spec_floor: bool, simplify: bool) -> tuple[bool, bool]:
    """(add a floor, simplify meshes): what the file's model lacks or carries too much of."""
    big = bool(np.any(model.mesh_facenum > MESH_FACES_FAST)) if model.nmesh else False
    return (not spec_floor, simplify and big)


_BUILT: dict[tuple, mujoco.MjModel | None] = {}


def _scene_model(
    path: str, simplify: bool, floor: bool, loaded: mujoco.MjModel | None
) -> mujoco.MjModel | None:
    spec = mujoco.MjSpec.from_file(path)  # not compiled: a compiled mesh keeps its file's data
    model = loaded if loaded is not None else mujoco.MjModel.from_xml_path(path)
    add_floor, simplify = _needs(model, has_floor(spec), simplify)
    add_floor = add_floor and floor
    if not (add_floor or simplify):
        return None
    if add_floor:
        _add_floor(spec, model)
    if simplify:
        _simplify_meshes(spec, model, MESH_CELL_M)
    return spec.compile()


def scene_model(
    path: str | Path,
    simplify: bool = False,
    floor: bool = True,
    loaded: mujoco.MjModel | None = None,
) -> mujoco.MjModel | None:
    """The model of the file ``path`` to show, where it needs a scene: a floor and a light
    added where its world has no plane (``floor``), meshes of many triangles simplified
    (``simplify``: the 'fast' video preset). Its joints, bodies and sites are the file's, in
    the same order. None where the file needs neither (show the simulated model itself).
    ``loaded``: the file's model already compiled (its meshes are read, never changed). Built
    once per file and options; each call returns a copy (rendering sets visual options)."""
    p = Path(path).resolve()
    key = (str(p), p.stat().st_mtime, simplify, floor)
    if key not in _BUILT:
        _BUILT[key] = _scene_model(str(p), simplify, floor, loaded)
    built = _BUILT[key]
    return None if built is None else copy.copy(built)


def model_in_scene(source: object, model: mujoco.MjModel, simplify: bool) -> mujoco.MjModel:
    """What a video or the viewer shows of ``model``, loaded from the file ``source``: the
    file in its scene (:func:`scene_model`) where it needs one and keeps ``model``'s positions,
    else ``model`` itself (no file, nothing to add)."""
    if not isinstance(source, Path) or not source.is_file():
        return model
    shown = scene_model(source, simplify=simplify, loaded=model)
    if shown is None or shown.nq != model.nq or shown.nmocap != model.nmocap:
        return model
    return shown

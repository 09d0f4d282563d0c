"""The needle's video, seen from above: the dish, the needle and its reference ghost, the path
and the needle's trail, the incision, a scale bar, and the slice of the singular set at the
needle's current orientation shaded on the dish (it turns with the needle: the viewer sees the
needle steer around it). The four coils sit far outside the dish; each is drawn at the frame's
edge in its direction, coloured on one current scale shared by both panels (diverging: red +,
blue -; the largest |current| of either run) with a colour bar, and its current written beside
it: the same current has the same colour in both runs. The nominal run and the filtered one side by
side on one time base, or one run alone."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import mujoco
import numpy as np
from matplotlib import colormaps

from mjcbf.app.overlay import BAD, GOOD, WARN, WHITE, Canvas, project
from mjcbf.app.render import (
    Panel,
    add_line,
    add_polyline,
    playback,
    render_panels,
    text_progress,
    video_options,
)
from mjcbf.cases.needle.singular_map import compute_sigma_min

if TYPE_CHECKING:
    from mjcbf.cases.needle.system import MagneticNeedle
    from mjcbf.scenario.model import Scenario
    from mjcbf.sim.rollout import Rollout

#: the colour map of the coil currents, on [-I, I] with I the largest |current| shown
CURRENT_CMAP = colormaps["RdBu_r"]
#: its colours (N, 3) in [0, 1], looked up directly: calling the map costs ~60 us a colour,
#: and a frame has eight
_CURRENT_LUT = CURRENT_CMAP(np.linspace(0.0, 1.0, CURRENT_CMAP.N))[:, :3]


def current_rgb(fraction: float) -> tuple[float, float, float]:
    """CURRENT_CMAP's colour (r, g, b) in [0, 1] at ``fraction`` in [0, 1] (clipped), as
    calling the map would give it."""
    n = _CURRENT_LUT.shape[0]
    k = int(fraction * n) if fraction == fraction else 0
    r, g, b = _CURRENT_LUT[min(max(k, 0), n - 1)]
    return float(r), float(g), float(b)


#: orientations at which the singular set is sliced (pi-periodic), and the slice's grid
SLICE_ANGLES = 72
SLICE_CELLS = 80
SLICE_RGBA = (235, 60, 60, 95)
LABELS = {False: ("without CBF (pseudo-inverse)", WARN), True: ("with CBF", GOOD)}
SCALE_BAR_M = 0.005  # [m]


class SingularSlices:
    """sigma_min < threshold on an (x, y) grid over the dish, at SLICE_ANGLES orientations in
    [0, pi): computed once per video (vectorized, ~0.5 M poses)."""

    def __init__(self, system: MagneticNeedle, radius: float, threshold: float) -> None:
        n = SLICE_CELLS
        edges = np.linspace(-radius, radius, n + 1)
        centers = 0.5 * (edges[:-1] + edges[1:])
        gx, gy = np.meshgrid(centers, centers, indexing="ij")
        inside = gx**2 + gy**2 <= radius**2
        self.xy = np.column_stack([gx[inside], gy[inside]])  # (P, 2) cell centres [m]
        self.half = 0.5 * (edges[1] - edges[0])
        thetas = np.arange(SLICE_ANGLES) * (np.pi / SLICE_ANGLES)
        poses = np.empty((SLICE_ANGLES, len(self.xy), 3))
        poses[:, :, :2] = self.xy[None]
        poses[:, :, 2] = thetas[:, None]
        sigma = compute_sigma_min(system.coils, poses, system.needle_moment, system.c_t, system.c_r)
        self.singular = sigma < threshold  # (angles, P)

        #: pixels (flat indices) of each orientation's slice, per camera and frame size
        self._pixels: dict[tuple, tuple[np.ndarray, ...]] = {}

    def shade(self, canvas: Canvas, theta: float, camera: Any) -> None:
        """Tint the singular cells at ``theta`` [rad] on the frame (under the overlays): the
        cells are rasterized once per orientation and view, then blended each frame."""
        w, h = canvas.width, canvas.height
        k = int(np.round((theta % np.pi) / (np.pi / SLICE_ANGLES))) % SLICE_ANGLES
        view = (k, w, h, *np.round(np.asarray(camera.pos, dtype=float), 9))
        view += tuple(np.round(np.asarray(camera.forward, dtype=float), 9))
        pixels = self._pixels.get(view)
        if pixels is None:
            from PIL import Image, ImageDraw

            mask = Image.new("L", (w, h), 0)
            draw = ImageDraw.Draw(mask)
            cells = self.cells(theta)
            if len(cells):
                px = project(camera, cells.reshape(-1, 3), w, h).reshape(-1, 4, 2)
                for quad in px[np.isfinite(px).all(axis=(1, 2))]:
                    draw.polygon([tuple(p) for p in quad], fill=255)
            pixels = np.nonzero(np.asarray(mask) > 0)
            self._pixels[view] = pixels
        if pixels[0].size:  # the frame may be a view of a wider image: index, never reshape
            frame = canvas.frame
            alpha = SLICE_RGBA[3] / 255.0
            tint = np.asarray(SLICE_RGBA[:3], dtype=np.float32) * alpha
            frame[pixels] = (frame[pixels] * (1.0 - alpha) + tint + 0.5).astype(np.uint8)

    def cells(self, theta: float) -> np.ndarray:
        """Corners (K, 4, 3) [m] of the singular cells at orientation ``theta`` [rad]."""
        k = int(np.round((theta % np.pi) / (np.pi / SLICE_ANGLES))) % SLICE_ANGLES
        c = self.xy[self.singular[k]]
        h = self.half
        corners = np.stack(
            [c + [-h, -h], c + [h, -h], c + [h, h], c + [-h, h]], axis=1
        )  # (K, 4, 2)
        z = np.full(corners.shape[:2] + (1,), 0.0005)
        return np.concatenate([corners, z], axis=2)


def shared_current_scale(runs: list[Rollout]) -> float:
    """The half-range I [A] of the coils' colour scale [-I, I]: the largest |current| of any
    of ``runs``, so both panels of a video colour a current alike."""
    return max([float(np.abs(r.u).max()) for r in runs if r.steps and r.u.size] + [1e-9])


def render_needle_video(
    scn: Scenario,
    system: MagneticNeedle,
    rollout: Rollout,
    path: Path,
    path_points: np.ndarray,
    threshold: float,
    log: TextIO = sys.stderr,
    render_times_ns: list[int] | None = None,
    nominal: Rollout | None = None,
    filtered: bool = True,
) -> int:
    """Render ``rollout`` (the filtered run when ``filtered``), beside ``nominal`` when given;
    returns the frame count."""
    runs = [(nominal, False), (rollout, filtered)] if nominal is not None else [(rollout, filtered)]
    radius = float(scn.system.workspace_radius)
    slices = SingularSlices(system, radius, threshold)
    model = system.model
    base_rgba = model.geom_rgba.copy()
    current = shared_current_scale([r for r, _ in runs])
    panels = [
        _panel(scn, system, r, cbf, path_points, slices, threshold, base_rgba, current)
        for r, cbf in runs
    ]
    try:
        return render_panels(
            model,
            panels,
            rollout.dt,
            path,
            **video_options(scn.video),
            progress=text_progress(f"video {path.name}", log),
            render_times_ns=render_times_ns,
            fast_slices=24,  # the dish stays round; 48 cost 28 % more a frame
        )
    finally:
        model.geom_rgba[:] = base_rgba


def _panel(
    scn: Scenario,
    system: MagneticNeedle,
    run: Rollout,
    cbf: bool,
    path_points: np.ndarray,
    slices: SingularSlices,
    threshold: float,
    base_rgba: np.ndarray,
    current: float,
) -> Panel:
    model = system.model
    ghost = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "ghost")
    mocap = int(model.body_mocapid[ghost]) if ghost >= 0 else -1
    radius = float(scn.system.workspace_radius)
    path3 = np.column_stack([path_points[:, :2], np.full(len(path_points), 0.0012)])
    trail: list[np.ndarray] = []

    def px(pixels: float) -> float:  # line widths [px] drawn at a 480 px high panel
        return max(1.0, pixels * scn.video.height / 480)

    def prepare(sample: int, data: Any) -> None:
        if mocap >= 0:
            x, y, th = run.z_ref[sample]
            data.mocap_pos[mocap] = [x, y, 0.0]
            data.mocap_quat[mocap] = [np.cos(th / 2), 0.0, 0.0, np.sin(th / 2)]
        for c, g in enumerate(system.coil_geoms):
            model.geom_rgba[g, :3] = current_rgb(0.5 + 0.5 * run.u[sample, c] / current)
        model.geom_rgba[:, 3] = base_rgba[:, 3]

    def decorate(scene: mujoco.MjvScene, sample: int, data: Any) -> None:
        # Opaque flat lines, seen from above: transparent geoms are sorted and blended per
        # frame, and capsules are hundreds of triangles each, which a software renderer pays
        # for (lines: 18 % less time a frame, measured).
        add_line(scene, (-radius, 0, 0.0008), (radius, 0, 0.0008), px(5), (0.8, 0.4, 0.4, 1))
        add_polyline(scene, path3, 0.0004, (0.2, 0.35, 0.95, 1.0), pixels=px(7))
        trail.append(np.array([run.z[sample, 0], run.z[sample, 1], 0.0016]))
        add_polyline(
            scene, np.array(trail), 0.0003, (1.0, 0.55, 0.1, 1.0), max_segments=80, pixels=px(6)
        )

    label, color = LABELS[cbf]

    def overlay(canvas: Canvas, sample: int, camera: Any) -> None:
        w, h = canvas.width, canvas.height
        slices.shade(canvas, float(run.z[sample, 2]), camera)
        _coils(canvas, system, run.u[sample], current, camera)
        sigma = float(run.sigma_min[sample])
        m = canvas.px(10)
        clock = f"t = {run.t[sample]:5.2f} s{playback(scn.video.speed)}"
        canvas.text_block(m, m, [(label, color), (clock, WHITE)])
        ok = sigma >= threshold
        lines: list[tuple[str, Any]] = [
            (f"sigma_min {sigma:.3g} (m/s)/A (threshold {threshold:.3g})", GOOD if ok else BAD)
        ]
        if run.h.shape[1]:
            least = float(np.min(run.h[sample]))
            if np.isfinite(least):
                lines.append((f"least barrier h {least:+.3g}", GOOD if least >= 0 else BAD))
            else:  # every row unused
                lines.append(("no singular set in reach", GOOD))
        lines.append(("shaded: singular at the needle's angle", (240, 150, 150)))
        if sample == run.steps - 1 and not run.complete:
            lines.append(("stopped: " + run.stop_reason[:44], BAD))
        canvas.text_block(m, h - m, lines, size=12, anchor="bottom")
        _scale_bar(canvas, camera)
        canvas.colorbar(
            w - canvas.px(62),
            canvas.px(40),
            canvas.px(14),
            canvas.px(100),
            -current,
            current,
            CURRENT_CMAP,
            "coil [A]",
        )

    return Panel(run.qpos, label, prepare=prepare, decorate=decorate, overlay=overlay)


def _coils(
    canvas: Canvas, system: MagneticNeedle, u: np.ndarray, current: float, camera: Any
) -> None:
    """Each coil at its projected position, or at the frame's edge in its direction."""
    w, h = canvas.width, canvas.height
    centre = project(camera, np.zeros((1, 3)), w, h)[0]
    pos = project(camera, system.coils.positions, w, h)
    size = canvas.px(26)
    for c in range(system.coils.count):
        p = pos[c]
        d = p - centre
        if not np.isfinite(d).all() or not d.any():
            continue
        # the coil's direction from the dish's centre, clipped to the frame's inner border
        scale = min(
            (w / 2 - size) / abs(d[0]) if d[0] else np.inf,
            (h / 2 - size) / abs(d[1]) if d[1] else np.inf,
            1.0,
        )
        q = centre + d * scale
        r, g, b = current_rgb(0.5 + 0.5 * float(u[c]) / current)
        rgb = (int(255 * r), int(255 * g), int(255 * b))
        ink = (0, 0, 0) if 0.3 * r + 0.59 * g + 0.11 * b > 0.5 else WHITE
        canvas.rectangle(
            (q[0] - size, q[1] - size, q[0] + size, q[1] + size), fill=(*rgb, 255), outline=WHITE
        )
        canvas.text((q[0] - size + 3, q[1] - size + 3), f"coil {c}", size=11, fill=ink)
        canvas.text((q[0] - size + 3, q[1] + 2), f"{u[c]:+.2f} A", size=11, fill=ink)


def _scale_bar(canvas: Canvas, camera: Any) -> None:
    """A SCALE_BAR_M bar, bottom right, measured in the dish's plane."""
    ends = project(
        camera, np.array([[0.0, 0.0, 0.0], [SCALE_BAR_M, 0.0, 0.0]]), canvas.width, canvas.height
    )
    length = float(abs(ends[1, 0] - ends[0, 0]))
    if not np.isfinite(length) or length < 2:
        return
    x1 = canvas.width - canvas.px(90)
    y = canvas.height - canvas.px(20)
    canvas.line([(x1 - length, y), (x1, y)], fill=WHITE, width=canvas.px(3))
    canvas.text((x1 - length, y - canvas.px(18)), f"{SCALE_BAR_M * 1e3:g} mm", size=12)

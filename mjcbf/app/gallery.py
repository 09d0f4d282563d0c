"""``python -m mjcbf.app.gallery OUTDIR``: the docs gallery, regenerated from the public commands.

Every shipped scenario (the package data, :mod:`mjcbf.scenario.shipped`) whose model is
available is run by ``mjcbf run`` (in-process, into a temporary folder) and its
video's frame at half the run's duration becomes ``OUTDIR/<scenario>-video.jpg``; ``mjcbf run``,
``map``, ``compare`` and ``sweep`` give one PNG of each figure type,
``OUTDIR/<scenario or sweep>-<figure>.png`` (palette-quantized). ``OUTDIR.md`` (docs/gallery.md
for docs/gallery) shows every picture in OUTDIR with one line each. Every file is kept under
300 kB: the command fails otherwise. ``--only`` restricts it to some scenarios (and the figures
made from them), ``--sweep-samples`` shortens the sweep (tests).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from mjcbf.scenario.shipped import shipped_dir, shipped_sweep
from mjcbf.storage.io import atomic_path

#: the largest file the gallery keeps [bytes]
MAX_BYTES = 300_000
JPEG_QUALITY = 85
PNG_COLOURS = 128
#: the shipped sweep whose figures the gallery shows
SWEEP = "two_link_random"


@dataclass(frozen=True)
class Figure:
    """One figure type: the command that writes it, on which scenario, and what it shows."""

    command: str  # run, map, compare or sweep
    scenario: str  # the scenario (for a sweep: its base scenario)
    file: str  # the file the command writes
    caption: str


FIGURES = (
    Figure("run", "two_link_singularity", "joints.png",
           "joint angles and velocities without (left) and with the barrier, like the paper's "
           "Fig. 2"),
    Figure("run", "two_link_singularity", "task_path.png",
           "end-effector paths of both runs, the start and the targets"),
    Figure("run", "panda_singularities", "barriers.png",
           "sigma_min, the six eigenvalues of M on a log axis (lambda_1 readable beside "
           "lambda_6) and the closest joint-range margin"),
    Figure("run", "needle_suture", "barriers.png",
           "sigma_min of the needle's velocity map and the distance barrier of the nearest "
           "singular obstacle"),
    Figure("run", "needle_suture", "snapshots.png",
           "the needle over its reference pose at six moments, like the paper's Fig. 5"),
    Figure("run", "needle_suture", "trajectory_3d.png",
           "the path in (x, y, theta) over the singular set, coloured by time, like Fig. 6"),
    Figure("run", "needle_suture", "signals.png",
           "coil currents, position and orientation errors and sigma_min of both runs"),
    Figure("map", "needle_suture", "singular_points.png",
           "mjcbf map: the singular set coloured by sigma_min, like the paper's Fig. 4"),
    Figure("map", "needle_suture", "singular_points_compare.png",
           "mjcbf map --coil-model both: the singular set of the point-dipole rig beside the "
           "one of finite windings (system.coil_model: solenoid)"),
    Figure("compare", "ur_singularities", "comparison.png",
           "mjcbf compare: sigma_min, position and orientation errors and peak joint "
           "velocities of every baseline and the CBF"),
    Figure("sweep", "two_link_singularity", "spike_ratio.png",
           "mjcbf sweep: the spike ratio over random starts and targets"),
    Figure("sweep", "two_link_singularity", "min_barrier.png",
           "mjcbf sweep: the barrier margin against each swept value"),
    Figure("sweep", "two_link_singularity", "task_error.png",
           "mjcbf sweep: RMS and final task errors with and without the barrier"),
)  # fmt: skip


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m mjcbf.app.gallery", description=__doc__)
    p.add_argument("outdir", type=Path, help="where the pictures go (e.g. docs/gallery)")
    p.add_argument("--only", nargs="+", metavar="SCENARIO", help="scenario names (file stems)")
    p.add_argument("--sweep-samples", type=int, default=None, metavar="N",
                   help="random samples of the sweep (default: the sweep file's)")  # fmt: skip
    p.add_argument("--workers", type=int, default=None, help="sweep workers")
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    out: Path = args.outdir
    out.mkdir(parents=True, exist_ok=True)
    shipped = available_scenarios(shipped_dir("scenarios"), args.only)
    scenarios = {k: v for k, v in shipped.items() if not args.only or k in args.only}
    with tempfile.TemporaryDirectory(prefix="mjcbf-gallery-") as tmp:
        work = Path(tmp)
        for name, (path, _, t_still, fps) in scenarios.items():
            video = work / "videos" / f"{name}.mp4"
            # rendered up to the still's frame (frame k shows t = k / fps): the last one
            run(["run", path, "--out", work / "runs", "--video", video, "--set",
                 f"video.duration={t_still + 1.0 / fps!r}"])  # fmt: skip
            write_still(last_frame(video), out / f"{name}-video.jpg")
            print(f"gallery: {name}-video.jpg (t = {t_still:g} s)")
        for fig in FIGURES:
            if fig.scenario not in scenarios:
                continue
            source = figure_source(fig, scenarios[fig.scenario][0], work, args)
            stem = SWEEP if fig.command == "sweep" else fig.scenario
            write_png(source, out / f"{stem}-{fig.file}")
            print(f"gallery: {stem}-{fig.file}")
    sizes = {p.name: p.stat().st_size for p in pictures(out)}
    too_big = {n: s for n, s in sizes.items() if s > MAX_BYTES}
    write_index(out, {n: describe(n, shipped) for n in ordered(sizes)})
    if too_big:
        print(f"gallery: over {MAX_BYTES} bytes: {too_big}", file=sys.stderr)
        return 1
    print(f"gallery: {len(sizes)} pictures in {out}, {sum(sizes.values()) / 1e3:.0f} kB")
    return 0


def available_scenarios(folder: Path, only: Sequence[str] | None) -> dict[str, tuple]:
    """name -> (path, description, still time [s], video fps) of the scenarios in ``folder``
    that load here (a missing Menagerie model leaves its scenario out, with a note); ``only``
    must name some of them."""
    from mjcbf.exceptions import MjcbfError
    from mjcbf.scenario import load_scenario

    paths = sorted(folder.glob("*.yaml"))
    names = [p.stem for p in paths]
    unknown = sorted(set(only or ()) - set(names))
    if unknown:
        raise SystemExit(f"gallery: --only: no scenario {unknown} in {folder}/; have {names}")
    found = {}
    for path in paths:
        try:
            scn = load_scenario(path)
        except MjcbfError as exc:
            print(f"gallery: {path.stem} left out: {exc}", file=sys.stderr)
            continue
        # the frame at half the run, on the video's frame grid (frame k shows t = k / fps)
        t = round(0.5 * scn.duration * scn.video.fps) / scn.video.fps
        found[path.stem] = (path, scn.description, t, scn.video.fps)
    return found


def run(argv: list) -> None:
    """One mjcbf command in-process (its stdout dropped: the gallery prints its own lines)."""
    from mjcbf.app.cli import main as mjcbf

    with contextlib.redirect_stdout(io.StringIO()):
        rc = mjcbf([str(a) for a in argv])
    if rc != 0:
        raise SystemExit(f"gallery: mjcbf {' '.join(map(str, argv))} exited {rc}")


def figure_source(fig: Figure, scenario: Path, work: Path, args: argparse.Namespace) -> Path:
    """Run the command that writes ``fig`` (once per command and scenario); its file."""
    name = scenario.stem
    if fig.command == "run":
        return work / "runs" / name / fig.file  # written with the still
    if fig.command == "map":
        both = fig.file == "singular_points_compare.png"  # both coil models' maps
        out = work / ("map-both" if both else "map") / name
        if not (out / fig.file).is_file():
            run(["map", scenario, "--out", out, *(["--coil-model", "both"] if both else [])])
        return out / fig.file
    if fig.command == "compare":
        out = work / "compare"
        if not (out / f"{name}-compare" / fig.file).is_file():
            run(["compare", scenario, "--out", out])
        return out / f"{name}-compare" / fig.file
    assert fig.command == "sweep"
    sweep = shipped_sweep(SWEEP)
    spec = yaml.safe_load(sweep.read_text())
    out = work / "sweeps" / spec["name"]
    if not (out / fig.file).is_file():
        spec["base"] = str((sweep.parent / spec["base"]).resolve())
        if args.sweep_samples is not None:
            spec["random"]["samples"] = args.sweep_samples
        file = work / sweep.name
        file.write_text(yaml.safe_dump(spec, sort_keys=False))
        workers = ["--workers", str(args.workers)] if args.workers else []
        run(["sweep", file, "--out", work / "sweeps", *workers])
    return out / fig.file


def last_frame(video: Path) -> np.ndarray:
    """The MP4's last frame (H, W, 3) uint8."""
    import imageio.v2 as imageio

    reader = imageio.get_reader(str(video))
    frame = None
    try:
        for image in reader.iter_data():
            frame = np.asarray(image)
    finally:
        reader.close()
    if frame is None:
        raise SystemExit(f"gallery: {video} has no frames")
    return frame


def write_still(frame: np.ndarray, path: Path) -> None:
    """A JPEG of the frame, downscaled until it fits MAX_BYTES."""
    from PIL import Image

    image = Image.fromarray(frame)
    _write_fitting(image, path, "JPEG", {"quality": JPEG_QUALITY, "optimize": True})


def write_png(source: Path, path: Path) -> None:
    """The PNG with a palette of PNG_COLOURS colours, downscaled until it fits MAX_BYTES."""
    from PIL import Image

    with Image.open(source) as im:
        image = im.convert("RGB")
    _write_fitting(image, path, "PNG", {"optimize": True}, quantize=True)


def _write_fitting(
    image: object, path: Path, fmt: str, options: dict, quantize: bool = False
) -> None:
    from PIL import Image

    assert isinstance(image, Image.Image)
    scale = 1.0
    while True:
        size = (round(image.width * scale), round(image.height * scale))
        im = image if scale == 1.0 else image.resize(size, Image.Resampling.LANCZOS)
        if quantize:
            im = im.quantize(colors=PNG_COLOURS, method=Image.Quantize.MEDIANCUT)
        with atomic_path(path) as tmp:
            im.save(tmp, fmt, **options)
        if path.stat().st_size <= MAX_BYTES or scale < 0.3:
            return
        scale *= 0.85


def pictures(out: Path) -> list[Path]:
    return sorted(p for p in out.iterdir() if p.suffix in (".png", ".jpg") and p.is_file())


def ordered(names: Iterable[str]) -> list[str]:
    """Stills by scenario, then the figures in the order of FIGURES, then anything else."""
    known = [f"{SWEEP if f.command == 'sweep' else f.scenario}-{f.file}" for f in FIGURES]
    names = list(names)
    stills = sorted(n for n in names if n.endswith("-video.jpg"))
    figures = [n for n in known if n in names]
    return stills + figures + sorted(set(names) - set(stills) - set(figures))


def describe(name: str, scenarios: dict[str, tuple]) -> str:
    """The one line under a picture."""
    stem, _, kind = name.rpartition("-")
    if kind == "video.jpg":
        info = scenarios.get(stem)
        when = f", t = {info[2]:g} s" if info else ""
        what = info[1] if info and info[1] else stem
        return f"`mjcbf run scenarios/{stem}.yaml`: {what} (video frame{when})"
    for fig in FIGURES:
        source = SWEEP if fig.command == "sweep" else fig.scenario
        if (source, fig.file) == (stem, kind):
            return f"`{fig.file}` of {source}: {fig.caption}"
    return name


def write_index(out: Path, lines: dict[str, str]) -> None:
    """OUTDIR.md: the pictures, stills first, each with its line."""
    stills = [n for n in lines if n.endswith("-video.jpg")]
    figures = [n for n in lines if n not in stills]
    text = [
        "# Gallery",
        "",
        "One frame of the video `mjcbf run` writes for each shipped scenario, and one picture of",
        "each figure type mjcbf writes. Regenerated, from the repository's folder, by",
        "",
        "```bash",
        f"python -m mjcbf.app.gallery {out.as_posix()}",
        "```",
        "",
        "which runs the scenarios, `mjcbf map`, `mjcbf compare` and the shipped 2-link sweep",
        "through the command line in a temporary folder and keeps only these pictures (PNG with",
        f"a {PNG_COLOURS}-colour palette, JPEG stills, each under {MAX_BYTES // 1000} kB). A",
        "scenario whose model is not installed is left out (its old picture stays). About three",
        "minutes on two cores; `--only NAME ...` redoes some scenarios' pictures alone.",
        "",
        "## Video stills",
        "",
    ]
    for group, names in (("stills", stills), ("figures", figures)):
        if group == "figures":
            text += ["## Figures", ""]
        for n in names:
            text += [f"![{n}]({out.name}/{n})", "", lines[n], ""]
    index = out.parent / f"{out.name}.md"
    with atomic_path(index) as tmp:
        tmp.write_text("\n".join(text).rstrip() + "\n")


if __name__ == "__main__":
    sys.exit(main())

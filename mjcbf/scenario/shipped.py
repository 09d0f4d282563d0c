"""The data shipped inside the package: the example scenarios, their MJCF models, the sweeps.

They are ``mjcbf/data/scenarios/``, ``assets/`` and ``sweeps/`` of the package, found through
:mod:`importlib.resources`, never through the source tree's folders. In the repository these
three are links to its top-level ``scenarios/``, ``assets/`` and ``sweeps/`` (the files stay
where the README's commands name them); a built wheel holds the files themselves. The layout
is the same in both, so a scenario's relative ``model: ../assets/x.xml`` and a sweep's
``base: ../scenarios/x.yaml`` resolve in an installed package as in a checkout.

``mjcbf run two_link_singularity``: a bare name (no suffix, no folder) that is not an existing
path is the shipped scenario of that name (:func:`resolve_scenario`); ``mjcbf sweep
two_link_random`` likewise names a shipped sweep (:func:`resolve_sweep`).
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from mjcbf.exceptions import ScenarioError

KINDS = ("scenarios", "assets", "sweeps")


def shipped_dir(kind: str) -> Path:
    """The folder of the shipped ``kind`` ('scenarios', 'assets' or 'sweeps')."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    folder = files("mjcbf").joinpath("data", kind)
    if not isinstance(folder, Path):  # e.g. a zip import: MuJoCo and the loader need real files
        raise RuntimeError(f"mjcbf's shipped {kind} are not on the file system ({folder})")
    return folder


def shipped_scenarios() -> dict[str, Path]:
    """Each shipped scenario file by its name (the file name without ``.yaml``), sorted."""
    return {p.stem: p for p in sorted(shipped_dir("scenarios").glob("*.yaml"))}


def shipped_sweeps() -> dict[str, Path]:
    """Each shipped sweep file by its name (the file name without ``.yaml``), sorted."""
    return {p.stem: p for p in sorted(shipped_dir("sweeps").glob("*.yaml"))}


def shipped_scenario(name: str) -> Path:
    """The shipped scenario called ``name``; a one-line ScenarioError listing them otherwise."""
    return _by_name(name, shipped_scenarios(), "scenario")


def shipped_sweep(name: str) -> Path:
    """The shipped sweep called ``name``; a one-line ScenarioError listing them otherwise."""
    return _by_name(name, shipped_sweeps(), "sweep")


def _by_name(name: str, found: dict[str, Path], kind: str) -> Path:
    if name in found:
        return found[name]
    raise ScenarioError(
        f"{name}: no such file, and no shipped {kind} of that name "
        f"(shipped: {', '.join(found) or 'none'})"
    )


def is_bare_name(path: str | Path) -> bool:
    """A name such as ``two_link_singularity``: one path component, no suffix."""
    p = Path(path)
    text = str(path)
    return len(p.parts) == 1 and not p.suffix and "/" not in text and "\\" not in text


def resolve_scenario(path: str | Path) -> Path:
    """``path`` as a scenario file: itself when it exists or is not a bare name, else the
    shipped scenario of that name (ScenarioError when there is none)."""
    p = Path(path)
    if p.exists() or p.is_symlink() or not is_bare_name(path):
        return p
    return shipped_scenario(str(path))


def resolve_sweep(path: str | Path) -> Path:
    """``path`` as a sweep file: itself when it exists or is not a bare name, else the shipped
    sweep of that name (ScenarioError when there is none)."""
    p = Path(path)
    if p.exists() or p.is_symlink() or not is_bare_name(path):
        return p
    return shipped_sweep(str(path))

"""The module paths of mjcbf 0.1's flat layout, kept importable for users' scripts.

``import mjcbf.safety_filter`` (and every other old path below) still works: it gives a module
that forwards to the new home, and warns once with a DeprecationWarning that names it. A few
functions the redesign folded into the case registry are kept here as thin wrappers. This is the
one general module that names case modules (as strings): compatibility, not architecture.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import types
import warnings
from collections.abc import Callable, Sequence
from typing import Any

#: old module (under mjcbf.) -> new module
MODULES = {
    "active_set": "mjcbf.filter.active_set",
    "baselines": "mjcbf.control.baselines",
    "bench": "mjcbf.app.bench",
    "build": "mjcbf.app.build",
    "class_k": "mjcbf.barriers.class_k",
    "cli": "mjcbf.app.cli",
    "compare": "mjcbf.app.compare",
    "controllers": "mjcbf.control.controllers",
    "magnetics": "mjcbf.cases.needle.magnetics",
    "metrics": "mjcbf.sim.metrics",
    "needle_outputs": "mjcbf.cases.needle.outputs",
    "obstacles": "mjcbf.geometry",
    "orientation": "mjcbf.cases.arm.orientation",
    "plots": "mjcbf.app.plots",
    "references": "mjcbf.control.references",
    "render": "mjcbf.app.render",
    "rollout": "mjcbf.sim.rollout",
    "runner": "mjcbf.app.runner",
    "safety_filter": "mjcbf.filter.safety_filter",
    "schema": "mjcbf.scenario.schema",
    "simulate": "mjcbf.sim.loop",
    "singular_map": "mjcbf.cases.needle.singular_map",
    "singular_set": "mjcbf.cases.needle.singular_set",
    "sweep": "mjcbf.app.sweep",
    "systems.mujoco_arm": "mjcbf.cases.arm.system",
    "systems.magnetic_needle": "mjcbf.cases.needle.system",
}


def _build_system(scn: Any) -> Any:
    return scn.case.build_system(scn)


def _build_barriers(scn: Any, system: Any) -> Any:
    return scn.barrier_type.build(scn, system, log=sys.stderr)


def _build_reference(scn: Any) -> Any:
    return scn.controller.reference.build()


def _singular_map(scn: Any, cache_dir: Any = None, progress: Any = None) -> Any:
    from mjcbf.cases.needle.maps import scenario_singular_map

    return scenario_singular_map(scn, cache_dir, progress)


def _singular_obstacles(scn: Any, log: Any = None) -> Any:
    from mjcbf.cases.needle.maps import scenario_obstacles

    return scenario_obstacles(scn, log)


def _forward(module: str, name: str) -> Callable[[], Any]:
    return lambda: getattr(importlib.import_module(module), name)


#: old module -> {name: a zero-argument callable giving the object} for names that moved
ATTRIBUTES: dict[str, dict[str, Callable[[], Any]]] = {
    "build": {
        "build_system": lambda: _build_system,
        "build_barriers": lambda: _build_barriers,
        "build_reference": lambda: _build_reference,
        "build_singular_map": lambda: _singular_map,
        "build_singular_obstacles": lambda: _singular_obstacles,
        "check_setup": _forward("mjcbf.app.build", "setup_warnings"),
        "default_cache_dir": _forward("mjcbf.cache", "default_cache_dir"),
    },
    "runner": {
        "render_rollout_video": _forward("mjcbf.cases.arm.video", "render_arm_video"),
    },
    "controllers": {"Reference": _forward("mjcbf.control.references", "Reference")},
    "orientation": {"waypoint_target": _forward("mjcbf.cases.arm.config", "waypoint_target")},
    "cli": {"import_mujoco": _forward("mjcbf.app.gl", "import_mujoco")},
    # old names in packages that kept their path
    "barriers": {
        "TwoLinkAnalyticBarrier": _forward("mjcbf.cases.arm.two_link", "TwoLinkAnalyticBarrier"),
        "two_link_eigenvalues": _forward("mjcbf.cases.arm.two_link", "two_link_eigenvalues"),
        "two_link_lambda1_derivative": _forward(
            "mjcbf.cases.arm.two_link", "two_link_lambda1_derivative"
        ),
    },
    "": {
        "import_mujoco": _forward("mjcbf.app.gl", "import_mujoco"),
        "GL_IMPORT_ERROR": _forward("mjcbf.app.gl", "GL_IMPORT_ERROR"),
    },
}


def legacy_attribute(module: str, name: str) -> Any:
    """An old name of ``mjcbf.<module>`` (``""``: the package itself), or AttributeError."""
    getter = ATTRIBUTES.get(module, {}).get(name)
    if getter is None:
        raise AttributeError(
            f"module 'mjcbf{'.' if module else ''}{module}' has no attribute {name!r}"
        )
    return getter()


class _Forwarder(types.ModuleType):
    """An old module path: every attribute comes from the new module (or ATTRIBUTES)."""

    def __init__(self, old: str, new: str) -> None:
        super().__init__(f"mjcbf.{old}", f"moved to {new}")
        self._old, self._new = old, new

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") and name.endswith("__"):
            raise AttributeError(name)
        target = importlib.import_module(self._new)
        if hasattr(target, name):
            return getattr(target, name)
        return legacy_attribute(self._old, name)

    def __dir__(self) -> list[str]:
        return sorted(
            set(dir(importlib.import_module(self._new))) | set(ATTRIBUTES.get(self._old, {}))
        )


class _Loader(importlib.abc.Loader):
    def __init__(self, old: str, new: str) -> None:
        self.old, self.new = old, new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType:
        warnings.warn(
            f"mjcbf.{self.old} moved to {self.new}; the old path will go away",
            DeprecationWarning,
            stacklevel=3,
        )
        return _Forwarder(self.old, self.new)

    def exec_module(self, module: types.ModuleType) -> None:
        pass

    def get_code(self, fullname: str) -> types.CodeType | None:
        """For ``python -m mjcbf.<old>``: the new module's code, run under the old name."""
        spec = importlib.util.find_spec(self.new)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "get_code"):
            return None
        code: types.CodeType | None = spec.loader.get_code(self.new)
        return code


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: types.ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if not fullname.startswith("mjcbf."):
            return None
        old = fullname.removeprefix("mjcbf.")
        new = MODULES.get(old)
        if new is None:
            return None
        spec = importlib.util.find_spec(new)
        origin = spec.origin if spec is not None else None
        return importlib.machinery.ModuleSpec(fullname, _Loader(old, new), origin=origin)


_FINDER = _Finder()


def install() -> None:
    """Make the old module paths importable (once per process)."""
    if _FINDER not in sys.meta_path:
        sys.meta_path.append(_FINDER)

"""Registries of cases (``system.type``) and barrier types (``barrier.type``).

The built-in cases (``mjcbf.cases``) load like any other: by an entry point of their own
listed in ``mjcbf.cases.BUILTIN``; third-party packages add theirs through the entry-point
groups ``mjcbf.cases`` and ``mjcbf.barriers`` (each entry point names a Case or BarrierType
instance, or a callable returning one) or in-process with :func:`register_case` and
:func:`register_barrier_type`. General code looks cases up here and never imports one.
"""

from __future__ import annotations

import warnings
from importlib import metadata
from typing import Any

from mjcbf.exceptions import RegistryError
from mjcbf.scenario.barrier_types import BarrierType, EigenvalueType
from mjcbf.scenario.case import Case

CASE_GROUP = "mjcbf.cases"
BARRIER_GROUP = "mjcbf.barriers"

_CASES: dict[str, Case] = {}
_BARRIERS: dict[str, BarrierType] = {}
#: registered with register_case / register_barrier_type (not found by entry points): what a
#: sweep's worker processes must be given to know them
_IN_PROCESS: dict[str, Case | BarrierType] = {}
_loaded = False


def register_case(case: Case, *, replace: bool = False) -> Case:
    """Make ``case`` available as ``system.type: <case.name>``, with the barrier types it
    brings (``case.own_barrier_types()``, if it has that method). Returns the case.

    Sweep workers are new processes: they are given these registrations (the case must be
    picklable, i.e. defined in an importable module)."""
    _load()
    _add_case(case, replace)
    _IN_PROCESS[f"case:{case.name}"] = case
    return case


def register_barrier_type(barrier_type: BarrierType, *, replace: bool = False) -> BarrierType:
    """Make ``barrier_type`` available as ``barrier.type: <barrier_type.name>``."""
    _load()
    _add_barrier(barrier_type, replace)
    _IN_PROCESS[f"barrier:{barrier_type.name}"] = barrier_type
    return barrier_type


def unregister_case(name: str) -> None:
    """Remove a case registered in-process (tests, notebooks)."""
    _load()
    _CASES.pop(name, None)
    _IN_PROCESS.pop(f"case:{name}", None)


def in_process_registrations() -> list[Case | BarrierType]:
    """What was registered in this process by register_case / register_barrier_type."""
    return list(_IN_PROCESS.values())


def register_all(items: list[Case | BarrierType]) -> None:
    """Register cases and barrier types handed over from another process (a sweep worker)."""
    for item in items:
        if isinstance(item, Case):
            register_case(item, replace=True)
        else:
            register_barrier_type(item, replace=True)


def get_case(name: str) -> Case:
    _load()
    try:
        return _CASES[name]
    except KeyError:
        raise RegistryError(f"unknown system type '{name}'; registered: {list(_CASES)}") from None


def get_barrier_type(name: str) -> BarrierType:
    _load()
    try:
        return _BARRIERS[name]
    except KeyError:
        raise RegistryError(
            f"unknown barrier type '{name}'; registered: {list(_BARRIERS)}"
        ) from None


def case_names() -> list[str]:
    """Registered ``system.type`` values, in registration order."""
    _load()
    return list(_CASES)


def cases() -> list[Case]:
    _load()
    return list(_CASES.values())


def barrier_types_for(case: Case) -> list[str]:
    """The ``barrier.type`` values ``case`` accepts: its own list, then types that name it."""
    _load()
    names = [n for n in case.barrier_types if n in _BARRIERS]
    names += [n for n, bt in _BARRIERS.items() if case.name in bt.cases and n not in names]
    return names


def barrier_type_names() -> list[str]:
    """Every registered barrier type, in the cases' order, then the rest."""
    _load()
    names: list[str] = []
    for case in _CASES.values():
        names += [n for n in barrier_types_for(case) if n not in names]
    return names + [n for n in _BARRIERS if n not in names]


# --- loading -----------------------------------------------------------------------------------
def _add_case(case: Any, replace: bool) -> Case:
    if not isinstance(case, Case):
        raise RegistryError(f"a case must be a mjcbf.Case instance, got {type(case).__name__}")
    if not case.name:
        raise RegistryError(f"{type(case).__name__} has no name (its system.type value)")
    if case.name in _CASES and _CASES[case.name] is not case and not replace:
        raise RegistryError(f"a case named '{case.name}' is already registered")
    _CASES[case.name] = case
    for bt in getattr(case, "own_barrier_types", lambda: [])():
        _add_barrier(bt, replace)
    return case


def _add_barrier(bt: Any, replace: bool) -> BarrierType:
    if not isinstance(bt, BarrierType):
        raise RegistryError(
            f"a barrier type must be a mjcbf.BarrierType instance, got {type(bt).__name__}"
        )
    if not bt.name:
        raise RegistryError(f"{type(bt).__name__} has no name (its barrier.type value)")
    if bt.name in _BARRIERS and _BARRIERS[bt.name] is not bt and not replace:
        raise RegistryError(f"a barrier type named '{bt.name}' is already registered")
    _BARRIERS[bt.name] = bt
    return bt


def _resolve(entry: Any) -> Any:
    """An entry point's object: an instance, or a class or factory called without arguments."""
    obj = entry.load() if hasattr(entry, "load") else entry
    if isinstance(obj, Case | BarrierType):
        return obj
    return obj() if callable(obj) else obj


#: entry points of the built-in cases (name = ``system.type``, value = module:object), loaded
#: by name exactly as a third-party case is (the scenario layer never imports a case)
BUILTIN = {
    "mujoco_arm": "mjcbf.cases.arm:CASE",
    "magnetic_needle": "mjcbf.cases.needle:CASE",
}


def _load() -> None:
    """Register the built-ins and the installed entry points, once. A built-in that does not
    load is an error; a third-party entry point that does not load is skipped with a warning
    (the rest of mjcbf still works, and its name is then reported as unknown)."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    _add_barrier(EigenvalueType(), False)
    for name, value in BUILTIN.items():
        _add_case(_resolve(metadata.EntryPoint(name, value, CASE_GROUP)), False)
    for group, add in ((CASE_GROUP, _add_case), (BARRIER_GROUP, _add_barrier)):
        registered = _CASES if group == CASE_GROUP else _BARRIERS
        for entry in metadata.entry_points(group=group):
            if entry.name in registered:
                continue
            try:
                add(_resolve(entry), False)
            except Exception as exc:  # noqa: BLE001 - a broken plugin must not break mjcbf
                warnings.warn(
                    f"mjcbf: entry point '{entry.name} = {entry.value}' of group '{group}' "
                    f"does not load ({type(exc).__name__}: {exc}); it is skipped",
                    RuntimeWarning,
                    stacklevel=2,
                )

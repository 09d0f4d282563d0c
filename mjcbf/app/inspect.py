"""``mjcbf inspect SCENARIO --state ...``: phi, its singular values, M's eigenvalues and every
barrier's value at one state."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from mjcbf.app.presenters.base import presenter_for
from mjcbf.exceptions import ScenarioError
from mjcbf.scenario.model import Scenario
from mjcbf.scenario.roundoff import ROUNDOFF_FLOOR, stated
from mjcbf.scenario.schema import short_repr
from mjcbf.storage.io import strict_json

EXIT_OK = 0


def inspect_state(scn: Scenario, state: np.ndarray) -> dict:
    """What ``inspect --json`` prints (its keys are a public interface)."""
    from mjcbf.systems.singularity import analyze, gram_side

    system = scn.case.build_system(scn)
    if len(state) != system.n_state:
        raise ScenarioError(
            f"{scn.file}: --state: expected {system.n_state} values (the state x), got {len(state)}"
        )
    if not np.isfinite(state).all():
        raise ScenarioError(
            f"{scn.file}: --state: must be finite numbers, got {short_repr(state.tolist())}"
        )
    barriers = scn.barrier_type.build(scn, system, log=sys.stderr)
    phi = system.compute_phi(state)
    if not np.isfinite(phi).all():
        raise ScenarioError(f"{scn.file}: --state: phi is not finite at this state")
    threshold = scn.barrier_type.singular_threshold(scn)
    rep = analyze(phi, None if threshold is None else threshold[0])
    values = {}
    for b in barriers:
        bv = b.evaluate(system, state)
        values.update({label: float(h) for label, h in zip(b.labels, bv.h, strict=True)})
    side = gram_side(system.n_task, system.n_input)
    info = {
        "scenario": scn.name,
        "state": state.tolist(),
        "task": system.task(state).tolist(),
        "phi": rep.phi.tolist(),
        "singular_values": rep.singular_values.tolist(),
        "M": "phi phi^T" if side == "left" else "phi^T phi",
        "eigenvalues": rep.eigenvalues.tolist(),
        "rank": rep.rank,
        "full_rank": rep.full_rank,
        "singular_threshold": rep.tolerance,
        "singular_threshold_from": "numerical rank" if threshold is None else threshold[1],
        "numerical_rank": analyze(phi).rank,
        "barriers": values,
        "eps": scn.barrier.eps,
    }
    info.update(presenter_for(scn.case).inspect_details(system, state))
    return info


def cmd_inspect(args: argparse.Namespace) -> int:
    from mjcbf.scenario import load_scenario

    scn = load_scenario(args.scenario, args.overrides)
    info = inspect_state(scn, np.array(args.state, dtype=float))
    if args.json:
        print(strict_json(info))
        return EXIT_OK
    np.set_printoptions(precision=6, suppress=False)
    print(f"scenario {info['scenario']}, state x = {info['state']}")
    print(f"task z = {np.array(info['task'])}")
    print(f"phi =\n{np.array(info['phi'])}")
    print(f"singular values of phi: {np.array(info['singular_values'])}")
    print(f"eigenvalues of M = {info['M']}: {np.array(info['eigenvalues'])}")
    print(_rank_line(info))
    for label, h in info["barriers"].items():
        outside = "  (outside the safe set)" if h <= -ROUNDOFF_FLOOR else ""
        print(f"barrier {label}: {stated('h', h, '.6g')}{outside}")
    return EXIT_OK


def _rank_line(info: dict) -> str:
    """'rank 2 of 3 (DEFICIENT: sigma_min 5.5e-08 <= 0.001 = barrier.map.threshold)'."""
    tol, source = info["singular_threshold"], info["singular_threshold_from"]
    full = info["full_rank"]
    phi = np.atleast_2d(np.array(info["phi"], dtype=float))
    if source == "numerical rank":
        why = f"numerical rank, tolerance {tol:.3g}"
    else:
        smallest = min(info["singular_values"], default=0.0)
        sigma = stated("sigma_min", smallest, ".3g", " ")
        why = f"{sigma} {'>' if full else '<='} {tol:.3g} = {source}"
    return f"rank {info['rank']} of {min(phi.shape)} ({'full' if full else 'DEFICIENT'}: {why})"

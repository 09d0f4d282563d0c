"""Hostile input (README, 'Reliability'): whatever file or value a user (or anyone) hands mjcbf,
it is refused quickly, in one short line, with bounded memory.

1. The corpus, each case in a fresh ``python -m mjcbf`` (FIFOs, links to /dev/zero and big files
   are made here in tmp_path, never committed): alias bombs in a scenario, a sweep and --set;
   a FIFO, a device, a link to a device, a directory, an oversized file; deep nesting; huge
   numbers; costly sweep expressions; models and meshes that are no regular files. Each exits 2
   within 5 s with one line of at most 1 kB on stderr, below 400 MB of peak memory (the child's
   own resource usage, from wait4 in a small parent of its own), no traceback and no warning
   line.
2. The limits themselves, in process: the YAML reader's caps at their boundaries, short
   quotations, the expression bounds, the MJCF scan.
3. The singular-map cache heals itself: each kind of bad entry is rebuilt with one warning;
   a truncated entry under a needle run gives the same run; two processes filling one entry at
   once both succeed.
4. numpy floating-point warnings never reach the terminal (a gain of 1e308: the run's own stop
   line only; the shipped arm scenario with RuntimeWarnings as errors).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import multiprocessing
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

import mjcbf.cases.needle.singular_map as sm
from mjcbf.app.cli import EXIT_INTERNAL, EXIT_USAGE, main
from mjcbf.app.sweep.expressions import MAX_INT_BITS, MAX_ITEMS, evaluate_template
from mjcbf.cases.needle.magnetics import CoilArray
from mjcbf.cases.needle.singular_map import MapGrid, SingularMap, build_singular_map
from mjcbf.exceptions import ScenarioError
from mjcbf.scenario import load_scenario
from mjcbf.scenario.models import unreadable_model_file
from mjcbf.scenario.schema import QUOTE_CHARS, short_repr
from mjcbf.scenario.yaml_reader import (
    MAX_YAML_BYTES,
    MAX_YAML_DEPTH,
    MAX_YAML_NODES,
    YamlLimitError,
    parse_yaml_value,
    read_yaml,
)

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "scenarios" / "two_link_singularity.yaml"
NEEDLE = ROOT / "scenarios" / "needle_suture.yaml"
ARM_XML = ROOT / "assets" / "two_link.xml"

# The bounds for every corpus case (its 5 s wall-clock bound is not asserted: timings
# depend on the machine; a refusal that hangs is killed after HANG_SECONDS and fails on its
# exit code).
MAX_STDERR_BYTES, MAX_RSS_MB, HANG_SECONDS = 1024, 400, 30


def _bomb(levels: int = 8, width: int = 10) -> str:
    """A flow list whose aliases expand to width**levels leaves (the issue's 1 kB bomb)."""
    names = [f"a{i}" for i in range(levels + 1)]
    parts = [f"&{names[0]} [" + ", ".join(["lol"] * width) + "]"]
    for i in range(1, levels + 1):
        parts.append(f"&{names[i]} [" + ", ".join([f"*{names[i - 1]}"] * width) + "]")
    return "[" + ", ".join(parts) + "]"


def _sweep(tmp_path: Path, file: str, raw: str = "", **changes) -> Path:
    """A small valid sweep over the arm, with ``changes``; ``raw`` YAML text is appended."""
    data = {"name": "hostile", "base": str(ARM), "grid": {"barrier.eps": [0.03, 0.05]}}
    data.update(changes)
    path = tmp_path / file
    path.write_text(yaml.safe_dump(data, sort_keys=False) + raw)
    return path


def _scenario_with(tmp_path: Path, text: str, name: str = "scenario.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# Runs one command and reports its exit code, wall time and the peak memory of that process
# alone (wait4). It runs in a small interpreter of its own: a child forked from the test process
# would report the test process's memory at the fork (Linux keeps the largest RSS across exec).
_MEASURE = """
import json, os, subprocess, sys, time
t0 = time.perf_counter()
with open(sys.argv[1], "wb") as out, open(sys.argv[2], "wb") as err:
    proc = subprocess.Popen(sys.argv[4:], stdout=out, stderr=err)
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        if time.perf_counter() - t0 > float(sys.argv[3]):  # a hang is killed, not waited for
            proc.kill()
        time.sleep(0.01)
wall = time.perf_counter() - t0
print(json.dumps([os.waitstatus_to_exitcode(status), wall, usage.ru_maxrss]))
"""


def _child(args: list[str], cwd: Path) -> tuple[int, bytes, bytes, float]:
    """``python -m mjcbf ARGS`` in a fresh process: (exit code, stdout, stderr, peak resident
    memory [MB] of that process alone)."""
    out, err = cwd / ".child-stdout", cwd / ".child-stderr"
    measure = [sys.executable, "-c", _MEASURE, str(out), str(err), str(HANG_SECONDS)]
    report = subprocess.run(
        [*measure, sys.executable, "-m", "mjcbf", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        check=True,
    )
    rc, _, rss_kb = json.loads(report.stdout)  # the wall time is not checked (see HANG_SECONDS)
    return rc, out.read_bytes(), err.read_bytes(), rss_kb / 1024  # Linux: kilobytes


# --- 1. the corpus, each in a fresh process ---------------------------------------------------
def _corpus(tmp: Path) -> dict[str, tuple[list[str], str]]:
    """name -> (arguments, a text the one error line must hold)."""
    bomb_scenario = _scenario_with(tmp, f"name: {_bomb()}\n", "bomb.yaml")
    fifo = tmp / "fifo.yaml"
    os.mkfifo(fifo)
    link = tmp / "link.yaml"
    link.symlink_to("/dev/zero")
    folder = tmp / "folder.yaml"
    folder.mkdir()
    huge = tmp / "huge.yaml"
    with open(huge, "wb") as fh:  # 50 MB, sparse: refused by its size, never read
        fh.truncate(50 << 20)
    deep = _scenario_with(tmp, "name: " + "[" * 100_000 + "]" * 100_000 + "\n", "deep.yaml")
    base = ARM.read_text().replace("../assets/two_link.xml", str(ARM_XML))
    big_duration = _scenario_with(
        tmp, base.replace("duration: 10.0", "duration: 1.0e300"), "duration.yaml"
    )
    big_width = _scenario_with(
        tmp, base.replace("width: 640", "width: 1" + "0" * 4000), "width.yaml"
    )
    mesh_dir = tmp / "meshes"
    mesh_dir.mkdir()
    os.mkfifo(mesh_dir / "link.stl")
    arm_xml = tmp / "arm.xml"
    arm_xml.write_text(
        ARM_XML.read_text().replace(
            "<worldbody>",
            '<compiler meshdir="meshes"/><asset><mesh name="m" file="link.stl"/></asset>'
            "<worldbody>",
            1,
        )
    )
    scn = str(ARM)
    run = ["run", "--no-video", "--out", str(tmp / "out")]

    def dry_run(file: str, raw: str = "", **changes) -> list[str]:
        return ["sweep", str(_sweep(tmp, file, raw, **changes)), "--dry-run"]

    twelve_keys = {f"barrier.k{i}": list(range(10)) for i in range(12)}
    return {
        "bomb_scenario": ([*run, str(bomb_scenario)], "bomb.yaml: too many values (line 1, "),
        "bomb_sweep": (dry_run("bomb_sweep.yaml", f"description: {_bomb()}\n"), "too many values"),
        "bomb_set": ([*run, scn, "--set", f"name={_bomb()}"], "--set name: cannot parse value"),
        "fifo": ([*run, str(fifo)], "is a FIFO (named pipe), not a regular file"),
        "device": ([*run, "/dev/zero"], "is a character device, not a regular file"),
        "link_to_device": ([*run, str(link)], "via a link to /dev/zero"),
        "directory": ([*run, str(folder)], "is a directory, not a regular file"),
        "oversized": (
            [*run, str(huge)],
            "file too large (52,428,800 bytes); mjcbf reads YAML files of at most "
            "1,048,576 bytes (1 MiB)",
        ),
        "deep_nesting": ([*run, str(deep)], "nested too deep"),
        "huge_duration": ([*run, str(big_duration)], "gives 1e+302 control steps"),
        "huge_integer": ([*run, str(big_width)], "got an integer of 4,001 digits"),
        "power_tower": (
            dry_run("tower.yaml", derived={"barrier.gamma": "=9**9**9"}),
            "has more than 4,096 bits",
        ),
        "string_repeat": (
            dry_run("repeat.yaml", derived={"barrier.gamma": "='a'*10**9"}),
            "would have more than 50,000 characters",
        ),
        "grid_product": (
            dry_run("grid.yaml", grid=twelve_keys),
            "grid: gives 1,000,000,000,000 runs; at most 1,000,000 are allowed",
        ),
        "model_device": ([*run, scn, "--set", "system.model=/dev/zero"], "character device"),
        "mesh_fifo": (
            [*run, scn, "--set", f"system.model={arm_xml}"],
            'arm.xml <mesh file="link.stl">: is a FIFO (named pipe)',
        ),
        "sweep_base_fifo": (dry_run("base.yaml", base=str(fifo)), "base: is a FIFO"),
    }


CORPUS_NAMES = [
    "bomb_scenario", "bomb_sweep", "bomb_set", "fifo", "device", "link_to_device", "directory",
    "oversized", "deep_nesting", "huge_duration", "huge_integer", "power_tower", "string_repeat",
    "grid_product", "model_device", "mesh_fifo", "sweep_base_fifo",
]  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("name", CORPUS_NAMES)
def test_hostile_corpus_is_refused_in_one_short_line(name: str, tmp_path: Path) -> None:
    cases = _corpus(tmp_path)
    assert sorted(cases) == sorted(CORPUS_NAMES)
    args, needle = cases[name]
    rc, out, err, rss_mb = _child(args, tmp_path)
    text = err.decode("utf-8", "replace")
    assert rc == EXIT_USAGE, text
    assert len(err) <= MAX_STDERR_BYTES, f"{len(err)} bytes on stderr"
    assert text.count("\n") == 1 and text.startswith("mjcbf: error: "), text
    assert "Traceback" not in text and "warning" not in text.lower()
    assert needle in text, text
    assert out == b""
    assert rss_mb < MAX_RSS_MB, f"{rss_mb:.0f} MB"
    assert not (tmp_path / "out").exists()  # refused before anything was written


@pytest.mark.slow
def test_the_memory_measurement_sees_a_child_that_allocates(tmp_path: Path) -> None:
    """The 400 MB bound can fail: a child that touches 450 MB is measured as such."""
    report = subprocess.run(
        [sys.executable, "-c", _MEASURE, str(tmp_path / "o"), str(tmp_path / "e"),
         str(HANG_SECONDS), sys.executable, "-c", "b = bytearray(450 << 20)"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    rc, _, rss_kb = json.loads(report.stdout)
    assert rc == 0 and rss_kb / 1024 > MAX_RSS_MB


@pytest.mark.slow
def test_shipped_arm_scenario_runs_with_runtime_warnings_as_errors(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-W", "error::RuntimeWarning", "-m", "mjcbf", "run", str(ARM),
         "--no-video", "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""


# --- 2. the limits, in process ----------------------------------------------------------------
def test_anchors_may_be_reused() -> None:
    data = parse_yaml_value("a: &v [1, 2]\nb: *v\nc: {<<: &m {x: 1}, y: 2}\nd: *m")
    assert data == {"a": [1, 2], "b": [1, 2], "c": {"x": 1, "y": 2}, "d": {"x": 1}}


def _nodes(n: int) -> str:
    """A flow list of exactly n YAML nodes, most of them through aliases (cheap to compose)."""
    block = 999  # an anchored list of 999 scalars: 1,000 nodes
    copies, rest = divmod(n - 1, block + 1)
    items = ["&b [" + ", ".join(["1"] * block) + "]"] + ["*b"] * (copies - 1) + ["1"] * rest
    return "[" + ", ".join(items) + "]"


def test_node_cap_counts_aliases_expanded_at_its_boundary() -> None:
    assert len(parse_yaml_value(_nodes(MAX_YAML_NODES))) > 0
    with pytest.raises(YamlLimitError, match=f"more than {MAX_YAML_NODES:,} YAML nodes"):
        parse_yaml_value(_nodes(MAX_YAML_NODES + 1))


def test_alias_bomb_is_refused_before_it_is_built() -> None:
    # 10^30 leaves: built, they would never finish, so a refusal at all is before building
    with pytest.raises(YamlLimitError) as info:
        parse_yaml_value(_bomb(levels=30, width=10))
    assert info.value.problem_mark is not None  # the line and column where it crossed


def test_depth_cap_at_its_boundary_with_aliases_expanded() -> None:
    assert parse_yaml_value("[" * MAX_YAML_DEPTH + "]" * MAX_YAML_DEPTH) is not None
    with pytest.raises(YamlLimitError, match=f"more than {MAX_YAML_DEPTH} levels"):
        parse_yaml_value("[" * (MAX_YAML_DEPTH + 1) + "]" * (MAX_YAML_DEPTH + 1))
    inner = MAX_YAML_DEPTH // 2

    def alias_under(outer: int) -> str:  # levels: the top mapping, outer, then inner by alias
        return f"a: &n {'[' * inner}{']' * inner}\nb: {'[' * outer}*n{']' * outer}"

    assert parse_yaml_value(alias_under(MAX_YAML_DEPTH - inner - 1))
    with pytest.raises(YamlLimitError, match="aliases expanded"):
        parse_yaml_value(alias_under(MAX_YAML_DEPTH - inner))


def test_recursive_alias_is_refused() -> None:
    with pytest.raises(yaml.YAMLError, match="recursive"):
        parse_yaml_value("&a [1, *a]")


def test_size_cap_at_its_boundary(tmp_path: Path) -> None:
    tail = b"\nname: x\n"
    at_cap = tmp_path / "at_cap.yaml"
    at_cap.write_bytes(b"#" * (MAX_YAML_BYTES - len(tail)) + tail)
    assert read_yaml(at_cap) == {"name": "x"}
    over = tmp_path / "over.yaml"
    over.write_bytes(b"#" * (MAX_YAML_BYTES - len(tail) + 1) + tail)
    with pytest.raises(ScenarioError, match=r"file too large \(1,048,577 bytes\); mjcbf reads"):
        read_yaml(over)
    with pytest.raises(YamlLimitError, match="too large"):
        parse_yaml_value("x" * (MAX_YAML_BYTES + 1))


def test_short_repr_is_repr_when_short_and_bounded_otherwise() -> None:
    for value in ["small", True, None, -0.04, 1e300, [1, 2], (1,), {"a": [1, "x"]}, [], ()]:
        assert short_repr(value) == repr(value)
    shared: list = [1] * 10
    for _ in range(30):  # 10^31 leaves if walked whole
        shared = [shared] * 10
    text = short_repr(shared)
    assert len(text) <= QUOTE_CHARS and text.endswith("... (a list of 10 items)")
    assert short_repr("a" * 10_000).endswith("... (a str of 10,000 characters)")
    assert short_repr(10**400) == "an integer of 401 digits"
    assert short_repr(-(10**20)) == "an integer of 21 digits"


def test_error_messages_quote_values_short(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario(ARM, ["name=[" + ", ".join(["xxxxxxxxxx"] * 10_000) + "]"])
    message = str(info.value)
    assert message.startswith(f"{ARM}: name: must be a non-empty string, got ['xxxxxxxxxx'")
    assert message.endswith("... (a list of 10,000 items)") and len(message) < 400
    with pytest.raises(ScenarioError, match=r"video.width: must be <= 3840, got an integer of 41"):
        load_scenario(ARM, ["video.width=1" + "0" * 40])
    with pytest.raises(ScenarioError, match=r"gives 1e\+302 control steps"):
        load_scenario(ARM, ["simulation.duration=1.0e300"])
    long_key = "k" * 5_000
    with pytest.raises(ScenarioError) as info:
        load_scenario(ARM, [f"barrier.{long_key}=1"])
    assert "(5,008 characters)" in str(info.value) and len(str(info.value)) < 600


@pytest.mark.parametrize(
    ("expression", "message"),
    [
        ("=9**9**9", "9 ** 387420489 has more than 4,096 bits"),
        ("=3**4000", f"an integer of more than {MAX_INT_BITS:,} bits is too large"),
        ("='a'*10**9", f"'a' * 1000000000 would have more than {MAX_ITEMS:,} characters"),
        ("=10**9*'a'", f"would have more than {MAX_ITEMS:,} characters"),
        ("=base('system.joints')*10**6", f"would have more than {MAX_ITEMS:,} items"),
        ("='%0999999999d' % 1", "string formatting is not supported"),
        ("=round(1, -10**9)", "round() takes at most 300 digits"),
        ("=[base('big'), base('big')]", f"a list of more than {MAX_ITEMS:,} numbers"),
        ("=hypot([base('big')], base('column'))", "give 300,000 items; at most 50,000"),
        ("=[base('big')] + base('column')", "give 300,000 items; at most 50,000"),
        ("=" + "+".join(["1"] * 600), "at most 1,000 are allowed"),
        ("=" + "-" * 60 + "1", "more than 50 levels deep"),
        ("=1/0", "division by zero"),
        ("=10.0**400", "the result is too large"),
        ("=exp(1000)", "non-finite value inf"),
        ("=(-8)**0.5", "is a complex number"),
    ],
    ids=lambda v: v[:20],
)
def test_costly_expressions_are_refused_in_one_line(expression: str, message: str) -> None:
    base = {
        "system": {"joints": ["shoulder", "elbow"]},
        "big": [0.5] * 30_000,
        "column": [[1.0]] * 10,
    }
    with pytest.raises(ScenarioError) as info:  # refused before it is computed
        evaluate_template(expression, {}, base, Path("s.yaml"), "derived.k")
    text = str(info.value)
    assert text.startswith("s.yaml: derived.k: cannot evaluate '") and message in text, text
    assert "\n" not in text and len(text) < 500


def test_bounded_expressions_still_evaluate() -> None:
    base = {"barrier": {"eps": 0.05}}
    cases = {
        "=2**10": 1024,
        "=10**300 > 1": True,
        "='ab' * 3": "ababab",
        "=round(1.23456, 2)": 1.23,
        "=base('barrier.eps') * 2": 0.1,
        "=[1, 2] * 2": [2.0, 4.0],
    }
    for expression, value in cases.items():
        assert evaluate_template(expression, {}, base, Path("s.yaml"), "k") == value, expression


def _model(tmp_path: Path, extra: str) -> Path:
    xml = tmp_path / "arm.xml"
    xml.write_text(ARM_XML.read_text().replace("<worldbody>", extra + "<worldbody>", 1))
    return xml


def test_mjcf_files_that_are_no_regular_files_are_found_before_mujoco(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    os.mkfifo(tmp_path / "sub" / "m.stl")
    (tmp_path / "tex.png").symlink_to("/dev/zero")
    (tmp_path / "inc.xml").write_text(
        '<mujoco><asset><texture name="t" type="2d" file="tex.png"/></asset></mujoco>'
    )
    mesh = '<compiler meshdir="sub"/><asset><mesh name="m" file="m.stl"/></asset>'
    why = unreadable_model_file(_model(tmp_path, mesh))
    assert why == (
        f'arm.xml <mesh file="m.stl">: is a FIFO (named pipe), not a regular file: '
        f"{tmp_path / 'sub' / 'm.stl'}"
    )
    why = unreadable_model_file(_model(tmp_path, '<include file="inc.xml"/>'))
    assert why is not None and 'inc.xml <texture file="tex.png">' in why
    assert "character device (via a link to /dev/zero)" in why
    (tmp_path / "dir.stl").mkdir()
    why = unreadable_model_file(_model(tmp_path, '<asset><mesh name="m" file="dir.stl"/></asset>'))
    assert why is not None and "is a directory" in why
    # a missing mesh, and a model without files, are for MuJoCo to judge
    assert unreadable_model_file(_model(tmp_path, '<asset><mesh file="none.stl"/></asset>')) is None
    assert unreadable_model_file(ARM_XML) is None


def test_model_path_kinds_are_named(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "fifo.xml")
    cases = {
        "/dev/zero": "system.model: is a character device, not a regular file: /dev/zero",
        str(tmp_path): f"system.model: is a directory, not a regular file: {tmp_path}",
        str(tmp_path / "fifo.xml"): "system.model: is a FIFO (named pipe), not a regular file",
        str(tmp_path / "none.xml"): "system.model: file not found",
    }
    for value, message in cases.items():
        with pytest.raises(ScenarioError) as info:
            load_scenario(ARM, [f"system.model={value}"])
        assert str(info.value).startswith(f"{ARM}: {message}"), str(info.value)


# --- 3. the singular-map cache --------------------------------------------------------------
GRID = MapGrid(workspace_radius=0.0175, nx=11, ny=11, ntheta=6)
MAP_ARGS = dict(needle_moment=0.0383, c_t=0.151, c_r=7.0e-7, grid=GRID, threshold=1e-3)


def _build(cache_dir: Path, warnings: list[str]) -> SingularMap:
    return build_singular_map(
        CoilArray.planar_ring(), **MAP_ARGS, cache_dir=cache_dir, warn=warnings.append
    )


def _corrupt(path: Path, how: str, good: SingularMap) -> None:
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "bit_flip":
        at = data.index(b"points.npy") + 200
        path.write_bytes(data[:at] + bytes([data[at] ^ 0xFF]) + data[at + 1 :])
    elif how == "wrong_keys":
        np.savez(path, points=np.zeros((2, 3)))
    elif how == "wrong_shape":
        arrays = good.arrays() | {"points": np.zeros((len(good.sigma), 2))}
        np.savez(path, checksum=np.array(sm._checksum(arrays)), **arrays)
    elif how == "tampered":  # consistent shapes, but not what the checksum covers
        arrays = good.arrays() | {"sigma": good.sigma * 2.0}
        np.savez(path, checksum=np.array(sm._checksum(good.arrays())), **arrays)
    elif how == "compressed":
        np.savez_compressed(path, **good.arrays())
    elif how == "fifo":
        path.unlink()
        os.mkfifo(path)
    elif how == "link_to_device":
        path.unlink()
        path.symlink_to("/dev/zero")


@pytest.mark.parametrize(
    ("how", "why"),
    [
        ("truncated", "not a complete .npz file"),
        ("empty", "not a complete .npz file"),
        ("bit_flip", "not a complete .npz file (Bad CRC-32"),
        ("wrong_keys", "has no 'sigma'"),
        ("wrong_shape", "do not match"),
        ("tampered", "fails its integrity check"),
        ("compressed", "has compressed members"),
        ("fifo", "is a FIFO (named pipe), not a regular file"),
        ("link_to_device", "is a character device, not a regular file"),
    ],
)
def test_bad_cache_entry_is_rebuilt_with_one_warning(tmp_path: Path, how: str, why: str) -> None:
    warnings: list[str] = []
    good = _build(tmp_path, warnings)
    assert warnings == []
    (entry,) = tmp_path.glob("singular_map-*.npz")
    _corrupt(entry, how, good)
    again = _build(tmp_path, warnings)
    assert len(warnings) == 1 and warnings[0].startswith(f"{entry}: ") and why in warnings[0]
    assert warnings[0].endswith("; rebuilt"), warnings[0]
    # rebuilt: computed again, so equal to rounding (points in m)
    np.testing.assert_allclose(again.points, good.points, rtol=0, atol=1e-12)
    assert SingularMap.load(entry).key == good.key  # healed: read without a warning next time
    _build(tmp_path, warnings)
    assert len(warnings) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == [entry.name]  # no temp files left


def test_unwritable_cache_still_gives_the_map(tmp_path: Path) -> None:
    warnings: list[str] = []
    good = build_singular_map(CoilArray.planar_ring(), **MAP_ARGS)
    key = sm.map_cache_key(CoilArray.planar_ring(), **MAP_ARGS)
    (tmp_path / f"singular_map-{key[:16]}.npz").mkdir()  # in the way of the entry
    smap = _build(tmp_path, warnings)
    np.testing.assert_allclose(smap.points, good.points, rtol=0, atol=1e-12)  # computed again
    assert [w.split(": ", 1)[1] for w in warnings] == [
        "is a directory, not a regular file; rebuilt",
        "cannot write (Is a directory); the map is not cached",
    ]


def _fill_at_once(cache_dir: str, barrier, results) -> None:
    """Compute the map, wait for the other process to have computed it too, then write."""
    real = sm.compute_sigma_min

    def computed_then_wait(*args, **kwargs):
        out = real(*args, **kwargs)
        barrier.wait(timeout=60)
        return out

    sm.compute_sigma_min = computed_then_wait
    warnings: list[str] = []
    smap = _build(Path(cache_dir), warnings)
    results.put((smap.key, len(smap.points), warnings))


def test_two_processes_filling_one_entry_both_succeed(tmp_path: Path) -> None:
    ctx = multiprocessing.get_context("fork")
    barrier, results = ctx.Barrier(2), ctx.Queue()
    procs = [
        ctx.Process(target=_fill_at_once, args=(str(tmp_path), barrier, results)) for _ in range(2)
    ]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=120)
    assert [p.exitcode for p in procs] == [0, 0]
    got = [results.get(timeout=5) for _ in procs]
    good = build_singular_map(CoilArray.planar_ring(), **MAP_ARGS)
    assert got == [(good.key, len(good.points), [])] * 2
    (entry,) = tmp_path.iterdir()  # one entry, no temp file left behind
    assert SingularMap.load(entry).key == good.key


def _needle_run(out: Path) -> tuple[int, str, dict[str, np.ndarray]]:
    args = ["run", str(NEEDLE), "--no-video", "--out", str(out),
            "--set", "simulation.duration=1.5", "--set", "barrier.map.nx=31",
            "--set", "barrier.map.ny=31", "--set", "barrier.map.ntheta=30"]  # fmt: skip
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        rc = main(args)
    with np.load(out / "needle_suture" / "rollout.npz") as data:
        return rc, err.getvalue(), {k: data[k] for k in data.files}


@pytest.mark.slow
def test_needle_run_over_a_truncated_cache_entry_is_the_same_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cache = tmp_path / "cache"
    monkeypatch.setenv("MJCBF_CACHE_DIR", str(cache))
    rc, err, clean = _needle_run(tmp_path / "clean")
    assert rc == 0 and "warning" not in err
    (entry,) = cache.glob("singular_map-*.npz")
    entry.write_bytes(entry.read_bytes()[:1000])  # as a killed writer or a full disk leaves it
    rc, err, healed = _needle_run(tmp_path / "healed")
    assert rc == 0
    warnings = [line for line in err.splitlines() if "warning" in line]
    assert warnings == [f"mjcbf: warning: {entry}: not a complete .npz file (File is not a zip "
                        "file); rebuilt"]  # fmt: skip
    assert sorted(healed) == sorted(clean)
    for key in sorted(set(clean) - {"filter_time_us"}):  # all but the wall-clock timings
        a, b = healed[key], clean[key]
        if np.issubdtype(b.dtype, np.floating):  # the same run to rounding, not to the bit
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=key)
        else:
            np.testing.assert_array_equal(a, b, err_msg=key)
    assert SingularMap.load(entry).key  # rewritten whole


# --- 4. numpy warnings --------------------------------------------------------------------------
def test_overflowing_gain_stops_the_run_in_its_own_line_without_warnings(tmp_path: Path) -> None:
    """controller.kp 1e308: the run's one-line stop and exit 1; no numpy RuntimeWarning (the
    issue saw them printed with source paths) and the recorded, finite inputs in the summary."""
    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(
                ["run", str(ARM), "--no-video", "--out", str(tmp_path),
                 "--set", "controller.kp=1.0e308", "--set", "simulation.duration=0.5"]
            )  # fmt: skip
    assert [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)] == []
    assert rc == EXIT_INTERNAL
    # The step it stops at depends on the first filtered inputs (~1e304, the QP's projection of
    # a ~1e307 nominal input), i.e. on the solver's last digits at that scale: not asserted.
    assert re.fullmatch(
        r"mjcbf: run stopped early: non-finite nominal input at t = \d\.\d{4} s\n", err.getvalue()
    ), err.getvalue()
    [line] = [s for s in out.getvalue().splitlines() if "max |u| [" in s]
    assert "inf" not in line and "nan" not in line, line  # not [inf, inf] from rounding 1e308
    m = json.loads((tmp_path / "two_link_singularity" / "metrics.json").read_text())
    assert all(math.isfinite(v) for v in m["max_abs_u"]), m["max_abs_u"]
    assert (tmp_path / "two_link_singularity" / "metrics.json").exists()


def test_numbers_that_hung_the_solver_are_refused_or_reported() -> None:
    """filter.regularization 1e300 and filter.weight 1e308 once hung ProxSuite (never returned)."""
    from mjcbf.app.runner import simulate_scenario

    with pytest.raises(ScenarioError, match=r"regularization: must be <= 1e\+06, got 1e\+300$"):
        load_scenario(ARM, ["filter.regularization=1.0e300"])
    scn = load_scenario(ARM, ["filter.weight=1.0e308", "simulation.duration=0.05"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        _, metrics, _ = simulate_scenario(scn, cbf=True)
    assert metrics["stop_reason"].startswith(
        "QP failed at t = 0.0000 s: CBF-QP not solved (status non_finite_cost)"
    )


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("system.needle.moment=1.0e308", "system: the rig's numbers overflow the magnetic model"),
        ("system.workspace_radius=1.0e308", "system: the rig's numbers overflow"),
        ("system.drag.rotational=5.0e-324", "system: the rig's numbers overflow"),
        ("system.coils.moment_per_amp=1.0e308", "system: the rig's numbers overflow"),
        ("system.coils.radius=1.0e308", "system.coils.radius: 1e+308 m overflows the coil"),
    ],
)
def test_needle_rig_numbers_beyond_the_float_range_are_refused(override: str, message: str) -> None:
    """These printed numpy warnings over a map of inf and NaN (or an SVD that did not converge)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(ScenarioError) as info:
            load_scenario(NEEDLE, [override])
    assert str(info.value).startswith(f"{NEEDLE}: {message}"), str(info.value)

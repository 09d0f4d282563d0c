"""The corpus of malformed scenarios under tests/bad_scenarios/: each one is refused before the
first step with exit code 2, one exact line on stderr, no traceback and nothing written.

Each file starts with a description line and ``# expect: MESSAGE``: the exact stderr line after
``mjcbf: error: ``, where ``{file}`` stands for the scenario's path and ``{root}`` for the
repository root.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest

from mjcbf.app.cli import EXIT_USAGE, main

ROOT = Path(__file__).resolve().parents[1]
CORPUS = sorted((ROOT / "tests" / "bad_scenarios").glob("*.yaml"))


def _expected(path: Path) -> str:
    for line in path.read_bytes().decode("ascii", "replace").splitlines():
        if line.startswith("# expect: "):
            message = line.removeprefix("# expect: ")
            return message.replace("{file}", str(path)).replace("{root}", str(ROOT))
    raise AssertionError(f"{path.name} has no '# expect: ' line")


def test_corpus_is_large_enough() -> None:
    assert len(CORPUS) >= 15
    systems = {p.name.startswith("needle_") for p in CORPUS}
    assert systems == {True, False}  # both case studies are covered


@pytest.mark.parametrize("path", CORPUS, ids=lambda p: p.stem)
def test_bad_scenario_is_a_user_error(path: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # a tag that ran a command would leave its file here
    out_dir = tmp_path / "out"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        rc = main(["run", str(path), "--no-video", "--out", str(out_dir)])
    err = stderr.getvalue()
    assert rc == EXIT_USAGE, err
    assert "Traceback" not in err and "internal error" not in err
    assert err.endswith("\n") and err.count("\n") == 1, err  # exactly one line
    assert err == f"mjcbf: error: {_expected(path)}\n"
    assert stdout.getvalue() == ""
    assert not out_dir.exists()  # refused before the first step: nothing written
    assert list(tmp_path.iterdir()) == []  # nor anywhere else (e.g. by a YAML tag)


def test_debug_flag_shows_the_traceback(tmp_path: Path) -> None:
    path = ROOT / "tests" / "bad_scenarios" / "unknown_nested_key.yaml"
    from mjcbf.scenario.schema import ScenarioError

    with pytest.raises(ScenarioError, match="barrier.gama"):
        main(["--debug", "run", str(path), "--no-video", "--out", str(tmp_path / "out")])

"""The docs gallery: the committed pictures and the command that regenerates them."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mjcbf.app import gallery

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _linked(page: Path) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)]+)\)", page.read_text())


def test_committed_gallery_is_small_and_complete() -> None:
    pictures = sorted(p.name for p in (DOCS / "gallery").iterdir())
    assert all(p.endswith((".png", ".jpg")) for p in pictures)
    assert sorted(Path(link).name for link in _linked(DOCS / "gallery.md")) == pictures
    for name in pictures:
        assert (DOCS / "gallery" / name).stat().st_size < gallery.MAX_BYTES, name
    # one still per shipped scenario, one picture per figure type
    scenarios = sorted(p.stem for p in (ROOT / "scenarios").glob("*.yaml"))
    assert sorted(n.removesuffix("-video.jpg") for n in pictures if n.endswith(".jpg")) == (
        scenarios
    )
    figures = {f"{'two_link_random' if f.command == 'sweep' else f.scenario}-{f.file}"
               for f in gallery.FIGURES}  # fmt: skip
    assert figures <= set(pictures)


@pytest.mark.slow
def test_gallery_command_on_one_scenario(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # the shipped scenarios and sweep, not the folder's
    out = tmp_path / "gallery"
    rc = gallery.main([str(out), "--only", "two_link_singularity", "--sweep-samples", "3"])
    assert rc == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gallery", "gallery.md"]  # no runs
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "two_link_random-min_barrier.png",
        "two_link_random-spike_ratio.png",
        "two_link_random-task_error.png",
        "two_link_singularity-joints.png",
        "two_link_singularity-task_path.png",
        "two_link_singularity-video.jpg",
    ]
    for name in names:
        path = out / name
        assert 1000 < path.stat().st_size < gallery.MAX_BYTES, name
        with Image.open(path) as im:
            if name.endswith(".png"):
                assert im.mode == "P"  # quantized to a palette
            else:  # a frame of the side-by-side video (two 640 x 480 panels), not a blank one
                assert im.format == "JPEG" and im.size == (1280, 480)
                assert np.asarray(im).std() > 5
    page = tmp_path / "gallery.md"
    assert [Path(link).name for link in _linked(page)][0] == "two_link_singularity-video.jpg"
    assert sorted(Path(link).name for link in _linked(page)) == names
    assert all(link.startswith("gallery/") for link in _linked(page))
    assert f"python -m mjcbf.app.gallery {out.as_posix()}" in page.read_text()

"""The MJCF model a scenario names (a path, or ``menagerie:<robot>/<file>.xml``), loaded with
user errors that say what is wrong.

Before MuJoCo opens anything, every file the model names (``<include>``, meshes, height
fields, skins, textures, ``<model>``; the includes followed, at most :data:`MAX_MJCF_FILES`
files) is checked to be a regular file wherever MuJoCo may look for it (the compiler's
``meshdir``, ``texturedir``, ``assetdir``, the model's folder, the including file's folder):
MuJoCo would block forever on a FIFO and read ``/dev/zero`` without end. A missing file is left
to MuJoCo's own message.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco

from mjcbf.exceptions import ScenarioError
from mjcbf.storage.files import not_regular
from mjcbf.systems.menagerie import MenagerieUnavailable, is_menagerie, menagerie_path

if TYPE_CHECKING:
    from mjcbf.scenario.model import Scenario
    from mjcbf.scenario.schema import Section


def model_path(sec: Section, name: str, base: Path) -> Path:
    """The file of ``sec[name]``: a path relative to ``base`` (the scenario's folder), or a
    MuJoCo Menagerie model ``menagerie:<robot>/<file>.xml`` (see mjcbf.systems.menagerie)."""
    value = sec.raw(name)
    if isinstance(value, str) and is_menagerie(value):
        try:
            return menagerie_path(value)
        except MenagerieUnavailable as exc:
            sec.fail(name, str(exc))
    path: Path = sec.path_to(name, base)
    return path


def load_mjcf(path: Path, file: Path | str, key: str) -> mujoco.MjModel:
    """A fresh MjModel of ``path``; a model MuJoCo refuses is a ScenarioError naming ``file``
    (the scenario) and ``key``, with MuJoCo's message on one line (its element and line kept,
    see mujoco_error_text); so is a file the model names that is not a regular file (see
    unreadable_model_file)."""
    refused = unreadable_model_file(path)
    if refused is not None:
        raise ScenarioError(f"{file}: {key}: {path}: {refused}")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ScenarioError(f"{file}: {key}: {path}: {mujoco_error_text(str(exc))}") from None


_TINYXML = re.compile(r"Error=(\w+) ErrorID=\d+ \(0x[0-9a-f]+\) Line number=(\d+)(?::\s*(.*))?$")


def mujoco_error_text(message: str) -> str:
    """MuJoCo's compiler error on one line: its first line, then where ("Element 'geom', line
    5") in parentheses. The XML parser's 'Error=XML_ERROR_... Line number=4: XMLElement
    name=geom' is said the same way."""
    lines = [line.strip() for line in message.strip().splitlines() if line.strip()]
    if not lines:
        return "cannot load"
    head, rest = lines[0], lines[1:]
    if head.startswith("XML parse error") and len(rest) == 1:
        found = _TINYXML.match(rest[0])
        if found:
            error, line, detail = found.groups()
            element = detail.removeprefix("XMLElement name=") if detail else ""
            where = f"Element '{element}', line {line}" if element else f"line {line}"
            return f"XML parse error: {error} ({where})"
    return f"{head} ({', '.join(rest)})" if rest else head


@functools.lru_cache(maxsize=8)
def _probe(path: str, mtime_ns: int, size: int, file: str, key: str) -> mujoco.MjModel:
    return load_mjcf(Path(path), file, key)


def probe_model(path: Path, file: Path | str, key: str = "system.model") -> mujoco.MjModel:
    """A model for reading names, ranges and keyframes while a scenario is parsed, loaded once
    per file version. Shared: never simulate, render or change it (build loads a fresh one)."""
    st = path.stat()
    return _probe(str(path), st.st_mtime_ns, st.st_size, str(file), key)


MAX_MJCF_FILES = 100
"""Most MJCF files (the model and its includes) scanned for the files they name."""

MAX_MODEL_FILE_BYTES = 64 << 20
"""Largest file a model names (the MJCF and its includes, meshes, textures, height fields):
64 MiB (Menagerie's largest meshes are a few MiB; a 129 MB OBJ took MuJoCo 97 s and 2.9 GB)."""

MAX_MODEL_BYTES = 256 << 20
"""Largest total of the files a model names: 256 MiB."""

# Elements whose file attributes MuJoCo resolves against a compiler directory.
_DIR_OF_TAG = {"mesh": "meshdir", "hfield": "meshdir", "skin": "meshdir", "texture": "texturedir"}


def load_model(scn: Scenario, path: Path, key: str = "system.model") -> mujoco.MjModel:
    """A fresh MjModel of ``path`` (named by the scenario's ``key``), and the scenario's video
    camera checked to exist in it: a copy of the model compiled when the scenario was read (a
    copy costs a fraction of compiling the XML again, e.g. 4 of 30 ms for the UR5e)."""
    model = copy.copy(probe_model(path, scn.file, key))
    camera = scn.video.camera
    if camera is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ScenarioError(
            f"{scn.file}: video.camera: camera '{camera}' does not exist in {path.name}; "
            f"available cameras: {names}"
        )
    return model


@dataclass
class _Reference:
    """A file attribute of an MJCF element: ``<tag attr="value">`` in ``xml``."""

    xml: Path
    tag: str
    attr: str
    value: str

    def __str__(self) -> str:
        return f'{self.xml.name} <{self.tag} {self.attr}="{self.value[:80]}">'


@dataclass
class _Compiler:
    """What ``<compiler>`` says about where files are (directories relative to the main
    file's folder; ``strippath``: only the names' last parts count)."""

    dirs: dict[str, list[Path]]
    strippath: bool = False


def unreadable_model_file(path: Path) -> str | None:
    """The first file the MJCF ``path`` names (through its includes) that exists where MuJoCo
    may look but is not a regular file, as 'FILE <tag attr="v">: why: where'; None if there is
    none. A file the XML parser cannot read is left to MuJoCo (it reports its own error)."""
    why = not_regular(path)
    if why is not None and why != "file not found":
        return why
    sizes: dict[Path, int] = {}  # every existing file the model names, by its real path
    if why is None and (too_large := _over_cap(path, sizes)) is not None:
        return too_large
    compiler = _Compiler({"meshdir": [], "texturedir": [], "assetdir": []})
    refs: list[_Reference] = []
    todo, seen = [path], set[Path]()
    while todo and len(seen) < MAX_MJCF_FILES:
        xml = todo.pop()
        if xml.resolve() in seen:
            continue
        seen.add(xml.resolve())
        if (too_large := _over_cap(xml, sizes)) is not None:  # before parsing it
            return f"{xml}: {too_large}"
        found = _file_references(xml, compiler)
        refs += found
        for ref in found:  # includes are scanned too (each is checked below with the rest)
            if ref.tag == "include":
                todo += [p for p in _candidates(ref, path.parent, compiler) if p.is_file()]
    for ref in refs:
        for where in _candidates(ref, path.parent, compiler):
            why = not_regular(where)
            if why is not None and why != "file not found":
                return f"{ref}: {why}: {where}"
            if why is None and (too_large := _over_cap(where, sizes)) is not None:
                return f"{ref}: {too_large}: {where}"
    return None


def _over_cap(path: Path, sizes: dict[Path, int]) -> str | None:
    """Why the regular file ``path`` is too large, alone (:data:`MAX_MODEL_FILE_BYTES`) or
    with the files already in ``sizes`` (:data:`MAX_MODEL_BYTES`); None, and it is added."""
    try:
        real, size = path.resolve(), path.stat().st_size
    except (OSError, RuntimeError):
        return None  # MuJoCo says what it cannot open
    if real in sizes:
        return None
    if size > MAX_MODEL_FILE_BYTES:
        return (
            f"file too large ({size:,} bytes); mjcbf reads model files of at most "
            f"{MAX_MODEL_FILE_BYTES >> 20} MiB each"
        )
    sizes[real] = size
    total = sum(sizes.values())
    if total > MAX_MODEL_BYTES:
        return (
            f"the model's files total {total:,} bytes with this one; at most "
            f"{MAX_MODEL_BYTES >> 20} MiB in all"
        )
    return None


def model_files(path: Path) -> list[Path]:
    """Every existing regular file the MJCF ``path`` reads: itself, its includes, meshes,
    textures, height fields and skins (where MuJoCo may look for each), sorted, resolved."""
    compiler = _Compiler({"meshdir": [], "texturedir": [], "assetdir": []})
    files: set[Path] = set()
    todo, seen = [path], set[Path]()
    refs: list[_Reference] = []
    while todo and len(seen) < MAX_MJCF_FILES:
        xml = todo.pop()
        if xml.resolve() in seen or not_regular(xml) is not None:
            continue
        seen.add(xml.resolve())
        found = _file_references(xml, compiler)
        refs += found
        todo += [
            p
            for ref in found
            if ref.tag == "include"
            for p in _candidates(ref, path.parent, compiler)
        ]
    files |= seen
    for ref in refs:
        files |= {
            p.resolve() for p in _candidates(ref, path.parent, compiler) if not_regular(p) is None
        }
    return sorted(files)


def model_digest(path: Path) -> str:
    """SHA-256 of the names and bytes of :func:`model_files` of ``path`` (the model as MuJoCo
    reads it: editing a link length or a mesh changes it); cached per file version."""
    h = hashlib.sha256()
    for f in model_files(path):
        st = f.stat()
        h.update(f"{f}:{_file_digest(str(f), st.st_mtime_ns, st.st_size)}\n".encode())
    return h.hexdigest()


@functools.lru_cache(maxsize=256)
def _file_digest(path: str, mtime_ns: int, size: int) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:  # a regular file of at most MAX_MODEL_FILE_BYTES (scanned)
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _file_references(xml: Path, compiler: _Compiler) -> list[_Reference]:
    """The file attributes of ``xml``; its ``<compiler>`` settings go into ``compiler``."""
    refs: list[_Reference] = []
    try:
        for event, elem in ET.iterparse(xml, events=("start", "end")):
            if event == "end":
                elem.clear()  # bounded memory for a large model
                continue
            tag = str(elem.tag)
            for attr, value in elem.attrib.items():
                if tag == "compiler" and attr in compiler.dirs:
                    compiler.dirs[attr].append(Path(value))
                elif tag == "compiler" and attr == "strippath":
                    compiler.strippath = value.strip().lower() == "true"
                elif attr.startswith("file") and value.strip():
                    refs.append(_Reference(xml, tag, attr, value.strip()))
    except (ET.ParseError, OSError, ValueError):
        pass  # MuJoCo's parser says what is wrong
    return refs


def _candidates(ref: _Reference, main_dir: Path, compiler: _Compiler) -> list[Path]:
    """Every path MuJoCo may open for ``ref`` (over-approximated: all are checked)."""
    name = Path(Path(ref.value).name if compiler.strippath else ref.value)
    if name.is_absolute():
        return [name]
    bases = [main_dir, ref.xml.parent]
    kind = _DIR_OF_TAG.get(ref.tag)
    if kind is not None:
        bases += [main_dir / d for d in compiler.dirs[kind] + compiler.dirs["assetdir"]]
    out: list[Path] = []
    for base in bases:
        if base / name not in out:
            out.append(base / name)
    return out

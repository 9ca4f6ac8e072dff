"""Every fenced block of README.md, CONTRIBUTING.md and docs/*.md is run or skipped for a
stated reason, so that a doc that disagrees with the code fails here.

A block says what to do with an HTML comment on the line just before its fence:

- ``<!-- docs-test: run -->``: run it. ``bash``/``sh`` blocks run in ``bash -e`` (a failing
  line fails the block), ``python`` blocks as a script, ``toml`` blocks are loaded as a run
  config (``lettuce-agent run --config``), ``json`` blocks parsed. Lines that contain a text
  can be left out, for a reason: ``<!-- docs-test: run; except "--ray" (starts a Ray
  cluster) -->`` (any number of ``except "TEXT" (REASON)`` clauses).
- ``<!-- docs-test: skip (REASON) -->``: not run; the reason is required.

A ``text`` block (an error message, a folder tree) holds no command and needs no comment; any
other block without one fails the test, so new docs cannot dodge it.

The blocks of one file run in order in one fresh folder (a later block may use what an earlier
one wrote) holding a copy of the repository's ``assets/``, with a ``LETTUCE_MJ_CACHE`` of its
own, empty at the start (no file depends on another's having run). Long commands are
shortened by one rule, applied to the text before it runs (:func:`shortened`):

- ``--iterations N`` and ``iterations = N`` above 20 become 20;
- ``--epochs N`` and ``cae.epochs=N`` above 1 become 1;
- grid spacings below 50 mm (``--spacing N``, ``Grid(N)``, ``Grid(spacing_mm=N)``) become
  50 mm, and a ``scan run`` without ``--spacing`` gets ``--spacing 50``: a 16 x 16 grid of
  the bed, whose points include every multiple of 50 mm that the docs select.

Whatever needs minutes even so (paper-density runs, sweeps, the demo) is skipped with its reason.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted((ROOT / "docs").glob("*.md"))]
MARKER = re.compile(r"^<!-- docs-test: (?P<verb>run|skip)(?P<rest>.*?)\s*-->$")
EXCEPT = re.compile(r'\s*except "(?P<text>[^"]+)" \((?P<reason>[^)]+)\)')
FENCE = re.compile(r"^\s*```(?P<info>[\w+-]*)\s*$")  # indented too (inside a list item)
RUNNABLE = {"bash", "sh", "python", "toml", "json"}
MAX_ITERATIONS, MAX_EPOCHS, MIN_SPACING_MM = 20, 1, 50
BLOCK_TIMEOUT_S = 600  # generous: the 2-core machine is shared


@dataclass(frozen=True)
class Block:
    path: Path
    line: int  # of the opening fence, 1-based
    info: str
    text: str
    marker: str | None  # the comment line before the fence

    def where(self) -> str:
        shown = self.path.relative_to(ROOT) if self.path.is_relative_to(ROOT) else self.path
        return f"{shown}:{self.line}"


def fenced_blocks(path: Path) -> list[Block]:
    """The fenced blocks of a Markdown file, each with the comment line before it (if any)."""
    lines = path.read_text().splitlines()
    blocks, index = [], 0
    while index < len(lines):
        opening = FENCE.match(lines[index])
        if not opening:
            index += 1
            continue
        end = next(
            (k for k in range(index + 1, len(lines)) if lines[k].strip() == "```"),
            None,
        )
        assert end is not None, f"{path.relative_to(ROOT)}:{index + 1}: a fence that never closes"
        before = next((lines[k].strip() for k in range(index - 1, -1, -1) if lines[k].strip()), "")
        marker = before if before.startswith("<!-- docs-test") else None
        text = textwrap.dedent("\n".join(lines[index + 1 : end]) + "\n")
        blocks.append(Block(path, index + 1, opening["info"], text, marker))
        index = end + 1
    return blocks


def plan(block: Block) -> tuple[str, list[str]]:
    """``("run", texts of the lines to leave out)``, ``("skip", [reason])`` or ``("text", [])``;
    AssertionError naming the block when its marker is missing or malformed."""
    if block.marker is None:
        assert block.info == "text", (
            f"{block.where()}: a ```{block.info or ''} block with no docs-test comment before it: add "
            '<!-- docs-test: run --> or <!-- docs-test: skip (REASON) -->, or tag output "text"'
        )
        return "text", []
    found = MARKER.match(block.marker)
    assert found, f"{block.where()}: malformed marker {block.marker!r}"
    rest = found["rest"]
    if found["verb"] == "skip":
        reason = re.fullmatch(r" \((.+)\)", rest)
        assert reason, f"{block.where()}: a skip needs its reason: <!-- docs-test: skip (REASON) -->"
        return "skip", [reason[1]]
    assert block.info in RUNNABLE, f"{block.where()}: cannot run a ```{block.info} block"
    clauses = rest.removeprefix(";")
    excepted = [match["text"] for match in EXCEPT.finditer(clauses)]
    assert EXCEPT.sub("", clauses).strip() == "", f"{block.where()}: malformed marker {block.marker!r}"
    return "run", excepted


def _at_most(limit: int):
    return lambda match: f"{match[1]}{min(int(match[2]), limit)}"


def shortened(text: str) -> str:
    """The shortening rule of this module's docstring, applied to a block's text."""
    text = re.sub(r"(--iterations[ =])(\d+)", _at_most(MAX_ITERATIONS), text)
    text = re.sub(r"(^iterations = )(\d+)", _at_most(MAX_ITERATIONS), text, flags=re.M)
    text = re.sub(r"(--epochs[ =])(\d+)", _at_most(MAX_EPOCHS), text)
    text = re.sub(r"(cae\.epochs=)(\d+)", _at_most(MAX_EPOCHS), text)

    def coarser(match: re.Match) -> str:
        return f"{match[1]}{max(float(match[2]), MIN_SPACING_MM):g}"

    text = re.sub(r"(--spacing[ =])(\d+(?:\.\d+)?)", coarser, text)
    text = re.sub(r"(Grid\((?:spacing_mm=)?)(\d+(?:\.\d+)?)", coarser, text)
    lines = []
    for line in text.splitlines():
        if re.search(r"\bscan run\b", line) and "--spacing" not in line:
            line = re.sub(r"(\bscan run \S+)", rf"\1 --spacing {MIN_SPACING_MM}", line, count=1)
        lines.append(line)
    return "\n".join(lines) + "\n"


def _without(text: str, excepted: list[str]) -> str:
    """``text`` with continued lines joined, less the lines that hold any of ``excepted``."""
    joined = text.replace("\\\n", " ")
    return "\n".join(line for line in joined.splitlines() if not any(e in line for e in excepted)) + "\n"


def _environment(cache: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    env["LETTUCE_MJ_CACHE"] = str(cache)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def run_block(block: Block, text: str, folder: Path, env: dict[str, str]) -> None:
    """Run one block's (shortened) text in ``folder``; AssertionError naming the block."""
    if block.info == "json":
        json.loads(text)
        return
    if block.info == "toml":
        from agent.runs.config import load_config

        tomllib.loads(text)
        config = folder / f"block-{block.line}.toml"
        config.write_text(text)
        load_config(str(config))
        return
    script = folder / f"block-{block.line}.{'py' if block.info == 'python' else 'sh'}"
    script.write_text(text)
    command = [sys.executable, script.name] if block.info == "python" else ["bash", "-e", script.name]
    done = subprocess.run(
        command, cwd=folder, env=env, capture_output=True, text=True, timeout=BLOCK_TIMEOUT_S
    )
    assert done.returncode == 0, (
        f"{block.where()} (```{block.info}, shortened as tests/test_docs_blocks.py says) failed "
        f"with status {done.returncode}:\n{text}\n--- stdout\n{done.stdout[-3000:]}\n--- stderr\n"
        f"{done.stderr[-3000:]}"
    )


def test_every_block_is_run_or_skipped_for_a_reason():
    problems = []
    for path in DOCS:
        for block in fenced_blocks(path):
            try:
                plan(block)
            except AssertionError as error:
                problems.append(str(error))
    assert not problems, "\n".join(problems)


def test_a_block_without_a_marker_or_with_a_bare_skip_is_refused(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text(
        "```bash\nls\n```\n\n<!-- docs-test: skip -->\n```python\npass\n```\n\n```text\nout\n```\n\n"
        '<!-- docs-test: run; except "--ray" (a cluster) -->\n```bash\nls\n```\n\n'
        "- an item:\n\n  ```python\n  print()\n  ```\n"
    )
    unmarked, bare_skip, output, excepting, indented = fenced_blocks(doc)
    with pytest.raises(AssertionError, match="doc.md:1: a ```bash block with no docs-test comment"):
        plan(unmarked)
    with pytest.raises(AssertionError, match="doc.md:6: a skip needs its reason"):
        plan(bare_skip)
    assert plan(output) == ("text", [])
    assert plan(excepting) == ("run", ["--ray"])
    assert indented.text == "print()\n"
    with pytest.raises(AssertionError, match="doc.md:21: a ```python block with no docs-test comment"):
        plan(indented)


def test_the_shortening_rule():
    assert shortened("lettuce-agent run -o r --iterations 5000\n") == (
        "lettuce-agent run -o r --iterations 20\n"
    )
    assert shortened("lettuce-agent train-cae --epochs 50 --set cae.epochs=50\n") == (
        "lettuce-agent train-cae --epochs 1 --set cae.epochs=1\n"
    )
    assert shortened("lettuce-mj scan run bed.zarr   # every 5 mm\n") == (
        "lettuce-mj scan run bed.zarr --spacing 50   # every 5 mm\n"
    )
    assert shortened("lettuce-mj scan run s.zarr --spacing 10 -j 2\n") == (
        "lettuce-mj scan run s.zarr --spacing 50 -j 2\n"
    )
    assert shortened("scan(p, s, ScanConfig(grid=Grid(10.0)))\n") == "scan(p, s, ScanConfig(grid=Grid(50)))\n"
    assert shortened("iterations = 5000\nx = 3\n") == "iterations = 20\nx = 3\n"


@pytest.mark.parametrize("path", DOCS, ids=[str(p.relative_to(ROOT)) for p in DOCS])
def test_the_runnable_blocks_run(path, tmp_path_factory):
    folder = tmp_path_factory.mktemp(path.stem.lower())
    shutil.copytree(ROOT / "assets", folder / "assets")
    env = _environment(tmp_path_factory.mktemp(f"{path.stem.lower()}-cache"))
    for block in fenced_blocks(path):
        verb, excepted = plan(block)
        if verb == "run":
            run_block(block, shortened(_without(block.text, excepted)), folder, env)

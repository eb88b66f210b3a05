"""The README and every page of ``docs/`` run as written: every ``sh`` and ``python`` block,
from the repository root.

Each ``##`` section of a page is one test: its blocks run in document order in a fresh folder that
holds links to the repository's top-level entries (so ``examples/data/...`` resolves and
every output lands in the temporary folder), shell blocks with ``bash -e`` and the
project's ``.venv/bin`` first on ``PATH``, Python blocks in one namespace per section. A
line ``make test`` / ``make test-fast`` is checked with ``make -n`` (it is the suite this
test belongs to; CI runs it). Fences must say their language: ``sh`` and ``python`` run,
``text``, ``json``, ``toml``, ``c`` and ``console`` (output shown, not run) are read only.
"""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README] + sorted((ROOT / "docs").glob("*.md"))
RUN = {"sh", "python"}
READ_ONLY = {"text", "json", "toml", "c", "console"}
FENCE = re.compile(r"^```(\S*)\s*$")


def readme_blocks(text, name="README.md"):
    """``[(section, language, code, line)]`` of every fenced block, in order."""
    blocks, section, lang, buf, start = [], "", None, [], 0
    for i, line in enumerate(text.splitlines(), 1):
        if lang is None:
            if line.startswith("## "):
                section = line[3:].strip()
            m = FENCE.match(line.strip())
            if m:
                lang, buf, start = m.group(1), [], i
        elif line.strip() == "```":
            blocks.append((section, lang, "\n".join(buf) + "\n", start))
            lang = None
        else:
            buf.append(line)
    assert lang is None, f"{name}: the block opened on line {start} is never closed"
    return blocks


def _page_name(path):
    return str(path.relative_to(ROOT))


#: ``{page: blocks}`` of the README and the docs pages
BLOCKS = {_page_name(p): readme_blocks(p.read_text(encoding="utf-8"), _page_name(p))
          for p in PAGES}
#: ``(page, section)`` of every section with a runnable block
SECTIONS = list(dict.fromkeys((page, s) for page, blocks in BLOCKS.items()
                              for s, lang, _, _ in blocks if lang in RUN))


def test_readme_parser_finds_sections_and_languages():
    text = "## A\n```sh\necho 1\n```\n```text\nx\n```\n## B\n```python\nx = 1\n```\n"
    assert readme_blocks(text) == [("A", "sh", "echo 1\n", 2), ("A", "text", "x\n", 5),
                                   ("B", "python", "x = 1\n", 9)]
    with pytest.raises(AssertionError, match="line 1"):
        readme_blocks("```sh\necho\n")


def test_every_readme_block_says_its_language():
    bad = [(page, line, lang) for page, blocks in BLOCKS.items()
           for _, lang, _, line in blocks if lang not in RUN | READ_ONLY]
    assert not bad, f"blocks without a known language (page, line, tag): {bad}"
    assert any(page == "README.md" for page, _ in SECTIONS), "the README has no runnable block"


def test_readme_is_short_and_links_every_docs_page():
    text = README.read_text(encoding="utf-8")
    lines = text.splitlines()
    assert len(lines) <= 320, f"README.md has {len(lines)} lines; move detail to docs/"
    long = [i for i, line in enumerate(lines, 1) if len(line) > 100 and "](" not in line
            and not line.startswith("|")]
    assert not long, f"README.md lines over 100 characters: {long}"
    for page in PAGES[1:]:
        if page.name != "index.md":
            assert f"docs/{page.name}" in text, f"README.md does not link docs/{page.name}"


def test_docs_links_resolve():
    link = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
    missing = []
    for page in PAGES:
        for target in link.findall(page.read_text(encoding="utf-8")):
            if "://" in target:
                continue
            if not (page.parent / target).exists():
                missing.append((_page_name(page), target))
    assert not missing, f"links to files that do not exist (page, target): {missing}"


def _workdir(tmp_path):
    work = tmp_path / "repo"
    work.mkdir()
    for entry in ROOT.iterdir():
        if entry.name in {"out", ".git", ".pytest_cache"} or entry.name.startswith("rep"):
            continue
        (work / entry.name).symlink_to(entry)
    return work


def _shell(code, work, env):
    lines = []
    for line in code.splitlines():
        stripped = line.split("#", 1)[0].strip()
        if re.fullmatch(r"make (test|test-fast)", stripped):
            line = f"make -n {stripped.split()[1]} >/dev/null"
        lines.append(line)
    script = "set -euo pipefail\n" + "\n".join(lines) + "\n"
    proc = subprocess.run(["bash", "-c", script], cwd=work, env=env, capture_output=True,
                          text=True, timeout=900)
    return proc


@pytest.mark.slow
@pytest.mark.parametrize("page,section", SECTIONS, ids=[f"{p}::{s}" for p, s in SECTIONS])
def test_readme_section_runs_as_written(page, section, tmp_path, monkeypatch):
    work = _workdir(tmp_path)
    bindir = Path(sys.executable).parent
    env = dict(os.environ, PATH=f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}",
               MPLBACKEND="Agg")
    monkeypatch.chdir(work)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace = {"__name__": "__readme__"}
    for sec, lang, code, line in BLOCKS[page]:
        if sec != section or lang not in RUN:
            continue
        if lang == "sh":
            proc = _shell(code, work, env)
            assert proc.returncode == 0, (
                f"{page} line {line} ({section}) failed with exit {proc.returncode}:\n"
                f"{code}\n--- stdout ---\n{proc.stdout[-3000:]}\n--- stderr ---\n"
                f"{proc.stderr[-3000:]}")
        else:
            try:
                exec(compile(code, f"{page}:{line}", "exec"), namespace)
            except Exception as e:  # noqa: BLE001 - report the block, then fail
                pytest.fail(f"{page} line {line} ({section}): {type(e).__name__}: {e}\n"
                            f"{code}")

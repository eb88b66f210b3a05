"""``make docs-figures``: the marked text blocks of the docs are what their commands print."""
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("docs_figures", ROOT / "docs" / "figures.py")
figures = importlib.util.module_from_spec(spec)
spec.loader.exec_module(figures)


def test_marked_block_is_replaced_by_the_output_and_the_rest_kept():
    page = ("# P\n\ntext before\n<!-- figure: bench A -->\n```text\nold table\nold\n```\n"
            "after\n```text\nunmarked\n```\n")
    new, done = figures.refresh(page, run=lambda c: f"table of {c}\nrow 1\n")
    assert done == ["bench A"]
    assert new == ("# P\n\ntext before\n<!-- figure: bench A -->\n```text\ntable of bench A\n"
                   "row 1\n```\nafter\n```text\nunmarked\n```\n")


def test_marker_without_a_text_block_is_an_error():
    with pytest.raises(ValueError, match="followed by a ```text block"):
        figures.refresh("<!-- figure: x -->\nno block\n", run=lambda c: "")
    with pytest.raises(ValueError, match="never closed"):
        figures.refresh("<!-- figure: x -->\n```text\nopen\n", run=lambda c: "")


def test_the_docs_markers_name_benchmarks_that_exist():
    for page in sorted((ROOT / "docs").glob("*.md")):
        for line in page.read_text(encoding="utf-8").splitlines():
            m = figures.MARKER.match(line)
            if m:
                script = m.group(1).split()[1]
                assert (ROOT / script).is_file(), f"{page.name}: {script} does not exist"


def test_a_failing_command_names_itself():
    with pytest.raises(RuntimeError, match="exit 3"):
        figures.run_command("python -c 'import sys; sys.exit(3)'")

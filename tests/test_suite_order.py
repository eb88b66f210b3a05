"""The suite's own bookkeeping: the measured slow tests (``slow_tests.txt``) and the order
the longest start in (``slowest.txt``, :func:`conftest.longest_first`)."""
from types import SimpleNamespace

import pytest
from conftest import known_seconds, longest_first, slow_ids
from update_slow_list import measured


def test_durations_keep_the_whole_test_id():
    """pytest's ``--durations`` lines name tests whose parameters hold spaces: the id is the
    rest of the line (cut at the first space, it named no test and the test was never
    marked slow)."""
    out = ("2.22s call     tests/t.py::test_cli[--margin nan]\n"
           "0.50s setup    tests/t.py::test_cli[--margin nan]\n"
           "1.00s call     tests/t.py::test_b  \n"
           "(3 durations < 0.005s hidden.)\n")
    assert measured(out) == {"tests/t.py::test_cli[--margin nan]": pytest.approx(2.72),
                             "tests/t.py::test_b": 1.0}


def test_lists_are_read_line_by_line(tmp_path):
    slow = tmp_path / "slow.txt"
    slow.write_text("# comment\ntests/t.py::test_a[x y]\n\n", encoding="utf-8")
    assert slow_ids(slow) == {"tests/t.py::test_a[x y]"}
    order = tmp_path / "slowest.txt"
    order.write_text("# comment\n12 tests/t.py::test_a[x y]\n3 tests/u.py::b\n",
                     encoding="utf-8")
    assert known_seconds(order) == {"tests/t.py::test_a[x y]": 12.0, "tests/u.py::b": 3.0}
    assert known_seconds(tmp_path / "absent.txt") == {}


def _item(nodeid, scope=None):
    defs = {} if scope is None else {"fx": [SimpleNamespace(scope=scope)]}
    return SimpleNamespace(nodeid=nodeid, _fixtureinfo=SimpleNamespace(name2fixturedefs=defs))


def test_longest_files_first_and_shared_fixtures_kept_together():
    items = [_item("a.py::t1"), _item("a.py::t2"),
             _item("b.py::t1", "module"), _item("b.py::t2"), _item("b.py::t3", "module"),
             _item("c.py::t1"), _item("c.py::t2"), _item("c.py::t3"),
             _item("d.py::t1")]
    seconds = {"b.py::t2": 40.0, "c.py::t3": 30.0, "c.py::t2": 20.0, "a.py::t2": 1.0}
    got = [i.nodeid for i in longest_first(items, seconds)]
    # c (50 s) before b (40 s) before a (1 s); d unknown, last. b's tests share a
    # module's fixture: in their order; c's share none: longest first
    assert got == ["c.py::t3", "c.py::t2", "c.py::t1", "b.py::t1", "b.py::t2", "b.py::t3",
                   "a.py::t2", "a.py::t1", "d.py::t1"]
    # nothing known: the collection's order
    assert longest_first(items, {}) == items

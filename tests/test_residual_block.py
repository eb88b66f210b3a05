"""The batch residual at the machine's limit: blocks of samples, threads, one check, fast step.

References: the per-sample step loop of the C driver (``fditk_residual_batch``, the path
``run`` took before the block code), the CasADi virtual machine, and the independent
Pinocchio loop of ``conftest.pin_reference_residual``.
"""
import ctypes
import logging
import shutil

import numpy as np
import pytest

import fditk
import fditk.residuals.momentum as momentum
from fditk.errors import ResidualInputError
from fditk.residuals.momentum import MomentumResidual

from conftest import pin_reference_residual, random_log

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def step_loop(gen, t, q, dq, tau, s0=None):
    """The C driver's online step in a loop (one sample at a time)."""
    dp = ctypes.POINTER(ctypes.c_double)
    r = np.full((len(t), gen.nv), np.nan)
    ptr = (lambda a: np.ascontiguousarray(a, dtype=float).ctypes.data_as(dp))
    code = gen._lib.fditk_residual_batch(ptr(t), ptr(q), ptr(dq), ptr(tau), len(t), ptr(gen.K),
                                         momentum._C_METHODS[gen.method],
                                         None if s0 is None else ptr(s0), ptr(r))
    assert code == 0
    return r


def assert_same(a, b, rel=1e-12):
    """Equal to rounding: ``max |a - b| <= rel * max |b|``."""
    scale = max(1.0, float(np.abs(b).max()))
    err = float(np.abs(a - b).max())
    assert err <= rel * scale, f"max |diff| = {err:.3g} > {rel:g} * {scale:.3g}"


SLOW = pytest.mark.slow


@pytest.mark.parametrize("name, method", [
    ("planar_2r", "trapezoid"), pytest.param("planar_2r", "euler", marks=SLOW),
    pytest.param("panda", "trapezoid", marks=SLOW), pytest.param("panda", "euler", marks=SLOW),
    pytest.param("ur5", "trapezoid", marks=SLOW), pytest.param("ur5", "euler", marks=SLOW)])
def test_blocks_and_threads_equal_the_step_loop_and_pinocchio(name, method):
    robot = fditk.load_robot(name)
    n = 2 * 16 * 64 + 37                 # two segments of whole blocks and a partial block
    t, q, dq, tau = random_log(robot, n=n, seed=7)
    K = np.linspace(20.0, 80.0, robot.nv)
    one = MomentumResidual(robot, K, method=method, backend="c", threads=1)
    two = MomentumResidual(robot, K, method=method, backend="c", threads=2)
    r1, r2 = one.run(t, q, dq, tau), two.run(t, q, dq, tau)
    ref = step_loop(one, t, q, dq, tau)
    assert np.abs(ref).max() > 0.1
    assert_same(r1, ref)
    assert_same(r2, ref)
    sl = slice(0, 400)                  # the independent reference (slow) on the start
    np.testing.assert_allclose(r1[sl], pin_reference_residual(robot, t[sl], q[sl], dq[sl],
                                                              tau[sl], K, method), atol=1e-9)


@pytest.mark.parametrize("gain", [0.5, 50.0])
def test_thread_segments_with_slow_decay_and_a_start_state(gain):
    """A small gain keeps a segment's start felt to its end (the correction carries over);
    three threads on two cores; a given s0."""
    robot = fditk.load_robot("ur5")
    n = 3 * 16 * 64 + 5
    t, q, dq, tau = random_log(robot, n=n, seed=8)
    s0 = np.linspace(-1.0, 1.0, robot.nv)
    gens = [MomentumResidual(robot, gain, backend="c", threads=k) for k in (1, 3)]
    ref = step_loop(gens[0], t, q, dq, tau, s0)
    for g in gens:
        assert_same(g.run(t, q, dq, tau, s0=s0), ref)
    vm = MomentumResidual(robot, gain, backend="casadi").run(t[:500], q[:500], dq[:500],
                                                            tau[:500], s0=s0)
    assert_same(ref[:500], vm, 1e-11)


def test_run_checks_once_in_c_and_copies_nothing(monkeypatch):
    """Float64 C-contiguous arrays go to C untouched (no Python check, no copy); other
    inputs are checked and converted once."""
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=300, seed=9)
    gen = MomentumResidual(robot, 30.0, backend="c")
    ref = gen.run(t, q, dq, tau)
    calls = []
    real = momentum.check_log
    monkeypatch.setattr(momentum, "check_log", lambda *a, **k: calls.append(1) or real(*a, **k))
    for x in (t, q, dq, tau):
        x.setflags(write=False)         # a copy would not matter; a write would raise
    np.testing.assert_array_equal(gen.run(t, q, dq, tau), ref)
    assert calls == []
    np.testing.assert_array_equal(gen.run(list(t), q.tolist(), np.asfortranarray(dq), tau), ref)
    assert calls == [1]


@pytest.mark.parametrize("threads", [1, 2])
def test_refusals_from_the_c_checks_name_the_sample(threads):
    robot = fditk.load_robot("planar_2r")
    n = 2 * 16 * 64 + 10
    t, q, dq, tau = random_log(robot, n=n, seed=10)
    gen = MomentumResidual(robot, 30.0, backend="c", threads=threads)
    bad = q.copy()
    bad[1500, 1] = np.nan
    with pytest.raises(ResidualInputError, match=r"q has a non-finite value at sample 1500, "
                                                 r"column 1 \(nan\)"):
        gen.run(t, bad, dq, tau)
    tb = t.copy()
    tb[1800] = tb[1799]
    with pytest.raises(ResidualInputError, match="sample 1800 .* does not follow sample 1799"):
        gen.run(tb, q, dq, tau)
    tg = t.copy()
    tg[2000:] += 0.1                      # K dt = 3 at one step
    with pytest.raises(ResidualInputError, match=r"t\[2000\] - t\[1999\].*largest usable"):
        gen.run(tg, q, dq, tau)
    huge = dq.copy()
    huge[1300, 0] = 1e200
    with pytest.raises(ResidualInputError, match=r"not finite from sample 1300 .*1e\+200"):
        gen.run(t, q, huge, tau)
    with pytest.raises(ResidualInputError, match="threads must be a positive integer"):
        MomentumResidual(robot, 30.0, threads=0)


@pytest.mark.slow
def test_portable_build_and_fast_flags_fallback(tmp_path, monkeypatch, caplog):
    """FDITK_SIMD=0 builds the portable library (another cache entry), a compiler that
    refuses the fast flags gives the portable one with a log note; same numbers."""
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=2500, seed=11)
    monkeypatch.setenv("FDITK_CACHE_DIR", str(tmp_path / "c"))
    fast = MomentumResidual(robot, 30.0, backend="c")
    monkeypatch.setenv("FDITK_SIMD", "0")
    portable = MomentumResidual(robot, 30.0, backend="c")
    assert portable.library != fast.library
    assert_same(portable.run(t, q, dq, tau), fast.run(t, q, dq, tau))
    monkeypatch.delenv("FDITK_SIMD")
    wrapper = tmp_path / "cc"
    wrapper.write_text("#!/bin/sh\nfor a in \"$@\"; do [ \"$a\" = -march=native ] && "
                       "{ echo 'no native' >&2; exit 1; }; done\nexec gcc \"$@\"\n")
    wrapper.chmod(0o755)
    monkeypatch.setenv("FDITK_CC", str(wrapper))
    monkeypatch.setenv("FDITK_CACHE_DIR", str(tmp_path / "d"))
    with caplog.at_level(logging.WARNING, logger="fditk"):
        g = MomentumResidual(robot, 30.0, backend="c")
    assert "portable library" in caplog.text and "no native" in caplog.text
    assert_same(g.run(t, q, dq, tau), fast.run(t, q, dq, tau))


def test_online_fast_step_takes_any_numbers_and_equals_run():
    robot = fditk.load_robot("ur5")
    t, q, dq, tau = random_log(robot, n=60, seed=12)
    gen = MomentumResidual(robot, 40.0, backend="c")
    online = gen.online()
    assert online._c is not None               # the C step through the extension
    r = gen.run(t, q, dq, tau)
    out = []
    for k in range(len(t)):
        kind = k % 4
        args = [(t[k], q[k], dq[k], tau[k]),
                (float(t[k]), list(q[k]), tuple(dq[k]), tau[k].tolist()),
                (np.float64(t[k]), np.repeat(q[k], 2)[::2], dq[k], tau[k]),   # strided
                (t[k], q[k:k + 1][0], np.asfortranarray(dq[k]), tau[k].copy())][kind]
        res = online.step(*args)
        assert res is online.r
        out.append(res.copy())
    np.testing.assert_allclose(np.array(out), r, atol=1e-9)
    online.reset(np.zeros(robot.nv))
    np.testing.assert_array_equal(online.state, np.zeros(robot.nv))
    online.step(t[0], q[0], dq[0], tau[0])
    ref = gen.run(t[:1], q[:1], dq[:1], tau[:1], s0=np.zeros(robot.nv))
    np.testing.assert_allclose(online.r, ref[0], atol=1e-12)
    del online                                 # frees the C state (no cycle keeps it)


def test_no_python_headers_keeps_the_buffer_step(monkeypatch):
    import sysconfig

    import fditk.codegen.build as build

    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=40, seed=13)
    gen = MomentumResidual(robot, 40.0, backend="c")
    monkeypatch.setattr(build, "_PYSTEP", {})
    monkeypatch.setattr(sysconfig, "get_paths", lambda: {"include": "/nonexistent"})
    online = gen.online()
    assert online._c is None
    out = np.array([online.step(t[k], q[k], dq[k], tau[k]).copy() for k in range(len(t))])
    np.testing.assert_allclose(out, gen.run(t, q, dq, tau), atol=1e-12)


_FORKED = {}


def _child_run():
    gen, t, q, dq, tau = _FORKED["args"]     # inherited through the fork
    return gen.run(t, q, dq, tau)


def test_threads_survive_a_fork():
    """Threads live only during a call: a forked worker runs threaded too (an OpenMP pool
    made before the fork would hang it)."""
    import multiprocessing as mp

    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, n=2 * 16 * 64 + 3, seed=14)
    gen = MomentumResidual(robot, 30.0, backend="c", threads=2)
    r = gen.run(t, q, dq, tau)
    _FORKED["args"] = (gen, t, q, dq, tau)
    try:
        with mp.get_context("fork").Pool(1) as pool:
            res = pool.apply_async(_child_run)
            np.testing.assert_array_equal(res.get(timeout=60), r)
    finally:
        _FORKED.clear()

"""The command line behaves like the tools a user knows (issue 33): ``--version``; ``-`` is
standard output for ``--json`` and ``--out``; lowercase long options, the old spellings
kept as hidden aliases that warn; help on every option and examples on every command;
``--columns`` renames a log's columns and ``--velocity-from-position`` derives dq."""
from __future__ import annotations

import argparse
import csv
import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fditk
from fditk.cli import build_parser, main
from fditk.cli.common import DEPRECATED
from fditk.io import ColumnMappingError, parse_columns, read_robot_log, velocity_from_position
from fditk.io.columns import SG_HALF_POWER

DATA = Path(__file__).resolve().parents[1] / "examples" / "data"
UR5 = DATA / "ur5_hidden_effects.csv"
TWO_R = DATA / "planar_2r_faults.csv"
RENAME = "time=t,position_*=q_*,velocity_*=dq_*,effort_*=tau_*"
SPELLING = re.compile(r"^--[a-z0-9]+(-[a-z0-9]+)*$")
JSON_LOAD = "import json,sys; d=json.load(sys.stdin); print(json.dumps(sorted(d)))"


def _parsers(p=None, path=("fditk",)):
    """Every (sub)command parser of ``fditk``, with its command words."""
    p = p or build_parser()
    yield path, p
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, child in a.choices.items():
                yield from _parsers(child, path + (name,))


def _options(p):
    return [a for a in p._actions
            if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))]


def _cli(*args, cwd=None, **kw):
    return subprocess.run([sys.executable, "-m", "fditk.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, **kw)


def _piped(args, reader=JSON_LOAD, cwd=None):
    """``fditk ARGS | python -c READER``: (fditk's process, the reader's process)."""
    first = subprocess.Popen([sys.executable, "-m", "fditk.cli", *map(str, args)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=cwd)
    second = subprocess.run([sys.executable, "-c", reader], stdin=first.stdout,
                            capture_output=True, text=True)
    first.stdout.close()
    err = first.stderr.read().decode()
    first.wait()
    first.stderr.close()
    first.err = err
    return first, second


# --- the argparse tree -------------------------------------------------------------------

def test_every_option_of_every_command_has_help():
    missing = [(" ".join(path), a.option_strings or a.dest) for path, p in _parsers()
               for a in _options(p) if not (a.help and a.help.strip())]
    assert not missing, f"options without help: {missing}"


def test_every_command_help_ends_with_examples():
    bad = []
    for path, p in _parsers():
        epilog = p.epilog or ""
        lines = [ln.strip() for ln in epilog.strip().splitlines()]
        examples = [ln for ln in lines if ln.startswith("fditk ")]
        if "example" not in epilog or not examples:
            bad.append(" ".join(path))
            continue
        if len(path) > 1 and not any(ln.startswith(" ".join(path)) for ln in examples):
            bad.append(" ".join(path) + " (no example of itself)")
        if p.formatter_class is argparse.HelpFormatter:
            bad.append(" ".join(path) + " (examples reflowed: RawDescriptionHelpFormatter)")
        text = p.format_help()
        if not text.rstrip().endswith(examples[-1]):
            bad.append(" ".join(path) + " (help does not end with the examples)")
    assert not bad, f"commands without examples: {bad}"


def test_long_options_are_lowercase_words_except_the_deprecated_aliases():
    seen_aliases = set()
    for path, p in _parsers():
        for a in _options(p):
            for flag in a.option_strings:
                if flag in ("-h", "--help"):
                    continue
                if flag in DEPRECATED:
                    # hidden, and the new spelling is there beside it
                    assert a.help == argparse.SUPPRESS, (path, flag)
                    assert DEPRECATED[flag] in p._option_string_actions or flag == "--fmi", \
                        (path, flag)
                    seen_aliases.add(flag)
                    continue
                assert SPELLING.match(flag), f"{' '.join(path)}: {flag} is not --lowercase-words"
    assert seen_aliases == set(DEPRECATED)          # every documented alias exists


def test_one_spelling_and_nargs_per_concept():
    by_dest = {}
    for path, p in _parsers():
        for a in _options(p):
            if a.help == argparse.SUPPRESS or not a.option_strings:
                continue
            by_dest.setdefault(a.dest, set()).add((tuple(a.option_strings), a.nargs,
                                                   tuple(a.choices or ())))
    for dest in ("nominal", "method", "columns", "velocity_from_position", "json", "robot",
                 "model", "report", "t_set", "t_reset", "topic", "force"):
        assert len(by_dest[dest]) == 1, (dest, by_dest[dest])
    assert by_dest["nominal"] == {(("--nominal",), "+", ())}
    assert by_dest["method"] == {(("--method",), None, ("trapezoid", "euler"))}


def test_force_help_names_every_output_of_its_command():
    for path, p in _parsers():
        flags = p._option_string_actions
        if "--force" not in flags:
            continue
        text = flags["--force"].help
        for out in ("--json", "--out", "--report", "--save-model"):
            if out in flags and flags[out].help != argparse.SUPPRESS:
                assert out in text, (path, out, text)


def test_log_arguments_say_every_format_and_every_robot_log_command_maps_columns():
    for cmd in (["residual"], ["diagnose"], ["detect"], ["convert"], ["fleet", "diagnose"],
                ["fleet", "detect"]):
        p = dict(_parsers())[("fditk", *cmd)]
        assert {"--columns", "--velocity-from-position"} <= set(p._option_string_actions), cmd
        for a in _options(p):
            assert "log CSV" not in (a.help or ""), (cmd, a.dest)
        pos = [a for a in _options(p) if not a.option_strings and a.dest in ("log", "logs")]
        assert "Parquet, Feather or ROS bag" in pos[0].help, cmd


# --- --version, old spellings -----------------------------------------------------------

def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"fditk {fditk.__version__}"


#: A command line of each deprecated alias, and the same with the new spelling.
OLD_NEW = [
    (["bank", "learn", "train", "-o", "b.npz"], ["bank", "learn", "train", "--out", "b.npz"]),
    (["bank", "learn", "train", "--out", "b.npz", "--a", "2.5"],
     ["bank", "learn", "train", "--out", "b.npz", "--observer-gain", "2.5"]),
    (["bank", "learn", "train", "--out", "b.npz", "--T", "0.5"],
     ["bank", "learn", "train", "--out", "b.npz", "--fi-window", "0.5"]),
    (["detect", "l.csv", "--robot", "ur5", "--q", "0.99"],
     ["detect", "l.csv", "--robot", "ur5", "--quantile", "0.99"]),
]


@pytest.mark.parametrize("old, new", OLD_NEW)
def test_old_spelling_parses_as_the_new_one_with_a_warning(old, new, capsys):
    a = build_parser().parse_args(old)
    err = capsys.readouterr().err
    b = build_parser().parse_args(new)
    assert capsys.readouterr().err == ""
    assert vars(a) == vars(b)
    flag = next(f for f in old if f in DEPRECATED)
    assert f"{flag} is deprecated" in err and DEPRECATED[flag] in err


def test_old_fmi_flag_still_sets_the_fmi_version(capsys):
    a = build_parser().parse_args(["fmu", "export", "planar_2r", "--out", "x.fmu", "--fmi", "2"])
    assert a.fmi == 2 and "--fmi is deprecated" in capsys.readouterr().err
    assert build_parser().parse_args(["fmu", "export", "planar_2r", "--out", "x.fmu"]).fmi is None


@pytest.mark.slow
def test_old_spelling_runs_a_command_with_a_warning(tmp_path):
    p = _cli("detect", TWO_R, "--robot", "planar_2r", "--nominal-until", "2", "--rule",
             "quantile", "--q", "0.99", "--no-auto", "--json", tmp_path / "old.json")
    assert p.returncode == 0, p.stderr
    assert "--q is deprecated" in p.stderr and "--quantile" in p.stderr
    assert json.loads((tmp_path / "old.json").read_text())["threshold_rule"]


# --- - is standard output ----------------------------------------------------------------

def test_residual_json_to_stdout_pipes_and_leaves_no_file(tmp_path):
    (tmp_path / "-").write_text("a file named -, which a run must neither need nor touch")
    first, second = _piped(["residual", UR5, "--robot", "ur5", "--json", "-"], cwd=tmp_path)
    assert first.returncode == 0 and second.returncode == 0, (first.err, second.stderr)
    assert "residual_rms" in json.loads(second.stdout)
    assert "RMS [N m]" in first.err                    # the human text went to stderr
    assert (tmp_path / "-").read_text().startswith("a file named -")
    assert sorted(f.name for f in tmp_path.iterdir()) == ["-"]


@pytest.mark.slow
def test_residual_out_to_stdout_pipes(tmp_path):
    reader = ("import csv,sys; rows=list(csv.reader(sys.stdin)); "
              "print(rows[0][0], len(rows) - 1)")
    first, second = _piped(["residual", UR5, "--robot", "ur5", "--out", "-"], reader,
                           cwd=tmp_path)
    assert first.returncode == 0 and second.returncode == 0, (first.err, second.stderr)
    n = sum(1 for _ in open(UR5)) - 1
    assert second.stdout.split() == ["t", str(n)]
    assert not any(tmp_path.iterdir())


def _main(capsys, *args):
    """``fditk ARGS`` in this process: (exit code, stdout, stderr)."""
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_stdout_output_is_the_file_output(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _main(capsys, "residual", UR5, "--robot", "ur5", "--out", "r.csv")[0] == 0
    code, out, err = _main(capsys, "residual", UR5, "--robot", "ur5", "--out", "-")
    assert code == 0 and out == (tmp_path / "r.csv").read_text()
    assert "RMS [N m]" in err and "RMS" not in out
    code, out, err = _main(capsys, "residual", UR5, "--robot", "ur5", "--json", "/dev/stdout")
    assert code == 0 and json.loads(out)["robot"] == "ur5"
    assert sorted(f.name for f in tmp_path.iterdir()) == ["r.csv"]


def test_two_outputs_cannot_share_stdout_and_a_folder_cannot_go_there(tmp_path, capsys,
                                                                      monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _main(capsys, "residual", UR5, "--robot", "ur5", "--json", "-", "--out",
                           "-")
    assert code == 2 and "--json and --out both name standard output" in err and out == ""
    code, out, err = _main(capsys, "residual", UR5, "--robot", "ur5", "--report", "-")
    assert code == 2 and "--report -: is a folder of files" in err
    code, out, err = _main(capsys, "codegen", "--robot", "planar_2r", "--out", "-")
    assert code == 2 and "--out -: is a folder of files" in err
    assert not any(tmp_path.iterdir())


def test_a_failed_command_prints_nothing_on_stdout(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _main(capsys, "residual", UR5, "--robot", "ur5", "--json", "-",
                           "--columns", "nosuch=t")
    assert code == 2 and out == "" and "no column matches 'nosuch'" in err


@pytest.mark.slow
def test_detect_json_to_stdout_pipes(tmp_path):
    first, second = _piped(["detect", TWO_R, "--robot", "planar_2r", "--nominal-until", "2",
                            "--json", "-"], cwd=tmp_path)
    assert first.returncode == 0 and second.returncode == 0, (first.err, second.stderr)
    assert "events" in json.loads(second.stdout)
    assert not (tmp_path / "-").exists()


@pytest.mark.slow
def test_diagnose_json_to_stdout_pipes(tmp_path):
    first, second = _piped(["diagnose", UR5, "--robot", "ur5", "--json", "-"], cwd=tmp_path)
    assert first.returncode == 0 and second.returncode == 0, (first.err, second.stderr)
    assert "effects" in json.loads(second.stdout)
    assert not (tmp_path / "-").exists()


# --- column mapping -----------------------------------------------------------------------

def _renamed_copy(src, dst, rename, drop=()):
    """``src`` with its header renamed (and columns dropped): written here, by csv alone."""
    with open(src, newline="") as fh:
        rows = list(csv.reader(fh))
    keep = [i for i, h in enumerate(rows[0]) if not any(h.startswith(d) for d in drop)]
    rows[0] = [rename(h) for h in rows[0]]
    with open(dst, "w", newline="") as fh:
        csv.writer(fh).writerows([[r[i] for i in keep] for r in rows])
    return dst


def _ros_names(h):
    if h == "t":
        return "time"
    for old, new in (("q_", "position_"), ("dq_", "velocity_"), ("tau_", "effort_")):
        if h.startswith(old):
            return new + h[len(old):]
    return h


def test_columns_give_the_same_residual_as_the_original_log(tmp_path, capsys):
    log = _renamed_copy(UR5, tmp_path / "ros.csv", _ros_names)
    (tmp_path / "map.toml").write_text('time = "t"\n"position_*" = "q_*"\n'
                                       '"velocity_*" = "dq_*"\n"effort_*" = "tau_*"\n')
    (tmp_path / "map.json").write_text(json.dumps({"columns": {
        "time": "t", "position_*": "q_*", "velocity_*": "dq_*", "effort_*": "tau_*"}}))
    code, _, err = _main(capsys, "residual", UR5, "--robot", "ur5", "--out", tmp_path / "ref.csv")
    assert code == 0, err
    for i, spec in enumerate([RENAME, tmp_path / "map.toml", tmp_path / "map.json"]):
        code, _, err = _main(capsys, "residual", log, "--robot", "ur5", "--columns", spec,
                             "--out", tmp_path / f"r{i}.csv")
        assert code == 0, err
        assert (tmp_path / f"r{i}.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()
    # without the mapping: an error that says how
    code, _, err = _main(capsys, "residual", log, "--robot", "ur5")
    assert code == 2 and "--columns" in err and "position_*=q_*" in err
    # a mapping that does not fit: named, with the fix
    code, _, err = _main(capsys, "residual", log, "--robot", "ur5", "--columns",
                         "time=t,position_*=q_*,velocity_*=q_*,effort_*=tau_*")
    assert code == 2 and "would both be named 'q_shoulder_pan_joint'" in err


def test_library_reads_a_renamed_log_like_the_original(tmp_path):
    log = _renamed_copy(UR5, tmp_path / "ros.csv", _ros_names)
    a, b = read_robot_log(UR5), read_robot_log(log, columns=RENAME)
    assert a.joints == b.joints
    for k in ("t", "q", "dq", "tau"):
        assert np.array_equal(getattr(a, k), getattr(b, k))


@pytest.mark.parametrize("spec, header, match", [
    ("tim=t", ["time", "q_a"], r"no column matches 'tim' \(rule tim=t\).*correct the source"),
    ("time=t", ["time", "t", "q_a"], r"columns 'time' and 't' would both be named 't'"),
    ("a=x,b=x", ["a", "b"], r"columns 'a' and 'b' would both be named 'x'"),
    ("q*=q_*,p*=q_*", ["q1", "p1"], r"'q1' and 'p1' would both be named 'q_1'"),
    ("a*=x_*,*b=x_*", ["ab"], r"column 'ab' matches both a\*=x_\* and \*b=x_\*"),
])
def test_mapping_errors_name_the_column_and_the_fix(spec, header, match):
    with pytest.raises(ColumnMappingError, match=match):
        parse_columns(spec).apply(header, "log.csv")


@pytest.mark.parametrize("spec, match", [
    ("time", r"'time' is not SOURCE=TARGET; give SOURCE=TARGET pairs"),
    ("a=b=c", r"'a=b=c' is not SOURCE=TARGET"),
    ("=t", r"empty name"),
    ("position_*=q", r"onto the one name 'q'; put a '\*' in the target"),
    ("position=q_*", r"the target 'q_\*' has 1 '\*' and the source 'position' 0"),
    ("a=x,a=y", r"'a' is mapped twice"),
    ("nosuch.toml", r"nosuch.toml: no such column-mapping file"),
])
def test_mapping_syntax_errors(spec, match):
    with pytest.raises(ColumnMappingError, match=match):
        parse_columns(spec)


def test_the_more_specific_pattern_wins():
    cmap = parse_columns("q*=q_*,qd*=dq_*,tau*=tau_*,time=t")
    assert cmap.apply(["time", "q1", "qd1", "tau1"]) == ["t", "q_1", "dq_1", "tau_1"]


def test_bad_mapping_file_is_named(tmp_path):
    (tmp_path / "m.toml").write_text("time = [\n")
    with pytest.raises(ColumnMappingError, match=r"m.toml: not a valid TOML column mapping"):
        parse_columns(tmp_path / "m.toml")
    (tmp_path / "m.json").write_text('{"time": 3}')
    with pytest.raises(ColumnMappingError, match=r"'time' = 3 is not a pair of column names"):
        parse_columns(tmp_path / "m.json")


@pytest.mark.slow
def test_diagnose_through_columns_matches_the_original(tmp_path):
    log = _renamed_copy(UR5, tmp_path / "ros.csv", _ros_names)
    outs = []
    for name, args in (("ref", [UR5]), ("map", [log, "--columns", RENAME, "--report",
                                               tmp_path / "rep"])):
        p = _cli("diagnose", *args, "--robot", "ur5", "--json", tmp_path / f"{name}.json")
        assert p.returncode == 0, p.stderr
        d = json.loads((tmp_path / f"{name}.json").read_text())
        outs.append({k: d[k] for k in ("effects", "residual_rms", "residual_rms_after",
                                       "gain")})
    assert outs[0] == outs[1]
    # the re-run command the report gives reads the log the same way
    rerun = next(ln for ln in p.stdout.splitlines() if ln.startswith("re-run with it:"))
    words = shlex.split(rerun.split(":", 1)[1])
    assert words[words.index("--columns") + 1] == RENAME and "--model" in words


# --- velocities from positions -----------------------------------------------------------

def _aba_log(duration=2.0, seed=1):
    """planar 2R under a PD law around a multi-sine (Pinocchio's aba, RK4 with the step
    of each sample), sampled at jittered times (1 kHz +- 30 %): t, q, dq, ddq, tau."""
    import pinocchio as pin

    from fditk.model.robots import load_robot

    robot = load_robot("planar_2r")
    m = robot.model
    d = m.createData()
    rng = np.random.default_rng(seed)
    dt = 1e-3 * (1 + rng.uniform(-0.3, 0.3, int(duration / 1e-3)))
    t = np.concatenate([[0.0], np.cumsum(dt)])

    def ref(s):
        return np.array([0.6 * np.sin(2 * np.pi * 0.7 * s), 0.5 * np.sin(2 * np.pi * 1.3 * s + 1)])

    def tau_of(s, q, v):
        g = pin.computeGeneralizedGravity(m, d, q)
        return g + 200 * (ref(s) - q) - 20 * v

    def f(s, x):
        q, v = x[:2], x[2:]
        return np.concatenate([v, pin.aba(m, d, q, v, tau_of(s, q, v))])

    x = np.zeros(4)
    x[:2] = ref(0.0)
    x[2:] = (ref(1e-6) - ref(-1e-6)) / 2e-6                # on the reference: no transient
    X = [x]
    for k in range(len(t) - 1):
        h = t[k + 1] - t[k]
        s = t[k]
        k1 = f(s, x)
        k2 = f(s + h / 2, x + h / 2 * k1)
        k3 = f(s + h / 2, x + h / 2 * k2)
        k4 = f(s + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        X.append(x)
    X = np.array(X)
    q, dq = X[:, :2], X[:, 2:]
    ddq = np.array([f(s, xk)[2:] for s, xk in zip(t, X)])
    tau = np.array([tau_of(s, xk[:2], xk[2:]) for s, xk in zip(t, X)])
    return t, q, dq, ddq, tau


def test_velocity_from_position_is_close_to_the_true_velocity():
    t, q, dq, ddq, _ = _aba_log()
    sigma = 5e-5                                        # rad: position noise, about 0.003 deg
    qm = q + np.random.default_rng(0).normal(0, sigma, q.shape)
    cutoff = 10.0
    est = velocity_from_position(t, qm, cutoff)
    h = SG_HALF_POWER / (2 * np.pi * cutoff)
    inner = (t > t[0] + h) & (t < t[-1] - h)
    # the window's bias q''' h^2 / 10 (q''' from the plant's own ddq, its largest within
    # the window) and the noise of a slope fitted over the samples of +-h:
    # sigma / sqrt(sum (t_k - t_i)^2)
    from scipy.ndimage import maximum_filter1d

    step = np.diff(t).mean()
    n_side = h / step
    jerk = maximum_filter1d(np.abs(np.gradient(ddq, t, axis=0)), int(2 * 1.3 * n_side) + 1,
                            axis=0)
    noise = sigma / np.sqrt(2 * (n_side ** 3 / 3) * step ** 2)
    bound = 1.2 * jerk * h ** 2 / 10 + 5 * noise
    err = np.abs(est - dq)
    assert np.all(err[inner] < bound[inner]), (err[inner].max(0), bound[inner].max(0))
    assert (err[inner] / bound[inner]).max() > 0.3          # the bound is the error's size
    # the ends (one-sided window): within ten times the curvature term there
    assert np.all(err[~inner] < 10 * bound[~inner])
    # and a plain difference of the noisy positions is far worse: the filter matters
    naive = np.abs(np.gradient(qm, t, axis=0) - dq)[inner].max(axis=0)
    assert np.all(naive > 3 * err[inner].max(axis=0))


def test_read_and_cli_derive_velocities_only_when_asked(tmp_path, capsys):
    log = _renamed_copy(UR5, tmp_path / "nodq.csv", lambda h: h, drop=("dq_",))
    with pytest.raises(fditk.LogFormatError, match=r"velocity_from_position=True"):
        read_robot_log(log)
    full, derived = read_robot_log(UR5), read_robot_log(log, velocity_from_position=True)
    assert np.array_equal(full.q, derived.q) and np.array_equal(full.tau, derived.tau)
    assert np.array_equal(derived.dq, velocity_from_position(full.t, full.q))
    code, _, err = _main(capsys, "residual", log, "--robot", "ur5")
    assert code == 2
    assert "dq_shoulder_pan_joint" in err and "--velocity-from-position" in err
    code, out, err = _main(capsys, "residual", log, "--robot", "ur5", "--velocity-from-position",
                           "--json", "-")
    assert code == 0, err
    rms = json.loads(out)["residual_rms"]
    code, out, err = _main(capsys, "residual", UR5, "--robot", "ur5", "--json", "-")
    ref = json.loads(out)["residual_rms"]
    # the model's misfit (8.6 N m on the shoulder) is the same with derived velocities
    for j in ref:
        assert abs(rms[j] - ref[j]) < 0.1 * ref[j] + 0.05, (j, rms[j], ref[j])


def test_velocity_cutoff_sets_the_window():
    t = np.arange(0, 2, 1e-3)
    f = 3.0
    q = np.sin(2 * np.pi * f * t)[:, None]
    inner = (t > 0.2) & (t < 1.8)
    for cutoff in (5.0, 10.0, 20.0):
        est = velocity_from_position(t, q, cutoff)
        h = SG_HALF_POWER / (2 * np.pi * cutoff)
        x = 2 * np.pi * f * h
        gain = 3 * (np.sin(x) - x * np.cos(x)) / x ** 3      # the documented response
        ratio = np.abs(est[inner, 0]).max() / (2 * np.pi * f)
        assert abs(ratio - gain) < 0.01, (cutoff, ratio, gain)


@pytest.mark.slow
def test_fleet_reads_renamed_logs_like_the_originals(tmp_path):
    from fditk.fleet import run_fleet

    log = _renamed_copy(UR5, tmp_path / "ros.csv", _ros_names)
    a = run_fleet("detect", [UR5], robot="ur5", gain=50.0, workers=0, nominal_until=2.0)
    b = run_fleet("detect", [log], robot="ur5", gain=50.0, workers=0, nominal_until=2.0,
                  columns=RENAME)
    assert a.rows[0]["error"] is None and b.rows[0]["error"] is None
    assert a.rows[0]["events"] == b.rows[0]["events"] and a.rows[0]["events"]


def test_convert_writes_a_renamed_log_in_fditk_names_to_stdout(tmp_path, capsys):
    import io

    log = _renamed_copy(UR5, tmp_path / "ros.csv", _ros_names)
    code, out, err = _main(capsys, "convert", log, "-", "--columns", RENAME)
    assert code == 0, err
    header = out.splitlines()[0].split(",")
    data = np.loadtxt(io.StringIO(out), delimiter=",", skiprows=1)
    ref = read_robot_log(UR5)
    assert header[0] == "t" and header[1:1 + 6] == [f"q_{j}" for j in ref.joints]
    assert np.array_equal(data[:, 0], ref.t) and np.array_equal(data[:, 1:7], ref.q)
    assert "samples of joints" in err and not (tmp_path / "-").exists()

"""Hidden-effect tests: simulate with an effect the model lacks, check the diagnosis names it,
estimates it and that the error falls; nominal and non-exciting logs; the real Panda; the
rules effects declare (domains, main parameter, confusions) and a user-defined effect."""
import json
import subprocess
import sys

import numpy as np
import pytest
from fditk_models.excitation import hidden_effect_log

import fditk
from fditk.diagnosis import DEFAULT_CANDIDATES, Diagnosis
from fditk.io import RobotLog
from fditk.residuals.recursion import scan_columns

ROBOTS = ["planar_2r", "ur5", "panda"]
slow = pytest.mark.slow
#: the 2R robot is fast; the UR5 and Panda take seconds per diagnosis
ROBOTS_P = ["planar_2r", pytest.param("ur5", marks=slow), pytest.param("panda", marks=slow)]


def _gain_joint(robot):
    # a joint whose torque varies enough that a gain is not a bias (see test_gain_vs_bias)
    return robot.joint_names[3] if robot.name == "ur5" else robot.joint_names[1]


CASES = {
    "viscous_friction": (lambda r: fditk.ViscousFriction(r.joint_names[1], fv=2.0), {"fv": 2.0}),
    "coulomb_friction": (lambda r: fditk.CoulombFriction(r.joint_names[0], fc=1.0), {"fc": 1.0}),
    "stribeck_friction": (lambda r: fditk.StribeckFriction(r.joint_names[1], fc=1.0, fs=2.0,
                                                           vs=0.1),
                          {"fc": 1.0, "fs": 2.0, "vs": 0.1}),
    "armature": (lambda r: fditk.Armature(r.joint_names[1], inertia=1.0), {"inertia": 1.0}),
    "payload": (lambda r: fditk.Payload(mass=2.0, com=[0.05, 0.0, 0.08]), {"mass": 2.0}),
    "torque_bias": (lambda r: fditk.TorqueBias(r.joint_names[0], bias=1.5), {"bias": 1.5}),
    "actuator_gain": (lambda r: fditk.ActuatorGain(_gain_joint(r), gain=0.8), {"gain": 0.8}),
}


def _log(sim, robot):
    return RobotLog(sim.t, sim.q, sim.dq, sim.tau, robot.joint_names)


@pytest.fixture(scope="module")
def robots():
    return {n: fditk.load_robot(n) for n in ROBOTS}


@pytest.mark.parametrize("robot_name", ROBOTS_P)
@pytest.mark.parametrize("effect_name", list(CASES))
def test_hidden_effect_is_named_estimated_and_removed(robots, robot_name, effect_name):
    robot = robots[robot_name]
    make, truth = CASES[effect_name]
    hidden = make(robot)
    # 500 Hz logged (the plant still integrated at 1 kHz): 60 times the residual's
    # bandwidth, half the samples of a 1 kHz log
    sim = hidden_effect_log(robot, [hidden], duration=10.0, rate=500.0, substeps=2,
                            amplitude=0.8, noise_dq=3e-4,
                            nonuniform=effect_name == "torque_bias", rng=1)
    d = Diagnosis(robot).fit(_log(sim, robot))
    names = [(f.effect.name, f.effect.joint) for f in d.fitted_]
    assert names == [(hidden.name, hidden.joint)], d.summary()
    f = d.fitted_[0]
    assert f.significant and f.explained_fraction > 0.5
    for par, val in truth.items():
        assert f.effect.values[par] == pytest.approx(val, rel=0.2), d.summary()
    i = robot.joint_index(hidden.joint) if hidden.per_joint else int(np.argmax(d.rms_before_))
    assert d.rms_after_[i] <= 0.2 * d.rms_before_[i], d.summary()
    # nothing else gets worse
    assert np.all(d.rms_after_ <= d.rms_before_ * (1 + 1e-9))


@slow
@pytest.mark.parametrize("robot_name", ["ur5", "panda"])
def test_two_effects_at_once(robots, robot_name):
    robot = robots[robot_name]
    j = robot.joint_names
    hidden = [fditk.ViscousFriction(j[2], fv=3.0), fditk.CoulombFriction(j[1], fc=2.0)]
    sim = hidden_effect_log(robot, hidden, duration=10.0, noise_dq=5e-4, rng=2)
    d = Diagnosis(robot).fit(_log(sim, robot))
    found = {(f.effect.name, f.effect.joint): f for f in d.fitted_}
    assert set(found) == {(h.name, h.joint) for h in hidden}, d.summary()
    assert found[("viscous_friction", j[2])].effect.values["fv"] == pytest.approx(3.0, rel=0.2)
    assert found[("coulomb_friction", j[1])].effect.values["fc"] == pytest.approx(2.0, rel=0.2)
    for k in (1, 2):
        assert d.rms_after_[k] <= 0.2 * d.rms_before_[k]


@pytest.mark.parametrize("robot_name", ROBOTS_P)
def test_nominal_log_has_no_significant_effect(robots, robot_name):
    robot = robots[robot_name]
    sim = hidden_effect_log(robot, [], duration=10.0, rng=3, nonuniform=True)
    d = Diagnosis(robot).fit(_log(sim, robot))
    assert d.fitted_ == [], d.summary()
    assert any("no significant effect" in n for n in d.notes_)
    assert d.unexplained_ == []
    out = d.to_dict()
    assert out["effects"] == []
    json.dumps(out, allow_nan=False)                    # strict JSON
    # every candidate was tried and none comes near the 1 % share it would need
    tried = {c["candidate"].split("@")[0].split("(")[0] for c in out["not_significant"]}
    assert tried <= set(DEFAULT_CANDIDATES) and len(out["not_significant"]) > 0
    assert max(c["explained_fraction"] for c in out["not_significant"]) < 0.01, d.summary()
    # nothing was added: the improved model is the model itself, and it says so in words
    assert d.improved_robot() is robot and "missing effects" not in d.summary()


@pytest.mark.parametrize("robot_name", ROBOTS_P)
def test_joint_that_never_reverses_is_reported(robots, robot_name):
    """Coulomb friction on a joint that never reverses: it says it cannot tell it from a bias."""
    robot = robots[robot_name]
    j0 = robot.joint_names[0]
    sim = hidden_effect_log(robot, [fditk.CoulombFriction(j0, fc=1.0)], duration=10.0,
                            monotonic=[j0], rng=4)
    assert np.all(sim.dq[:, 0] > 0)
    d = Diagnosis(robot).fit(_log(sim, robot))
    on_j0 = [f for f in d.fitted_ if f.effect.joint == j0]
    assert len(on_j0) == 1
    f = on_j0[0]
    # never a confident wrong name: either not identifiable with the alternative named ...
    assert not f.identifiable
    assert {f.effect.name} | {c.split("@")[0] for c in f.confused_with} >= {"coulomb_friction",
                                                                            "torque_bias"}
    assert any(j0 in n and "never reverses" in n for n in d.notes_)
    assert any("cannot tell" in n for n in d.notes_)
    # ... and the error still falls (either explanation fits this log)
    assert d.rms_after_[0] < 0.2 * d.rms_before_[0]


@slow
def test_gain_vs_bias_confusion_when_torque_is_constant(robots):
    """UR5 shoulder lift carries a nearly constant gravity torque: a gain looks like a bias."""
    robot = robots["ur5"]
    j1 = robot.joint_names[1]
    sim = hidden_effect_log(robot, [fditk.ActuatorGain(j1, gain=0.8)], duration=10.0, rng=1,
                            noise_dq=5e-4)
    d = Diagnosis(robot).fit(_log(sim, robot))
    (f,) = [f for f in d.fitted_ if f.effect.joint == j1]
    assert not f.identifiable
    names = {f.effect.name} | {c.split("@")[0] for c in f.confused_with}
    assert {"actuator_gain", "torque_bias"} <= names


def test_scan_columns_matches_the_generator():
    """The regressor responses are exactly what the residual generator does to a column."""
    rng = np.random.default_rng(0)
    n = 2000
    t = np.cumsum(rng.uniform(5e-4, 1.5e-3, n))
    P, A = rng.normal(size=(n, 3)).cumsum(0) * 0.01, rng.normal(size=(n, 3))
    from fditk.residuals.recursion import scan
    for method in ("euler", "trapezoid"):
        K = np.array([20.0, 50.0, 80.0])
        np.testing.assert_allclose(scan_columns(t, P, A, 0.3 * A, K, method),
                                   scan(t, P, A, K, method, None, 0.3 * A), atol=1e-10)


def test_compiled_column_scan_equals_the_numpy_blocks_streamed_or_not(monkeypatch):
    """The compiled scan (fditk_scan.c) and the NumPy block solution give the same
    responses, on the whole log and fed in stretches of any length."""
    from fditk.residuals import recursion as rc

    rng = np.random.default_rng(1)
    n, m = 3001, 7
    t = np.cumsum(rng.uniform(5e-4, 3e-3, n))
    P = rng.normal(size=(n, m)).cumsum(0) * 0.01
    A, H = rng.normal(size=(n, m)), rng.normal(size=(n, m))
    K = rng.choice([5.0, 20.0, 80.0], m)
    assert rc._scan_kernel() is not None          # gcc is there: the kernel runs
    for method in ("euler", "trapezoid"):
        c = rc.scan_columns(t, P, A, H, K, method)
        scan = rc.ColumnScan(t, K, method)
        cuts = [0, 1, 700, 701, 2048, n]
        streamed = np.vstack([scan.feed(t[a:b], P[a:b], A[a:b], H[a:b])
                              for a, b in zip(cuts[:-1], cuts[1:])])
        np.testing.assert_array_equal(streamed, c)
        with monkeypatch.context() as mp:
            mp.setitem(rc._SCAN, "f", None)
            numpy_ = rc.scan_columns(t, P, A, H, K, method)
        np.testing.assert_allclose(c, numpy_, rtol=0, atol=1e-11 * np.abs(numpy_).max())


def _fditk(*args):
    return subprocess.run([sys.executable, "-m", "fditk.cli", *map(str, args)],
                          capture_output=True, text=True)


def _cli(capsys, *args):
    """``fditk ARGS`` in this process (no interpreter start-up): (exit code, stderr)."""
    from fditk.cli import main

    capsys.readouterr()
    try:
        code = main([str(a) for a in args])
    except SystemExit as exc:          # argparse's own usage errors
        code = exc.code
    return code, capsys.readouterr().err


@pytest.fixture(scope="module")
def hidden_log(tmp_path_factory, robots):
    robot = robots["ur5"]
    j = robot.joint_names
    sim = hidden_effect_log(robot, [fditk.ViscousFriction(j[2], fv=3.0)], duration=8.0, rng=5)
    path = tmp_path_factory.mktemp("logs") / "ur5_hidden.csv"
    sim.save(path)
    return path


@slow
def test_cli_diagnose_json_report_and_rerun(tmp_path, hidden_log, capsys):
    js, rep = tmp_path / "d.json", tmp_path / "rep"
    p = _fditk("diagnose", hidden_log, "--robot", "ur5", "--report", rep, "--json", js)
    assert p.returncode == 0, p.stderr
    d = json.loads(js.read_text())
    for key in ("robot", "joints", "samples", "duration_s", "residual_rms", "effects",
                "residual_rms_after"):
        assert key in d
    assert d["robot"] == "ur5" and d["samples"] == 8001 and d["duration_s"] == pytest.approx(8.0)
    (e,) = d["effects"]
    assert e["effect"] == "viscous_friction" and e["joints"] == ["elbow_joint"]
    assert e["parameters"]["fv"] == pytest.approx(3.0, rel=0.05) and e["significant"] is True
    assert 0 < e["explained_fraction"] <= 1
    assert d["residual_rms_after"]["elbow_joint"] < 0.2 * d["residual_rms"]["elbow_joint"]
    for f in ("report.html", "residuals.png", "binned.png", "xcorr.png", "model.toml"):
        assert (rep / f).is_file(), f
    html = (rep / "report.html").read_text()
    assert "viscous_friction" in html and "data:image/png;base64," in html
    # re-run with the model the diagnosis wrote: the error is what it promised, nothing left
    js2 = tmp_path / "d2.json"
    code, err = _cli(capsys, "diagnose", hidden_log, "--model", rep / "model.toml",
                     "--json", js2)
    assert code == 0, err
    d2 = json.loads(js2.read_text())
    assert d2["effects"] == []
    for jn, v in d["residual_rms_after"].items():
        assert d2["residual_rms"][jn] == pytest.approx(v, rel=1e-9)
    assert d2["residual_rms_nominal"]["elbow_joint"] == pytest.approx(
        d["residual_rms"]["elbow_joint"], rel=1e-9)


@slow
def test_cli_add_effect(tmp_path, hidden_log, capsys):
    js = tmp_path / "d.json"
    code, err = _cli(capsys, "diagnose", hidden_log, "--robot", "ur5", "--add",
                     "viscous_friction@elbow_joint=3", "--json", js)
    assert code == 0, err
    d = json.loads(js.read_text())
    assert d["residual_rms"]["elbow_joint"] < 0.2 * d["residual_rms_nominal"]["elbow_joint"]
    assert d["effects"] == []
    # the added effect is checked: the log agrees with it
    (chk,) = d["checked"]
    assert chk["fits"] is True and chk["estimated"]["fv"] == pytest.approx(3.0, rel=0.02)
    assert d["method"] == "trapezoid" and d["large_residual"] == []   # present without --report
    for spec, msg in (("nonsense@elbow_joint=1", "unknown effect"),
                      ("viscous_friction@nojoint=1", "no joint 'nojoint'"),
                      ("viscous_friction=1", "needs a joint"),
                      ("viscous_friction@elbow_joint=abc", "not a number"),
                      ("viscous_friction@elbow_joint=-2", "fv = -2 < 0, but friction"),
                      ("actuator_gain@elbow_joint=0", "gain = 0 must be > 0")):
        code, err = _cli(capsys, "diagnose", hidden_log, "--robot", "ur5", "--add", spec)
        assert code == 2 and msg in err, (spec, err)
    code, err = _cli(capsys, "diagnose", hidden_log)
    assert code == 2 and "--robot" in err


def test_model_file_errors(tmp_path, hidden_log):
    from fditk.model.modelfile import ModelFileError, load_model

    def bad(text, match):
        f = tmp_path / "m.toml"
        f.write_text(text)
        with pytest.raises(ModelFileError, match=match):
            load_model(f)

    bad('[robot]\nsource = "ur5"\n[[effects]]\neffect = "viscous_friction"\n'
        'joint = "elbow_joint"\nfv = -1\n', "m.toml: \\[\\[effects\\]\\] entry 1 "
        "\\(viscous_friction@elbow_joint\\): fv = -1 < 0, but friction must oppose the motion")
    p = _fditk("diagnose", hidden_log, "--model", tmp_path / "m.toml")
    assert p.returncode == 2 and "m.toml" in p.stderr and "valid range [0, inf)" in p.stderr
    bad('[robot]\nsource = "ur5"\n[[effects]]\neffect = "stribeck_friction"\n'
        'joint = "elbow_joint"\nfc = 0.5\nfs = 0.2\nvs = 0.1\n', "fs = 0.2 < fc = 0.5")
    bad('[robot]\nsource = "ur5"\n[[effects]]\neffect = "stribeck_friction"\n'
        'joint = "elbow_joint"\nfc = 0.5\nfs = 0.6\nvs = -0.1\n', "vs = -0.1 must be > 0")
    bad('[robot]\nsource = "ur5"\n[[effects]]\neffect = "payload"\nmass = 1\n'
        'com = [0, 0, 5]\n', "com = 5 is implausible \\(valid range \\[-2, 2\\]\\)")
    bad('[robot]\nsource = "ur5"\n[[effects]]\neffect = "payload"\nmass = 1\n'
        'com = [0, 0]\n', "com must have 3 values")
    bad('[robot]\nsource = "ur5"\n[[effects]]\neffect = "actuator_gain"\n'
        'joint = "elbow_joint"\ngain = 50\n', "gain = 50 is implausible \\(valid range \\(0, 10\\]\\)")

    bad('[robot]\nsource = "ur5"\n[[effects]]\neffect = "warp_drive"\njoint = "elbow_joint"\n',
        "unknown effect 'warp_drive'")
    bad('[robot]\nsource = "ur5"\n[[effects]]\neffect = "viscous_friction"\njoint = "knee"\nfv = 1\n',
        "no active joint 'knee'")
    bad('[robot]\nsource = "ur5"\n[[effects]]\neffect = "viscous_friction"\n'
        'joint = "elbow_joint"\nfv = "lots"\n', "must be a finite number")
    bad('[robot]\nsource = "ur5"\n[[effects]]\neffect = "viscous_friction"\n'
        'joint = "elbow_joint"\nfc = 1\n', "unknown parameter")
    bad('[robot]\nsource = "nobot"\n', "neither a known robot name")
    bad('robot = 3\n', "needs a \\[robot\\] table")
    bad('[robot\n', "not valid TOML")


def test_model_round_trip(tmp_path, robots):
    from fditk.model.modelfile import load_model, save_model

    robot = robots["ur5"].with_effects(
        fditk.ViscousFriction("elbow_joint", fv=1.234567890123),
        fditk.Payload(mass=0.7, com=[0.01, 0.02, 0.03]),
        fditk.StribeckFriction("wrist_1_joint", fc=0.3, fs=0.5, vs=0.07))
    path = save_model(robot, tmp_path / "m.toml")
    with pytest.raises(FileExistsError, match="force=True"):
        save_model(robot, path)
    back = load_model(path)
    assert [repr(e) for e in back.effects] == [repr(e) for e in robot.effects]
    sim = hidden_effect_log(robots["ur5"], [], duration=1.0, rng=0)
    r1 = fditk.MomentumResidual(robot).run(sim.t, sim.q, sim.dq, sim.tau)
    r2 = fditk.MomentumResidual(back).run(sim.t, sim.q, sim.dq, sim.tau)
    np.testing.assert_allclose(r1, r2, atol=1e-12)


def test_register_effect(robots):
    import casadi as ca

    try:
        fditk.register_effect("test_ripple", ["a"],
                              force=lambda qi, dqi, ti, q, dq, p: p[0] * ca.sin(6 * qi))
        robot = robots["planar_2r"]
        hidden = fditk.make_effect("test_ripple", "joint1", a=0.8)
        sim = hidden_effect_log(robot, [hidden], duration=8.0, rng=6)
        d = Diagnosis(robot, candidates=list(DEFAULT_CANDIDATES) + ["test_ripple"]).fit(
            _log(sim, robot))
        assert [(f.effect.name, f.effect.joint) for f in d.fitted_] == [("test_ripple", "joint1")]
        assert d.fitted_[0].effect.values["a"] == pytest.approx(0.8, rel=0.05)
    finally:
        fditk.EFFECTS.pop("test_ripple", None)
    with pytest.raises(fditk.EffectError, match="exists already"):
        fditk.register_effect("viscous_friction", ["x"], force=lambda *a: 0)


def test_effects_declare_their_rules():
    """Every effect names its main parameter, units and domains; the null effect is valid
    (but for a payload, whose mass must be > 0); the declared look-alikes exist and are
    declared both ways; domains reject what they say, already in the constructor."""
    from fditk.model.effects import EFFECTS, Domain, Param

    for name, cls in EFFECTS.items():
        assert cls.main_parameter in cls.parameters, name
        assert all(isinstance(p, Param) and p.unit for p in cls.parameters.values()), name
        assert set(cls.units) == set(cls.param_names) == set(cls.parameters)
        joint = "j" if cls.per_joint else None
        if name == "payload":
            with pytest.raises(fditk.EffectError, match="mass = 0 must be > 0"):
                cls.from_main(joint)
        else:
            assert cls.from_main(joint).problems() == [], name
        for cf in cls.confusions:
            assert cf.other in EFFECTS and cf.fix, (name, cf)
            assert name in {c.other for c in EFFECTS[cf.other].confusions}, (name, cf.other)
    with pytest.raises(fditk.EffectError, match=r"fv = -0.1 < 0, .*valid range \[0, inf\)"):
        fditk.ViscousFriction("j", fv=-0.1)
    with pytest.raises(fditk.EffectError, match="fs = 0.4 < fc = 0.5"):
        fditk.StribeckFriction("j", fc=0.5, fs=0.4, vs=0.1)
    assert fditk.ActuatorGain("j", gain=1.3).problems() == []
    with pytest.raises(fditk.EffectError, match="gain = 0 must be > 0"):
        fditk.ActuatorGain("j", gain=0.0)
    vf = fditk.ViscousFriction("j", fv=0.1)
    vf.values["fv"] = -0.1                      # changed after construction: still caught
    assert len(vf.problems()) == 1 and "valid range [0, inf)" in vf.problems()[0]
    with pytest.raises(fditk.EffectError, match="fv = -0.1 < 0"):
        vf.validate()
    d = Domain(0.0, 1.0, low_open=True)
    assert [d.contains(x) for x in (0.0, 1e-9, 1.0, 1.1, float("nan"))] == \
        [False, True, True, False, False]
    assert str(d) == "(0, 1]" and str(Domain()) == "(-inf, inf)"


def test_effect_spec_uses_main_parameter_and_domains(robots):
    from fditk.model.modelfile import parse_effect_spec

    ur5 = robots["ur5"]
    e = parse_effect_spec("stribeck_friction@elbow_joint=0.5", ur5)
    assert e.values == {"fc": 0.5, "fs": 0.5, "vs": 0.1, "v_scale": 0.01}
    assert parse_effect_spec("actuator_gain@elbow_joint", ur5).values["gain"] == 1.0
    assert parse_effect_spec("payload=1.2", ur5).values["mass"] == 1.2
    assert parse_effect_spec("armature@elbow_joint=0.3", ur5).values["inertia"] == 0.3
    with pytest.raises(fditk.EffectError, match="inertia = 500 is implausible"):
        parse_effect_spec("armature@elbow_joint=500", ur5)


def test_user_effect_class_registered_fitted_saved_and_checked(tmp_path, robots):
    """A user's effect class with declared rules: fitted, saved, loaded, domain checked."""
    import casadi as ca

    from fditk.model.effects import Domain, Effect, Param
    from fditk.model.modelfile import ModelFileError, load_model, save_model

    class CoggingRipple(Effect):
        """Cogging torque ``tau = -a sin(6 q)`` [N m], ``0 <= a <= 5``."""

        name = "test_cogging"
        title = "cogging"
        parameters = {"a": Param("N m", Domain(0.0, 5.0, why_high="cogging is small"),
                                 null=0.0)}
        main_parameter = "a"
        linear_names = ("a",)

        @classmethod
        def linear_terms(cls, dyn, joint, theta, **fixed):
            i = dyn.robot.joint_index(joint)
            f = ca.SX.zeros(dyn.nv)
            f[i] = -theta[0] * ca.sin(6 * dyn.q[i])
            return ca.SX.zeros(dyn.nv), f

    class NoMain(CoggingRipple):
        name = "test_no_main"
        main_parameter = "b"

    robot = robots["planar_2r"]
    try:
        assert fditk.register_effect(CoggingRipple) is CoggingRipple
        with pytest.raises(fditk.EffectError, match="exists already"):
            fditk.register_effect(CoggingRipple)
        with pytest.raises(fditk.EffectError, match="main_parameter must be one of"):
            fditk.register_effect(NoMain)
        hidden = fditk.make_effect("test_cogging", "joint2", a=0.6)
        sim = hidden_effect_log(robot, [hidden], duration=8.0, rng=6)
        d = Diagnosis(robot, candidates=list(DEFAULT_CANDIDATES) + ["test_cogging"]).fit(
            _log(sim, robot))
        assert [(f.effect.name, f.effect.joint) for f in d.fitted_] == [("test_cogging",
                                                                         "joint2")]
        f = d.fitted_[0]
        assert f.size == pytest.approx(0.6, rel=0.05) and set(f.std) == {"a"}
        assert d.rms_after_[1] < 0.2 * d.rms_before_[1]
        path = save_model(d.improved_robot(), tmp_path / "m.toml")
        assert "a = " in path.read_text() and "# N m" in path.read_text()
        back = load_model(path)
        assert [repr(e) for e in back.effects] == [repr(e) for e in d.improved_robot().effects]
        path.write_text(path.read_text().replace(f"a = {f.effect.values['a']!r}", "a = 7.0"))
        with pytest.raises(ModelFileError, match=r"entry 1 \(test_cogging@joint2\): a = 7 is "
                                                 r"implausible \(valid range \[0, 5\]\)"):
            load_model(path)
    finally:
        fditk.EFFECTS.pop("test_cogging", None)
        fditk.EFFECTS.pop("test_no_main", None)


def test_diagnose_logs_result_json_plot_and_report(tmp_path, robots, capsys):
    """The one library call of the CLI: strict JSON with every key, validation RMS equal to
    an independent run of the generator, the report drawn from the result; nothing printed."""
    import matplotlib.pyplot as plt

    from fditk.diagnosis import (
        DiagnosisResult,
        diagnose_logs,
        save_model_of,
        write_report,
    )

    robot = robots["planar_2r"]
    hidden = [fditk.ViscousFriction("joint2", fv=2.0)]
    log = _log(hidden_effect_log(robot, hidden, duration=6.0, rng=7), robot)
    vlog = _log(hidden_effect_log(robot, hidden, duration=4.0, rng=8), robot)
    model = robot.with_effects(fditk.TorqueBias("joint1", bias=0.0))
    res = diagnose_logs(model, [log], validate=vlog)
    assert isinstance(res, DiagnosisResult)
    assert capsys.readouterr().out == ""
    out = res.to_dict()
    json.dumps(out, allow_nan=False)
    for key in ("robot", "joints", "samples", "duration_s", "residual_rms", "effects",
                "residual_rms_after", "notes", "not_significant", "gain", "method",
                "residual_rms_nominal", "validation", "large_residual"):
        assert key in out, key
    assert out["method"] == "trapezoid" and out["samples"] == log.n_samples
    assert [(e["effect"], e["joints"], e["main_parameter"]) for e in out["effects"]] == \
        [("viscous_friction", ["joint2"], "fv")]
    # validation numbers are the generator's on the held-out log with the found model (at
    # the gain the diagnosis chose, which it reports)
    assert out["gain"] == res.gain_choice["gain"] and "chosen from the log" in \
        res.gain_choice["reason"]
    ref = fditk.MomentumResidual(res.improved_robot, res.gain,
                                 method="trapezoid").run(vlog.t, vlog.q, vlog.dq, vlog.tau)
    assert out["validation"]["residual_rms_after"]["joint2"] == pytest.approx(
        np.sqrt(np.mean(ref[:, 1] ** 2)), rel=1e-9)
    assert out["validation"]["residual_rms_after"]["joint2"] < \
        0.2 * out["validation"]["residual_rms_nominal"]["joint2"]
    assert "validation on" in res.summary() and "viscous_friction@joint2" in res.summary()
    fig, ax = plt.subplots()
    bars = res.plot(ax)
    np.testing.assert_allclose([b.get_height() for b in bars],
                               [*res.rms_before, *res.rms_after])
    plt.close(fig)
    # the residual figure shades where the model fails most: the joint the summary names
    # (largest residual RMS, computed here from the residual), around its largest |r|, and
    # no stretch of a joint whose residual never comes near that size
    from fditk.diagnosis.report import plot_residuals

    r, t = res.before.r, res.before.t
    rms = np.sqrt(np.mean(r**2, axis=0))
    k = int(np.argmax(rms))
    named = res.joints[k]
    assert f"where the model fails most: {named} (" in res.summary()
    worst = out["worst_residual"]
    assert worst["joint"] == named and worst["level"] == pytest.approx(
        0.8 * np.abs(r[:, k]).max())
    fig = plot_residuals(res)
    axes = fig.axes
    spans = {j: [p.get_path().get_extents(p.get_patch_transform()) for p in ax.patches]
             for j, ax in zip(res.joints, axes)}
    t_peak = t[np.argmax(np.abs(r[:, k]))]
    assert any(b.x0 <= t_peak <= b.x1 for b in spans[named]), (t_peak, spans[named])
    for i, j in enumerate(res.joints):
        for b in spans[j]:                  # every shaded stretch holds a misfit that large
            m = (t >= b.x0) & (t <= b.x1)
            assert np.abs(r[m, i]).max() >= worst["level"] * (1 - 1e-12), (j, b)
        if np.abs(r[:, i]).max() < worst["level"]:
            assert spans[j] == [], j
    from matplotlib.legend import Legend

    legend = [x.get_text() for lg in axes[0].findobj(Legend) for x in lg.get_texts()]
    assert any(x.startswith("shaded: where the model fails most, |r| >= "
                            f"{worst['level']:.3g} N m") and named in x for x in legend), legend
    plt.close(fig)
    path = write_report(res, tmp_path / "rep")
    for f in ("report.html", "model.toml", "residuals.png", "binned.png", "xcorr.png"):
        assert (tmp_path / "rep" / f).is_file(), f
    assert (tmp_path / "rep" / "model.toml").read_text() == res.model_text
    assert f"shaded: where the model fails most, |r| &gt;= {worst['level']:.3g} N m" in \
        path.read_text()
    assert path == tmp_path / "rep" / "report.html"
    before = res.to_dict()
    assert save_model_of(res, tmp_path / "m.toml") == tmp_path / "m.toml"
    assert (tmp_path / "m.toml").read_text() == res.model_text
    with pytest.raises(FileExistsError, match="force=True"):
        save_model_of(res, tmp_path / "m.toml")
    assert res.to_dict() == before               # writing files leaves the result as it was


# the real Panda (Gaz et al. 2019): its one fit is tested in test_diagnosis_physical.py
# (test_real_panda_physical_friction_and_down_80_percent)


@slow
def test_streamed_responses_match_the_whole_regressor_on_the_vm_and_in_c():
    """The responses the diagnosis streams (stretch by stretch, on the CasADi virtual
    machine and on generated C) equal the full regressor scanned at once; a robot's
    candidates are built once per process and a changed fixed parameter is built anew."""
    from fditk.diagnosis import regressors as rg
    from fditk.model.dynamics import SymbolicDynamics

    robot = fditk.load_robot("planar_2r")
    rng = np.random.default_rng(3)
    n = 2 * rg.STRETCH + 123
    t = np.cumsum(rng.uniform(5e-4, 1.5e-3, n))
    w = np.array([1.3, 2.1])
    q = 0.6 * np.sin(w * t[:, None])
    dq = 0.6 * w * np.cos(w * t[:, None]) + 0.01 * rng.standard_normal((n, 2))
    log = RobotLog(t, q, dq, rng.normal(size=(n, 2)), robot.joint_names)
    dyn = SymbolicDynamics(robot)
    cands = rg.build_candidates(robot, DEFAULT_CANDIDATES)
    K = np.array([20.0, 50.0])
    Pi, Phi, Phh = (np.asarray(x) for x in
                    rg.regressor_function(dyn, cands).map(n)(q.T, dq.T, log.tau.T))
    ncols = Pi.shape[1] // n
    for compile_ in (False, True):
        f = rg._built(dyn, cands, [np.arange(ncols)] * 2, compile_)
        assert rg._built(SymbolicDynamics(robot), cands, [np.arange(ncols)] * 2,
                         compile_) is f
        out = rg._stream(f, [np.arange(ncols)] * 2, log, K, "trapezoid")
        for i in range(2):
            # mapped: row i of each sample's (nv, ncols) block, the samples side by side
            rows = [X[i].reshape(n, ncols) for X in (Pi, Phi, Phh)]
            ref = scan_columns(t, *rows, np.full(ncols, K[i]), "trapezoid")
            np.testing.assert_allclose(out[i], ref, rtol=1e-9, atol=1e-9)
    # the same effect at another fixed value is another function
    k = next(k for k, c in enumerate(cands) if c.fixed)
    other = [c if j != k else rg.Candidate(c.name, c.joint, c.cls, c.ncols, c.joints_idx,
                                           {p: 2 * v for p, v in c.fixed.items()})
             for j, c in enumerate(cands)]
    assert rg._built(dyn, other, [np.arange(ncols)] * 2, False) is not rg._built(
        dyn, cands, [np.arange(ncols)] * 2, False)

"""Issue 13 for the diagnosis: nothing claimed from data that cannot show it.

Logs that do not excite an effect (a joint at rest, a torque column that is zero or
constant), fits that would need a parameter outside its domain, effects outside their
domains however the model is given (constructor, ``Robot.with_effects``, ``--add``, model
files, ``save_model``), validation logs of other joints and logs in degrees: through the
Python API and the command line (exit 2 with the message, no traceback, inputs unchanged,
no model file with an impossible effect).
"""
import contextlib
import copy
import hashlib
import io
import json
import subprocess

import numpy as np
import pytest
from fditk_models.excitation import hidden_effect_log

import fditk
from fditk.diagnosis import DiagnosisError, diagnose_logs, save_model_of
from fditk.errors import EffectError, LogFormatError, ModelFileError
from fditk.io import RobotLog, read_robot_log
from fditk.model.modelfile import load_model, model_toml, parse_effect_spec, save_model

UR5_LOG = "examples/data/ur5_hidden_effects.csv"


@pytest.fixture(scope="module")
def r2():
    return fditk.load_robot("planar_2r")


@pytest.fixture(scope="module")
def logs(tmp_path_factory, r2):
    """The 2R robot with viscous friction fv = 2 on joint2 (the model lacks it), and the
    same log broken in the ways of issue 13."""
    d = tmp_path_factory.mktemp("logs")
    j = r2.joint_names
    sim = hidden_effect_log(r2, [fditk.ViscousFriction(j[1], fv=2.0)], duration=10.0,
                            amplitude=0.8, noise_dq=3e-4, rng=1)
    n = len(sim.t)
    out = {}

    def save(name, **arrays):
        s = copy.copy(sim)
        for k, v in arrays.items():
            setattr(s, k, v)
        out[name] = d / f"{name}.csv"
        s.save(out[name], extra=False)

    save("good")
    save("zero_tau", tau=0 * sim.tau)
    save("constant", q=np.tile(sim.q[0], (n, 1)), dq=0 * sim.dq, tau=np.tile(sim.tau[0], (n, 1)))
    save("zero_tau_joint1", tau=sim.tau * [0.0, 1.0])
    save("rest_joint1", q=np.column_stack([np.full(n, sim.q[0, 0]), sim.q[:, 1]]),
         dq=sim.dq * [0.0, 1.0])
    save("steady_tau_joint2", tau=np.column_stack([sim.tau[:, 0],
                                                   np.full(n, sim.tau[:, 1].mean())]))
    save("degrees", q=np.rad2deg(sim.q), dq=np.rad2deg(sim.dq))
    return out


def _read(path, robot):
    return read_robot_log(path, robot.joint_names)


def _sha(paths):
    return {str(p): hashlib.sha256(open(p, "rb").read()).hexdigest() for p in paths}


def _fditk(*args, inputs=()):
    """Run the CLI in this process (no interpreter start-up per call; a traceback fails
    the test); check that no input file changed."""
    from fditk.cli import main

    before = _sha(inputs)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:           # argparse's own usage errors
            code = exc.code
    assert _sha(inputs) == before, "an input file changed"
    return subprocess.CompletedProcess(list(args), code, out.getvalue(), err.getvalue())


def _refused(p, *messages):
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert p.stderr.startswith("fditk diagnose: error: "), p.stderr
    for m in messages:
        assert m in p.stderr, (m, p.stderr)


def _valid_model_file(path):
    """A model file that loads, every effect within its domain."""
    robot = load_model(path)
    assert all(e.problems() == [] for e in robot.effects)
    return robot


# ------------------------------------------------------------------ unexcited logs (API)
def test_no_torque_or_no_motion_is_an_error(logs, r2):
    """Nothing can be claimed from a log without torques or without motion: an error (a
    "no effect is missing" would read as "the model is right")."""
    with pytest.raises(DiagnosisError, match="every torque column is zero .*nothing can be "
                                             "claimed about any effect"):
        diagnose_logs(r2, _read(logs["zero_tau"], r2))
    with pytest.raises(DiagnosisError, match="no joint moves .*nothing can be claimed"):
        diagnose_logs(r2, _read(logs["constant"], r2))
    assert issubclass(DiagnosisError, ValueError) and issubclass(DiagnosisError,
                                                                 fditk.FditkError)


def test_a_joint_without_torque_excites_nothing_on_it(logs, r2):
    res = diagnose_logs(r2, _read(logs["zero_tau_joint1"], r2))
    d = res.to_dict()
    json.dumps(d, allow_nan=False)
    on1 = {(u["effect"], u["joint"]) for u in d["unexcited"]}
    # every candidate acting on joint1 (the payload acts on all joints) is unexcited
    assert {("viscous_friction", "joint1"), ("armature", "joint1"), ("torque_bias", "joint1"),
            ("actuator_gain", "joint1"), ("payload", None)} <= on1
    assert all("joint1" not in f.effect.joints and f.effect.name != "payload"
               for f in res.effects)
    assert any(n.startswith("the log does not excite") and "torque of joint1 is zero" in n
               and "nothing can be claimed" in n for n in res.notes)
    assert d["excitation"]["joint1"]["torque_zero"] and not d["excitation"]["joint2"][
        "torque_zero"]
    # joint2's friction is still found, and the dead joint is not "a residual no effect
    # describes"
    (f,) = res.effects
    assert (f.effect.name, f.effect.joint) == ("viscous_friction", "joint2")
    assert f.effect.values["fv"] == pytest.approx(2.0, rel=0.02)
    assert "joint1" not in res.unexplained


def test_a_joint_at_rest_and_a_steady_torque(logs, r2):
    res = diagnose_logs(r2, _read(logs["rest_joint1"], r2))
    un = {(u["effect"], u["joint"]): u["reason"] for u in res.to_dict()["unexcited"]}
    for name in ("viscous_friction", "coulomb_friction", "armature"):
        assert "joint1 does not move" in un[(name, "joint1")]
    assert not any(f.effect.joint == "joint1" and f.effect.name in
                   ("viscous_friction", "coulomb_friction", "stribeck_friction", "armature")
                   for f in res.effects)
    assert not res.excitation["joint1"]["moves"] and res.excitation["joint2"]["moves"]
    res = diagnose_logs(r2, _read(logs["steady_tau_joint2"], r2))
    un = {(u["effect"], u["joint"]): u["reason"] for u in res.to_dict()["unexcited"]}
    assert "does not vary" in un[("actuator_gain", "joint2")]
    assert not any(f.effect.name == "actuator_gain" for f in res.effects)


def test_a_regressor_that_is_zero_is_unexcited(logs, r2):
    """A user effect whose regressor vanishes on the log (a force only above 5 rad/s) is
    reported as unexcited, not fitted."""
    import casadi as ca

    try:
        fditk.register_effect("fast_drag", ["a"], force=lambda qi, dqi, ti, q, dq, p:
                              p[0] * ca.fmax(ca.fabs(dqi) - 5.0, 0))
        res = diagnose_logs(r2, _read(logs["good"], r2),
                            candidates=["viscous_friction", "fast_drag"])
        un = {(u["effect"], u["joint"]): u["reason"] for u in res.unexcited}
        assert un[("fast_drag", "joint1")] == "its regressor is zero throughout this log"
        assert [f.effect.name for f in res.effects] == ["viscous_friction"]
    finally:
        fditk.EFFECTS.pop("fast_drag", None)


# ------------------------------------------------------------ fits outside their domain
@pytest.mark.parametrize("own, candidate, words", [
    (lambda j: fditk.ViscousFriction(j[1], fv=3.0), "viscous_friction@joint2", "fv = -"),
    (lambda j: fditk.Armature(j[0], inertia=1.0), "armature@joint1", "inertia = -"),
    (lambda j: fditk.Payload(mass=2.0, com=[0.1, 0.0, 0.0]), "payload", "mass = -"),
])
def test_a_fit_outside_its_domain_is_a_finding_not_an_effect(tmp_path, logs, r2, own,
                                                            candidate, words):
    """The model carries too much friction, armature or payload: the fit would need a
    negative one. It is reported as a finding, never as an effect, never saved.  (Without
    the link corrections: with them, too heavy a payload is a lighter last link, below.)"""
    robot = r2.with_effects(own(r2.joint_names))
    res = diagnose_logs(robot, _read(logs["good"], r2), links=False)
    d = res.to_dict()
    json.dumps(d, allow_nan=False)
    (o,) = [o for o in d["outside_domain"] if o["candidate"] == candidate]
    assert words in o["problem"] and "valid range" in o["problem"]
    assert 0.0 <= o["explained_fraction"] <= 1.0
    assert any(n.startswith(f"a fit of {candidate} needs a value outside its domain")
               for n in res.notes)
    assert all(e.problems() == [] for e in res.improved_robot.effects)
    assert all(f.effect.label != candidate for f in res.effects)
    back = _valid_model_file(save_model_of(res, tmp_path / "m.toml"))
    assert len(back.effects) == len(res.improved_robot.effects)
    for f in d["effects"]:
        assert 0.0 <= f["explained_fraction"] <= 1.0


def test_too_heavy_a_payload_is_a_lighter_last_link_with_the_default_candidates(logs, r2):
    """The payload message's own advice ("a model heavier than the robot needs lighter
    links"), taken by the default diagnosis: the last link's correction removes the excess
    2 kg at its centre of mass (x = 0.1 m in the link's frame), the residual falls to the
    noise, and the corrected body stays physical."""
    from fditk.model.effects_inertial import body_parameters, pseudo_inertia_min_eig

    robot = r2.with_effects(fditk.Payload(mass=2.0, com=[0.1, 0.0, 0.0]))
    res = diagnose_logs(robot, _read(logs["good"], r2))
    (link,) = [e for e in res.improved_robot.effects if e.name == "link_inertia"
               and e.joint == r2.joint_names[-1]]
    v = link.values
    assert v["mass"] == pytest.approx(-2.0, abs=0.1)
    assert v["first_moment"][0] == pytest.approx(-0.2, abs=0.02)        # -2 kg * 0.1 m
    assert np.all(res.rms_after < 0.05 * res.rms_before)
    body = body_parameters(r2, r2.joint_names[-1]) + np.array(link.to_linear(v))
    assert pseudo_inertia_min_eig(body) >= -1e-9
    assert not any(o["candidate"] == "payload" for o in res.outside_domain)


def test_too_much_friction_in_the_model_names_the_corrected_value(logs, r2):
    robot = r2.with_effects(fditk.ViscousFriction("joint2", fv=3.0))
    res = diagnose_logs(robot, _read(logs["good"], r2))
    (o,) = [o for o in res.outside_domain if o["candidate"] == "viscous_friction@joint2"]
    fix = o["model_correction"]
    assert fix["parameter"] == "fv" and fix["model_value"] == 3.0
    assert fix["value"] == pytest.approx(2.0, rel=0.02)      # the truth
    assert any("the model's own viscous_friction@joint2 is too large" in n for n in res.notes)


# ------------------------------------------------ domains on every way a model is given
@pytest.mark.parametrize("make, match", [
    (lambda: fditk.ViscousFriction("joint2", fv=-1), "fv = -1 < 0, but friction must oppose"),
    (lambda: fditk.Armature("joint1", inertia=-4.3), "inertia = -4.3 < 0, but a reflected"),
    (lambda: fditk.Payload(mass=-1.2), "mass = -1.2 must be > 0"),
    (lambda: fditk.Payload(mass=0.0), "mass = 0 must be > 0"),
    (lambda: fditk.make_effect("actuator_gain", "joint1", gain=-1), "gain = -1 must be > 0"),
    (lambda: fditk.CoulombFriction("joint1", fc=float("nan")), "fc = nan must be finite"),
])
def test_constructors_enforce_the_domains(make, match):
    with pytest.raises(EffectError, match=match):
        make()


def test_with_effects_save_model_and_specs_enforce_the_domains(tmp_path, r2):
    e = fditk.Armature("joint1", inertia=0.5)
    e.values["inertia"] = -4.3                      # changed after construction
    with pytest.raises(EffectError, match="inertia = -4.3 < 0"):
        r2.with_effects(e)
    ok = r2.with_effects(fditk.Armature("joint1", inertia=0.5))
    ok.effects[0].values["inertia"] = -4.3
    with pytest.raises(EffectError, match="cannot write a model file with armature@joint1: "
                                          "inertia = -4.3 < 0"):
        save_model(ok, tmp_path / "m.toml")
    assert not (tmp_path / "m.toml").exists()
    with pytest.raises(EffectError, match="inertia = -4.3"):
        model_toml(ok)
    for spec, match in (("viscous_friction@joint2=-1", "fv = -1 < 0"),
                        ("payload=-1.2", "mass = -1.2 must be > 0"),
                        ("payload", "mass = 0 must be > 0"),
                        ("armature@joint1=-4.3", "inertia = -4.3 < 0")):
        with pytest.raises(EffectError, match=f"effect spec '{spec}': .*{match}"):
            parse_effect_spec(spec, r2)


@pytest.mark.parametrize("entry, match", [
    ('effect = "payload"\nmass = -1.2\n', r"entry 1 \(payload\): mass = -1.2 must be > 0"),
    ('effect = "armature"\njoint = "joint1"\ninertia = -4.3\n',
     r"entry 1 \(armature@joint1\): inertia = -4.3 < 0"),
])
def test_model_files_enforce_the_domains(tmp_path, entry, match):
    f = tmp_path / "m.toml"
    f.write_text(f'[robot]\nsource = "planar_2r"\n[[effects]]\n{entry}')
    with pytest.raises(ModelFileError, match=match):
        load_model(f)


# ------------------------------------------------------------ validation log, degrees
def test_validation_log_of_other_joints_and_logs_in_degrees(logs, r2):
    good = _read(logs["good"], r2)
    with pytest.raises(DiagnosisError, match=r"validate=.*ur5_hidden_effects.csv: the "
                                             r"validation log lacks the joints \['joint1', "
                                             r"'joint2'\]"):
        diagnose_logs(r2, good, validate=read_robot_log(UR5_LOG))
    extra = read_robot_log(logs["good"])
    extra = RobotLog(extra.t, np.hstack([extra.q, extra.q[:, :1]]),
                     np.hstack([extra.dq, extra.dq[:, :1]]),
                     np.hstack([extra.tau, extra.tau[:, :1]]), ["joint1", "joint2", "joint3"],
                     path="three.csv")
    with pytest.raises(DiagnosisError, match=r"has joints \['joint3'\] that the logs fitted do "
                                             "not have"):
        diagnose_logs(r2, good, validate=extra)
    deg = _read(logs["degrees"], r2)
    with pytest.raises(LogFormatError, match="looks like it holds degrees"):
        diagnose_logs(r2, deg)
    with pytest.raises(LogFormatError, match="looks like it holds degrees"):
        diagnose_logs(r2, good, validate=deg)


# ------------------------------------------------------------------------------ CLI
@pytest.mark.slow
def test_cli_refuses_what_cannot_be_diagnosed(tmp_path, logs):
    """Exit 2 with the message, no traceback, inputs unchanged, no output written."""
    out, js = tmp_path / "m.toml", tmp_path / "d.json"
    for name, words in (("zero_tau", ["every torque column is zero", "nothing can be claimed"]),
                        ("constant", ["no joint moves", "nothing can be claimed"]),
                        ("degrees", ["degrees", "q_joint1"])):
        p = _fditk("diagnose", logs[name], "--robot", "planar_2r", "--save-model", out,
                   "--json", js, inputs=[logs[name]])
        _refused(p, *words)
        assert not out.exists() and not js.exists()
    p = _fditk("diagnose", logs["good"], "--robot", "planar_2r", "--validate", UR5_LOG,
               inputs=[logs["good"], UR5_LOG])
    _refused(p, "--validate", "lacks the joints ['joint1', 'joint2']")
    p = _fditk("diagnose", logs["good"], "--robot", "planar_2r", "--validate", logs["degrees"],
               inputs=[logs["good"], logs["degrees"]])
    _refused(p, "degrees")
    p = _fditk("diagnose", logs["good"], "--robot", "planar_2r", "--effects", ",",
               inputs=[logs["good"]])
    _refused(p, "--effects ',' names no effect")


@pytest.mark.slow
def test_cli_domains_of_add_and_model_files(tmp_path, logs):
    for spec, words in (("viscous_friction@joint2=-1", "fv = -1 < 0, but friction"),
                        ("armature@joint1=-4.3", "inertia = -4.3 < 0"),
                        ("payload=-1.2", "mass = -1.2 must be > 0")):
        p = _fditk("diagnose", logs["good"], "--robot", "planar_2r", "--add", spec,
                   inputs=[logs["good"]])
        _refused(p, "--add", words)
    for entry, words in (('effect = "payload"\nmass = -1.2\n', "mass = -1.2 must be > 0"),
                         ('effect = "armature"\njoint = "joint1"\ninertia = -4.3\n',
                          "inertia = -4.3 < 0")):
        m = tmp_path / "bad.toml"
        m.write_text(f'[robot]\nsource = "planar_2r"\n[[effects]]\n{entry}')
        p = _fditk("diagnose", logs["good"], "--model", m, inputs=[logs["good"], m])
        _refused(p, "bad.toml", words)


@pytest.mark.slow
def test_cli_unexcited_and_outside_domain_are_reported_not_saved(tmp_path, logs):
    out, js = tmp_path / "m.toml", tmp_path / "d.json"
    p = _fditk("diagnose", logs["zero_tau_joint1"], "--robot", "planar_2r", "--save-model", out,
               "--json", js, inputs=[logs["zero_tau_joint1"]])
    assert p.returncode == 0, p.stderr
    d = json.loads(js.read_text())
    assert ("armature", "joint1") in {(u["effect"], u["joint"]) for u in d["unexcited"]}
    assert "the log does not excite" in p.stdout and "nothing can be claimed" in p.stdout
    robot = _valid_model_file(out)
    assert all("joint1" not in e.joints and e.name != "payload" for e in robot.effects)
    out.unlink()
    # joint1 at rest: its friction and armature are unexcited, said in the JSON
    p = _fditk("diagnose", logs["rest_joint1"], "--robot", "planar_2r", "--json", js, "--force",
               inputs=[logs["rest_joint1"]])
    assert p.returncode == 0, p.stderr
    d = json.loads(js.read_text())
    assert {("viscous_friction", "joint1"), ("armature", "joint1")} <= {
        (u["effect"], u["joint"]) for u in d["unexcited"]}
    assert d["excitation"]["joint1"]["moves"] is False
    assert not any(f["effect"] in ("viscous_friction", "armature") and f["joints"] == ["joint1"]
                   for f in d["effects"])
    # too much friction added by hand on joint2 (the log has fv = 2): an added effect is
    # checked, not trusted: the log's estimate is said and saved instead
    p = _fditk("diagnose", logs["good"], "--robot", "planar_2r", "--add",
               "viscous_friction@joint2=3", "--save-model", out, "--json", js, "--force",
               inputs=[logs["good"]])
    assert p.returncode == 0, p.stderr
    d = json.loads(js.read_text())
    (chk,) = d["checked"]
    assert d["effects"] == [] and chk["fits"] is False
    assert chk["estimated"]["fv"] == pytest.approx(2.0, rel=0.05)
    assert "the added viscous_friction@joint2 (fv=3) does not fit this log" in p.stdout
    robot = _valid_model_file(out)
    ((name, fv),) = [(e.name, e.values["fv"]) for e in robot.effects]
    assert name == "viscous_friction" and fv == pytest.approx(2.0, rel=0.05)


def test_options_outside_their_ranges(logs, r2):
    good = _read(logs["good"], r2)
    for kw, match in ((dict(folds=1), r"folds=1 is outside its range \(an integer >= 3\)"),
                      (dict(alpha=1.5), r"alpha=1.5 is outside its range \(0, 1\)"),
                      (dict(alpha=float("nan")), r"alpha=nan is outside"),
                      (dict(collinearity=0), r"collinearity=0 is outside its range \(0, 1\]"),
                      (dict(max_effects=0), r"max_effects=0 is outside"),
                      (dict(method="rk4"), "method='rk4' is not one of"),
                      (dict(candidates=[]), r"candidates=\[\] names no effect")):
        with pytest.raises(DiagnosisError, match=match):
            diagnose_logs(r2, good, **kw)
    with pytest.raises(DiagnosisError, match="is not a RobotLog"):
        diagnose_logs(r2, [good, "log.csv"])


def test_no_candidate_excited_says_so(logs, r2):
    """Only an actuator gain is tried, on a log whose joint-2 torque is steady and whose
    joint-1 torque is zero: nothing is claimed, and it does not say "consistent with noise"."""
    lg = _read(logs["steady_tau_joint2"], r2)
    lg = RobotLog(lg.t, lg.q, lg.dq, lg.tau * [0.0, 1.0], lg.joints, path=lg.path)
    res = diagnose_logs(r2, lg, candidates=["actuator_gain"])
    assert res.effects == [] and len(res.unexcited) == 2
    assert any("excites none of the candidate effects" in n for n in res.notes)
    assert not any("consistent with noise" in n for n in res.notes)


def test_a_model_effect_the_log_does_not_show_is_named(logs, r2):
    """The model has an armature (1 kg m²) the robot lacks: the fit would need -1, and the
    finding says the model's own armature is not there."""
    robot = r2.with_effects(fditk.Armature("joint1", inertia=1.0))
    res = diagnose_logs(robot, _read(logs["good"], r2))
    (o,) = [o for o in res.outside_domain if o["candidate"] == "armature@joint1"]
    assert o["model_correction"] == {"effect": "armature@joint1", "parameter": "inertia",
                                     "model_value": 1.0, "value": None}
    assert any("the log shows no armature@joint1 (inertia = 1 in the model): remove it" in n
               for n in res.notes)


# ------------------------------------------------ round trip: every model file written loads
@pytest.mark.slow
def test_every_model_file_diagnose_writes_loads_in_every_command(tmp_path, logs, r2, capsys):
    """Over all the diagnosis test logs (those that can be diagnosed), with the model with
    and without effects of its own: the model file diagnose writes loads, passes the domain
    checks, and `residual`, `detect` and `diagnose` run with it."""
    from fditk.cli import main

    models = [r2, r2.with_effects(fditk.Payload(mass=2.0, com=[0.1, 0.0, 0.0]))]
    written = 0
    for name, path in logs.items():
        for k, robot in enumerate(models):
            try:
                res = diagnose_logs(robot, _read(path, r2))
            except (DiagnosisError, fditk.LogFormatError):
                continue               # refused logs write nothing (tested above)
            m = save_model_of(res, tmp_path / f"{name}_{k}.toml")
            back = _valid_model_file(m)
            assert [e.label for e in back.effects] == [e.label for e in
                                                       res.improved_robot.effects]
            written += 1
            if k == 0 and name == "good":
                for cmd in (["residual", str(path), "--model", str(m)],
                            ["detect", str(path), "--model", str(m), "--nominal-until", "5"],
                            ["diagnose", str(path), "--model", str(m), "--effects",
                             "viscous_friction"]):
                    assert main(cmd) == 0, (cmd, capsys.readouterr().err)
    assert written >= 4

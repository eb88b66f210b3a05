"""Every reader of a file fditk is handed, fed truncated, bit-flipped and wrongly-typed
versions of a good file (hypothesis): each either reads it or raises an
:class:`~fditk.errors.FditkError` naming the file, never another exception (a traceback
from the command line).

Readers: CSV, Parquet and Feather logs, ROS 2 bags, model files, observer-bank files,
FMU archives (their checks and model description; a damaged binary is never loaded here:
that is ``test_fmu.py``'s garbage-binary case, in a subprocess), diagnosis JSON for
``fditk excite --from``."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from hypothesis import HealthCheck, given, settings      # the test extra (pyproject.toml)
from hypothesis import strategies as st

from fditk.errors import FditkError

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "examples" / "data" / "planar_2r_faults.csv"
FUZZ = settings(max_examples=30, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


def damage():
    """A damage of a byte string: cut it, flip bits in it, or overwrite a span with junk."""
    cut = st.floats(0.0, 1.0).map(lambda f: ("cut", f))
    flip = st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 7)), min_size=1,
                    max_size=8).map(lambda fl: ("flip", fl))
    junk = st.tuples(st.floats(0.0, 1.0), st.binary(min_size=1, max_size=64)).map(
        lambda j: ("junk", j))
    return st.one_of(cut, flip, junk)


def apply(data: bytes, how) -> bytes:
    kind, arg = how
    if not data:
        return data
    if kind == "cut":
        return data[:int(arg * len(data))]
    b = bytearray(data)
    if kind == "flip":
        for where, bit in arg:
            b[min(int(where * len(b)), len(b) - 1)] ^= 1 << bit
        return bytes(b)
    where, junk = arg
    k = min(int(where * len(b)), len(b) - 1)
    b[k:k + len(junk)] = junk
    return bytes(b)


def refuses_cleanly(read, path):
    """``read(path)`` reads it or raises a FditkError that names the file."""
    try:
        read(path)
    except FditkError as exc:
        assert path.name in str(exc), str(exc)


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    """One good file of every kind."""
    import fditk
    from fditk.io.arrow import write_robot_log

    root = tmp_path_factory.mktemp("seeds")
    log = fditk.read_robot_log(LOG)
    short = fditk.RobotLog(log.t[:400], log.q[:400], log.dq[:400], log.tau[:400], log.joints,
                           {}, "", 1.7e9)
    out = {"csv": root / "log.csv", "parquet": root / "log.parquet",
           "feather": root / "log.feather"}
    write_robot_log(out["csv"], short)
    write_robot_log(out["parquet"], short)
    write_robot_log(out["feather"], short)
    out["toml"] = root / "m.toml"
    out["toml"].write_text('[robot]\nsource = "planar_2r"\nlock = []\n\n[[effects]]\n'
                           'effect = "viscous_friction"\njoint = "joint2"\nfv = 0.5  # N m s\n'
                           '\n[[effects]]\neffect = "payload"\nmass = 1.0\n'
                           'com = [0.0, 0.0, 0.05]\n')
    from test_bags import write_bag

    out["bag"] = write_bag(root / "log.mcap", n=60, shuffle=False)
    from fditk.bank import ObserverBank
    from test_cosim_bank_bad_input import _train

    bank = ObserverBank(n_centers=3, input_dynamics="none", learning="batch").fit(_train())
    out["bank"] = bank.save(root / "bank.npz")
    from fditk.fmu.export import export_robot_fmu

    out["fmu"] = export_robot_fmu(fditk.load_robot("planar_2r"), root / "p.fmu")
    out["json"] = root / "d.json"
    out["json"].write_text(json.dumps({"robot": "planar_2r", "effects": [
        {"effect": "coulomb_friction", "joints": ["joint2"],
         "confused_with": ["torque_bias@joint2"]}],
        "excitation": {"joint2": {"moves": True, "reverses": False}}}))
    return out


def _readers():
    import fditk
    from fditk.bank import ObserverBank
    from fditk.fmu.stepping import _read_description
    from fditk.model.modelfile import load_model

    def excite_json(path):
        from fditk.design import effects_from_diagnosis

        try:
            data = json.loads(path.read_bytes().decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            return                           # the command names it (test_excite.py)
        try:
            effects_from_diagnosis(data, fditk.load_robot("planar_2r"))
        except FditkError as exc:
            raise type(exc)(f"{path.name}: {exc}") from None

    return {"csv": fditk.read_robot_log, "parquet": fditk.read_robot_log,
            "feather": fditk.read_robot_log, "toml": load_model,
            "bank": ObserverBank.load, "fmu": lambda p: _read_description(Path(p)),
            "json": excite_json}


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["csv", "parquet", "feather", "toml", "bank", "fmu", "json"])
def test_damaged_files_are_read_or_refused_by_name(seeds, tmp_path, kind):
    read = _readers()[kind]
    good = seeds[kind].read_bytes()
    read(seeds[kind])                        # the seed itself reads

    @FUZZ
    @given(how=damage())
    def check(how):
        f = tmp_path / seeds[kind].name
        f.write_bytes(apply(good, how))
        refuses_cleanly(read, f)
    check()


@pytest.mark.slow
def test_damaged_bags_are_read_or_refused_by_name(seeds, tmp_path):
    import fditk

    files = sorted(p for p in seeds["bag"].rglob("*") if p.is_file())
    data = max(files, key=lambda p: p.stat().st_size)        # the .mcap with the messages

    @FUZZ
    @given(how=damage())
    def check(how):
        bag = tmp_path / "bag"
        shutil.rmtree(bag, ignore_errors=True)
        shutil.copytree(seeds["bag"], bag)
        target = bag / data.relative_to(seeds["bag"])
        target.write_bytes(apply(data.read_bytes(), how))
        refuses_cleanly(fditk.read_robot_log, bag)
    check()


_VALUES = st.one_of(st.none(), st.booleans(), st.integers(-10 ** 30, 10 ** 30),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                    st.lists(st.integers(-3, 3), max_size=4),
                    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2))


@pytest.mark.slow
def test_wrongly_typed_model_files_are_refused_by_name(tmp_path):
    """Each key of a model file given a value of any TOML type."""
    from fditk.model.modelfile import load_model

    def toml(v):
        if v is None:
            return None
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return "nan" if v != v else ("inf" if v == float("inf") else
                                         "-inf" if v == -float("inf") else repr(v))
        if isinstance(v, (int, str)):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(toml(x) for x in v) + "]"
        return "{" + ", ".join(f"{json.dumps(k)} = {toml(x)}" for k, x in v.items()) + "}"

    @FUZZ
    @given(key=st.sampled_from(["source", "lock", "effect", "joint", "fv", "mass", "com"]),
           value=_VALUES)
    def check(key, value):
        entries = {"source": '"planar_2r"', "lock": "[]", "effect": '"payload"',
                   "joint": '"joint2"', "fv": "0.5", "mass": "1.0", "com": "[0.0, 0.0, 0.1]"}
        text = toml(value)
        if text is None:
            entries.pop(key)
        else:
            entries[key] = text
        body = "[robot]\n" + "".join(f"{k} = {entries[k]}\n" for k in ("source", "lock")
                                     if k in entries)
        body += "[[effects]]\n" + "".join(f"{k} = {entries[k]}\n" for k in
                                          ("effect", "joint", "fv", "mass", "com")
                                          if k in entries)
        f = tmp_path / "m.toml"
        f.write_text(body)
        refuses_cleanly(load_model, f)
    check()


@pytest.mark.slow
def test_wrongly_typed_bank_metadata_is_refused_by_name(seeds, tmp_path):
    """Each metadata key of a bank file given a value of another JSON type."""
    from fditk.bank import ObserverBank

    with np.load(seeds["bank"]) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(bytes(arrays.pop("meta")).decode())

    @FUZZ
    @given(key=st.sampled_from(sorted(meta)), value=_VALUES)
    def check(key, value):
        import io

        m = dict(meta, **{key: value})
        buf = io.BytesIO()
        np.savez(buf, meta=np.frombuffer(json.dumps(m).encode(), np.uint8), **arrays)
        f = tmp_path / "bank.npz"
        f.write_bytes(buf.getvalue())
        refuses_cleanly(ObserverBank.load, f)
    check()

"""A user's own effect reaches every command: ``fditk --plugin`` and the ``fditk.effects``
entry point (issue 21)."""
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fditk.errors import EffectError
from fditk.model.plugins import load_effect_plugins

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "examples" / "data" / "planar_2r_faults.csv"

PLUGIN = '''
import casadi as ca
import fditk

fditk.register_effect("{name}", ["a"], units={{"a": "N m"}},
                      domains={{"a": fditk.Domain(0.0, 5.0)}},
                      force=lambda qi, dqi, ti, q, dq, p: p[0] * ca.sin(6 * qi))
'''

MODEL = '''# fditk model file

[robot]
source = "planar_2r"
lock = []

[[effects]]
effect = "{name}"
joint = "joint1"
a = {a}  # N m
'''


def _run(args, env=None):
    return subprocess.run([sys.executable, "-m", "fditk.cli", *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=300)


def _sha(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.mark.slow
def test_plugin_file_makes_a_model_with_a_user_effect_load_in_the_cli(tmp_path):
    plugin = tmp_path / "my_effects.py"
    plugin.write_text(PLUGIN.format(name="ripple_cli"))
    model = tmp_path / "model.toml"
    model.write_text(MODEL.format(name="ripple_cli", a=0.5))
    before = _sha(model)
    # without the plugin the model file names an effect nobody registered
    p = _run(["residual", LOG, "--model", model, "--json", tmp_path / "a.json"])
    assert p.returncode == 2 and "ripple_cli" in p.stderr and "Traceback" not in p.stderr
    p = _run(["--plugin", plugin, "residual", LOG, "--model", model,
              "--json", tmp_path / "b.json"])
    assert p.returncode == 0, p.stderr
    out = json.loads((tmp_path / "b.json").read_text())
    assert out["residual_rms"]
    # the user's force changes the residual: 0.5 sin(6 q1) is now part of the model
    p = _run(["residual", LOG, "--robot", "planar_2r", "--json", tmp_path / "c.json"])
    assert p.returncode == 0, p.stderr
    plain = json.loads((tmp_path / "c.json").read_text())
    assert out["residual_rms"] != plain["residual_rms"]
    # the domain the plugin declares is checked on load
    bad = tmp_path / "bad.toml"
    bad.write_text(MODEL.format(name="ripple_cli", a=-1.0))
    p = _run(["--plugin", plugin, "residual", LOG, "--model", bad])
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "a" in p.stderr and "bad.toml" in p.stderr
    assert _sha(model) == before


def test_entry_point_plugin_is_loaded(tmp_path, monkeypatch):
    """A package that declares ``[project.entry-points."fditk.effects"]`` is found."""
    pkg = tmp_path / "site"
    pkg.mkdir()
    (pkg / "ep_effects.py").write_text(PLUGIN.format(name="ripple_ep"))
    dist = pkg / "ep_effects-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: ep-effects\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[fditk.effects]\nripple = ep_effects\n")
    monkeypatch.syspath_prepend(str(pkg))
    from fditk.model.effects import EFFECTS
    try:
        assert load_effect_plugins() == ["ripple_ep"]
        assert "ripple_ep" in EFFECTS
        assert load_effect_plugins() == []          # loading twice registers nothing new
    finally:
        EFFECTS.pop("ripple_ep", None)
        sys.modules.pop("ep_effects", None)


def test_bad_plugins_are_refused_by_name(tmp_path):
    with pytest.raises(EffectError, match="'no_such_module_xyz' cannot be imported"):
        load_effect_plugins(["no_such_module_xyz"])
    with pytest.raises(EffectError, match="no such file"):
        load_effect_plugins([str(tmp_path / "missing.py")])
    broken = tmp_path / "broken.py"
    broken.write_text("raise RuntimeError('boom')\n")
    with pytest.raises(EffectError, match="failed while loading: RuntimeError: boom"):
        load_effect_plugins([str(broken)])
    assert load_effect_plugins([]) == []


def test_cli_plugin_error_is_a_clean_exit(tmp_path):
    p = _run(["--plugin", "no_such_module_xyz", "robots"],
             env=dict(os.environ, PYTHONPATH=str(tmp_path)))
    assert p.returncode == 2
    assert "cannot be imported" in p.stderr and "Traceback" not in p.stderr

"""The soft trunk FMU's physical parameters are tunable: set one, and the FMU follows the
direct simulation with that parameter (issue 19)."""
import dataclasses

import fmpy
import numpy as np

from fditk.fmu.stepping import FMUPlant


def test_trunk_fmu_parameters_are_tunable_with_units(tmp_path):
    from fditk_models import soft_trunk as st

    path = st.export_fmu(tmp_path / "trunk.fmu")
    md = fmpy.read_model_description(str(path))
    params = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
    assert set(st.DYNAMIC_UNITS) <= set(params)
    assert params["k_x"].variability == "tunable" and float(params["k_x"].start) == 20.0
    units = {v.name: (v.declaredType.unit if v.declaredType else v.unit) for v in params.values()}
    assert units["G_b"] == "N/kPa"
    t, u = st.excitation(3.0, 100.0, rng=5)
    stiff = dataclasses.replace(st.TrunkParams(), k_x=35.0, tau_p=0.05)
    ref = st.simulate_trunk(t, u, params=stiff, noise=False)
    plain = st.simulate_trunk(t, u, noise=False)
    assert np.abs(ref["state"] - plain["state"]).max() > 1e-3   # the change is visible
    plant = FMUPlant(path)
    try:
        plant.set(["k_x", "tau_p"], [35.0, 0.05])
        plant.set_state(ref["state"][0])
        X = [plant.x.copy()]
        for k in range(len(t) - 1):
            plant.set([f"u_{i}" for i in st.INPUTS], u[k])
            X.append(plant.step(t[k + 1] - t[k], substeps=10).copy())
    finally:
        plant.close()
    np.testing.assert_allclose(np.array(X), ref["state"], rtol=1e-9, atol=1e-12)

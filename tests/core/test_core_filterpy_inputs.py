"""filterpy's bank on models with known inputs (E16): KalmanFilter.predict(u) with B = [b; 0]
on the augmented state and update(z - d u), against FilterBank.run(z, u=u)."""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("filterpy")

from hums_mmae.bench.core import input_response, run_filterpy  # noqa: E402
from hums_mmae.core.bank import FilterBank  # noqa: E402


def _with_inputs(model, rng, p=2, scale=0.3):
    n_ph, n, m = model.n_phases, model.n_states, model.n_channels
    return dataclasses.replace(model, inputs=tuple(f"u{i}" for i in range(p)),
                               b=scale * rng.standard_normal((n_ph, n, p)),
                               d=scale * rng.standard_normal((n_ph, m, p)))


@pytest.mark.parametrize("seed", [0, 1])
def test_filterpy_with_known_inputs_agrees_with_the_bank(random_model, simulate, seed):
    rng = np.random.default_rng(seed)
    models = [_with_inputs(random_model(rng, n_phases=5, n=n, m=2, name=f"m{j}",
                                        correlated=False, r_scale=5.0), rng)
              for j, n in enumerate((2, 3, 3))]
    n = 30
    u = rng.standard_normal((n, 2))
    z = simulate(dataclasses.replace(models[1], b=0 * models[1].b, d=0 * models[1].d), 1, n, rng)
    z = z + input_response(models[1], u)[None]          # data of hypothesis 1 with its inputs
    ours = FilterBank(models, p_min=0.0, gains="riccati").run(z, u=u[None])
    theirs = run_filterpy(models, z[0], u=u)
    assert theirs.min() > 1e-250                         # no underflow in filterpy's products
    np.testing.assert_allclose(ours.prob[0], theirs, rtol=1e-9, atol=1e-14)
    # the inputs matter: filterpy without them gives other probabilities
    assert np.abs(run_filterpy(models, z[0], u=0 * u) - theirs).max() > 1e-3

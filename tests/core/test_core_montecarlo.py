"""Monte-Carlo cell: determinism, early stop, statistics."""

import numpy as np
import pytest

from hums_mmae.core.bank import FilterBank
from hums_mmae.core.errors import DimensionError, ParameterError
from hums_mmae.core.model import DiscreteModel
from hums_mmae.core.montecarlo import agresti_coull_se, batch_seed, monte_carlo_cell

N = 8


def _models(offsets, r=1.0):
    phase = np.arange(N) * 2 * np.pi / N
    return [DiscreteModel.create(phi=[[0.5]], h=[[1.0]], qd=[[0.01]], r=[[r]], n_phases=N,
                                 y0=(d * np.cos(phase))[:, None], name=f"d{d:g}") for d in offsets]


def _simulator(simulate, model):
    def run(n_runs, seed):
        return simulate(model, n_runs, 5 * N, np.random.default_rng(seed))
    return run


def test_cell_is_deterministic_and_stops_early_when_converged(simulate):
    models = _models([0.0, 3.0, 6.0])
    bank = FilterBank(models)
    kwargs = {"true_index": 1, "max_runs": 60, "batch": 10, "min_runs": 20, "tol": 0.05, "seed": 42}
    first = monte_carlo_cell(_simulator(simulate, models[1]), bank, **kwargs)
    second = monte_carlo_cell(_simulator(simulate, models[1]), bank, **kwargs)
    assert first.to_dict() == second.to_dict()
    assert first.converged and first.n_runs == 30  # se(30/30) = 0.040 <= 0.05 < se(20/20)
    assert first.identified_counts.tolist() == [0, 30, 0]
    assert first.p_d == 1.0 and first.p_i == 1.0 and first.p_fa is None
    assert first.seeds == [batch_seed(42, 0), batch_seed(42, 1), batch_seed(42, 2)]
    other = monte_carlo_cell(_simulator(simulate, models[1]), bank, **{**kwargs, "seed": 43})
    assert other.seeds != first.seeds
    np.testing.assert_allclose(first.mean_q.sum(), 1.0)


def test_ambiguous_cell_runs_to_max_runs_unconverged(simulate):
    models = _models([0.0, 0.2], r=4.0)  # nearly indistinguishable in 5 revolutions
    result = monte_carlo_cell(_simulator(simulate, models[0]), FilterBank(models), true_index=0,
                              max_runs=40, batch=20, min_runs=20, tol=0.03, seed=1)
    assert result.n_runs == 40 and not result.converged
    assert result.identified_counts.sum() == 40 and 0 < result.p_fa < 1
    assert result.p_fa == result.identified_counts[1] / 40 and result.p_d is None
    assert result.std_error == pytest.approx(agresti_coull_se(result.identified_counts.max(), 40))


def test_cell_input_errors(simulate):
    models = _models([0.0, 1.0])
    bank = FilterBank(models)
    with pytest.raises(ParameterError):
        monte_carlo_cell(_simulator(simulate, models[0]), bank, true_index=2)
    with pytest.raises(DimensionError, match="simulate returned"):
        monte_carlo_cell(lambda n, seed: np.zeros((n, 3 * N, 1)), bank, true_index=0)

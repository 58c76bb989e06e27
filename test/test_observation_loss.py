"""The observation-loss solver (dissertation §4.3.1): exits, the tau sweep, tables, the law."""
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from sdc_guidance.mca.exits import attach_exits, n_exits, set_exit_values
from sdc_guidance.mca.hybrid import solve_loss_and_recovery
from sdc_guidance.mca.jumps import DenseRecoveryJump
from sdc_guidance.mca.solver import ConvergenceError, solve_problem
from sdc_guidance.mca.transitions import build_chain, local_moments
from sdc_guidance.models.observation_loss import (ObservationLossParameters,
                                                  observation_loss_grid, observed_problem,
                                                  recovery_jump, unobserved_problem)
from sdc_guidance.models.tracking import TrackingParameters
from sdc_guidance.policy.solve import compute_observation_loss_table
from sdc_guidance.policy.table import PolicyTable
from sdc_guidance.policy.tracking_law import TrackingLaw

SMALL = TrackingParameters(n_r=21, n_phi=16)


def _small(loss=0.05, recovery=0.5, tau_max=4.0, tau_step=1.0):
    return ObservationLossParameters(SMALL, loss, recovery, tau_max=tau_max, tau_step=tau_step)


def test_exits_keep_local_consistency_and_add_up():
    """Uniformisation: the in-plane mean and covariance per step stay f dt' and g g^T dt'
    (to the chain's own O(h) term), exits take lambda dt', and every row sums to one."""
    chain = build_chain(observed_problem(_small()))
    mean0, cov0 = local_moments(chain)
    rates = [0.7, np.linspace(0.0, 2.0, chain.n_active)[None, :]]
    out = attach_exits(chain, rates)
    assert n_exits(out) == 2
    np.testing.assert_allclose(out.probability.sum(axis=-1), 1.0, atol=1e-12)
    factor = out.interval / chain.interval
    np.testing.assert_allclose(factor, 1.0 / (1.0 + (0.7 + rates[1]) * chain.interval))
    mean, cov = local_moments(out)
    # moments of in-plane displacement per unit time are unchanged
    np.testing.assert_allclose(mean / out.interval[..., None],
                               mean0 / chain.interval[..., None], rtol=1e-9, atol=1e-9)
    inplane = cov + mean[..., :, None] * mean[..., None, :]          # second moments
    inplane0 = cov0 + mean0[..., :, None] * mean0[..., None, :]
    np.testing.assert_allclose(inplane / out.interval[..., None, None],
                               inplane0 / chain.interval[..., None, None], rtol=1e-9)
    np.testing.assert_allclose(out.probability[..., -2], 0.7 * out.interval)
    np.testing.assert_allclose(out.discount_factor, np.exp(-1.0 * out.interval), rtol=1e-12)
    with pytest.raises(ValueError):
        set_exit_values(out, [np.zeros(out.n_active)])
    with pytest.raises(ValueError):
        attach_exits(chain, [-1.0])


def test_no_loss_reduces_to_continuous_observation():
    """lambda_12 = 0: the observed plane never leaves, so V(., ., 0) is the continuous value."""
    p = _small(loss=0.0)
    _, continuous = solve_problem(observed_problem(p), coarse_levels=0, tolerance=1e-10)
    solution = solve_loss_and_recovery(
        observed_problem(p), unobserved_problem(p), 0.0, p.recovery_rate, p.tau_step, p.n_tau,
        recovery_jump(p).expectation, tolerance=1e-8)
    np.testing.assert_allclose(solution.value[..., 0], continuous.value, atol=1e-7)


def _brute_force(p, jump, sweeps=4000):
    """Value iteration on the whole stacked (r, phi, tau) chain, every plane at once, with
    the exit probabilities written out from the uniformisation formulas -- no tau sweep, no
    policy iteration, no exits module."""
    seen, unseen = build_chain(observed_problem(p)), build_chain(unobserved_problem(p))
    n, K = seen.n_active, p.n_tau - 1

    def uniformise(chain, total):
        f = 1.0 / (1.0 + total * chain.interval)
        return chain.probability * f[..., None], chain.interval * f, chain.discount_factor ** f, \
            chain.step_cost * f

    P0, dt0, g0, c0 = uniformise(seen, p.loss_rate)
    Pm, dtm, gm, _ = uniformise(unseen, 1.0 / p.tau_step + p.recovery_rate)
    PK, dtK, gK, _ = uniformise(unseen, p.recovery_rate)
    V = np.zeros((K + 1, n))

    def ext(chain, v):
        return chain.extend(v)[chain.targets]
    for _ in range(sweeps):
        E = jump(seen.full_value(V[0])).reshape(K, -1)[:, seen.active]
        new = np.empty_like(V)
        q0 = c0 + g0 * (np.einsum('uam,am->ua', P0, ext(seen, V[0])) +
                        p.loss_rate * dt0 * V[1])
        new[0] = q0.min(axis=0)
        for k in range(1, K + 1):
            inplane = np.einsum('uam,am->ua', Pm if k < K else PK, ext(unseen, V[k]))
            if k < K:
                q = gm * (inplane + dtm / p.tau_step * V[k + 1] + p.recovery_rate * dtm * E[k - 1])
            else:
                q = gK * (inplane + p.recovery_rate * dtK * E[k - 1])
            new[k] = q.min(axis=0)
        change = np.max(np.abs(new - V))
        V = new
        if change < 1e-11:
            break
    return V, seen


def test_tau_sweep_matches_brute_force_value_iteration():
    """The tau sweep with warm-started plane policy iterations reaches the same fixed point as
    plain value iteration on the whole hybrid chain (here with the dense-kernel jump, so the
    jump operator is independent too)."""
    p = _small(loss=0.2, recovery=0.5, tau_max=3.0)
    dense = DenseRecoveryJump(observed_problem(p).grid, p.tracking.target_noise, p.taus[1:])
    reference, chain = _brute_force(p, dense.expectation)
    solution = solve_loss_and_recovery(
        observed_problem(p), unobserved_problem(p), p.loss_rate, p.recovery_rate, p.tau_step,
        p.n_tau, dense.expectation, tolerance=1e-9)
    assert solution.converged and solution.residual <= 1e-9
    for k in range(p.n_tau):
        np.testing.assert_allclose(solution.value[..., k].ravel()[chain.active], reference[k],
                                   atol=1e-6)


def test_fast_and_dense_jump_give_close_tables():
    """On a coarse grid the smoothing jump and the dense kernel give nearly the same value
    (the two discretise (A.1) differently: relative difference well below 1 %)."""
    p = _small(loss=0.05, recovery=0.5, tau_max=6.0)
    dense = DenseRecoveryJump(observed_problem(p).grid, p.tracking.target_noise, p.taus[1:])
    args = (observed_problem(p), unobserved_problem(p), p.loss_rate, p.recovery_rate,
            p.tau_step, p.n_tau)
    fast = solve_loss_and_recovery(*args, recovery_jump(p).expectation, tolerance=1e-8)
    slow = solve_loss_and_recovery(*args, dense.expectation, tolerance=1e-8)
    relative = np.max(np.abs(fast.value - slow.value)) / np.max(np.abs(slow.value))
    print(f'max relative difference fast vs dense jump: {relative:.2e}')
    assert relative < 0.01


def test_non_convergence_is_reported_not_hidden():
    p = _small()
    with pytest.raises(ConvergenceError, match='sweep'):
        compute_observation_loss_table(p, max_sweeps=1)
    with pytest.raises(ConvergenceError, match='policy iteration'):
        compute_observation_loss_table(p, max_plane_iterations=1)


def test_table_round_trip_and_law(tmp_path):
    p = _small()
    table = compute_observation_loss_table(p)
    assert table.grid.names == ('r', 'phi', 'tau')
    assert table.problem == 'tracking_observation_loss'
    assert table.parameters['loss_rate'] == p.loss_rate
    loaded = PolicyTable.load(table.save(tmp_path / 'loss.npz'))
    np.testing.assert_array_equal(loaded.control, table.control)
    law = TrackingLaw(loaded, 'nearest')
    assert law.anticipates_loss and law.tau_max == p.tau_max
    r, phi = table.grid.axes[0].points[5], table.grid.axes[1].points[3]
    for k, tau in enumerate(p.taus):
        assert law.command(r, phi, tau)[0] == pytest.approx(table.control[5, 3, k])
    # beyond tau_max the tau_max slice applies (reflective boundary of the solve)
    assert law.command(r, phi, 1e3)[0] == pytest.approx(table.control[5, 3, -1])
    loaded.check_parameters({'speed': 10.0, 'nominal_distance': 50.0, 'max_turn_rate': 1.0})


def test_parameters_are_validated():
    with pytest.raises(ValueError, match='whole number'):
        ObservationLossParameters(SMALL, tau_max=10.0, tau_step=3.0)
    with pytest.raises(ValueError, match='loss_rate'):
        ObservationLossParameters(SMALL, loss_rate=-1.0)
    with pytest.raises(TypeError, match='unknown'):
        ObservationLossParameters.from_flat({'loss_rate': 0.1, 'lost_rate': 0.2})
    p = ObservationLossParameters.from_flat({'n_r': 21, 'n_phi': 16, 'loss_rate': 0.05,
                                             'recovery_rate': 0.5})
    assert p.tracking.n_r == 21 and observation_loss_grid(p).shape == (21, 16, 61)


def _cli(*args, cwd):
    return subprocess.run([sys.executable, '-m', 'sdc_guidance.app.cli', *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_cli_solves_plots_and_refuses_unconverged(tmp_path, empty_table_store):
    config = {'problem': 'tracking-loss',
              'parameters': {'n_r': 21, 'n_phi': 16, 'loss_rate': 0.05, 'recovery_rate': 0.5,
                             'tau_max': 4.0, 'tau_step': 1.0},
              'solver': {'tolerance': 1e-6}, 'output': 'loss.npz'}
    (tmp_path / 'ok.yaml').write_text(yaml.safe_dump(config))
    done = _cli('solve', 'tracking-loss', '--config', 'ok.yaml', cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert 'sweeps' in done.stdout and (tmp_path / 'loss.npz').is_file()
    done = _cli('plot', 'loss.npz', '--output', 'slices.png', cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / 'slices.png').stat().st_size > 10_000

    config['solver']['max_sweeps'] = 1
    config['output'] = 'bad.npz'
    (tmp_path / 'bad.yaml').write_text(yaml.safe_dump(config))
    done = _cli('solve', 'tracking-loss', '--config', 'bad.yaml', cwd=tmp_path)
    assert done.returncode == 1
    assert 'not converged, no table written' in done.stderr
    assert not (tmp_path / 'bad.npz').exists()

    config['parameters']['tau_step'] = 3.0
    (tmp_path / 'typo.yaml').write_text(yaml.safe_dump(config))
    done = _cli('solve', 'tracking-loss', '--config', 'typo.yaml', cwd=tmp_path)
    assert done.returncode == 2 and 'tau_max' in done.stderr


def test_shipped_configs_match_builtin_tables():
    """config/tracking_loss_*.yaml describe exactly the built-in tables the tracker names."""
    from sdc_guidance.policy.defaults import BUILTIN_LOSS_TABLES
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for name, params in BUILTIN_LOSS_TABLES.items():
        suffix = name.replace('observation_loss_', '')
        with open(os.path.join(root, 'config', f'tracking_loss_{suffix}.yaml')) as f:
            config = yaml.safe_load(f)
        assert ObservationLossParameters.from_flat(config['parameters']) == params

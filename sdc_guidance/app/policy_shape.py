"""How the tracker's policy changes with the target's intensity sigma (the dissertation's open
question, ch. 8): the shipped table's problem re-solved for each sigma (the table store keeps
them) and its control map u(r, phi).  The solved policy is bang-bang (|u| = u_max in all but
a few cells), so its shape is its switching curve: for a target at bearing phi in (0, pi) to
the left, the vehicle turns left (u > 0) beyond the radius r_s(phi) and right within it.
Three numbers per sigma:

* ``switch_ahead``: r_s just off the nose (phi -> 0+), m -- how far out it starts to turn in;
* ``switch_abeam``: r_s at phi = pi/2 (the target abeam, on the circle's tangent), m;
* ``switch_behind``: r_s with the target behind (phi -> pi), m;

and ``saturated``, the fraction of cells with |u| = u_max.

``python -m sdc_guidance.app.policy_shape [--sigma 1 2.5 5 10] [--figure PATH] [--json PATH]``
writes the figure (a map per sigma and the switching curves overlaid) and prints the numbers.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

__all__ = ['DEFAULT_SIGMAS', 'plot_policy_shape', 'policy_shape', 'shape_numbers',
           'switching_curve']

DEFAULT_SIGMAS = (1.0, 2.5, 5.0, 10.0)


def policy_shape(sigmas=DEFAULT_SIGMAS, store=None) -> dict:
    """sigma -> TrackingLaw of the shipped table's problem solved for it (from the store)."""
    from sdc_guidance.sim.adaptive_twin import TableSource
    tables = TableSource.shipped(store)
    return {float(s): tables.law(float(s)) for s in sigmas}


def switching_curve(law) -> tuple:
    """(phi (n,), r_s (n,)) for the grid's bearings in (0, pi): the first radius at which
    the table's control is > 0 (NaN if none), rad and m."""
    grid = law.table.grid
    r, phi = grid.axes[0].points, grid.axes[1].points
    control = np.asarray(law.table.control, dtype=float)
    left = (phi > 0) & (phi < np.pi)
    turns_in = control[:, left] > 0
    first = np.argmax(turns_in, axis=0)
    r_s = np.where(turns_in.any(axis=0), r[first], np.nan)
    return phi[left], r_s


def shape_numbers(law) -> dict:
    """The numbers of the module docstring for one law."""
    phi, r_s = switching_curve(law)
    control = np.asarray(law.table.control, dtype=float)
    return {'switch_ahead': float(r_s[0]),
            'switch_abeam': float(r_s[np.argmin(np.abs(phi - np.pi / 2))]),
            'switch_behind': float(r_s[-1]),
            'saturated': float(np.mean(np.abs(control) >= law.max_turn_rate * (1 - 1e-9)))}


def plot_policy_shape(laws: dict, path: str) -> None:
    """The control maps (one panel per sigma) and the tangent profiles, as a PNG at ``path``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    n = len(laws)
    fig, axes = plt.subplots(1, n + 1, figsize=(3.2 * (n + 1), 3.4))
    for ax, (sigma, law) in zip(axes, laws.items()):
        grid = law.table.grid
        r, phi = grid.axes[0].points, grid.axes[1].points
        image = ax.pcolormesh(np.degrees(phi), r, np.asarray(law.table.control), cmap='RdBu_r',
                              vmin=-law.max_turn_rate, vmax=law.max_turn_rate, shading='auto')
        ax.axhline(law.table.parameters['nominal_distance'], color='k', lw=0.6, ls='--')
        ax.set_title(f'sigma = {sigma:g} m/sqrt(s)')
        ax.set_xlabel('phi, deg')
    axes[0].set_ylabel('r, m')
    fig.colorbar(image, ax=axes[n - 1], label='u, rad/s')
    ax = axes[n]
    for sigma, law in laws.items():
        phi, r_s = switching_curve(law)
        ax.plot(np.degrees(phi), r_s, label=f'sigma {sigma:g}')
    ax.axhline(next(iter(laws.values())).table.parameters['nominal_distance'], color='k',
               lw=0.6, ls='--')
    ax.set_xlabel('phi, deg')
    ax.set_ylabel('switching radius r_s, m')
    ax.legend(fontsize=7)
    ax.set_title('switching curves')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='python -m sdc_guidance.app.policy_shape',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('--sigma', type=float, nargs='+', default=list(DEFAULT_SIGMAS))
    parser.add_argument('--figure', default='')
    parser.add_argument('--json', default='')
    args = parser.parse_args(argv)
    if any(not s > 0 for s in args.sigma):
        print("argument '--sigma': every value must be > 0", file=sys.stderr)
        return 2
    laws = policy_shape(args.sigma)
    numbers = {f'{s:g}': shape_numbers(law) for s, law in laws.items()}
    print(json.dumps(numbers, indent=1))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(numbers, f, indent=1)
    if args.figure:
        plot_policy_shape(laws, args.figure)
    return 0


if __name__ == '__main__':
    sys.exit(main())

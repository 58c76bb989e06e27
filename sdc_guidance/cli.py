"""`sdc-guidance` command line: solve policy tables, plot them, run the demo, summarise bags."""
from __future__ import annotations

import argparse
import json
import sys

import yaml


def _solve(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from sdc_guidance.mca.solver import ConvergenceError
    from sdc_guidance.models.tracking import TrackingParameters, tracking_problem
    from sdc_guidance.policy.solve import compute_table

    with open(args.config) as f:
        config = yaml.safe_load(f) or {}
    if config.get('problem', args.problem) != args.problem:
        print(f"error: {args.config} describes problem {config.get('problem')!r}, "
              f'not {args.problem!r}', file=sys.stderr)
        return 2
    try:
        params = TrackingParameters(**config.get('parameters', {}))
    except (TypeError, ValueError) as exc:
        print(f'error: {args.config}: parameters: {exc}', file=sys.stderr)
        return 2
    solver = config.get('solver', {})
    tolerance = float(solver.get('tolerance', 1e-6))
    output = args.output or config.get('output', f'{args.problem}.npz')
    bar = tqdm(desc=f'solving {args.problem} ({params.n_r}x{params.n_phi}, '
                    f'{params.n_controls} controls)', unit='iter')

    def progress(iteration: int, residual: float) -> None:
        bar.update(1)
        bar.set_postfix(residual=f'{residual:.2e}', target=f'{tolerance:.0e}')

    try:
        table = compute_table(tracking_problem(params), tolerance=tolerance,
                              method=solver.get('method', 'policy_iteration'),
                              coarse_levels=int(solver.get('coarse_levels', 2)),
                              progress=progress)
    except ConvergenceError as exc:
        bar.close()
        print(f'error: not converged, no table written: {exc}', file=sys.stderr)
        return 1
    bar.close()
    path = table.save(output)
    report = table.solver
    print(f"wrote {path}: {report['method']}, {report['iterations']} iterations, residual "
          f"{report['residual']:.3g} (tolerance {tolerance:.0e}), {report['elapsed_s']:.2f} s")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from sdc_guidance.plots import plot_policy
    from sdc_guidance.policy.table import PolicyTable, PolicyTableError

    try:
        tables = [PolicyTable.load(p) for p in args.tables]
    except PolicyTableError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    print(f'wrote {plot_policy(tables, args.output)}')
    return 0


def _demo(args: argparse.Namespace) -> int:
    from sdc_guidance.demo import run_demo

    overrides = {}
    for item in args.set or []:
        name, _, value = item.partition('=')
        overrides[name] = yaml.safe_load(value)
    summary = run_demo(args.output, args.duration, overrides, args.policy_table,
                       args.domain_id)
    shown = {k: summary[k] for k in ('duration_s', 'mean_distance', 'std_distance',
                                     'min_distance', 'max_distance', 'commands_published',
                                     'commands_recorded', 'lockstep_timeouts', 'bag')}
    shown['steady'] = summary['steady']
    print(json.dumps(shown, indent=2))
    print(f"summary: {args.output}/latest/summary.json, picture: {args.output}/latest/summary.png")
    return 0


def _summarize(args: argparse.Namespace) -> int:
    from sdc_guidance.analysis.bag_series import tracking_series_from_bag
    from sdc_guidance.analysis.tracking import tracking_summary

    series = tracking_series_from_bag(args.bag, args.namespace)
    print(json.dumps(tracking_summary(series, args.nominal_distance, args.steady_start),
                     indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='sdc-guidance', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)

    solve = sub.add_parser('solve', help='compute a policy table from a YAML problem file')
    solve.add_argument('problem', choices=['tracking'])
    solve.add_argument('--config', required=True, help='YAML file, e.g. config/tracking_solve.yaml')
    solve.add_argument('--output', help='table file (.npz); default: the config\'s output')
    solve.set_defaults(func=_solve)

    plot = sub.add_parser('plot', help='render policy tables as PNG (seed Fig. 4.3)')
    plot.add_argument('tables', nargs='+')
    plot.add_argument('--output', default='policy.png')
    plot.set_defaults(func=_plot)

    demo = sub.add_parser('demo', help='simulator + tracker + recorder over DDS, with summary')
    demo.add_argument('--duration', type=float, default=200.0, help='simulated seconds')
    demo.add_argument('--output', default='runs', help='runs directory (latest -> newest run)')
    demo.add_argument('--policy-table', default='', help="table file; '' = shipped default")
    demo.add_argument('--domain-id', type=int, default=None)
    demo.add_argument('--set', action='append', metavar='NAME=VALUE',
                      help='override a simulator parameter, e.g. --set target_model=sinusoidal')
    demo.set_defaults(func=_demo)

    summ = sub.add_parser('summarize', help='standoff-distance statistics of a tracking bag')
    summ.add_argument('bag')
    summ.add_argument('--namespace', default='')
    summ.add_argument('--nominal-distance', type=float, default=50.0)
    summ.add_argument('--steady-start', type=float, default=30.0)
    summ.set_defaults(func=_summarize)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == '__main__':
    sys.exit(main())

"""`sdc-guidance` command line: solve policy tables, plot them, run the demo, summarise bags,
replay and analyse bags, re-run a recorded run."""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Iterator
from typing import Optional

import yaml

from sdc_guidance.app import arguments, strict_json


def _solve_config(args: argparse.Namespace, make_parameters):
    """Read ``args.config`` for ``sdc-guidance solve``: (parameters, solver section, tolerance,
    output path), or None after printing what is wrong with it."""
    with open(args.config) as f:
        config = yaml.safe_load(f) or {}
    if config.get('problem', args.problem) != args.problem:
        print(f"error: {args.config} describes problem {config.get('problem')!r}, "
              f'not {args.problem!r}', file=sys.stderr)
        return None
    try:
        params = make_parameters(config.get('parameters', {}))
    except (TypeError, ValueError) as exc:
        print(f'error: {args.config}: parameters: {exc}', file=sys.stderr)
        return None
    solver = config.get('solver', {})
    return (params, solver, float(solver.get('tolerance', 1e-6)),
            args.output or config.get('output', f'{args.problem}.npz'))


class _SolveProgress:
    """The tqdm bar of one ``solve`` and the callbacks the solvers report through."""

    def __init__(self, problem: str, label: str, unit: str, tolerance: float) -> None:
        from tqdm import tqdm
        self.problem, self.tolerance = problem, tolerance
        self.bar = tqdm(desc=f'solving {problem}{label}', unit=unit)
        #: Residual (or V0 change) after each improvement (or sweep).
        self.history: list[float] = []

    def improvement(self, iteration: int, residual: float) -> None:
        """One policy improvement, with its Bellman residual."""
        self.history.append(residual)
        self.bar.update(1)
        self.bar.set_postfix(residual=f'{residual:.2e}', target=f'{self.tolerance:.0e}')

    def sweep(self, sweep: int, change: float) -> None:
        """One sweep of the observation-loss planes, with the change of V_0."""
        self.history.append(change)
        self.bar.set_postfix(sweep=sweep, change_V0=f'{change:.2e}',
                             target=f'{self.tolerance:.0e}')

    def step(self, *_: object) -> None:
        self.bar.update(1)

    def level(self, k: int, n_levels: int, shape: tuple) -> None:
        """The multigrid level being solved."""
        self.bar.set_description(f"solving {self.problem}: grid {'x'.join(map(str, shape))} "
                                 f'(level {k + 1}/{n_levels})')


class _SolveKind:
    """What differs between the problems of ``sdc-guidance solve``: how the config's
    ``parameters`` become the problem's, the progress bar's label and unit, the solver
    options the config's ``solver`` section gives ``options(solver_section, tolerance) ->
    dict`` (they are part of the table store's key), the solver's progress callbacks
    ``callbacks(progress) -> dict`` and the text after ``wrote PATH:``; ``history`` names the
    residuals printed before it (None: not printed)."""

    def __init__(self, parameters, label, unit, options, callbacks, report,
                 history=None) -> None:
        self.parameters, self.label, self.unit = parameters, label, unit
        self.options, self.callbacks = options, callbacks
        self.report, self.history = report, history


def _tracking_kind(problem: str) -> _SolveKind:
    from sdc_guidance.models.tracking import TrackingParameters

    return _SolveKind(
        lambda values: TrackingParameters(**values),
        lambda p: f' ({p.n_r}x{p.n_phi}, {p.n_controls} controls)', 'iter',
        lambda solver, tolerance: {'tolerance': tolerance,
                                   'method': solver.get('method', 'policy_iteration'),
                                   'coarse_levels': int(solver.get('coarse_levels', 2))},
        lambda progress: {'progress': progress.improvement},
        lambda table, r, tolerance: f"{r['method']}, {r['iterations']} iterations, residual "
        f"{r['residual']:.3g} (tolerance {tolerance:.0e}), {r['elapsed_s']:.2f} s")


def _tracking_loss_kind(problem: str) -> _SolveKind:
    from sdc_guidance.models.observation_loss import ObservationLossParameters

    return _SolveKind(
        ObservationLossParameters.from_flat,
        lambda p: f' ({p.tracking.n_r}x{p.tracking.n_phi}x{p.n_tau}, '
                  f'lambda_12={p.loss_rate:g}, lambda_21={p.recovery_rate:g})', 'plane',
        lambda solver, tolerance: {
            'tolerance': tolerance, 'max_sweeps': int(solver.get('max_sweeps', 50)),
            'max_plane_iterations': int(solver.get('max_plane_iterations', 100))},
        lambda progress: {'progress': progress.sweep, 'plane_progress': progress.step},
        lambda table, r, tolerance: f"{r['iterations']} sweeps, {r['plane_iterations']} plane "
        f"policy improvements, residual {r['residual']:.3g} (tolerance {tolerance:.0e}), "
        f"{r['elapsed_s']:.1f} s")


def _wind_kind(problem: str) -> _SolveKind:
    from sdc_guidance.models.wind import WindW1Parameters, WindW2Parameters

    kind = WindW1Parameters if problem == 'wind-w1' else WindW2Parameters
    return _SolveKind(
        lambda values: kind(**values), lambda p: '', 'improvement',
        lambda solver, tolerance: {'tolerance': tolerance,
                                   'coarse_levels': int(solver.get('coarse_levels', 2)),
                                   'evaluation': str(solver.get('evaluation', 'auto'))},
        lambda progress: {'progress': progress.improvement, 'level_progress': progress.level},
        lambda table, r, tolerance: f"grid {'x'.join(map(str, table.grid.shape))}, "
        f"{r['method']}, {r['iterations']} improvements, residual {r['residual']:.3g} "
        f"(tolerance {tolerance:.0e}), {r['elapsed_s']:.2f} s",
        history='convergence (Bellman residual max|TV - V| per policy improvement, fine grid)')


#: ``sdc-guidance solve PROBLEM``: how each problem differs (see :class:`_SolveKind`).
_SOLVE_KINDS = {'tracking': _tracking_kind, 'tracking-loss': _tracking_loss_kind,
                'wind-w1': _wind_kind, 'wind-w2': _wind_kind}


def _solve(args: argparse.Namespace) -> int:
    """``sdc-guidance solve``: config -> problem -> the table store (found, or solved with a
    progress bar and stored) -> table file."""
    from sdc_guidance.mca.solver import ConvergenceError
    from sdc_guidance.policy.store import TableStore

    kind = _SOLVE_KINDS[args.problem](args.problem)
    loaded = _solve_config(args, kind.parameters)
    if loaded is None:
        return 2
    params, solver, tolerance, output = loaded
    store = TableStore()
    try:
        options = kind.options(solver, tolerance)
        found = store.find(params, options)
    except (TypeError, ValueError) as exc:
        print(f'error: {args.config}: solver: {exc}', file=sys.stderr)
        return 2
    if found is not None:
        table, _ = store.get(params, options)
        path = table.save(output)
        print(f'wrote {path}: the table store had it ({found}), solved before: '
              f'{kind.report(table, table.solver, tolerance)}')
        return 0
    progress = _SolveProgress(args.problem, kind.label(params), kind.unit, tolerance)
    try:
        table, stored = store.get(params, options, progress=kind.callbacks(progress),
                                  log=progress.bar.write)
    except ConvergenceError as exc:
        progress.bar.close()
        print(f'error: not converged, no table written: {exc}', file=sys.stderr)
        return 1
    progress.bar.close()
    path = table.save(output)
    if kind.history is not None and progress.history:
        print(f'{kind.history}: ' + ', '.join(f'{r:.2e}' for r in progress.history))
    print(f'wrote {path}: {kind.report(table, table.solver, tolerance)}; stored at {stored}')
    return 0


def _tables(args: argparse.Namespace) -> int:
    """``sdc-guidance tables list`` / ``prune``: the table store's entries."""
    import datetime as dt

    from sdc_guidance.policy.store import TableStore, solver_version

    store = TableStore(args.store)
    if args.tables_command == 'list':
        entries = store.entries()
        print(f'table store {store.directory}: {len(entries)} table(s), solver version '
              f'{solver_version()}')
        for e in entries:
            p = e.parameters
            shown = ', '.join(f'{k}={p[k]:g}' for k in _LISTED_PARAMETERS
                              if isinstance(p.get(k), (int, float)))
            when = dt.datetime.fromtimestamp(e.modified).strftime('%Y-%m-%d %H:%M')
            print(f"{os.path.basename(e.path)}  {e.size / 1e6:6.2f} MB  {when}  "
                  f"{'current' if e.current else 'stale  '}  {shown}")
        return 0
    removed = store.prune(everything=args.all, older_than_days=args.older_than)
    freed = sum(e.size for e in removed)
    print(f'removed {len(removed)} table(s), {freed / 1e6:.2f} MB, from {store.directory}')
    return 0


#: The parameters ``tables list`` shows, when a table has them.
_LISTED_PARAMETERS = ('speed', 'nominal_distance', 'max_turn_rate', 'target_noise',
                      'loss_rate', 'recovery_rate', 'min_turn_radius', 'target_radius',
                      'wind_intensity', 'wind_speed', 'direction_intensity')


def _plot(args: argparse.Namespace) -> int:
    from sdc_guidance.app.plots import plot_policy, plot_tau_slices
    from sdc_guidance.policy.table import PolicyTable, PolicyTableError

    try:
        tables = [PolicyTable.load(p) for p in args.tables]
    except PolicyTableError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    wind = [t for t in tables if t.problem in ('wind_w1', 'wind_w2')]
    if wind:
        # Figs. 5.4 and 5.9, with the OPP / OPN switching curves over the stochastic policy
        from sdc_guidance.app.plots_wind import DEFAULT_GAMMAS, plot_wind_policy
        if len(wind) != len(tables):
            print('error: wind tables cannot share a figure with other tables', file=sys.stderr)
            return 2
        gammas = args.gamma if args.gamma else DEFAULT_GAMMAS
        print(f'wrote {plot_wind_policy(wind, args.output, r_limit=args.r_limit, gammas=gammas)}')
        return 0
    loss = [t for t in tables if t.grid.names == ('r', 'phi', 'tau')]
    if loss:
        # Figs. 4.5-4.6: one figure per loss table, a continuous table (if given) as panel (a)
        continuous = next((t for t in tables if t.grid.names == ('r', 'phi')), None)
        stem, ext = os.path.splitext(args.output)
        for k, table in enumerate(loss):
            out = args.output if len(loss) == 1 else f'{stem}_{k}{ext or ".png"}'
            print(f'wrote {plot_tau_slices(table, out, continuous=continuous)}')
        return 0
    print(f'wrote {plot_policy(tables, args.output)}')
    return 0


def _demo(args: argparse.Namespace) -> int:
    from sdc_guidance.app.domain import DomainError, ForeignPublisherError

    try:
        return _demo_scenario(args)
    except (DomainError, ForeignPublisherError) as exc:
        # no domain of its own, or another process published into the run's bag
        print(f'error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        # the runner stopped the nodes and marked the run folder failed ('interrupted')
        print('error: interrupted; the run folder is marked failed', file=sys.stderr)
        return 130


#: What a scenario file may hold besides its node sections.
_SCENARIO_KEYS = {'kind', 'duration'}
#: Kinds as a scenario file may spell them.
_KIND_ALIASES = {'self-trigger': 'self_trigger', 'observation_loss': 'tracking'}


def _load_scenario_file(path: str) -> dict:
    """A ``--scenario`` file's content (:class:`UsageError` naming what is wrong with it)."""
    from sdc_guidance.errors import UsageError

    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except OSError as exc:
        raise UsageError(f'--scenario {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise UsageError(f'--scenario {path}: not a YAML file ({" ".join(str(exc).split())})'
                         ) from None
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise UsageError(f'--scenario {path}: a scenario maps kind, duration and node sections '
                         f'to values, got {type(data).__name__}')
    return data


def _overrides(args: argparse.Namespace, spec, nodes: Optional[dict] = None
               ) -> dict[str, dict[str, object]]:
    """``--set [label.]name=value`` as parameters by node label of the run (``spec``: a
    :class:`sdc_guidance.app.scenario.Scenario`), each checked against the declared parameters
    of the node it targets (:func:`sdc_guidance.app.overrides.check_overrides`); a name
    without ``label.`` is the scenario's default node's (the simulator).  The one place --set
    is read.

    Raises
    ------
    sdc_guidance.errors.UsageError
        One line naming the item: no ``=``, a node the run does not have, an unknown
        parameter (with the closest names), a value of the wrong type or out of range.
    """
    from sdc_guidance.app.overrides import check_overrides

    nodes = spec.nodes({}) if nodes is None else nodes
    checked = check_overrides(args.set or [], nodes, spec.default_node)
    return {label: values for label, values in checked.items() if values}


def _plan_demo(args: argparse.Namespace) -> tuple[str, dict[str, dict], float]:
    """What ``demo`` will run, every input checked before anything starts: the kind, the
    parameters by node label (scenario sections, then ``--set``, then ``--policy-table``, each
    checked against the declared parameters of the node it reaches) and the duration, s.

    Raises
    ------
    sdc_guidance.errors.UsageError
        One line naming the file and entry or the argument.
    """
    from sdc_guidance.app.overrides import check_parameter_block
    from sdc_guidance.app.scenario import scenario_overrides
    from sdc_guidance.app.scenarios import SCENARIOS
    from sdc_guidance.errors import UsageError

    source = args.scenario or 'scenario'
    scenario = _load_scenario_file(args.scenario) if args.scenario else {}
    kind = _KIND_ALIASES.get(scenario.get('kind', 'tracking'), scenario.get('kind', 'tracking'))
    if kind not in SCENARIOS:
        raise UsageError(f"--scenario {source}: kind {scenario['kind']!r} is not one of "
                         f"{', '.join(sorted(SCENARIOS))}")
    spec = SCENARIOS[kind]
    unknown = set(scenario) - _SCENARIO_KEYS - set(spec.sections)
    if unknown:
        raise UsageError(f"--scenario {source}: unknown key(s) "
                         f"{', '.join(sorted(map(str, unknown)))}; a {kind} scenario has "
                         f"{', '.join(sorted(_SCENARIO_KEYS | set(spec.sections)))}")
    # each section checked as the file names it (guidance.mode, not agent3.mode)
    executables = spec.nodes({})
    sections = {}
    for section, values in scenario.items():
        if section in spec.sections:
            target = spec.sections[section]
            executable = target[1:] if target.startswith('*') else executables[target]
            sections[section] = check_parameter_block(section, values, {section: executable},
                                                      source)
    # the nodes of the run (how many formation agents) follow from the file's simulator
    nodes = spec.nodes({spec.default_node: dict(sections.get('simulator') or {})})
    # unknown sections and non-mapping ones were refused above
    overrides = scenario_overrides(spec, sections, nodes)
    for label, values in _overrides(args, spec, nodes).items():
        overrides.setdefault(label, {}).update(values)
    if args.policy_table:
        if kind != 'tracking':
            raise UsageError(f'--policy-table: a {kind} run has no tracker')
        overrides.setdefault('tracker', {})['policy_table'] = args.policy_table
    duration = args.duration
    if duration is None and 'duration' in scenario:
        try:
            duration = arguments.positive_seconds(str(scenario['duration']))
        except argparse.ArgumentTypeError as exc:
            raise UsageError(f'--scenario {source}: duration: {exc}') from None
    return kind, overrides, spec.default_duration if duration is None else duration


def _demo_scenario(args: argparse.Namespace) -> int:
    from sdc_guidance.app.scenario_run import run_scenario

    kind, overrides, duration = _plan_demo(args)
    summary = run_scenario(kind, args.output, duration, overrides, args.domain_id)
    print(strict_json.dumps(_shown(summary)))
    run_dir = summary['run_dir']
    print(f"summary: {os.path.join(run_dir, 'summary.json')}, picture: "
          f"{os.path.join(run_dir, 'summary.png')}")
    if kind == 'wind' and not summary['reached_goal']:
        return 1
    return 0


def _shown(summary: dict) -> dict:
    """What the terminal shows of a run's summary: its numbers, not the parameter blocks."""
    if summary['kind'] == 'tracking':
        shown = {k: summary[k] for k in ('duration_s', 'mean_distance', 'std_distance',
                                         'min_distance', 'max_distance', 'commands_published',
                                         'commands_recorded', 'lockstep_timeouts', 'bag')}
        shown.update({k: summary[k] for k in ('command_updates', 'updates_per_second')
                      if k in summary})
        shown['steady'] = summary['steady']
        if 'observation_loss' in summary and summary['observation_loss']['lost_fraction'] > 0:
            shown['observation_loss'] = summary['observation_loss']
        return shown
    return {k: v for k, v in summary.items()
            if k not in ('parameters', 'units', 'diagnostics', 'run_dir', 'status', 'kind')
            and not k.endswith('_parameters')}


def _bad_bag(exc: Exception) -> int:
    """A bad bag argument: its one line on stderr, exit code 2 (no traceback)."""
    print(f'error: {exc}', file=sys.stderr)
    return 2


class _OneLineWarnings:
    """Every warning as one line on stderr (``warning: ...``), a bag's once per file and kind
    (:class:`~sdc_guidance.errors.BagWarning`), any other once per text: no Python warning
    format, no echoed source line."""

    def __init__(self) -> None:
        self.seen: set[tuple[str, str]] = set()

    def show(self, message, category, filename, lineno, file=None, line=None) -> None:
        from sdc_guidance.errors import BagWarning

        text = ' '.join(str(message).split())
        key = ((message.path, message.kind) if isinstance(message, BagWarning) and message.kind
               else (category.__name__, text))
        if key not in self.seen:
            self.seen.add(key)
            print(f'warning: {text}', file=sys.stderr)


@contextlib.contextmanager
def _scoring(allow_corrupt: bool) -> Iterator[None]:
    """While a scoring command reads its bag: a damaged record met while reading (a message
    that does not fit its schema, which no checksum tells) is an error unless
    ``--allow-corrupt``, then a warning."""
    import warnings

    from sdc_guidance.errors import CorruptBagWarning

    with warnings.catch_warnings():
        if not allow_corrupt:
            warnings.filterwarnings('error', category=CorruptBagWarning)
        yield


def _refused(message: str) -> int:
    from sdc_guidance.errors import CORRUPT_BAG_EXIT_CODE

    print(f'error: {message}', file=sys.stderr)
    return CORRUPT_BAG_EXIT_CODE


def _print_reference(reference: str) -> None:
    """Say on stderr what a tracking bag's distances were measured to."""
    from sdc_guidance.analysis.tracking import REFERENCE_MEANING

    print(f'reference {reference}: {REFERENCE_MEANING[reference]}', file=sys.stderr)


def _summarize(args: argparse.Namespace) -> int:
    from sdc_guidance.analysis.bag_series import tracking_series_from_bag
    from sdc_guidance.analysis.tracking import tracking_summary
    from sdc_guidance.bag.checks import check_scored_bag, require_scenario
    from sdc_guidance.errors import CorruptBagError, CorruptBagWarning

    try:
        bag, skipped = check_scored_bag(args.bag, args.allow_corrupt, args.namespace)
        require_scenario(bag, ('tracking', 'tracking-observed'), 'summarize', args.namespace)
        with _scoring(args.allow_corrupt):
            series = tracking_series_from_bag(str(bag), args.namespace, args.observation_gap)
    except CorruptBagError as exc:
        return _refused(str(exc))
    except CorruptBagWarning as exc:
        return _refused(f'{exc}; not scored (--allow-corrupt scores what is intact)')
    except ValueError as exc:     # BagInputError, or odometry and ground truth never matched
        return _bad_bag(exc)
    summary = tracking_summary(series, args.nominal_distance, args.steady_start)
    if skipped is not None:
        summary['skipped'] = skipped
    print(strict_json.dumps(summary))
    _print_reference(series.reference)
    return 0


def _bag_repair(args: argparse.Namespace) -> int:
    from sdc_guidance.bag.repair import repair_bag

    try:
        report = repair_bag(args.bag, keep_original=not args.no_backup)
    except (FileNotFoundError, ValueError) as err:
        print(f'error: bag: {err}', file=sys.stderr)
        return 2
    for entry in report.files:
        if entry.rewritten:
            print(entry.describe())
    print(report.describe())
    if not report.valid:
        print(f'error: bag {str(report.bag)!r}: a repaired file still fails its check',
              file=sys.stderr)
        return 1
    return 0


def _bag_info(args: argparse.Namespace) -> int:
    from sdc_guidance.bag.info import bag_info, format_bag_info

    try:
        info = bag_info(args.bag)
    except (FileNotFoundError, ValueError) as err:
        print(f'error: bag: {err}', file=sys.stderr)
        return 2
    if args.json:
        print(strict_json.dumps(info))
    else:
        sys.stdout.write(format_bag_info(info))
    return 0


def _replay(args: argparse.Namespace) -> int:
    from sdc_guidance.bag.checks import BagInputError, check_bag
    from sdc_guidance.app.launcher import ros_args
    from sdc_guidance.nodes.replay import main as replay_main

    import warnings

    from sdc_guidance.errors import BagWarning

    try:
        with warnings.catch_warnings():
            # what is damaged or cut short the replay node says itself, once
            warnings.simplefilter('ignore', BagWarning)
            bag = check_bag(args.bag)     # a run folder plays its bag/
    except BagInputError as exc:
        return _bad_bag(exc)
    params = {'bag': str(bag), 'rate': args.rate, 'start_offset': args.start_offset,
              'duration': args.duration, 'loop': args.loop, 'start_paused': args.paused,
              'publish_clock': not args.no_clock, 'delay': args.delay}
    for name, values in (('topics', args.topics), ('remap', args.remap), ('adapt', args.adapt)):
        if values:
            params[name] = values
    # names as ros2 bag play's options
    for name, value in (('regex', args.regex), ('exclude_regex', args.exclude_regex),
                        ('qos_profile_overrides_path', args.qos_profile_overrides_path),
                        ('clock_frequency', args.clock),
                        ('playback_until_sec', args.playback_until_sec),
                        ('playback_until_nsec', args.playback_until_nsec)):
        if value is not None:
            params[name] = value     # ros_args quotes a regex or path that reads as YAML
    return replay_main(ros_args(params) + list(args.ros_args or []))


def _rerun(args: argparse.Namespace) -> int:
    from sdc_guidance.app.rerun import RerunError, rerun_scenario, run_rerun

    from sdc_guidance.bag.checks import BagInputError, check_scored_bag
    from sdc_guidance.errors import CorruptBagError, CorruptBagWarning

    overrides = _overrides(args, rerun_scenario()).get('tracker', {})
    try:
        try:
            skipped = check_scored_bag(args.run, args.allow_corrupt)[1]
        except BagInputError:
            skipped = None         # run_rerun says what is wrong with the path
        with _scoring(args.allow_corrupt):
            report = run_rerun(args.run, args.output, args.tracker_params, overrides,
                               args.tolerance, args.domain_id, skipped=skipped)
    except CorruptBagError as exc:
        return _refused(str(exc))
    except CorruptBagWarning as exc:
        return _refused(f'{exc}; not re-run (--allow-corrupt re-runs what is intact)')
    except RerunError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    shown = {k: v for k, v in report.items() if k != 'tracker_parameters'}
    print(strict_json.dumps(shown))
    run_dir = os.path.dirname(report['rerun_bag'])
    print(f"summary: {os.path.join(run_dir, 'summary.json')}, picture: "
          f"{os.path.join(run_dir, 'summary.png')}")
    return 0 if report['within_tolerance'] else 1


def _analyze(args: argparse.Namespace) -> int:
    from sdc_guidance.app.bag_metrics import analyze_bag

    from sdc_guidance.bag.checks import check_scored_bag
    from sdc_guidance.errors import CorruptBagError, CorruptBagWarning

    try:
        skipped = check_scored_bag(args.bag, args.allow_corrupt, args.namespace)[1]
        with _scoring(args.allow_corrupt):
            result = analyze_bag(args.bag, args.output, args.namespace, args.nominal_distance,
                                 args.steady_start, args.observation_gap,
                                 plots=not args.no_plots, target_radius=args.target_radius,
                                 formation=args.formation, skipped=skipped)
    except CorruptBagError as exc:
        return _refused(str(exc))
    except CorruptBagWarning as exc:
        return _refused(f'{exc}; not scored (--allow-corrupt scores what is intact)')
    except (FileNotFoundError, ValueError) as exc:   # BagInputError is a ValueError
        return _bad_bag(exc)
    print(strict_json.dumps({k: result[k] for k in ('metrics', 'not_applicable', 'figures',
                                                    'skipped') if k in result}))
    if 'tracking' in result['metrics']:
        _print_reference(result['metrics']['tracking']['reference'])
    return 0


def _trigger_figures(args: argparse.Namespace) -> int:
    from sdc_guidance.app.trigger_figures import run_trigger_figures

    summary = run_trigger_figures(args.output, args.runs, args.seed, args.horizon, args.figures)
    for key, entry in summary['numbers'].items():
        ours, theirs = entry['ours'], entry['dissertation']
        shown = ', '.join(f'{k} {ours[k]:.4g} (dissertation {theirs[k]:.4g})'
                          for k in ('mean', 'std', 'min') if k in theirs)
        print(f"{key} [{entry['label']}]: {shown or 'mean %.4g' % ours['mean']}; "
              f"E|x|^2 {ours['ms_start']:.3g} -> {ours['ms_end']:.3g}")
    run_dir = summary['run_dir']
    print(f"summary: {os.path.join(run_dir, 'summary.json')}, picture: "
          f"{os.path.join(run_dir, 'summary.png')}")
    return 0


def _campaign(args: argparse.Namespace) -> int:
    from sdc_guidance.app.campaign.config import CampaignConfigError, load_campaign
    from sdc_guidance.app.campaign.engine import (SchedulerConnectionError, cluster_client,
                                              run_campaign)

    try:
        campaign = load_campaign(args.config)
    except CampaignConfigError as exc:
        print(f'error: {args.config}: {exc}', file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 0:
        print(f'error: --workers must be >= 0 (0: inline), got {args.workers}', file=sys.stderr)
        return 2
    output = args.output or os.path.join(
        'runs', 'campaigns', os.path.splitext(os.path.basename(args.config))[0])
    points, laws = len(campaign.points), len(campaign.laws)
    print(f'campaign {campaign.scenario.name}: {points} point(s) x {laws} law(s) x '
          f'{campaign.runs} runs in chunks of {campaign.chunk_runs} -> {output}')
    from sdc_guidance.mca.solver import ConvergenceError
    try:
        with cluster_client(args.scheduler, args.workers) as client:
            result = run_campaign(campaign, output, client)
    except KeyboardInterrupt:
        print(f'interrupted: the finished chunks are in {output}/chunks; run the same command '
              'again to resume', file=sys.stderr)
        return 130
    except SchedulerConnectionError as exc:
        print(f'error: --scheduler: {exc}', file=sys.stderr)
        return 2
    except ConvergenceError as exc:
        print(f'error: a policy table did not converge, nothing cached for it: {exc}',
              file=sys.stderr)
        return 1
    except OSError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 -- a lost cluster: KilledWorker, CommClosedError
        if type(exc).__module__.startswith('distributed'):
            print(f'error: the Dask cluster failed ({type(exc).__name__}: {exc}); the finished '
                  f'chunks are in {output}/chunks, run the command again to resume',
                  file=sys.stderr)
            return 1
        raise
    print(f"wrote {output}/results.csv, results.json, differences.csv, runs.csv, plots/ "
          f"({len(result['results'])} point-law rows)")
    return 0


def _allow_corrupt(parser: argparse.ArgumentParser) -> None:
    from sdc_guidance.errors import CORRUPT_BAG_EXIT_CODE

    parser.add_argument('--allow-corrupt', action='store_true',
                        help='score what is intact of a bag that fails a checksum (the summary '
                             'records what was skipped); without it such a bag is refused '
                             f'with exit code {CORRUPT_BAG_EXIT_CODE}')


def build_parser() -> argparse.ArgumentParser:
    parser = arguments.ArgumentParser(prog='sdc-guidance', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)

    solve = sub.add_parser('solve', help='compute a policy table from a YAML problem file')
    solve.add_argument('problem', choices=['tracking', 'tracking-loss', 'wind-w1', 'wind-w2'])
    solve.add_argument('--config', required=True, type=arguments.existing_file,
                       help='YAML file, e.g. config/tracking_solve.yaml')
    solve.add_argument('--output', help="table file (.npz); default: the config's output")
    solve.set_defaults(func=_solve)

    tables = sub.add_parser('tables', help='the table store every solve shares (nodes, '
                                           'campaigns, solve): list or prune it')
    tables_sub = tables.add_subparsers(dest='tables_command', required=True)
    listing = tables_sub.add_parser('list', help='every stored table: file, size, date, '
                                                 'solver version, parameters')
    prune = tables_sub.add_parser('prune', help='remove the tables of other solver versions '
                                                '(this install never reads them)')
    prune.add_argument('--all', action='store_true', help='remove every table')
    prune.add_argument('--older-than', type=arguments.non_negative_number, metavar='DAYS',
                       help='only tables last written more than DAYS days ago')
    for command in (listing, prune):
        command.add_argument('--store', metavar='DIR',
                             help='store directory (default $SDC_GUIDANCE_TABLE_STORE, else '
                                  '$XDG_CACHE_HOME/sdc_guidance/tables)')
    tables.set_defaults(func=_tables)

    plot = sub.add_parser('plot', help="render policy tables as PNG (the dissertation's Fig. 4.3)")
    plot.add_argument('tables', nargs='+', type=arguments.existing_file)
    plot.add_argument('--output', default='policy.png')
    plot.add_argument('--gamma', type=arguments.finite_number, nargs='+', metavar='RAD',
                      help='W2 tables: gamma slices to draw (default 0 and pi, Fig. 5.9)')
    plot.add_argument('--r-limit', type=arguments.positive_number, default=3.0, metavar='M',
                      help='wind tables: largest r drawn (default 3 m)')
    plot.set_defaults(func=_plot)

    demo = sub.add_parser('demo', help='a recorded run over DDS (tracking by default; wind, '
                                       'formation, self-trigger by --scenario), with summary '
                                       'and picture')
    demo.add_argument('--scenario', type=arguments.existing_file,
                      help='YAML scenario: kind, duration and node sections '
                           '(e.g. config/demo_observation_loss.yaml, '
                           'config/self_trigger_demo.yaml)')
    demo.add_argument('--duration', type=arguments.positive_seconds, default=None,
                      help="simulated seconds (default: the scenario's, else 200)")
    demo.add_argument('--output', default='runs', help='runs directory (latest -> newest run)')
    demo.add_argument('--policy-table', default='', type=arguments.policy_table,
                      help="table file or builtin:<name>; default: the scenario's, else the "
                           'shipped continuous-observation table')
    demo.add_argument('--domain-id', type=arguments.domain_id, default=None)
    demo.add_argument('--set', action='append', metavar='[NODE.]NAME=VALUE',
                      help='set a parameter of a node of the run (default the simulator), '
                           'e.g. --set target_model=sinusoidal or --set tracker.interpolation='
                           'nearest')
    demo.set_defaults(func=_demo)

    summ = sub.add_parser('summarize', help='standoff-distance statistics of a tracking bag '
                                            '(against the ground truth, else the observations)')
    summ.add_argument('bag')
    summ.add_argument('--namespace', default='')
    summ.add_argument('--nominal-distance', type=arguments.positive_number, default=50.0)
    summ.add_argument('--steady-start', type=arguments.non_negative_seconds, default=30.0)
    summ.add_argument('--observation-gap', type=arguments.positive_seconds, default=None,
                      metavar='S',
                      help='a bag without ground truth: observations further apart mark a '
                           'loss of the target; default 1.5 x their median interval')
    _allow_corrupt(summ)
    summ.set_defaults(func=_summarize)

    bag = sub.add_parser('bag', help='bag tools (like ros2 bag): info, repair')
    bag_sub = bag.add_subparsers(dest='bag_command', required=True)
    info = bag_sub.add_parser(
        'info', help='files, size, duration, messages, compression and per topic its type, '
                     'count, serialization format and offered QoS, like ros2 bag info; and '
                     'what is incomplete or corrupt, where')
    info.add_argument('bag', help='bag directory (with or without metadata.yaml) or .mcap file')
    info.add_argument('--json', action='store_true', help='one JSON object, for scripts')
    info.set_defaults(func=_bag_info)
    repair = bag_sub.add_parser(
        'repair', help='make a bag whose recorder was killed, or whose chunks fail their CRC, '
                       'a valid bag again (what checks is kept; footer, index, metadata.yaml '
                       'rebuilt), like ros2 bag reindex / mcap recover')
    repair.add_argument('bag', help='bag directory')
    repair.add_argument('--no-backup', action='store_true',
                        help='do not keep the original bytes of a rewritten file as '
                             '<name>.mcap.orig')
    repair.set_defaults(func=_bag_repair)

    replay = sub.add_parser('replay', help='play a bag onto its topics (like ros2 bag play)')
    replay.add_argument('bag', help='bag directory or .mcap file')
    replay.add_argument('--rate', type=arguments.positive_number, default=1.0,
                        help='bag seconds per wall second')
    replay.add_argument('--start-offset', type=arguments.non_negative_seconds, default=0.0,
                        metavar='S',
                        help="start S seconds after the bag's first message")
    replay.add_argument('--duration', type=arguments.non_negative_seconds, default=0.0, metavar='S',
                        help='play S seconds of bag time (0: to the end)')
    replay.add_argument('--topics', nargs='+', metavar='TOPIC', help='recorded topics to play')
    replay.add_argument('--remap', action='append', metavar='FROM:=TO',
                        help='publish a recorded topic under another name')
    replay.add_argument('--adapt', action='append', metavar='TOPIC=ADAPTER',
                        help="convert a topic's type, e.g. /target_pose=pose_to_point")
    replay.add_argument('--loop', action='store_true')
    replay.add_argument('--paused', action='store_true', help='start paused (~/resume service)')
    replay.add_argument('-e', '--regex', metavar='REGEX',
                        help='also play the topics whose whole name matches REGEX')
    replay.add_argument('-x', '--exclude-regex', metavar='REGEX',
                        help='do not play the topics whose whole name matches REGEX')
    replay.add_argument('--qos-profile-overrides-path', metavar='YAML',
                        type=arguments.existing_file,
                        help="QoS profiles by recorded topic (rosbag2's override file)")
    replay.add_argument('-d', '--delay', type=arguments.non_negative_seconds, default=0.0,
                        metavar='S',
                        help='wall seconds to wait before playing (and before each loop pass)')
    until = replay.add_mutually_exclusive_group()
    until.add_argument('--playback-until-sec', type=arguments.finite_number, metavar='T',
                       help='stop after the messages recorded up to bag time T (s)')
    until.add_argument('--playback-until-nsec', type=int, metavar='T',
                       help='the same in nanoseconds')
    clock = replay.add_mutually_exclusive_group()
    clock.add_argument('--clock', type=arguments.positive_number, nargs='?', const=40.0,
                       metavar='HZ',
                       help='/clock messages per wall second between bag messages (default 100; '
                            '--clock alone: 40, as ros2 bag play)')
    clock.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    replay.add_argument('--ros-args', nargs=argparse.REMAINDER, dest='ros_args',
                        help='further ROS arguments, e.g. --ros-args -p lockstep:=true')
    replay.set_defaults(func=_replay)

    rerun = sub.add_parser('rerun', help="replay a recorded run's inputs into a fresh tracker "
                                         'and compare its commands')
    rerun.add_argument('run', help='run directory (runs/latest) or its bag')
    rerun.add_argument('--output', help='directory to create; default <run>/rerun-<time>')
    rerun.add_argument('--tracker-params', type=arguments.existing_file,
                       help='parameter file of the recorded tracker, if the run directory '
                            'has none')
    rerun.add_argument('--set', action='append', metavar='NAME=VALUE',
                       help='change a tracker parameter (expect a divergence)')
    rerun.add_argument('--tolerance', type=arguments.non_negative_number, default=1e-9,
                       help='largest difference counted as equal (exit 1 above it)')
    rerun.add_argument('--domain-id', type=arguments.domain_id, default=None)
    _allow_corrupt(rerun)
    rerun.set_defaults(func=_rerun)

    analyze = sub.add_parser('analyze', help='metrics (JSON) and figures (PNG) of a bag that '
                                             'follows the topic contract')
    analyze.add_argument('bag')
    analyze.add_argument('--output', help='directory; default: analysis/ beside the bag')
    analyze.add_argument('--namespace', default='')
    analyze.add_argument('--nominal-distance', type=arguments.positive_number, default=50.0)
    analyze.add_argument('--steady-start', type=arguments.non_negative_seconds, default=30.0)
    analyze.add_argument('--observation-gap', type=arguments.positive_seconds, default=None,
                         metavar='S',
                         help='observations further apart mark a loss of the target; '
                              'default 1.5 x their median interval')
    analyze.add_argument('--target-radius', type=arguments.positive_number, default=0.1,
                         metavar='M',
                         help="radius of a goal's target disc (wind guidance bags)")
    analyze.add_argument('--formation', default='pentagon:5', metavar='SHAPE:SIZE',
                         help='nominal formation of a team bag: pentagon:SIDE or line:SPACING')
    analyze.add_argument('--no-plots', action='store_true')
    _allow_corrupt(analyze)
    analyze.set_defaults(func=_analyze)
    figures = sub.add_parser('trigger-figures', help='self-triggered Monte Carlo of the '
                                                     "dissertation's Figs. 7.1, 7.2, 7.4: PNGs "
                                                     'and numbers.json')
    figures.add_argument('--output', default='runs',
                         help='runs directory (latest -> newest run)')
    figures.add_argument('--runs', type=arguments.count, default=1000)
    figures.add_argument('--seed', type=arguments.seed, default=1, help='random seed of the runs')
    figures.add_argument('--horizon', type=arguments.positive_seconds, default=10.0,
                         help='simulated s per run')
    figures.add_argument('--figures', nargs='+', default=['fig7_1', 'fig7_2', 'fig7_4'],
                         choices=['fig7_1', 'fig7_2', 'fig7_4'])
    figures.set_defaults(func=_trigger_figures)

    campaign = sub.add_parser('campaign', help='Monte Carlo evaluation / parameter sweep from a '
                                               'YAML config, inline or on Dask (docs/campaigns.md)')
    campaign.add_argument('config', type=arguments.existing_file,
                          help='campaign YAML, e.g. config/campaigns/fig5_5.yaml')
    campaign.add_argument('--scheduler', metavar='ADDRESS',
                          help='attach to a running Dask scheduler, e.g. tcp://host:8786')
    campaign.add_argument('--workers', type=arguments.workers, default=None, metavar='N',
                          help='worker processes of the embedded LocalCluster (default: the '
                               'cores); 0 runs inline without a cluster')
    campaign.add_argument('--output', metavar='DIR',
                          help='campaign folder (default runs/campaigns/<config name>); '
                               're-running resumes it')
    campaign.set_defaults(func=_campaign)
    return parser


def main(argv=None) -> int:
    """``sdc-guidance`` with ``argv`` (default: the command line); returns the exit code.

    A bad input (:class:`~sdc_guidance.errors.UsageError`: an argument, a ``--set`` value, a
    scenario entry, a bag or table file) is one line on stderr and exit code 2, checked before
    anything starts where it can be; a node refusing its parameters at start-up is its FATAL
    line and exit code 2; a failed run is one line and exit code 1; a scoring command
    (``summarize``, ``analyze``, ``rerun``) refusing a corrupt bag is one line and
    :data:`~sdc_guidance.errors.CORRUPT_BAG_EXIT_CODE` (3).  Every warning is one line on
    stderr, a bag's once per file and kind.  Any other exception is a bug and keeps its
    traceback.
    """
    import warnings

    from sdc_guidance.app.launcher import NodeStartError, RunFailedError
    from sdc_guidance.errors import BagWarning, UsageError

    try:
        with warnings.catch_warnings():
            # a bag's problems once per file and kind, whatever module warned
            warnings.simplefilter('always', BagWarning)
            warnings.showwarning = _OneLineWarnings().show
            args = build_parser().parse_args(argv)
            return args.func(args)
    except UsageError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    except NodeStartError as err:
        # a node refused its parameters: what it said, as a bad argument (exit 2)
        for line in err.fatal:
            print(line, file=sys.stderr)
        run_dir = os.path.dirname(os.path.dirname(err.log))
        print(f'error: {err.label} did not start (exit code {err.code}, log {err.log}); the '
              f"run is marked failed in {os.path.join(run_dir, 'summary.json')}",
              file=sys.stderr)
        return 2
    except RunFailedError as err:
        # a failed recorded run is said in one line, never a traceback and never exit 0
        print(f'error: run failed: {err}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())

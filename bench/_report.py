"""What every pass/fail benchmark script ends with: the host it ran on and the verdict.

Imported by the scripts in this folder (``python bench/<script>.py`` puts the folder on
``sys.path``).
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import platform
from typing import Callable, Iterator, Optional

import numpy as np
from tqdm import tqdm


def host() -> dict:
    """Python, NumPy, machine and CPU count, so a recorded figure says where it was measured."""
    return {'python': platform.python_version(), 'numpy': np.__version__,
            'machine': platform.machine(), 'cpus': os.cpu_count(),
            'load_average_1min': os.getloadavg()[0]}


def finish(record: dict, failures: list[str], json_path: Optional[str]) -> int:
    """Store the verdict in ``record``, write it to ``json_path`` (if given), print it.

    Returns
    -------
    int
        The process exit status: 0 if ``failures`` is empty, else 1.
    """
    record['passed'] = not failures
    record['failures'] = failures
    if json_path:
        os.makedirs(os.path.dirname(os.path.abspath(json_path)), exist_ok=True)
        with open(json_path, 'w', encoding='utf-8') as stream:
            json.dump(record, stream, indent=2, default=float)
        print(f'wrote {json_path}')
    if failures:
        print('FAIL: ' + '; '.join(failures))
        return 1
    print('PASS')
    return 0


@contextlib.contextmanager
def value_iteration_progress(tolerance: float, show: bool = True
                             ) -> Iterator[Callable[[int, float], None]]:
    """A tqdm bar of value iteration, in decades of the Bellman residual from the first
    residual down to ``tolerance``; yields the solver's ``progress(iteration, residual)``.

    The bar moves every 25 sweeps and at convergence, so it costs nothing per sweep.
    """
    goal = -math.log10(tolerance)
    bar = tqdm(total=1.0, desc='value iteration', unit='decade', disable=not show,
               bar_format='{l_bar}{bar}| {postfix}')
    state = {'start': None, 'shown': 0.0}

    def progress(iteration: int, residual: float) -> None:
        decades = -math.log10(max(residual, 1e-300))
        if state['start'] is None:  # the bar spans the first residual down to the tolerance
            state['start'] = decades
            bar.reset(total=round(max(goal - decades, 1e-2), 2))
        if iteration % 25 and residual > tolerance:
            return
        level = round(min(goal, decades) - state['start'], 2)
        if level > state['shown']:
            bar.update(level - state['shown'])
            state['shown'] = level
        bar.set_postfix_str(f'sweep {iteration}, residual {residual:.2e}', refresh=False)

    try:
        yield progress
    finally:
        bar.close()

"""What every pass/fail benchmark script ends with: the host it ran on and the verdict.

Imported by the scripts in this folder (``python bench/<script>.py`` puts the folder on
``sys.path``).
"""
from __future__ import annotations

import json
import os
import platform
from typing import Optional

import numpy as np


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

"""Locate the package's installed files (config, launch) in any kind of install."""
from __future__ import annotations

import os
import sys
from pathlib import Path


def share_directory() -> Path:
    """``share/sdc_guidance`` of a colcon or pip install, or the source tree when run from it."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory('sdc_guidance')))
    except Exception:  # not on an ament prefix path: pip install or source checkout
        pass
    candidates += [Path(__file__).resolve().parents[2],            # source checkout / editable
                   Path(sys.prefix) / 'share' / 'sdc_guidance']     # pip data_files
    for path in candidates:
        if (path / 'config').is_dir():
            return path
    raise FileNotFoundError('cannot find the sdc_guidance config directory; tried '
                            + ', '.join(map(str, candidates)))


def config_file(name: str) -> str:
    """Path of ``config/<name>``."""
    path = share_directory() / 'config' / name
    if not path.is_file():
        raise FileNotFoundError(f'no config file {path}')
    return os.fspath(path)

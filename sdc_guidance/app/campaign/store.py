"""The campaign folder's chunk store: one ``.npz`` file per finished chunk.

``<output>/chunks/<chunk key>.npz`` holds the chunk's per-run arrays (float64 or bool, shape
(n_runs,), bit-exact) and ``task``, the chunk's description as JSON.  The key is a content
hash of everything the result depends on (:attr:`ChunkTask.key`), so a file is either the
right result or absent: a changed config never reads a stale chunk, and re-running a command
finds the chunks it already has.  Files are written to a temporary name and renamed, so a
killed process leaves whole files only.

Why ``.npz`` and not Parquet: the results are a handful of equal-length float arrays per
chunk, which NumPy stores losslessly with no new dependency and reads back in the same dtype
(bit-identical aggregates depend on that); the tables are already ``.npz``.  A user who wants
a data frame gets it from ``runs.csv``, written with the aggregate (:mod:`.results`).
"""
from __future__ import annotations

import json
import os
import zipfile
from dataclasses import asdict
from typing import Optional

import numpy as np

from sdc_guidance.app.campaign.tasks import ChunkTask


class ChunkStore:
    """Finished chunks of a campaign folder.

    Parameters
    ----------
    folder : str
        The campaign's output folder; chunks go to ``folder/chunks``.
    """

    def __init__(self, folder: str):
        self.folder = folder
        self.directory = os.path.join(folder, 'chunks')
        os.makedirs(self.directory, exist_ok=True)

    def path(self, task: ChunkTask) -> str:
        return os.path.join(self.directory, f'{task.key}.npz')

    def has(self, task: ChunkTask) -> bool:
        return os.path.isfile(self.path(task))

    def write(self, task: ChunkTask, arrays: dict) -> str:
        """Store a chunk's per-run arrays (atomically); returns the file path."""
        path = self.path(task)
        for name, value in arrays.items():
            if np.shape(value) != (task.n_runs,):
                raise ValueError(f'chunk {task.key}: {name} has shape {np.shape(value)}, '
                                 f'expected ({task.n_runs},)')
        tmp = f'{path}.{os.getpid()}.tmp.npz'
        description = asdict(task)
        description['point'] = dict(task.point)
        np.savez(tmp, task=np.array(json.dumps(description, sort_keys=True)), **arrays)
        os.replace(tmp, path)
        return path

    def read(self, task: ChunkTask) -> Optional[dict]:
        """The chunk's arrays, or None if it is not stored (or unreadable)."""
        path = self.path(task)
        try:
            with np.load(path, allow_pickle=False) as data:
                return {k: data[k] for k in data.files if k != 'task'}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError):
            return None

"""rosbag2's file compression: a bag recorded with ``--compression-mode file
--compression-format zstd`` stores each split as one zstd frame, ``<name>.mcap.zstd``, which
``metadata.yaml`` lists under that name.

:func:`decompressed` gives the MCAP bytes of such a file as a plain file (decompressed once
per process into a private temporary folder, removed at exit), so that it is checked and read
like any other; a frame that cannot be decompressed to its end leaves the part before the
damage, and says why.  Message compression (``--compression-mode message``) is handled where
messages are read (:func:`sdc_guidance.bag.reader.message_data`).

This module never imports rclpy.
"""
from __future__ import annotations

import atexit
import shutil
import tempfile
from pathlib import Path
from typing import Optional

__all__ = ['COMPRESSED_SUFFIX', 'ZSTD_MAGIC', 'decompressed', 'is_zstd_file']

#: The suffix rosbag2 gives a file-compressed split (after ``.mcap``).
COMPRESSED_SUFFIX = '.zstd'
#: The 4 bytes a zstd frame begins with.
ZSTD_MAGIC = b'\x28\xb5\x2f\xfd'
_BLOCK = 1 << 20

_folder: Optional[Path] = None
#: (path, inode, size, mtime) -> (plain file, why it ends early or '')
_DONE: dict[tuple[str, int, int, int], tuple[Path, str]] = {}


def is_zstd_file(path: Path) -> bool:
    """Whether ``path`` begins with a zstd frame (a rosbag2 file-compressed split)."""
    try:
        with open(path, 'rb') as stream:
            return stream.read(len(ZSTD_MAGIC)) == ZSTD_MAGIC
    except OSError:
        return False


def _temporary_folder() -> Path:
    global _folder
    if _folder is None:
        _folder = Path(tempfile.mkdtemp(prefix='sdc_guidance-zstd-'))
        atexit.register(shutil.rmtree, _folder, True)
    return _folder


def decompressed(path: Path) -> tuple[Path, str]:
    """The MCAP bytes of a zstd-compressed split as a plain file.

    Parameters
    ----------
    path : pathlib.Path
        A ``.mcap.zstd`` file (one or more zstd frames).

    Returns
    -------
    (pathlib.Path, str)
        The decompressed file (in a temporary folder of this process; do not keep the path),
        and ``''``, or why decompression stopped early (the file holds what came before).
    """
    import zstandard

    stat = path.stat()
    key = (str(path.resolve()), stat.st_ino, stat.st_size, stat.st_mtime_ns)
    if key in _DONE and _DONE[key][0].exists():
        return _DONE[key]
    out = _temporary_folder() / f'{len(_DONE)}-{path.name.removesuffix(COMPRESSED_SUFFIX)}'
    problem = ''
    with open(path, 'rb') as source, open(out, 'wb') as sink:
        fresh = zstandard.ZstdDecompressor().decompressobj
        decompressor, fed = fresh(), False
        block = source.read(_BLOCK)
        try:
            while block:
                fed = True
                sink.write(decompressor.decompress(block))
                block = b''
                if decompressor.eof:       # one frame done: what follows may be another
                    block = decompressor.unused_data
                    decompressor, fed = fresh(), False
                block = block or source.read(_BLOCK)
        except zstandard.ZstdError as exc:
            problem = (f'its zstd compression is damaged ({" ".join(str(exc).split())}): '
                       'read up to the damage')
        else:
            if fed and not decompressor.eof:
                problem = 'its zstd frame ends early: read up to where it ends'
    _DONE[key] = (out, problem)
    return out, problem

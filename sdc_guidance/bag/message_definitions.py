"""Build rosbag2-compatible ``ros2msg`` schema text for ROS 2 message types.

The schema stored with each MCAP channel is the type's ``.msg`` text followed by the
text of every type it depends on, recursively, each behind a two-line delimiter.  The
layout, the dependency parsing and the dependency order reproduce rosbag2's
``LocalMessageDefinitionSource`` so our bags carry byte-identical schemas to the ones
``ros2 bag record`` writes, which keeps third-party readers (Foxglove, rosbags,
mcap_ros2) happy and lets rosbags verify the RIHS01 type hashes.

This module never imports rclpy.
"""
from __future__ import annotations

import functools
import importlib.util
import os
import re
import sys
from pathlib import Path
from typing import Callable, Iterator

from sdc_guidance.errors import MessageDefinitionNotFoundError  # noqa: F401 (re-exported)

__all__ = [
    'DELIMITER',
    'MessageDefinitionNotFoundError',
    'find_msg_file',
    'get_message_definition',
    'normalize_type_name',
]

#: Line of 80 ``=`` that rosbag2 puts before every dependency definition.
DELIMITER = '=' * 80

# Same expression as rosbag2's MSG_FIELD_TYPE_REGEX: the first token of each line,
# optionally followed by an array suffix; comments never match because '#' is excluded.
_MSG_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')

_PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8',
    'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string',
})

_ROS_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_NAME_RE = re.compile(rf'^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$')

# rosbag2 bounds the recursion the same way; a deeper chain means a cyclic definition.
_MAX_RECURSION_DEPTH = 50


def normalize_type_name(type_name: str) -> tuple[str, str, str]:
    """Split a type name into package, interface namespace and type.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` or the short ``pkg/Type`` form used inside ``.msg`` files.

    Returns
    -------
    tuple of str
        ``(package, namespace, type)``; the namespace defaults to ``msg``.

    Raises
    ------
    ValueError
        If the name is not a valid ROS interface type name.
    """
    match = _TYPE_NAME_RE.match(type_name)
    if match is None:
        raise ValueError(f'invalid ROS message type name {type_name!r}')
    package, namespace, name = match.groups()
    return package, namespace or 'msg', name


def _ament_index_share(package: str) -> Iterator[Path]:
    """Yield the package's share directory as the ament index reports it, if it can."""
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return
    try:
        yield Path(get_package_share_directory(package))
    except Exception:  # noqa: BLE001 - the index raises several unrelated types when unset
        # Without AMENT_PREFIX_PATH (plain venv) the index cannot answer; the other
        # strategies below still find the files.
        return


def _prefix_shares(package: str) -> Iterator[Path]:
    """Yield ``<prefix>/share/<package>`` for the interpreter and ament prefixes."""
    prefixes = [sys.prefix, sys.base_prefix]
    prefixes += [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in prefixes:
        yield Path(prefix) / 'share' / package


def _module_relative_shares(package: str) -> Iterator[Path]:
    """Yield ``share/<package>`` directories above the package's Python module.

    Installs that use neither the interpreter prefix nor an ament prefix (e.g. a
    ``--target`` or user-site install of the ROS wheels) still lay ``share/`` out
    beside the ``lib/pythonX.Y/site-packages`` that holds the generated module.
    """
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        return
    if spec is None or not spec.submodule_search_locations:
        return
    for location in spec.submodule_search_locations:
        for parent in Path(location).resolve().parents:
            yield parent / 'share' / package


_SHARE_STRATEGIES: tuple[Callable[[str], Iterator[Path]], ...] = (
    _ament_index_share,
    _prefix_shares,
    _module_relative_shares,
)


@functools.lru_cache(maxsize=None)
def find_msg_file(type_name: str) -> Path:
    """Locate the ``.msg`` file of a message type.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` or ``pkg/Type``.

    Returns
    -------
    pathlib.Path
        Path of the installed ``.msg`` file.

    Raises
    ------
    MessageDefinitionNotFoundError
        If no searched share directory holds the file; the message lists them.
    """
    package, namespace, name = normalize_type_name(type_name)
    searched: list[str] = []
    for strategy in _SHARE_STRATEGIES:
        for share in strategy(package):
            candidate = share / namespace / f'{name}.msg'
            if candidate.is_file():
                return candidate
            searched.append(str(share))
    unique = list(dict.fromkeys(searched))
    raise MessageDefinitionNotFoundError(
        f'no .msg definition found for message type {type_name!r} '
        f'(looked for {namespace}/{name}.msg in: {", ".join(unique) or "no share directories"})'
    )


@functools.lru_cache(maxsize=None)
def _load_spec(type_name: str) -> tuple[str, tuple[str, ...]]:
    """Read a ``.msg`` file and parse its dependencies the way rosbag2 does.

    Returns
    -------
    tuple
        The file text, unchanged, and its dependency names sorted like rosbag2's
        ``std::set`` (plain byte order), relative names qualified with the package.
    """
    package, _, _ = normalize_type_name(type_name)
    # newline='' keeps the bytes exactly as installed, as rosbag2's ifstream does.
    with find_msg_file(type_name).open(encoding='utf-8', newline='') as stream:
        text = stream.read()
    dependencies = set()
    for match in _MSG_FIELD_TYPE_RE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVE_TYPES:
            continue
        dependencies.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return text, tuple(sorted(dependencies))


def _append_recursive(type_name: str, seen: set[str], depth: int, root: str) -> str:
    """Concatenate a definition with its not-yet-emitted dependencies, depth first."""
    if depth <= 0:
        raise RecursionError(f'reached max recursion depth resolving definition of {root!r}')
    text, dependencies = _load_spec(type_name)
    parts = [text]
    for dependency in dependencies:
        if dependency in seen:
            continue
        seen.add(dependency)
        parts.append(f'\n{DELIMITER}\nMSG: {dependency}\n')
        parts.append(_append_recursive(dependency, seen, depth - 1, root))
    return ''.join(parts)


@functools.lru_cache(maxsize=None)
def get_message_definition(type_name: str) -> str:
    """Build the complete ``ros2msg`` schema text of a message type.

    Parameters
    ----------
    type_name : str
        Fully qualified type, e.g. ``nav_msgs/msg/Odometry``.

    Returns
    -------
    str
        The type's ``.msg`` text followed by each nested dependency as
        ``\\n`` + 80 ``=`` + ``\\nMSG: pkg/Type\\n`` + its text, exactly as rosbag2 writes it.

    Raises
    ------
    ValueError
        If ``type_name`` is not a valid type name.
    MessageDefinitionNotFoundError
        If the ``.msg`` file of the type or of one of its dependencies is missing;
        the message names the root type as well.
    """
    normalize_type_name(type_name)
    try:
        return _append_recursive(type_name, set(), _MAX_RECURSION_DEPTH, type_name)
    except MessageDefinitionNotFoundError as err:
        if type_name in str(err):
            raise
        raise MessageDefinitionNotFoundError(
            f'cannot build the definition of {type_name!r}: {err}'
        ) from err

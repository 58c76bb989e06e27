"""Command-line argument types: each argument is checked when it is parsed, before anything
starts, and a bad one is named in one line (``sdc-guidance demo: argument --duration: must be
a finite number of seconds > 0, got '-5'``).

Use them as argparse ``type=`` functions; :class:`ArgumentParser` turns argparse's usage
message and exit into one :class:`~sdc_guidance.errors.UsageError` line, which
:func:`sdc_guidance.app.cli.main` prints before exiting with code 2.

See Also
--------
sdc_guidance.app.overrides : checks ``--set`` values against the nodes' parameters.
"""
from __future__ import annotations

import argparse
import math
import os
from typing import Optional

from sdc_guidance.errors import DomainError, UsageError

__all__ = ['ArgumentParser', 'count', 'domain_id', 'existing_file', 'finite_number',
           'non_negative_number', 'non_negative_seconds', 'policy_table', 'positive_number',
           'positive_seconds', 'seed', 'workers']


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one-line :class:`UsageError`\\ s (not usage text and
    ``SystemExit``); its subparsers are of the same class."""

    def error(self, message: str):
        raise UsageError(f'{self.prog}: {message} (see {self.prog} --help)')


def _number(text: str, low: Optional[float], low_open: bool, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    ok = math.isfinite(value) and (low is None or (value > low if low_open else value >= low))
    if not ok:
        bound = '' if low is None else f" {'>' if low_open else '>='} {low:g}"
        raise argparse.ArgumentTypeError(f'must be a finite {what}{bound}, got {text!r}')
    return value


def positive_seconds(text: str) -> float:
    """A duration, s: finite and > 0."""
    return _number(text, 0.0, True, 'number of seconds')


def non_negative_seconds(text: str) -> float:
    """A duration or offset, s: finite and >= 0 (0 often means "none" or "to the end")."""
    return _number(text, 0.0, False, 'number of seconds')


def positive_number(text: str) -> float:
    """A finite number > 0 (a rate, a distance, a frequency)."""
    return _number(text, 0.0, True, 'number')


def non_negative_number(text: str) -> float:
    """A finite number >= 0."""
    return _number(text, 0.0, False, 'number')


def finite_number(text: str) -> float:
    """Any finite number."""
    return _number(text, None, False, 'number')


def _integer(text: str, low: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < low:
        raise argparse.ArgumentTypeError(f'must be {what} (an integer >= {low}), got {text!r}')
    return value


def seed(text: str) -> int:
    """A random seed: an integer >= 0 (numpy's generators refuse negative seeds)."""
    return _integer(text, 0, 'a random seed')


def count(text: str) -> int:
    """A number of runs or items: an integer >= 1."""
    return _integer(text, 1, 'a count')


def workers(text: str) -> int:
    """Worker processes: an integer >= 0, 0 meaning inline, without a cluster."""
    return _integer(text, 0, 'a number of worker processes')


def domain_id(text: str) -> int:
    """A ROS domain id, 0-232 (see :func:`sdc_guidance.app.domain.check_domain_id`)."""
    from sdc_guidance.app.domain import check_domain_id

    value = _integer(text, 0, 'a ROS domain id')
    try:
        return check_domain_id(value)
    except DomainError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def existing_file(text: str) -> str:
    """The path of a file that exists."""
    if not os.path.isfile(text):
        what = 'is a directory, not a file' if os.path.isdir(text) else 'does not exist'
        raise argparse.ArgumentTypeError(f'{text!r} {what}')
    return text


def policy_table(text: str) -> str:
    """A policy table: '' (the shipped table), ``builtin:<name>`` of a built-in table, or the
    path of a table file that exists."""
    from sdc_guidance.policy.defaults import BUILTIN_LOSS_TABLES, BUILTIN_PREFIX

    if not text:
        return text
    if text.startswith(BUILTIN_PREFIX):
        name = text[len(BUILTIN_PREFIX):]
        if name not in BUILTIN_LOSS_TABLES:
            raise argparse.ArgumentTypeError(
                f'no built-in table {name!r}; the built-in tables are '
                + ', '.join(BUILTIN_PREFIX + n for n in sorted(BUILTIN_LOSS_TABLES)))
        return text
    return existing_file(text)

"""Every exception the package raises on purpose, in one place (as python-control's
``control.exception``).

All derive from :class:`SdcGuidanceError`.  Those that mean *the user gave a bad input* (a
parameter, an argument, a file) also derive from :class:`UsageError`: the command line prints
their one-line message and exits with code 2, without a traceback.  Each class also keeps the
builtin base it had before this module existed, so ``except ValueError`` and the like still
catch it.  The modules that raise them re-export them under their old names (e.g.
``sdc_guidance.bag.checks.BagInputError``).

This module imports nothing of the package and nothing of ROS.

See Also
--------
sdc_guidance.app.cli.main : maps :class:`UsageError` to exit code 2.
"""
from __future__ import annotations

__all__ = [
    'SdcGuidanceError', 'UsageError',
    'ParameterError', 'BagInputError', 'PlaybackError', 'CampaignConfigError',
    'PolicyTableError', 'RecorderConfigError',
    'MessageDefinitionNotFoundError', 'SchedulerConnectionError', 'RunFailedError',
    'NodeStartError', 'DomainError', 'ForeignPublisherError', 'RerunError', 'ConvergenceError',
    'ImproperProblemError', 'SolveFailed', 'CorruptBagError', 'NotMcapError',
    'UnreadableRecordError',
    'USAGE_EXIT_CODE', 'CORRUPT_BAG_EXIT_CODE', 'BagWarning', 'TruncatedBagWarning',
    'CorruptBagWarning',
]

#: Exit code of a bad input: the ``sdc-guidance`` command on a :class:`UsageError`, and a node
#: that refuses its parameters at start-up.
USAGE_EXIT_CODE = 2
#: Exit code of a scoring command (``summarize``, ``analyze``, ``rerun``) refusing a bag that
#: fails a checksum or holds a damaged record, unless ``--allow-corrupt`` was given.
CORRUPT_BAG_EXIT_CODE = 3


class SdcGuidanceError(Exception):
    """Base of every exception the package raises on purpose."""


class UsageError(SdcGuidanceError):
    """A bad input from the user: the message is one line naming the parameter, argument or
    file; the command line prints it and exits with code 2."""


# ------------------------------------------------------------------ bad input (exit code 2)

class ParameterError(UsageError, ValueError):
    """A node parameter has an invalid value."""


class BagInputError(UsageError, ValueError):
    """A path given as a bag is not a readable bag, or not one of the scenario asked for."""


class NotMcapError(BagInputError):
    """A file of a bag does not begin with the MCAP magic."""


class PlaybackError(UsageError, ValueError):
    """A playback option is invalid; the message names the option (parameter)."""


class CampaignConfigError(UsageError, ValueError):
    """A campaign config that cannot run; the message names the bad entry."""


class PolicyTableError(UsageError, ValueError):
    """A policy-table file is malformed, corrupted, or does not fit its user."""


class RecorderConfigError(ParameterError):
    """A recorder parameter is missing or invalid; the message names it."""


# ------------------------------------------------- failures that are not the user's input

class MessageDefinitionNotFoundError(SdcGuidanceError, LookupError):
    """No ``.msg`` file could be found for a message type."""


class SchedulerConnectionError(SdcGuidanceError, ConnectionError):
    """The Dask scheduler given by address cannot be reached."""


class RunFailedError(SdcGuidanceError, RuntimeError):
    """A recorded run failed: a node exited with an error, or the bag misses messages that
    were published (the message says which and where the logs are)."""


class NodeStartError(RunFailedError):
    """A node of a run refused to start (a bad parameter: :data:`USAGE_EXIT_CODE`).

    Attributes
    ----------
    label : str
        The node's label in the run (its log is ``logs/<label>.log``).
    code : int
        Its exit code.
    log : str
        Its log file.
    fatal : list of str
        The ``[FATAL]`` lines of its log: what it refused.
    """

    def __init__(self, label: str, code: int, log: str, fatal: list) -> None:
        self.label, self.code, self.log, self.fatal = label, code, log, fatal
        reason = '; '.join(fatal) if fatal else f'exited with code {code}'
        super().__init__(f'{label} did not start: {reason} (log {log})')


class DomainError(SdcGuidanceError, RuntimeError):
    """No free ROS domain was found, or a domain id has no valid DDS ports."""


class ForeignPublisherError(SdcGuidanceError, RuntimeError):
    """Another process published on the run's topics: the bag is not the run's own."""


class RerunError(SdcGuidanceError, RuntimeError):
    """The run cannot be re-run (missing bag or parameters) or a node failed."""


class ConvergenceError(SdcGuidanceError, RuntimeError):
    """The solver did not reach its tolerance; the result must not be used."""


class ImproperProblemError(ConvergenceError):
    """Some cells cannot reach the absorbing set under any control: V is infinite there."""


class SolveFailed(SdcGuidanceError, RuntimeError):
    """A background solve or load of a policy table failed; the message says why in one
    line (:mod:`sdc_guidance.policy.background`)."""


class CorruptBagError(SdcGuidanceError):
    """A bag fails a checksum or holds a damaged record, and what reads it must not score it
    (:data:`CORRUPT_BAG_EXIT_CODE`); the message is one line saying which file, where and what
    is lost.  Not a :class:`UsageError`: the path is a bag, its bytes are not what was written."""


class UnreadableRecordError(SdcGuidanceError, ValueError):
    """One record of an MCAP file cannot be used (raised and caught inside
    :mod:`sdc_guidance.bag.mcap_scan`); the message says why, lower case, no full stop."""


# ---------------------------------------------------------------------- warning categories

class BagWarning(SdcGuidanceError, UserWarning):
    """A bag file a reader could read only in part: it reads what is intact and says so.

    Attributes
    ----------
    path : str
        The file.
    kind : str
        What is wrong with it (``'incomplete'``, ``'damage'``, ...): the command line shows
        one warning per file and kind.
    """

    def __init__(self, message: str, path: str = '', kind: str = '') -> None:
        super().__init__(message)
        self.path, self.kind = path, kind


class TruncatedBagWarning(BagWarning):
    """A bag file was not closed cleanly (killed writer); only its readable prefix is read."""


class CorruptBagWarning(BagWarning):
    """A bag file fails a checksum or holds damaged records; only what is intact is read."""

"""Whether a bag can be trusted: every file checked (:mod:`sdc_guidance.bag.mcap_scan`), what is
damaged, where, and what it costs.

The scoring commands (``summarize``, ``analyze``, ``rerun``) refuse a bag for which
:attr:`BagIntegrity.corrupt` holds (exit code :data:`~sdc_guidance.errors.CORRUPT_BAG_EXIT_CODE`)
unless asked to score what is intact; then :meth:`BagIntegrity.skipped` is what their summary
records.  A file that merely ends early (a killed recorder) is *incomplete*, not corrupt: its
readable prefix is what was recorded.

This module never imports rclpy.
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from sdc_guidance.bag.mcap_scan import FileScan
from sdc_guidance.bag.reader import bag_files, cached_scan, listed_files
from sdc_guidance.errors import BagWarning

__all__ = ['BagIntegrity', 'verify_bag']


@dataclass
class BagIntegrity:
    """What :func:`verify_bag` found in a bag.

    Attributes
    ----------
    bag : pathlib.Path
        As given.
    scans : list of FileScan
        Every file of the bag, in recording order.
    missing : list of str
        Files ``metadata.yaml`` lists that are not there.
    notes : list of str
        Other one-line findings (an unreadable ``metadata.yaml``).
    """

    bag: Path
    scans: list[FileScan] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def corrupt(self) -> bool:
        """Whether anything fails a checksum, cannot be read, or a listed file is missing."""
        return bool(self.missing or any(s.damage for s in self.scans))

    @property
    def incomplete(self) -> list[FileScan]:
        """Files that end early (their writer did not close them)."""
        return [s for s in self.scans if s.incomplete]

    def lost(self) -> Optional[dict[str, int]]:
        """Messages lost per topic over all files; ``None`` when some file cannot tell (a
        missing file always cannot)."""
        if self.missing:
            return None
        total: dict[str, int] = {}
        for scan in self.scans:
            lost = scan.lost()
            if lost is None:
                return None
            for topic, n in lost.items():
                total[topic] = total.get(topic, 0) + n
        return total

    def problems(self) -> list[str]:
        """One line per damaged file (and per missing file): where, and what is lost."""
        lines = [f'{str(self.bag)!r}: metadata.yaml lists {name}, which is missing'
                 for name in self.missing]
        for scan in self.scans:
            if scan.damage:
                lines.append(f'{scan.path.name}: {scan.describe_damage()}')
        return lines

    def describe(self) -> str:
        """One line: ``'bag 'x' is corrupt: bag_0.mcap: chunk at byte 1234 fails its CRC:
        40 messages lost (/odom 20, /cmd_vel 20)'``."""
        return f'bag {str(self.bag)!r} is corrupt: ' + ' | '.join(self.problems())

    def skipped(self) -> dict[str, Any]:
        """What a summary records of a bag scored with ``--allow-corrupt``: the messages lost
        per topic (``None``: unknown) and every damaged part (file, byte offset, what, why,
        messages lost per topic or ``None``)."""
        parts: list[dict[str, Any]] = [
            {'file': name, 'offset': None, 'what': 'file', 'reason': 'listed in metadata.yaml '
             'but missing', 'messages_lost': None} for name in self.missing]
        for scan in self.scans:
            for damage in scan.damage:
                lost = None if damage.lost is None else {
                    scan.topic(c): n for c, n in sorted(damage.lost.items()) if n}
                parts.append({'file': scan.path.name, 'offset': damage.offset,
                              'what': damage.what, 'reason': damage.reason,
                              'messages_lost': lost})
        return {'messages_lost': self.lost(), 'parts': parts}


def verify_bag(bag_path: str | os.PathLike[str]) -> BagIntegrity:
    """Check every file of a bag: chunk CRCs, data-section and summary CRCs, compressed
    frames, the records; and that every file ``metadata.yaml`` lists is there.

    Nothing is warned: the result says everything found.

    Parameters
    ----------
    bag_path : str or os.PathLike
        A bag directory, one ``.mcap`` file, or a folder of split files without
        ``metadata.yaml``.

    Returns
    -------
    BagIntegrity

    Raises
    ------
    FileNotFoundError
        If there is no bag at ``bag_path``.
    sdc_guidance.errors.NotMcapError
        If a file is not an MCAP file at all (a ``BagInputError``).
    """
    path = Path(bag_path)
    result = BagIntegrity(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always', BagWarning)
        files = bag_files(path)
        if path.is_dir():
            result.missing = listed_files(path)[1]
    result.notes = [str(w.message) for w in caught if issubclass(w.category, BagWarning)
                    and getattr(w.message, 'kind', '') == 'metadata']
    result.scans = [cached_scan(file) for file in files]
    return result

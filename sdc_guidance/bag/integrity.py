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

from mcap_ros2.decoder import DecoderFactory

from sdc_guidance.bag.mcap_scan import Damage, FileScan, describe_lost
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
    schema_damage : dict of pathlib.Path to list of Damage
        Per file, schemas that pass every checksum but cannot be parsed (their channels'
        messages cannot be decoded).
    notes : list of str
        Other one-line findings (an unreadable ``metadata.yaml``).
    """

    bag: Path
    scans: list[FileScan] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    schema_damage: dict[Path, list[Damage]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def corrupt(self) -> bool:
        """Whether anything fails a checksum, cannot be read, or a listed file is missing."""
        return bool(self.missing or self.schema_damage or any(s.damage for s in self.scans))

    @property
    def incomplete(self) -> list[FileScan]:
        """Files that end early (their writer did not close them)."""
        return [s for s in self.scans if s.incomplete]

    def _damage(self, scan: FileScan) -> list[Damage]:
        return [*scan.damage, *self.schema_damage.get(scan.path, [])]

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
            for damage in self.schema_damage.get(scan.path, []):
                for channel_id, n in (damage.lost or {}).items():
                    topic = scan.topic(channel_id)
                    total[topic] = total.get(topic, 0) + n
        return total

    def problems(self) -> list[str]:
        """One line per damaged file (and per missing file): where, and what is lost."""
        lines = [f'{str(self.bag)!r}: metadata.yaml lists {name}, which is missing'
                 for name in self.missing]
        for scan in self.scans:
            damage = self._damage(scan)
            if damage:
                parts = [d.where() for d in damage[:4]]
                if len(damage) > 4:
                    parts.append(f'and {len(damage) - 4} more damaged parts')
                lines.append(f'{scan.path.name}: ' + '; '.join(parts)
                             + f': {describe_lost(_file_lost(scan, self.schema_damage))}')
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
            for damage in self._damage(scan):
                lost = None if damage.lost is None else {
                    scan.topic(c): n for c, n in sorted(damage.lost.items()) if n}
                parts.append({'file': scan.path.name, 'offset': damage.offset,
                              'what': damage.what, 'reason': damage.reason,
                              'messages_lost': lost})
        return {'messages_lost': self.lost(), 'parts': parts}


def _file_lost(scan: FileScan, schema_damage: dict[Path, list[Damage]]
               ) -> Optional[dict[str, int]]:
    lost = scan.lost()
    if lost is None:
        return None
    lost = dict(lost)
    for damage in schema_damage.get(scan.path, []):
        for channel_id, n in (damage.lost or {}).items():
            topic = scan.topic(channel_id)
            lost[topic] = lost.get(topic, 0) + n
    return lost


def _unparsable_schemas(scan: FileScan) -> list[Damage]:
    """Schemas of a file that pass its checksums but that ``mcap_ros2`` cannot parse, as
    damage costing their channels' messages (a writer that stores no CRC cannot tell a
    damaged schema text from an intact one otherwise)."""
    factory = DecoderFactory()
    found = []
    for schema_id, schema in sorted(scan.schemas.items()):
        channels = [c for c, ch in scan.channels.items() if ch.schema_id == schema_id]
        if not channels or schema.encoding not in ('ros2msg', 'ros2idl'):
            continue
        encoding = scan.channels[channels[0]].message_encoding
        try:
            factory.decoder_for(encoding, schema)
        except Exception as exc:  # noqa: BLE001 - mcap_ros2 raises what its parser meets
            found.append(Damage(0, 'schema', f'{schema.name!r} (id {schema_id}) cannot be '
                                f'parsed ({" ".join(str(exc).split())})',
                                {c: scan.counts.get(c, 0) for c in channels}))
    return found


def verify_bag(bag_path: str | os.PathLike[str]) -> BagIntegrity:
    """Check every file of a bag: chunk CRCs, data-section and summary CRCs, compressed
    frames, the records, the schemas; and that every file ``metadata.yaml`` lists is there.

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
    sdc_guidance.bag.mcap_scan.NotMcapError
        If a file is not an MCAP file at all (a ``ValueError``).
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
    for file in files:
        scan = cached_scan(file)
        result.scans.append(scan)
        schema_damage = _unparsable_schemas(scan)
        if schema_damage:
            result.schema_damage[scan.path] = schema_damage
    return result

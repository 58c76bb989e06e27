"""Seeded corruptions of a small bag (issue 21): bit flips, blocks of garbage and of zeros,
truncations, damaged schema, channel, message-index, chunk-index and footer records and
damaged zstd / lz4 frames.  Every command that reads a bag -- ``summarize``, ``analyze``,
``bag info``, ``bag repair``, the replay and rerun reading paths -- either gives the intact
bag's result or says in one clean line what is wrong: never a traceback, never a silent
result when the mcap library's own CRC check fails; and ``bag repair`` always leaves a bag
that check passes, holding exactly the messages the reader found intact.

The commands run in-process through ``main()`` (an exception would leave it and fail the
test); a few run as real processes to show that nothing else reaches the terminal.
``SDC_BAG_FUZZ_SEEDS=N`` runs N seeds per kind instead of the suite's few.
"""
from __future__ import annotations

import json
import os
import random
import re
import shutil
import struct
import subprocess
import sys
import warnings
from collections import Counter
from pathlib import Path

import pytest
from mcap.opcode import Opcode

from sdc_guidance.app.cli import main as cli_main
from sdc_guidance.bag.integrity import verify_bag
from sdc_guidance.bag.mcap_scan import MCAP_MAGIC, scan_file
from sdc_guidance.bag.playback import BagPlayer
from sdc_guidance.bag.reader import read_messages
from sdc_guidance.errors import (CORRUPT_BAG_EXIT_CODE, USAGE_EXIT_CODE, BagInputError,
                                 BagWarning, CorruptBagWarning)
from small_bags import robot_stack_bag
from test_bag_integrity import mcap_library_error, only_file

SEEDS = range(int(os.environ.get('SDC_BAG_FUZZ_SEEDS', '4')))
#: Seeds of the variants (zstd, split): two in the suite, all of SEEDS when asked for more.
FEW = SEEDS if 'SDC_BAG_FUZZ_SEEDS' in os.environ else SEEDS[:2]
#: Corruptions of the uncompressed bag.
KINDS = ('bit_flips', 'garbage_block', 'zeroed_block', 'truncation', 'schema_record',
         'channel_record', 'message_index', 'chunk_index', 'footer')
CASES = ([(kind, 'none', seed) for kind in KINDS for seed in SEEDS]
         + [('compressed_frame', compression, seed) for compression in ('zstd', 'lz4')
            for seed in SEEDS]
         + [(kind, 'zstd', seed) for kind in ('bit_flips', 'garbage_block', 'truncation')
            for seed in FEW]
         # a bag split into three files, one of them damaged; a damaged metadata.yaml
         + [(kind, 'split', seed) for kind in ('bit_flips', 'zeroed_block', 'truncation',
                                               'chunk_index', 'footer', 'metadata_yaml')
            for seed in FEW])
#: Bytes per file of the "split" bag (three files or more).
SPLIT_SIZE = 50_000
#: The robot-stack bag's topics and message counts (small_bags.robot_stack_bag).
ROBOT_STACK_TOPICS = {'/odom': 200, '/target/observation': 80, '/cmd_vel': 200}
#: What a rerun replays of a bag's topics.
INPUTS = ('/clock', '/target/ground_truth', '/target/observation', '/odom')
#: ``SDC_BAG_FUZZ_BAG=<bag folder>``: fuzz that (uncompressed) bag instead, e.g. a demo's.
OTHER_BAG = os.environ.get('SDC_BAG_FUZZ_BAG')


class Intact:
    """The intact bag of one chunk compression, its bytes, and what ``summarize`` prints."""

    def __init__(self, bag: Path, summary: str) -> None:
        self.bag, self.summary = bag, summary
        #: the bytes of each file, by name
        self.files = {p.name: p.read_bytes() for p in sorted(bag.glob('*.mcap'))}
        self.raw = next(iter(self.files.values()))
        #: messages per topic
        self.topics: dict[str, int] = {}


@pytest.fixture(scope='module')
def intact_bags() -> dict[str, Intact]:
    return {}


@pytest.fixture
def intact(intact_bags, tmp_path_factory, capsys):
    """``intact(compression)``: the intact bag, written once per module and compression."""
    def get(compression: str) -> Intact:
        if compression not in intact_bags:
            bag = tmp_path_factory.mktemp(compression) / 'bag'
            if OTHER_BAG and compression == 'none':
                shutil.copytree(OTHER_BAG, bag)
            elif compression == 'split':
                robot_stack_bag(bag, max_bag_size=SPLIT_SIZE)
                assert len(list(bag.glob('*.mcap'))) >= 3
            else:
                robot_stack_bag(bag, compression)
            assert mcap_library_error(bag) == ''
            assert {s.compression for p in bag.glob('*.mcap') for s in scan_file(p).chunks} \
                == {compression if compression in ('zstd', 'lz4') else ''}
            capsys.readouterr()
            assert cli_main(['summarize', str(bag), '--steady-start', '0']) == 0
            summary = capsys.readouterr().out
            assert json.loads(summary)['samples'] > 0
            intact_bags[compression] = Intact(bag, summary)
            topics = Counter(m.topic for m in read_messages(bag))
            assert OTHER_BAG or topics == ROBOT_STACK_TOPICS
            intact_bags[compression].topics = dict(topics)
        return intact_bags[compression]
    return get


def records(raw: bytes, start: int, end: int) -> list[tuple[int, int, int]]:
    """(opcode, offset, content length) of the records between ``start`` and ``end``."""
    found, at = [], start
    while at < end:
        opcode, length = struct.unpack_from('<BQ', raw, at)
        found.append((opcode, at, length))
        at += 9 + length
    return found


def footer_at(raw: bytes) -> int:
    """Offset of the footer record: the last 29 bytes before the closing magic."""
    return len(raw) - len(MCAP_MAGIC) - 29


def data_records(raw: bytes) -> list[tuple[int, int, int]]:
    (summary_start,) = struct.unpack_from('<Q', raw, footer_at(raw) + 9)
    return records(raw, len(MCAP_MAGIC), summary_start)


def summary_records(raw: bytes) -> list[tuple[int, int, int]]:
    (summary_start,) = struct.unpack_from('<Q', raw, footer_at(raw) + 9)
    return records(raw, summary_start, footer_at(raw))


def _scribble(data: bytearray, at: int, n: int, rng: random.Random) -> None:
    """Overwrite ``n`` bytes at ``at`` so that at least one changes."""
    new = bytearray(rng.randbytes(n))
    new[0] = data[at] ^ (1 + rng.randrange(255))
    data[at:at + n] = new


def corrupt(raw: bytes, kind: str, rng: random.Random) -> bytes:
    """``raw`` with one seeded corruption of ``kind``."""
    data = bytearray(raw)
    if kind == 'bit_flips':
        for _ in range(20):
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
    elif kind == 'garbage_block':
        at = rng.randrange(len(data) - 512)
        data[at:at + 512] = rng.randbytes(512)
    elif kind == 'zeroed_block':
        at = rng.randrange(len(data) - 4096)
        data[at:at + 4096] = bytes(4096)
    elif kind == 'truncation':
        del data[rng.randrange(1, len(data)):]
    elif kind in ('schema_record', 'channel_record'):
        # a copy of the record, in a chunk or in the summary: its name, fields or length
        needle = b'nav_msgs/msg/Odometry' if kind == 'schema_record' else b'/target/observation'
        places = [k for k in range(len(raw)) if raw.startswith(needle, k)]
        at = rng.choice(places) + rng.randrange(-12, len(needle))
        _scribble(data, at, rng.randrange(1, 6), rng)
    elif kind in ('message_index', 'chunk_index'):
        opcode = Opcode.MESSAGE_INDEX if kind == 'message_index' else Opcode.CHUNK_INDEX
        found = data_records(raw) if kind == 'message_index' else summary_records(raw)
        at, length = rng.choice([(at, n) for op, at, n in found if op == opcode])
        _scribble(data, at + rng.randrange(9 + length), rng.randrange(1, 9), rng)
    elif kind == 'footer':
        _scribble(data, footer_at(raw) + rng.randrange(29 + len(MCAP_MAGIC)), 1, rng)
    elif kind == 'compressed_frame':
        chunks = [(at, n) for op, at, n in data_records(raw) if op == Opcode.CHUNK]
        at, length = rng.choice(chunks)
        (name_length,) = struct.unpack_from('<I', raw, at + 9 + 28)
        frame = at + 9 + 32 + name_length + 8          # the compressed records
        size = at + 9 + length - frame
        where = rng.choice(('start', 'middle', 'end'))
        offset = {'start': 0, 'middle': size // 2, 'end': size - 8}[where]
        _scribble(data, frame + offset + rng.randrange(8), rng.randrange(1, 8), rng)
    assert bytes(data) != raw
    return bytes(data)


def corrupt_text(raw: bytes, rng: random.Random) -> bytes:
    """A ``metadata.yaml`` with bytes changed, cut short, or a line dropped."""
    how = rng.choice(('bytes', 'cut', 'line'))
    if how == 'bytes':
        data = bytearray(raw)
        for _ in range(3):
            _scribble(data, rng.randrange(len(data)), 1, rng)
        return bytes(data)
    if how == 'cut':
        return raw[:rng.randrange(len(raw))]
    lines = raw.splitlines(keepends=True)
    del lines[rng.randrange(len(lines))]
    return b''.join(lines)


def clean_run(argv: list[str], capsys) -> tuple[int, str, list[str]]:
    """Exit code, stdout and stderr lines of one command, checked to be clean: no traceback
    (an exception would leave cli_main), every stderr line ``error:``/``warning:``/the
    tracking summary's reference note, exactly one ``error:`` line when it fails, none when
    it succeeds."""
    code = cli_main(argv)
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert all(line.startswith(('error: ', 'warning: ', 'reference ')) for line in lines), lines
    assert sum(line.startswith('error: ') for line in lines) == (code != 0), (code, lines)
    return code, out, lines


def readable_counts(bag: Path) -> Counter:
    """Messages per topic the reader yields (decodable ones), warnings recorded."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        counts = Counter(topic for topic, _, _ in read_messages(bag))
    return counts, [w for w in caught if issubclass(w.category, BagWarning)]


@pytest.fixture
def no_run(monkeypatch):
    """``run_scenario`` replaced: the rerun's reading path runs, no process starts; the
    contexts it was given are kept."""
    from sdc_guidance.app import scenario_run
    from sdc_guidance.app.launcher import RunFailedError

    given = []

    def stand_in(scenario, **kwargs):
        given.append(kwargs['context'])
        raise RunFailedError('stand-in: no run in the fuzz test')
    monkeypatch.setattr(scenario_run, 'run_scenario', stand_in)
    return given


# a bag's warning escaping a command or the player (not shown as one line) fails the test
@pytest.mark.filterwarnings('error::sdc_guidance.errors.BagWarning')
@pytest.mark.parametrize('kind, compression, seed', CASES)
def test_every_command_is_right_or_says_what_is_wrong(intact, no_run, kind, compression, seed,
                                                      tmp_path, capsys):
    original = intact(compression)
    copy = tmp_path / 'bag'
    shutil.copytree(original.bag, copy)
    rng = random.Random(f'{kind}-{compression}-{seed}')
    path = copy / rng.choice(sorted(original.files))
    if kind == 'metadata_yaml':
        (copy / 'metadata.yaml').write_bytes(corrupt_text((copy / 'metadata.yaml').read_bytes(),
                                                          rng))
    else:
        path.write_bytes(corrupt(original.files[path.name], kind, rng))
    library = mcap_library_error(copy)
    crc_failed = 'crc' in library.lower()
    magic_damaged = path.read_bytes()[:len(MCAP_MAGIC)] != MCAP_MAGIC
    damaged = 'metadata.yaml' if kind == 'metadata_yaml' else path.name   # named when said

    # ---- the check: at least as strict as the mcap library's
    try:
        integrity = verify_bag(copy)
    except BagInputError:
        assert magic_damaged
        integrity = None
    else:
        assert not magic_damaged
        readable = Counter()
        for scan in integrity.scans:
            for channel_id, n in scan.counts.items():
                readable[scan.topic(channel_id)] += n
        if library:
            assert integrity.corrupt or integrity.incomplete, library
        if crc_failed:
            assert integrity.corrupt, library
        lost = integrity.lost()
        if integrity.corrupt and lost is not None and not integrity.incomplete:
            # what is said lost is what is missing, on the topics named (a topic whose
            # channel record is lost everywhere is 'channel N')
            topics = original.topics
            unnamed = set(lost) - set(topics)
            assert all(re.fullmatch(r'channel \d+', name) for name in unnamed), lost
            total = {t: readable.get(t, 0) + lost.get(t, 0) for t in topics}
            assert sum(total.values()) + sum(lost[t] for t in unnamed) == sum(topics.values())
            assert all(total[t] <= topics[t] for t in topics), integrity.problems()
            if not unnamed:
                assert total == topics, integrity.problems()
    broken = integrity is None or integrity.corrupt
    sound = integrity is not None and not integrity.corrupt and not integrity.incomplete

    # ---- the reader: what the check found intact, said when something is not
    if integrity is not None:
        counts, warned = readable_counts(copy)
        assert sum(counts.values()) <= sum(readable.values())
        if sum(counts.values()) < sum(readable.values()):
            assert any(issubclass(w.category, CorruptBagWarning) for w in warned)
        if integrity.corrupt or integrity.incomplete:
            assert warned
        if sound:
            assert dict(counts) == original.topics

    # ---- summarize: refused with its own exit code, or scored, equal to the intact result
    code, out, lines = clean_run(['summarize', str(copy), '--steady-start', '0'], capsys)
    assert code in (0, USAGE_EXIT_CODE, CORRUPT_BAG_EXIT_CODE)
    if broken or crc_failed:
        assert code != 0, 'a corrupt bag scored without --allow-corrupt'
    if code == CORRUPT_BAG_EXIT_CODE:
        assert 'corrupt' in lines[-1] and damaged in lines[-1] and '--allow-corrupt' in lines[-1]
    elif code == USAGE_EXIT_CODE:
        assert str(copy) in lines[-1] or path.name in lines[-1], lines
    if sound:
        assert code == 0 and out == original.summary
    if code == 0 and not any(line.startswith('warning: ') for line in lines):
        assert out == original.summary, 'a silently different result'

    code, out, lines = clean_run(['summarize', str(copy), '--steady-start', '0',
                                  '--allow-corrupt'], capsys)
    assert code in (0, USAGE_EXIT_CODE)
    if code == 0 and broken:
        assert json.loads(out)['skipped']['parts']
        assert any('corrupt' in line or 'cannot be decoded' in line for line in lines)

    # ---- analyze
    code, _, lines = clean_run(['analyze', str(copy), '--no-plots',
                                '--output', str(tmp_path / 'a')], capsys)
    assert code in (0, USAGE_EXIT_CODE, CORRUPT_BAG_EXIT_CODE)
    if broken or crc_failed:
        assert code != 0 and not (tmp_path / 'a' / 'metrics.json').exists()

    # ---- bag info: always an answer unless the file is no MCAP at all; problems named
    code, out, _ = clean_run(['bag', 'info', '--json', str(copy)], capsys)
    assert code == (USAGE_EXIT_CODE if integrity is None else 0)
    if code == 0:
        info = json.loads(out)
        assert bool(info['corrupt']) == integrity.corrupt
        assert bool(info['incomplete']) == bool(integrity.incomplete)
        assert info['message_count'] == sum(readable.values())
        assert all(damaged in line for line in info['corrupt'])
        code, out, _ = clean_run(['bag', 'info', str(copy)], capsys)
        assert code == 0 and ('Problems:' in out) == (not sound)

    # ---- replay's reading path: the player skips what is damaged and says so
    if integrity is None:
        with pytest.raises(BagInputError):
            BagPlayer(copy)
    else:
        player = BagPlayer(copy)
        assert bool(player.damaged) == integrity.corrupt
        assert all(damaged in line for line in player.damaged)
        assert sum(1 for _ in player.messages()) == sum(readable.values())

    # ---- rerun: refused before anything starts, or its inputs are what is intact
    params = tmp_path / 'tracker.yaml'
    params.write_text('/**:\n  ros__parameters:\n    speed: 12.0\n')
    for allow in ([], ['--allow-corrupt']):
        no_run.clear()
        code, _, lines = clean_run(['rerun', str(copy), '--tracker-params', str(params),
                                    '--output', str(tmp_path / f'rerun{len(allow)}'), *allow],
                                   capsys)
        assert code in (USAGE_EXIT_CODE, CORRUPT_BAG_EXIT_CODE)
        if broken and not allow:
            assert code == CORRUPT_BAG_EXIT_CODE and not no_run
        if no_run:     # it got as far as starting the run: the inputs are what was readable
            (context,) = no_run
            assert context['inputs_replayed'] == {t: readable[t] for t in INPUTS if t in readable}
            assert 'stand-in' in lines[-1]

    # ---- bag repair: a bag the mcap library validates, holding what was readable
    code, out, lines = clean_run(['bag', 'repair', str(copy)], capsys)
    assert code == (USAGE_EXIT_CODE if integrity is None else 0), lines
    if code == 0:
        assert mcap_library_error(copy) == ''
        repaired = verify_bag(copy)
        assert not repaired.corrupt and not repaired.incomplete
        kept = Counter()
        for scan in repaired.scans:
            for channel_id, n in scan.counts.items():
                kept[scan.topic(channel_id)] += n
        assert +kept == +readable
        if integrity.corrupt:
            assert 'lost' in out
        code, _, lines = clean_run(['summarize', str(copy), '--steady-start', '0'], capsys)
        assert code in (0, USAGE_EXIT_CODE) and not any(
            line.startswith('warning: ') for line in lines)


def run_cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'sdc_guidance.app.cli', *argv],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize('command, kind, seed', [
    (['summarize', '{bag}', '--steady-start', '0'], 'garbage_block', 0),
    (['analyze', '{bag}', '--no-plots', '--output', '{tmp}/a', '--allow-corrupt'],
     'schema_record', 1),
    (['bag', 'info', '{bag}'], 'zeroed_block', 2),
    (['bag', 'repair', '{bag}'], 'compressed_frame', 0),
])
def test_in_a_real_process_nothing_but_clean_lines_reaches_the_terminal(
        intact, command, kind, seed, tmp_path):
    original = intact('zstd' if kind == 'compressed_frame' else 'none')
    copy = tmp_path / 'bag'
    shutil.copytree(original.bag, copy)
    rng = random.Random(f'{kind}-process-{seed}')
    only_file(copy).write_bytes(corrupt(original.raw, kind, rng))
    assert mcap_library_error(copy) != ''
    result = run_cli(*(a.format(bag=copy, tmp=tmp_path) for a in command))
    lines = result.stderr.splitlines()
    assert 'Traceback' not in result.stderr
    assert all(line.startswith(('error: ', 'warning: ', 'reference ')) for line in lines), lines
    assert sum(line.startswith('error: ') for line in lines) == (result.returncode != 0)
    named = result.stdout if command[0] == 'bag' else result.stderr
    assert only_file(copy).name in named
    if command[0] == 'summarize':
        assert result.returncode == CORRUPT_BAG_EXIT_CODE
    if command[1] == 'info':
        assert result.returncode == 0 and 'Problems:' in result.stdout
    if command[1] == 'repair':
        assert result.returncode == 0 and mcap_library_error(copy) == ''


def test_the_fuzz_corruptions_are_what_they_say(intact):
    """Each kind changes the record it names (a corruption that missed would test nothing)."""
    raw = intact('none').raw
    rng = random.Random(0)
    for kind, opcode in (('message_index', Opcode.MESSAGE_INDEX),
                         ('chunk_index', Opcode.CHUNK_INDEX)):
        damaged = corrupt(raw, kind, rng)
        changed = [at for at in range(len(raw)) if raw[at] != damaged[at]]
        places = data_records(raw) + summary_records(raw)
        assert all(any(op == opcode and at <= k < at + 9 + n for op, at, n in places)
                   for k in changed)
    damaged = corrupt(raw, 'footer', rng)
    assert min(k for k in range(len(raw)) if raw[k] != damaged[k]) >= footer_at(raw)
    zstd = intact('zstd').raw
    spans = scan_file(only_file(intact('zstd').bag)).chunks
    damaged = corrupt(zstd, 'compressed_frame', rng)
    changed = [at for at in range(len(zstd)) if zstd[at] != damaged[at]]
    assert any(all(s.offset + 45 < k < s.offset + s.length for k in changed) for s in spans)

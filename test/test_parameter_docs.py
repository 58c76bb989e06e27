"""docs/parameters.md is generated from the nodes' PARAMETERS specs and matches them."""
from pathlib import Path

from sdc_guidance.app import parameter_docs

ROOT = Path(__file__).resolve().parents[1]


def test_committed_parameter_docs_match_the_node_specs():
    committed = (ROOT / parameter_docs.DOCS_PATH).read_text(encoding='utf-8')
    generated = parameter_docs.render(parameter_docs.node_parameters())
    assert committed == generated, \
        f'{parameter_docs.DOCS_PATH} is out of date: run {parameter_docs.COMMAND} to update'


def _rows(text: str, node: str) -> dict[str, list[str]]:
    """parameter name -> its table cells, in the section of ``node``."""
    section = text.split(f'## `{node}`', 1)[1].split('\n## ', 1)[0]
    rows = {}
    for line in section.splitlines():
        if line.startswith('| `'):
            cells = [c.strip() for c in line.strip('|').split(' | ')]
            rows[cells[0].strip('`')] = cells
    return rows


def test_every_declared_spec_has_a_row_with_its_live_or_read_only_mode():
    from sdc_guidance.nodes import simulator, tracker
    from sdc_guidance.nodes.managed import AUTOSTART
    text = parameter_docs.render(parameter_docs.node_parameters())
    for node, specs in (('tracker', (*tracker.PARAMETERS, AUTOSTART)),
                        ('simulator', simulator.PARAMETERS)):
        rows = _rows(text, node)
        for spec in specs:
            assert rows[spec.name][4] == ('read-only' if spec.read_only else 'live'), spec.name
        assert set(rows) == {s.name for s in specs} | {'use_sim_time'}
    # a clock source refuses use_sim_time; the tracker follows /clock when asked
    assert _rows(text, 'simulator')['use_sim_time'][4] == 'read-only'
    assert _rows(text, 'tracker')['use_sim_time'][4] == 'live'
    assert _rows(text, 'tracker')['speed'][3] == '> 0'
    assert _rows(text, 'tracker')['interpolation'][3] == '`linear`, `nearest`'


def test_check_flag_names_the_command_when_the_file_is_stale(tmp_path, capsys):
    stale = tmp_path / 'parameters.md'
    stale.write_text('# old\n', encoding='utf-8')
    assert parameter_docs.main(['--check', '--output', str(stale)]) == 1
    assert f'run {parameter_docs.COMMAND} to update' in capsys.readouterr().err
    assert parameter_docs.main(['--output', str(stale)]) == 0
    assert parameter_docs.main(['--check', '--output', str(stale)]) == 0

"""README.md stays short, and every relative link in README.md and docs/*.md resolves."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README_MAX_LINES = 160

#: [text](target) and ![alt](target); the target ends at whitespace or ')'
_LINK = re.compile(r'!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+"[^"]*")?\s*\)')
_FENCE = re.compile(r'^(```|~~~).*?^\1', re.DOTALL | re.MULTILINE)


def _documents():
    return [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]


def _anchors(path: Path) -> set:
    """GitHub's heading anchors of ``path``: lower case, punctuation dropped, spaces to '-',
    a repeated heading numbered -1, -2, ..."""
    seen, anchors = {}, set()
    for line in _FENCE.sub('', path.read_text(encoding='utf-8')).splitlines():
        match = re.match(r'#{1,6}\s+(.*?)\s*#*\s*$', line)
        if not match:
            continue
        text = re.sub(r'!?\[([^\]]*)\]\([^)]*\)', r'\1', match.group(1)).replace('`', '')
        slug = re.sub(r'[^\w\- ]', '', text.lower()).replace(' ', '-')
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        anchors.add(slug if count == 0 else f'{slug}-{count}')
    return anchors


def test_readme_is_short():
    lines = (ROOT / 'README.md').read_text(encoding='utf-8').count('\n')
    assert lines <= README_MAX_LINES, \
        f'README.md has {lines} lines (at most {README_MAX_LINES}): move detail to docs/'


def test_every_relative_link_points_at_an_existing_file_and_heading():
    broken = []
    for doc in _documents():
        text = _FENCE.sub('', doc.read_text(encoding='utf-8'))   # code blocks hold no links
        for target in _LINK.findall(text):
            if re.match(r'[a-z][a-z0-9+.-]*:', target):          # http:, https:, mailto:
                continue
            path, _, anchor = target.partition('#')
            file = (doc.parent / path).resolve() if path else doc
            if not file.exists():
                broken.append(f'{doc.relative_to(ROOT)}: {target} (no such file)')
            elif anchor and file.suffix == '.md' and anchor not in _anchors(file):
                broken.append(f'{doc.relative_to(ROOT)}: {target} (no such heading)')
    assert not broken, 'broken links:\n' + '\n'.join(broken)


def test_the_link_checker_sees_a_broken_link(tmp_path):
    doc = tmp_path / 'a.md'
    doc.write_text('# Top part\n\nsee [b](b.md), [top](#top-part) and [x](#nowhere)\n')
    targets = _LINK.findall(doc.read_text())
    assert targets == ['b.md', '#top-part', '#nowhere']
    assert _anchors(doc) == {'top-part'}

"""Every relative link in README.md and docs/*.md points at a file (and heading) that exists."""

from pathlib import Path
import re

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / 'README.md'] + sorted((ROOT / 'docs').glob('*.md'))

FENCE = re.compile(r'^(```|~~~).*?^\1', re.MULTILINE | re.DOTALL)
CODE_SPAN = re.compile(r'`[^`\n]*`')
LINK = re.compile(r'!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+"[^"]*")?\s*\)')
HEADING = re.compile(r'^#{1,6}\s+(.*?)\s*#*\s*$', re.MULTILINE)


def links(text):
    """Return the link targets of a markdown text, outside code blocks and code spans."""
    return LINK.findall(CODE_SPAN.sub('', FENCE.sub('', text)))


def anchors(text):
    """Return the anchors GitHub gives the headings of a markdown text."""
    found = set()
    for heading in HEADING.findall(FENCE.sub('', text)):
        slug = re.sub(r'[^\w\- ]', '', heading.strip().lower()).replace(' ', '-')
        suffix, n = slug, 0
        while suffix in found:
            n += 1
            suffix = '{}-{}'.format(slug, n)
        found.add(suffix)
    return found


def broken_links(page):
    """Return (target, reason) of each relative link of ``page`` that does not resolve."""
    text = page.read_text(encoding='utf-8')
    broken = []
    for target in links(text):
        if re.match(r'[a-z][a-z0-9+.-]*:', target):
            continue  # http:, https:, mailto: ...
        path, _, anchor = target.partition('#')
        resolved = (page.parent / path).resolve() if path else page
        if not resolved.exists():
            broken.append((target, 'no such file'))
            continue
        if anchor and resolved.suffix == '.md':
            if anchor not in anchors(resolved.read_text(encoding='utf-8')):
                broken.append((target, 'no such heading'))
    return broken


@pytest.mark.parametrize('page', PAGES, ids=lambda page: page.relative_to(ROOT).as_posix())
def test_relative_links_resolve(page):
    assert broken_links(page) == []


def test_readme_links_every_docs_page():
    linked = {(ROOT / target.partition('#')[0]).resolve()
              for target in links((ROOT / 'README.md').read_text(encoding='utf-8'))}
    assert [page.name for page in PAGES[1:] if page not in linked] == []


def test_checker_reports_missing_files_and_headings(tmp_path):
    (tmp_path / 'docs').mkdir()
    (tmp_path / 'docs' / 'other.md').write_text('# Other page\n\n## Faults and bad input\n')
    page = tmp_path / 'README.md'
    page.write_text(
        '# Title\n\n## Running the nodes (in one process)\n\n'
        '[ok](docs/other.md) [ok](docs/other.md#faults-and-bad-input) [ok](#title)\n'
        '[ok](#running-the-nodes-in-one-process) [ok](https://example.org/x.md)\n'
        '`[code span](missing.md)`\n```\n[fenced](missing.md)\n```\n'
        '[gone](docs/gone.md) [bad](docs/other.md#faults) [bad](#nothing)\n'
        '![figure](docs/figures/none.png)\n')
    assert broken_links(page) == [
        ('docs/gone.md', 'no such file'), ('docs/other.md#faults', 'no such heading'),
        ('#nothing', 'no such heading'), ('docs/figures/none.png', 'no such file')]

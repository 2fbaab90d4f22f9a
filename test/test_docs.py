"""The README and doc/ pages: every relative link resolves, the README stays a front page.

A link in a README section that still holds a ``<!-- filled at merge`` comment may point to
a page that another branch writes; once the section is filled (the comment removed), its
links are checked like every other.
"""

import re
from pathlib import Path

from fsmc_ros.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / 'README.md'] + sorted((ROOT / 'doc').glob('*.md'))
README_MAX_LINES = 250
PENDING = '<!-- filled at merge'

FENCE = re.compile(r'^```.*?^```[ \t]*$', re.M | re.S)
LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)\)')
HEADING = re.compile(r'^(#{1,6})[ \t]+(.+?)[ \t]*#*[ \t]*$', re.M)


def _prose(text: str) -> str:
    """Text without its fenced code blocks (links and headings there are not Markdown)."""
    return FENCE.sub('', text)


def _slugs(page: Path) -> set[str]:
    """The anchors GitHub gives the headings of a page."""
    seen: dict[str, int] = {}
    out = set()
    for _, title in HEADING.findall(_prose(page.read_text(encoding='utf-8'))):
        slug = re.sub(r'[^\w\- ]', '', title.strip().lower()).replace(' ', '-')
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f'{slug}-{n}')
    return out


def _sections(text: str) -> list[str]:
    """The page cut at its level-2 headings."""
    return re.split(r'^(?=## )', text, flags=re.M)


def _links(page: Path):
    """(section text, target) for every link of a page outside code blocks."""
    for section in _sections(_prose(page.read_text(encoding='utf-8'))):
        for target in LINK.findall(section):
            yield section, target


def test_every_relative_link_resolves():
    broken = []
    for page in PAGES:
        for section, target in _links(page):
            if re.match(r'[a-z][a-z0-9+.-]*:', target):   # http:, https:, mailto:
                continue
            path, _, fragment = target.partition('#')
            dest = (page.parent / path).resolve() if path else page
            name = f'{page.relative_to(ROOT)}: {target}'
            if not dest.exists():
                if PENDING not in section:
                    broken.append(f'{name} (no such file)')
                continue
            if fragment and dest.suffix == '.md' and fragment not in _slugs(dest):
                broken.append(f'{name} (no such heading)')
    assert not broken, 'broken links:\n' + '\n'.join(broken)


def test_the_readme_is_a_front_page():
    lines = (ROOT / 'README.md').read_text(encoding='utf-8').count('\n')
    assert lines <= README_MAX_LINES, (
        f'README.md has {lines} lines (at most {README_MAX_LINES}): move reference to doc/')


def test_parameters_page_is_what_fsmc_params_prints(capsys):
    assert main(['params', '--markdown']) == 0
    printed = capsys.readouterr().out
    page = (ROOT / 'doc' / 'parameters.md').read_text(encoding='utf-8')
    table = page[page.index('| parameter |'):]
    assert table == printed, (
        'doc/parameters.md is not the output of `fsmc params --markdown`: regenerate its table')

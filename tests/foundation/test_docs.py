"""The documentation: the site under docs/ builds with `mkdocs build --strict` (a broken link,
a missing page or a bad anchor is an error there), and the README stays a short entry page whose
relative links all lead somewhere."""
import os
import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
README = ROOT / 'README.md'
README_MAX_LINES = 200

FENCE = re.compile(r'^```.*?^```', re.MULTILINE | re.DOTALL)
INLINE_CODE = re.compile(r'`[^`\n]*`')
LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)(?:\s+"[^"]*")?\)')


def test_the_site_builds_strictly(tmp_path):
    env = dict(os.environ, NO_MKDOCS_2_WARNING='1')   # material's end-of-life banner, not ours
    proc = subprocess.run([sys.executable, '-m', 'mkdocs', 'build', '--strict', '--site-dir', str(tmp_path / 'site')],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, f'mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}'
    assert (tmp_path / 'site' / 'index.html').is_file()


def readme_links(text: str) -> list[str]:
    """Link and image targets of Markdown text, outside code."""
    text = INLINE_CODE.sub('', FENCE.sub('', text))
    return LINK.findall(text)


def test_link_extraction_skips_code():
    text = '[a](docs/a.md) `[b](c.md)`\n```\n[d](e.md)\n```\n![img](bench/x.png "title")'
    assert readme_links(text) == ['docs/a.md', 'bench/x.png']


def test_the_readme_is_short_and_its_links_lead_somewhere():
    text = README.read_text()
    lines = text.count('\n') + (not text.endswith('\n'))
    assert lines <= README_MAX_LINES, f'README.md has {lines} lines; at most {README_MAX_LINES} (the rest goes to docs/)'
    links = readme_links(text)
    assert links, 'README.md links nowhere: it should point into docs/'
    broken = []
    for target in links:
        if re.match(r'[a-z][a-z0-9+.-]*:', target) or target.startswith('#'):
            continue   # a web address, or an anchor on the page itself
        path = target.split('#', 1)[0]
        if not (ROOT / path).exists():
            broken.append(target)
    assert not broken, f'README.md links to files that do not exist: {broken}'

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
    # the results page takes its tables from bench/results/ (pymdownx.snippets and mdecli/doc_site.py):
    # each included file named with its commit, its title under the page's section, its plots served
    results = (tmp_path / 'site' / 'results' / 'index.html').read_text()
    assert 'From <code>bench/results/eval/results.md</code>, ' in results
    assert re.search(r'<h3 id="[^"]*">\./mde eval: methods side by side', results), 'the eval file\'s title is not an h3 under Evaluation'
    assert (tmp_path / 'site' / 'bench' / 'results' / 'eval' / 'figure4.png').is_file()


def test_an_included_files_headings_go_under_the_page_heading_and_its_links_name_paths():
    from mdecli.doc_site import plain_links, shift_headings
    lines = ['# Title', 'text', '```', '# a comment in code', '```', '## rod_in_box', '#### deep']
    assert shift_headings(lines, 2) == ['### Title', 'text', '```', '# a comment in code', '```', '#### rod_in_box', '###### deep']
    folder = ROOT / 'bench' / 'results'
    assert plain_links(['see [the file](collect.md) and ![plot](eval/figure4.png), [web](https://x.org)'], folder) == [
        'see the file (`bench/results/collect.md`) and ![plot](bench/results/eval/figure4.png), [web](https://x.org)']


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

"""MkDocs hook (mkdocs.yml `hooks:`): a results file included into a page reads as part of it.

Pages take their tables from the files the benches write, at build time, with pymdownx.snippets
(`--8<-- "bench/results/collect.md"` on a line of its own; mkdocs.yml sets `check_paths`, so a
file that is not there fails the strict build). This hook puts its own subclass of the snippets
preprocessor in place of pymdownx's, with the same settings, so that an included file under
bench/results/ (or another Markdown file outside docs/):

- has its headings moved under the heading the snippet line stands under (its title one level
  below it), so the page's table of contents keeps its shape;
- says, under its title, which file it is and the commit that last wrote it (`git log`; "not
  committed" where the working tree changes it);
- has its relative links shown as the paths they name (they lead nowhere on the site), and its
  images shown from bench/results/.

The plots under bench/results/ are served on the site at the same paths (`on_files`), so a page
shows a bench's own plot, never a copy of it: `![...](../bench/results/eval/figure4.png)`, which
also reads on GitHub, comes to the site as `bench/results/eval/figure4.png` (`on_page_markdown`).
"""
from __future__ import annotations

import functools
import pathlib
import re
import subprocess
from typing import Any

from markdown import Markdown
from markdown.extensions import Extension
from mkdocs.structure.files import File, Files
from pymdownx.snippets import SnippetPreprocessor

ROOT = pathlib.Path(__file__).resolve().parents[1]
RESULTS = 'bench/results'
HEADING = re.compile(r'^(#{1,6})(\s)')
FENCE = re.compile(r'^\s*(```|~~~)')
INLINE_SNIPPET = re.compile(r'^\s*-+8<-+[ \t]+(["\'])(?P<path>.+?)\1\s*$')
LINK = re.compile(r'(!?)\[([^\]]*)\]\((?![a-z][a-z0-9+.-]*:|#|/)([^)\s]+)\)')


@functools.cache
def provenance(path: pathlib.Path) -> str:
    """'committed in <hash> (<date>)' for the last commit that changed `path`."""
    rel = str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)
    try:
        dirty = subprocess.run(['git', 'status', '--porcelain', '--', rel], cwd=ROOT, capture_output=True, text=True, timeout=30)
        log = subprocess.run(['git', 'log', '-1', '--format=%h %cs', '--', rel], cwd=ROOT, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return 'outside a git checkout'
    if dirty.returncode != 0 or log.returncode != 0:
        return 'outside a git checkout'
    if dirty.stdout.strip() or not log.stdout.strip():
        return 'not committed yet'
    commit, date = log.stdout.split()
    return f'committed in `{commit}` ({date})'


def shift_headings(lines: list[str], below: int) -> list[str]:
    """The included lines with their headings moved so that the first level in them comes one
    below `below` (at most 6), fenced code left alone."""
    levels = []
    fenced = False
    for line in lines:
        if FENCE.match(line):
            fenced = not fenced
        elif not fenced and (m := HEADING.match(line)):
            levels.append(len(m.group(1)))
    if not levels:
        return list(lines)
    by = below + 1 - min(levels)
    out, fenced = [], False
    for line in lines:
        if FENCE.match(line):
            fenced = not fenced
        elif not fenced and (m := HEADING.match(line)):
            line = '#' * max(1, min(6, len(m.group(1)) + by)) + line[len(m.group(1)):]
        out.append(line)
    return out


def plain_links(lines: list[str], folder: pathlib.Path) -> list[str]:
    """Relative links of an included file as the repository paths they name; its images under
    bench/results/ from where the site serves them (`on_files`)."""
    def repl(m: re.Match[str]) -> str:
        target = (folder / m.group(3)).resolve()
        rel = target.relative_to(ROOT) if target.is_relative_to(ROOT) else target
        if m.group(1) and target.is_relative_to(ROOT / RESULTS) and target.suffix == '.png':
            return f'![{m.group(2)}]({rel})'
        return f'{m.group(2)} (`{rel}`)' if m.group(1) == '' else f'(image: `{rel}`)'
    out, fenced = [], False
    for line in lines:
        if FENCE.match(line):
            fenced = not fenced
        out.append(line if fenced else LINK.sub(repl, line))
    return out


class ResultsSnippets(SnippetPreprocessor):
    """pymdownx.snippets, with what an included results file needs on a page (module docstring)."""

    def run(self, lines: list[str]) -> list[str]:
        # the level of the heading each snippet line stands under, by the path it names
        self.under: dict[str, int] = {}
        level, fenced = 1, False
        for line in lines:
            if FENCE.match(line):
                fenced = not fenced
            elif fenced:
                continue
            elif m := HEADING.match(line):
                level = len(m.group(1))
            elif m2 := INLINE_SNIPPET.match(line):
                spec = self.parse_snippet_target(m2.group('path'))
                if spec is not None:
                    self.under.setdefault(spec['path'], level)
        return super().run(lines)

    def process_snippet_lines(self, lines: list[str], target: dict[str, Any]) -> list[str]:
        path = pathlib.Path(target['snippet'])
        if target.get('is_url') or path.suffix != '.md' or path.is_relative_to(ROOT / 'docs'):
            return lines
        below = self.under.get(target['path'], 1)
        out = plain_links(shift_headings(list(lines), below), path.parent)
        rel = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
        note = f'*From `{rel}`, {provenance(path)}.*'
        first = next((i for i, line in enumerate(out) if HEADING.match(line)), None)
        if first is None:
            return [note, '', *out]
        return [*out[:first + 1], '', note, *out[first + 1:]]


class ResultsSnippetsExtension(Extension):
    """Registers ResultsSnippets in the place of pymdownx.snippets' preprocessor."""

    def __init__(self, snippet_config: dict[str, Any]):
        self.snippet_config = snippet_config
        super().__init__()

    def extendMarkdown(self, md: Markdown) -> None:
        from pymdownx.snippets import SnippetExtension
        config = SnippetExtension(**self.snippet_config).getConfigs()
        md.preprocessors.register(ResultsSnippets(config, md), 'snippet', 32)


def on_config(config: Any) -> Any:
    """Adds the extension after pymdownx.snippets, with its settings from mkdocs.yml."""
    snippet_config = dict(config['mdx_configs'].get('pymdownx.snippets', {}))
    config['markdown_extensions'].append(ResultsSnippetsExtension(snippet_config))
    return config


def on_files(files: Files, config: Any) -> Files:
    """The plots under bench/results/, served at their repository paths."""
    for p in sorted((ROOT / RESULTS).rglob('*.png')):
        files.append(File.generated(config, str(p.relative_to(ROOT)), abs_src_path=str(p)))
    return files


def on_page_markdown(markdown: str, **_: Any) -> str:
    """`../bench/results/...` (the path from docs/, which reads on GitHub) as the site serves it."""
    return markdown.replace('](../' + RESULTS + '/', '](' + RESULTS + '/')

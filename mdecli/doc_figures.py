"""Figures in the documentation checked against the committed results they come from.

A measured figure in README.md or docs/*.md either comes into the page from its file at build
time (a table of a bench/results/ file, included with pymdownx.snippets: `--8<-- "bench/results/x.md"`)
or is cited with an HTML comment right after it, invisible on the page:

    19/20 <!-- fig: eval/summary.json rod_in_box.multi_queue.goals_true of rod_in_box.multi_queue.n -->
    2.2x <!-- fig: eval/summary.json rod_in_box.one_queue.median_plan_time_s over rod_in_box.multi_queue.median_plan_time_s -->
    300-333 s <!-- fig: suite_runs.md row "9512031" row "busy loops beside=0" col "tests s" -->

The citation grammar (`fig: FILE EXPR`):

    FILE   a path under bench/results/ (or, failing that, from the repository's root); or
           git:REV:PATH, the file as commit REV holds it (for the history of a result: checked
           where git's history is at hand, passed over outside a git checkout)
    EXPR   TERM [of TERM | over TERM | minus TERM] [* NUMBER]
           `A of B`: the figure shown as a/b is A and B, both; shown as a single number it is
           A / B, and with a % after it 100 A / B. `A over B`: a ratio, A / B. `A minus B`: a
           difference. `* K` scales the result (s to ms: * 1000).
    TERM   [sum | min | max | mean | count] VALUES
    VALUES a key path into a JSON file: keys joined by dots, a "quoted" key where it holds a
           dot, an integer for a list's item, * for every item of a list, a pattern (rod_in_*)
           for the keys it matches (a figure shown as a range a-b is the least and the greatest
           of them);
           or, in a Markdown file, a table cell: row "TEXT" ... col "HEADER" [in "HEADING"] [item N]:
           the rows with a cell that reads TEXT (row "HEADER=TEXT": in that column; "A|B": A or
           B), every row term narrowing them, of the tables with the column HEADER (under a heading that
           contains HEADING); the cell's N-th number (1, the first, by default; `item 2,3`: two
           of them). A figure shown as a range a-b takes the least and the greatest of what the
           term gives, over its rows and items. Digits that are part of a name (mixed_451,
           s0) are not numbers.
           or a line of a Markdown file: line "TEXT" [after "TEXT2"] [item N]: the N-th number
           after TEXT on the first line that holds it (after the first line that holds TEXT2).
           One file a citation: both sides of `of` and `over` read FILE.

The figure is the last number before the comment on its line (a/b, a-b or a single number, with
its unit between them, at most a few letters). It matches when it is the cited value rounded to
the decimals shown: 30.8 stands for 30.75-30.85, 19 for 18.5-19.5. Prose that rounds further
than that says so in words and cites nothing it cannot match.

`python -m mdecli.doc_figures [FILE ...]` checks README.md and docs/*.md (or the files given) and
prints each problem as file:line; --list prints every cited figure beside its value.
tests/foundation/test_doc_figures.py runs the same check in the suite.

Two more checks of the same kind: a table row of a page that is a copy of a row of a file under
bench/results/ (include the file instead, so the page cannot drift from it), and a derived table
older than the results it is computed from (`DERIVED`: by the commits that last touched each).
"""
from __future__ import annotations

import argparse
import dataclasses
import fnmatch
import json
import math
import pathlib
import re
import subprocess
import sys
from typing import Any

ROOT = pathlib.Path(__file__).resolve().parents[1]
RESULTS = 'bench/results'

CITE = re.compile(r'<!--\s*fig:\s*(?P<body>.*?)\s*-->')
FENCE = re.compile(r'^\s*(```|~~~)')
NUM = r'\d{1,3}(?:,\d{3})+(?:\.\d+)?|\d+(?:\.\d+)?|\.\d+'
NUMBER = re.compile(rf'(?<![\w.])(?:{NUM})')   # a number, not the digits of a name (new4000, seed_s0)
# the figure at the end of the text before a citation: a/b, a-b or a number, then a short unit
SHOWN = re.compile(rf'(?P<a>{NUM})(?:\s*(?P<sep>/|-|–)\s*(?P<b>{NUM}))?(?P<unit>[ \t]*[A-Za-zµ%][A-Za-zµ% ]{{0,11}})?$')
TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|\S+')
AGGREGATES = ('sum', 'min', 'max', 'mean', 'count')
OPERATORS = ('of', 'over', 'minus')

# derived table -> the results it is computed from: it must not be older than any of them
DERIVED: dict[str, tuple[str, ...]] = {
    'bench/results/eval/figure4.md': ('bench/results/eval/runs.json',),
    'bench/results/eval/executed_steps.md': ('bench/results/eval/runs.json',),
    'bench/results/eval/results.md': ('bench/results/eval/runs.json',),
    'bench/results/eval/summary.json': ('bench/results/eval/runs.json',),
}


class CitationError(ValueError):
    """A citation that does not parse, or names a file, key, row or column that is not there."""


class NoHistory(CitationError):
    """A git:REV:PATH citation outside a git checkout: it cannot be checked there, and is not."""


@dataclasses.dataclass(frozen=True)
class Problem:
    path: str
    line: int
    shown: str
    cited: str
    message: str

    def __str__(self) -> str:
        return f'{self.path}:{self.line}: {self.message} (shown {self.shown!r}; cited {self.cited})'


@dataclasses.dataclass(frozen=True)
class Figure:
    """A figure as the page shows it: one number, a fraction a/b or a range a-b."""
    text: str
    values: tuple[float, ...]
    decimals: tuple[int, ...]
    kind: str          # 'number', 'fraction', 'range'
    unit: str

    @classmethod
    def parse(cls, before: str) -> Figure | None:
        text = before.rstrip().rstrip('*_`)(').rstrip()
        m = SHOWN.search(text)
        if not m:
            return None
        nums = [m.group('a')] + ([m.group('b')] if m.group('b') else [])
        kind = 'number' if not m.group('sep') else ('fraction' if m.group('sep') == '/' else 'range')
        return cls(text=m.group(0).strip(), values=tuple(float(n.replace(',', '')) for n in nums),
                   decimals=tuple(len(n.split('.')[1]) if '.' in n else 0 for n in nums),
                   kind=kind, unit=(m.group('unit') or '').strip())


def matches(value: float, shown: float, decimals: int) -> bool:
    """`shown` is `value` rounded to `decimals` places (a half unit of its last place either way)."""
    return not math.isnan(value) and abs(value - shown) <= 0.5 * 10.0 ** -decimals + 1e-9 * max(1.0, abs(value))


def _unquote(tok: str) -> str:
    return tok[1:-1].replace('\\"', '"') if len(tok) >= 2 and tok[0] == tok[-1] == '"' else tok


def _key_path(text: str) -> list[str]:
    """'a.b."c.d".*' -> ['a', 'b', 'c.d', '*']: dots split, quotes keep a key whole."""
    keys, cur, quoted = [], '', False
    for ch in text.strip():
        if ch == '"':
            quoted = not quoted
        elif ch == '.' and not quoted:
            keys.append(cur.strip())
            cur = ''
        else:
            cur += ch
    if quoted:
        raise CitationError(f'unbalanced quote in key path {text!r}')
    keys.append(cur.strip())
    if any(not k for k in keys):
        raise CitationError(f'empty key in key path {text!r}')
    return keys


def json_values(data: Any, path: list[str], where: str) -> list[float]:
    nodes = [data]
    for k in path:
        nxt = []
        for node in nodes:
            if k == '*' and isinstance(node, list):
                nxt.extend(node)
            elif any(c in k for c in '*?[') and isinstance(node, dict):
                hits = [v for key, v in node.items() if fnmatch.fnmatchcase(key, k)]
                if not hits:
                    raise CitationError(f'{where} has no key like {k!r} at {".".join(path)}')
                nxt.extend(hits)
            elif isinstance(node, dict) and k in node:
                nxt.append(node[k])
            elif isinstance(node, list) and re.fullmatch(r'-?\d+', k) and -len(node) <= int(k) < len(node):
                nxt.append(node[int(k)])
            else:
                raise CitationError(f'{where} has no key {k!r} at {".".join(path)}')
        nodes = nxt
    out = []
    for node in nodes:
        if isinstance(node, bool) or not isinstance(node, int | float):
            raise CitationError(f'{where} {".".join(path)} is not a number: {node!r}'[:200])
        out.append(float(node))
    if not out:
        raise CitationError(f'{where} {".".join(path)}: nothing there')
    return out


def _cell_text(cell: str) -> str:
    return re.sub(r'[*`]', '', cell).strip()


def markdown_tables(text: str) -> list[tuple[str, list[str], list[list[str]]]]:
    """(the heading above it, header cells, rows of cells) of every table of a Markdown text."""
    tables: list[tuple[str, list[str], list[list[str]]]] = []
    heading, lines, i = '', text.splitlines(), 0
    while i < len(lines):
        line = lines[i]
        if line.startswith('#'):
            heading = line.lstrip('#').strip()
        if line.lstrip().startswith('|') and i + 1 < len(lines) and re.fullmatch(r'\s*\|[\s:|-]+\|?\s*', lines[i + 1]):
            header = [_cell_text(c) for c in line.strip().strip('|').split('|')]
            rows, i = [], i + 2
            while i < len(lines) and lines[i].lstrip().startswith('|'):
                rows.append([_cell_text(c) for c in lines[i].strip().strip('|').split('|')])
                i += 1
            tables.append((heading, header, rows))
            continue
        i += 1
    return tables


def _nth_numbers(text: str, items: tuple[int, ...], where: str) -> list[float]:
    nums = NUMBER.findall(text)
    for item in items:
        if not 1 <= item <= len(nums):
            raise CitationError(f'{where}: no number {item} in {text!r}')
    return [float(nums[item - 1].replace(',', '')) for item in items]


def table_values(text: str, terms: dict[str, Any], where: str) -> list[float]:
    col, section, items = terms['col'], terms.get('in'), terms.get('item', (1,))
    found_col = False
    rows_out: list[float] = []
    for heading, header, rows in markdown_tables(text):
        if col not in header or (section and section not in heading):
            continue
        found_col = True
        for row in rows:
            cells = dict(zip(header, row))
            ok = True
            for want in terms['rows']:
                name, eq, val = want.partition('=')
                if eq and name in header:
                    ok = ok and cells.get(name, '') in val.split('|')
                else:
                    ok = ok and any(w in row for w in want.split('|'))
            if ok:
                rows_out += _nth_numbers(cells.get(col, ''), items, f'{where} row {terms["rows"]} col {col!r}')
    if not found_col:
        raise CitationError(f'{where} has no table with the column {col!r}' + (f' under {section!r}' if section else ''))
    if not rows_out:
        raise CitationError(f'{where}: no row {" and ".join(map(repr, terms["rows"]))} in the tables with {col!r}')
    return rows_out


def line_values(text: str, needle: str, items: tuple[int, ...], where: str, after: str | None = None) -> list[float]:
    lines = text.splitlines()
    if after is not None:
        starts = [i for i, line in enumerate(lines) if after in line]
        if not starts:
            raise CitationError(f'{where}: no line holds {after!r}')
        lines = lines[starts[0]:]
    for line in lines:
        if needle in line:
            return _nth_numbers(line.split(needle, 1)[1], items, f'{where} line {needle!r}')
    raise CitationError(f'{where}: no line holds {needle!r}' + (f' after {after!r}' if after else ''))


class Sources:
    """The cited files, read once each (paths under bench/results/, else from the root)."""

    def __init__(self, root: pathlib.Path = ROOT):
        self.root = root
        self._cache: dict[pathlib.Path, Any] = {}

    def resolve(self, name: str) -> pathlib.Path:
        if name.startswith('git:'):
            return self.root / name
        for p in (self.root / RESULTS / name, self.root / name):
            if p.is_file():
                return p
        raise CitationError(f'no file {name!r} under {RESULTS}/ or the repository')

    def read(self, path: pathlib.Path) -> Any:
        if path not in self._cache:
            rel = str(path.relative_to(self.root))
            text = self._git_show(rel[4:]) if rel.startswith('git:') else path.read_text()
            self._cache[path] = json.loads(text) if path.suffix == '.json' else text
        return self._cache[path]

    def _git_show(self, spec: str) -> str:
        """`REV:path` (path from the root; bench/results/ assumed where it is not there) as git has it."""
        rev, _, name = spec.partition(':')
        if not rev or not name:
            raise CitationError(f'git:{spec}: cite git:REV:PATH')
        for path in (name, f'{RESULTS}/{name}'):
            try:
                out = subprocess.run(['git', 'show', f'{rev}:{path}'], cwd=self.root, capture_output=True, text=True, timeout=30)
            except (OSError, subprocess.SubprocessError) as e:
                raise NoHistory(f'git:{spec}: {e}') from None
            if out.returncode == 0:
                return out.stdout
        probe = subprocess.run(['git', 'rev-parse', '--verify', '--quiet', f'{rev}^{{commit}}'], cwd=self.root,
                               capture_output=True, text=True, timeout=30)
        if probe.returncode != 0 and not self._is_checkout():
            raise NoHistory(f'git:{spec}: not a git checkout')
        raise CitationError(f'git has no {name!r} at {rev!r}')

    def _is_checkout(self) -> bool:
        out = subprocess.run(['git', 'rev-parse', '--is-inside-work-tree'], cwd=self.root, capture_output=True, text=True, timeout=30)
        return out.returncode == 0 and out.stdout.strip() == 'true'


def _term(tokens: list[str], src: Any, where: str, is_json: bool) -> tuple[list[float], str]:
    """One TERM's values and its aggregate ('' for none)."""
    agg = tokens.pop(0) if tokens and tokens[0] in AGGREGATES else ''
    if not tokens:
        raise CitationError('a term without a key, row or line')
    if is_json:
        if tokens[0] in ('row', 'col', 'line'):
            raise CitationError(f'{where} is JSON: cite a key path, not {tokens[0]!r}')
        # a key path may hold spaces: join what is left of the term
        return json_values(src, _key_path(' '.join(tokens)), where), agg
    terms: dict[str, Any] = {'rows': []}
    line = None
    while tokens:
        word = tokens.pop(0)
        if word in ('row', 'col', 'in', 'line', 'item', 'after') and not tokens:
            raise CitationError(f'{word!r} without its argument')
        if word == 'row':
            terms['rows'].append(_unquote(tokens.pop(0)))
        elif word in ('col', 'in', 'after'):
            terms[word] = _unquote(tokens.pop(0))
        elif word == 'line':
            line = _unquote(tokens.pop(0))
        elif word == 'item':
            arg = tokens.pop(0)
            if not re.fullmatch(r'\d+(,\d+)*', arg):
                raise CitationError(f'item takes numbers from 1, as 2 or 2,3: not {arg!r}')
            terms['item'] = tuple(int(i) for i in arg.split(','))
        else:
            raise CitationError(f'unknown word {word!r} in a Markdown citation (row, col, in, item, line, after)')
    if line is not None:
        return line_values(src, line, terms.get('item', (1,)), where, terms.get('after')), agg
    if 'col' not in terms or not terms['rows']:
        raise CitationError(f'{where}: a table cell needs row "..." and col "..."')
    return table_values(src, terms, where), agg


def _aggregate(values: list[float], agg: str) -> list[float]:
    if agg == 'sum':
        return [sum(values)]
    if agg == 'min':
        return [min(values)]
    if agg == 'max':
        return [max(values)]
    if agg == 'mean':
        return [sum(values) / len(values)]
    if agg == 'count':
        return [float(len(values))]
    return values


def _split(tokens: list[str], words: tuple[str, ...]) -> tuple[list[str], str, list[str]]:
    for i, t in enumerate(tokens):
        if t in words:
            return tokens[:i], t, tokens[i + 1:]
    return tokens, '', []


def evaluate(body: str, sources: Sources) -> tuple[str, list[float], list[float] | None, float]:
    """A citation's operator ('', 'of', 'over', 'minus'), its values A and B (None without an operator),
    and its scale."""
    tokens = TOKEN.findall(body)
    if len(tokens) < 2:
        raise CitationError('a citation is `fig: FILE EXPR`')
    path = sources.resolve(_unquote(tokens[0]))
    src, where, is_json = sources.read(path), str(path.relative_to(sources.root)), path.suffix == '.json'
    rest, scale = tokens[1:], 1.0
    if len(rest) >= 2 and rest[-2] == '*':
        try:
            scale = float(rest[-1])
        except ValueError:
            raise CitationError(f'* needs a number, not {rest[-1]!r}') from None
        rest = rest[:-2]
    left, op, right = _split(rest, OPERATORS)
    a, agg_a = _term(left, src, where, is_json)
    if not op:
        return op, _aggregate(a, agg_a), None, scale
    b, agg_b = _term(right, src, where, is_json)
    return op, _aggregate(a, agg_a), _aggregate(b, agg_b), scale


def check_figure(shown: Figure, body: str, sources: Sources) -> str | None:
    """None when the figure shown is what its citation gives, else why not."""
    op, a, b, scale = evaluate(body, sources)
    if shown.kind == 'fraction':
        if op != 'of' or b is None or len(a) != 1 or len(b) != 1:
            return 'a figure shown as a/b is cited as `A of B`, each one value'
        ok = matches(a[0], shown.values[0], shown.decimals[0]) and matches(b[0], shown.values[1], shown.decimals[1])
        return None if ok else f'the file gives {_fmt(a[0])}/{_fmt(b[0])}'
    if b is not None:
        if len(a) != 1 or len(b) != 1:
            return f'`{op}` needs one value on each side (sum, min, max or mean make one of several)'
        if op == 'minus':
            values = [(a[0] - b[0]) * scale]
        else:
            percent = 100.0 if op == 'of' and '%' in shown.unit else 1.0
            values = [a[0] / b[0] * percent * scale if b[0] else math.nan]
    else:
        values = [v * scale for v in a]
    if shown.kind == 'range':
        lo, hi = min(values), max(values)
        ok = matches(lo, shown.values[0], shown.decimals[0]) and matches(hi, shown.values[1], shown.decimals[1])
        return None if ok else f'the file gives {_fmt(lo)}-{_fmt(hi)}'
    if len(values) != 1:
        return f'{len(values)} values cited for one figure ({", ".join(map(_fmt, values[:6]))}); show a range or aggregate them'
    return None if matches(values[0], shown.values[0], shown.decimals[0]) else f'the file gives {_fmt(values[0])}'


def _fmt(v: float) -> str:
    return f'{v:.6g}'


def citations(text: str) -> list[tuple[int, Figure | None, str, str]]:
    """(line number, the figure before it, the text before it, the citation's body) of every
    citation outside fenced code."""
    out: list[tuple[int, Figure | None, str, str]] = []
    fenced = False
    for n, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if fenced:
            continue
        start = 0
        for m in CITE.finditer(line):
            before = line[start:m.start()]
            out.append((n, Figure.parse(before), before, m.group('body')))
            start = m.end()
    return out


def check_text(text: str, name: str, sources: Sources) -> list[Problem]:
    problems = []
    for n, figure, before, body in citations(text):
        if figure is None:
            problems.append(Problem(name, n, before[-30:].strip(), body, 'no figure right before the citation'))
            continue
        try:
            why = check_figure(figure, body, sources)
        except NoHistory:
            continue
        except CitationError as e:
            why = f'bad citation: {e}'
        if why:
            problems.append(Problem(name, n, figure.text, body, why))
    return problems


def result_rows(root: pathlib.Path = ROOT) -> dict[str, str]:
    """Every table row of the Markdown files under bench/results/ (header and rule rows aside),
    normalised, with the file it is in."""
    rows: dict[str, str] = {}
    for p in sorted((root / RESULTS).rglob('*.md')):
        for _, _, table in markdown_tables(p.read_text()):
            for row in table:
                if any(NUMBER.search(c) for c in row):
                    rows.setdefault(' | '.join(row), str(p.relative_to(root)))
    return rows


def copied_rows(text: str, name: str, rows: dict[str, str]) -> list[Problem]:
    """Table rows of a page that are copies of rows of a results file."""
    out = []
    for n, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith('|'):
            key = ' | '.join(_cell_text(c) for c in line.strip().strip('|').split('|'))
            if key in rows:
                out.append(Problem(name, n, line.strip()[:60], rows[key],
                                   f'a row copied from {rows[key]}: include the file (--8<-- "{rows[key]}") instead'))
    return out


def _commit_time(path: str, root: pathlib.Path) -> float | None:
    """When `path` last changed: its last commit's time, now where the working tree changes it,
    None outside a git checkout or for a path git does not know."""
    try:
        dirty = subprocess.run(['git', 'status', '--porcelain', '--', path], cwd=root, capture_output=True, text=True, timeout=30)
        if dirty.returncode != 0:
            return None
        if dirty.stdout.strip():
            return math.inf
        out = subprocess.run(['git', 'log', '-1', '--format=%ct', '--', path], cwd=root, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return float(out.stdout.strip()) if out.returncode == 0 and out.stdout.strip() else None


def stale_tables(root: pathlib.Path = ROOT, derived: dict[str, tuple[str, ...]] = DERIVED) -> list[Problem]:
    """Derived tables older than a result they are computed from (by their commits)."""
    out = []
    for table, sources in derived.items():
        t = _commit_time(table, root)
        for s in sources:
            ts = _commit_time(s, root)
            if t is not None and ts is not None and ts > t:
                out.append(Problem(table, 1, table, s, f'older than {s}, which it is computed from: regenerate it'))
    return out


def _name(f: pathlib.Path, root: pathlib.Path) -> str:
    return str(f.relative_to(root) if f.is_relative_to(root) else f)


def doc_files(root: pathlib.Path = ROOT) -> list[pathlib.Path]:
    return [root / 'README.md', *sorted((root / 'docs').glob('*.md'))]


def check(files: list[pathlib.Path] | None = None, root: pathlib.Path = ROOT) -> list[Problem]:
    """Every problem of the documentation's figures: citations, copied rows, stale derived tables."""
    sources, rows = Sources(root), result_rows(root)
    problems: list[Problem] = []
    for f in files or doc_files(root):
        text, name = f.read_text(), _name(f, root)
        problems += check_text(text, name, sources) + copied_rows(text, name, rows)
    return problems + stale_tables(root)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='python -m mdecli.doc_figures', description=__doc__.splitlines()[0])
    ap.add_argument('files', nargs='*', type=pathlib.Path, help='Markdown files (default: README.md and docs/*.md)')
    ap.add_argument('--list', action='store_true', help='print every cited figure beside what its file gives')
    args = ap.parse_args(argv)
    files = [f.resolve() for f in args.files] or doc_files()
    if args.list:
        sources = Sources()
        for f in files:
            for n, figure, _, body in citations(f.read_text()):
                try:
                    op, a, b, scale = evaluate(body, sources)
                    got = ', '.join(map(_fmt, a)) + (f' {op} ' + ', '.join(map(_fmt, b)) if b else '')
                    got += f' * {_fmt(scale)}' if scale != 1.0 else ''
                except CitationError as e:
                    got = f'error: {e}'
                print(f'{_name(f, ROOT)}:{n}: {figure.text if figure else "?"} <- {got}')
    problems = check(files)
    for p in problems:
        print(p)
    print(f'{len(problems)} problem(s)' if problems else 'every cited figure matches its file', file=sys.stderr)
    return 1 if problems else 0


if __name__ == '__main__':
    sys.exit(main())

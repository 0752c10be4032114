"""The documentation's figures match the committed results they come from (mdecli.doc_figures):
every cited figure in README.md and docs/*.md is its file's value as shown, no page copies a
results file's table rows, and no derived table is older than the runs it is computed from. The
checker's self-tests show it catching each kind of mistake on a small synthetic repository."""
from __future__ import annotations

import json
import pathlib
import subprocess

import pytest

from mdecli import doc_figures

ROOT = pathlib.Path(__file__).resolve().parents[2]
RATIO = 'eval/summary.json rod_in_box.single_model (simulator).median_plan_time_s over rod_in_box.multi_queue.median_plan_time_s'
GOALS = 'eval/summary.json rod_in_box.multi_queue.goals_true of rod_in_box.multi_queue.n'


def test_every_cited_figure_in_the_readme_and_the_docs_matches_its_file():
    problems = doc_figures.check()
    assert not problems, 'figures that differ from their files (file:line, shown, cited):\n' + '\n'.join(map(str, problems))


def test_the_docs_cite_figures_and_include_results():
    """The check above has something to check: the results page cites figures and includes
    tables, so a page that lost its citations would not pass silently."""
    text = (ROOT / 'docs' / 'results.md').read_text()
    assert len(doc_figures.citations(text)) >= 20
    assert '--8<-- "bench/results/eval/results.md"' in text


@pytest.fixture
def repo(tmp_path):
    """A repository in miniature: bench/results/ with a JSON summary and a Markdown table."""
    results = tmp_path / 'bench' / 'results'
    (results / 'eval').mkdir(parents=True)
    (results / 'eval' / 'summary.json').write_text(json.dumps({
        'rod_in_box': {'multi_queue': {'n': 20, 'goals_true': 19, 'median_plan_time_s': 0.04249},
                       'single_model (simulator)': {'n': 20, 'goals_true': 9, 'median_plan_time_s': 1.3074}},
        'rod_in_drawer': {'multi_queue': {'n': 20, 'goals_true': 20, 'median_plan_time_s': 0.1457}}}))
    (results / 'suite_runs.md').write_text(
        '# runs\n\n| when | commit | busy loops beside | tests s | result |\n|---|---|---:|---:|---|\n'
        '| 12-17 02:22 | 9512031 | 0 | 311 | 478 passed |\n| 12-17 02:30 | 9512031 | 0 | 300 | 478 passed |\n'
        '| 12-17 03:04 | 9512031 | 2 | 421 | 478 passed |\n| 12-23 10:00 | abcdef0 | 0 | 398 | 564 passed |\n\n'
        'Two runs / one: **1.40x** the rate.\n')
    return tmp_path


def _check(repo: pathlib.Path, line: str) -> list[doc_figures.Problem]:
    page = repo / 'page.md'
    page.write_text(f'# A page\n\n{line}\n')
    return [p for p in doc_figures.check([page], root=repo) if p.path == 'page.md']


@pytest.mark.parametrize('line', [
    '19/20 <!-- fig: eval/summary.json rod_in_box.multi_queue.goals_true of rod_in_box.multi_queue.n -->',
    '**19/20** <!-- fig: eval/summary.json rod_in_box.multi_queue.goals_true of rod_in_box.multi_queue.n -->',
    f'30.8x <!-- fig: {RATIO} -->',
    f'31x <!-- fig: {RATIO} -->',
    '0.042 s <!-- fig: eval/summary.json rod_in_box.multi_queue.median_plan_time_s -->',
    '42 ms <!-- fig: eval/summary.json rod_in_box.multi_queue.median_plan_time_s * 1000 -->',
    '95 % <!-- fig: eval/summary.json rod_in_box.multi_queue.goals_true of rod_in_box.multi_queue.n -->',
    '39 <!-- fig: eval/summary.json sum rod_in_*.multi_queue.goals_true -->',
    '19-20 <!-- fig: eval/summary.json rod_in_*.multi_queue.goals_true -->',
    '300-311 s <!-- fig: suite_runs.md row "9512031" row "busy loops beside=0" col "tests s" -->',
    '421 s <!-- fig: suite_runs.md row "9512031" row "busy loops beside=2" col "tests s" -->',
    '564 <!-- fig: suite_runs.md row "abcdef0" col "result" --> tests in 398 s <!-- fig: suite_runs.md row "abcdef0" col "tests s" -->',
    '1.40x <!-- fig: suite_runs.md line "Two runs / one:" -->',
])
def test_a_figure_as_its_file_gives_it_passes_rounded_to_the_decimals_shown(repo, line):
    assert _check(repo, line) == []


@pytest.mark.parametrize('line, says', [
    ('18/20 <!-- fig: eval/summary.json rod_in_box.multi_queue.goals_true of rod_in_box.multi_queue.n -->', 'gives 19/20'),
    (f'26.7x <!-- fig: {RATIO} -->', 'gives 30.7'),
    # one decimal more than the file holds to it: 0.0425 is not 0.043
    ('0.043 s <!-- fig: eval/summary.json rod_in_box.multi_queue.median_plan_time_s -->', 'gives 0.04249'),
    ('300-333 s <!-- fig: suite_runs.md row "9512031" row "busy loops beside=0" col "tests s" -->', 'gives 300-311'),
    ('398 s <!-- fig: suite_runs.md row "9512031" col "tests s" -->', '3 values cited for one figure'),
    ('19/20 <!-- fig: eval/summary.json rod_in_box.multi_queue.goals_true -->', 'cited as `A of B`'),
])
def test_a_figure_that_differs_from_its_file_fails_naming_what_the_file_gives(repo, line, says):
    problems = _check(repo, line)
    assert len(problems) == 1 and problems[0].path == 'page.md' and problems[0].line == 3, problems
    assert says in problems[0].message, problems[0]


@pytest.mark.parametrize('line, says', [
    ('19 <!-- fig: eval/nosuch.json rod_in_box.multi_queue.goals_true -->', "no file 'eval/nosuch.json'"),
    ('19 <!-- fig: eval/summary.json rod_in_box.one_queue.goals_true -->', "no key 'one_queue'"),
    ('300 s <!-- fig: suite_runs.md row "fffffff" col "tests s" -->', "no row 'fffffff'"),
    ('300 s <!-- fig: suite_runs.md row "9512031" col "minutes" -->', "no table with the column 'minutes'"),
    ('3 <!-- fig: suite_runs.md line "not there" -->', "no line holds 'not there'"),
    ('every run <!-- fig: eval/summary.json rod_in_box.multi_queue.n -->', 'no figure right before the citation'),
])
def test_a_citation_whose_file_key_or_row_is_not_there_fails(repo, line, says):
    problems = _check(repo, line)
    assert len(problems) == 1, problems
    assert says in problems[0].message, problems[0]


def test_citations_in_fenced_code_are_examples_not_figures(repo):
    assert _check(repo, f'```\n18/20 <!-- fig: {GOALS} -->\n```') == []


def test_a_page_that_copies_a_results_files_row_fails(repo):
    problems = _check(repo, '| when | commit |\n|---|---|\n| 12-17 03:04 | 9512031 | 2 | 421 | 478 passed |')
    assert len(problems) == 1 and 'copied from bench/results/suite_runs.md' in problems[0].message, problems


def _git(repo: pathlib.Path, *args: str) -> None:
    subprocess.run(['git', *args], cwd=repo, check=True, capture_output=True,
                   env={'GIT_AUTHOR_NAME': 't', 'GIT_AUTHOR_EMAIL': 't@t', 'GIT_COMMITTER_NAME': 't',
                        'GIT_COMMITTER_EMAIL': 't@t', 'PATH': '/usr/bin:/bin', 'HOME': str(repo)})


def test_a_derived_table_older_than_its_runs_fails_and_git_history_is_citable(repo):
    eval_dir = repo / 'bench' / 'results' / 'eval'
    (eval_dir / 'runs.json').write_text('[]')
    (eval_dir / 'figure4.md').write_text('# figure 4\n')
    derived = {'bench/results/eval/figure4.md': ('bench/results/eval/runs.json',)}
    _git(repo, 'init', '-q')
    _git(repo, 'add', '.')
    _git(repo, 'commit', '-q', '-m', 'one run', '--date', '2026-12-22T10:00:00')
    assert doc_figures.stale_tables(repo, derived) == []
    first = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=repo, capture_output=True, text=True).stdout.strip()
    # a rerun lands without its derived table
    (eval_dir / 'runs.json').write_text('[{}]')
    summary = json.loads((eval_dir / 'summary.json').read_text())
    summary['rod_in_box']['multi_queue']['goals_true'] = 20
    (eval_dir / 'summary.json').write_text(json.dumps(summary))
    stale = doc_figures.stale_tables(repo, derived)
    assert len(stale) == 1 and 'older than bench/results/eval/runs.json' in stale[0].message, stale
    # the run before stays citable from git's history; the working tree's file has moved on
    line = f'19/20 <!-- fig: git:{first}:eval/summary.json rod_in_box.multi_queue.goals_true of rod_in_box.multi_queue.n -->'
    assert _check(repo, line) == []
    assert 'gives 20/20' in _check(repo, line.replace(f'git:{first}:', ''))[0].message
    assert 'git has no' in _check(repo, line.replace('eval/summary', 'eval/nosuch'))[0].message

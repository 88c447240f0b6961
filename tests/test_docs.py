"""The README is short and leads to every docs page; every link resolves; every figure is shown once; every
table of measured figures names the command that regenerates it."""

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
DOCS = sorted((REPO / "docs").glob("*.md"))
PAGES = [README, *DOCS]
FIGURES = sorted((REPO / "docs" / "figures").glob("*.png"))

README_MAX_LINES = 200
# a line that regenerates figures: one of saltorch's command lines, an experiment or benchmark script, or the
# test or timeit run that prints them
COMMAND = re.compile(r"python (-m saltorch\.|experiments/|benchmarks/|-m pytest|-m timeit)")
COMMAND_REACH = 12  # lines above a table's header where its command may stand
# a table that holds no measured figure (a layout, the files of a run) says so on the line above it
NOT_A_RESULT = re.compile(r"<!--\s*not a result\b.*-->")
MAX_EXEMPT_TABLES = 5
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def relative_links(text: str) -> list[str]:
    """Every link target of ``text`` that is a path (no scheme, no page anchor alone), its anchor cut."""
    targets = []
    for target in LINK.findall(text):
        if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue
        targets.append(target.split("#", 1)[0])
    return targets


def tables(lines: list[str]) -> list[tuple[int, int]]:
    """``(header, end)`` line indices of each Markdown table: a ``|`` line over a ``|---|`` separator, up to the
    first line that does not start with ``|`` (fenced code is skipped)."""
    found, fenced, index = [], False, 0
    while index < len(lines):
        line = lines[index]
        if line.lstrip().startswith("```"):
            fenced = not fenced
        elif (not fenced and line.startswith("|") and index + 1 < len(lines)
              and re.match(r"\|\s*:?-{3,}", lines[index + 1])):
            end = index + 2
            while end < len(lines) and lines[end].startswith("|"):
                end += 1
            found.append((index, end))
            index = end
            continue
        index += 1
    return found


def table_problems(text: str, name: str = "page") -> tuple[list[str], int]:
    """The tables of ``text`` that name no command, and how many are marked as holding no result."""
    lines = text.splitlines()
    problems, exempt = [], 0
    for header, end in tables(lines):
        above = [line for line in lines[max(0, header - COMMAND_REACH):header]]
        nearest = next((line for line in reversed(above) if line.strip()), "")
        if NOT_A_RESULT.search(nearest):
            exempt += 1
            continue
        caption = next((line for line in lines[end:end + 2] if line.strip()), "")
        if not any(COMMAND.search(line) for line in above + [caption]):
            problems.append(f"{name}:{header + 1}: table {lines[header][:60]!r} names no command within "
                            f"{COMMAND_REACH} lines above it or in its caption")
    return problems, exempt


def test_readme_is_short():
    count = len(README.read_text().splitlines())
    assert count <= README_MAX_LINES, f"README.md has {count} lines, at most {README_MAX_LINES}"


def test_every_docs_page_is_linked_from_the_readme():
    linked = {(README.parent / target).resolve() for target in relative_links(README.read_text())}
    missing = [page.name for page in DOCS if page.resolve() not in linked]
    assert not missing, f"docs pages the README does not link: {missing}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(REPO).as_posix())
def test_every_relative_link_resolves(page):
    broken = [target for target in relative_links(page.read_text()) if not (page.parent / target).exists()]
    assert not broken, f"{page.relative_to(REPO)}: links to missing files {broken}"


def test_every_figure_is_shown_exactly_once():
    assert FIGURES, "docs/figures/ holds no figure"
    links = {figure: 0 for figure in FIGURES}
    mentions = {figure: 0 for figure in FIGURES}
    for page in PAGES:
        text = page.read_text()
        for target in relative_links(text):
            resolved = (page.parent / target).resolve()
            if resolved in links:
                links[resolved] += 1
        for figure in FIGURES:
            mentions[figure] += len(re.findall(rf"(?<![\w.-]){re.escape(figure.name)}", text))
    wrong = {f.name: (links[f], mentions[f]) for f in FIGURES if links[f] != 1 or mentions[f] != 1}
    assert not wrong, f"figures not linked exactly once, or named again (links, mentions): {wrong}"


def test_every_table_names_the_command_that_regenerates_it():
    problems, exempt = [], 0
    for page in PAGES:
        found, marked = table_problems(page.read_text(), page.relative_to(REPO).as_posix())
        problems += found
        exempt += marked
    assert not problems, "\n".join(problems)
    assert exempt <= MAX_EXEMPT_TABLES, f"{exempt} tables marked 'not a result': keep such exemptions few"


def test_the_table_check_fails_on_a_table_without_its_command():
    table = "| tracker | AUC |\n|---|---|\n| a | 0.5 |\n"
    assert table_problems("Some prose.\n\n" + table)[0]  # no command: reported
    assert table_problems("Some prose.\n" + table + "\n" + "filler\n" * 3)[0]
    far = "```bash\npython -m saltorch.evaluate --out x\n```\n" + "prose\n" * COMMAND_REACH + table
    assert table_problems(far)[0]  # the command is too far above
    assert not table_problems("```bash\npython -m saltorch.evaluate --out x\n```\n" + table)[0]
    assert not table_problems("Made by `python benchmarks/x.py`:\n\n" + table)[0]
    assert not table_problems(table + "\nFrom `python experiments/x.py --out y`.\n")[0]  # its caption
    assert table_problems("<!-- not a result -->\n" + table) == ([], 1)
    # a command inside a fenced block of pipes is no table
    assert tables("```\n| a |\n|---|\n```\n".splitlines()) == []

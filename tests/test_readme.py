"""The README opens with the two commands users run, and CI runs the second one exactly."""

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    text = (REPO / "README.md").read_text()
    block = re.search(r"```(?:bash|sh)?\n(.*?)```", text, re.S)
    assert block, "README.md must open with a code block of commands"
    before = text[: block.start()]
    assert before.count("\n") <= 3, "the commands must come first, right under the title"
    return [line for line in block.group(1).splitlines() if line.strip() and not line.startswith("#")]


def test_readme_opens_with_exactly_two_commands():
    run, test = readme_commands()
    assert "torch==2.13.0" in run and "python -m saltorch.run configs/default.yaml" in run
    assert "torch==2.13.0" in test and "pytest" in test


def test_ci_runs_the_readme_test_command():
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert readme_commands()[1] in ci


def test_the_python_quick_start_runs_as_written(monkeypatch, capsys):
    text = (REPO / "README.md").read_text()
    block = re.search(r"### Python quick start\n```python\n(.*?)```", text, re.S)
    assert block, "README.md must keep its Python quick start"
    monkeypatch.chdir(REPO)  # it reads configs/default.yaml
    import sys
    import types

    main = types.ModuleType("__main__")  # the learned map is named __main__:Brightness, as in a script
    monkeypatch.setitem(sys.modules, "__main__", main)
    exec(compile(block.group(1), "README.md", "exec"), main.__dict__)
    printed = capsys.readouterr().out
    assert "['contrast', 'center_surround', 'distribution', 'learned']" in printed
    assert main.__dict__["fused"].shape == (8, 1, 240, 320) and main.__dict__["result"].boxes.shape == (30, 4)

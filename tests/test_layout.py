"""The package tree is the architecture: the stages import one way, base -> saliency -> tracking -> evaluation
-> the command lines, so a stage can be read, tested and replaced without the ones after it."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "saltorch"

# each room, and the rooms it may import from (besides itself)
LAYERS = {
    "base": set(),  # config, errors, outputs, boxes, data/
    "saliency": {"base"},
    "tracking": {"base", "saliency"},
    "evaluation": {"base", "saliency", "tracking"},
    "integrations": {"base", "saliency", "tracking", "evaluation"},
    "commands": {"base", "saliency", "tracking", "evaluation"},  # run, evaluate, sweep, saliency_eval
}
COMMANDS = {"run", "evaluate", "sweep", "saliency_eval"}


def room(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1:
        return "base"
    if parts[1] in {"saliency", "tracking", "evaluation", "integrations"}:
        return parts[1]
    return "commands" if parts[1] in COMMANDS else "base"


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def saltorch_imports(path: Path) -> set[str]:
    """Every saltorch module the file imports, at the top or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {name for name in found if name == "saltorch" or name.startswith("saltorch.")}


# saltorch/__init__.py names the entry points of every stage (loaded on first use), so it is left out
FILES = sorted(set(PACKAGE.rglob("*.py")) - {PACKAGE / "__init__.py"})


@pytest.mark.parametrize("path", FILES, ids=lambda p: module_name(p))
def test_imports_point_one_way(path):
    here = room(module_name(path))
    wrong = sorted(name for name in saltorch_imports(path)
                   if name != "saltorch" and room(name) != here and room(name) not in LAYERS[here])
    assert not wrong, f"{module_name(path)} ({here}) imports {wrong}, which come after it"


def test_rooms_are_the_stages():
    assert {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()} == {
        "data", "saliency", "tracking", "evaluation", "integrations"}
    top = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__", "__main__"}
    assert top == COMMANDS | {"config", "errors", "outputs", "boxes"}


def test_the_check_sees_a_wrong_import(tmp_path):
    wrong = tmp_path / "x.py"
    wrong.write_text("def f():\n    from saltorch.tracking.filter import ParticleFilter\n")
    assert saltorch_imports(wrong) == {"saltorch.tracking.filter"}
    assert room("saltorch.tracking.filter") not in LAYERS["saliency"]

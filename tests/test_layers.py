"""The package's layers: every import inside ``sadrl`` goes to the same layer or one below it, and
no file is longer than 400 lines (docs/ARCHITECTURE.md draws the layers)."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "sadrl"

#: Bottom (0) to top; a module may import from its own layer and those below.
LAYERS = {
    "sadrl": 0, "sadrl.io": 0, "sadrl.errors": 0, "sadrl.video": 0, "sadrl.compiling": 0,
    "sadrl.envs": 1,
    "sadrl.modules": 2,
    "sadrl.scenarios": 3, "sadrl.evaluate": 3, "sadrl.episode_stats": 3, "sadrl.watch": 3, "sadrl.gym_views": 3, "sadrl.plots": 3,
    "sadrl.trainers": 4, "sadrl.evaluation_report": 4,
    "sadrl.experiments": 5, "sadrl.bench": 5,
    "sadrl.cli": 6, "sadrl.__main__": 6,
}


def layer(module: str) -> int:
    parts = module.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in LAYERS:
            return LAYERS[".".join(parts[:k])]
    raise KeyError(module)


def modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        name = ".".join(p for p in rel.parts if p != "__init__")
        yield name, path


def imports(path: Path, name: str):
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names if a.name.startswith("sadrl"))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                yield ".".join(base + ([node.module] if node.module else []))
            elif node.module and node.module.startswith("sadrl"):
                yield node.module


def test_every_module_has_a_layer():
    assert [name for name, _ in modules() if _missing(name)] == []


def _missing(name):
    try:
        layer(name)
        return False
    except KeyError:
        return True


@pytest.mark.parametrize("name, path", list(modules()), ids=lambda v: v if isinstance(v, str) else "")
def test_imports_go_down_the_layers(name, path):
    upward = [m for m in imports(path, name) if layer(m) > layer(name)]
    assert upward == [], f"{name} (layer {layer(name)}) imports from above: {upward}"


def test_no_file_is_longer_than_400_lines():
    long = {str(p.relative_to(PACKAGE)): n for _, p in modules() if (n := len(p.read_text().splitlines())) > 400}
    assert long == {}


def test_an_upward_import_is_caught(tmp_path):
    fake = tmp_path / "highway.py"
    fake.write_text("import torch\nfrom sadrl.modules.pilot import Pilot\nfrom .geometry import wrap_angle\n"
                    "def f():\n    from sadrl.trainers import a2c\n")
    found = list(imports(fake, "sadrl.envs.highway"))
    assert found == ["sadrl.modules.pilot", "sadrl.envs.geometry", "sadrl.trainers"]
    assert [m for m in found if layer(m) > layer("sadrl.envs.highway")] == ["sadrl.modules.pilot", "sadrl.trainers"]

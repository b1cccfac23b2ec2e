"""The launch files name only what the package installs (the launch packages are not installable here, so the
files are read, not run): every executable is a console script of setup.py that imports, every parameter file
exists in config/, every remapped topic is one the package's nodes use; and setup.py installs them."""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.colcon

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILES = sorted((ROOT / "launch").glob("*.launch.py"))


def console_scripts() -> dict[str, str]:
    """name -> 'module:function' from setup.py's console_scripts."""
    text = (ROOT / "setup.py").read_text()
    block = text[text.index('"console_scripts": ['):]
    block = block[:block.index("]")]
    return dict(re.findall(r'"([\w-]+) = ([\w.]+:\w+)"', block))


def _literal_strings(root: Path) -> set[str]:
    out: set[str] = set()
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                out.add(node.value)
    return out


TOPICS = {s.lstrip("/") for s in _literal_strings(ROOT / "planner_scp") | _literal_strings(ROOT / "choreographer_sim")
          if re.fullmatch(r"/?[a-z_]+(/[a-z_]+)+|/clock", s)}


def launch_references(source: str) -> list[dict]:
    """Every launch_ros Node(...) of a launch file: package, executable, remappings."""
    tree = ast.parse(source)
    consts = {t.id: n.value.value for n in tree.body if isinstance(n, ast.Assign) and isinstance(n.value, ast.Constant)
              for t in n.targets if isinstance(t, ast.Name)}

    def value(expr: ast.expr) -> object:
        return consts[expr.id] if isinstance(expr, ast.Name) and expr.id in consts else ast.literal_eval(expr)

    nodes = []
    for call in ast.walk(tree):
        if not (isinstance(call, ast.Call) and getattr(call.func, "id", getattr(call.func, "attr", "")) == "Node"):
            continue
        kw = {k.arg: k.value for k in call.keywords}
        ref = {"package": value(kw["package"]), "executable": value(kw["executable"]),
               "remappings": [tuple(value(e)) for e in kw["remappings"].elts] if "remappings" in kw else []}
        nodes.append(ref)
    return nodes


def parameter_files(source: str) -> list[str]:
    """The parameter files a launch file names: os.path.join(share, "config", NAME) and "NAME.yaml" literals."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "join":
            parts = [a.value for a in node.args if isinstance(a, ast.Constant) and isinstance(a.value, str)]
            if parts[:1] == ["config"] and len(parts) > 1:
                out.append("/".join(parts[1:]))
    return out


def problems(source: str) -> list[str]:
    """What a launch file names that the package does not have."""
    scripts = console_scripts()
    out = []
    for ref in launch_references(source):
        if ref["package"] != "planner_scp":
            out.append(f"package {ref['package']}")
        if ref["executable"] not in scripts:
            out.append(f"executable {ref['executable']}")
        for src, _dst in ref["remappings"]:
            if src.lstrip("/") not in TOPICS:
                out.append(f"remapping of {src}")
    for f in parameter_files(source):
        if not (ROOT / "config" / f).is_file():
            out.append(f"parameter file {f}")
    return out


def test_there_are_launch_files_for_the_planner_and_the_stack():
    names = {p.name for p in LAUNCH_FILES}
    assert {"planner.launch.py", "stack.launch.py"} <= names
    stack = {r["executable"] for r in launch_references((ROOT / "launch" / "stack.launch.py").read_text())}
    assert stack == {"planner_scp", "choreographer", "simulator", "planner_trapezoidal", "recorder"}


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=lambda p: p.name)
def test_a_launch_file_names_only_what_exists(path):
    assert problems(path.read_text()) == []
    assert launch_references(path.read_text()) and parameter_files(path.read_text())
    tree = ast.parse(path.read_text())
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)


def test_the_check_catches_what_does_not_exist():
    bad = ('Node(package="planner_scp", executable="planner_rrt", parameters=[os.path.join(share, "config", '
           '"nope.yaml")], remappings=[("mob/no_such_topic", "x")])')
    assert set(problems(bad)) == {"executable planner_rrt", "remapping of mob/no_such_topic", "parameter file nope.yaml"}
    assert "loc/pose" in TOPICS and "mob/mapper/hazard" in TOPICS and "gnc/control/goal" in TOPICS


def test_every_console_script_imports():
    scripts = console_scripts()
    assert {"planner_scp", "choreographer", "simulator", "planner_trapezoidal", "recorder", "mission",
            "choreographer_sim", "planner-scp"} <= set(scripts)
    for name, target in scripts.items():
        module, func = target.split(":")
        try:
            obj = getattr(importlib.import_module(module), func)
        except ImportError as exc:
            if "rclpy" in str(exc) or "_msgs" in str(exc):
                continue  # a ROS node without the ROS wheels
            raise AssertionError(f"console script {name} = {target}: {exc}") from None
        assert callable(obj), name


def test_setup_installs_the_launch_files_the_license_and_the_config():
    text = (ROOT / "setup.py").read_text()
    assert 'share_files("launch")' in text and 'share_files("config")' in text and '["LICENSE"]' in text

"""The package: its core imports no ROS, its README example runs, its env script keeps one log dir.

(The colcon build and its first run: ``test_install.py``.)
"""

import os
import subprocess
import sys

from conftest import REPO


def test_model_core_imports_no_ros():
    code = (
        "import sys; import microwalk_ros.core.simulation, microwalk_ros.core.summary, microwalk_ros.studies.sweep; "
        "bad = [m for m in sys.modules if m.startswith(('rclpy', 'rosidl', 'std_msgs'))]; print(bad); assert not bad"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_readmes_python_example_runs_without_ros():
    """The README's library example is code a user copies: it must run as written, without ROS."""
    text = (REPO / "README.md").read_text()
    section = text[text.index("**The Python library**") :]
    code = section[section.index("```python\n") + len("```python\n") : section.index("\n```\n")]
    imports = [line for line in code.splitlines() if line.startswith(("import ", "from "))]
    assert len(imports) <= 3 and all(".core." not in i and ".studies." not in i for i in imports), imports
    check = "\nimport sys; bad = [m for m in sys.modules if m.startswith(('rclpy', 'rosidl'))]; assert not bad, bad\n"
    r = subprocess.run([sys.executable, "-c", code + check], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    speed, spread, sheet = r.stdout.splitlines()[:3]
    assert speed.endswith("]") and " mm/s, feet in contact [" in speed
    assert float(speed.split()[0]) > 1.0  # the 80 mm robot walks at 120 Hz, 30 V
    assert spread.startswith("[") and "[" in sheet


def test_env_script_keeps_one_log_directory_however_often_it_is_sourced(tmp_path):
    """Every command sources scripts/env.sh; a fresh log directory per run piled up in /tmp."""
    env = {k: v for k, v in os.environ.items() if k != "ROS_LOG_DIR"}
    env.update(TMPDIR=str(tmp_path), MICROWALK_VENV=sys.prefix)
    script = f'. "{REPO}/scripts/env.sh" && printf %s "$ROS_LOG_DIR" && printf " %s" "$ROS_AUTOMATIC_DISCOVERY_RANGE"'
    runs = [
        subprocess.run(["bash", "-c", script], env=env, capture_output=True, text=True, check=True) for _ in range(3)
    ]
    seen = {r.stdout for r in runs}
    assert seen == {f"{tmp_path}/microwalk-roslog-{os.getuid()} LOCALHOST"}
    assert [p.name for p in tmp_path.iterdir()] == [f"microwalk-roslog-{os.getuid()}"]


# which subpackage may import which: the model core at the bottom, the shells on top
LAYERS = {
    "core": set(),
    "io": {"core"},
    "studies": {"core", "io"},
    "diagnosis": {"core", "io", "studies"},
    "ros": {"core", "io", "studies"},
    "cli": {"core", "io", "studies", "diagnosis", "ros"},
}


def _import_graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports, function-local imports included."""
    import ast

    root = REPO / "microwalk_ros"
    mods = {}
    for p in root.rglob("*.py"):
        name = ".".join(p.relative_to(REPO).with_suffix("").parts)
        mods[name.removesuffix(".__init__")] = p
    graph = {m: set() for m in mods}
    for m, p in mods.items():
        pkg = m if p.name == "__init__.py" else m.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else []))
                subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in mods]
                names = subs if len(subs) == len(node.names) else [target, *subs]  # from . import module
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            graph[m] |= {t for t in names if t in mods and t != m}
    return graph


def test_imports_point_one_way_and_form_no_cycle():
    graph = _import_graph()
    assert len(graph) > 30  # the walk found the package
    layer = {m: (m.split(".") + ["top"])[1] for m in graph}
    wrong = sorted(
        f"{m} -> {t}"
        for m, ts in graph.items()
        for t in ts
        if layer[m] in LAYERS and layer[t] != layer[m] and layer[t] not in LAYERS[layer[m]]
    )
    assert not wrong, wrong
    seen, stack, cycles = set(), [], []

    def visit(m: str) -> None:  # depth-first: a module met again on the current path is a cycle
        if m in stack:
            cycles.append(stack[stack.index(m) :] + [m])
            return
        if m in seen:
            return
        seen.add(m)
        stack.append(m)
        for t in sorted(graph[m]):
            visit(t)
        stack.pop()

    for m in sorted(graph):
        visit(m)
    assert not cycles, cycles

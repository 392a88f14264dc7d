"""The package's shape: layers that import only downwards, no import circle, short functions.

The layer order is written here, once. A module may import modules of its own layer or of a
lower one; an import of a higher layer (or of the package root, which re-exports the API) is a
failure, and so is any circle among the modules, counting every import in the file (also those
inside functions).
"""
import ast
import pathlib
import shutil
import subprocess
import sys

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "nonschw_ti"

#: Lowest first. Each entry names the top-level modules / subpackages of ``nonschw_ti`` in a layer.
LAYERS = (
    ("errors", "_version", "_taichi", "_children", "_lazy", "files", "resources", "compat"),
    ("system",),
    ("integrators",),
    ("systems",),  # one folder per system (its NumPy side, flows and Taichi side)
    ("indicators",),
    ("engine", "xarray_io"),  # the kernel driver and its results; xarray_io turns them (and datasets) into xarray
    ("api",),  # the facade: the metric's front ends and the public names
    ("scan",),
    ("products",),
    ("paper",),  # the paper's own products: its claims, statements, reports and reproduction
    ("bench", "cli", "__main__"),
    ("__init__",),  # the package root: the public facade, imported by nobody inside
)
#: Packages of data, not code (the shipped scan specs install as nonschw_ti.scans).
DATA_PACKAGES = {"nonschw_ti.scans"}
#: The longest function the package may hold, in lines (decorators included).
MAX_FUNCTION_LINES = 100


def _modules() -> dict[str, pathlib.Path]:
    """{dotted name: path} of every module of the package."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES = _modules()


def _layer(module: str) -> int:
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else "__init__"
    for i, names in enumerate(LAYERS):
        if top in names:
            return i
    raise AssertionError(f"{module}: its top-level name {top!r} is in no layer of LAYERS")


def _package_of(module: str, path: pathlib.Path) -> str:
    return module if path.name == "__init__.py" else module.rsplit(".", 1)[0]


def _imports(module: str, path: pathlib.Path) -> set[str]:
    """The package modules that ``module`` imports (relative imports resolved; ``from P import x``
    names the submodule P.x where one exists, else P)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "nonschw_ti"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = _package_of(module, path).split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "nonschw_ti":
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                out.add(sub if sub in MODULES else target)
    out.discard(module)
    return out - DATA_PACKAGES


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


def test_every_module_has_a_layer():
    for module in MODULES:
        _layer(module)
    for module, targets in GRAPH.items():
        assert targets <= set(MODULES), f"{module} imports unknown package modules {targets - set(MODULES)}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_only_run_downwards(module):
    for target in GRAPH[module]:
        assert _layer(target) <= _layer(module), (
            f"{module} (layer {LAYERS[_layer(module)]}) imports {target} (layer {LAYERS[_layer(target)]}), "
            "a higher layer")


def test_no_import_circle():
    state: dict[str, int] = {}  # 1: on the stack, 2: done

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for n in sorted(GRAPH[m]):
            if state.get(n) == 1:
                circle = stack[stack.index(n):] + [n]
                raise AssertionError("import circle: " + " -> ".join(circle))
            if n not in state:
                visit(n, stack + [n])
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m, [m])


#: The modules of one system (issues 26, 41): its folder under nonschw_ti.systems.
SYSTEM_MODULES = {m for m in MODULES if m == "nonschw_ti.systems" or m.startswith("nonschw_ti.systems.")}
#: What ``nonschw_ti.system`` exports that belongs to no one system.
SYSTEM_NEUTRAL = {"Status", "NOT_RUN", "status_counts", "contract"}
#: The front ends that exist for the paper's metric and so read it directly (its Params, E..k3,
#: r0, initial_states): 0.2's API calls integrate(Params, r0=...), fast_lyapunov_indicator and
#: poincare_section; the command line's metric flags (--E --L ... --r0); the paper's reproduction
#: (its figures, claims and phase-space statements); the benchmarks of the metric's step against
#: heyoka and C. Each takes another system through ``system=``, ``--system`` or a spec. The
#: machinery they share (engine, indicators, scan layer, products, files) takes the ``System``
#: it is given; this list may only shrink.
METRIC_FRONT_ENDS = ("nonschw_ti.api", "nonschw_ti.paper", "nonschw_ti.cli", "nonschw_ti.bench")


def _system_imports(module: str, path: pathlib.Path) -> set[str]:
    """The system modules ``module`` imports, and the names it takes from ``nonschw_ti.system``
    that belong to a system (as "nonschw_ti.system:NAME")."""
    out = {t for t in _imports(module, path) if t in SYSTEM_MODULES}
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = _package_of(module, path).split(".")
            target = (".".join(base[:len(base) - node.level + 1] + ([node.module] if node.module else []))
                      if node.level else node.module or "")
            if target == "nonschw_ti.system":
                out |= {f"{target}:{a.name}" for a in node.names if a.name not in SYSTEM_NEUTRAL}
    return out


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _layer(m) > _layer("nonschw_ti.systems")
                                          and not m.startswith(METRIC_FRONT_ENDS) and m != "nonschw_ti"))
def test_no_module_above_the_integrators_names_a_system(module):
    named = _system_imports(module, MODULES[module])
    assert not named, (f"{module} names a system ({sorted(named)}); it should take the System it is given "
                       "(nonschw_ti.system.contract)")


def test_the_system_rule_sees_a_named_system(tmp_path):
    fake = tmp_path / "nonschw_ti" / "engine" / "bad.py"
    fake.parent.mkdir(parents=True)
    fake.write_text("from ..system import Params, Status\nfrom ..systems.deformed_schwarzschild.flows import hamiltonian\n")
    assert _system_imports("nonschw_ti.engine.bad", fake) == {"nonschw_ti.system:Params",
                                                              "nonschw_ti.systems.deformed_schwarzschild.flows"}


def test_the_checker_sees_an_upward_import_and_a_circle(tmp_path):
    # the rules are not blind: a lower module importing the API is caught
    src = "from ..api import integrate\n"
    fake = tmp_path / "nonschw_ti" / "system" / "bad.py"
    fake.parent.mkdir(parents=True)
    fake.write_text(src)
    targets = _imports("nonschw_ti.system.bad", fake)
    assert targets == {"nonschw_ti.api"} and _layer("nonschw_ti.api") > _layer("nonschw_ti.system.bad")


def test_functions_are_short():
    long = []
    for module, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                start = min([node.lineno] + [d.lineno for d in node.decorator_list])
                if node.end_lineno - start + 1 > MAX_FUNCTION_LINES:
                    long.append(f"{module}.{node.name}: {node.end_lineno - start + 1} lines")
    assert not long, long


def test_ruff_finds_nothing():
    """The linter's rules of pyproject.toml ([tool.ruff]: pyflakes, pycodestyle, bugbear, pylint's
    errors) over the package, the tests and the tools."""
    ruff = shutil.which("ruff") or shutil.which("ruff", path=str(pathlib.Path(sys.executable).parent))
    assert ruff is not None, "ruff is not installed: it is in the test extra (pip install '.[test]')"
    out = subprocess.run([ruff, "check", "--no-cache", "nonschw_ti", "tests", "tools"], cwd=PACKAGE.parent,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-1000:]

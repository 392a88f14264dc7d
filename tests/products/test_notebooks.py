"""The example notebooks (examples/*.ipynb) run top to bottom without an error, each in a fresh
kernel of the interpreter running the tests, and are stored without outputs."""
import pathlib
import sys
import time

import pytest

import ipykernel  # noqa: F401  (the test extra installs nbformat, nbclient, ipykernel: a missing one fails)
import nbclient
import nbformat
from jupyter_client.kernelspec import KernelSpecManager  # noqa: E402  (comes with nbclient)
from jupyter_client.manager import KernelManager  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "examples").glob("*.ipynb"))
#: A hang guard per cell (seconds), not a speed target: the notebooks take under 10 s each here
#: (their timings are printed with -s); speed belongs in ``bench``, never in a test assertion.
CELL_TIMEOUT_S = 600


def test_the_examples_are_there():
    assert {p.stem for p in NOTEBOOKS} >= {"quickstart", "map", "replay"}


@pytest.fixture(scope="module")
def kernel_specs(tmp_path_factory):
    """A kernel spec that starts ``sys.executable -m ipykernel_launcher`` (not whatever 'python3' names)."""
    from ipykernel.kernelspec import write_kernel_spec

    folder = tmp_path_factory.mktemp("kernels")
    write_kernel_spec(path=str(folder / "nonschw-ti-tests"))
    return KernelSpecManager(kernel_dirs=[str(folder)])


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, kernel_specs, tmp_path):
    nb = nbformat.read(path, as_version=4)
    assert all(not cell.get("outputs") and cell.get("execution_count") is None
               for cell in nb.cells if cell.cell_type == "code"), f"{path.name} is stored with outputs"
    km = KernelManager(kernel_name="nonschw-ti-tests", kernel_spec_manager=kernel_specs)
    client = nbclient.NotebookClient(nb, km=km, timeout=CELL_TIMEOUT_S, allow_errors=False,
                                     resources={"metadata": {"path": str(tmp_path)}})
    t0 = time.perf_counter()
    client.execute()  # raises CellExecutionError on the first failing cell
    wall = time.perf_counter() - t0
    print(f"{path.name}: {wall:.1f} s ({sys.executable})")

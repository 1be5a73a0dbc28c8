"""Every notebook in notebooks/ runs top to bottom (small mode) and shows what it promises."""

from __future__ import annotations

from pathlib import Path

import nbclient
import nbformat
import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = sorted(p.name for p in NOTEBOOKS.glob("*.ipynb"))
#: Per notebook, the output (MIME) types its cells must have produced.
EXPECTED = {
    "quickstart.ipynb": {"image/png", "image/gif", "text/markdown"},
    "stages.ipynb": {"image/png"},
    "table1_small.ipynb": {"text/markdown"},
}
PAPER_ROWS = {
    "24 / 15 / 59 / 2",
    "20 / 27 / 44 / 3",
    "33 / 23 / 65 / 3",
    "51 / 34 / 63 / 5",
    "91 / 89 / 141 / 7",
}
_RUNS: dict[str, tuple] = {}


@pytest.fixture
def executed(tmp_path_factory):
    """Run a notebook once per session (kernel python3, FILMPLAN_NB_SMALL=1)."""

    def run(name: str):
        if name not in _RUNS:
            nb = nbformat.read(NOTEBOOKS / name, as_version=4)
            cwd = tmp_path_factory.mktemp(name.removesuffix(".ipynb"))
            client = nbclient.NotebookClient(
                nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}
            )
            # The kernel inherits this process's environment.
            with pytest.MonkeyPatch.context() as mp:
                mp.setenv("FILMPLAN_NB_SMALL", "1")
                mp.delenv("MPLBACKEND", raising=False)  # let the kernel use the inline backend
                client.execute()  # raises CellExecutionError on the first failing cell
            _RUNS[name] = (nb, cwd)
        return _RUNS[name]

    return run


def outputs(nb) -> list:
    return [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]


def test_every_notebook_is_listed_here():
    assert NAMES == sorted(EXPECTED)


@pytest.mark.parametrize("name", NAMES)
def test_notebook_is_committed_without_outputs(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.outputs == [] and c.execution_count is None for c in code)
    assert nb.metadata["kernelspec"]["name"] == "python3"


@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs_and_shows_its_outputs(name, executed):
    nb, cwd = executed(name)
    outs = outputs(nb)
    assert not [o for o in outs if o.output_type == "error"]
    mimes = {m for o in outs if o.output_type in ("display_data", "execute_result") for m in o.data}
    assert not EXPECTED[name] - mimes, f"{name}: no {sorted(EXPECTED[name] - mimes)} output"
    assert list(cwd.iterdir()) == [], f"{name} wrote into its working folder"


def test_quickstart_shows_the_metrics_table(executed):
    nb, _ = executed("quickstart.ipynb")
    (table,) = [
        o.data["text/markdown"] for o in outputs(nb) if "text/markdown" in o.get("data", {})
    ]
    assert (
        "| coverage (actor-samples filmed) | 0." in table
        or "| coverage (actor-samples filmed) | 1.000 |" in table
    )
    assert "| collisions | 0 |" in table


def test_table1_notebook_puts_the_paper_beside_every_row(executed):
    nb, _ = executed("table1_small.ipynb")
    (table,) = [
        o.data["text/markdown"] for o in outputs(nb) if "text/markdown" in o.get("data", {})
    ]
    rows = [r for r in table.splitlines() if r.startswith("| ") and "%" in r]
    assert len(rows) == 10  # five configurations x two methods
    assert {r.split("|")[-2].strip() for r in rows} == PAPER_ROWS
    assert {r.split("|")[2].strip() for r in rows} == {"ilp", "ring-greedy"}

"""The notebooks run top to bottom at their small default size (nbclient, kernel `python3` of this environment).

Needs nbclient, nbformat and ipykernel (the `test` extra). If the `python3` kernel spec is missing, install it
into the environment with `python -m ipykernel install --sys-prefix`. Outputs go to a temporary folder through
`JAXFIBER_STUDY_OUT`.
"""

import pathlib

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOK_DIR = pathlib.Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = [
    NOTEBOOK_DIR / f"{name}.ipynb"
    for name in (
        "01_rigid_fibers",
        "02_flexible_fibers",
        "03_stiff_limit",
        "04_fit_bending_stiffness",
        "05_loads_and_ends",
    )
]
CELL_TIMEOUT_S = 600


def test_notebooks_are_present_with_their_twins():
    names = {p.stem for p in NOTEBOOKS}
    assert {"01_rigid_fibers", "02_flexible_fibers", "03_stiff_limit"} <= names
    for p in NOTEBOOKS:
        assert p.with_suffix(".py").exists(), f"{p.name} has no jupytext twin"


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    monkeypatch.setenv("JAXFIBER_STUDY_OUT", str(tmp_path))
    nb = nbformat.read(path, as_version=4)
    assert any("jax_enable_x64" in "".join(c.source) for c in nb.cells[:3]), "x64 must be enabled first"
    client = nbclient.NotebookClient(
        nb,
        timeout=CELL_TIMEOUT_S,
        kernel_name="python3",
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute()
    errors = [
        o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"
    ]
    assert not errors
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert pngs, "the notebook wrote no figure"

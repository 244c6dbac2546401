"""Every notebook in notebooks/ runs top to bottom (part of `make test`, so of CI)."""
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))
nbclient = pytest.importorskip("nbclient", reason="notebook tests need the [test] extra (nbclient, ipykernel)")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    import nbformat

    from gaitsim.core.datafolder import data_dir

    if not data_dir().is_dir():
        pytest.skip(f"recordings folder {data_dir()} absent (set GAITSIM_DATA)")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        # one BLAS thread in the kernel: a suite run beside other work oversubscribed the cores and a
        # 10 s cell took over 300 s (measured in a fresh-clone CI run beside two diagnoses)
        monkeypatch.setenv(var, "1")
    nb = nbformat.read(path, as_version=4)
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}}).execute()

"""notebooks/paper_figures.ipynb runs from top to bottom (so the paper's figures cannot rot).

Executed with nbclient in a kernel started from THIS interpreter (a kernelspec written to a
temporary directory with ``argv[0] = sys.executable``; nothing is registered globally), then
checked: no cell raised, every figure cell drew an image, and the kernel's ``sys.executable``
is ours.  Needs nbclient, nbformat, ipykernel, matplotlib and embreex (the notebook measures
against the ray-cast truth); a missing one fails the test -- only
``HYBRIDOCC_ALLOW_NO_EMBREE=1`` skips it explicitly.
"""
import json
import re
import os
import sys
from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "paper_figures.ipynb"


def _require(module):
    try:
        return __import__(module)
    except ImportError:
        if os.environ.get("HYBRIDOCC_ALLOW_NO_EMBREE") == "1":
            pytest.skip(f"{module} missing and HYBRIDOCC_ALLOW_NO_EMBREE=1")
        raise


@pytest.mark.slow
def test_paper_figures_notebook_executes(tmp_path):
    for module in ("embreex", "ipykernel", "matplotlib"):
        _require(module)
    import nbclient
    import nbformat
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager

    spec_dir = tmp_path / "kernels" / "hybridocc-test"
    spec_dir.mkdir(parents=True)
    (spec_dir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "hybridocc test kernel", "language": "python"}))
    specs = KernelSpecManager(kernel_dirs=[str(tmp_path / "kernels")], ensure_native_kernel=False)
    km = KernelManager(kernel_name="hybridocc-test", kernel_spec_manager=specs)

    nb = nbformat.read(NOTEBOOK, as_version=4)
    nb.cells.append(nbformat.v4.new_code_cell("import sys; print('KERNEL-EXECUTABLE=' + sys.executable)"))
    client = nbclient.NotebookClient(nb, km=km, timeout=600, allow_errors=False,
                                     resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()

    code_cells = [c for c in nb.cells if c.cell_type == "code"]
    text = lambda cell: "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")
    assert f"KERNEL-EXECUTABLE={sys.executable}" in text(code_cells[-1])
    figure_cells = [c for c in code_cells if re.search(r"(?<![\w.])show\(", c.source) and "def show" not in c.source]
    assert len(figure_cells) == 7  # Figs. 2, 3, 6, 7, 8, 11, 12
    for cell in figure_cells:
        images = [o for o in cell.outputs if o.output_type == "display_data" and "image/png" in o.get("data", {})]
        assert images, f"no figure drawn by:\n{cell.source[:200]}"
        assert "rel. RMSE" in text(cell), "error figures must be printed beside the images"
    (asset,) = [c for c in code_cells if "tiles.glb" in c.source]  # the real-asset render
    assert any(o.output_type == "display_data" and "image/png" in o.get("data", {}) for o in asset.outputs)
    assert "of the pixels covered" in text(asset)

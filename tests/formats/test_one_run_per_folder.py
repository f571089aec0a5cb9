"""An output folder is one run's, whole: no mix of an export and a render, no frames of an older run."""
import os
import shutil

import pytest

import hybridocc as ho
from hybridocc.cli import main
from hybridocc.formats.export import ORACLE_NAME, export

TINY = dict(width=24, height=18, lights=4, shadow_resolution=32, ssao_samples=4)
TINY_ARGS = ["--width", "24", "--height", "18", "--lights", "4", "--shadow-res", "32", "--ssao-samples", "4",
             "--quiet"]


def test_a_render_into_an_export_folder_removes_the_exports_files(tmp_path):
    export(tmp_path / "run", "sphere", **TINY)
    assert (tmp_path / "run" / ORACLE_NAME).is_file() and any(p.suffix == ".npy" for p in (tmp_path / "run").iterdir())
    ho.write_render(ho.render("plane", **TINY), tmp_path / "run")
    assert sorted(os.listdir(tmp_path / "run")) == ["buffers.exr", "final.png", "manifest.json"]
    with pytest.raises(ho.InputFileError):
        ho.load_export(tmp_path / "run")


def test_verify_notices_buffers_of_another_run_beside_an_export(tmp_path):
    export(tmp_path / "run", "sphere", **TINY)
    ho.load_export(tmp_path / "run").verify()
    ho.write_render(ho.render("plane", **TINY), tmp_path / "other")
    for name in ("buffers.exr", "manifest.json"):
        shutil.copy(tmp_path / "other" / name, tmp_path / "run" / name)
    with pytest.raises(ho.InputFileError, match="mixes two runs"):
        ho.load_export(tmp_path / "run").verify()


def test_animate_into_a_folder_of_a_longer_run_keeps_only_this_runs_frames(tmp_path):
    out = str(tmp_path / "anim")
    assert main(["animate", "tube", "--frames", "3", *TINY_ARGS, "--out", out]) == 0
    (tmp_path / "anim" / "notes.txt").write_text("mine")
    assert main(["animate", "tube", "--frames", "2", *TINY_ARGS, "--out", out]) == 0
    assert sorted(os.listdir(out)) == ["animation.json", "frame_0000", "frame_0001", "notes.txt", "preview.gif"]


KINDS = {
    "render": ["render", "sphere"],
    "export": ["export", "sphere"],
    "animate": ["animate", "tube", "--frames", "2"],
    "truth": ["truth", "sphere", "--level", "lights", "--lights", "4", "--width", "24", "--height", "18", "--quiet"],
}


def _run(kind, out):
    argv = KINDS[kind] + ([] if kind == "truth" else TINY_ARGS)
    assert main(argv + ["--out", str(out)]) == 0


@pytest.fixture(scope="module")
def alone(tmp_path_factory):
    """What each kind of run writes into a fresh folder (top-level names)."""
    root = tmp_path_factory.mktemp("alone")
    out = {}
    for kind in KINDS:
        _run(kind, root / kind)
        out[kind] = sorted(os.listdir(root / kind))
    return out


@pytest.mark.parametrize("first, second", [(a, b) for a in KINDS for b in KINDS if a != b])
def test_a_folder_holds_only_the_last_runs_files(first, second, alone, tmp_path):
    """Any kind of run into a folder another kind wrote: afterwards the folder holds exactly what
    the second run writes into an empty folder (a user's own file beside them stays)."""
    _run(first, tmp_path / "run")
    (tmp_path / "run" / "notes.txt").write_text("mine")
    _run(second, tmp_path / "run")
    assert sorted(os.listdir(tmp_path / "run")) == sorted(alone[second] + ["notes.txt"])

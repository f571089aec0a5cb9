"""render --verify: input files found relative to the manifest, every layer compared."""
import json
import shutil

from hybridocc.cli import main
from hybridocc.pipeline import LAYERS
from hybridocc.oracle.reproducibility import verify_manifest

TINY = ["--width", "24", "--height", "18", "--lights", "4", "--shadow-res", "32", "--ssao-samples", "4", "--quiet"]


def make_run(folder, monkeypatch):
    folder.mkdir()
    (folder / "mesh.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 0 1\nv 1 0.3 1\nf 1 2 3\nf 2 4 3\n")
    monkeypatch.chdir(folder)
    assert main(["render", "mesh.obj", *TINY, "--out", "run"]) == 0
    return folder / "run" / "manifest.json"


def test_a_folder_moved_with_its_inputs_verifies_from_any_directory(tmp_path, monkeypatch):
    manifest = make_run(tmp_path / "a", monkeypatch)
    recorded = json.loads(manifest.read_text())["inputs"]["scene"]
    assert recorded["source"] == "mesh.obj" and recorded["relative_to_manifest"] == "../mesh.obj"
    assert recorded["absolute_path"] == str(tmp_path / "a" / "mesh.obj")
    shutil.move(tmp_path / "a", tmp_path / "b")  # the absolute path no longer exists
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    report = verify_manifest(tmp_path / "b" / "run" / "manifest.json")
    assert report.ok and [row.name for row in report.rows] == [*LAYERS, "final.png"]
    assert all(row.recorded == row.stored == row.fresh for row in report.rows[:-1])


def test_an_older_manifest_finds_its_input_beside_the_manifest(tmp_path, monkeypatch):
    manifest = make_run(tmp_path / "a", monkeypatch)
    entry = json.loads(manifest.read_text())
    for key in ("relative_to_manifest", "absolute_path"):
        del entry["inputs"]["scene"][key]
    entry["inputs"]["scene"]["source"] = "../mesh.obj"
    manifest.write_text(json.dumps(entry))
    monkeypatch.chdir(tmp_path)
    assert verify_manifest(manifest).ok


def test_a_changed_layer_digest_is_a_mismatch_of_that_layer_only(tmp_path, monkeypatch, capsys):
    manifest = make_run(tmp_path / "a", monkeypatch)
    entry = json.loads(manifest.read_text())
    entry["buffers"]["triangle_id"]["sha256"] = "0" * 64
    manifest.write_text(json.dumps(entry))
    capsys.readouterr()
    assert main(["render", "--verify", str(manifest), "--quiet"]) == 1
    assert "9 of 10 buffers match" in capsys.readouterr().out

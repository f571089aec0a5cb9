"""Textured scene files on the command line: the unsupported-map warning is one line; broken or
missing textures and NaN UVs are one error line, exit 2, nothing written.  And --supersample."""
import numpy as np
import pytest
from PIL import Image

from hybridocc.cli import main
from hybridocc.io import read_exr

ARGS = ["--width", "16", "--height", "12", "--lights", "2", "--shadow-res", "32", "--ssao-samples", "4"]


def textured_obj(tmp_path, extra="", vt0="0 0"):
    Image.fromarray(np.full((2, 2, 3), 200, np.uint8)).save(tmp_path / "tex.png")
    (tmp_path / "m.mtl").write_text(f"newmtl mat\nmap_Kd tex.png\n{extra}")
    (tmp_path / "m.obj").write_text(f"mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt {vt0}\nvt 1 0\nvt 1 1\n"
                                    "vt 0 1\nusemtl mat\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    return str(tmp_path / "m.obj")


def test_unsupported_maps_are_one_warning_line(tmp_path, capsys):
    scene = textured_obj(tmp_path, extra="map_bump bump.png\nmap_Ks spec.png\n")
    assert main(["render", scene, "--out", str(tmp_path / "out"), *ARGS]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(err) == 1 and err[0].startswith("hybridocc: warning: m.obj: not honoured")
    assert "map_bump" in err[0] and "map_Ks" in err[0]
    assert (tmp_path / "out" / "buffers.exr").is_file()


@pytest.mark.parametrize("damage, message", [("missing", "not found"), ("broken", "cannot be decoded"),
                                             ("nan", "NaN")])
def test_bad_textures_are_one_line_exit_2_nothing_written(tmp_path, capsys, damage, message):
    scene = textured_obj(tmp_path, vt0="nan 0" if damage == "nan" else "0 0")
    if damage == "missing":
        (tmp_path / "tex.png").unlink()
    elif damage == "broken":
        (tmp_path / "tex.png").write_bytes(b"GIF89a truncated")
    assert main(["render", scene, "--out", str(tmp_path / "out"), *ARGS]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hybridocc: error: ") and message in err[0]
    assert not (tmp_path / "out").exists()


def test_supersample_option_is_recorded_and_replayed(tmp_path, capsys):
    out = tmp_path / "ss"
    assert main(["render", "plane", *ARGS, "--supersample", "2", "--out", str(out)]) == 0
    manifest = (out / "manifest.json").read_text()
    assert '"supersample": 2' in manifest
    assert read_exr(out / "buffers.exr")["albedo"].shape == (12, 16, 3)
    capsys.readouterr()
    assert main(["render", "--verify", str(out / "manifest.json"), "--quiet"]) == 0
    assert "10 of 10 buffers match" in capsys.readouterr().out
    assert main(["render", "plane", *ARGS, "--supersample", "0", "--out", str(tmp_path / "bad")]) == 2
    assert capsys.readouterr().err.strip().startswith("hybridocc: error: supersample")

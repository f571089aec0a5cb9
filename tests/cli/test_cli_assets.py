"""The command line with the assets users bring: .hdr / .pfm probes, --probe-rotation."""
import json

import numpy as np
import pytest

from hybridocc.cli import main
from hybridocc.stages.sampling import sample_probe
from hybridocc.model.probe import Probe, default_probe

SMALL = ["--width", "32", "--height", "24", "--lights", "8", "--shadow-res", "32", "--ssao-samples", "4", "--quiet"]


@pytest.fixture
def hdr_probe(tmp_path):
    cv2 = pytest.importorskip("cv2", reason="opencv-python-headless writes the .hdr file")
    rad = default_probe(64).radiance
    path = tmp_path / "sky.hdr"
    assert cv2.imwrite(str(path), np.ascontiguousarray(rad[..., ::-1]))
    return path


def test_render_reads_an_hdr_probe_turns_it_and_verify_replays_it(tmp_path, hdr_probe, capsys):
    out = tmp_path / "r"
    assert main(["render", "plane", *SMALL, "--probe", str(hdr_probe), "--probe-rotation", "90",
                 "--out", str(out)]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["settings"]["probe_rotation"] == 90.0
    assert manifest["inputs"]["probe"]["rotation_deg"] == 90.0
    from hybridocc.model.probe import load_probe
    expected = sample_probe(Probe(load_probe(hdr_probe).radiance, rotation=90.0), 8)
    from hybridocc.io import buffer_digest
    assert manifest["lights"]["irradiance"]["sha256"] == buffer_digest(expected.irradiance)
    capsys.readouterr()
    assert main(["render", "--verify", str(out / "manifest.json"), "--quiet"]) == 0
    assert "10 of 10 buffers match" in capsys.readouterr().out


def test_bad_hdr_probe_is_one_line_exit_2_nothing_written(tmp_path, capsys):
    bad = tmp_path / "bad.hdr"
    bad.write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 4 +X 8\n\x02\x02")
    out = tmp_path / "r"
    assert main(["render", "plane", *SMALL, "--probe", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hybridocc: error:") and "Radiance RGBE" in err[0]
    assert not out.exists()


def test_camera_option_is_recorded_and_replayed_by_verify(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["render", "sphere", *SMALL, "--camera", "0.5,2,4:0,0.5,0:35", "--out", str(out)]) == 0
    camera = json.loads((out / "manifest.json").read_text())["camera"]
    assert camera["eye"] == [0.5, 2.0, 4.0] and camera["target"] == [0.0, 0.5, 0.0] and camera["fov_y"] == 35.0
    assert (camera["width"], camera["height"]) == (32, 24)
    capsys.readouterr()
    assert main(["render", "--verify", str(out / "manifest.json"), "--quiet"]) == 0
    assert "10 of 10 buffers match" in capsys.readouterr().out


@pytest.mark.parametrize("command", ["render", "export", "truth", "animate"])
@pytest.mark.parametrize("spec, message", [("1,1,1:1,1,1", "distinct"), ("0,3,0:0,0,0", "parallel")])
def test_bad_camera_is_one_line_exit_2_nothing_written(tmp_path, capsys, command, spec, message):
    out = tmp_path / "out"
    scene = [] if command == "animate" else ["plane"]
    assert main([command, *scene, "--camera", spec, "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hybridocc: error:") and message in err[0]
    assert not out.exists()


def test_crease_angle_option_is_recorded_and_replayed(tmp_path, capsys):
    box = tmp_path / "box.obj"
    box.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 2 5\n")
    out = tmp_path / "r"
    assert main(["render", str(box), *SMALL, "--crease-angle", "180", "--out", str(out)]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["settings"]["crease_angle"] == 180.0 and manifest["inputs"]["scene"]["vertices"] == 5
    capsys.readouterr()
    assert main(["render", "--verify", str(out / "manifest.json"), "--quiet"]) == 0
    assert "10 of 10 buffers match" in capsys.readouterr().out


def test_animate_takes_the_camera(tmp_path):
    out = tmp_path / "a"
    assert main(["animate", "flag", *SMALL, "--frames", "1", "--preview", "none", "--camera", "0,1,6:0,0.5,0:30",
                 "--out", str(out)]) == 0
    camera = json.loads((out / "frame_0000" / "manifest.json").read_text())["camera"]
    assert camera["eye"] == [0.0, 1.0, 6.0] and camera["fov_y"] == 30.0


def test_animate_turns_the_probe_once_for_every_frame(tmp_path):
    from hybridocc.io import buffer_digest
    out = tmp_path / "a"
    assert main(["animate", "flag", *SMALL, "--frames", "2", "--preview", "none", "--probe-rotation", "45",
                 "--out", str(out)]) == 0
    expected = buffer_digest(sample_probe(default_probe().rotated(45.0), 8).irradiance)
    for frame in ("frame_0000", "frame_0001"):
        manifest = json.loads((out / frame / "manifest.json").read_text())
        assert manifest["lights"]["irradiance"]["sha256"] == expected
        assert manifest["inputs"]["probe"]["rotation_deg"] == 45.0

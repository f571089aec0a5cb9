"""Tests of hybridocc.io: lossless EXR round trip, preview encoding, digests, atomic writes."""
import hashlib
import json
import os
import math

import numpy as np
import OpenEXR
import pytest

from hybridocc import io
from hybridocc.io import image
from hybridocc.errors import InputFileError, ParameterError

H, W = 13, 17


def bits(array):
    """The raw bits of an array, for bitwise comparison (NaN-, -0.0-aware)."""
    return array.dtype.str, array.shape, array.tobytes()


def extreme_floats(rng, shape):
    a = rng.standard_normal(shape).astype(np.float32) * np.float32(1e3)
    flat = a.reshape(-1)
    specials = np.array([
        -0.0, 0.0, np.finfo(np.float32).max, -np.finfo(np.float32).max,
        np.finfo(np.float32).tiny, np.finfo(np.float32).smallest_subnormal,
        -np.finfo(np.float32).smallest_subnormal, np.float32(3e-42), np.inf, -np.inf,
        1.0, np.nextafter(np.float32(1), np.float32(2)),
    ], dtype=np.float32)
    flat[: specials.size] = specials
    # every possible finite exponent, random mantissas
    raw = rng.integers(0, 2**32, flat.size - specials.size, dtype=np.uint64).astype(np.uint32)
    raw &= ~np.uint32(0x7F800000) | np.uint32(0x7F000000)  # exponent never all ones: no NaN/Inf
    flat[specials.size:] = raw.view(np.float32)
    return a


@pytest.fixture
def layers():
    rng = np.random.default_rng(1234)
    ids = rng.integers(-1, 50_000, (H, W), dtype=np.int32)
    ids[0, :3] = [-1, np.iinfo(np.int32).min, np.iinfo(np.int32).max]
    return {
        "beauty": extreme_floats(rng, (H, W, 3)),
        "depth": extreme_floats(rng, (H, W)),
        "uv": extreme_floats(rng, (H, W, 2)),
        "triangle_id": ids,
        "mask": rng.integers(0, 2, (H, W)).astype(bool),
        "coverage": rng.integers(0, 256, (H, W), dtype=np.uint8),
        "count": rng.integers(0, 65536, (H, W, 3), dtype=np.uint16),
        "raw": rng.integers(0, 2**32, (H, W), dtype=np.uint64).astype(np.uint32),
    }


def assert_same_layers(got, want):
    assert list(got) == list(want)
    for name in want:
        assert got[name].flags.c_contiguous, name
        assert bits(got[name]) == bits(want[name]), name


# ------------------------------------------------------------------------------ EXR


@pytest.mark.parametrize("compression", io.LOSSLESS_COMPRESSIONS)
def test_exr_round_trip_is_bit_exact(tmp_path, layers, compression):
    path = tmp_path / "render.exr"
    io.write_exr(path, layers, compression=compression)
    assert_same_layers(io.read_exr(path), layers)


def test_exr_preserves_negative_zero_and_nan_payloads(tmp_path):
    raw = np.array([0x80000000, 0x7FC00001, 0xFFC12345, 0x00000001], np.uint32)
    depth = np.tile(raw.view(np.float32), (3, 2))
    io.write_exr(tmp_path / "a.exr", {"depth": depth})
    back = io.read_exr(tmp_path / "a.exr")["depth"]
    assert back.view(np.uint32).tolist() == depth.view(np.uint32).tolist()


def test_exr_many_layers_and_non_contiguous_input(tmp_path):
    rng = np.random.default_rng(7)
    big = rng.standard_normal((H, 2 * W, 3)).astype(np.float32)
    layers = {f"aov_{i:02d}": rng.standard_normal((H, W, 1 + i % 3)).astype(np.float32).squeeze()
              for i in range(40)}
    layers["strided"] = big[:, ::2, :]          # not C-contiguous
    layers["fortran"] = np.asfortranarray(big[:, :W, 0])
    layers["big_endian"] = big[:, :W, 1].astype(">f4")
    io.write_exr(tmp_path / "many.exr", layers)
    back = io.read_exr(tmp_path / "many.exr")
    assert list(back) == list(layers)
    for name, array in layers.items():
        assert back[name].dtype == np.float32
        assert back[name].shape == array.shape
        assert np.array_equal(back[name], array), name


def test_exr_channel_names_types_and_id_encoding_in_file(tmp_path, layers):
    path = tmp_path / "render.exr"
    io.write_exr(path, layers)
    f = OpenEXR.File(str(path), separate_channels=True)
    channels = f.channels()
    expected = {"beauty.R", "beauty.G", "beauty.B", "depth.Y", "uv.U", "uv.V", "triangle_id.Y",
                "mask.Y", "coverage.Y", "count.R", "count.G", "count.B", "raw.Y"}
    assert set(channels) == expected
    for name in expected:
        want = OpenEXR.FLOAT if name.split(".")[0] in ("beauty", "depth", "uv") else OpenEXR.UINT
        assert channels[name].type() == want, name
    assert bits(channels["beauty.G"].pixels) == bits(np.ascontiguousarray(layers["beauty"][..., 1]))
    assert bits(channels["uv.V"].pixels) == bits(np.ascontiguousarray(layers["uv"][..., 1]))
    ids = channels["triangle_id.Y"].pixels
    assert ids.dtype == np.uint32 and ids[0, 0] == 0xFFFFFFFF
    assert np.array_equal(ids.view(np.int32), layers["triangle_id"])
    header = f.header()
    assert header["type"] == OpenEXR.scanlineimage
    assert header["compression"] == OpenEXR.ZIP_COMPRESSION
    manifest = json.loads(header[io.LAYERS_ATTRIBUTE])
    assert manifest["layers"][3] == {"name": "triangle_id", "dtype": "int32", "channels": ["Y"]}


def test_exr_metadata_round_trip(tmp_path):
    meta = {"hybridocc.version": "0.1.0", "scene": "sponza \u2603", "comments": "", "seed": "42"}
    io.write_exr(tmp_path / "m.exr", {"depth": np.zeros((2, 3), np.float32)}, metadata=meta)
    assert io.read_exr_metadata(tmp_path / "m.exr") == meta
    assert OpenEXR.File(str(tmp_path / "m.exr"), header_only=True).header()["scene"] == meta["scene"]


def test_exr_writes_identical_bytes_twice(tmp_path, layers):
    io.write_exr(tmp_path / "a.exr", layers, metadata={"k": "v"})
    io.write_exr(tmp_path / "b.exr", layers, metadata={"k": "v"})
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()


@pytest.mark.parametrize("compression", ["zip", "piz", "zips"])
def test_exr_bytes_do_not_depend_on_openexr_s_thread_count(tmp_path, compression):
    """hybridocc turns OpenEXR's thread pool on (io.exr._openexr); chunks of many scanlines
    compressed at once must still land in the file in order, byte for byte."""
    rng = np.random.default_rng(7)
    tall = {"beauty": rng.random((211, 64, 3), dtype=np.float32), "triangle_id": rng.integers(-1, 99, (211, 64),
                                                                                               dtype=np.int32)}
    io.write_exr(tmp_path / "warm.exr", tall, compression=compression)  # sets the pool on first use
    assert OpenEXR.global_thread_count() >= 1
    before = OpenEXR.global_thread_count()
    try:
        for threads in (0, 1, 3):
            OpenEXR.set_global_thread_count(threads)
            io.write_exr(tmp_path / f"t{threads}.exr", tall, compression=compression)
    finally:
        OpenEXR.set_global_thread_count(before)
    assert (tmp_path / "t0.exr").read_bytes() == (tmp_path / "t1.exr").read_bytes() == (tmp_path / "t3.exr").read_bytes()
    assert (tmp_path / "t0.exr").read_bytes() == (tmp_path / "warm.exr").read_bytes()


def test_exr_reads_foreign_files_by_convention(tmp_path):
    rgb = np.arange(2 * 3 * 3, dtype=np.float32).reshape(2, 3, 3)
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, {
        "diffuse.R": rgb[..., 0].copy(), "diffuse.G": rgb[..., 1].copy(),
        "diffuse.B": rgb[..., 2].copy(), "Z": rgb[..., 0].copy(),
        "id.Y": np.full((2, 3), 7, np.uint32)}).write(str(tmp_path / "f.exr"))
    back = io.read_exr(tmp_path / "f.exr")
    assert set(back) == {"diffuse", "Z", "id"}
    assert np.array_equal(back["diffuse"], rgb) and back["id"].dtype == np.uint32


@pytest.mark.parametrize("compression", ["pxr24", "b44", "b44a", "dwaa", "dwab"])
def test_exr_lossy_compression_refused(tmp_path, compression):
    with pytest.raises(ParameterError, match="lossy"):
        io.write_exr(tmp_path / "x.exr", {"d": np.zeros((2, 2), np.float32)},
                     compression=compression)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("bad_layers, match", [
    ({}, "non-empty"),
    ({"d": np.zeros((2, 2), np.float64)}, "dtype"),
    ({"d": np.zeros((2, 2), np.float16)}, "dtype"),
    ({"d": np.zeros((2, 2), np.int64)}, "dtype"),
    ({"d": np.zeros((2, 2, 1), np.float32)}, "shape"),
    ({"d": np.zeros((2, 2, 4), np.float32)}, "shape"),
    ({"d": np.zeros((0, 2), np.float32)}, "empty"),
    ({"d.x": np.zeros((2, 2), np.float32)}, "name"),
    ({"": np.zeros((2, 2), np.float32)}, "name"),
    ({"a": np.zeros((2, 2), np.float32), "b": np.zeros((2, 3), np.float32)}, "same size"),
    ({"d": [[0.0]]}, "numpy array"),
])
def test_exr_bad_layers_refused(tmp_path, bad_layers, match):
    with pytest.raises(ParameterError, match=match):
        io.write_exr(tmp_path / "x.exr", bad_layers)


@pytest.mark.parametrize("meta", [{"compression": "x"}, {"hybridocc.layers": "x"},
                                  {"k": 1}, {"": "v"}, {3: "v"}])
def test_exr_bad_metadata_refused(tmp_path, meta):
    with pytest.raises(ParameterError):
        io.write_exr(tmp_path / "x.exr", {"d": np.zeros((2, 2), np.float32)}, metadata=meta)


def test_read_exr_missing_corrupt_truncated(tmp_path, layers):
    missing = tmp_path / "missing.exr"
    with pytest.raises(InputFileError, match="missing.exr"):
        io.read_exr(missing)
    text = tmp_path / "text.exr"
    text.write_text("not an image at all")
    with pytest.raises(InputFileError, match="text.exr.*not an OpenEXR"):
        io.read_exr(text)
    empty = tmp_path / "empty.exr"
    empty.write_bytes(b"")
    with pytest.raises(InputFileError, match="empty.exr"):
        io.read_exr(empty)
    with pytest.raises(InputFileError, match="not a regular file"):
        io.read_exr(tmp_path)
    good = tmp_path / "good.exr"
    io.write_exr(good, layers, compression="none")
    data = good.read_bytes()
    for cut in (8, 200, len(data) // 2, len(data) - 1):
        truncated = tmp_path / f"cut{cut}.exr"
        truncated.write_bytes(data[:cut])
        with pytest.raises(InputFileError, match=f"cut{cut}.exr"):
            io.read_exr(truncated)


def test_read_exr_manifest_mismatch(tmp_path):
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
                  io.LAYERS_ATTRIBUTE: json.dumps({"version": 1, "layers": [
                      {"name": "m", "dtype": "bool", "channels": ["Y"]}]})},
                 {"m.Y": np.full((2, 2), 2, np.uint32)}).write(str(tmp_path / "b.exr"))
    with pytest.raises(InputFileError, match="b.exr"):
        io.read_exr(tmp_path / "b.exr")


# ------------------------------------------------------------------------------ preview


def test_srgb_oetf_and_encoding_reference_points():
    x = np.array([0.0, 1.0, 0.5, 0.0031308, 0.18, -1.0, 2.0])
    assert io.encode_srgb8(x).tolist() == [0, 255, 188, 10, 118, 0, 255]
    assert io.encode_srgb8(x).dtype == np.uint8
    assert io.srgb_oetf(1.0) == pytest.approx(1.0, abs=1e-15)
    assert io.srgb_oetf(0.5) == pytest.approx(0.735356983052, abs=1e-11)
    below = io.srgb_oetf(0.0031308)
    above = io.srgb_oetf(np.nextafter(0.0031308, 1.0))
    assert below == pytest.approx(0.0031308 * 12.92)
    assert abs(above - below) < 1e-7                  # the two pieces meet at the knee


def _thresholds_in_decimal():
    """The code thresholds by another route: 60-digit decimal arithmetic (``**`` through exp and
    ln), each result rounded up to the next double."""
    import decimal
    D, out = decimal.Decimal, []
    with decimal.localcontext() as ctx:
        ctx.prec = 60
        for j in range(1, 256):
            s = D(2 * j - 1) / D(510)
            exact = s / D("12.92") if s <= D("12.92") * D("0.0031308") else ((s + D("0.055")) / D("1.055")) ** D("2.4")
            t = float(exact)
            out.append(math.nextafter(t, math.inf) if D(t) < exact else t)
    return out


def test_encode_srgb8_is_round_half_up_of_oetf():
    x = np.random.default_rng(3).random(100_000) ** 3
    want = np.floor(255.0 * io.srgb_oetf(x) + 0.5).astype(np.uint8)
    assert np.array_equal(io.encode_srgb8(x), want)
    thresholds = image._srgb8_thresholds()
    assert thresholds.tolist() == _thresholds_in_decimal()
    # just below a threshold gives code j - 1, at the threshold code j
    assert np.array_equal(io.encode_srgb8(thresholds), np.arange(1, 256))
    assert np.array_equal(io.encode_srgb8(np.nextafter(thresholds, 0.0)), np.arange(0, 255))


def test_tonemap_monotonic_deterministic_and_curve():
    ramp = np.geomspace(1e-6, 1e4, 3000).astype(np.float32)
    rgb = np.repeat(ramp[None, :, None], 3, axis=2)
    out = io.tonemap_srgb(rgb, exposure=1.0)
    assert out.shape == rgb.shape and out.dtype == np.uint8
    assert np.all(np.diff(out[0, :, 0].astype(int)) >= 0)
    assert out[0, 0, 0] == 0 and out[0, -1, 0] == 255
    again = io.tonemap_srgb(rgb.copy(), exposure=1.0)
    assert np.array_equal(out, again)
    # y(W) = 1 exactly: the white point maps to 255, 0.18 through the curve
    px = np.array([[[4.0, 0.18, 0.0]]], np.float32)
    x = np.float64(np.float32(0.18))
    want = io.encode_srgb8(np.array([x * (1 + x / 16) / (1 + x)]))[0]
    assert io.tonemap_srgb(px, exposure=1.0)[0, 0].tolist() == [255, want, 0]


def test_tonemap_auto_exposure():
    rng = np.random.default_rng(5)
    rgb = (rng.random((H, W, 3)) * 7.0).astype(np.float32)
    rgb[0, 0] = 0.0                                    # black pixels are ignored
    exposure = io.auto_exposure(rgb)
    x = rgb.astype(np.float64)
    luminance = 0.2126 * x[..., 0] + 0.7152 * x[..., 1] + 0.0722 * x[..., 2]
    positive = np.sort(luminance[luminance > 0])
    assert exposure == 0.18 / positive[(positive.size - 1) // 2]
    firefly = rgb.copy()
    firefly.reshape(-1, 3)[np.argmax(luminance)] = 1e30   # a firefly does not move the median
    assert io.auto_exposure(firefly) == exposure
    assert np.array_equal(io.tonemap_srgb(rgb), io.tonemap_srgb(rgb, exposure=exposure))
    assert np.array_equal(io.tonemap_srgb(rgb * np.float32(8)), io.tonemap_srgb(rgb))


def test_tonemap_black_and_refusals():
    black = np.zeros((4, 5, 3), np.float32)
    assert io.auto_exposure(black) == 1.0
    assert not io.tonemap_srgb(black).any()
    for bad in (np.nan, np.inf, -np.inf):
        img = np.ones((4, 5, 3), np.float32)
        img[2, 3, 1] = bad
        with pytest.raises(ParameterError, match="NaN or Inf"):
            io.tonemap_srgb(img)
    with pytest.raises(ParameterError):
        io.tonemap_srgb(np.ones((4, 5), np.float32))
    with pytest.raises(ParameterError):
        io.tonemap_srgb(np.ones((4, 5, 3), np.uint8))
    for exposure in (0.0, -1.0, np.nan, np.inf, "1"):
        with pytest.raises(ParameterError):
            io.tonemap_srgb(black, exposure=exposure)


def test_write_png_round_trip(tmp_path):
    import imageio.v3 as iio

    rng = np.random.default_rng(2)
    rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    gray = rng.integers(0, 256, (H, W), dtype=np.uint8)
    io.write_png(tmp_path / "rgb.png", rgb)
    io.write_png(tmp_path / "gray.png", gray)
    assert np.array_equal(iio.imread(tmp_path / "rgb.png"), rgb)
    assert np.array_equal(iio.imread(tmp_path / "gray.png"), gray)
    with pytest.raises(ParameterError):
        io.write_png(tmp_path / "f.png", rgb.astype(np.float32))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gray.png", "rgb.png"]


# ------------------------------------------------------------------------------ digests, JSON


def test_buffer_digest_is_sha256_of_little_endian_bytes():
    a = np.random.default_rng(0).standard_normal((5, 7)).astype(np.float32)
    want = hashlib.sha256(a.astype("<f4").tobytes()).hexdigest()
    assert io.buffer_digest(a) == want
    assert io.buffer_digest(a.astype(">f4")) == want          # byte order does not matter
    assert io.buffer_digest(np.asfortranarray(a)) == want      # C order is used
    assert io.buffer_digest(a.view(np.int32)) == want          # dtype is not hashed
    flipped = a.copy()
    flipped.view(np.uint32)[2, 3] ^= 1
    assert io.buffer_digest(flipped) != want
    assert io.buffer_digest(np.zeros(1, np.float32)) != io.buffer_digest(-np.zeros(1, np.float32))
    ids = np.array([[-1, 2]], np.int32)
    assert io.buffer_digest(ids) == hashlib.sha256(b"\xff\xff\xff\xff\x02\x00\x00\x00").hexdigest()
    assert io.buffer_digest(np.zeros(0, np.float32)) == hashlib.sha256(b"").hexdigest()
    with pytest.raises(ParameterError):
        io.buffer_digest(np.array(["x"]))


def test_describe_buffer():
    a = np.arange(6, dtype=">i4").reshape(2, 3)
    d = io.describe_buffer(a)
    assert d == {"sha256": io.buffer_digest(a), "dtype": "int32", "shape": [2, 3]}
    assert io.describe_buffer(np.zeros((2, 2), bool))["dtype"] == "bool"
    json.dumps(d)


def test_json_sorted_indented_and_round_trip(tmp_path):
    obj = {"b": 1, "a": {"z": [1, 2.5], "y": "\u2603"}, "n": np.float32(0.5), "v": np.arange(2)}
    path = tmp_path / "m.json"
    io.write_json(path, obj)
    text = path.read_text(encoding="utf-8")
    assert text.endswith("}\n") and not text.endswith("\n\n")
    assert text == json.dumps(io.read_json(path), sort_keys=True, indent=2, ensure_ascii=False) + "\n"
    assert list(io.read_json(path)) == ["a", "b", "n", "v"]
    assert io.read_json(path)["n"] == 0.5 and io.read_json(path)["v"] == [0, 1]
    assert text.splitlines()[1] == '  "a": {'
    with pytest.raises(ParameterError):
        io.write_json(tmp_path / "nan.json", {"x": float("nan")})
    with pytest.raises(ParameterError):
        io.write_json(tmp_path / "obj.json", {"x": object()})
    assert not (tmp_path / "nan.json").exists() and not (tmp_path / "obj.json").exists()
    with pytest.raises(InputFileError, match="nothere.json"):
        io.read_json(tmp_path / "nothere.json")
    (tmp_path / "bad.json").write_text('{"a": NaN}')
    with pytest.raises(InputFileError, match="bad.json"):
        io.read_json(tmp_path / "bad.json")
    (tmp_path / "trunc.json").write_text('{"a": [1, 2')
    with pytest.raises(InputFileError, match="trunc.json"):
        io.read_json(tmp_path / "trunc.json")


# ------------------------------------------------------------------------------ atomicity


class Boom(RuntimeError):
    pass


def test_write_outputs_all_or_nothing(tmp_path, layers):
    out = tmp_path / "a" / "b"
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "keep.txt").write_text("old")

    def half_written(path):
        with open(path, "wb") as handle:
            handle.write(b"partial")
        raise Boom("disk on fire")

    with pytest.raises(Boom):
        io.write_outputs(out, {
            "render.exr": lambda p: io.write_exr(p, layers),
            "manifest.json": lambda p: io.write_json(p, {"ok": True}),
            "preview.png": half_written,
            "never.json": lambda p: io.write_json(p, {}),
        })
    assert out.is_dir() and list(out.iterdir()) == []          # no final file, no temporary

    paths = io.write_outputs(out, {
        "render.exr": lambda p: io.write_exr(p, layers),
        "manifest.json": lambda p: io.write_json(p, {"ok": True}),
    })
    assert sorted(os.listdir(out)) == ["manifest.json", "render.exr"]
    assert paths["render.exr"] == os.path.join(out, "render.exr")
    assert_same_layers(io.read_exr(out / "render.exr"), layers)
    assert io.read_json(out / "manifest.json") == {"ok": True}

    # a failed second run leaves the first run's files untouched
    with pytest.raises(Boom):
        io.write_outputs(out, {"manifest.json": lambda p: io.write_json(p, {"ok": False}),
                               "x.bin": half_written})
    assert io.read_json(out / "manifest.json") == {"ok": True}
    assert sorted(os.listdir(out)) == ["manifest.json", "render.exr"]
    assert (tmp_path / "a" / "keep.txt").read_text() == "old"


def test_atomic_output_dir_context_manager(tmp_path):
    with pytest.raises(Boom):
        with io.atomic_output_dir(tmp_path / "o") as staging:
            io.write_json(staging.path("a.json"), [1])
            assert os.listdir(tmp_path / "o") != []            # only the temporary so far
            assert not (tmp_path / "o" / "a.json").exists()
            raise Boom()
    assert os.listdir(tmp_path / "o") == []
    with io.atomic_output_dir(tmp_path / "o") as staging:
        io.write_json(staging.path("a.json"), [1])
        with pytest.raises(ParameterError):
            staging.path("a.json")
        for bad in ("../x", ".hidden", "", "d/x"):
            with pytest.raises(ParameterError):
                staging.path(bad)
    assert os.listdir(tmp_path / "o") == ["a.json"]


def test_writer_that_writes_nothing_commits_nothing(tmp_path):
    with pytest.raises(InputFileError, match="did not create"):
        io.write_outputs(tmp_path, {"a.json": lambda p: io.write_json(p, 1),
                                    "b.json": lambda p: None})
    assert os.listdir(tmp_path) == []


def test_out_dir_is_a_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(InputFileError, match="file"):
        io.write_outputs(f, {"a.json": lambda p: io.write_json(p, 1)})
    with pytest.raises(InputFileError):
        io.write_outputs(f / "sub", {"a.json": lambda p: io.write_json(p, 1)})


def test_single_writers_are_atomic(tmp_path, layers, monkeypatch):
    path = tmp_path / "r.exr"
    io.write_exr(path, {"d": np.ones((2, 2), np.float32)})
    before = path.read_bytes()

    def failing_write(self, filename):
        with open(filename, "wb") as handle:
            handle.write(b"v/1\x01 half")
        raise Boom()

    monkeypatch.setattr(OpenEXR.File, "write", failing_write)
    with pytest.raises(Boom):
        io.write_exr(path, layers)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["r.exr"]
    with pytest.raises(InputFileError, match="does not exist"):
        io.write_json(tmp_path / "no" / "x.json", 1)
    with pytest.raises(InputFileError, match="directory"):
        io.write_png(tmp_path, np.zeros((2, 2), np.uint8))

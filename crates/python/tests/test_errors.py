"""Every way a call can be refused: the matching Python exception, the CLI's message, no panic."""

from __future__ import annotations

import errno

import numpy as np
import pytest

import tssr

SQUARE_V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
SQUARE_F = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)


def flags_as_params(message: str) -> str:
    """The CLI names flags (`--faces`); the package names parameters (`faces`)."""
    return message.replace("--", "").replace("remask-invalid", "remask_invalid")


def test_the_exception_classes():
    assert issubclass(tssr.InvalidInputError, ValueError) and issubclass(tssr.InvalidInputError, tssr.Error)
    for e in (tssr.CheckpointError, tssr.DeviceError, tssr.GenerationError):
        assert issubclass(e, tssr.Error) and not issubclass(e, ValueError)
    assert issubclass(tssr.Error, Exception)


# --- files -----------------------------------------------------------------------------------------


def test_a_missing_input_is_file_not_found_with_the_cli_message(model, cli_error, tmp_path):
    missing = tmp_path / "nope.obj"
    want = cli_error("generate", "--input", missing, "--faces", 10, "--out", tmp_path / "o.obj")
    with pytest.raises(FileNotFoundError) as e:
        model.generate(missing, 10)
    assert str(e.value) == want
    assert e.value.errno == errno.ENOENT
    with pytest.raises(FileNotFoundError):
        tssr.read_mesh(missing)
    with pytest.raises(FileNotFoundError):
        tssr.read_points(tmp_path / "nope.xyz")
    with pytest.raises(FileNotFoundError):
        tssr.sample_points(missing, 10)


@pytest.mark.parametrize(
    "name, content",
    [
        ("bad.foo", "v 0 0 0\n"),  # an unknown extension
        ("empty.obj", "# nothing\n"),  # no faces
        ("flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"),  # zero area
        ("nan.obj", "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n"),  # a NaN coordinate
        ("range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"),  # an index out of range
        ("bad.ply", "ply\nformat ascii 1.0\nelement vertex 1\nend_header\nnot a number\n"),
        ("bare.xyz", "0 0 0\n1 0 0\n0 1 0\n"),  # points without normals
        ("bad.stl", "solid x\nfacet normal\n"),
    ],
)
def test_unusable_file_content_is_a_value_error_with_the_cli_message(model, cli_error, tmp_path, name, content):
    path = tmp_path / name
    path.write_text(content)
    want = cli_error("generate", "--input", path, "--faces", 10, "--out", tmp_path / "o.obj")
    with pytest.raises(tssr.InvalidInputError) as e:
        model.generate(path, 10)
    assert str(e.value) == want
    assert isinstance(e.value, ValueError)


def test_too_many_input_faces_is_refused_as_the_cli(model, cli_error, tmp_path, barrel):
    want = cli_error("generate", "--input", barrel, "--faces", 10, "--out", tmp_path / "o.obj", "--max-faces", 5)
    with pytest.raises(ValueError) as e:
        model.generate(barrel, 10, max_input_faces=5)
    assert str(e.value) == want
    with pytest.raises(ValueError, match="more than the limit of 5"):
        tssr.read_mesh(barrel, max_faces=5)


def test_saving_refuses_what_the_cli_refuses(tmp_path):
    m = tssr.Mesh(SQUARE_V, SQUARE_F)
    with pytest.raises(ValueError, match="cannot write STL files; write .obj, .ply or .glb instead"):
        m.save(tmp_path / "x.stl")
    with pytest.raises(ValueError, match="unsupported file extension"):
        m.save(tmp_path / "x.abc")
    with pytest.raises(FileNotFoundError):
        m.save(tmp_path / "no" / "such" / "dir.obj")
    with pytest.raises(ValueError, match="refers to vertex 7"):
        tssr.Mesh(SQUARE_V, [[0, 1, 7]]).save(tmp_path / "x.obj")
    assert not (tmp_path / "x.obj").exists()


# --- arrays ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "vertices, faces, match",
    [
        (SQUARE_V[:, :2], SQUARE_F, r"vertices must have shape \(V, 3\), got \(4, 2\)"),
        (SQUARE_V.astype(str), SQUARE_F, "vertices must be an array of numbers, got dtype <U"),
        (SQUARE_V, SQUARE_F.astype(np.float64), "faces must be an array of integers"),
        (SQUARE_V, SQUARE_F[:, :2], r"faces must have shape \(F, 3\)"),
        (SQUARE_V, SQUARE_F.astype(np.int64) - 1, "indices must be ≥ 0"),
        (SQUARE_V, [[0, 1, 9]], "face 0 refers to vertex 9, but there are only 4 vertices"),
        (np.where(np.arange(12).reshape(4, 3) == 7, np.nan, SQUARE_V), SQUARE_F, "vertex 2 has a non-finite coordinate"),
        (SQUARE_V * np.float64(1e300), SQUARE_F, "non-finite coordinate"),  # beyond float32
        (SQUARE_V, np.zeros((0, 3), np.uint32), r"the mesh is empty \(no faces\)"),
        (SQUARE_V, [], r"the mesh is empty \(no faces\)"),
        (np.zeros((3, 3), np.float32), [[0, 1, 2]], "every face has zero area"),
        ([[0, 0], [1, 0, 0]], SQUARE_F, "inhomogeneous"),  # ragged (numpy says so)
    ],
)
def test_bad_arrays_are_value_errors(model, vertices, faces, match):
    with pytest.raises(ValueError, match=match):
        model.generate((vertices, faces), 10)


@pytest.mark.parametrize(
    "points, match",
    [
        (np.zeros((10, 4), np.float32), r"points must have shape \(P, 6\)"),
        (np.zeros((10, 6), np.complex64), "points must be an array of numbers"),
        (np.random.default_rng(0).random((10, 3)), "the point cloud has no normals"),
        (np.zeros((0, 6), np.float32), "the point cloud is empty"),
        (np.full((10, 6), np.nan, np.float32), "non-finite coordinate"),
    ],
)
def test_bad_point_arrays_are_value_errors(model, points, match):
    with pytest.raises(ValueError, match=match):
        model.generate(points, 10)


def test_sources_of_the_wrong_kind_are_type_errors(model):
    for bad in (42, None, {"vertices": 1}, (SQUARE_V,), object()):
        with pytest.raises(TypeError, match="source must be a path"):
            model.generate(bad, 10)
    with pytest.raises(TypeError, match="mesh must be a path"):
        tssr.sample_points(42, 10)


# --- options ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "faces, flags, kwargs",
    [
        (0, [], {}),
        (201, [], {}),
        (10, ["--temperature", -1], {"temperature": -1}),
        (10, ["--sigma", "nan"], {"sigma": float("nan")}),
        (10, ["--temperature", "inf"], {"temperature": float("inf")}),
        (10, ["--fit", 9], {"fit": 9}),
        (10, ["--fit", -1], {"fit": -1}),
    ],
)
def test_bad_options_are_value_errors_with_the_cli_message(model, cli_error, tmp_path, barrel, faces, flags, kwargs):
    want = cli_error("generate", "--input", barrel, "--faces", faces, "--out", tmp_path / "o.obj", *flags)
    with pytest.raises(tssr.InvalidInputError) as e:
        model.generate(barrel, faces, **kwargs)
    assert str(e.value) == flags_as_params(want)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"steps": 0}, ValueError, r"steps: 0 is not in 1..=10000"),
        ({"steps": 10_001}, ValueError, r"steps: 10001 is not in 1..=10000"),
        ({"weld": 9}, ValueError, r"weld: 9 is not in 0..=8"),
        ({"candidates": 0}, ValueError, r"candidates: 0 is not in 1..=64"),
        ({"seed": -1}, ValueError, "seed: -1 is not in"),
        ({"top_k": -2}, ValueError, "top_k: -2"),
        ({"method": "fast"}, ValueError, 'method must be "hybrid", "mask-only" or "released", got "fast"'),
        ({"up": "x"}, ValueError, 'up must be "y" or "z", got "x"'),
        ({"steps": 2.5}, TypeError, "steps must be an integer"),
        ({"seed": True}, TypeError, "seed must be an integer, got a bool"),
        ({"temperature": "hot"}, TypeError, "temperature must be a number"),
        ({"manifold": 1}, TypeError, "manifold must be True or False"),
        ({"progress": 3}, TypeError, "progress must be callable"),
    ],
)
def test_bad_keyword_arguments(model, barrel, kwargs, error, match):
    with pytest.raises(error, match=match):
        model.generate(barrel, 10, **kwargs)


def test_faces_of_the_wrong_kind(model, barrel):
    with pytest.raises(TypeError, match="faces must be an integer"):
        model.generate(barrel, 10.0)
    with pytest.raises(ValueError, match="faces: -3 is not in"):
        model.generate(barrel, -3)


# --- the model -------------------------------------------------------------------------------------


def test_a_missing_checkpoint_is_file_not_found(tmp_path, cli_error, barrel):
    missing = tmp_path / "none.safetensors"
    with pytest.raises(FileNotFoundError) as e:
        tssr.load(missing)
    assert str(e.value) == f"{missing}: no such checkpoint"
    assert cli_error("generate", "--input", barrel, "--faces", 5, "--out", tmp_path / "o.obj", "--checkpoint", missing).startswith(str(e.value))


@pytest.mark.parametrize("content", [b"", b"not a safetensors file", b"\x08\x00\x00\x00\x00\x00\x00\x00{}      "])
def test_a_damaged_checkpoint_is_a_checkpoint_error_with_the_cli_message(tmp_path, cli_error, barrel, content):
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(content)
    want = cli_error("generate", "--input", barrel, "--faces", 5, "--out", tmp_path / "o.obj", "--checkpoint", bad)
    with pytest.raises(tssr.CheckpointError) as e:
        tssr.load(bad)
    assert str(e.value) == want


def test_a_folder_that_is_not_a_release_is_a_checkpoint_error(tmp_path):
    with pytest.raises(tssr.Error):
        tssr.load(tmp_path)


def test_devices(cli_error, barrel, tmp_path):
    with pytest.raises(ValueError, match='device: unknown "gpu": use cpu, cuda, cuda:N or auto'):
        tssr.load(device="gpu")
    with pytest.raises(TypeError):
        tssr.load(device=0)
    assert tssr.load(device="cpu").device == "cpu (asked for)"
    try:
        tssr.load(device="cuda:7")
    except tssr.DeviceError as e:  # a build without CUDA, or no such device
        want = cli_error("generate", "--input", barrel, "--faces", 5, "--out", tmp_path / "o.obj", "--device", "cuda:7")
        assert str(e) == want


# --- the tools -------------------------------------------------------------------------------------


def test_tool_arguments_are_checked():
    with pytest.raises(ValueError, match=r"bins must be in 2..="):
        tssr.tokenize(SQUARE_V, SQUARE_F, 1)
    with pytest.raises(ValueError, match=r"bins must be in 2..="):
        tssr.detokenize(np.zeros(9, np.uint32), 1 << 20)
    with pytest.raises(ValueError, match="a multiple of 9 tokens"):
        tssr.detokenize(np.zeros(10, np.uint32), 64)
    with pytest.raises(ValueError, match="tokens must be an array of integers"):
        tssr.detokenize(np.zeros(9, np.float32), 64)
    with pytest.raises(ValueError, match="points must be at least 1"):
        tssr.sample_points((SQUARE_V, SQUARE_F), 0)
    with pytest.raises(ValueError, match="oversample: 65 is not in 1..=64"):
        tssr.sample_points((SQUARE_V, SQUARE_F), 10, fps=True, oversample=65)
    with pytest.raises(ValueError, match="tau must be a positive number"):
        tssr.metrics((SQUARE_V, SQUARE_F), (SQUARE_V, SQUARE_F), tau=0)
    with pytest.raises(ValueError, match="gt: every face has zero area"):
        tssr.metrics((SQUARE_V, SQUARE_F), (np.zeros((3, 3)), [[0, 1, 2]]))
    with pytest.raises(ValueError, match='unknown shape family "blob"'):
        tssr.shapes(2, families=["blob"])
    with pytest.raises(ValueError, match='unknown yaw mode "sideways"'):
        tssr.shapes(2, yaw="sideways")
    with pytest.raises(ValueError, match="min_faces must not exceed max_faces"):
        tssr.shapes(2, min_faces=50, max_faces=10)
    with pytest.raises(ValueError, match="a mesh, not a point cloud"):
        tssr.read_points(__import__("pathlib").Path(__file__).parents[3] / "examples" / "kenney-space-kit__barrel.obj")


def test_no_input_panics():
    """Random and extreme arrays into every function: an ordinary exception or a result, never
    pyo3's PanicException (a BaseException) or a crash."""
    rng = np.random.default_rng(1)
    ok = (ValueError, TypeError, OSError, tssr.Error)
    for k in range(200):
        n = int(rng.integers(0, 6))
        v = rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-30, 30)
        f = rng.integers(-2, n + 2, size=(int(rng.integers(0, 5)), 3))
        calls = [
            lambda: tssr.tokenize(v, f, int(rng.integers(0, 300))),
            lambda: tssr.detokenize(rng.integers(0, 2**32, size=9 * int(rng.integers(0, 4)), dtype=np.uint64), int(rng.integers(0, 300)), weld=int(rng.integers(0, 10))),
            lambda: tssr.sample_points((v, f), int(rng.integers(1, 50)), fps=bool(k % 2)),
            lambda: tssr.metrics((v, f), (v, f), points=50),
        ]
        for call in calls:
            try:
                call()
            except ok:
                pass


def test_a_generation_that_collapses_is_a_generation_error_as_in_the_cli(model, run_cli, barrel, tmp_path):
    # One face drawn at a high temperature without the face grammar, welded within 8 bins: for some seeds
    # its corners merge and the CLI refuses the run. Which seeds do depends on the CPU (the attention
    # kernels differ per instruction set), so the seed is found here, with the CLI as the reference, and
    # the package must agree with the CLI on every seed tried. One candidate: with several, a run fails only
    # when every candidate collapses.
    opts = dict(steps=1, temperature=50.0, face_grammar=False, remask_invalid=False, weld=8, candidates=1)
    flags = ["--steps", 1, "--temperature", 50, "--face-grammar", "false", "--remask-invalid", "false", "--weld", 8,
             "--candidates", 1]
    prefix = "all 1 generated faces collapsed when decoded (welding 8 bins)"
    collapsed = False
    for seed in range(16):
        out = tmp_path / f"o{seed}.obj"
        p = run_cli("generate", "--input", barrel, "--faces", 1, "--seed", seed, "--out", out, *flags, check=False)
        if p.returncode == 0:
            assert out.exists()
            assert len(model.generate(barrel, 1, seed=seed, **opts).faces) == 1
            continue
        assert p.returncode == 1 and f"error: {prefix}" in p.stderr, p.stderr
        assert not out.exists()
        with pytest.raises(tssr.GenerationError) as e:
            model.generate(barrel, 1, seed=seed, **opts)
        assert str(e.value) == prefix + "; try weld=0 or more steps"
        collapsed = True
        break
    assert collapsed, "no seed in 0..16 collapsed: the test needs a new setting"


def test_a_rust_panic_arrives_as_a_tssr_error():
    with pytest.raises(tssr.GenerationError, match=r"internal error in _panic_for_tests \(a bug in tssr.*\): boom"):
        tssr._tssr._panic_for_tests("boom")

"""The mesh tools against the CLI commands they mirror: read_mesh, tokenize, detokenize,
sample_points, metrics, shapes; Mesh and the package's files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import tssr


def test_read_mesh_and_save_round_trip(tmp_path, barrel, run_cli):
    m = tssr.read_mesh(barrel)
    assert m.vertices.dtype == np.float32 and m.faces.dtype == np.uint32
    assert m.vertices.flags.c_contiguous and m.faces.shape[1] == 3
    info = json.loads(run_cli("inspect", barrel, "--json").stdout)
    assert len(m.faces) == info["faces"] and len(m.vertices) == info["vertices"]
    for ext in ("obj", "ply", "glb"):
        m.save(tmp_path / f"m.{ext}")
        back = tssr.read_mesh(tmp_path / f"m.{ext}")
        assert np.array_equal(back.vertices, m.vertices) and np.array_equal(back.faces, m.faces), ext


def test_mesh_converts_array_likes():
    m = tssr.Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    assert m.vertices.dtype == np.float32 and m.faces.dtype == np.uint32
    assert m.metadata == {}


def test_tokenize_is_the_cli(tmp_path, barrel, run_cli):
    out = tmp_path / "t.txt"
    run_cli("tokenize", barrel, "--bins", 64, "--out", out)
    want = np.loadtxt(out, dtype=np.uint32, ndmin=2)
    m = tssr.read_mesh(barrel)
    got = tssr.tokenize(m.vertices, m.faces, 64)
    assert got.dtype == np.uint32 and got.shape == want.shape and np.array_equal(got, want)
    # z up, and no normalisation of coordinates already in the unit frame
    run_cli("tokenize", barrel, "--bins", 32, "--up", "z", "--out", out)
    assert np.array_equal(tssr.tokenize(m.vertices, m.faces, 32, up="z"), np.loadtxt(out, dtype=np.uint32, ndmin=2))


def test_detokenize_is_the_cli(tmp_path, barrel, run_cli):
    tokens = tmp_path / "t.txt"
    run_cli("tokenize", barrel, "--bins", 64, "--out", tokens)
    for weld in (0, 1):
        out = tmp_path / f"d{weld}.obj"
        run_cli("detokenize", tokens, "--bins", 64, "--weld", weld, "--out", out)
        t = np.loadtxt(tokens, dtype=np.int64, ndmin=2)
        for form in (t, t.reshape(-1)):
            mesh = tssr.detokenize(form, 64, weld=weld)
            mesh.save(tmp_path / "py.obj")
            assert (tmp_path / "py.obj").read_bytes() == out.read_bytes()
    # Tokenize → detokenize lands on the grid of the unit frame.
    mesh = tssr.detokenize(tssr.tokenize(*tssr_parts(barrel), 64), 64)
    assert np.abs(mesh.vertices).max() <= 0.5 + 1e-6


def tssr_parts(path):
    m = tssr.read_mesh(path)
    return m.vertices, m.faces


@pytest.mark.parametrize("fps", [False, True])
def test_sample_points_is_the_cli(tmp_path, cabinet, run_cli, fps):
    out = tmp_path / "p.ply"
    run_cli("sample", cabinet, "--points", 700, "--seed", 9, "--out", out, *(["--fps"] if fps else []))
    want = tssr.read_points(out)
    for source in (cabinet, tssr.read_mesh(cabinet), tssr_parts(cabinet)):
        got = tssr.sample_points(source, 700, seed=9, fps=fps)
        assert got.shape == (700, 6) and got.dtype == np.float32
        assert np.array_equal(got, want)
    assert np.allclose(np.linalg.norm(want[:, 3:], axis=1), 1, atol=1e-5)


def test_metrics_are_the_cli(tmp_path, barrel, cabinet, run_cli):
    want = json.loads(run_cli("metrics", barrel, cabinet, "--points", 2000, "--seed", 4, "--json").stdout)
    got = tssr.metrics(barrel, cabinet, points=2000, seed=4)
    assert got == want and set(got) == {"hd", "cd_l1", "cd_l2", "nc", "f1", "facing"}
    same = tssr.metrics(tssr.read_mesh(barrel), tssr_parts(barrel), points=500)
    assert same["hd"] < 1e-9 and same["f1"] == 1.0


def test_shapes_are_the_cli(tmp_path, run_cli):
    run_cli("shapes", "--count", 6, "--seed", 2, "--max-faces", 200, "--out", tmp_path / "cli")
    made = tssr.shapes(6, seed=2, max_faces=200, out=tmp_path / "py")
    names = sorted(p.name for p in (tmp_path / "cli").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "py").iterdir()) and len(names) == 7
    for n in names:
        assert (tmp_path / "cli" / n).read_bytes() == (tmp_path / "py" / n).read_bytes(), n
    manifest = json.loads((tmp_path / "cli" / "manifest.json").read_text())
    for mesh, entry in zip(made, manifest["shapes"]):
        back = tssr.read_mesh(tmp_path / "cli" / entry["name"])
        assert np.array_equal(mesh.vertices, back.vertices) and np.array_equal(mesh.faces, back.faces)
        assert mesh.metadata == {"family": entry["family"], "seed": entry["seed"], "params": entry["params"]}
        assert 12 <= len(mesh.faces) <= 200


def test_shapes_options():
    boxes = tssr.shapes(3, families=["box"], yaw="none", up="z")
    assert all(m.metadata["family"] == "box" and len(m.faces) == 12 for m in boxes)
    assert "box" in tssr.SHAPE_FAMILIES and len(tssr.SHAPE_FAMILIES) == 30
    assert [m.metadata["family"] for m in tssr.shapes(2, families="box,torus")] != []


def test_the_package_ships_its_types_and_version():
    root = Path(tssr.__file__).parent
    assert (root / "py.typed").is_file() and (root / "_tssr.pyi").is_file()
    assert tssr.__version__.count(".") == 2
    for name in tssr.__all__:
        obj = getattr(tssr, name)
        if callable(obj):
            assert obj.__doc__, name


def test_the_stub_matches_the_native_module(tmp_path):
    """mypy's stubtest: every name, parameter and default of tssr/_tssr.pyi as the module has it."""
    pytest.importorskip("mypy")
    import subprocess
    import sys

    p = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "tssr._tssr"],  # its cache: in cwd
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stdout + p.stderr


def test_the_package_type_checks(tmp_path):
    """mypy on the package (its annotations against the stub)."""
    pytest.importorskip("mypy")
    import subprocess
    import sys

    p = subprocess.run(
        [sys.executable, "-m", "mypy", "-p", "tssr", "--cache-dir", str(tmp_path / "mypy")],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stdout + p.stderr

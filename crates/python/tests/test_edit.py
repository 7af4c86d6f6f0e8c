"""Model.inpaint and Model.complete (docs/method.md §5.3): the same files as `tssr inpaint` and
`tssr generate --keep` for the same seed, the kept faces bit for bit, progress, and every way a call
is refused, with the CLI's message."""

from __future__ import annotations

import re

import numpy as np
import pytest

import tssr

# The barrel (examples/kenney-space-kit__barrel.obj, y up, 44 faces) from y = 0 to 1.5: its top.
TOP = (48.0, 1.4, -67.0, 50.0, 2.0, -65.0)
EVERYTHING = (0.0, -1.0, -100.0, 100.0, 10.0, 0.0)
NOWHERE = (0.0, 5.0, 0.0, 1.0, 6.0, 1.0)


def csv(box) -> str:
    return ",".join(map(str, box))


def saved(mesh: tssr.Mesh, tmp_path, name: str) -> bytes:
    out = tmp_path / name
    mesh.save(out)
    return out.read_bytes()


def cli_inpaint(run_cli, tmp_path, source, new_faces, seed, *flags) -> bytes:
    out = tmp_path / f"cli-inpaint-{seed}-{new_faces}.obj"
    run_cli("inpaint", "--input", source, "--new-faces", new_faces, "--seed", seed, "--out", out, *flags)
    return out.read_bytes()


def cli_complete(run_cli, tmp_path, source, keep, faces, seed, *flags) -> bytes:
    out = tmp_path / f"cli-complete-{seed}-{faces}.obj"
    run_cli("generate", "--input", source, "--keep", keep, "--faces", faces, "--seed", seed, "--out", out, *flags)
    return out.read_bytes()


def in_box(mesh: tssr.Mesh, box) -> np.ndarray:
    """Per face: whether a vertex lies in the box (bounds included), as `--region` selects."""
    lo, hi = np.array(box[:3]), np.array(box[3:])
    inside = ((mesh.vertices >= lo) & (mesh.vertices <= hi)).all(axis=1)
    return inside[mesh.faces].any(axis=1)


def corner_bits(mesh: tssr.Mesh, faces: np.ndarray) -> np.ndarray:
    """The corners of `faces` as the bits of their float32 coordinates, (F, 3, 3)."""
    return mesh.vertices.view(np.uint32)[faces]


@pytest.fixture(scope="module")
def part(barrel, tmp_path_factory):
    """The barrel's lower half (faces with every vertex at y ≤ 0.75) as its own mesh file."""
    m = tssr.read_mesh(barrel)
    low = (m.vertices[m.faces][:, :, 1] <= 0.75).all(axis=1)
    used = np.unique(m.faces[low])
    remap = np.full(len(m.vertices), -1, np.int64)
    remap[used] = np.arange(len(used))
    path = tmp_path_factory.mktemp("part") / "part.obj"
    kept = tssr.Mesh(m.vertices[used], remap[m.faces[low]])
    kept.save(path)
    assert 0 < len(kept.faces) < len(m.faces)
    return path


@pytest.fixture(scope="module")
def scan(barrel, run_cli, tmp_path_factory):
    """A point cloud of the barrel with normals (`tssr sample`)."""
    path = tmp_path_factory.mktemp("scan") / "scan.ply"
    run_cli("sample", barrel, "--points", 3000, "--seed", 2, "--out", path)
    return path


# --- in-painting -----------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 5])
def test_inpainting_a_box_gives_the_cli_file(model, run_cli, tmp_path, barrel, seed):
    want = cli_inpaint(run_cli, tmp_path, barrel, 8, seed, "--region", csv(TOP))
    got = model.inpaint(barrel, 8, region=TOP, seed=seed)
    assert saved(got, tmp_path, "py.obj") == want
    # A str path, a list and a numpy box; another seed differs (the seed is used).
    assert saved(model.inpaint(str(barrel), 8, region=list(TOP), seed=seed), tmp_path, "py2.obj") == want
    assert saved(model.inpaint(barrel, 8, region=np.array(TOP), seed=seed), tmp_path, "py3.obj") == want
    assert saved(model.inpaint(barrel, 8, region=TOP, seed=seed + 1), tmp_path, "py4.obj") != want


def test_inpainting_listed_faces_from_arrays_gives_the_cli_file(model, run_cli, tmp_path, barrel):
    listed = tmp_path / "faces.txt"
    listed.write_text("# the region\n3, 4 5\n17\n")
    want = cli_inpaint(run_cli, tmp_path, barrel, 6, 2, "--faces-from", listed)
    m = tssr.read_mesh(barrel)

    class Duck:  # what trimesh.Trimesh offers
        vertices = m.vertices.astype(np.float64)
        faces = m.faces.astype(np.int64)

    for k, source in enumerate([barrel, m, (m.vertices, m.faces), Duck()]):
        for faces in ([3, 4, 5, 17], np.array([17, 3, 4, 5, 5], np.int64), (3, 4, 5, 17)):
            got = model.inpaint(source, 6, faces=faces, seed=2)
            assert saved(got, tmp_path, f"py{k}.obj") == want, (k, faces)


def test_inpainting_options_are_the_cli_flags(model, run_cli, tmp_path, cabinet):
    # The cabinet (y up, 0 to 2.332): its upper part; read as z up, the same box is another region.
    box = "16,1.5,-12,20,3,-9"
    cases = [
        (dict(steps=3, temperature=0.5, weld=0, manifold=True), ["--steps", 3, "--temperature", 0.5, "--weld", 0, "--manifold", "true"]),
        (dict(method="mask-only", steps=4, sigma=0.3), ["--method", "mask-only", "--steps", 4, "--sigma", 0.3]),
        (dict(up="z", remask_invalid=False, face_grammar=False, early_stop=False), ["--up", "z", "--remask-invalid", "false", "--face-grammar", "false", "--early-stop", "false"]),
    ]
    for k, (kwargs, flags) in enumerate(cases):
        want = cli_inpaint(run_cli, tmp_path, cabinet, 10, 20 + k, "--region", box, *flags)
        got = model.inpaint(cabinet, 10, region=[float(c) for c in box.split(",")], seed=20 + k, **kwargs)
        assert saved(got, tmp_path, f"opt{k}.obj") == want, kwargs


@pytest.mark.parametrize("how", ["region", "faces"])
def test_the_kept_faces_come_back_bit_for_bit_first_and_in_order(model, barrel, how):
    m = tssr.read_mesh(barrel)
    # Off the grid's cells: coordinates with every mantissa bit used, which quantising would change.
    m = tssr.Mesh(m.vertices * np.float32(1.0 + 2**-20) + np.float32(1e-3), m.faces)
    if how == "region":
        box = tuple(c * (1.0 + 2**-20) + 1e-3 for c in TOP)
        selected = in_box(m, box)
        out = model.inpaint(m, 10, region=box, seed=3)
    else:
        listed = [0, 7, 8, 30, 43]
        selected = np.isin(np.arange(len(m.faces)), listed)
        out = model.inpaint(m, 10, faces=listed, seed=3)
    kept = m.faces[~selected]
    md = out.metadata
    assert 0 < len(kept) < len(m.faces) and md["kept_faces"] == len(kept)
    assert np.array_equal(corner_bits(out, out.faces[: len(kept)]), corner_bits(m, kept))
    assert len(out.faces) == len(kept) + md["new_faces"]
    assert md["new_asked"] == 10 and md["new_faces"] + md["collapsed"] + md["non_manifold_dropped"] == 10
    assert md["seed"] == 3 and md["steps"] >= 1 and md["seconds"] > 0
    assert md["tokens"].dtype == np.uint32 and md["tokens"].shape[1] == 9 and len(md["tokens"]) > 0
    new = out.faces[len(kept) :]
    assert (new[:, 0] != new[:, 1]).all() and (new[:, 1] != new[:, 2]).all() and (new[:, 0] != new[:, 2]).all()


def test_progress_reports_every_step_and_its_exception_stops_the_edit(model, barrel, part, tmp_path):
    calls = []
    model.inpaint(barrel, 5, region=TOP, steps=6, early_stop=False, candidates=1, progress=lambda s, n: calls.append((s, n)))
    assert calls == [(k, 6) for k in range(1, 7)]
    calls.clear()
    model.complete(barrel, part, 5, steps=4, early_stop=False, candidates=1, progress=lambda s, n: calls.append((s, n)))
    assert calls == [(k, 4) for k in range(1, 5)]

    class Stop(Exception):
        pass

    def stop_at_2(step, steps):
        if step == 2:
            raise Stop("enough")

    with pytest.raises(Stop, match="enough"):
        model.inpaint(barrel, 5, region=TOP, steps=8, early_stop=False, progress=stop_at_2)
    with pytest.raises(Stop, match="enough"):
        model.complete(barrel, part, 5, steps=8, early_stop=False, progress=stop_at_2)
    # The model is intact.
    a = saved(model.inpaint(barrel, 5, region=TOP, seed=1), tmp_path, "a.obj")
    assert a == saved(model.inpaint(barrel, 5, region=TOP, seed=1), tmp_path, "b.obj")


# --- completion ------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 4])
def test_completing_from_a_mesh_gives_the_cli_file(model, run_cli, tmp_path, barrel, part, seed):
    want = cli_complete(run_cli, tmp_path, barrel, part, 20, seed)
    assert saved(model.complete(barrel, part, 20, seed=seed), tmp_path, "py.obj") == want
    m, kept = tssr.read_mesh(barrel), tssr.read_mesh(part)
    got = model.complete((m.vertices, m.faces), kept, 20, seed=seed)
    assert saved(got, tmp_path, "arrays.obj") == want
    assert saved(model.complete(barrel, part, 20, seed=seed + 1), tmp_path, "other.obj") != want


def test_completing_a_scan_gives_the_cli_file_and_keeps_the_part(model, run_cli, tmp_path, scan, part):
    want = cli_complete(run_cli, tmp_path, scan, part, 20, 1, "--steps", 3, "--weld", 0)
    got = model.complete(scan, part, 20, seed=1, steps=3, weld=0)
    assert saved(got, tmp_path, "path.obj") == want
    cloud, kept = tssr.read_points(scan), tssr.read_mesh(part)
    got = model.complete(cloud, (kept.vertices, kept.faces), 20, seed=1, steps=3, weld=0)
    assert saved(got, tmp_path, "array.obj") == want
    # The part (every vertex used) comes back as it was, first; then the new faces.
    nv, nf = len(kept.vertices), len(kept.faces)
    assert np.array_equal(got.vertices[:nv].view(np.uint32), kept.vertices.view(np.uint32))
    assert np.array_equal(got.faces[:nf], kept.faces)
    md = got.metadata
    assert md["kept_faces"] == nf and len(got.faces) == nf + md["new_faces"] and md["new_asked"] == 20


# --- refusals --------------------------------------------------------------------------------------


def as_params(message: str) -> str:
    """The CLI's message with the package's parameter names for its flags."""
    message = re.sub(r'^--region "[^"]*"', "region", message)
    return re.sub(r"^--([a-z-]+)", lambda m: m[1].replace("-", "_"), message)


def test_neither_or_both_of_region_and_faces_is_a_type_error(model, run_cli, barrel, tmp_path):
    out = tmp_path / "o.obj"
    # The CLI's usage errors (exit 2, clap's wording).
    assert run_cli("inpaint", "--input", barrel, "--new-faces", 5, "--out", out, check=False).returncode == 2
    both = run_cli("inpaint", "--input", barrel, "--new-faces", 5, "--out", out, "--region", csv(TOP), "--faces-from", out, check=False)
    assert both.returncode == 2 and "cannot be used with" in both.stderr
    for kwargs in ({}, {"region": TOP, "faces": [1]}):
        with pytest.raises(TypeError, match=r"give one of region \(a box: min x, y, z, max x, y, z\) and faces"):
            model.inpaint(barrel, 5, **kwargs)


@pytest.mark.parametrize(
    "region",
    [
        (1.0, 2.0, 3.0),  # too few
        (0, 0, 0, 1, 1, 1, 1),  # too many
        (0, float("nan"), 0, 1, 1, 1),
        (0, 0, 0, float("inf"), 1, 1),
        (0, 2, 0, 1, 1, 1),  # the y minimum above its maximum
        (3.5, 0, 0, 1.25, 1, 1),
    ],
)
def test_a_bad_box_is_a_value_error_with_the_cli_message(model, cli_error, tmp_path, barrel, region):
    text = ",".join(map(str, region))
    want = cli_error("inpaint", "--input", barrel, "--new-faces", 5, "--out", tmp_path / "o.obj", "--region", text)
    with pytest.raises(tssr.InvalidInputError) as e:
        model.inpaint(barrel, 5, region=region)
    assert str(e.value) == as_params(want)


@pytest.mark.parametrize(
    "selection, listed",
    [
        ({"region": NOWHERE}, None),  # selects no face
        ({"region": EVERYTHING}, None),  # selects every face: nothing to keep
        ({"faces": list(range(44))}, " ".join(map(str, range(44)))),  # every face, listed
        ({"faces": [0, 44]}, "0 44"),  # an index out of range
        ({"faces": [2**40]}, str(2**40)),
    ],
)
def test_a_region_that_cannot_be_edited_is_a_value_error_with_the_cli_message(model, cli_error, tmp_path, barrel, selection, listed):
    if listed is None:
        flags = ["--region", csv(selection["region"])]
    else:
        (tmp_path / "faces.txt").write_text(listed)
        flags = ["--faces-from", tmp_path / "faces.txt"]
    want = cli_error("inpaint", "--input", barrel, "--new-faces", 5, "--out", tmp_path / "o.obj", *flags)
    with pytest.raises(tssr.InvalidInputError) as e:
        model.inpaint(barrel, 5, **selection)
    assert str(e.value) == want
    # From arrays: the same problem, no file to name.
    m = tssr.read_mesh(barrel)
    with pytest.raises(tssr.InvalidInputError) as e:
        model.inpaint(m, 5, **selection)
    assert str(e.value) == want.removeprefix(f"{barrel}: ")


def test_an_empty_face_list_selects_nothing(model, barrel):
    with pytest.raises(tssr.InvalidInputError, match="the region selects none of the mesh's 44 faces"):
        model.inpaint(barrel, 5, faces=[])


def test_a_negative_face_index_is_a_value_error_as_in_the_cli(model, cli_error, tmp_path, barrel):
    (tmp_path / "faces.txt").write_text("1 -3\n")
    want = cli_error("inpaint", "--input", barrel, "--new-faces", 5, "--out", tmp_path / "o.obj", "--faces-from", tmp_path / "faces.txt")
    with pytest.raises(tssr.InvalidInputError) as e:
        model.inpaint(barrel, 5, faces=[1, -3])
    assert '"-3" is not a face index (a whole number ≥ 0)' in want  # (then Rust's parse error)
    assert str(e.value) == "faces: -3 is not a face index (a whole number ≥ 0)"


@pytest.mark.parametrize(
    "new_faces, flags, kwargs",
    [
        (0, [], {}),  # K = 0
        (190, [], {}),  # kept + new beyond the model's 200
        (5, ["--method", "released"], {"method": "released"}),  # the released sampler cannot edit
        (5, ["--temperature", -1], {"temperature": -1}),
        (5, ["--max-faces", 10], {"max_input_faces": 10}),
    ],
)
def test_inpainting_refusals_are_value_errors_with_the_cli_message(model, cli_error, tmp_path, barrel, new_faces, flags, kwargs):
    want = cli_error("inpaint", "--input", barrel, "--new-faces", new_faces, "--out", tmp_path / "o.obj", "--region", csv(TOP), *flags)
    with pytest.raises(tssr.InvalidInputError) as e:
        model.inpaint(barrel, new_faces, region=TOP, **kwargs)
    assert str(e.value) == as_params(want)


def test_inpainting_needs_a_mesh(model, cli_error, tmp_path, scan, barrel):
    want = cli_error("inpaint", "--input", scan, "--new-faces", 5, "--out", tmp_path / "o.obj", "--region", csv(TOP))
    with pytest.raises(tssr.InvalidInputError) as e:
        model.inpaint(scan, 5, region=TOP)
    assert str(e.value) == want
    missing = tmp_path / "nope.obj"
    want = cli_error("inpaint", "--input", missing, "--new-faces", 5, "--out", tmp_path / "o.obj", "--region", csv(TOP))
    with pytest.raises(FileNotFoundError) as e:
        model.inpaint(missing, 5, region=TOP)
    assert str(e.value) == want
    with pytest.raises(TypeError, match="mesh must be a path"):
        model.inpaint(tssr.read_points(scan), 5, region=TOP)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"region": "0,0,0,1,1,1"}, "region must be six numbers"),
        ({"region": [[0, 0, 0], [1, 1, 1]]}, "region must be six numbers"),
        ({"region": ["a"] * 6}, "region must be six numbers"),
        ({"faces": [1.5, 2]}, "faces must be a sequence of face indices"),
        ({"faces": np.ones(44, bool)}, "faces must be a sequence of face indices"),
        ({"faces": 3}, "faces must be a sequence of face indices"),
    ],
)
def test_a_region_of_the_wrong_kind_is_a_type_error(model, barrel, kwargs, match):
    with pytest.raises(TypeError, match=match):
        model.inpaint(barrel, 5, **kwargs)


def test_new_faces_of_the_wrong_kind(model, barrel):
    with pytest.raises(TypeError, match="new_faces must be an integer"):
        model.inpaint(barrel, 5.0, region=TOP)


@pytest.mark.parametrize(
    "faces, flags, kwargs",
    [
        (0, [], {}),
        (201, [], {}),  # beyond the model's 200 before the kept faces count
        (190, [], {}),  # kept + new beyond it
        (5, ["--method", "released"], {"method": "released"}),
        (5, ["--sigma", "nan"], {"sigma": float("nan")}),
        (5, ["--max-faces", 10], {"max_input_faces": 10}),
    ],
)
def test_completion_refusals_are_value_errors_with_the_cli_message(model, cli_error, tmp_path, barrel, part, faces, flags, kwargs):
    want = cli_error("generate", "--input", barrel, "--keep", part, "--faces", faces, "--out", tmp_path / "o.obj", *flags)
    with pytest.raises(tssr.InvalidInputError) as e:
        model.complete(barrel, part, faces, **kwargs)
    assert str(e.value) == as_params(want)


def test_completion_needs_normals(model, cli_error, tmp_path, part):
    bare = tmp_path / "bare.xyz"
    bare.write_text("".join(f"{x} {y} 0\n" for x in range(5) for y in range(5)))
    want = cli_error("generate", "--input", bare, "--keep", part, "--faces", 10, "--out", tmp_path / "o.obj")
    assert "no normals" in want
    with pytest.raises(tssr.InvalidInputError) as e:
        model.complete(bare, part, 10)
    assert str(e.value) == want
    # (P, 3) points: the same problem, the kept file named alone.
    points = np.array([[x, y, 0] for x in range(5) for y in range(5)], np.float32)
    with pytest.raises(tssr.InvalidInputError) as e:
        model.complete(points, part, 10)
    assert str(e.value) == want.replace(f"{bare} with ", "")


def test_completion_files_that_cannot_be_read(model, cli_error, tmp_path, barrel, part):
    missing = tmp_path / "nope.obj"
    for source, keep in ((missing, part), (barrel, missing)):
        want = cli_error("generate", "--input", source, "--keep", keep, "--faces", 10, "--out", tmp_path / "o.obj")
        with pytest.raises(FileNotFoundError) as e:
            model.complete(source, keep, 10)
        assert str(e.value) == want
    with pytest.raises(TypeError, match="keep must be a path, a \\(vertices, faces\\) pair or a mesh"):
        model.complete(barrel, 42, 10)
    with pytest.raises(TypeError, match="source must be a path"):
        model.complete(42, part, 10)

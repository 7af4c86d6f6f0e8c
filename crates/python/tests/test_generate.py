"""Model.generate: the same files as `tssr generate` for the same seed, from every kind of source;
the GIL released; progress; Ctrl-C; threads; memory over many calls."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import tssr


def cli_generate(run_cli, tmp_path, source, faces, seed, *flags, ext="obj"):
    out = tmp_path / f"cli-{seed}-{faces}.{ext}"
    run_cli("generate", "--input", source, "--faces", faces, "--seed", seed, "--out", out, *flags)
    return out.read_bytes()


def py_bytes(mesh: tssr.Mesh, tmp_path, name: str) -> bytes:
    out = tmp_path / name
    mesh.save(out)
    return out.read_bytes()


@pytest.mark.parametrize("seed", [0, 7])
def test_a_path_gives_the_cli_file(model, run_cli, tmp_path, barrel, seed):
    want = cli_generate(run_cli, tmp_path, barrel, 40, seed)
    mesh = model.generate(barrel, 40, seed=seed)
    assert py_bytes(mesh, tmp_path, "py.obj") == want
    # A str path and another seed: the latter differs (the seed is used).
    assert py_bytes(model.generate(str(barrel), 40, seed=seed), tmp_path, "py2.obj") == want
    assert py_bytes(model.generate(barrel, 40, seed=seed + 1), tmp_path, "py3.obj") != want


@pytest.mark.parametrize("ext", ["ply", "glb"])
def test_other_output_formats_are_the_cli_files(model, run_cli, tmp_path, cabinet, ext):
    want = cli_generate(run_cli, tmp_path, cabinet, 30, 3, ext=ext)
    assert py_bytes(model.generate(cabinet, 30, seed=3), tmp_path, f"py.{ext}") == want


def test_arrays_and_trimesh_like_sources_give_the_cli_file(model, run_cli, tmp_path, barrel):
    want = cli_generate(run_cli, tmp_path, barrel, 25, 5)
    m = tssr.read_mesh(barrel)
    # A (vertices, faces) pair, as float64 / int64 (converted), a tssr.Mesh, and a trimesh-like object.
    pair = (m.vertices.astype(np.float64), m.faces.astype(np.int64))
    assert py_bytes(model.generate(pair, 25, seed=5), tmp_path, "pair.obj") == want
    assert py_bytes(model.generate(m, 25, seed=5), tmp_path, "mesh.obj") == want

    class Duck:  # what trimesh.Trimesh offers; no trimesh needed
        vertices = m.vertices.astype(np.float64)
        faces = m.faces.astype(np.int64)

    assert py_bytes(model.generate(Duck(), 25, seed=5), tmp_path, "duck.obj") == want


def test_a_real_trimesh_is_a_source(model, run_cli, tmp_path, barrel):
    trimesh = pytest.importorskip("trimesh")
    want = cli_generate(run_cli, tmp_path, barrel, 25, 5)
    m = tssr.read_mesh(barrel)
    tm = trimesh.Trimesh(vertices=m.vertices, faces=m.faces, process=False)
    out = model.generate(tm, 25, seed=5)
    assert py_bytes(out, tmp_path, "tm.obj") == want
    t = out.to_trimesh()
    assert isinstance(t, trimesh.Trimesh)
    assert np.array_equal(t.vertices, out.vertices) and np.array_equal(t.faces, out.faces)


def test_a_point_cloud_gives_the_cli_file(model, run_cli, tmp_path, barrel):
    pts = tmp_path / "pts.ply"
    run_cli("sample", barrel, "--points", 3000, "--seed", 2, "--out", pts)
    want = cli_generate(run_cli, tmp_path, pts, 30, 1)
    assert py_bytes(model.generate(pts, 30, seed=1), tmp_path, "path.obj") == want
    cloud = tssr.read_points(pts)
    assert cloud.shape == (3000, 6) and cloud.dtype == np.float32
    assert py_bytes(model.generate(cloud, 30, seed=1), tmp_path, "array.obj") == want
    assert py_bytes(model.generate(cloud.astype(np.float64), 30, seed=1), tmp_path, "f64.obj") == want


def test_sampler_options_are_the_cli_flags(model, run_cli, tmp_path, cabinet):
    cases = [
        (dict(steps=3, temperature=0.5, weld=0, manifold=True), ["--steps", 3, "--temperature", 0.5, "--weld", 0, "--manifold", "true"]),
        (dict(method="mask-only", steps=4, sigma=0.3), ["--method", "mask-only", "--steps", 4, "--sigma", 0.3]),
        (dict(up="z", remask_invalid=False, face_grammar=False, early_stop=False), ["--up", "z", "--remask-invalid", "false", "--face-grammar", "false", "--early-stop", "false"]),
        (dict(method="released", steps=6), ["--method", "released", "--steps", 6]),
        (dict(weld=3, manifold_weld=False), ["--weld", 3, "--manifold-weld", "false"]),
        (dict(fit=2.5), ["--fit", 2.5]),
        (dict(fit=0), ["--fit", 0]),
        (dict(candidates=3, steps=3), ["--candidates", 3, "--steps", 3]),
    ]
    for k, (kwargs, flags) in enumerate(cases):
        want = cli_generate(run_cli, tmp_path, cabinet, 20, 11 + k, *flags)
        got = py_bytes(model.generate(cabinet, 20, seed=11 + k, **kwargs), tmp_path, f"opt{k}.obj")
        assert got == want, kwargs


def test_the_result_is_numpy_arrays_with_metadata(model, barrel):
    mesh = model.generate(barrel, 30, seed=2, steps=4, early_stop=False, candidates=1)
    assert mesh.vertices.dtype == np.float32 and mesh.vertices.ndim == 2 and mesh.vertices.shape[1] == 3
    assert mesh.faces.dtype == np.uint32 and mesh.faces.shape[1] == 3
    assert 0 < len(mesh.faces) <= 30 and int(mesh.faces.max()) < len(mesh.vertices)
    md = mesh.metadata
    assert md["faces_asked"] == 30 and md["faces_generated"] == 30 and md["steps"] == 4 and md["seed"] == 2
    assert md["tokens"].shape == (30, 9) and md["tokens"].dtype == np.uint32
    assert md["seconds"] > 0
    # The output lands on the input: inside the cube around its bounding box's centre with its
    # longest side (the unit frame's cube, mapped back).
    src = tssr.read_mesh(barrel).vertices
    lo, hi = src.min(0), src.max(0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * (1 + 1e-4)
    assert (np.abs(mesh.vertices - centre) <= half).all()
    assert (np.abs(mesh.vertices - centre) > half / 2).any()  # and not shrunk to a point
    assert repr(mesh).startswith("<tssr.Mesh: ")


def test_candidates_keep_the_closest_and_say_so(model, barrel):
    calls = []
    mesh = model.generate(barrel, 20, seed=3, steps=3, early_stop=False, candidates=3, progress=lambda s, n: calls.append((s, n)))
    md = mesh.metadata
    d = md["candidate_distances"]
    assert len(d) == 3 and md["candidate"] in (0, 1, 2) and d[md["candidate"]] == min(d)
    assert calls == [(k, 9) for k in range(1, 10)]
    one = model.generate(barrel, 20, seed=3, steps=3, early_stop=False, candidates=1)
    assert one.metadata["candidate"] is None and one.metadata["candidate_distances"] is None
    if md["candidate"] == 0:
        assert np.array_equal(one.metadata["tokens"], md["tokens"]), "candidate 0 is the one-run answer"


def test_turn_reaches_the_sampler_and_says_how_far(model, barrel):
    kw = dict(seed=2, steps=2, candidates=1)
    given = model.generate(barrel, 20, turn="none", **kw)
    assert given.metadata["turn_degrees"] == 0.0
    # The barrel turned 17° about its up axis (y): no longer square to its footprint.
    a = np.radians(17.0)
    rot = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]], dtype=np.float32)
    mesh = tssr.read_mesh(barrel)
    turned_barrel = (mesh.vertices @ rot.T, mesh.faces)
    turned = model.generate(turned_barrel, 20, turn="footprint", **kw)
    assert 0.0 < turned.metadata["turn_degrees"] < 90.0
    assert model.generate(turned_barrel, 20, turn="none", **kw).metadata["turn_degrees"] == 0.0
    with pytest.raises(ValueError, match='turn must be "none", "footprint" or "alternate", got "sideways"'):
        model.generate(barrel, 20, turn="sideways", **kw)
    with pytest.raises(TypeError, match="turn must be a string"):
        model.generate(barrel, 20, turn=1, **kw)


def test_orient_rewinds_faces_and_moves_no_vertex(model, barrel):
    kw = dict(seed=4, steps=3, candidates=1)
    raw = model.generate(barrel, 30, orient=False, **kw)
    oriented = model.generate(barrel, 30, **kw)  # on by default
    assert raw.metadata["faces_turned"] is None and oriented.metadata["faces_turned"] >= 0
    assert np.array_equal(raw.vertices, oriented.vertices)
    turned = [tuple(a) != tuple(b) for a, b in zip(oriented.faces, raw.faces)]
    assert sum(turned) == oriented.metadata["faces_turned"]
    for a, b, t in zip(oriented.faces, raw.faces, turned):
        assert not t or tuple(a) == (b[0], b[2], b[1])
    with pytest.raises(TypeError, match="orient"):
        model.generate(barrel, 30, orient="yes", **kw)


def test_the_model_describes_itself(model):
    assert model.name == tssr.BUILTIN_MODEL
    assert model.max_faces == 200
    assert model.config["name"] == "tiny-v64" and model.config["bins"] == 64
    assert model.device.startswith("cpu") or model.device.startswith("cuda")
    assert model.trained_steps and model.trained_steps > 0
    assert "tssr.Model" in repr(model)


def test_a_checkpoint_file_loads_as_the_builtin(model, repo, barrel, tmp_path):
    other = tssr.load(repo / "weights" / "tssr-tiny-v64.safetensors", device="cpu")
    assert other.name.endswith("tssr-tiny-v64.safetensors")
    a = py_bytes(other.generate(barrel, 20, seed=4), tmp_path, "a.obj")
    assert a == py_bytes(model.generate(barrel, 20, seed=4), tmp_path, "b.obj")


def test_progress_reports_every_step(model, barrel):
    calls = []
    model.generate(barrel, 20, seed=1, steps=6, early_stop=False, candidates=1, progress=lambda s, n: calls.append((s, n)))
    assert calls == [(k, 6) for k in range(1, 7)]


def test_an_exception_in_progress_stops_the_run_and_propagates(model, barrel, tmp_path):
    class Stop(Exception):
        pass

    seen = []

    def progress(step, steps):
        seen.append(step)
        if step == 2:
            raise Stop("enough")

    with pytest.raises(Stop, match="enough"):
        model.generate(barrel, 20, seed=1, steps=8, early_stop=False, progress=progress)
    assert seen == [1, 2]
    # The model is intact: the same call without the callback gives the same result as before.
    a = py_bytes(model.generate(barrel, 20, seed=1), tmp_path, "a.obj")
    assert a == py_bytes(model.generate(barrel, 20, seed=1), tmp_path, "b.obj")


def test_the_gil_is_released_while_the_model_runs(model, barrel):
    count = 0
    stop = False

    def counter():
        nonlocal count
        while not stop:
            count += 1

    t = threading.Thread(target=counter)
    t.start()
    try:
        # The counter's pace with the main thread asleep (GIL free), then during generate.
        c0, t0 = count, time.perf_counter()
        time.sleep(0.5)
        alone = (count - c0) / (time.perf_counter() - t0)
        c0, t0 = count, time.perf_counter()
        model.generate(barrel, 100, seed=3, steps=5, early_stop=False)
        during = (count - c0) / (time.perf_counter() - t0)
    finally:
        stop = True
        t.join()
    # Holding the GIL, generate would let the counter run only while its Python wrapper runs
    # (measured: 1 % of its pace); released, the counter shares the CPU with the model's threads.
    print(f"counter: {alone:,.0f}/s alone, {during:,.0f}/s during generate ({during / alone:.0%})")
    assert during > 0.2 * alone


def test_threads_generate_at_once_with_the_same_results(model, barrel, tmp_path):
    want = {s: py_bytes(model.generate(barrel, 20, seed=s), tmp_path, f"seq{s}.obj") for s in range(4)}
    got = {}

    def work(s):
        got[s] = py_bytes(model.generate(barrel, 20, seed=s), tmp_path, f"thr{s}.obj")

    threads = [threading.Thread(target=work, args=(s,)) for s in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert got == want


CHILD = textwrap.dedent(
    """
    import signal, sys, time, tssr
    # As an interactive Python has it: a job started in the background by a script inherits SIGINT
    # ignored, and Python then installs no KeyboardInterrupt handler.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    model = tssr.load()
    def progress(step, steps):
        if step == 1:
            print("started", flush=True)
    t0 = time.perf_counter()
    try:
        model.generate(sys.argv[1], 200, method="released", steps=1000, seed=0, progress=progress)
        print("finished", flush=True)
    except KeyboardInterrupt:
        print(f"interrupted {time.perf_counter() - t0:.1f}", flush=True)
    # The process goes on: the model generates again.
    print("again", len(model.generate(sys.argv[1], 10, seed=0).faces) > 0, flush=True)
    """
)


def test_ctrl_c_interrupts_a_long_generation_cleanly(barrel):
    p = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(barrel)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert p.stdout.readline().strip() == "started"
        t0 = time.perf_counter()
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=120)
        waited = time.perf_counter() - t0
    finally:
        p.kill()
    assert p.returncode == 0, err
    lines = out.split("\n")
    assert lines[0].startswith("interrupted"), out
    assert "again True" in out, out
    assert "panicked" not in err and "Traceback" not in err, err
    # 1,000 steps would take minutes; the signal ends it within a step or two.
    assert waited < 30, waited


def rss_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads RSS from /proc")
def test_memory_does_not_grow_over_100_generations(model, barrel):
    m = tssr.read_mesh(barrel)
    for k in range(10):  # warm up: allocator pools, caches
        model.generate((m.vertices, m.faces), 30, seed=k)
    start = rss_mib()
    peak = start
    for k in range(100):
        out = model.generate((m.vertices, m.faces) if k % 2 else barrel, 30, seed=k, steps=2)
        assert len(out.faces) > 0
        peak = max(peak, rss_mib())
    end = rss_mib()
    print(f"RSS {start:.1f} MiB after warm-up, {end:.1f} MiB after 100 calls (peak {peak:.1f})")
    assert end - start < 10, (start, end)


def test_bf16_matmuls_give_the_cli_file_or_a_clear_error(model, run_cli, tmp_path, barrel):
    assert tssr.matmul_precision() == "f32"
    with pytest.raises(ValueError, match="unknown precision"):
        tssr.set_matmul_precision("fp8")
    try:
        tssr.set_matmul_precision("bf16")
    except tssr.DeviceError as e:
        assert "AVX512-BF16" in str(e)
        assert tssr.matmul_precision() == "f32"
        pytest.skip("this CPU has no AVX512-BF16")
    try:
        assert tssr.matmul_precision() == "bf16"
        want = cli_generate(run_cli, tmp_path, barrel, 40, 3, "--matmul", "bf16")
        got = py_bytes(model.generate(barrel, 40, seed=3), tmp_path, "py-bf16.obj")
        assert got == want
    finally:
        tssr.set_matmul_precision("f32")
    assert tssr.matmul_precision() == "f32"

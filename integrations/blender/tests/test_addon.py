# SPDX-License-Identifier: MIT OR Apache-2.0
"""The tssr Blender add-on in real Blender, headless:

    blender -b --factory-startup --python-exit-code 1 --python integrations/blender/tests/test_addon.py

(scripts/test-blender.sh runs it with a throw-away Blender user folder.) It installs the add-on from
its zip (TSSR_BLENDER_ZIP, else one made here), enables it, and remeshes with the tssr binary
(TSSR_BIN, else target/release/tssr, else `tssr` on PATH). Exit code 1 on any failure.
"""

import os
import re
import runpy
import shutil
import subprocess
import sys
import tempfile
import time
import traceback

import bpy

HERE = os.path.dirname(os.path.abspath(__file__))
ADDON_DIR = os.path.dirname(HERE)
REPO = os.path.dirname(os.path.dirname(ADDON_DIR))
EXAMPLE = os.path.join(REPO, "examples", "kenney-space-kit__barrel.obj")
MODULE = "tssr_remesh"
TMP = tempfile.mkdtemp(prefix="tssr-blender-test-")


def find_tssr():
    path = os.environ.get("TSSR_BIN") or os.path.join(REPO, "target", "release", "tssr")
    if os.path.isfile(path):
        return os.path.abspath(path)
    path = shutil.which("tssr")
    if path is None:
        raise SystemExit("test_addon: no tssr binary (set TSSR_BIN or build target/release/tssr)")
    return path


TSSR = find_tssr()


def make_zip(zip_path=None, binary=None):
    if zip_path is None and os.environ.get("TSSR_BLENDER_ZIP"):
        return os.path.abspath(os.environ["TSSR_BLENDER_ZIP"])
    zip_path = zip_path or os.path.join(TMP, MODULE + ".zip")
    argv = sys.argv
    try:
        sys.argv = ["make_zip.py", zip_path] + (["--binary", binary] if binary else [])
        runpy.run_path(os.path.join(ADDON_DIR, "make_zip.py"), run_name="__main__")
    finally:
        sys.argv = argv
    return zip_path


# --- helpers --------------------------------------------------------------------------------------


def prefs():
    return bpy.context.preferences.addons[MODULE].preferences


def clear_scene():
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o, do_unlink=True)
    for m in list(bpy.data.meshes):
        bpy.data.meshes.remove(m)


def select_only(*objs):
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    for o in objs:
        o.select_set(True)
    bpy.context.view_layer.objects.active = objs[0] if objs else None


def remesh(**kwargs):
    """Run the operator; return the objects it added."""
    before = set(bpy.data.objects)
    bpy.ops.object.tssr_remesh(**kwargs)
    return [o for o in bpy.data.objects if o not in before]


def remesh_error(expect, **kwargs):
    """The operator must report an ERROR containing ``expect`` (bpy.ops raises it) and add nothing."""
    before = set(bpy.data.objects)
    try:
        bpy.ops.object.tssr_remesh(**kwargs)
    except RuntimeError as e:
        msg = str(e)
    else:
        raise AssertionError("no error reported (expected %r)" % expect)
    assert expect in msg, "expected %r in the report, got %r" % (expect, msg)
    added = [o.name for o in bpy.data.objects if o not in before]
    assert not added, "an error still added %s" % added
    return msg


def snapshot(obj):
    """What 'untouched' means: the mesh data, the modifiers, the transform and the name."""
    me = obj.data
    return (
        obj.name,
        me.name,
        tuple(tuple(v.co) for v in me.vertices),
        tuple(tuple(p.vertices) for p in me.polygons),
        tuple((m.name, m.type) for m in obj.modifiers),
        tuple(tuple(r) for r in obj.matrix_world),
        obj.parent,
    )


def assert_matrix_equal(a, b, tol=1e-6):
    for i in range(4):
        for j in range(4):
            assert abs(a[i][j] - b[i][j]) <= tol, "matrix_world differs:\n%s\n%s" % (a, b)


def world_vertices(obj):
    m = obj.matrix_world
    return [tuple(m @ v.co) for v in obj.data.vertices]


def evaluated_world_vertices(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    ob = obj.evaluated_get(dg)
    me = ob.to_mesh()
    try:
        m = obj.matrix_world
        return [tuple(m @ v.co) for v in me.vertices], len(me.loop_triangles) or _tris(me)
    finally:
        ob.to_mesh_clear()


def _tris(me):
    me.calc_loop_triangles()
    return len(me.loop_triangles)


def bbox(points):
    lo = [min(p[i] for p in points) for i in range(3)]
    hi = [max(p[i] for p in points) for i in range(3)]
    return lo, hi


def check_result(new, src, asked, active=True):
    """One new mesh object beside ``src`` with 0 < faces <= asked, all triangles, same transform."""
    assert len(new) == 1, "expected one new object, got %s" % [o.name for o in new]
    obj = new[0]
    assert obj.type == "MESH"
    n = len(obj.data.polygons)
    assert 0 < n <= asked, "%d faces for %d asked" % (n, asked)
    assert all(len(p.vertices) == 3 for p in obj.data.polygons), "not all triangles"
    bpy.context.view_layer.update()
    assert_matrix_equal(obj.matrix_world, src.matrix_world)
    assert obj.parent == src.parent
    assert set(obj.users_collection) == set(src.users_collection)
    assert obj.select_get() and (not active or bpy.context.view_layer.objects.active == obj)
    meta = obj["tssr"]
    assert meta["source"] == src.name and meta["faces_asked"] == asked and meta["faces"] == n
    # The answer lands on the input: inside the cube of its longest side around its centre (the
    # model's normalised frame), in world space: a wrong axis or a missing inverse would leave it.
    # A candidate sampled turned about the up axis (world z; `--turn`, whose default alternates)
    # fills its own turned cube, whose corners reach √2/2 of a side out horizontally.
    pts, _ = evaluated_world_vertices(src)
    lo, hi = bbox(pts)
    centre = [(a + b) / 2 for a, b in zip(lo, hi)]
    side = max(b - a for a, b in zip(lo, hi))
    for p in world_vertices(obj):
        for i, reach in enumerate((0.75, 0.75, 0.55)):
            assert abs(p[i] - centre[i]) <= reach * side, "vertex %s outside the input's frame" % (p,)
    return obj


def read_obj_vertices(path):
    out = []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                out.append(tuple(float(x) for x in line.split()[1:4]))
    return out


def cli_generate(inp, faces, seed, extra=()):
    out = os.path.join(TMP, "cli-%d.obj" % time.monotonic_ns())
    r = subprocess.run(
        [TSSR, "generate", "--input", inp, "--faces", str(faces), "--seed", str(seed), "--out", out]
        + list(extra),
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    return out, r.stderr


def near_points(a, b, tol):
    assert len(a) == len(b), "%d vs %d vertices" % (len(a), len(b))
    for p_set, q_set in ((a, b), (b, a)):
        for p in p_set:
            d = min(max(abs(x - y) for x, y in zip(p, q)) for q in q_set)
            assert d <= tol, "%s: nearest vertex %.5f away (tolerance %.5f)" % (p, d, tol)


def same_points(a, b, tol):
    assert len(a) == len(b), "%d vs %d vertices" % (len(a), len(b))
    for p, q in zip(sorted(a), sorted(b)):
        assert max(abs(x - y) for x, y in zip(p, q)) <= tol, "%s vs %s" % (p, q)


# --- the tests ------------------------------------------------------------------------------------


def test_install_and_enable():
    zip_path = make_zip()
    bpy.ops.preferences.addon_install(filepath=zip_path, overwrite=True)
    bpy.ops.preferences.addon_enable(module=MODULE)
    import addon_utils

    mod = sys.modules[MODULE]
    assert addon_utils.check(MODULE)[1], "not enabled"
    installed = os.path.realpath(mod.__file__)
    assert not installed.startswith(os.path.realpath(ADDON_DIR)), (
        "loaded from the source tree, not the zip: %s" % installed
    )
    assert hasattr(bpy.types, "OBJECT_OT_tssr_remesh")
    assert hasattr(bpy.types, "VIEW3D_PT_tssr") and hasattr(bpy.context.scene, "tssr_settings")
    assert prefs().binary == "tssr" and prefs().backend == "AUTO"
    print("    installed at", os.path.dirname(installed))
    prefs().backend = "BINARY"
    prefs().binary = TSSR


def test_icosphere_with_modifier_ratio():
    clear_scene()
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2, location=(1.0, 2.0, 3.0), rotation=(0.3, 0.5, 0.7))
    ico = bpy.context.active_object
    ico.scale = (1.0, 1.5, 2.0)
    ico.modifiers.new("subsurf", "SUBSURF").levels = 1
    bpy.context.view_layer.update()
    assert len(ico.data.polygons) == 80
    _, evaluated = evaluated_world_vertices(ico)
    assert evaluated == 480, evaluated  # 80 triangles, each 3 quads, each 2 triangles
    before = snapshot(ico)
    select_only(ico)
    new = remesh(face_mode="RATIO", ratio=0.1, seed=1)
    obj = check_result(new, ico, asked=48)  # 10 % of the *evaluated* 480, not of the base 80
    assert obj["tssr"]["source_triangles"] == 480 and obj["tssr"]["backend"] == "binary"
    assert snapshot(ico) == before, "the source changed"
    assert not ico.select_get()
    print("    icosphere: %d faces for 48 asked" % len(obj.data.polygons))


def test_example_matches_cli():
    """An OBJ from examples/ (y up) imported by Blender (z up, the rotation in matrix_world): the
    add-on's answer is the CLI's answer for the file itself, mapped by the importer's axes."""
    clear_scene()
    bpy.ops.wm.obj_import(filepath=EXAMPLE)
    barrel = bpy.context.selected_objects[0]
    before = snapshot(barrel)
    select_only(barrel)
    # One candidate: the choice among several is made against the input's surface samples, Blender's
    # own here, so it may pick another candidate than the CLI's (their distances can differ by 1 %).
    new = remesh(face_mode="COUNT", faces=40, seed=3, candidates=1)
    obj = check_result(new, barrel, asked=40)
    assert snapshot(barrel) == before, "the source changed"
    out, log = cli_generate(EXAMPLE, 40, 3, extra=["--candidates", "1"])
    cli = [(x, -z, y) for x, y, z in read_obj_vertices(out)]  # the importer's y-up → z-up
    select_only(barrel)
    grid = check_result(remesh(face_mode="COUNT", faces=40, seed=3, fit=0.0, candidates=1), barrel, asked=40)
    assert grid["tssr"]["fit"] == 0.0
    out_grid, _ = cli_generate(EXAMPLE, 40, 3, extra=["--fit", "0", "--candidates", "1"])
    cli_grid = [(x, -z, y) for x, y, z in read_obj_vertices(out_grid)]
    # On the grid (fit 0) the answers are the same. The vertex fit (on by default, 3 bins) solves a
    # least-squares problem on the input's surface samples, which need not be the CLI's (Blender
    # hands the barrel over as its own triangles, z up): there a vertex was seen up to 1.9 bins
    # from the CLI's, inside the 2 × 3 bins that the fit's box allows around the shared grid answer.
    same_points(world_vertices(grid), cli_grid, tol=1e-4)
    # With several candidates the setting is checked to reach tssr (test_candidates_reach_the_binary),
    # not the answer.
    select_only(barrel)
    best = check_result(remesh(face_mode="COUNT", faces=40, seed=3, candidates=2), barrel, asked=40)
    assert best["tssr"]["candidates"] == 2
    src = read_obj_vertices(EXAMPLE)
    longest = max(max(v[k] for v in src) - min(v[k] for v in src) for k in range(3))
    near_points(world_vertices(obj), cli, tol=2 * 3 * longest / 64)
    cli_faces = sum(1 for line in open(out) if line.startswith("f "))
    assert len(obj.data.polygons) == cli_faces, (len(obj.data.polygons), cli_faces)
    print(
        "    barrel: %d faces for 40 asked, the CLI's vertices (%s)"
        % (len(obj.data.polygons), log.strip().splitlines()[-1])
    )


def test_scene_settings():
    """What the caller does not set comes from the scene's settings (the sidebar panel's)."""
    clear_scene()
    bpy.ops.mesh.primitive_cube_add(size=2.0, location=(0, 0, 0))
    cube = bpy.context.active_object
    cube.modifiers.new("bevel", "BEVEL").segments = 2
    s = bpy.context.scene.tssr_settings
    s.face_mode, s.faces, s.seed, s.steps = "COUNT", 30, 2, 3
    try:
        select_only(cube)
        before = set(bpy.data.objects)
        bpy.ops.object.tssr_remesh("INVOKE_DEFAULT")  # background mode: Blender calls execute
        new = [o for o in bpy.data.objects if o not in before]
        obj = check_result(new, cube, asked=30)
        assert obj["tssr"]["steps"] == 3 and obj["tssr"]["seed"] == 2
        select_only(cube)
        obj = check_result(remesh(faces=20, steps=0), cube, asked=20)  # arguments win
        assert obj["tssr"]["steps"] == 0 and obj["tssr"]["seed"] == 2
    finally:
        for key in ("face_mode", "faces", "seed", "steps"):
            s.property_unset(key)
    assert s.faces == 100 and s.seed == 0 and s.steps == 0


def test_parented_and_several_objects():
    clear_scene()
    bpy.ops.object.empty_add(location=(3, 0, 0), rotation=(0, 0, 0.8))
    empty = bpy.context.active_object
    empty.scale = (2, 2, 2)
    bpy.ops.mesh.primitive_uv_sphere_add(segments=12, ring_count=6, location=(0, 0, 0))
    sphere = bpy.context.active_object
    sphere.parent = empty
    sphere.location = (1, 0, 0)
    bpy.ops.mesh.primitive_cylinder_add(vertices=8, location=(-3, 0, 0), rotation=(1.2, 0, 0))
    cyl = bpy.context.active_object
    bpy.context.view_layer.update()
    select_only(sphere, cyl)
    new = remesh(faces=24)
    assert len(new) == 2, [o.name for o in new]
    by_source = {o["tssr"]["source"]: o for o in new}
    check_result([by_source[sphere.name]], sphere, asked=24, active=False)
    check_result([by_source[cyl.name]], cyl, asked=24, active=False)
    assert by_source[sphere.name].parent == empty


def test_one_failure_among_several():
    """A mesh without faces fails, with a report naming it; the other object is still remeshed."""
    clear_scene()
    bpy.ops.mesh.primitive_monkey_add()
    monkey = bpy.context.active_object
    me = bpy.data.meshes.new("points")
    me.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [])
    points = bpy.data.objects.new("points", me)
    bpy.context.scene.collection.objects.link(points)
    select_only(monkey, points)
    before = set(bpy.data.objects)
    try:
        bpy.ops.object.tssr_remesh(faces=50)
    except RuntimeError as e:
        assert "points: the evaluated mesh has no faces" in str(e), str(e)
    else:
        raise AssertionError("no error for a mesh without faces")
    new = [o for o in bpy.data.objects if o not in before]
    check_result(new, monkey, asked=50)


def test_package_path_with_a_stub():
    """The package path (import tssr) with a stand-in module that has the documented API and runs
    the binary on a y-up file: the add-on's answer must be the binary path's, vertex for vertex.
    The real package is not tested here (it is built elsewhere)."""
    try:
        import numpy  # noqa: F401
    except ImportError:
        print("    SKIPPED: no numpy in Blender's Python (apt-get install python3-numpy)")
        return
    stub = os.path.join(TMP, "stub")
    os.makedirs(os.path.join(stub, "tssr"), exist_ok=True)
    with open(os.path.join(stub, "tssr", "__init__.py"), "w") as f:
        f.write(STUB % {"exe": TSSR, "tmp": TMP})
    clear_scene()
    bpy.ops.wm.obj_import(filepath=EXAMPLE)
    barrel = bpy.context.selected_objects[0]
    barrel.rotation_euler = (1.2, 0.3, 0.4)  # not the importer's: the model sees it tilted
    barrel.location = (5, -2, 1)
    barrel.scale = (1.5, 1.5, 1.5)
    select_only(barrel)
    via_binary = check_result(remesh(faces=40, seed=5), barrel, asked=40)
    assert via_binary["tssr"]["backend"] == "binary"
    sys.path.insert(0, stub)
    prefs().backend = "AUTO"
    try:
        select_only(barrel)
        via_package = check_result(remesh(faces=40, seed=5), barrel, asked=40)
        assert via_package["tssr"]["backend"] == "package", via_package["tssr"]["backend"]
        import tssr

        assert tssr.calls == [(40, 5, None, 3.0, True)], tssr.calls
        select_only(barrel)
        unoriented = check_result(remesh(faces=40, seed=5, orient=False), barrel, asked=40)
        assert tssr.calls[-1] == (40, 5, None, 3.0, False), tssr.calls
        assert not unoriented["tssr"]["orient"]  # an int in Blender 3.x, a bool from 4.1
        # A ValueError from the package is a report with its message.
        select_only(barrel)
        remesh_error("tssr: the stub refuses 7 faces", faces=7)
    finally:
        sys.path.remove(stub)
        sys.modules.pop("tssr", None)
        prefs().backend = "BINARY"
    same_points(world_vertices(via_package), world_vertices(via_binary), tol=1e-5)
    assert len(via_package.data.polygons) == len(via_binary.data.polygons)


STUB = '''
"""A stand-in for the tssr package's API (tssr.load, Model.generate, Mesh) over the binary."""
import os, subprocess, tempfile
import numpy as np
calls = []
class Mesh:
    def __init__(self, vertices, faces):
        self.vertices, self.faces = vertices, faces
class Model:
    def __init__(self, checkpoint):
        self.checkpoint = checkpoint
    def generate(self, source, faces, *, steps=None, seed=0, fit=3.0, orient=True):
        if faces == 7:
            raise ValueError("the stub refuses 7 faces")
        calls.append((faces, seed, steps, fit, orient))
        v, f = source
        assert v.dtype == np.float32 and v.shape[1] == 3 and f.dtype == np.uint32, (v.dtype, f.dtype)
        d = tempfile.mkdtemp(dir=%(tmp)r)
        inp, out = os.path.join(d, "in.obj"), os.path.join(d, "out.obj")
        with open(inp, "w") as fh:
            for p in v.tolist():
                fh.write("v %%.9g %%.9g %%.9g\\n" %% tuple(p))
            for t in (f + 1).tolist():
                fh.write("f %%d %%d %%d\\n" %% tuple(t))
        argv = [%(exe)r, "generate", "--input", inp, "--faces", str(faces), "--seed", str(seed), "--fit", repr(fit), "--orient", str(orient).lower(), "--out", out]
        subprocess.run(argv, check=True, capture_output=True)
        vs, fs = [], []
        for line in open(out):
            if line.startswith("v "):
                vs.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                fs.append([int(x) - 1 for x in line.split()[1:4]])
        return Mesh(np.array(vs, np.float32), np.array(fs, np.uint32))
def load(checkpoint=None, device="auto"):
    return Model(checkpoint)
'''


def test_progress_from_stderr():
    """The binary's progress bar (drawn on a pseudo-terminal) is parsed into step k/T."""
    backend = sys.modules[MODULE + ".backend"]
    coords = [0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1]
    tris = [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3]
    seen = []
    job = backend.start("BINARY", TSSR, coords, tris, 60, seed=0, steps=4, candidates=1)
    job.wait(lambda j: seen.append(j.status()))
    vertices, faces = job.result()
    assert faces and vertices
    if os.name == "posix":
        assert job.total == 4 and 1 <= job.step <= 4, (job.step, job.total, job.output())
        assert job.summary and job.summary["steps"] == job.step, (job.summary, job.step)
        assert any("step " in s for s in seen) or job.summary["seconds"] < 0.2, seen
    assert not re.search(r"step \d+/\d+", job.output()) and "\x1b" not in job.output(), job.output()
    print(
        "    %d polls, last status %r; tssr said: %s"
        % (len(seen), job.status(), job.output().splitlines()[-1])
    )


def test_candidates_reach_the_binary():
    """The Candidates setting becomes --candidates: tssr runs K × T steps and says which it kept;
    0 leaves tssr's default (3)."""
    backend = sys.modules[MODULE + ".backend"]
    coords = [0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1]
    tris = [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3]
    job = backend.start("BINARY", TSSR, coords, tris, 30, seed=1, steps=2, candidates=2)
    assert job.argv[job.argv.index("--candidates") + 1] == "2", job.argv
    job.wait()
    vertices, faces = job.result()
    assert faces and vertices
    assert "kept candidate" in job.output() and "of 2" in job.output(), job.output()
    if os.name == "posix":
        assert job.total == 4, (job.total, job.output())
    default = backend.start("BINARY", TSSR, coords, tris, 30, seed=1, steps=2)
    assert "--candidates" not in default.argv, default.argv
    default.wait()
    assert "of 3" in default.output(), default.output()
    one = backend.start("BINARY", TSSR, coords, tris, 30, seed=1, steps=2, candidates=1)
    one.wait()
    assert "kept candidate" not in one.output(), one.output()


def test_orient_reaches_the_binary():
    """Orient off becomes --orient false (tssr then says nothing about turned faces); on, the
    default, leaves tssr's default (on), and tssr says how many faces it turned."""
    backend = sys.modules[MODULE + ".backend"]
    coords = [0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1]
    tris = [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3]
    off = backend.start("BINARY", TSSR, coords, tris, 30, seed=1, steps=2, candidates=1, orient=False)
    assert off.argv[off.argv.index("--orient") + 1] == "false", off.argv
    off.wait()
    assert off.result()[1], off.output()
    assert "turned to face" not in off.output(), off.output()
    on = backend.start("BINARY", TSSR, coords, tris, 30, seed=1, steps=2, candidates=1)
    assert "--orient" not in on.argv, on.argv
    on.wait()
    assert on.result()[1], on.output()
    assert "turned to face the input points" in on.output(), on.output()


def test_error_nothing_selected():
    clear_scene()
    bpy.ops.object.camera_add()
    select_only()
    remesh_error("select at least one mesh object")
    select_only(bpy.context.scene.objects[0])  # the camera: not a mesh
    remesh_error("select at least one mesh object")


def test_error_bad_checkpoint():
    clear_scene()
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    before = snapshot(cube)
    select_only(cube)
    missing = os.path.join(TMP, "no-such-model.safetensors")
    remesh_error("checkpoint not found: " + missing, checkpoint=missing)
    garbage = os.path.join(TMP, "garbage.safetensors")
    with open(garbage, "w") as f:
        f.write("not a checkpoint\n")
    temps = set(os.listdir(tempfile.gettempdir()))
    msg = remesh_error("tssr: ", checkpoint=garbage)  # tssr's own message, as a report
    assert "garbage.safetensors" in msg, msg
    leaked = [t for t in set(os.listdir(tempfile.gettempdir())) - temps if t.startswith("tssr-blender-")]
    assert not leaked, "temporary folders left: %s" % leaked
    assert snapshot(cube) == before
    print("    bad checkpoint report:", msg.strip())


def test_error_too_many_faces():
    clear_scene()
    bpy.ops.mesh.primitive_cube_add()
    select_only(bpy.context.active_object)
    msg = remesh_error("tssr: --faces", faces=5000)
    print("    too many faces report:", msg.strip())


def test_binary_on_path_and_missing():
    clear_scene()
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    select_only(cube)
    prefs().binary = os.path.join(TMP, "nowhere", "tssr")
    remesh_error("tssr binary not found")
    prefs().binary = "tssr-no-such-program"
    remesh_error("'tssr-no-such-program' not found on PATH")
    # The default, "tssr" on PATH.
    path = os.environ.get("PATH", "")
    os.environ["PATH"] = os.path.dirname(TSSR) + os.pathsep + path
    prefs().binary = "tssr"
    try:
        select_only(cube)
        check_result(remesh(faces=20), cube, asked=20)
    finally:
        os.environ["PATH"] = path
        prefs().binary = TSSR


def test_bundled_binary():
    """make_zip.py --binary puts a tssr binary in the add-on, which then needs no PATH and no
    preference. (A small wrapper around TSSR stands in for the 108 MB binary to keep this fast.)"""
    wrapper = os.path.join(TMP, "tssr-wrapper")
    with open(wrapper, "w") as f:
        f.write('#!/bin/sh\nexec "%s" "$@"\n' % TSSR)
    os.chmod(wrapper, 0o755)
    zip_path = make_zip(os.path.join(TMP, "bundled.zip"), binary=wrapper)
    bpy.ops.preferences.addon_disable(module=MODULE)
    for name in [m for m in sys.modules if m == MODULE or m.startswith(MODULE + ".")]:
        del sys.modules[name]
    bpy.ops.preferences.addon_install(filepath=zip_path, overwrite=True)
    bpy.ops.preferences.addon_enable(module=MODULE)
    assert prefs().binary == "tssr" and prefs().backend == "AUTO"
    bundled = os.path.join(os.path.dirname(sys.modules[MODULE].__file__), "bin", "tssr")
    assert os.path.isfile(bundled), bundled
    path = os.environ.get("PATH", "")
    os.environ["PATH"] = os.pathsep.join(
        d for d in path.split(os.pathsep) if not os.path.isfile(os.path.join(d, "tssr"))
    )
    try:
        assert shutil.which("tssr") is None
        clear_scene()
        bpy.ops.mesh.primitive_cube_add()
        cube = bpy.context.active_object
        select_only(cube)
        obj = check_result(remesh(faces=20), cube, asked=20)
        assert obj["tssr"]["program"] == bundled, obj["tssr"]["program"]
    finally:
        os.environ["PATH"] = path
        prefs().backend, prefs().binary = "BINARY", TSSR


def test_disable_and_remove():
    folder = os.path.dirname(sys.modules[MODULE].__file__)
    bpy.ops.preferences.addon_disable(module=MODULE)
    assert not hasattr(bpy.context.scene, "tssr_settings")
    assert not hasattr(bpy.types, "OBJECT_OT_tssr_remesh")
    # preferences.addon_remove needs a UI area (Blender 3.4 fails without one): remove the folder.
    shutil.rmtree(folder)


TESTS = [
    test_install_and_enable,
    test_icosphere_with_modifier_ratio,
    test_example_matches_cli,
    test_scene_settings,
    test_parented_and_several_objects,
    test_one_failure_among_several,
    test_package_path_with_a_stub,
    test_progress_from_stderr,
    test_candidates_reach_the_binary,
    test_orient_reaches_the_binary,
    test_error_nothing_selected,
    test_error_bad_checkpoint,
    test_error_too_many_faces,
    test_binary_on_path_and_missing,
    test_bundled_binary,
    test_disable_and_remove,
]


def main():
    print("test_addon: Blender %s, tssr %s" % (bpy.app.version_string, TSSR))
    failed = []
    start = time.monotonic()
    for t in TESTS:
        t0 = time.monotonic()
        try:
            t()
        except Exception:
            failed.append(t.__name__)
            print("FAIL %s (%.1f s)" % (t.__name__, time.monotonic() - t0))
            traceback.print_exc()
            if t is test_install_and_enable:
                break
        else:
            print("ok   %s (%.1f s)" % (t.__name__, time.monotonic() - t0))
    shutil.rmtree(TMP, ignore_errors=True)
    total = time.monotonic() - start
    if failed:
        print(
            "test_addon: %d of %d failed in %.1f s: %s" % (len(failed), len(TESTS), total, ", ".join(failed))
        )
        raise SystemExit(1)
    print("test_addon: all %d passed in %.1f s" % (len(TESTS), total))


if __name__ == "__main__":
    main()

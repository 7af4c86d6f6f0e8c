# SPDX-License-Identifier: MIT OR Apache-2.0
"""Running tssr on one mesh, without bpy: the Python package when it imports, else the binary.

A mesh crosses this module as flat sequences in Blender's frame (z up): ``coords`` (3·V floats)
and ``tris`` (3·F vertex indices, 0-based). A job runs in the background (a thread for the package,
a child process for the binary) so that Blender's UI can poll it from a timer; ``wait()`` blocks
for scripts and for background mode.
"""

import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time


class TssrError(Exception):
    """A failure to show the user as it is (one line, no traceback)."""


# --- OBJ ------------------------------------------------------------------------------------------


def write_obj(path, coords, tris):
    """Write triangles as an OBJ (coordinates at float32 round-trip precision)."""
    n_v = len(coords) // 3
    n_f = len(tris) // 3
    chunk = 1 << 16
    with open(path, "w", encoding="ascii", newline="\n") as f:
        f.write("# tssr Blender add-on: %d vertices, %d triangles, z up\n" % (n_v, n_f))
        for i in range(0, n_v, chunk):
            part = coords[3 * i : 3 * min(n_v, i + chunk)]
            f.write(("v %.9g %.9g %.9g\n" * (len(part) // 3)) % tuple(part))
        for i in range(0, n_f, chunk):
            part = [t + 1 for t in tris[3 * i : 3 * min(n_f, i + chunk)]]
            f.write(("f %d %d %d\n" * (len(part) // 3)) % tuple(part))


def read_obj(path):
    """Read an OBJ's vertices and faces (polygons kept; 'v/vt/vn' and negative indices allowed).

    Returns ``(vertices, faces)``: a list of (x, y, z) tuples and a list of 0-based index tuples.
    """
    vertices = []
    faces = []
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        for line_no, line in enumerate(f, 1):
            parts = line.split()
            if not parts:
                continue
            try:
                if parts[0] == "v":
                    vertices.append((float(parts[1]), float(parts[2]), float(parts[3])))
                elif parts[0] == "f":
                    face = []
                    for p in parts[1:]:
                        k = int(p.split("/", 1)[0])
                        k = k - 1 if k > 0 else len(vertices) + k
                        if not 0 <= k < len(vertices):
                            raise ValueError("vertex index %s out of range" % p)
                        face.append(k)
                    if len(face) >= 3:
                        faces.append(tuple(face))
            except (ValueError, IndexError) as e:
                raise TssrError("%s:%d: cannot read tssr's output (%s)" % (path, line_no, e)) from e
    return vertices, faces


# --- the binary -----------------------------------------------------------------------------------

_ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")
_STEP = re.compile(r"step (\d+)/(\d+)")
_SUMMARY = re.compile(r"(\d+) faces generated in (\d+) steps? \(([\d.]+) s\), (\d+) after welding")


EXE = "tssr.exe" if os.name == "nt" else "tssr"


def find_binary(setting, bundled_dir=None):
    """The tssr executable for the add-on preference ``setting``: a path, or a name on PATH. The
    default, "tssr", is the binary bundled in the add-on (``bundled_dir``) when there is one."""
    setting = (setting or "").strip() or "tssr"
    if setting == "tssr" and bundled_dir:
        exe = os.path.join(bundled_dir, EXE)
        if os.path.isfile(exe):
            if not os.access(exe, os.X_OK):  # Blender's zip install drops the executable bit
                try:
                    os.chmod(exe, 0o755)
                except OSError as e:
                    raise TssrError("cannot make the bundled tssr executable: %s: %s" % (exe, e)) from e
            return exe
    if os.sep in setting or (os.altsep and os.altsep in setting):
        path = os.path.abspath(os.path.expanduser(setting))
        if not os.path.isfile(path):
            raise TssrError(
                "tssr binary not found: %s (set its path in Preferences > Add-ons > tssr remesh)" % path
            )
        if not os.access(path, os.X_OK):
            raise TssrError("tssr binary is not executable: %s" % path)
        return path
    path = shutil.which(setting)
    if path is None:
        raise TssrError(
            "'%s' not found on PATH: build it (cargo build --release -p tssr-cli) and set the "
            "binary's path in Preferences > Add-ons > tssr remesh" % setting
        )
    return path


class BinaryJob:
    """``tssr generate`` in a child process on a temporary OBJ; progress parsed from its stderr.

    tssr draws its progress bar only on a terminal, so on POSIX its stderr is a pseudo-terminal;
    elsewhere a pipe (then there is no step count, only the elapsed time).
    """

    backend = "binary"

    def __init__(self, exe, coords, tris, faces, seed=0, steps=0, fit=3.0, orient=True, candidates=0, checkpoint="", threads=0):
        self.step = 0
        self.total = 0
        self.started = time.monotonic()
        self.summary = None
        self._text = []
        self._lock = threading.Lock()
        self._result = None
        self._error = None
        self._dir = tempfile.mkdtemp(prefix="tssr-blender-")
        self._in = os.path.join(self._dir, "input.obj")
        self._out = os.path.join(self._dir, "output.obj")
        try:
            write_obj(self._in, coords, tris)
        except OSError as e:
            self.cleanup()
            raise TssrError("cannot write the temporary input %s: %s" % (self._in, e)) from e
        argv = [exe]
        if threads > 0:
            argv += ["--threads", str(threads)]
        argv += ["generate", "--input", self._in, "--faces", str(faces), "--seed", str(seed)]
        argv += ["--up", "z", "--out", self._out]
        if steps > 0:
            argv += ["--steps", str(steps)]
        argv += ["--fit", repr(float(fit))]
        if not orient:
            argv += ["--orient", "false"]
        if candidates > 0:
            argv += ["--candidates", str(candidates)]
        if checkpoint:
            argv += ["--checkpoint", checkpoint]
        self.argv = argv
        self.program = exe
        self._fd = None
        master = slave = None
        try:
            if os.name == "posix":
                import fcntl
                import pty
                import struct
                import termios

                master, slave = pty.openpty()
                # A wide terminal: the bar and its "step k/T" stay on one line.
                fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 250, 0, 0))
                self._proc = subprocess.Popen(
                    argv, stdin=subprocess.DEVNULL, stdout=slave, stderr=slave, close_fds=True
                )
                os.close(slave)
                slave = None
                self._fd = master
            else:
                flags = getattr(subprocess, "CREATE_NO_WINDOW", 0)
                self._proc = subprocess.Popen(
                    argv,
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT,
                    creationflags=flags,
                )
        except OSError as e:
            for fd in (master, slave):
                if fd is not None:
                    os.close(fd)
            self.cleanup()
            raise TssrError("cannot run %s: %s" % (exe, e)) from e
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        while True:
            try:
                if self._fd is not None:
                    data = os.read(self._fd, 4096)
                else:
                    data = self._proc.stdout.read1(4096)
            except OSError:  # EIO: the pty's other side closed
                data = b""
            if not data:
                break
            text = data.decode("utf-8", errors="replace")
            with self._lock:
                self._text.append(text)
                for m in _STEP.finditer(text):
                    self.step, self.total = int(m.group(1)), int(m.group(2))
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def output(self):
        """tssr's messages so far, one string, without terminal escapes and bar redraws."""
        with self._lock:
            raw = "".join(self._text)
        lines = []
        for line in _ANSI.sub("", raw).replace("\r\n", "\n").split("\n"):
            line = line.split("\r")[-1].strip()  # what a redrawn line ended as
            if line and not _STEP.search(line):
                lines.append(line)
        return "\n".join(lines)

    def poll(self):
        """True when finished (then ``result()`` returns or raises)."""
        if self._proc.poll() is None:
            return False
        self._reader.join(timeout=5)
        return True

    def wait(self, tick=None):
        while not self.poll():
            if tick is not None:
                tick(self)
            time.sleep(0.05)

    def status(self):
        elapsed = time.monotonic() - self.started
        if self.total:
            return "step %d/%d, %.0f s" % (self.step, self.total, elapsed)
        return "%.0f s" % elapsed

    def fraction(self):
        return self.step / self.total if self.total else 0.0

    def result(self):
        """``(vertices, faces)`` in Blender's frame, or TssrError with tssr's own message."""
        if self._result is not None or self._error is not None:
            if self._error:
                raise self._error
            return self._result
        try:
            code = self._proc.returncode
            text = self.output()
            if code != 0:
                raise TssrError(_error_message(text, code))
            m = _SUMMARY.search(text)
            if m:
                self.summary = {
                    "generated": int(m.group(1)),
                    "steps": int(m.group(2)),
                    "seconds": float(m.group(3)),
                    "welded": int(m.group(4)),
                }
            if not os.path.isfile(self._out):
                raise TssrError("tssr wrote no output (%s)" % (text or "no message"))
            self._result = read_obj(self._out)
            return self._result
        except TssrError as e:
            self._error = e
            raise
        finally:
            self.cleanup()

    def cancel(self):
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._reader.join(timeout=5)
        self.cleanup()

    def cleanup(self):
        if self._dir and os.path.isdir(self._dir):
            shutil.rmtree(self._dir, ignore_errors=True)
        self._dir = None


def _error_message(text, code):
    """The line tssr (or clap) printed after 'error:'; else its last line and the exit code."""
    lines = text.splitlines()
    for line in lines:
        if line.startswith("error:"):
            return "tssr: " + line[len("error:") :].strip()
    tail = lines[-1] if lines else "no message"
    if code < 0:
        return "tssr was killed by signal %d (%s)" % (-code, tail)
    return "tssr failed with exit code %d (%s)" % (code, tail)


# --- the Python package ---------------------------------------------------------------------------


def import_package():
    """The ``tssr`` Python package when Blender's Python can import it and it has the API, else None."""
    try:
        import numpy  # noqa: F401  (the package's arrays)
        import tssr
    except Exception:  # ImportError, or a broken install: the binary is the fallback
        return None
    if not hasattr(tssr, "load"):
        return None
    return tssr


_models = {}
_models_lock = threading.Lock()


def _model(tssr, checkpoint):
    """Loaded models are kept: the built-in one loads fast, a released 2B one takes minutes."""
    with _models_lock:
        key = checkpoint or None
        if key not in _models:
            _models[key] = tssr.load(checkpoint=key)
        return _models[key]


class PackageJob:
    """``tssr.load(checkpoint).generate((vertices, faces), N, steps=, seed=, fit=, orient=,
    candidates=)`` in a thread.

    The package takes the y-up convention of files, so Blender's z-up coordinates are turned to
    (x, z, −y) on the way in and back on the way out: an exact permutation with a sign, the same
    frame ``tssr generate --up z`` gives the model.
    """

    backend = "package"

    def __init__(self, tssr, coords, tris, faces, seed=0, steps=0, fit=3.0, orient=True, candidates=0, checkpoint="", threads=0):
        import numpy as np

        self.program = "%s (Python package)" % getattr(tssr, "__file__", "tssr")
        self.step = 0
        self.total = 0
        self.summary = None
        self.started = time.monotonic()
        self._result = None
        self._error = None
        v = np.asarray(coords, dtype=np.float32).reshape(-1, 3)
        f = np.asarray(tris, dtype=np.uint32).reshape(-1, 3)
        y_up = np.ascontiguousarray(np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1))
        kwargs = {"seed": int(seed), "fit": float(fit)}
        if not orient:
            kwargs["orient"] = False
        if steps > 0:
            kwargs["steps"] = int(steps)
        if candidates > 0:
            kwargs["candidates"] = int(candidates)

        def work():
            try:
                mesh = _model(tssr, checkpoint).generate((y_up, f), int(faces), **kwargs)
                out_v = np.asarray(mesh.vertices, dtype=np.float64).reshape(-1, 3)
                out_f = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
                z_up = np.stack([out_v[:, 0], -out_v[:, 2], out_v[:, 1]], axis=1)
                self._result = ([tuple(p) for p in z_up.tolist()], [tuple(t) for t in out_f.tolist()])
                self.summary = {"welded": len(out_f)}
            except Exception as e:  # every failure becomes a report, never a traceback only
                self._error = TssrError("tssr: %s" % (str(e) or type(e).__name__))

        self._thread = threading.Thread(target=work, daemon=True)
        self._thread.start()

    def poll(self):
        return not self._thread.is_alive()

    def wait(self, tick=None):
        while not self.poll():
            if tick is not None:
                tick(self)
            self._thread.join(timeout=0.05)

    def status(self):
        return "%.0f s" % (time.monotonic() - self.started)

    def fraction(self):
        return 0.0

    def result(self):
        if self._error is not None:
            raise self._error
        return self._result

    def cancel(self):
        # The package's generate cannot be stopped from here; its answer is dropped when it comes.
        pass

    def cleanup(self):
        pass


def start(backend, binary, coords, tris, faces, seed=0, steps=0, fit=3.0, orient=True, candidates=0, checkpoint="", threads=0, bundled_dir=None):
    """Start a job with backend 'AUTO' (the package when it imports, else the binary), 'PACKAGE'
    or 'BINARY'; ``binary`` as for find_binary."""
    if backend in ("AUTO", "PACKAGE"):
        tssr = import_package()
        if tssr is not None:
            return PackageJob(tssr, coords, tris, faces, seed, steps, fit, orient, candidates, checkpoint, threads)
        if backend == "PACKAGE":
            raise TssrError(
                "the tssr Python package cannot be imported by Blender's Python (%s); install the "
                "wheel into it, or choose the binary in Preferences > Add-ons > tssr remesh" % sys.executable
            )
    exe = find_binary(binary, bundled_dir)
    return BinaryJob(exe, coords, tris, faces, seed, steps, fit, orient, candidates, checkpoint, threads)

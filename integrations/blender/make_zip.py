# SPDX-License-Identifier: MIT OR Apache-2.0
"""Zip the add-on for Blender's Preferences > Add-ons > Install:

    python3 make_zip.py [--binary PATH] [OUT.zip]

Any Python >= 3.6 runs it (Blender's too: blender -b --python make_zip.py -- OUT.zip). The archive
holds one folder, tssr_remesh/, without caches. --binary PATH bundles a tssr binary (built for the
user's platform; the built-in model is embedded in it) as tssr_remesh/bin/tssr, which the add-on then
runs by default, so the zip alone is enough. Default OUT: out/tssr_remesh.zip in the repository
(out/ is ignored by git).
"""

import os
import shutil
import sys
import time
import zipfile

here = os.path.dirname(os.path.abspath(__file__))
args = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
binary = None
if "--binary" in args:
    k = args.index("--binary")
    binary = args[k + 1]
    del args[k : k + 2]
    if not os.path.isfile(binary):
        raise SystemExit("make_zip.py: no such binary: %s" % binary)
out = os.path.abspath(args[0]) if args else os.path.join(here, "..", "..", "out", "tssr_remesh.zip")
out = os.path.normpath(out)
os.makedirs(os.path.dirname(out), exist_ok=True)
src = os.path.join(here, "tssr_remesh")
with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
    for root, dirs, files in os.walk(src):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith((".pyc", ".pyo")):
                continue
            path = os.path.join(root, name)
            z.write(path, os.path.relpath(path, here))
    if binary is not None:
        name = "tssr.exe" if binary.lower().endswith(".exe") else "tssr"
        info = zipfile.ZipInfo("tssr_remesh/bin/" + name, time.localtime(os.path.getmtime(binary))[:6])
        info.external_attr = 0o755 << 16
        info.compress_type = zipfile.ZIP_DEFLATED
        with open(binary, "rb") as f, z.open(info, "w") as dst:
            shutil.copyfileobj(f, dst, 1 << 20)
print(out)

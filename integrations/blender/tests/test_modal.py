# SPDX-License-Identifier: MIT OR Apache-2.0
"""The add-on's interactive run (invoke → modal, polled from a timer, progress in the status bar,
Esc cancels) in Blender with a window, on a virtual X display:

    xvfb-run -a blender --factory-startup --enable-event-simulate --python integrations/blender/tests/test_modal.py

Background mode (-b) has no window and no event loop, so test_addon.py cannot reach this path.
The script drives Blender from bpy.app.timers and exits with os._exit(0) or os._exit(1).
"""

import os
import shutil
import sys
import time
import traceback

import bpy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import test_addon as t  # noqa: E402  (the helpers; its tests run only as __main__)

DEADLINE = time.monotonic() + 240


def view3d_override():
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return dict(window=win, area=area, region=region, screen=win.screen)


def reports_text():
    """The window manager's reports as the Info editor lists them (copied through the clipboard):
    Blender prints a cancelled operator's reports nowhere else."""
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "DOPESHEET_EDITOR" or a.type == "INFO")
    area.type = "INFO"
    region = next(r for r in area.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=win, area=area, region=region, screen=win.screen):
        bpy.ops.info.select_all(action="SELECT")
        bpy.ops.info.report_copy()
    return bpy.context.window_manager.clipboard


def run_modal(record, **kwargs):
    """Invoke the operator as a click would; yield until its modal run has ended."""
    record.clear()
    with bpy.context.temp_override(**view3d_override()):
        ret = bpy.ops.object.tssr_remesh("INVOKE_DEFAULT", **kwargs)
    if ret != {"RUNNING_MODAL"}:
        return ret
    while not record.get("ended"):
        assert time.monotonic() < DEADLINE, "the modal run did not end"
        yield 0.1
    yield 0.2  # the reports are printed once modal() has returned
    return {"ENDED"}


def scenario():
    t.test_install_and_enable()
    mod = sys.modules[t.MODULE]
    op = mod.OBJECT_OT_tssr_remesh
    record = {}
    statuses = []
    status, end = op._status, op._end

    shown = os.path.join(t.TMP, "step-shown")  # the wrapper below waits for it

    def _status(self, context):
        if self._job is not None:
            statuses.append(self._job.status())
            if statuses[-1].startswith("step "):
                open(shown, "w").close()
        return status(self, context)

    def _end(self, context):
        record["ended"] = True
        return end(self, context)

    def _start(self, context, name, start=op._start):
        job = start(self, context, name)
        record["job"] = job
        return job

    op._status, op._end, op._start = _status, _end, _start

    # 1. A run to the end: progress in the status bar, the result beside the source.
    t.clear_scene()
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2, location=(0, 1, 2), rotation=(0.2, 0.4, 0.6))
    ico = bpy.context.active_object
    ico.modifiers.new("subsurf", "SUBSURF").levels = 1
    before = t.snapshot(ico)
    t.select_only(ico)
    objs = set(bpy.data.objects)
    t.prefs().threads = 1  # a core left for drawing (llvmpipe: the status bar redraws on the CPU)
    # All the steps (no early stop), and the process kept until the status bar has shown a step (or
    # 120 s): the first frame on a fresh machine compiles llvmpipe's shaders and holds Blender's event
    # loop for seconds, longer than the whole run, so timing alone would make this test flaky.
    wrapper = os.path.join(t.TMP, "tssr-all-steps")
    with open(wrapper, "w") as f:
        f.write(
            '#!/bin/sh\n"%s" "$@" --early-stop false\nrc=$?\ni=0\n'
            'while [ ! -e "%s" ] && [ $i -lt 1200 ]; do sleep 0.1; i=$((i + 1)); done\nexit $rc\n'
            % (t.TSSR, shown)
        )
    os.chmod(wrapper, 0o755)
    t.prefs().binary = wrapper
    ret = yield from run_modal(record, faces=120, steps=8, candidates=1)
    assert ret == {"ENDED"}, ret
    new = [o for o in bpy.data.objects if o not in objs]
    t.check_result(new, ico, asked=120)
    assert t.snapshot(ico) == before
    steps = [s for s in statuses if s.startswith("step ")]
    print("    status texts:", statuses[:2], "...", statuses[-2:])
    assert steps, "no 'step k/T' in the status bar: %s" % statuses
    t.prefs().binary = t.TSSR

    # 2. Esc cancels: the child process ends, its temporary folder goes, nothing is added.
    t.select_only(ico)
    objs = set(bpy.data.objects)
    record.clear()
    with bpy.context.temp_override(**view3d_override()):
        ret = bpy.ops.object.tssr_remesh("INVOKE_DEFAULT", faces=200, steps=40)
    assert ret == {"RUNNING_MODAL"}, ret
    yield 0.3
    job = record["job"]
    bpy.context.window_manager.windows[0].event_simulate(type="ESC", value="PRESS")
    while not record.get("ended"):
        assert time.monotonic() < DEADLINE, "Esc did not end the run"
        yield 0.1
    yield 0.2
    assert job._proc.poll() is not None, "tssr still running after Esc"
    assert job._dir is None, "temporary folder left"
    assert not [o for o in bpy.data.objects if o not in objs], "Esc still added an object"
    assert "Remesh with tssr: cancelled at Icosphere" in reports_text(), reports_text()

    # 3. An error while running (a file that is no checkpoint): an ERROR report, no object.
    garbage = os.path.join(t.TMP, "garbage.safetensors")
    with open(garbage, "w") as f:
        f.write("not a checkpoint\n")
    t.select_only(ico)
    objs = set(bpy.data.objects)
    ret = yield from run_modal(record, faces=30, checkpoint=garbage)
    assert ret == {"ENDED"}, ret
    assert not [o for o in bpy.data.objects if o not in objs]
    assert "Icosphere: tssr: cannot load the model" in reports_text(), reports_text()

    # 4. An error before running (nothing selected): CANCELLED at once, with the report.
    t.select_only()
    record.clear()
    with bpy.context.temp_override(**view3d_override()):
        try:
            bpy.ops.object.tssr_remesh("INVOKE_DEFAULT")
        except RuntimeError as e:
            assert "select at least one mesh object" in str(e), str(e)
        else:
            raise AssertionError("no report for an empty selection")
    t.test_disable_and_remove()


def main():
    gen = scenario()
    start = time.monotonic()

    def tick():
        try:
            return next(gen)
        except StopIteration:
            shutil.rmtree(t.TMP, ignore_errors=True)
            print("test_modal: passed in %.1f s" % (time.monotonic() - start), flush=True)
            os._exit(0)
        except Exception:
            traceback.print_exc()
            print("test_modal: FAILED", flush=True)
            os._exit(1)

    bpy.app.timers.register(tick, first_interval=0.5)


main()

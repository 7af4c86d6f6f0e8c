#!/usr/bin/env python3
"""Checks a tssr report page (index.html) in a real headless Chromium: the page loads with no script
error, the tables are there and sort, every 3D view is non-blank on a screenshot, the wireframe toggle
changes the picture, the 2D-canvas fallback draws too, an empty output still renders, and the page
has no horizontal scrollbar at 1280 px. Python standard library only (PNG decoding included).

usage: test-report.py CHROMIUM REPORT_DIR   (scripts/test-report.sh calls it)
env:   REPORT_ALLOW_2D=1  accept the 2D-canvas renderer when this Chromium has no WebGL
"""

import json
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import zlib

BG = (238, 238, 236)
WIDTH = 1280
MAX_SHOT = 8000


def chromium(browser, url, *extra, height=2000, timeout=120):
    """Run headless Chromium on url; returns (stdout, stderr, seconds)."""
    profile = tempfile.mkdtemp(prefix="tssr-chromium-")
    args = [
        browser,
        "--headless",
        "--no-sandbox",
        "--no-first-run",
        "--disable-extensions",
        "--disable-dev-shm-usage",
        "--hide-scrollbars",
        "--user-data-dir=" + profile,
        "--window-size=%d,%d" % (WIDTH, height),
        # WebGL in software where there is no GPU (Chromium >= 137 asks for the opt-in).
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--enable-logging=stderr",
        "--v=0",
        *extra,
        url,
    ]
    start = time.monotonic()
    try:
        p = subprocess.run(args, capture_output=True, timeout=timeout)
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    return p.stdout.decode("utf-8", "replace"), p.stderr.decode("utf-8", "replace"), time.monotonic() - start


def console_errors(stderr):
    """Console messages and uncaught errors Chromium logged for the page."""
    return [l for l in stderr.splitlines() if "CONSOLE" in l or "Uncaught" in l]


def root_attrs(dom):
    m = re.search(r"<html([^>]*)>", dom)
    if not m:
        raise SystemExit("FAIL: no <html> element in the dumped DOM")
    return dict(re.findall(r'([\w-]+)="([^"]*)"', m.group(1)))


def png_rgb(path):
    """(width, height, rows of RGB bytes) of an 8-bit RGB or RGBA PNG."""
    data = open(path, "rb").read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise SystemExit("FAIL: %s is not a PNG" % path)
    pos, idat, w = 8, [], 0
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos : pos + 8])
        body = data[pos + 8 : pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            w, h, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if depth != 8 or colour not in (2, 6) or interlace:
                raise SystemExit("FAIL: unsupported PNG (depth %d, colour %d)" % (depth, colour))
            bpp = 3 if colour == 2 else 4
        elif kind == b"IDAT":
            idat.append(body)
    raw = zlib.decompress(b"".join(idat))
    stride = w * bpp
    rows, prev = [], bytearray(stride)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1 : (y + 1) * (stride + 1)])
        if f == 1:
            for i in range(bpp, stride):
                line[i] = (line[i] + line[i - bpp]) & 255
        elif f == 2:
            line = bytearray((a + b) & 255 for a, b in zip(line, prev))
        elif f == 3:
            for i in range(stride):
                left = line[i - bpp] if i >= bpp else 0
                line[i] = (line[i] + ((left + prev[i]) >> 1)) & 255
        elif f == 4:
            for i in range(stride):
                a = line[i - bpp] if i >= bpp else 0
                b, c = prev[i], prev[i - bpp] if i >= bpp else 0
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(bytes(line) if bpp == 3 else bytes(b for i, b in enumerate(line) if i % 4 != 3))
        prev = line
    return w, h, rows


def rects(dom):
    """Each view canvas: (item, x, y, w, h) from its data-rect."""
    out = []
    for tag in re.findall(r"<canvas[^>]*>", dom):
        item = re.search(r'data-item="(\w+)"', tag)
        rect = re.search(r'data-rect="([\d.,-]+)"', tag)
        if item and rect:
            out.append((item.group(1), *[int(float(v)) for v in rect.group(1).split(",")]))
    return out


def ink(rows, rect, inset=3):
    """Pixels of rect (inset a little) clearly off the background."""
    _, x, y, w, h = rect
    n = 0
    for r in rows[y + inset : y + h - inset]:
        px = r[3 * (x + inset) : 3 * (x + w - inset)]
        for i in range(0, len(px), 3):
            if abs(px[i] - BG[0]) + abs(px[i + 1] - BG[1]) + abs(px[i + 2] - BG[2]) > 24:
                n += 1
    return n


def differing(rows_a, rows_b, rect):
    _, x, y, w, h = rect
    n = 0
    for ra, rb in zip(rows_a[y : y + h], rows_b[y : y + h]):
        a, b = ra[3 * x : 3 * (x + w)], rb[3 * x : 3 * (x + w)]
        n += sum(1 for i in range(0, len(a), 3) if a[i : i + 3] != b[i : i + 3])
    return n


def fail(msg):
    raise SystemExit("FAIL: " + msg)


def check_dom(browser, url, what, allow_2d, cases):
    dom, err, secs = chromium(browser, url, "--virtual-time-budget=10000", "--dump-dom")
    a = root_attrs(dom)
    bad = console_errors(err)
    if bad:
        fail("%s: console messages:\n  %s" % (what, "\n  ".join(bad[:10])))
    if a.get("data-viewer") != "ready" or "data-viewer-errors" in a:
        fail("%s: viewer %r, errors %r" % (what, a.get("data-viewer"), a.get("data-viewer-errors")))
    if a.get("data-renderer") != "webgl" and not (allow_2d or "renderer=2d" in url):
        fail("%s: renderer %r (no WebGL; REPORT_ALLOW_2D=1 accepts the 2D fallback)" % (what, a.get("data-renderer")))
    if a.get("data-views") != str(3 * cases):
        fail("%s: %s views, expected %d" % (what, a.get("data-views"), 3 * cases))
    if a.get("data-blank-views") != "0":
        fail("%s: %s blank views" % (what, a.get("data-blank-views")))
    if a.get("data-interaction") != "orbit linked zoom reset toggle":
        fail("%s: drag, wheel, double-click and toggle gave %r" % (what, a.get("data-interaction")))
    if a.get("data-hscroll") != "no":
        fail("%s: the page scrolls sideways at %d px" % (what, WIDTH))
    print("ok  %-34s renderer %s, %s views drawn, script at %s ms, ready at %s ms (%.1f s with browser start)"
          % (what, a.get("data-renderer"), a.get("data-views"), a.get("data-script-ms"), a.get("data-ready-ms"), secs))
    return dom, a


def main():
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    browser, report = sys.argv[1], os.path.abspath(sys.argv[2])
    allow_2d = os.environ.get("REPORT_ALLOW_2D") == "1"
    page = os.path.join(report, "index.html")
    html = open(page, encoding="utf-8").read()
    cases = html.count('<section class="case"')
    if cases == 0:
        fail("no case in %s" % page)
    for needle in ('id="summary-table"', 'id="mesh-table"', "<th", "script type=\"application/json\" class=\"scene\""):
        if needle not in html:
            fail("the page lacks %s" % needle)
    url = "file://" + page
    print("%s: %d cases, %.0f kB" % (page, cases, len(html.encode()) / 1000))

    # 1. Plain load: no error, every view drawn (the page's own count), tables there.
    dom, _ = check_dom(browser, url + "#selftest", "load (WebGL)", allow_2d, cases)
    body = dom.split('id="mesh-table"', 1)[1].split("</table>", 1)[0]
    if body.count("<tr data-case=") != cases:
        fail("the mesh table has %d rows for %d cases" % (body.count("<tr data-case="), cases))

    # 2. Sorting: #sort=8-desc sorts by F1 (column 8), highest first; the cases follow.
    dom_sorted, _ = check_dom(browser, url + "#selftest&sort=8-desc", "sorted by F1", allow_2d, cases)
    table = dom_sorted.split('id="mesh-table"', 1)[1].split("</table>", 1)[0]
    f1 = []
    for tr in re.findall(r"<tr data-case=.*?</tr>", table):
        v = re.findall(r'<td[^>]*data-v="([^"]*)"', tr)[8]
        f1.append(float(v) if v else None)
    known = [x for x in f1 if x is not None]
    if known != sorted(known, reverse=True) or f1[: len(known)] != known:
        fail("F1 column not sorted: %r" % f1)
    table_order = re.findall(r'<tr data-case="([\w-]+)"', table)
    section_order = re.findall(r'<section class="case" id="([\w-]+)"', dom_sorted)
    if table_order != section_order:
        fail("cases not in the table's order: %r vs %r" % (table_order, section_order))
    print("ok  sorting: F1 %s, cases follow" % ", ".join("—" if x is None else "%.3f" % x for x in f1))

    # 3. Screenshots: every view canvas non-blank; the wireframe toggle changes the generated view.
    views = rects(dom)
    if len(views) != 3 * cases:
        fail("%d canvases with a place, expected %d" % (len(views), 3 * cases))
    # One screenshot holds the views down to MAX_SHOT px (a long page's later views are checked by
    # the page's own read-back above, data-blank-views).
    height = min(max(y + h for _, _, y, _, h in views) + 40, MAX_SHOT)
    views = [v for v in views if v[2] + v[4] <= height]
    shots, shot_dir = {}, tempfile.mkdtemp(prefix="tssr-report-shots-")
    for name, frag in (("default", "#selftest"), ("nowire", "#selftest&wire=0")):
        path = os.path.join(shot_dir, "%s.png" % name)
        _, err, _ = chromium(browser, url + frag, "--virtual-time-budget=10000", "--screenshot=" + path, height=height)
        if not os.path.exists(path):
            fail("no screenshot (%s): %s" % (name, err[-2000:]))
        shots[name] = png_rgb(path)
    w, h, rows = shots["default"]
    if w != WIDTH or h < height:
        fail("screenshot is %dx%d, expected %dx%d" % (w, h, WIDTH, height))
    inks = [ink(rows, r) for r in views]
    if min(inks) < 100:
        fail("blank view on the screenshot: %r" % list(zip([r[0] for r in views], inks)))
    gen = [r for r in views if r[0] == "gen"]
    changed = [differing(rows, shots["nowire"][2], r) for r in gen]
    if not any(c > 200 for c in changed):
        fail("the wireframe toggle changes no generated view: %r pixels" % changed)
    points = [differing(rows, shots["nowire"][2], r) for r in views if r[0] == "points"]
    if any(c > 0 for c in points):
        fail("the wireframe toggle changed the point views: %r" % points)
    print("ok  screenshots (%s): ink of the %d views shot %d..%d px; wireframe off changes %r px of the generated views"
          % (shot_dir, len(views), min(inks), max(inks), changed))

    # 4. The 2D-canvas fallback draws every view too.
    check_dom(browser, url + "#selftest&renderer=2d", "2D-canvas fallback", allow_2d, cases)

    # 5. An empty output still renders (a copy of the page whose first case generated nothing).
    m = re.search(r'(<script type="application/json" class="scene">)(.*?)(</script>)', html, re.S)
    scene = json.loads(m.group(2))
    scene["gen"] = {"nv": 0, "nf": 0, "p": "", "f": "", "iw": 2}
    empty = html[: m.start(2)] + json.dumps(scene) + html[m.end(2) :]
    empty_page = os.path.join(report, "index-empty-output.html")
    with open(empty_page, "w", encoding="utf-8") as f:
        f.write(empty)
    try:
        check_dom(browser, "file://" + empty_page + "#selftest", "an empty output", allow_2d, cases)
    finally:
        os.remove(empty_page)

    # 6. Load time without the self-test (views drawn in idle frames, visible first).
    dom_plain, err, secs = chromium(browser, url, "--virtual-time-budget=20000", "--dump-dom")
    a = root_attrs(dom_plain)
    if console_errors(err) or a.get("data-viewer") != "ready":
        fail("plain load: viewer %r, console %r" % (a.get("data-viewer"), console_errors(err)[:5]))
    print("ok  plain load: script at %s ms, every view drawn at %s ms (%.1f s with browser start)"
          % (a.get("data-script-ms"), a.get("data-ready-ms"), secs))
    shutil.rmtree(shot_dir, ignore_errors=True)
    print("PASS")


if __name__ == "__main__":
    main()

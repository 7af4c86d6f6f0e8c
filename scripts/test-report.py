#!/usr/bin/env python3
"""Checks a tssr report page (index.html) in a real headless Chromium: the page loads with no script
error, the tables are there and sort, every 3D view is non-blank on a screenshot, the wireframe switch
and the generated/ground-truth flip change the picture, without WebGL the PNG sheets show instead, an
empty output still renders, a page of 100 cases draws every view once scrolled to with one WebGL
context, and the page has no horizontal scrollbar at 1280 px. Prints the load times (the page's own
performance marks). Python standard library only (PNG decoding included).

usage: test-report.py CHROMIUM REPORT_DIR   (scripts/test-report.sh calls it)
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
MANY = 100
# Put before the page's scripts: counts the WebGL contexts the page asks for.
COUNT_CONTEXTS = (
    "<script>(function () { var n = 0, get = HTMLCanvasElement.prototype.getContext;"
    " HTMLCanvasElement.prototype.getContext = function (type) {"
    " if (/webgl/.test(type)) document.documentElement.setAttribute('data-webgl-contexts', String(++n));"
    " return get.apply(this, arguments); }; })();</script>"
)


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


def rects(dom, tag="canvas", kind=r'data-item="(\w+)"'):
    """Each view canvas (or other tag): (item, x, y, w, h) from its data-rect, if it has a size."""
    out = []
    for t in re.findall(r"<%s[^>]*>" % tag, dom):
        item = re.search(kind, t)
        rect = re.search(r'data-rect="([\d.,-]+)"', t)
        if item and rect:
            r = (item.group(1), *[int(float(v)) for v in rect.group(1).split(",")])
            if r[3] > 0 and r[4] > 0:
                out.append(r)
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


def timings(a):
    """The page's load times (ms from the start of navigation)."""
    t = tuple(a.get("data-%s-ms" % k, "—") for k in ("script", "first-view", "ready"))
    return "script at %s ms, first view at %s ms, views in sight at %s ms" % t


def check_dom(browser, url, what, cases, interaction):
    """A #selftest load: no error, every view drawn once scrolled to and non-blank, the interaction
    check as expected (all of that only with WebGL: with webgl=0 the PNG fallback instead)."""
    dom, err, secs = chromium(browser, url, "--virtual-time-budget=10000", "--dump-dom")
    a = root_attrs(dom)
    bad = console_errors(err)
    if bad:
        fail("%s: console messages:\n  %s" % (what, "\n  ".join(bad[:10])))
    if a.get("data-viewer") != "ready" or "data-viewer-errors" in a:
        fail("%s: viewer %r, errors %r" % (what, a.get("data-viewer"), a.get("data-viewer-errors")))
    webgl = "webgl=0" not in url
    if a.get("data-renderer") != ("webgl" if webgl else "none"):
        fail("%s: renderer %r (does this Chromium have WebGL 2?)" % (what, a.get("data-renderer")))
    if a.get("data-views") != str(3 * cases):
        fail("%s: %s views, expected %d" % (what, a.get("data-views"), 3 * cases))
    if a.get("data-hscroll") != "no":
        fail("%s: the page scrolls sideways at %d px" % (what, WIDTH))
    if webgl:
        if a.get("data-unreached") != "0":
            fail("%s: %s cases not drawn once scrolled to" % (what, a.get("data-unreached")))
        if a.get("data-blank-views") != "0":
            fail("%s: %s blank views" % (what, a.get("data-blank-views")))
        if a.get("data-interaction") != interaction:
            fail("%s: drag, wheel, double-click, toggle and flip gave %r, expected %r"
                 % (what, a.get("data-interaction"), interaction))
    elif "no-webgl" not in a.get("class", "").split():
        fail("%s: no WebGL but the page does not say so (class %r)" % (what, a.get("class")))
    print("ok  %-34s renderer %s (three.js r%s), %s views, %s (%.1f s with browser start)"
          % (what, a.get("data-renderer"), a.get("data-three", "—"), a.get("data-views"), timings(a), secs))
    return dom, a


def shoot(browser, url, height, path):
    _, err, _ = chromium(browser, url, "--virtual-time-budget=10000", "--screenshot=" + path, height=height)
    if not os.path.exists(path):
        fail("no screenshot (%s): %s" % (url, err[-2000:]))
    return png_rgb(path)


def variant(report, name, html):
    """A copy of the page beside it (its PNGs resolve); returns its file:// URL."""
    path = os.path.join(report, name)
    with open(path, "w", encoding="utf-8") as f:
        f.write(html)
    return "file://" + path


def many_cases(html, n):
    """The page with its case sections repeated to n cases (ids renumbered), counting WebGL contexts."""
    sections = re.findall(r'<section class="case" id="case-\d+">.*?</section>\n', html, re.S)
    start, end = html.index(sections[0]), html.index(sections[-1]) + len(sections[-1])
    cases = [re.sub(r'(id="|href="#)case-\d+"', r'\g<1>case-%d"' % k, sections[k % len(sections)]) for k in range(n)]
    page = html[:start] + "".join(cases) + html[end:]
    return page.replace("<head>", "<head>\n" + COUNT_CONTEXTS, 1)


def main():
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    browser, report = sys.argv[1], os.path.abspath(sys.argv[2])
    page = os.path.join(report, "index.html")
    html = open(page, encoding="utf-8").read()
    cases = html.count('<section class="case"')
    if cases == 0:
        fail("no case in %s" % page)
    for needle in ('id="summary-table"', 'id="mesh-table"', "<th", "script type=\"application/json\" class=\"scene\""):
        if needle not in html:
            fail("the page lacks %s" % needle)
    url = "file://" + page
    # The interaction check's case flips to its ground truth where the page has ⇄ buttons.
    interaction = "orbit linked zoom reset toggle" + (" flip" if 'class="flip"' in html else "")
    print("%s: %d cases, %.0f kB" % (page, cases, len(html.encode()) / 1000))

    # 1. Self-test load: no error, every view drawn once scrolled to (the page's own count), tables there.
    dom, _ = check_dom(browser, url + "#selftest", "load (WebGL)", cases, interaction)
    body = dom.split('id="mesh-table"', 1)[1].split("</table>", 1)[0]
    if body.count("<tr data-case=") != cases:
        fail("the mesh table has %d rows for %d cases" % (body.count("<tr data-case="), cases))

    # 2. Sorting: #sort=8-desc sorts by F1 (column 8), highest first; the cases follow.
    dom_sorted, _ = check_dom(browser, url + "#selftest&sort=8-desc", "sorted by F1", cases, interaction)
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

    # 3. Screenshots: every view canvas non-blank; the wireframe switch changes the generated views
    # and not the points.
    views = rects(dom)
    if len(views) != 3 * cases:
        fail("%d canvases with a place, expected %d" % (len(views), 3 * cases))
    # One screenshot holds the views down to MAX_SHOT px (a long page's later views are checked by
    # the page's own read-back above, data-blank-views).
    height = min(max(y + h for _, _, y, _, h in views) + 40, MAX_SHOT)
    views = [v for v in views if v[2] + v[4] <= height]
    shot_dir = tempfile.mkdtemp(prefix="tssr-report-shots-")
    shots = {name: shoot(browser, url + frag, height, os.path.join(shot_dir, name + ".png"))
             for name, frag in (("default", "#selftest"), ("nowire", "#selftest&wire=0"))}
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

    # 4. Without WebGL the PNG sheets show instead of the views (where the report has them).
    dom_none, _ = check_dom(browser, url + "#selftest&webgl=0", "no WebGL: the PNG sheets", cases, interaction)
    if rects(dom_none):
        fail("no WebGL, yet the views are shown")
    sheets = rects(dom_none, "img", r'class="(sheet)"')
    if 'class="sheet"' in html:
        if len(sheets) != cases:
            fail("no WebGL: %d PNG sheets shown for %d cases" % (len(sheets), cases))
        sheet_height = min(max(y + h for _, _, y, _, h in sheets) + 40, MAX_SHOT)
        rows_none = shoot(browser, url + "#selftest&webgl=0", sheet_height, os.path.join(shot_dir, "none.png"))[2]
        sheet_inks = [ink(rows_none, r) for r in sheets if r[2] + r[4] <= sheet_height]
        if not sheet_inks or min(sheet_inks) < 1000:
            fail("no WebGL: a blank PNG sheet on the screenshot: %r" % sheet_inks)
        print("ok  no WebGL: %d PNG sheets shown, ink %d..%d px" % (len(sheets), min(sheet_inks), max(sheet_inks)))

    variants = []
    try:
        # 5. An empty output still renders (a copy of the page whose first case generated nothing).
        m = re.search(r'(<script type="application/json" class="scene">)(.*?)(</script>)', html, re.S)
        scene = json.loads(m.group(2))
        scene["gen"] = {"nv": 0, "nf": 0, "p": "", "f": "", "iw": 2}
        variants.append(variant(report, "index-empty-output.html", html[: m.start(2)] + json.dumps(scene) + html[m.end(2) :]))
        check_dom(browser, variants[-1] + "#selftest", "an empty output", cases, interaction)

        # 6. Many cases: every view drawn once scrolled to, with one WebGL context for the page; a
        # plain load draws only the cases in (or near) sight.
        variants.append(variant(report, "index-many.html", many_cases(html, MANY)))
        _, a = check_dom(browser, variants[-1] + "#selftest", "%d cases" % MANY, MANY, interaction)
        if a.get("data-webgl-contexts") != "1":
            fail("%d cases: %s WebGL contexts" % (MANY, a.get("data-webgl-contexts")))
        dom_many, err, secs = chromium(browser, variants[-1], "--virtual-time-budget=20000", "--dump-dom")
        a = root_attrs(dom_many)
        if console_errors(err) or a.get("data-viewer") != "ready":
            fail("%d cases, plain load: viewer %r, console %r" % (MANY, a.get("data-viewer"), console_errors(err)[:5]))
        if int(a.get("data-drawn-cases", "0")) >= MANY:
            fail("%d cases, plain load: all drawn, expected only those in sight" % MANY)
        print("ok  %d cases, plain load: one WebGL context, %s cases drawn, %s" % (MANY, a.get("data-drawn-cases"), timings(a)))
    finally:
        for v in variants:
            os.remove(v[len("file://"):])

    # 7. Load time without the self-test (the cases in sight drawn in the first frames).
    dom_plain, err, secs = chromium(browser, url, "--virtual-time-budget=20000", "--dump-dom")
    a = root_attrs(dom_plain)
    if console_errors(err) or a.get("data-viewer") != "ready":
        fail("plain load: viewer %r, console %r" % (a.get("data-viewer"), console_errors(err)[:5]))
    print("ok  plain load: %s cases drawn, %s (%.1f s with browser start)" % (a.get("data-drawn-cases"), timings(a), secs))
    shutil.rmtree(shot_dir, ignore_errors=True)
    print("PASS")


if __name__ == "__main__":
    main()

// The 3D views of the tssr report, drawn with three.js (report/vendor/three/: the page's script before
// this one defines the global THREE). For every `section.case`, its scene (a `script.scene` JSON
// block, the format in report/scene.rs) in three canvases (input points | generated | ground truth)
// that share one camera and one OrbitControls: drag to orbit, right- or Shift-drag to pan, the wheel
// zooms once a view was clicked (or with Ctrl held, a trackpad's pinch), double-click resets. The
// generated view's ⇄ button shows the ground truth in its place and back (a blink comparison).
//
// Drawn as the PNG sheets are (crates/mesh/src/render/raster.rs): flat Lambert shading under the same
// lights (turning with the camera) and colours, faces seen from their back in red (a second mesh,
// BackSide), the wireframe of the visible faces (line segments over faces pushed back by a polygon
// offset, so hidden lines are hidden), edges of more than two faces (non-manifold) in orange, edges
// of one face (open) in violet.
//
// One WebGL context for the page (browsers allow about 16; 100 cases have 300 views): one
// WebGLRenderer draws each view in turn into its own offscreen canvas, copied into the view's 2D
// canvas. A case is drawn when it comes within a screen of the viewport (and again after a change),
// the visible ones first, in frames of at most ~25 ms; a case never scrolled to costs nothing (its
// JSON is not even parsed). Without WebGL2, or when its context is lost, the page shows the PNG
// sheets instead (`html.no-webgl`, page.css).
//
// The URL's hash sets the switches (`#wire=0&back=0&marks=0&open=0&png=1`) and `webgl=0` acts as if
// there were no WebGL. `#selftest` scrolls to every case, draws it, and writes what it saw into the
// DOM for scripts/test-report.py: `data-viewer`, `data-renderer`, `data-views`, `data-unreached`,
// `data-blank-views`, `data-hscroll`, `data-interaction`, each canvas's `data-ink` and `data-rect`,
// each PNG sheet's `data-rect`. Always: `data-drawn-cases`, and `data-script-ms`,
// `data-first-view-ms`, `data-ready-ms` (from the start of navigation: this script starts, the first
// case's views are drawn, every view near the viewport is drawn, the first time there is one), also
// performance marks `tssr-viewer-start`, `tssr-first-view`, `tssr-views-ready`.
(function () {
  'use strict';
  var root = document.documentElement;
  // Once: a performance mark and the time as a root attribute.
  function stamp(mark, attr) {
    if (root.hasAttribute(attr)) return;
    performance.mark(mark);
    root.setAttribute(attr, String(Math.round(performance.now())));
  }
  stamp('tssr-viewer-start', 'data-script-ms');
  var errors = [];
  function note(msg) {
    errors.push(String(msg));
    root.setAttribute('data-viewer-errors', errors.join(' | '));
  }
  window.addEventListener('error', function (e) { note(e.message || 'script error'); });

  var hash = {};
  location.hash.replace(/^#/, '').split('&').forEach(function (kv) {
    if (!kv) return;
    var i = kv.indexOf('=');
    hash[decodeURIComponent(i < 0 ? kv : kv.slice(0, i))] = i < 0 ? '' : decodeURIComponent(kv.slice(i + 1));
  });
  var selftest = 'selftest' in hash;
  var opts = { wire: hash.wire !== '0', back: hash.back !== '0', marks: hash.marks !== '0', open: hash.open !== '0', png: hash.png === '1' };

  // Colours (sRGB) and lights as the PNG renderer's: ambient, a sky part for faces turned to the
  // camera's up, key and fill (directions in the camera's frame: x right, y up, z towards the viewer).
  var BG = [238, 238, 236], FRONT = [176, 192, 214], BACK = [222, 84, 72], LINE = [30, 34, 44];
  var POINT = [40, 138, 180], POINT_FAR = [160, 200, 214], MARK = [245, 160, 30], OPEN = [130, 70, 220], TEXT = [90, 96, 110];
  var AMBIENT = 0.12, SKY = 0.08;
  var LIGHTS = [{ dir: [-0.7, 0.8, 0.6], strength: 0.85 }, { dir: [0.8, -0.15, 0.45], strength: 0.22 }];
  var HALF_FOV = 20, FRAME_FILL = 0.9, SIDE = 280, WIRE_OPACITY = 0.8;
  function css(c) { return 'rgb(' + c[0] + ',' + c[1] + ',' + c[2] + ')'; }
  // A colour in three's linear working space.
  function colour(c) { return new THREE.Color().setRGB(c[0] / 255, c[1] / 255, c[2] / 255, THREE.SRGBColorSpace); }
  // The PNG renderer's light on a unit normal in the camera's frame (three.js's Lambert computes the
  // same for the meshes: every light strength is given to it × π, its Lambert term being albedo / π).
  var lightDirs = LIGHTS.map(function (l) { return new THREE.Vector3().fromArray(l.dir).normalize(); });
  function light(n) {
    return LIGHTS.reduce(function (sum, l, i) { return sum + l.strength * Math.max(n.dot(lightDirs[i]), 0); },
      AMBIENT + SKY * (0.5 + 0.5 * n.y));
  }

  // --- Scene data -------------------------------------------------------------------------------
  function bytes(b64) {
    var s = atob(b64), a = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
    return a;
  }
  function coords(b64, scene) {
    var b = bytes(b64), n = b.length >> 1, out = new Float32Array(n);
    for (var i = 0; i < n; i++) {
      var k = i % 3;
      out[i] = scene.lo[k] + ((b[2 * i] | (b[2 * i + 1] << 8)) / 65535) * scene.ext[k];
    }
    return out;
  }
  function indices(b64, width, nv) {
    var b = bytes(b64), n = b.length / width, out = new Uint32Array(n);
    for (var i = 0; i < n; i++) {
      var j = width * i;
      var x = width === 2 ? b[j] | (b[j + 1] << 8) : (b[j] | (b[j + 1] << 8) | (b[j + 2] << 16)) + b[j + 3] * 16777216;
      out[i] = x < nv ? x : 0;
    }
    return out;
  }
  function signed(b64) {
    var b = bytes(b64), out = new Float32Array(b.length);
    for (var i = 0; i < b.length; i++) out[i] = (b[i] > 127 ? b[i] - 256 : b[i]) / 127;
    return out;
  }
  // The edges of the faces `f` as vertex pairs: every one (the wireframe), those of more than two
  // faces (non-manifold) and those of one face (open). (The key a·nv + b is exact below 2^26 vertices.)
  function edges(f, nv) {
    var faces = new Map();
    for (var i = 0; i < f.length; i += 3) {
      for (var k = 0; k < 3; k++) {
        var a = f[i + k], b = f[i + (k + 1) % 3];
        if (a === b) continue;
        var key = a < b ? a * nv + b : b * nv + a;
        faces.set(key, (faces.get(key) || 0) + 1);
      }
    }
    var out = { all: [], multi: [], open: [] };
    faces.forEach(function (n, key) {
      var a = Math.floor(key / nv), b = key % nv;
      out.all.push(a, b);
      if (n > 2) out.multi.push(a, b);
      else if (n === 1) out.open.push(a, b);
    });
    return out;
  }

  // --- three.js ---------------------------------------------------------------------------------
  // The renderer and what every view shares, or null without WebGL2 (three.js needs it).
  var three = null;
  function startThree() {
    if (typeof THREE === 'undefined') throw new Error('three.js did not load');
    var canvas = document.createElement('canvas');
    // The context is asked for here rather than by three.js, which logs an error where there is none.
    var context = hash.webgl === '0' ? null : canvas.getContext('webgl2', { antialias: true, alpha: false, preserveDrawingBuffer: true });
    if (!context) return null;
    canvas.addEventListener('webglcontextlost', function () {
      note('WebGL context lost');
      fallback();
    });
    var renderer = new THREE.WebGLRenderer({ canvas: canvas, context: context });
    renderer.setClearColor(colour(BG));
    // The lights turn with the camera: children of a rig given the camera's rotation before a draw.
    var rig = new THREE.Object3D();
    var sky = new THREE.HemisphereLight(0xffffff, 0x000000, Math.PI * SKY);
    sky.position.set(0, 1, 0);
    rig.add(new THREE.AmbientLight(0xffffff, Math.PI * AMBIENT), sky);
    LIGHTS.forEach(function (l) {
      var d = new THREE.DirectionalLight(0xffffff, Math.PI * l.strength);
      d.position.fromArray(l.dir);
      rig.add(d, d.target);
    });
    var scene = new THREE.Scene();
    scene.add(rig);
    // Faces are pushed back (the back ones further: where a face and its flipped copy coincide, the
    // front one shows) so that the lines over them win the depth test.
    function faces(c, side, offset) {
      return new THREE.MeshLambertMaterial({ color: colour(c), side: side, flatShading: true, polygonOffset: true, polygonOffsetFactor: offset, polygonOffsetUnits: offset });
    }
    // The lines are drawn after the faces, the marked edges over the wireframe (renderOrder).
    function lines(c, opacity) { return new THREE.LineBasicMaterial({ color: colour(c), transparent: true, opacity: opacity }); }
    var materials = {
      front: faces(FRONT, THREE.FrontSide, 1),
      back: faces(BACK, THREE.BackSide, 2), // FRONT when the back faces are not marked (applyOpts)
      wire: lines(LINE, WIRE_OPACITY),
      multi: lines(MARK, 1),
      open: lines(OPEN, 1),
      points: new THREE.PointsMaterial({ vertexColors: true, sizeAttenuation: false, map: disc(), alphaTest: 0.5 })
    };
    return { renderer: renderer, scene: scene, rig: rig, materials: materials, side: 0 };
  }
  // Round points: a white disc the points' colours multiply.
  function disc() {
    var c = document.createElement('canvas'), g = c.getContext('2d');
    c.width = c.height = 64;
    g.fillStyle = '#fff';
    g.beginPath();
    g.arc(32, 32, 31, 0, 2 * Math.PI);
    g.fill();
    return new THREE.CanvasTexture(c);
  }
  function applyOpts() {
    if (!three) return;
    var m = three.materials;
    m.back.color.copy(colour(opts.back ? BACK : FRONT));
    m.wire.visible = opts.wire;
    m.multi.visible = opts.marks;
    m.open.visible = opts.open;
  }

  // The item a view shows, made on its first draw: {object, prepare} or {empty: 'text'}.
  function item(c, which) {
    if (!c.items[which]) {
      var s = c.scene, m = s[which];
      if (which === 'points') c.items[which] = s.points && s.points.n > 0 ? pointsItem(s) : { empty: 'no points' };
      else if (!m) c.items[which] = { empty: which === 'gt' ? 'no ground truth' : 'no output' };
      else if (!m.nf) c.items[which] = { empty: which === 'gen' ? 'empty output' : 'empty mesh' };
      else c.items[which] = meshItem(s, m);
    }
    return c.items[which];
  }
  function meshItem(s, m) {
    var M = three.materials, position = new THREE.BufferAttribute(coords(m.p, s), 3), f = indices(m.f, m.iw, m.nv);
    var geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', position);
    geometry.setIndex(new THREE.BufferAttribute(f, 1));
    var group = new THREE.Group(), e = edges(f, m.nv);
    group.add(new THREE.Mesh(geometry, M.front), new THREE.Mesh(geometry, M.back));
    [[e.all, M.wire, 1], [e.multi, M.multi, 2], [e.open, M.open, 2]].forEach(function (x) {
      if (!x[0].length) return;
      var g = new THREE.BufferGeometry();
      g.setAttribute('position', position);
      g.setIndex(x[0]);
      var segments = new THREE.LineSegments(g, x[1]);
      segments.renderOrder = x[2];
      group.add(segments);
    });
    return { object: group };
  }
  // Points take their colours from the view, as in the PNG sheets: lit by their normals (faded
  // towards the background when seen from behind), or without normals lighter with depth.
  function pointsItem(s) {
    var p = s.points, n = p.n, pos = coords(p.p, s), nrm = p.nrm ? signed(p.nrm) : null;
    var geometry = new THREE.BufferGeometry(), col = new THREE.BufferAttribute(new Float32Array(3 * n), 3);
    geometry.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    geometry.setAttribute('color', col);
    var base = colour(POINT), far = colour(POINT_FAR), bg = colour(BG);
    var v = new THREE.Vector3(), w = new THREE.Vector3(), rgb = new THREE.Color();
    return {
      object: new THREE.Points(geometry, three.materials.points),
      prepare: function (c, side) {
        var view = c.camera.matrixWorldInverse, r = s.r, d = c.camera.position.distanceTo(c.centre);
        var near = Math.max(d - r, 0), span = Math.max(2 * r, 1e-12);
        for (var i = 0; i < n; i++) {
          v.fromArray(pos, 3 * i).applyMatrix4(view);
          if (nrm && (nrm[3 * i] || nrm[3 * i + 1] || nrm[3 * i + 2])) {
            w.fromArray(nrm, 3 * i).transformDirection(view);
            if (w.dot(v) < 0) rgb.copy(base).multiplyScalar(light(w));
            else rgb.copy(base).multiplyScalar(light(w.negate())).lerp(bg, 0.7);
          } else {
            rgb.copy(base).lerp(far, Math.min(Math.max((-v.z - near) / span, 0), 1));
          }
          col.setXYZ(i, rgb.r, rgb.g, rgb.b);
        }
        col.needsUpdate = true;
        three.materials.points.size = 2 * Math.min(Math.max(0.3 * side / Math.sqrt(n), 0.9), 4) * Math.max(side / 512, 1);
      }
    };
  }

  // --- Cases ------------------------------------------------------------------------------------
  var cases = [];
  // A case's scene, camera and controls, made on its first draw.
  function start(c) {
    if (c.camera) return;
    var s = c.scene = JSON.parse(c.block.textContent), el = c.viewsEl;
    var centre = c.centre = new THREE.Vector3().fromArray(s.c);
    var camera = c.camera = new THREE.PerspectiveCamera(2 * HALF_FOV, 1, 0.01, 1);
    camera.up.set(0, 0, 1);
    // The PNG sheets' view: azimuth −45°, elevation 25°, the scene's sphere filling 90% of the half view.
    var t = FRAME_FILL * Math.tan(HALF_FOV * Math.PI / 180), d = s.r * Math.sqrt(1 + 1 / (t * t));
    var azimuth = -45 * Math.PI / 180, elevation = 25 * Math.PI / 180;
    camera.position.set(Math.cos(elevation) * Math.cos(azimuth), Math.cos(elevation) * Math.sin(azimuth), Math.sin(elevation))
      .multiplyScalar(d).add(centre);
    // The wheel zooms once the views were clicked (until the pointer leaves them) or with Ctrl (also
    // a trackpad's pinch); otherwise it scrolls the page, so a long page scrolls over its views. A
    // touch's pinch always zooms. These listeners come before the controls' own, so they run first.
    var armed = false, controls;
    el.addEventListener('pointerdown', function (e) {
      armed = true;
      controls.enableZoom = true;
      e.preventDefault(); // no text selection while dragging
    });
    el.addEventListener('pointerleave', function () { armed = false; });
    el.addEventListener('wheel', function (e) { controls.enableZoom = armed || e.ctrlKey; }, { passive: true });
    el.addEventListener('dblclick', function () { controls.reset(); });
    controls = c.controls = new THREE.OrbitControls(camera, el);
    controls.target.copy(centre);
    controls.minDistance = 0.15 * d;
    controls.maxDistance = 6 * d;
    controls.update();
    controls.saveState();
    controls.addEventListener('change', function () { redraw(c); });
  }
  // Near and far planes around the scene's sphere (a visible point lies within 28° of the view's
  // axis, so deeper than 0.85 of its distance), and the lights turned with the camera.
  function frame(c) {
    var camera = c.camera, r = c.scene.r, d = camera.position.distanceTo(c.centre);
    camera.near = Math.max(0.85 * (d - r), 0.01 * r);
    camera.far = d + 1.5 * r;
    camera.updateProjectionMatrix();
    camera.updateMatrixWorld();
    three.rig.quaternion.copy(camera.quaternion);
  }
  function drawView(c, view) {
    var canvas = view.canvas, side = Math.round(SIDE * (window.devicePixelRatio || 1)), g = view.ctx;
    if (canvas.width !== side || canvas.height !== side) { canvas.width = side; canvas.height = side; }
    var it = item(c, view.which === 'gen' && c.flipped ? 'gt' : view.which);
    if (it.empty) {
      g.fillStyle = css(BG);
      g.fillRect(0, 0, side, side);
      g.fillStyle = css(it.empty === 'empty output' ? BACK : TEXT);
      g.font = Math.round(15 * side / SIDE) + 'px sans-serif';
      g.textAlign = 'center';
      g.textBaseline = 'middle';
      g.fillText(it.empty, side / 2, side / 2);
      return;
    }
    if (three.side !== side) {
      three.renderer.setSize(side, side, false);
      three.side = side;
    }
    frame(c);
    if (it.prepare) it.prepare(c, side);
    three.scene.add(it.object);
    three.renderer.render(three.scene, c.camera);
    three.scene.remove(it.object);
    g.drawImage(three.renderer.domElement, 0, 0);
  }
  function drawCase(c) {
    start(c);
    c.stale = false;
    c.drawn = true;
    c.views.forEach(function (view) { drawView(c, view); });
  }
  function safeDraw(c) {
    try {
      drawCase(c);
      stamp('tssr-first-view', 'data-first-view-ms');
    } catch (e) {
      note(c.section.id + ': ' + e.message);
      c.stale = false; // not again
    }
  }

  // No WebGL, or it went: the PNG sheets instead of the views.
  function fallback() {
    three = null;
    root.classList.add('no-webgl');
    root.setAttribute('data-renderer', 'none');
  }

  // --- Drawing in frames ------------------------------------------------------------------------
  var queued = false;
  function place(c) {
    var r = c.section.getBoundingClientRect(), h = window.innerHeight;
    return r.bottom > 0 && r.top < h ? 2 : r.bottom > -h && r.top < 2 * h ? 1 : 0; // visible, near, far
  }
  // Draw the stale cases near the viewport, visible ones first, for at most `budget` ms (0: all).
  function flush(budget) {
    queued = false;
    var start = performance.now();
    var todo = three ? cases.filter(function (c) { return c.stale && place(c) > 0; }) : [];
    todo.sort(function (a, b) { return place(b) - place(a); });
    for (var i = 0; i < todo.length && three; i++) {
      if (budget && i > 0 && performance.now() - start > budget) { schedule(); return; }
      safeDraw(todo[i]);
    }
    if (todo.length) stamp('tssr-views-ready', 'data-ready-ms');
    root.setAttribute('data-drawn-cases', String(cases.filter(function (c) { return c.drawn; }).length));
    root.setAttribute('data-viewer', errors.length ? 'error' : 'ready');
  }
  // The next frame, or a timer where frames do not come (a hidden tab, some headless runs).
  function schedule() {
    if (queued) return;
    queued = true;
    var once = function () { if (queued) flush(25); };
    requestAnimationFrame(once);
    setTimeout(once, 100);
  }
  function redraw(c) {
    c.stale = true;
    schedule();
  }
  function redrawAll() {
    cases.forEach(function (c) { c.stale = true; });
    schedule();
  }

  // The generated view's button: the ground truth in its place (caption and label too), and back.
  function flipper(c, button) {
    var gen = button.closest('figure'), gt = c.viewsEl.querySelector('canvas[data-item="gt"]');
    var what = gen.querySelector('.what'), canvas = gen.querySelector('canvas');
    if (!what || !gt) return;
    var texts = [[what.textContent, canvas.getAttribute('aria-label')],
      [gt.parentNode.querySelector('figcaption').textContent, gt.getAttribute('aria-label')]];
    // Not a drag of the views, nor their double-click.
    ['pointerdown', 'dblclick'].forEach(function (type) {
      button.addEventListener(type, function (e) { e.stopPropagation(); });
    });
    button.addEventListener('click', function () {
      c.flipped = !c.flipped;
      var t = texts[c.flipped ? 1 : 0];
      what.textContent = t[0];
      canvas.setAttribute('aria-label', t[1]);
      button.setAttribute('aria-pressed', String(c.flipped));
      button.textContent = c.flipped ? '⇄ generated' : '⇄ ground truth';
      redraw(c);
    });
  }

  function setup() {
    document.querySelectorAll('section.case').forEach(function (section) {
      var block = section.querySelector('script.scene'), views = section.querySelector('.views');
      if (!block || !views) return;
      var c = { section: section, block: block, viewsEl: views, items: {}, views: [], stale: true, drawn: false, flipped: false };
      views.querySelectorAll('canvas[data-item]').forEach(function (canvas) {
        // The self-test reads the pixels back many times; say so (Chromium warns otherwise).
        var g = canvas.getContext('2d', selftest ? { willReadFrequently: true } : undefined);
        if (g) c.views.push({ canvas: canvas, ctx: g, which: canvas.getAttribute('data-item') });
      });
      var button = views.querySelector('button.flip');
      if (button) flipper(c, button);
      cases.push(c);
    });
    root.setAttribute('data-views', String(cases.reduce(function (n, c) { return n + c.views.length; }, 0)));

    [['wire', 'opt-wire'], ['back', 'opt-back'], ['marks', 'opt-marks'], ['open', 'opt-open'], ['png', 'opt-png']].forEach(function (x) {
      var box = document.getElementById(x[1]);
      if (!box) return;
      box.checked = opts[x[0]];
      box.addEventListener('change', function () {
        opts[x[0]] = box.checked;
        if (x[0] === 'png') root.classList.toggle('show-png', box.checked);
        else {
          applyOpts();
          redrawAll();
        }
      });
    });
    root.classList.toggle('show-png', opts.png);
    window.addEventListener('scroll', schedule, { passive: true });
    window.addEventListener('resize', redrawAll);
  }

  // --- Self-test --------------------------------------------------------------------------------
  // Where an element is on the page, for the screenshot checks.
  function rect(el) {
    var r = el.getBoundingClientRect();
    el.setAttribute('data-rect', [r.left + window.scrollX, r.top + window.scrollY, r.width, r.height].map(Math.round).join(','));
  }
  // What the self-test reads: ink (pixels off the background) and place of every view, the place of
  // every PNG sheet, whether the page scrolls sideways.
  function report() {
    var blank = 0;
    cases.forEach(function (c) {
      c.views.forEach(function (view) {
        var cv = view.canvas;
        rect(cv);
        if (!three) return;
        var d = view.ctx.getImageData(0, 0, cv.width, cv.height).data, ink = 0;
        for (var i = 0; i < d.length; i += 4) {
          if (Math.abs(d[i] - BG[0]) + Math.abs(d[i + 1] - BG[1]) + Math.abs(d[i + 2] - BG[2]) > 24) ink++;
        }
        cv.setAttribute('data-ink', String(ink));
        if (ink < 20) blank++;
      });
    });
    document.querySelectorAll('img.sheet').forEach(rect);
    root.setAttribute('data-blank-views', String(blank));
    root.setAttribute('data-hscroll', root.scrollWidth > root.clientWidth ? 'yes' : 'no');
  }

  // The self-test's interaction check on the first case with an output: synthetic drag, wheel,
  // double-click, the wireframe switch and the ⇄ button, each must change (or restore) the pixels.
  function interaction() {
    var c = cases.filter(function (x) { return x.drawn && !item(x, 'gen').empty && x.views.length === 3; })[0];
    if (!c) return 'no case';
    function view(which) { return c.views.filter(function (v) { return v.which === which; })[0]; }
    function pixels(v) { return Array.prototype.slice.call(v.ctx.getImageData(0, 0, v.canvas.width, v.canvas.height).data); }
    // Pixels that differ clearly: "the same" allows a little anti-aliasing noise, "changed" asks for more.
    function differing(a, b) {
      var n = 0;
      for (var i = 0; i < a.length; i += 4) {
        if (Math.abs(a[i] - b[i]) + Math.abs(a[i + 1] - b[i + 1]) + Math.abs(a[i + 2] - b[i + 2]) > 48) n++;
      }
      return n;
    }
    function same(a, b) { return differing(a, b) < 20; }
    function changed(a, b) { return differing(a, b) > 50; }
    var gen = view('gen'), pts = view('points'), cv = gen.canvas, r = cv.getBoundingClientRect(), el = c.viewsEl;
    var x = r.left + r.width / 2, y = r.top + r.height / 2, out = [];
    function at(type, dx, dy) {
      return new PointerEvent(type, { bubbles: true, cancelable: true, clientX: x + dx, clientY: y + dy, pointerId: 1, pointerType: 'mouse', isPrimary: true, buttons: 1 });
    }
    var before = pixels(gen), beforePts = pixels(pts);
    // A synthetic pointer cannot be captured (OrbitControls asks to): no capture while it runs.
    el.setPointerCapture = el.releasePointerCapture = function () {};
    try {
      cv.dispatchEvent(at('pointerdown', 0, 0));
      cv.dispatchEvent(at('pointermove', 40, 12));
      cv.dispatchEvent(at('pointerup', 40, 12));
    } finally {
      delete el.setPointerCapture;
      delete el.releasePointerCapture;
    }
    drawCase(c);
    var orbited = pixels(gen);
    out.push(changed(before, orbited) ? 'orbit' : 'no-orbit', changed(beforePts, pixels(pts)) ? 'linked' : 'unlinked');
    cv.dispatchEvent(new WheelEvent('wheel', { bubbles: true, cancelable: true, clientX: x, clientY: y, deltaY: -300 }));
    drawCase(c);
    out.push(changed(orbited, pixels(gen)) ? 'zoom' : 'no-zoom');
    cv.dispatchEvent(new MouseEvent('dblclick', { bubbles: true, clientX: x, clientY: y }));
    drawCase(c);
    out.push(same(before, pixels(gen)) ? 'reset' : 'no-reset');
    var box = document.getElementById('opt-wire');
    if (box) {
      box.checked = !box.checked;
      box.dispatchEvent(new Event('change'));
      drawCase(c);
      out.push(changed(before, pixels(gen)) ? 'toggle' : 'no-toggle');
      box.checked = !box.checked;
      box.dispatchEvent(new Event('change'));
      drawCase(c);
    }
    var flip = el.querySelector('button.flip');
    if (flip) {
      flip.click();
      drawCase(c);
      var flipped = changed(before, pixels(gen));
      flip.click();
      drawCase(c);
      out.push(flipped && same(before, pixels(gen)) ? 'flip' : 'no-flip');
    }
    return out.join(' ');
  }

  // Scroll to every case as a reader would: each must be drawn once it is near the viewport.
  function runSelftest() {
    var unreached = 0;
    cases.forEach(function (c) {
      c.section.scrollIntoView();
      flush(0);
      if (three && !c.drawn) unreached++;
    });
    window.scrollTo(0, 0);
    flush(0);
    root.setAttribute('data-unreached', String(unreached));
    report();
    if (three) root.setAttribute('data-interaction', interaction());
  }

  try {
    three = startThree();
    if (three) {
      root.setAttribute('data-renderer', 'webgl');
      root.setAttribute('data-three', THREE.REVISION);
      applyOpts();
    } else {
      fallback();
    }
    setup();
    if (selftest) runSelftest();
    else schedule();
  } catch (e) {
    note(e.message);
    fallback();
    root.setAttribute('data-viewer', 'error');
  }
})();

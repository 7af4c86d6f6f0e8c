// The 3D views of the tssr report: for every `section.case`, its scene (a `script.scene` JSON block,
// the format in report/scene.rs) drawn in three canvases (input points | generated | ground truth)
// that share one orbit camera: drag to orbit, wheel to zoom, double-click to reset. Flat shading like
// the PNG sheets (key + fill light, faces seen from the back in red), the wireframe of the visible
// faces, edges of more than two faces (non-manifold) in orange and edges of one face (open) in violet.
//
// One WebGL context draws every view in turn into an offscreen canvas that is copied into the view's
// 2D canvas (a page of 100 cases would need 300 contexts; browsers allow about 16). Without WebGL a
// renderer in plain script takes over (a z-buffer rasteriser for meshes, sorted discs for points). Views are drawn in idle frames, the visible ones
// first. The page's settings also come from the URL's hash (`#wire=0&back=0&marks=0&open=0&png=1`,
// `renderer=2d`); `#selftest` draws everything at once and writes what it saw into the DOM
// (`data-viewer`, `data-renderer`, `data-views`, `data-blank-views`, `data-hscroll`,
// `data-interaction`, each canvas's `data-ink` and `data-rect`) for scripts/test-report.sh. Always: `data-script-ms` (when the script
// started, from the start of navigation) and `data-ready-ms` (when every view was first drawn).
(function () {
  'use strict';
  var root = document.documentElement;
  root.setAttribute('data-script-ms', String(Math.round(performance.now())));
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

  // Colours (sRGB, as the PNG renderer's) and lights (camera frame: x right, y up, z towards the viewer).
  var BG = [238, 238, 236], FRONT = [176, 192, 214], BACK = [222, 84, 72], LINE = [30, 34, 44];
  var POINT = [40, 138, 180], POINT_FAR = [160, 200, 214], MARK = [245, 160, 30], OPEN = [130, 70, 220], TEXT = [90, 96, 110];
  var KEY = unit([-0.7, 0.8, 0.6]), FILL = unit([0.8, -0.15, 0.45]);
  var HALF_FOV = 20 * Math.PI / 180, FRAME_FILL = 0.9, SIDE = 280;
  function lin(c) { return c.map(function (x) { return Math.pow(x / 255, 2.2); }); }
  function srgb(c) { return c.map(function (x) { return Math.round(255 * Math.pow(Math.min(Math.max(x, 0), 1), 1 / 2.2)); }); }
  function css(c) { return 'rgb(' + c[0] + ',' + c[1] + ',' + c[2] + ')'; }
  function unit(v) { var l = Math.hypot(v[0], v[1], v[2]) || 1; return [v[0] / l, v[1] / l, v[2] / l]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function light(n) {
    return 0.12 + 0.08 * (0.5 + 0.5 * n[1]) + 0.85 * Math.max(dot(n, KEY), 0) + 0.22 * Math.max(dot(n, FILL), 0);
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
  // Per face corner k, the kind of the edge opposite it: 0 two faces, 1 more (non-manifold), 2 one (open).
  function edgeKinds(f, nf, nv) {
    var faces = new Map(), out = new Uint8Array(3 * nf);
    function key(a, b) { return a < b ? a * nv + b : b * nv + a; }
    for (var pass = 0; pass < 2; pass++) {
      for (var i = 0; i < nf; i++) {
        for (var k = 0; k < 3; k++) {
          var a = f[3 * i + k], b = f[3 * i + (k + 1) % 3];
          if (a === b) continue;
          var e = key(a, b);
          if (pass === 0) faces.set(e, (faces.get(e) || 0) + 1);
          else out[3 * i + (k + 2) % 3] = faces.get(e) > 2 ? 1 : faces.get(e) === 1 ? 2 : 0;
        }
      }
    }
    return out;
  }
  // The item a view shows, decoded once: {kind: 'points'|'mesh', ...} or {empty: 'text'}.
  function item(c, which) {
    if (c.items[which]) return c.items[which];
    var s = c.scene, it;
    if (which === 'points') {
      var p = s.points;
      it = p && p.n > 0 ? { kind: 'points', pos: coords(p.p, s), nrm: p.nrm ? signed(p.nrm) : null, n: p.n } : { empty: 'no points' };
    } else {
      var m = s[which];
      if (!m) it = { empty: which === 'gt' ? 'no ground truth' : 'no output' };
      else if (!m.nf) it = { empty: which === 'gen' ? 'empty output' : 'empty mesh' };
      else {
        var f = indices(m.f, m.iw, m.nv);
        it = { kind: 'mesh', v: coords(m.p, s), f: f, nf: m.nf, edges: edgeKinds(f, m.nf, m.nv) };
      }
    }
    c.items[which] = it;
    return it;
  }

  // --- Camera -----------------------------------------------------------------------------------
  // The PNG renderer's framing: the scene's sphere fills 90% of the half view at zoom 1.
  function camera(c, w, h) {
    var s = c.scene, az = c.az * Math.PI / 180, el = c.el * Math.PI / 180;
    var toEye = [Math.cos(el) * Math.cos(az), Math.cos(el) * Math.sin(az), Math.sin(el)];
    var t = FRAME_FILL * Math.tan(HALF_FOV);
    var d = s.r * Math.sqrt(1 + 1 / (t * t)) * c.zoom;
    var eye = [s.c[0] + toEye[0] * d, s.c[1] + toEye[1] * d, s.c[2] + toEye[2] * d];
    var fwd = [-toEye[0], -toEye[1], -toEye[2]];
    var right = unit(cross(fwd, [0, 0, 1])), up = cross(right, fwd);
    var near = Math.max(d - 1.5 * s.r, 0.01 * s.r), far = d + 1.5 * s.r;
    return { eye: eye, right: right, up: up, back: toEye, near: near, far: far, d: d, r: s.r, w: w, h: h,
      focal: 0.5 * Math.min(w, h) / Math.tan(HALF_FOV) };
  }
  // World → camera frame (x right, y up, z towards the viewer).
  function toCam(cam, x, y, z) {
    var p = [x - cam.eye[0], y - cam.eye[1], z - cam.eye[2]];
    return [dot(p, cam.right), dot(p, cam.up), dot(p, cam.back)];
  }
  function viewMatrix(cam) {
    var r = cam.right, u = cam.up, b = cam.back, e = cam.eye;
    return new Float32Array([r[0], u[0], b[0], 0, r[1], u[1], b[1], 0, r[2], u[2], b[2], 0,
      -dot(r, e), -dot(u, e), -dot(b, e), 1]);
  }
  function projMatrix(cam) {
    var sx = 2 * cam.focal / cam.w, sy = 2 * cam.focal / cam.h, n = cam.near, f = cam.far;
    return new Float32Array([sx, 0, 0, 0, 0, sy, 0, 0, 0, 0, (f + n) / (n - f), -1, 0, 0, 2 * f * n / (n - f), 0]);
  }
  function pointSize(cam, n) {
    var side = Math.min(cam.w, cam.h);
    return 2 * Math.min(Math.max(0.3 * side / Math.sqrt(Math.max(n, 1)), 0.9), 4) * Math.max(side / 512, 1);
  }

  // --- WebGL renderer ---------------------------------------------------------------------------
  var SHADE = 'vec3 shade(vec3 n, vec3 base) {' +
    ' float i = 0.12 + 0.08 * (0.5 + 0.5 * n.y) + 0.85 * max(dot(n, normalize(vec3(-0.7, 0.8, 0.6))), 0.0)' +
    ' + 0.22 * max(dot(n, normalize(vec3(0.8, -0.15, 0.45))), 0.0); return base * i; }\n';
  // A face's corners carry its barycentric coordinates (edge k is where bary[k] = 0) and the kinds
  // of its three edges (aEdge[k]: 1 non-manifold, 2 open).
  var MESH_VS = 'attribute vec3 aPos; attribute vec3 aBary; attribute vec3 aEdge;\n' +
    'uniform mat4 uView; uniform mat4 uProj; varying vec3 vEye; varying vec3 vBary; varying vec3 vEdge;\n' +
    'void main() { vec4 e = uView * vec4(aPos, 1.0); vEye = e.xyz; vBary = aBary; vEdge = aEdge; gl_Position = uProj * e; }\n';
  var MESH_FS = '#extension GL_OES_standard_derivatives : enable\nprecision highp float;\n' +
    'varying vec3 vEye; varying vec3 vBary; varying vec3 vEdge;\n' +
    'uniform vec3 uFront; uniform vec3 uBack; uniform vec3 uLine; uniform vec3 uMark; uniform vec3 uOpen; uniform vec4 uFlags; uniform float uLineW;\n' +
    SHADE +
    'void main() {\n' +
    '  vec3 n = normalize(cross(dFdx(vEye), dFdy(vEye)));\n' +
    '  if (dot(n, vEye) > 0.0) n = -n;\n' +
    '  vec3 c = shade(n, (gl_FrontFacing || uFlags.y < 0.5) ? uFront : uBack);\n' +
    '  vec3 d = fwidth(vBary) * uLineW;\n' +
    '  if (uFlags.x > 0.5) {\n' +
    '    vec3 a = smoothstep(d * 0.5, d, vBary);\n' +
    '    c = mix(uLine, c, mix(0.2, 1.0, min(min(a.x, a.y), a.z)));\n' +
    '  }\n' +
    '  vec3 near = 1.0 - smoothstep(d * 1.5, d * 2.5, vBary);\n' +
    '  vec3 nm = near * step(0.5, vEdge) * step(vEdge, vec3(1.5)) * uFlags.z;\n' +
    '  vec3 op = near * step(1.5, vEdge) * uFlags.w;\n' +
    '  c = mix(c, uMark, max(max(nm.x, nm.y), nm.z));\n' +
    '  c = mix(c, uOpen, max(max(op.x, op.y), op.z));\n' +
    '  gl_FragColor = vec4(pow(c, vec3(1.0 / 2.2)), 1.0);\n' +
    '}\n';
  var POINT_VS = 'attribute vec3 aPos; attribute vec3 aNrm;\n' +
    'uniform mat4 uView; uniform mat4 uProj; uniform mat3 uRot; uniform float uSize; uniform float uHasN;\n' +
    'uniform vec3 uBase; uniform vec3 uFar; uniform vec3 uBg; uniform vec2 uDepth; varying vec3 vCol;\n' +
    SHADE +
    'void main() {\n' +
    '  vec4 e = uView * vec4(aPos, 1.0); gl_Position = uProj * e; gl_PointSize = uSize;\n' +
    '  float t = clamp((-e.z - uDepth.x) / uDepth.y, 0.0, 1.0); vCol = mix(uBase, uFar, t);\n' +
    '  if (uHasN > 0.5 && dot(aNrm, aNrm) > 1e-6) {\n' +
    '    vec3 n = normalize(uRot * aNrm);\n' +
    '    if (dot(n, e.xyz) < 0.0) vCol = shade(n, uBase);\n' +
    '    else { vCol = mix(shade(-n, uBase), uBg, 0.7); gl_PointSize = 0.7 * uSize; }\n' +
    '  }\n' +
    '}\n';
  var POINT_FS = 'precision mediump float; varying vec3 vCol;\n' +
    'void main() { vec2 d = gl_PointCoord - 0.5; if (dot(d, d) > 0.25) discard; gl_FragColor = vec4(pow(vCol, vec3(1.0 / 2.2)), 1.0); }\n';

  function webgl() {
    var canvas = document.createElement('canvas');
    var gl = canvas.getContext('webgl', { antialias: true, preserveDrawingBuffer: true, alpha: false });
    if (!gl || !gl.getExtension('OES_standard_derivatives')) return null;
    function program(vs, fs) {
      var p = gl.createProgram();
      [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]].forEach(function (x) {
        var s = gl.createShader(x[0]);
        gl.shaderSource(s, x[1]);
        gl.compileShader(s);
        if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error('shader: ' + gl.getShaderInfoLog(s));
        gl.attachShader(p, s);
      });
      gl.linkProgram(p);
      if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error('program: ' + gl.getProgramInfoLog(p));
      var u = {}, a = {};
      for (var i = 0; i < gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS); i++) {
        var name = gl.getActiveUniform(p, i).name;
        u[name] = gl.getUniformLocation(p, name);
      }
      for (var j = 0; j < gl.getProgramParameter(p, gl.ACTIVE_ATTRIBUTES); j++) {
        var an = gl.getActiveAttrib(p, j).name;
        a[an] = gl.getAttribLocation(p, an);
      }
      return { p: p, u: u, a: a };
    }
    var mesh = program(MESH_VS, MESH_FS), points = program(POINT_VS, POINT_FS);
    function buffer(data) {
      var b = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, b);
      gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
      return b;
    }
    // Buffers are made on an item's first draw: a triangle soup (a face's own corners carry its
    // barycentric coordinates for the wireframe and its mark).
    function upload(it) {
      if (it.gl) return it.gl;
      if (it.kind === 'points') {
        it.gl = { pos: buffer(it.pos), nrm: buffer(it.nrm || new Float32Array(it.pos.length)), count: it.n };
        return it.gl;
      }
      var n = it.nf, pos = new Float32Array(9 * n), bary = new Float32Array(9 * n), edge = new Float32Array(9 * n);
      for (var f = 0; f < n; f++) {
        for (var k = 0; k < 3; k++) {
          var vi = it.f[3 * f + k], o = 9 * f + 3 * k;
          pos[o] = it.v[3 * vi]; pos[o + 1] = it.v[3 * vi + 1]; pos[o + 2] = it.v[3 * vi + 2];
          bary[o + k] = 1;
          for (var j = 0; j < 3; j++) edge[o + j] = it.edges[3 * f + j];
        }
      }
      it.gl = { pos: buffer(pos), bary: buffer(bary), edge: buffer(edge), count: 3 * n };
      return it.gl;
    }
    function attrib(prog, name, buf, size) {
      var loc = prog.a[name];
      if (loc === undefined || loc < 0) return;
      gl.bindBuffer(gl.ARRAY_BUFFER, buf);
      gl.enableVertexAttribArray(loc);
      gl.vertexAttribPointer(loc, size, gl.FLOAT, false, 0, 0);
    }
    function done(prog) {
      for (var name in prog.a) if (prog.a[name] >= 0) gl.disableVertexAttribArray(prog.a[name]);
    }
    return {
      name: 'webgl',
      canvas: canvas,
      lost: function () { return gl.isContextLost(); },
      draw: function (it, cam) {
        if (canvas.width !== cam.w || canvas.height !== cam.h) { canvas.width = cam.w; canvas.height = cam.h; }
        gl.viewport(0, 0, cam.w, cam.h);
        gl.clearColor(BG[0] / 255, BG[1] / 255, BG[2] / 255, 1);
        gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
        gl.enable(gl.DEPTH_TEST);
        var b = upload(it), view = viewMatrix(cam), proj = projMatrix(cam);
        if (it.kind === 'mesh') {
          gl.useProgram(mesh.p);
          gl.uniformMatrix4fv(mesh.u.uView, false, view);
          gl.uniformMatrix4fv(mesh.u.uProj, false, proj);
          gl.uniform3fv(mesh.u.uFront, lin(FRONT));
          gl.uniform3fv(mesh.u.uBack, lin(BACK));
          gl.uniform3fv(mesh.u.uLine, lin(LINE));
          gl.uniform3fv(mesh.u.uMark, lin(MARK));
          gl.uniform3fv(mesh.u.uOpen, lin(OPEN));
          gl.uniform4f(mesh.u.uFlags, opts.wire ? 1 : 0, opts.back ? 1 : 0, opts.marks ? 1 : 0, opts.open ? 1 : 0);
          gl.uniform1f(mesh.u.uLineW, Math.max(1, cam.w / 400));
          attrib(mesh, 'aPos', b.pos, 3);
          attrib(mesh, 'aBary', b.bary, 3);
          attrib(mesh, 'aEdge', b.edge, 3);
          // Front faces first, then back faces pushed a little away: where a face and its flipped
          // copy coincide, the front one shows (the orange edges tell of the copy).
          gl.enable(gl.CULL_FACE);
          gl.cullFace(gl.BACK);
          gl.drawArrays(gl.TRIANGLES, 0, b.count);
          gl.cullFace(gl.FRONT);
          gl.enable(gl.POLYGON_OFFSET_FILL);
          gl.polygonOffset(1, 1);
          gl.drawArrays(gl.TRIANGLES, 0, b.count);
          gl.disable(gl.POLYGON_OFFSET_FILL);
          gl.disable(gl.CULL_FACE);
          done(mesh);
        } else {
          gl.useProgram(points.p);
          gl.uniformMatrix4fv(points.u.uView, false, view);
          gl.uniformMatrix4fv(points.u.uProj, false, proj);
          var r = cam.right, u = cam.up, k = cam.back;
          gl.uniformMatrix3fv(points.u.uRot, false, new Float32Array([r[0], u[0], k[0], r[1], u[1], k[1], r[2], u[2], k[2]]));
          gl.uniform1f(points.u.uSize, pointSize(cam, it.n));
          gl.uniform1f(points.u.uHasN, it.nrm ? 1 : 0);
          gl.uniform3fv(points.u.uBase, lin(POINT));
          gl.uniform3fv(points.u.uFar, lin(POINT_FAR));
          gl.uniform3fv(points.u.uBg, lin(BG));
          gl.uniform2f(points.u.uDepth, Math.max(cam.d - cam.r, 0), Math.max(2 * cam.r, 1e-12));
          attrib(points, 'aPos', b.pos, 3);
          attrib(points, 'aNrm', b.nrm, 3);
          gl.drawArrays(gl.POINTS, 0, b.count);
          done(points);
        }
        var err = gl.getError();
        if (err !== gl.NO_ERROR && err !== gl.CONTEXT_LOST_WEBGL) throw new Error('WebGL error ' + err);
      }
    };
  }

  // --- 2D-canvas renderer (no WebGL) ----------------------------------------------------------------
  function canvas2d() {
    // Every draw is copied out (a read-back): a CPU canvas from the start, so it never switches.
    var canvas = document.createElement('canvas'), g = canvas.getContext('2d', { willReadFrequently: true });
    return {
      name: '2d',
      canvas: canvas,
      lost: function () { return false; },
      draw: function (it, cam) {
        if (canvas.width !== cam.w || canvas.height !== cam.h) { canvas.width = cam.w; canvas.height = cam.h; }
        g.fillStyle = css(BG);
        g.fillRect(0, 0, cam.w, cam.h);
        var cx = cam.w / 2, cy = cam.h / 2, f = cam.focal;
        if (it.kind === 'points') {
          var order = [], P = [], bg = lin(BG), near = Math.max(cam.d - cam.r, 0), span = Math.max(2 * cam.r, 1e-12);
          for (var i = 0; i < it.n; i++) {
            var q = toCam(cam, it.pos[3 * i], it.pos[3 * i + 1], it.pos[3 * i + 2]);
            if (q[2] >= -1e-9) continue;
            P[i] = q;
            order.push(i);
          }
          order.sort(function (a, b) { return P[a][2] - P[b][2]; });
          var size = pointSize(cam, it.n);
          order.forEach(function (i) {
            var q = P[i], s = size, col;
            var t = Math.min(Math.max((-q[2] - near) / span, 0), 1);
            col = srgb(lin(POINT).map(function (x, k) { return x + (lin(POINT_FAR)[k] - x) * t; }));
            if (it.nrm) {
              var w = [it.nrm[3 * i], it.nrm[3 * i + 1], it.nrm[3 * i + 2]];
              if (dot(w, w) > 1e-6) {
                var n = unit([dot(w, cam.right), dot(w, cam.up), dot(w, cam.back)]);
                if (dot(n, q) < 0) col = srgb(lin(POINT).map(function (x) { return x * light(n); }));
                else {
                  var m = [-n[0], -n[1], -n[2]];
                  col = srgb(lin(POINT).map(function (x, k) { return 0.3 * x * light(m) + 0.7 * bg[k]; }));
                  s *= 0.7;
                }
              }
            }
            g.fillStyle = css(col);
            g.beginPath();
            g.arc(cx + f * q[0] / -q[2], cy - f * q[1] / -q[2], s / 2, 0, 2 * Math.PI);
            g.fill();
          });
          return;
        }
        rasterise(it, cam);
      }
    };
    // Meshes: a z-buffer rasteriser into an ImageData (exact occlusion, like WebGL; one sample a
    // pixel): flat colour per face, the wireframe and the marked edges by the pixel's distance to
    // the face's edges.
    function rasterise(it, cam) {
      var w = cam.w, h = cam.h, img = g.createImageData(w, h), px = img.data, depth = new Float32Array(w * h);
      for (var i = 0; i < w * h; i++) { px[4 * i] = BG[0]; px[4 * i + 1] = BG[1]; px[4 * i + 2] = BG[2]; px[4 * i + 3] = 255; }
      var nv = it.v.length / 3, E = [], S = new Float64Array(3 * nv), f = cam.focal;
      for (var v = 0; v < nv; v++) {
        var q = toCam(cam, it.v[3 * v], it.v[3 * v + 1], it.v[3 * v + 2]);
        E.push(q);
        S[3 * v] = w / 2 + f * q[0] / -q[2];
        S[3 * v + 1] = h / 2 - f * q[1] / -q[2];
        S[3 * v + 2] = -1 / q[2];
      }
      var front = lin(FRONT), back = lin(BACK), line = LINE, mark = MARK, open = OPEN;
      for (var fi = 0; fi < it.nf; fi++) {
        var ia = it.f[3 * fi], ib = it.f[3 * fi + 1], ic = it.f[3 * fi + 2];
        var a = E[ia], b = E[ib], c = E[ic];
        if (a[2] > -cam.near || b[2] > -cam.near || c[2] > -cam.near) continue;
        var n = cross([b[0] - a[0], b[1] - a[1], b[2] - a[2]], [c[0] - a[0], c[1] - a[1], c[2] - a[2]]);
        if (dot(n, n) === 0) continue;
        var isFront = dot(n, a) < 0;
        n = unit(isFront ? n : [-n[0], -n[1], -n[2]]);
        var col = srgb((isFront || !opts.back ? front : back).map(function (x) { return x * light(n); }));
        var x0 = S[3 * ia], y0 = S[3 * ia + 1], x1 = S[3 * ib], y1 = S[3 * ib + 1], x2 = S[3 * ic], y2 = S[3 * ic + 1];
        var area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
        if (!(Math.abs(area) > 1e-9)) continue;
        // Pixel distance to edge k (opposite corner k) is its barycentric weight · |area| / length.
        var L = [Math.hypot(x2 - x1, y2 - y1), Math.hypot(x0 - x2, y0 - y2), Math.hypot(x1 - x0, y1 - y0)];
        var kinds = [it.edges[3 * fi], it.edges[3 * fi + 1], it.edges[3 * fi + 2]];
        var z0 = S[3 * ia + 2], z1 = S[3 * ib + 2], z2 = S[3 * ic + 2];
        // A back face over its flipped copy loses the tie (as in WebGL's two passes).
        var bias = isFront ? 1 : 1 - 1e-5;
        var xmin = Math.max(0, Math.floor(Math.min(x0, x1, x2))), xmax = Math.min(w - 1, Math.ceil(Math.max(x0, x1, x2)));
        var ymin = Math.max(0, Math.floor(Math.min(y0, y1, y2))), ymax = Math.min(h - 1, Math.ceil(Math.max(y0, y1, y2)));
        for (var y = ymin; y <= ymax; y++) {
          var py = y + 0.5;
          for (var x = xmin; x <= xmax; x++) {
            var pxx = x + 0.5;
            var w0 = ((x1 - pxx) * (y2 - py) - (x2 - pxx) * (y1 - py)) / area;
            var w1 = ((x2 - pxx) * (y0 - py) - (x0 - pxx) * (y2 - py)) / area;
            var w2 = 1 - w0 - w1;
            if (w0 < 0 || w1 < 0 || w2 < 0) continue;
            var k = y * w + x, iz = (w0 * z0 + w1 * z1 + w2 * z2) * bias;
            if (iz <= depth[k]) continue;
            depth[k] = iz;
            var d = [w0 * Math.abs(area) / L[0], w1 * Math.abs(area) / L[1], w2 * Math.abs(area) / L[2]];
            var out = col, t = 0;
            if (opts.wire) t = 0.8 * Math.min(Math.max(1.5 - Math.min(d[0], d[1], d[2]), 0), 1);
            for (var e = 0; e < 3; e++) {
              if (d[e] < 2.5 && ((kinds[e] === 1 && opts.marks) || (kinds[e] === 2 && opts.open))) { out = kinds[e] === 1 ? mark : open; t = 0; }
            }
            px[4 * k] = out[0] + (line[0] - out[0]) * t;
            px[4 * k + 1] = out[1] + (line[1] - out[1]) * t;
            px[4 * k + 2] = out[2] + (line[2] - out[2]) * t;
          }
        }
      }
      g.putImageData(img, 0, 0);
    }
  }

  // --- Views ------------------------------------------------------------------------------------
  var renderer = null;
  function pickRenderer() {
    if (hash.renderer !== '2d') {
      try { renderer = webgl(); } catch (e) { note(e.message); renderer = null; }
    }
    if (!renderer) renderer = canvas2d();
    root.setAttribute('data-renderer', renderer.name);
  }

  var cases = [];
  function drawCase(c) {
    c.stale = false;
    c.views.forEach(function (view) {
      var canvas = view.canvas, dpr = window.devicePixelRatio || 1;
      var w = Math.round(SIDE * dpr), h = Math.round(SIDE * dpr);
      if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
      var g = view.ctx, it = item(c, view.which);
      if (it.empty) {
        g.fillStyle = css(BG);
        g.fillRect(0, 0, w, h);
        g.fillStyle = css(it.empty === 'empty output' ? BACK : TEXT);
        g.font = Math.round(15 * dpr) + 'px sans-serif';
        g.textAlign = 'center';
        g.textBaseline = 'middle';
        g.fillText(it.empty, w / 2, h / 2);
        return;
      }
      renderer.draw(it, camera(c, w, h));
      g.drawImage(renderer.canvas, 0, 0);
    });
  }

  var queued = false;
  function visible(c) {
    var r = c.section.getBoundingClientRect();
    return r.bottom > -200 && r.top < window.innerHeight + 200;
  }
  function flush() {
    queued = false;
    var start = performance.now();
    var todo = cases.filter(function (c) { return c.stale; });
    todo.sort(function (a, b) { return (visible(b) ? 1 : 0) - (visible(a) ? 1 : 0); });
    for (var i = 0; i < todo.length; i++) {
      if (i > 0 && performance.now() - start > 25) { schedule(); return; }
      safeDraw(todo[i]);
    }
    ready();
  }
  function ready() {
    if (root.getAttribute('data-viewer') === null) root.setAttribute('data-ready-ms', String(Math.round(performance.now())));
    root.setAttribute('data-viewer', errors.length ? 'error' : 'ready');
  }
  function safeDraw(c) {
    try {
      if (renderer.lost()) throw new Error('WebGL context lost');
      drawCase(c);
    } catch (e) {
      note(c.section.id + ': ' + e.message);
      if (renderer.name !== '2d') {
        renderer = canvas2d();
        root.setAttribute('data-renderer', renderer.name);
        cases.forEach(function (x) { x.stale = true; });
        schedule();
      }
    }
  }
  // The next frame, or a timer where frames do not come (a hidden tab, some headless runs).
  function schedule() {
    if (queued) return;
    queued = true;
    var once = function () { if (queued) flush(); };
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

  function interact(c, canvas) {
    var drag = null;
    canvas.addEventListener('pointerdown', function (e) {
      drag = { x: e.clientX, y: e.clientY };
      c.active = canvas;
      try { canvas.setPointerCapture(e.pointerId); } catch (err) { /* a synthetic or gone pointer */ }
      e.preventDefault();
    });
    canvas.addEventListener('pointermove', function (e) {
      if (!drag) return;
      c.az -= 0.5 * (e.clientX - drag.x);
      c.el = Math.min(Math.max(c.el + 0.5 * (e.clientY - drag.y), -89), 89);
      drag = { x: e.clientX, y: e.clientY };
      redraw(c);
    });
    function end() { drag = null; }
    canvas.addEventListener('pointerup', end);
    canvas.addEventListener('pointercancel', end);
    canvas.addEventListener('pointerleave', function () { if (!drag && c.active === canvas) c.active = null; });
    // The wheel zooms a view clicked since the pointer came over it (or with Ctrl, which is also a
    // trackpad's pinch); otherwise it scrolls the page, so a long page scrolls over its views.
    canvas.addEventListener('wheel', function (e) {
      if (!e.ctrlKey && c.active !== canvas) return;
      e.preventDefault();
      var dy = e.deltaMode === 1 ? 16 * e.deltaY : e.deltaMode === 2 ? 400 * e.deltaY : e.deltaY;
      c.zoom = Math.min(Math.max(c.zoom * Math.exp(0.0015 * dy), 0.15), 6);
      redraw(c);
    }, { passive: false });
    canvas.addEventListener('dblclick', function () {
      c.az = -45; c.el = 25; c.zoom = 1;
      redraw(c);
    });
  }

  function setup() {
    document.querySelectorAll('section.case').forEach(function (section) {
      var block = section.querySelector('script.scene');
      if (!block) return;
      var c;
      try {
        c = { section: section, scene: JSON.parse(block.textContent), items: {}, views: [], az: -45, el: 25, zoom: 1, stale: true };
      } catch (e) {
        note(section.id + ': ' + e.message);
        return;
      }
      section.querySelectorAll('canvas[data-item]').forEach(function (canvas) {
        // The self-test reads the pixels back many times; say so (Chromium warns otherwise).
        var g = canvas.getContext('2d', selftest ? { willReadFrequently: true } : undefined);
        if (!g) return;
        c.views.push({ canvas: canvas, ctx: g, which: canvas.getAttribute('data-item') });
        interact(c, canvas);
      });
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
        else redrawAll();
      });
    });
    root.classList.toggle('show-png', opts.png);
  }

  // What the self-test reads: ink (pixels off the background) and place of every view, whether the
  // page scrolls sideways.
  function report() {
    var blank = 0;
    cases.forEach(function (c) {
      c.views.forEach(function (view) {
        var cv = view.canvas, d = view.ctx.getImageData(0, 0, cv.width, cv.height).data, ink = 0;
        for (var i = 0; i < d.length; i += 4) {
          if (Math.abs(d[i] - BG[0]) + Math.abs(d[i + 1] - BG[1]) + Math.abs(d[i + 2] - BG[2]) > 24) ink++;
        }
        cv.setAttribute('data-ink', String(ink));
        if (ink < 20) blank++;
        var r = cv.getBoundingClientRect();
        cv.setAttribute('data-rect', [r.left + window.scrollX, r.top + window.scrollY, r.width, r.height].map(Math.round).join(','));
      });
    });
    root.setAttribute('data-blank-views', String(blank));
    root.setAttribute('data-hscroll', root.scrollWidth > root.clientWidth ? 'yes' : 'no');
  }

  // The self-test's interaction check on the first case with an output: synthetic drag, wheel,
  // double-click and wireframe toggle, each must change (or restore) the pixels it should.
  function interaction() {
    var c = cases.filter(function (x) { return !item(x, 'gen').empty && x.views.length === 3; })[0];
    if (!c) return 'no case';
    function view(which) { return c.views.filter(function (v) { return v.which === which; })[0]; }
    function pixels(v) { return Array.prototype.slice.call(v.ctx.getImageData(0, 0, v.canvas.width, v.canvas.height).data); }
    // Pixels that differ clearly: "the same" allows a little anti-aliasing noise (a 2D canvas may
    // move to the GPU between two draws), "changed" asks for more.
    function differing(a, b) {
      var n = 0;
      for (var i = 0; i < a.length; i += 4) {
        if (Math.abs(a[i] - b[i]) + Math.abs(a[i + 1] - b[i + 1]) + Math.abs(a[i + 2] - b[i + 2]) > 48) n++;
      }
      return n;
    }
    function same(a, b) { return differing(a, b) < 20; }
    function changed(a, b) { return differing(a, b) > 50; }
    var gen = view('gen'), pts = view('points'), cv = gen.canvas, r = cv.getBoundingClientRect();
    var x = r.left + r.width / 2, y = r.top + r.height / 2, out = [];
    function at(type, dx, dy) {
      return new PointerEvent(type, { bubbles: true, cancelable: true, clientX: x + dx, clientY: y + dy, pointerId: 1, pointerType: 'mouse', isPrimary: true, buttons: 1 });
    }
    var before = pixels(gen), beforePts = pixels(pts);
    cv.dispatchEvent(at('pointerdown', 0, 0));
    cv.dispatchEvent(at('pointermove', 40, 12));
    cv.dispatchEvent(at('pointerup', 40, 12));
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
    return out.join(' ');
  }

  try {
    pickRenderer();
    setup();
    if (selftest) {
      cases.forEach(safeDraw);
      ready();
      report();
      root.setAttribute('data-interaction', interaction());
    } else {
      schedule();
    }
  } catch (e) {
    note(e.message);
    root.setAttribute('data-viewer', 'error');
    root.classList.remove('js');
  }
})();

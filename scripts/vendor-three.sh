#!/usr/bin/env bash
# Vendors three.js for the report page's viewer (crates/cli/src/report/viewer.js) into
# crates/cli/src/report/vendor/three/: `three.min.js`, one classic script (no ES modules, so the page
# runs it inline from file://) that defines the global `THREE` with the classes the viewer uses and
# OrbitControls, minified and tree-shaken by esbuild from the npm package, with three.js's licence
# at its head; and `LICENSE`. It prints the sha256 of each input and output for the folder's
# README.md (update the version and the sums there by hand).
#
# usage: scripts/vendor-three.sh [THREE_VERSION]   (default: the version below)
# needs: npm (the npm registry), sha256sum. Nothing is installed outside a temporary folder.
set -euo pipefail
cd "$(dirname "$0")/.."

version="${1:-0.187.0}"
esbuild_version=0.28.2
out=crates/cli/src/report/vendor/three

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
(
  cd "$work"
  # `npm pack` checks the tarball against the registry's integrity hash.
  npm pack --silent "three@$version" >/dev/null
  mkdir three && tar xzf "three-$version.tgz" -C three --strip-components=1
  npm init -y >/dev/null
  npm install --silent --no-audit --no-fund "esbuild@$esbuild_version" "./three-$version.tgz" >/dev/null
)

# What the viewer uses: keep in step with the `THREE.` names in viewer.js (a missing one fails in the
# page, which scripts/test-report.sh sees: its self-test runs every drawing path).
cat >"$work/entry.js" <<'EOF'
export {
  AmbientLight, BackSide, BufferAttribute, BufferGeometry, CanvasTexture, Color, DirectionalLight,
  FrontSide, Group, HemisphereLight, LineBasicMaterial, LineSegments, Mesh, MeshLambertMaterial,
  Object3D, PerspectiveCamera, Points, PointsMaterial, REVISION, SRGBColorSpace, Scene, Vector3,
  WebGLRenderer,
} from 'three';
export { OrbitControls } from 'three/addons/controls/OrbitControls.js';
EOF

mkdir -p "$out"
cp "$work/three/LICENSE" "$out/LICENSE"
# The licence travels in the script itself (the page is a copy of it), as one comment.
banner="/*! three.js $version (npm: three@$version), the part the tssr report's viewer uses: see README.md.
$(cat "$work/three/LICENSE")
*/"
"$work/node_modules/.bin/esbuild" "$work/entry.js" --bundle --minify --format=iife --global-name=THREE \
  --legal-comments=none --charset=utf8 --log-level=warning --banner:js="$banner" --outfile="$out/three.min.js"

echo "three@$version, esbuild@$esbuild_version"
echo "tarball integrity: $(cd "$work" && npm view "three@$version" dist.integrity)"
(cd "$work/three" && sha256sum build/three.core.js build/three.module.js examples/jsm/controls/OrbitControls.js)
sha256sum "$out/three.min.js" "$out/LICENSE"
wc -c "$out/three.min.js"

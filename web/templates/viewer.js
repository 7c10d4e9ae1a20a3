// The point-cloud viewer of report.html: fused.ply's points (subsampled by the writer) and the
// cameras' frusta, in WebGL with the vendored three.js. Coordinates arrive relative to the
// cloud's centre (see html_report.py); the camera starts at the first view's camera.
// document.body.dataset.viewer says how it went: "ready", "no-webgl" or "error".
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const data = JSON.parse(document.getElementById('viewer-data').textContent);
const box = document.getElementById('viewer');
const canvas = document.getElementById('viewer-canvas');
const message = document.getElementById('viewer-message');

function say(text, state) {
  message.textContent = text;
  message.hidden = false;
  document.body.dataset.viewer = state;
}

function bytes(b64) {
  const s = atob(b64);
  const out = new Uint8Array(s.length);
  for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
  return out;
}

function floats(b64) {
  const b = bytes(b64);
  return new Float32Array(b.buffer, 0, b.length / 4);
}

function start() {
  let renderer;
  try {
    renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  } catch (e) {
    say('This browser cannot draw the point cloud: WebGL is not available (' + e.message + ').', 'no-webgl');
    return;
  }
  // Colours are the images' sRGB values: drawn as they are, not converted.
  renderer.outputColorSpace = THREE.LinearSRGBColorSpace;
  renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x111111);

  const bounds = new THREE.Box3();
  if (data.positions) {
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(floats(data.positions), 3));
    geometry.setAttribute('color', new THREE.BufferAttribute(bytes(data.colours), 3, true));
    geometry.computeBoundingBox();
    bounds.union(geometry.boundingBox);
    // A few pixels per point whatever the scene's unit; smaller where points are dense.
    const count = geometry.getAttribute('position').count;
    const material = new THREE.PointsMaterial({ size: count > 50000 ? 2 : 3, vertexColors: true, sizeAttenuation: false });
    scene.add(new THREE.Points(geometry, material));
  }
  if (data.frusta) {
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(floats(data.frusta), 3));
    geometry.computeBoundingBox();
    bounds.union(geometry.boundingBox);
    scene.add(new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ color: 0xffa040 })));
  }
  if (bounds.isEmpty()) {
    say('Nothing to show: no fused.ply and no cameras in this output.', 'error');
    return;
  }
  const radius = Math.max(bounds.getSize(new THREE.Vector3()).length() / 2, 1e-6);
  const camera = new THREE.PerspectiveCamera(50, 1, radius * 1e-3, radius * 100);
  const controls = new OrbitControls(camera, canvas);
  if (data.start) {
    camera.position.fromArray(data.start.eye);
    camera.up.fromArray(data.start.up);
    controls.target.fromArray(data.start.target);
  } else {
    controls.target.copy(bounds.getCenter(new THREE.Vector3()));
    camera.position.copy(controls.target).add(new THREE.Vector3(0, 0, -2 * radius));
  }
  controls.update();

  const draw = () => renderer.render(scene, camera);
  const fit = () => {
    const w = box.clientWidth, h = box.clientHeight;
    renderer.setSize(w, h, false);
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
    draw();
  };
  // Drawn on demand: an idle report costs no GPU time.
  controls.addEventListener('change', draw);
  new ResizeObserver(fit).observe(box);
  fit();
  document.body.dataset.viewer = 'ready';
}

try {
  start();
} catch (e) {
  say('The point-cloud viewer failed: ' + e.message, 'error');
}

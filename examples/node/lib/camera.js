'use strict';
// Host-side camera math for ucsnet.onnx: the part of UCS-Net that ONNX cannot express (a
// matrix inverse). JavaScript twin of ucsnet_deploy.backends.portable.portable_inputs.
//
// Convention: extrinsics E (4x4, row-major arrays of rows) map world to camera; intrinsics K
// (3x3) belong to the network input image, pixel (0, 0) the centre of the top-left pixel. A
// stage whose maps are 1/scale of the image uses K with rows 0 and 1 divided by scale. All of
// it in float64 (JS numbers); only the final M is rounded to float32 (the Python runtime computes it
// in float32 as the published code does: depths within about 4e-6 at p99).
//
// The checks a camera passes before it is used are ucsnet_deploy.formats.base's (check_geometry,
// check_depth_range, check_baseline), with the same rules and tolerances: a camera that passes
// them has an invertible projection.

const { ScanError } = require('./errors');

// A rotation whose rows are farther than this from orthonormal is refused (formats/base.py
// ORTHONORMAL_TOLERANCE: cam files print six to nine digits, their rounding stays below 1e-5).
const ORTHONORMAL_TOLERANCE = 1e-3;
// Depth ranges wider than this ratio (d_max / d_min) cannot be one MVS scene's.
const MAX_DEPTH_RATIO = 1e3;
// Cameras farther apart than this many d_max see no point in common.
const MAX_BASELINE_OVER_DEPTH = 1e3;
// The largest d_max float32 holds with room to spare (formats/base.py check_depth_range).
const FLOAT32_LIMIT = 3e38;

// A number as Python's format spec 'g' with `digits` significant digits writes it ('%.6g').
function fmtG(x, digits = 6) {
  if (Number.isNaN(x)) return 'nan';
  if (!Number.isFinite(x)) return x > 0 ? 'inf' : '-inf';
  if (x === 0) return Object.is(x, -0) ? '-0' : '0';
  const strip = (m) => (m.includes('.') ? m.replace(/0+$/, '').replace(/\.$/, '') : m);
  const [mantissa, expText] = x.toExponential(digits - 1).split('e');
  const exp = Number(expText);
  if (exp < -4 || exp >= digits) {
    return `${strip(mantissa)}e${exp < 0 ? '-' : '+'}${String(Math.abs(exp)).padStart(2, '0')}`;
  }
  return strip(x.toFixed(digits - 1 - exp));
}

function det3(R) {
  return R[0][0] * (R[1][1] * R[2][2] - R[1][2] * R[2][1])
    - R[0][1] * (R[1][0] * R[2][2] - R[1][2] * R[2][0])
    + R[0][2] * (R[1][0] * R[2][1] - R[1][1] * R[2][0]);
}

// Refuse a camera no real capture has: entries that are not finite, a rotation that is singular
// or not orthonormal, a translation beyond any scene, a non-positive focal length, an intrinsic
// that is not upper-triangular with a last entry of 1. `rotationAt`, `intrinsicAt`: where each
// was read (file:line).
function checkGeometry(E, K, rotationAt, intrinsicAt) {
  if (!E.flat().every(Number.isFinite)) throw new ScanError(`${rotationAt}: the extrinsic has entries that are not finite numbers`);
  if (!K.flat().every(Number.isFinite)) throw new ScanError(`${intrinsicAt}: the intrinsic has entries that are not finite numbers`);
  const R = E.slice(0, 3).map((r) => r.slice(0, 3));
  const det = det3(R);
  if (Math.abs(det) < 1e-9) {
    throw new ScanError(`${rotationAt}: the extrinsic's rotation is singular: expected a world-to-camera rotation`);
  }
  let err = 0;
  for (let i = 0; i < 3; i++) {
    for (let j = 0; j < 3; j++) {
      const dot = R[i][0] * R[j][0] + R[i][1] * R[j][1] + R[i][2] * R[j][2];
      err = Math.max(err, Math.abs(dot - (i === j ? 1 : 0)));
    }
  }
  if (!(err <= ORTHONORMAL_TOLERANCE)) {
    const scale = Number.isFinite(err) ? Math.sqrt(Math.abs(det)) : NaN;
    throw new ScanError(`${rotationAt}: the extrinsic's rotation is not orthonormal (R R^T differs from the identity ` +
      `by ${fmtG(err, 3)}; its scale is about ${fmtG(scale, 3)}): expected a world-to-camera rotation`);
  }
  const t = E.slice(0, 3).map((r) => r[3]);
  if (!t.every((v) => Math.abs(v) < 1e15)) {
    throw new ScanError(`${rotationAt}: the extrinsic's translation [${t.map((v) => fmtG(v)).join(', ')}] is beyond ` +
      'any scene\'s size');
  }
  if (!(K[0][0] > 0 && K[1][1] > 0)) {
    throw new ScanError(`${intrinsicAt}: the focal lengths (fx ${fmtG(K[0][0])}, fy ${fmtG(K[1][1])}) must be positive`);
  }
  if (K[1][0] !== 0 || K[2][0] !== 0 || K[2][1] !== 0) {
    throw new ScanError(`${intrinsicAt}: expected an upper-triangular intrinsic (0 below the diagonal)`);
  }
  if (!(Math.abs(K[2][2] - 1) <= 1e-6)) {
    throw new ScanError(`${intrinsicAt}: the intrinsic's last entry is ${fmtG(K[2][2])}: expected 1 (a pinhole camera)`);
  }
}

// Refuse a depth range that cannot be right: not finite and positive in float32, empty, spanning
// more than MAX_DEPTH_RATIO; and the ambiguous two-value line read as published that makes one
// (DEPTH_MIN DEPTH_MAX written where DEPTH_MIN DEPTH_INTERVAL is expected). `cam` as readCam
// returns it; `rule` says how the range was made from it.
function checkDepthRange(cam, [dMin, dMax], rule) {
  const at = cam.depthSource || 'camera';
  if (cam.depthValues === 2 && cam.depthInterval >= cam.depthMin) {
    const ratio = dMax / dMin;
    throw new ScanError(`${at}: ambiguous depth line '${fmtG(cam.depthMin)} ${fmtG(cam.depthInterval)}': read as ` +
      `DEPTH_MIN DEPTH_INTERVAL (the MVSNet convention, the reading taken) it gives d_max ${fmtG(dMax)}, ` +
      `${Number.isFinite(ratio) ? ratio.toFixed(0) : fmtG(ratio)} x d_min, which no scene spans; if the second value ` +
      'is DEPTH_MAX, write the four-value form \'DEPTH_MIN DEPTH_INTERVAL DEPTH_NUM DEPTH_MAX\' and run with ' +
      '--use-depth-max');
  }
  const range = `depth range [${fmtG(dMin)}, ${fmtG(dMax)}] (${rule})`;
  if (!(Number.isFinite(dMin) && Number.isFinite(dMax) && dMin > 0 && dMax < FLOAT32_LIMIT)) {
    throw new ScanError(`${at}: ${range} is not finite and positive in float32`);
  }
  if (!(dMax > dMin * (1 + 1e-6))) {
    throw new ScanError(`${at}: ${range} is empty or reversed: the planes would coincide; expected d_max above ` +
      'd_min, apart by more than 1e-6 x d_min (a positive DEPTH_INTERVAL of a plane step)');
  }
  if (dMax / dMin > MAX_DEPTH_RATIO) {
    throw new ScanError(`${at}: ${range} spans ${fmtG(dMax / dMin, 3)} x d_min, more than the ` +
      `${fmtG(MAX_DEPTH_RATIO)} x any scene spans`);
  }
}

// The camera centre in world coordinates: -R^T t.
// formats/base.py MAX_PRINCIPAL_POINT_OFFSET: a principal point farther than this fraction of a
// side from the image's centre is the intrinsic of an image of another size (resized or cropped
// without it).
const MAX_PRINCIPAL_POINT_OFFSET = 0.2;

function checkPrincipalPoint(K, w, h, image, cameraFile) {
  const [cx, cy] = [K[0][2], K[1][2]];
  const off = [(cx - (w - 1) / 2) / w, (cy - (h - 1) / 2) / h];
  if (Math.max(Math.abs(off[0]), Math.abs(off[1])) <= MAX_PRINCIPAL_POINT_OFFSET) return;
  const pct = (v) => `${(Math.abs(v) * 100).toFixed(1)} %`;
  let hint = '';
  if (cx > -0.5 && cy > -0.5) {
    const r = [w / 2 / (cx + 0.5), h / 2 / (cy + 0.5)];
    if (Math.abs(r[0] / r[1] - 1) < 0.05) {
      hint = ` (as though the image were resized by about ${fmtG((r[0] + r[1]) / 2, 3)} without its intrinsic)`;
    }
  }
  throw new ScanError(`${cameraFile}: the intrinsic of ${image} puts the principal point at (${fmtG(cx)}, ${fmtG(cy)}), ` +
    `${pct(off[0])} of the width and ${pct(off[1])} of the height from the centre of the ${w}x${h} image, ` +
    `(${fmtG((w - 1) / 2)}, ${fmtG((h - 1) / 2)}); expected at most ${fmtG(MAX_PRINCIPAL_POINT_OFFSET * 100)} % of ` +
    `each side: the intrinsic of an image of another size${hint}: scale the intrinsic's first two rows by a resize, ` +
    'shift cx and cy by a crop');
}

function cameraCentre(E) {
  return [0, 1, 2].map((j) => -(E[0][j] * E[0][3] + E[1][j] * E[1][3] + E[2][j] * E[2][3]));
}

// Refuse a source that cannot help: at the reference's centre (no parallax) or farther away than
// MAX_BASELINE_OVER_DEPTH x the largest depth (no common point). `where`: the pair.txt line.
function checkBaseline(reference, source, depthMax, refId, sourceId, where) {
  const a = cameraCentre(reference.extrinsic), b = cameraCentre(source.extrinsic);
  const d = Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
  if (!(d > 1e-9 * depthMax)) {
    throw new ScanError(`${where}: source view ${sourceId} has the same camera centre as reference view ${refId}: ` +
      'no parallax, no depth');
  }
  if (!(d <= MAX_BASELINE_OVER_DEPTH * depthMax)) {
    throw new ScanError(`${where}: source view ${sourceId} is ${fmtG(d, 3)} from reference view ${refId}, ` +
      `${fmtG(d / depthMax, 3)} x the largest depth ${fmtG(depthMax)}: the cameras cannot see the same points ` +
      '(a translation in the wrong unit?)');
  }
}

// Rolls as ucs-run --turn-sources reads them (runtime/turns.py): the angle (degrees, -180 to 180) by
// which the reference's image axes appear turned in the source, the rotation that best fits the
// image-plane part of R_src R_ref^T; null where that part is too small to say (a source looking
// across the reference). A source rolled more than ROLL_WARN_DEG is matched far worse as stored.
const ROLL_WARN_DEG = 45;
const MIN_ROLL_FIT = 0.5;

function relativeRoll(referenceE, sourceE) {
  const m = (i, j) => [0, 1, 2].reduce((acc, k) => acc + sourceE[i][k] * referenceE[j][k], 0);
  const c = m(0, 0) + m(1, 1), s = m(1, 0) - m(0, 1);
  if (!(Math.hypot(c, s) >= MIN_ROLL_FIT)) return null;
  return (Math.atan2(s, c) * 180) / Math.PI;
}

function matmul(A, B) {
  const n = A.length, m = B[0].length, k = B.length;
  const C = [];
  for (let i = 0; i < n; i++) {
    const row = new Array(m).fill(0);
    for (let j = 0; j < m; j++) {
      let s = 0;
      for (let t = 0; t < k; t++) s += A[i][t] * B[t][j];
      row[j] = s;
    }
    C.push(row);
  }
  return C;
}

// Inverse of a 4x4 matrix by Gauss-Jordan elimination with partial pivoting.
function inverse4(M) {
  const a = M.map((r, i) => [...r, ...[0, 1, 2, 3].map((j) => (i === j ? 1 : 0))]);
  for (let c = 0; c < 4; c++) {
    let p = c;
    for (let r = c + 1; r < 4; r++) if (Math.abs(a[r][c]) > Math.abs(a[p][c])) p = r;
    // Not reached with cameras that passed checkGeometry (det P = fx fy det R): an internal error.
    if (a[p][c] === 0) throw new Error('singular projection matrix (a camera is degenerate)');
    [a[c], a[p]] = [a[p], a[c]];
    const d = a[c][c];
    for (let j = 0; j < 8; j++) a[c][j] /= d;
    for (let r = 0; r < 4; r++) {
      if (r === c || a[r][c] === 0) continue;
      const f = a[r][c];
      for (let j = 0; j < 8; j++) a[r][j] -= f * a[c][j];
    }
  }
  return a.map((r) => r.slice(4));
}

function stageIntrinsics(K, scale) {
  return K.map((row, i) => (i < 2 ? row.map((v) => v / scale) : row.slice()));
}

// P = [[K, 0], [0, 1]] @ E
function projection(K, E) {
  const top = matmul(K, E.slice(0, 3));
  return [...top, E[3].slice()];
}

// projections[s][i] = P_{i+1} @ inverse(P_0) at stage s's scale; returns a Float32Array laid out
// (stages, views - 1, 4, 4), row-major, the layout of ucsnet.onnx's "projections" input.
function relativeProjections(Ks, Es, scales) {
  const n = Ks.length;
  const out = new Float32Array(scales.length * (n - 1) * 16);
  let o = 0;
  for (const scale of scales) {
    const P = Ks.map((K, v) => projection(stageIntrinsics(K, scale), Es[v]));
    const inv = inverse4(P[0]);
    for (let v = 1; v < n; v++) {
      const M = matmul(P[v], inv);
      for (let r = 0; r < 4; r++) for (let c = 0; c < 4; c++) out[o++] = M[r][c];
    }
  }
  return out;
}

module.exports = { matmul, inverse4, stageIntrinsics, projection, relativeProjections, fmtG, checkGeometry,
  checkPrincipalPoint,
  checkDepthRange, checkBaseline, cameraCentre, relativeRoll, ROLL_WARN_DEG };

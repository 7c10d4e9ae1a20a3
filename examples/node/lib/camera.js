'use strict';
// Host-side camera math for ucsnet.onnx: the part of UCS-Net that ONNX cannot express (a
// matrix inverse). JavaScript twin of ucsnet_deploy.runtime.portable.portable_inputs.
//
// Convention: extrinsics E (4x4, row-major arrays of rows) map world to camera; intrinsics K
// (3x3) belong to the network input image, pixel (0, 0) the centre of the top-left pixel. A
// stage whose maps are 1/scale of the image uses K with rows 0 and 1 divided by scale. All of
// it in float64 (JS numbers); only the final M is rounded to float32, as the Python runtime does.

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

module.exports = { matmul, inverse4, stageIntrinsics, projection, relativeProjections };

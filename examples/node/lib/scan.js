'use strict';
// A scan directory in the published (MVSNet) layout: images/{id:08d}.png|.jpg,
// cams/{id:08d}_cam.txt, pair.txt; and PFM output. Errors name the file and the 1-based line.

const fs = require('fs');
const path = require('path');

class ScanError extends Error {}

function readLines(file) {
  let text;
  try {
    text = fs.readFileSync(file, 'utf8');
  } catch (e) {
    throw new ScanError(`${file}: ${e.code === 'ENOENT' ? 'no such file' : `cannot read (${e.code})`}`);
  }
  return text.split(/\r?\n/);
}

function number(token, file, line, what) {
  const v = Number(token);
  if (token === undefined || token === '' || !Number.isFinite(v)) {
    throw new ScanError(`${file}:${line}: ${what}: expected a number, got ${JSON.stringify(token)}`);
  }
  return v;
}

function integer(token, file, line, what) {
  const v = number(token, file, line, what);
  if (!Number.isInteger(v) || v < 0) {
    throw new ScanError(`${file}:${line}: ${what}: expected a non-negative integer, got ${token}`);
  }
  return v;
}

// [[refId, [sourceId, ...]], ...] in file order (scores dropped; sources in their listed order).
function readPair(file) {
  const lines = readLines(file);
  const content = [];
  lines.forEach((s, i) => { if (s.trim()) content.push([i + 1, s.trim().split(/\s+/)]); });
  if (!content.length) throw new ScanError(`${file}: empty; expected the number of reference views on line 1`);
  const [firstLine, first] = content[0];
  if (first.length !== 1) throw new ScanError(`${file}:${firstLine}: expected the number of reference views alone on the line`);
  const count = integer(first[0], file, firstLine, 'number of reference views');
  const body = content.slice(1);
  if (body.length !== 2 * count) {
    throw new ScanError(`${file}: line ${firstLine} announces ${count} reference view(s), the file has ${body.length} ` +
      `non-empty lines after it (expected ${2 * count}: an id line and a sources line each)`);
  }
  const entries = [];
  for (let k = 0; k < count; k++) {
    const [refLine, refTokens] = body[2 * k];
    const [srcLine, srcTokens] = body[2 * k + 1];
    if (refTokens.length !== 1) throw new ScanError(`${file}:${refLine}: expected one reference view id`);
    const ref = integer(refTokens[0], file, refLine, 'reference view id');
    const m = integer(srcTokens[0], file, srcLine, 'number of source views');
    if (srcTokens.length !== 1 + 2 * m) {
      throw new ScanError(`${file}:${srcLine}: announces ${m} source views, expected ${2 * m} values ` +
        `(id score pairs) after it, got ${srcTokens.length - 1}`);
    }
    const sources = [];
    for (let j = 0; j < m; j++) {
      sources.push(integer(srcTokens[1 + 2 * j], file, srcLine, `source view id #${j + 1}`));
      number(srcTokens[2 + 2 * j], file, srcLine, `score of source view #${j + 1}`);
    }
    entries.push([ref, sources]);
  }
  return entries;
}

function matrix(lines, file, first, rows, cols, what) {
  const m = [];
  for (let r = 0; r < rows; r++) {
    const i = first + r;
    const tokens = i < lines.length ? lines[i].trim().split(/\s+/).filter(Boolean) : [];
    if (tokens.length !== cols) {
      throw new ScanError(`${file}:${i + 1}: expected ${cols} numbers (row ${r + 1} of the ${what}), got ${tokens.length}`);
    }
    m.push(tokens.map((t) => number(t, file, i + 1, `${what} row ${r + 1}`)));
  }
  return m;
}

function keyword(lines, file, i, word) {
  const got = i < lines.length ? lines[i].trim() : undefined;
  if (got !== word) throw new ScanError(`${file}:${i + 1}: expected '${word}', got ${got === undefined ? 'end of file' : JSON.stringify(got)}`);
}

// {extrinsic 4x4 (world to camera), intrinsic 3x3, depthMin, depthInterval, depthNum?, depthMax?}
function readCam(file) {
  const lines = readLines(file);
  keyword(lines, file, 0, 'extrinsic');
  const E = matrix(lines, file, 1, 4, 4, 'extrinsic');
  keyword(lines, file, 6, 'intrinsic');
  const K = matrix(lines, file, 7, 3, 3, 'intrinsic');
  const tokens = lines.length > 11 ? lines[11].trim().split(/\s+/).filter(Boolean) : [];
  if (tokens.length < 2 || tokens.length > 4) {
    throw new ScanError(`${file}:12: expected 'DEPTH_MIN DEPTH_INTERVAL [DEPTH_NUM DEPTH_MAX]', got ${tokens.length} values`);
  }
  const cam = {
    extrinsic: E, intrinsic: K,
    depthMin: number(tokens[0], file, 12, 'DEPTH_MIN'),
    depthInterval: number(tokens[1], file, 12, 'DEPTH_INTERVAL'),
  };
  if (!(cam.depthMin > 0)) throw new ScanError(`${file}:12: DEPTH_MIN must be > 0, got ${tokens[0]}`);
  if (!(cam.depthInterval > 0)) throw new ScanError(`${file}:12: DEPTH_INTERVAL must be > 0, got ${tokens[1]}`);
  if (tokens.length >= 3) cam.depthNum = number(tokens[2], file, 12, 'DEPTH_NUM');
  if (tokens.length === 4) cam.depthMax = number(tokens[3], file, 12, 'DEPTH_MAX');
  return cam;
}

function camPath(scanDir, id) {
  return path.join(scanDir, 'cams', `${String(id).padStart(8, '0')}_cam.txt`);
}

function imagePath(scanDir, id) {
  const base = path.join(scanDir, 'images', String(id).padStart(8, '0'));
  for (const ext of ['.jpg', '.png']) if (fs.existsSync(base + ext)) return base + ext;
  throw new ScanError(`${base}.jpg: no such file (nor .png)`);
}

// Float32 (h, w), top row first, as a Pf file: little-endian (scale -1), rows bottom to top.
function writePfm(file, data, width, height) {
  const header = Buffer.from(`Pf\n${width} ${height}\n-1\n`, 'ascii');
  const body = Buffer.alloc(width * height * 4);
  for (let y = 0; y < height; y++) {
    const src = (height - 1 - y) * width;
    for (let x = 0; x < width; x++) body.writeFloatLE(data[src + x], (y * width + x) * 4);
  }
  fs.mkdirSync(path.dirname(file), { recursive: true });
  const tmp = `${file}.${process.pid}.tmp`;
  fs.writeFileSync(tmp, Buffer.concat([header, body]));
  fs.renameSync(tmp, file);
}

module.exports = { ScanError, readPair, readCam, camPath, imagePath, writePfm };

'use strict';
// A scan directory in the published (MVSNet) layout: images/{id:08d}.png|.jpg,
// cams/{id:08d}_cam.txt, pair.txt, read as ucsnet_deploy.formats.mvsnet reads it; cam files and
// PFM maps written as the Python runtime writes them. Errors name the file and the 1-based line.
//
// Convention: a cam file's extrinsic (4x4) maps world to camera, its intrinsic (3x3) belongs to
// the image beside it, pixel (0, 0) the centre of the top-left pixel; matrices are arrays of rows.

const fs = require('fs');
const path = require('path');
const { ScanError } = require('./errors');
const { writeFileAtomic } = require('./fsutil');
const { checkGeometry, fmtG } = require('./camera');

function readLines(file) {
  let text;
  try {
    text = fs.readFileSync(file, 'utf8');
  } catch (e) {
    throw new ScanError(`${file}: ${e.code === 'ENOENT' ? 'no such file' : `cannot read (${e.code})`}`);
  }
  // A UTF-8 byte-order mark (as Notepad writes one) is not part of line 1.
  return text.replace(/^\uFEFF/, '').split(/\r?\n/);
}

// A token as Python's repr() shows a str: in single quotes, or double where it holds a single
// quote and no double one; backslashes and non-printable characters escaped.
function pyStr(token) {
  const quote = token.includes("'") && !token.includes('"') ? '"' : "'";
  const body = [...token].map((ch) => {
    if (ch === '\\' || ch === quote) return `\\${ch}`;
    const code = ch.codePointAt(0);
    if (code >= 0x20 && code < 0x7f) return ch;
    if (code === 0x0a) return '\\n';
    if (code === 0x0d) return '\\r';
    if (code === 0x09) return '\\t';
    if (code < 0xa0) return `\\x${code.toString(16).padStart(2, '0')}`;
    return /[\p{L}\p{M}\p{N}\p{P}\p{S}]/u.test(ch) ? ch : code > 0xffff ? `\\U${code.toString(16).padStart(8, '0')}`
      : `\\u${code.toString(16).padStart(4, '0')}`;
  }).join('');
  return `${quote}${body}${quote}`;
}

// What formats/textfile.py parse_float reads (Python's float() on ASCII without '_', as C's
// strtod reads numbers): an optional sign, then decimal digits with an optional point and an
// optional exponent, or inf, infinity, nan in any case (read, then refused as not finite, as
// parse_float does). Not read: '1_000.5', '0x1', '0b1', '1e', '.', '', digits of other scripts.
const PY_DIGITS = '[0-9]+';
const PY_FLOAT = new RegExp(`^[+-]?(?:(?:${PY_DIGITS}(?:\\.(?:${PY_DIGITS})?)?|\\.${PY_DIGITS})(?:[eE][+-]?${PY_DIGITS})?` +
  '|inf|infinity|nan)$', 'i');
// What formats/textfile.py parse_int reads: an optional sign, ASCII digits.
const PY_INT = new RegExp(`^[+-]?${PY_DIGITS}$`);

// A finite number, read with parse_float's grammar (the same value: both round the decimal
// correctly to float64); messages as parse_float's.
function number(token, file, line, what) {
  if (token === undefined || !PY_FLOAT.test(token)) {
    throw new ScanError(`${file}:${line}: ${what}: expected a number, got ${token === undefined ? 'nothing' : pyStr(token)}`);
  }
  const v = Number(token);
  if (!Number.isFinite(v)) throw new ScanError(`${file}:${line}: ${what}: expected a finite number, got ${pyStr(token)}`);
  return v;
}

function integer(token, file, line, what) {
  // As Python's int() reads pair.txt: no '1e2', no '3.0', no '0x1'.
  if (token === undefined || !PY_INT.test(token)) {
    throw new ScanError(`${file}:${line}: ${what}: expected an integer, got ${token === undefined ? 'nothing' : pyStr(token)}`);
  }
  const v = Number(token);
  if (v < 0) throw new ScanError(`${file}:${line}: ${what}: expected a non-negative integer, got ${token}`);
  if (!Number.isSafeInteger(v)) {
    throw new ScanError(`${file}:${line}: ${what}: expected an integer below 2**53 (a view id), got ${token}`);
  }
  return v === 0 ? 0 : v;
}

// [[refId, [sourceId, ...], sourcesLine], ...] in file order (scores dropped; sources in their
// listed order; sourcesLine the 1-based line they are on). As formats/mvsnet.py, a view is a
// reference view once, and its sources are other views, each listed once.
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
  const seen = new Map();
  for (let k = 0; k < count; k++) {
    const [refLine, refTokens] = body[2 * k];
    const [srcLine, srcTokens] = body[2 * k + 1];
    if (refTokens.length !== 1) throw new ScanError(`${file}:${refLine}: expected one reference view id`);
    const ref = integer(refTokens[0], file, refLine, 'reference view id');
    if (seen.has(ref)) throw new ScanError(`${file}:${refLine}: view ${ref} is already a reference view on line ${seen.get(ref)}`);
    seen.set(ref, refLine);
    const m = integer(srcTokens[0], file, srcLine, 'number of source views');
    if (srcTokens.length !== 1 + 2 * m) {
      throw new ScanError(`${file}:${srcLine}: announces ${m} source views, expected ${2 * m} values ` +
        `(id score pairs) after it, got ${srcTokens.length - 1}`);
    }
    const sources = [];
    for (let j = 0; j < m; j++) {
      const sid = integer(srcTokens[1 + 2 * j], file, srcLine, `source view id #${j + 1}`);
      number(srcTokens[2 + 2 * j], file, srcLine, `score of source view ${sid}`);
      if (sid === ref) {
        throw new ScanError(`${file}:${srcLine}: view ${ref} is listed as its own source (#${j + 1}); a source must ` +
          'be another view');
      }
      if (sources.includes(sid)) throw new ScanError(`${file}:${srcLine}: source view ${sid} is listed twice for reference view ${ref}`);
      sources.push(sid);
    }
    entries.push([ref, sources, srcLine]);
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

// {extrinsic 4x4 (world to camera), intrinsic 3x3, depthMin, depthInterval, depthNum?, depthMax?,
// depthSource (file:line of the depth values), depthValues (how many the line has)}, checked as
// formats/mvsnet.py:read_cam checks it (a rigid extrinsic, a pinhole intrinsic: checkGeometry).
function readCam(file) {
  const lines = readLines(file);
  keyword(lines, file, 0, 'extrinsic');
  const E = matrix(lines, file, 1, 4, 4, 'extrinsic');
  if (!(E[3][0] === 0 && E[3][1] === 0 && E[3][2] === 0 && E[3][3] === 1)) {
    throw new ScanError(`${file}:5: the extrinsic is not rigid: expected its last row to be '0 0 0 1', ` +
      `got ${E[3].map((v) => fmtG(v)).join(' ')}`);
  }
  keyword(lines, file, 6, 'intrinsic');
  const K = matrix(lines, file, 7, 3, 3, 'intrinsic');
  if (!(K[2][0] === 0 && K[2][1] === 0 && K[2][2] === 1)) {
    throw new ScanError(`${file}:10: expected the intrinsic's last row to be '0 0 1', got ${K[2].map((v) => fmtG(v)).join(' ')}`);
  }
  checkGeometry(E, K, `${file}:2 (extrinsic, lines 2-5)`, `${file}:8 (intrinsic, lines 8-10)`);
  const tokens = lines.length > 11 ? lines[11].trim().split(/\s+/).filter(Boolean) : [];
  if (tokens.length < 2 || tokens.length > 4) {
    throw new ScanError(`${file}:12: expected 'DEPTH_MIN DEPTH_INTERVAL [DEPTH_NUM DEPTH_MAX]', got ${tokens.length} values`);
  }
  const cam = {
    extrinsic: E, intrinsic: K,
    depthMin: number(tokens[0], file, 12, 'DEPTH_MIN'),
    depthInterval: number(tokens[1], file, 12, 'DEPTH_INTERVAL'),
    depthSource: `${file}:12`, depthValues: tokens.length,
  };
  if (!(cam.depthMin > 0)) throw new ScanError(`${file}:12: DEPTH_MIN must be > 0, got ${tokens[0]}`);
  if (!(cam.depthInterval > 0)) throw new ScanError(`${file}:12: DEPTH_INTERVAL must be > 0, got ${tokens[1]}`);
  if (tokens.length >= 3) {
    cam.depthNum = number(tokens[2], file, 12, 'DEPTH_NUM');
    if (!Number.isInteger(cam.depthNum) || cam.depthNum < 1) {
      throw new ScanError(`${file}:12: DEPTH_NUM must be a positive integer, got ${tokens[2]}`);
    }
  }
  if (tokens.length === 4) {
    cam.depthMax = number(tokens[3], file, 12, 'DEPTH_MAX');
    if (!(cam.depthMax > cam.depthMin)) {
      throw new ScanError(`${file}:12: DEPTH_MAX (${tokens[3]}) must be greater than DEPTH_MIN (${tokens[0]})`);
    }
  }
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

// A float64 as Python's repr() writes it: the shortest digits that read back to the same value
// (ECMAScript's Number-to-String picks the same digits), in repr's layout: '1.0' not '1',
// exponent form below 1e-4 and from 1e16 on, with at least two exponent digits ('1e-05').
function pythonRepr(x) {
  if (Number.isNaN(x)) return 'nan';
  if (!Number.isFinite(x)) return x > 0 ? 'inf' : '-inf';
  if (x === 0) return Object.is(x, -0) ? '-0.0' : '0.0';
  const sign = x < 0 ? '-' : '';
  const [mantissa, expText] = String(Math.abs(x)).split('e');
  const [whole, fraction = ''] = mantissa.split('.');
  let digits = whole + fraction;
  // exp: the power of ten of the first significant digit.
  let exp = Number(expText || 0) + whole.length - 1;
  const zeros = /^0*/.exec(digits)[0].length;
  digits = digits.slice(zeros).replace(/0+$/, '');
  exp -= zeros;
  if (exp < -4 || exp >= 16) {
    const m = digits.length > 1 ? `${digits[0]}.${digits.slice(1)}` : digits;
    return `${sign}${m}e${exp < 0 ? '-' : '+'}${String(Math.abs(exp)).padStart(2, '0')}`;
  }
  if (exp < 0) return `${sign}0.${'0'.repeat(-exp - 1)}${digits}`;
  if (digits.length <= exp + 1) return `${sign}${digits.padEnd(exp + 1, '0')}.0`;
  return `${sign}${digits.slice(0, exp + 1)}.${digits.slice(exp + 1)}`;
}

// A camera (readCam's object) in the layout readCam reads and formats/mvsnet.py:write_cam writes,
// with the same text: reading the file back gives the same float64 values.
function camText(cam) {
  if (cam.depthMax !== undefined && cam.depthNum === undefined) {
    throw new Error('a camera with depthMax needs depthNum too (the file\'s 4-value form)');
  }
  const row = (r) => r.map(pythonRepr).join(' ');
  const depth = [pythonRepr(cam.depthMin), pythonRepr(cam.depthInterval)];
  if (cam.depthNum !== undefined) depth.push(String(Math.trunc(cam.depthNum)));
  if (cam.depthMax !== undefined) depth.push(pythonRepr(cam.depthMax));
  return ['extrinsic', ...cam.extrinsic.map(row), '', 'intrinsic', ...cam.intrinsic.map(row), '', depth.join(' ')]
    .join('\n') + '\n';
}

function writeCam(file, cam) {
  writeFileAtomic(file, camText(cam));
}

// Float32 (h, w), top row first, as a Pf file: little-endian (scale -1), rows bottom to top.
function writePfm(file, data, width, height) {
  const header = Buffer.from(`Pf\n${width} ${height}\n-1\n`, 'ascii');
  const body = Buffer.alloc(width * height * 4);
  for (let y = 0; y < height; y++) {
    const src = (height - 1 - y) * width;
    for (let x = 0; x < width; x++) body.writeFloatLE(data[src + x], (y * width + x) * 4);
  }
  writeFileAtomic(file, Buffer.concat([header, body]));
}

module.exports = { ScanError, number, integer, readPair, readCam, camPath, imagePath, pythonRepr, camText, writeCam, writePfm };

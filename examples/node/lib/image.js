'use strict';
// Images as the published evaluation prepares them: RGB float32 = 8-bit value / 255, then resized
// to the network size (each side floored to a multiple of 32, after scaling down to the maximum
// size), bilinear like OpenCV's cv2.resize on a float32 image.
//
// PNG decodes bit-identically to OpenCV. JPEG does not: jpeg-js and OpenCV's libjpeg-turbo differ
// in chroma upsampling and IDCT (measured: 86 % of the values of a synthetic scan, by up to 29
// grey levels; the depth by 1.7 % at the 99th percentile). Use PNG scans for parity with Python.

const fs = require('fs');
const zlib = require('zlib');
const { PNG } = require('pngjs');
const jpeg = require('jpeg-js');
const { ScanError } = require('./errors');
const { writeFileAtomic } = require('./fsutil');

const f32 = Math.fround;
// Images above this many pixels are refused from their header, before decoding: ucs-run's
// --max-pixels default (formats/images.py DEFAULT_MAX_PIXELS). A few bytes of PNG can declare
// 24000x24000, which the decoders would allocate gigabytes for.
const MAX_PIXELS = 250000000;
const PNG_SIGNATURE = Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]);
// Channels per PNG colour type (IHDR), and the Adam7 passes (x0, y0, dx, dy) of an interlaced PNG.
const PNG_CHANNELS = { 0: 1, 2: 3, 3: 1, 4: 2, 6: 4 };
const ADAM7 = [[0, 0, 8, 8], [4, 0, 8, 8], [0, 4, 4, 8], [2, 0, 4, 4], [0, 2, 2, 4], [1, 0, 2, 2], [0, 1, 1, 2]];

// [width, height] from a PNG's IHDR or a JPEG's first start-of-frame marker, without decoding
// (formats/images.py image_size); null where the header does not say.
function headerSize(buf) {
  if (buf.length >= 24 && buf.subarray(0, 8).equals(PNG_SIGNATURE) && buf.toString('latin1', 12, 16) === 'IHDR') {
    return [buf.readUInt32BE(16), buf.readUInt32BE(20)];
  }
  if (buf.length < 4 || buf[0] !== 0xff || buf[1] !== 0xd8) return null;
  let i = 2;
  while (i < buf.length) {
    while (i < buf.length && buf[i] !== 0xff) i++;
    while (i < buf.length && buf[i] === 0xff) i++;
    if (i >= buf.length) return null;
    const marker = buf[i++];
    if (marker === 0xd8 || marker === 0x01 || (marker >= 0xd0 && marker <= 0xd7)) continue;
    if (i + 2 > buf.length) return null;
    const length = buf.readUInt16BE(i);
    // SOF0-SOF15 but DHT (c4), JPG (c8) and DAC (cc): precision, height, width.
    if (marker >= 0xc0 && marker <= 0xcf && ![0xc4, 0xc8, 0xcc].includes(marker)) {
      return i + 7 <= buf.length ? [buf.readUInt16BE(i + 5), buf.readUInt16BE(i + 3)] : null;
    }
    i += length;
  }
  return null;
}

function checkPixels(file, size) {
  if (size && size[0] * size[1] > MAX_PIXELS) {
    const n = size[0] * size[1];
    throw new ScanError(`${file}: image is ${size[0]}x${size[1]} (${n} pixels, ${+(n / 1e6).toPrecision(3)} megapixels), ` +
      `above the limit of ${MAX_PIXELS} pixels (ucs-run's --max-pixels default): refused before decoding`);
  }
}

// A PNG whose compressed image data ends before the last row that its header declares: pngjs
// would decode it with the missing rows black, OpenCV (and so ucs-run) refuses it ("Not enough
// image data"). The data is inflated once here to count it; a file whose chunks or data do not
// parse is left to pngjs to refuse.
function checkPngData(buf, file) {
  let width = 0, height = 0, depth = 0, channels = 0, interlace = 0;
  const idat = [];
  for (let i = 8; i + 8 <= buf.length;) {
    const length = buf.readUInt32BE(i), type = buf.toString('latin1', i + 4, i + 8);
    if (i + 12 + length > buf.length) break;
    if (type === 'IHDR' && length >= 13) {
      width = buf.readUInt32BE(i + 8);
      height = buf.readUInt32BE(i + 12);
      depth = buf[i + 16];
      channels = PNG_CHANNELS[buf[i + 17]] || 0;
      interlace = buf[i + 20];
    } else if (type === 'IDAT') {
      idat.push(buf.subarray(i + 8, i + 8 + length));
    } else if (type === 'IEND') {
      break;
    }
    i += 12 + length;
  }
  if (!width || !height || !depth || !channels || !idat.length) return;
  const rowBytes = (w) => Math.ceil((w * channels * depth) / 8) + 1;  // a filter byte first
  let expected = 0;
  if (interlace) {
    for (const [x0, y0, dx, dy] of ADAM7) {
      const w = Math.ceil((width - x0) / dx), h = Math.ceil((height - y0) / dy);
      if (w > 0 && h > 0) expected += h * rowBytes(w);
    }
  } else {
    expected = height * rowBytes(width);
  }
  let got;
  try {
    // A stream cut short returns what it holds (no 'unexpected end of file'); more than the
    // image needs is not counted.
    got = zlib.inflateSync(Buffer.concat(idat), { finishFlush: zlib.constants.Z_SYNC_FLUSH, maxOutputLength: expected })
      .length;
  } catch (_) {
    return;  // more data than the image needs (ERR_BUFFER_TOO_LARGE), or none that inflates: pngjs's to name
  }
  if (got < expected) {
    const rows = interlace ? '' : `, rows for ${Math.floor(got / rowBytes(width))} of its ${height}`;
    throw new ScanError(`${file}: not enough image data: the header declares ${width}x${height}, the compressed data ` +
      `holds ${got} of the ${expected} bytes${rows} (a truncated or damaged PNG)`);
  }
}

// {width, height, data: Float32Array (h, w, 3) channels last, in [0, 1]}
function loadImage(file) {
  let buf;
  try {
    buf = fs.readFileSync(file);
  } catch (e) {
    throw new ScanError(`${file}: cannot read (${e.code})`);
  }
  checkPixels(file, headerSize(buf));
  if (/\.png$/i.test(file) && buf.subarray(0, 8).equals(PNG_SIGNATURE)) checkPngData(buf, file);
  let decoded;
  try {
    if (/\.png$/i.test(file)) decoded = PNG.sync.read(buf);
    else decoded = jpeg.decode(buf, { useTArray: true, formatAsRGBA: true });
  } catch (e) {
    throw new ScanError(`${file}: not a readable image (${e.message})`);
  }
  const { width, height } = decoded;
  const rgba = decoded.data;
  if (rgba.length !== width * height * 4 || (decoded.depth && decoded.depth !== 8)) {
    throw new ScanError(`${file}: expected an 8-bit image`);
  }
  const data = new Float32Array(width * height * 3);
  for (let i = 0, j = 0; i < rgba.length; i += 4) {
    // float32 division of exact integers: the double quotient rounded to float32 is the same.
    data[j++] = f32(rgba[i] / 255);
    data[j++] = f32(rgba[i + 1] / 255);
    data[j++] = f32(rgba[i + 2] / 255);
  }
  return { width, height, data };
}

// The published rule (ucsnet_deploy.runtime.scan.network_size): scale an image that exceeds the
// maximum by maxH / h, or by maxW / w where that still leaves it too wide; then floor each side
// to a multiple of `multiple`.
function networkSize(width, height, maxWidth, maxHeight, multiple, source) {
  let scale = 1.0;
  if (width > maxWidth || height > maxHeight) {
    scale = maxHeight / height;
    if (scale * width > maxWidth) scale = maxWidth / width;
  }
  const newW = Math.floor(scale * width / multiple) * multiple;
  const newH = Math.floor(scale * height / multiple) * multiple;
  if (newW < multiple || newH < multiple) {
    throw new ScanError(`${source}: image ${width}x${height} is too small for the network after resizing ` +
      `(max ${maxWidth}x${maxHeight}): ${newW}x${newH}, each side must be at least ${multiple}`);
  }
  return [newW, newH];
}

// Source taps and weights of one axis, as OpenCV's INTER_LINEAR computes them: half-pixel
// centres, the position rounded to float32, taps clamped to the edge.
function axisTaps(dst, src) {
  const scale = src / dst;
  const i0 = new Int32Array(dst), i1 = new Int32Array(dst), w1 = new Float32Array(dst);
  for (let d = 0; d < dst; d++) {
    let f = f32((d + 0.5) * scale - 0.5);
    let s = Math.floor(f);
    f = f32(f - s);
    if (s < 0) { f = 0; s = 0; }
    if (s >= src - 1) { f = 0; s = src - 1; }
    i0[d] = s;
    i1[d] = Math.min(s + 1, src - 1);
    w1[d] = f;
  }
  return { i0, i1, w1 };
}

// Bilinear resize of a float32 (h, w, 3) image; the identity when the size is unchanged (as
// cv2.resize). Horizontal pass, then vertical, in float32.
function resizeBilinear(img, newW, newH) {
  const { width: w, height: h, data } = img;
  if (newW === w && newH === h) return img;
  const tx = axisTaps(newW, w), ty = axisTaps(newH, h);
  const rows = new Float32Array(h * newW * 3);
  for (let y = 0; y < h; y++) {
    for (let x = 0; x < newW; x++) {
      const a = (y * w + tx.i0[x]) * 3, b = (y * w + tx.i1[x]) * 3;
      const wb = tx.w1[x], wa = f32(1 - wb);
      for (let c = 0; c < 3; c++) rows[(y * newW + x) * 3 + c] = f32(f32(data[a + c] * wa) + f32(data[b + c] * wb));
    }
  }
  const out = new Float32Array(newH * newW * 3);
  for (let y = 0; y < newH; y++) {
    const a = ty.i0[y] * newW * 3, b = ty.i1[y] * newW * 3;
    const wb = ty.w1[y], wa = f32(1 - wb);
    for (let i = 0; i < newW * 3; i++) out[y * newW * 3 + i] = f32(f32(rows[a + i] * wa) + f32(rows[b + i] * wb));
  }
  return { width: newW, height: newH, data: out };
}

// NumPy's rint: halves to even.
function rint(v) {
  const r = Math.round(v);
  return r - v === 0.5 && r % 2 !== 0 ? r - 1 : r;
}

// The processed image as the Python runtime keeps it for fusion colours:
// clip(rint(image * 255), 0, 255) as 8-bit, the product in float32 (NumPy's float32 * int).
// Written as an RGB PNG, lossless, so that a reader gets these exact values back.
function writePng(file, img) {
  const { width, height, data } = img;
  const rgba = Buffer.alloc(width * height * 4);
  for (let i = 0, j = 0; i < data.length; i += 3) {
    for (let c = 0; c < 3; c++) rgba[j++] = Math.min(255, Math.max(0, rint(f32(data[i + c] * 255))));
    rgba[j++] = 255;
  }
  writeFileAtomic(file, PNG.sync.write({ width, height, data: rgba }, { colorType: 2 }));
}

module.exports = { loadImage, networkSize, resizeBilinear, writePng };

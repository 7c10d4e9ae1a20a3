'use strict';
// EXPORT_DIR/manifest.json read and checked as the Python runtime reads it: the keys and values
// that common/manifest.py (load_manifest, read_manifest, file_in_export, portable_graph) and
// common/config.py (UCSNetConfig.validate) accept, and no others; the portable graph a plain file
// of the export folder with the manifest's sha256; and, once loaded, the graph's inputs and
// outputs those run.js feeds and reads. Each refusal is a UcsError naming manifest.json's key (or
// the graph file) and what was expected.
//
// The split graphs (graphs.*) are not read here, since run.js does not run them: their entries
// are checked (an object with a file name inside the export and a sha256), not their bytes.

const crypto = require('crypto');
const fs = require('fs');
const path = require('path');
const { UcsError } = require('./errors');

const MANIFEST_NAME = 'manifest.json';
const FORMAT = 'ucsnet-deploy/export';
const FORMAT_VERSION = 1;
const GRAPH_NAMES = ['feature', 'stage1', 'stage2', 'stage3'];
// A manifest is a few kilobytes; a larger file is not read whole (common/manifest.py).
const MAX_MANIFEST_BYTES = 16 * 2 ** 20;
// Every setting of common/config.py's UCSNetConfig, which the exporter writes under 'model'.
const MODEL_KEYS = ['planes', 'interval_scale', 'feature_base_channels', 'regularization_base_channels', 'sampling',
  'feature_channels', 'feature_scales', 'depth_interval_factor', 'size_multiple'];
const SAMPLING_CONVENTIONS = ['align_corners', 'half_pixel'];
const MAX_PLANES = 512;
const INTERVAL_SCALE_RANGE = [0.01, 100.0];
const FEATURE_SCALES = [4, 2, 1];
// What run.js feeds the portable graph, and the maps it reads from it (common/names.py).
const FEEDS = ['images', 'projections', 'depth_range'];
const OUTPUTS = ['_stage1', '_stage2', ''].flatMap((s) => ['depth', 'confidence', 'interval'].map((k) => `${k}${s}`));

const isObject = (v) => v !== null && typeof v === 'object' && !Array.isArray(v);
const isInt = (v) => typeof v === 'number' && Number.isInteger(v);
const sameList = (a, b) => Array.isArray(a) && a.length === b.length && a.every((v, i) => v === b[i]);
// A value as the message shows it, short.
const shown = (v) => {
  const text = v === undefined ? 'nothing' : JSON.stringify(v);
  return text.length > 80 ? `${text.slice(0, 77)}...` : text;
};

function sha256(file) {
  return crypto.createHash('sha256').update(fs.readFileSync(file)).digest('hex');
}

// The manifest's JSON, refused where it is not a file of at most MAX_MANIFEST_BYTES in UTF-8
// JSON (the 1-based line of a syntax error) whose top level is an object of the right format.
function loadManifest(exportDir) {
  const mpath = path.join(exportDir, MANIFEST_NAME);
  let stat;
  try {
    stat = fs.statSync(exportDir);
  } catch (_) {
    stat = null;
  }
  if (!stat || !stat.isDirectory()) throw new UcsError(`${exportDir}: no such export directory`);
  try {
    stat = fs.statSync(mpath);
  } catch (e) {
    if (e.code !== 'ENOENT') throw new UcsError(`${mpath}: cannot read (${e.code})`);
    throw new UcsError(`${mpath}: missing; expected the manifest written by ucs-export`);
  }
  if (!stat.isFile()) throw new UcsError(`${mpath}: not a file; expected the manifest written by ucs-export`);
  if (stat.size > MAX_MANIFEST_BYTES) {
    throw new UcsError(`${mpath}: ${stat.size} bytes; a manifest written by ucs-export has a few kilobytes ` +
      `(at most ${MAX_MANIFEST_BYTES / 2 ** 20} MiB are read)`);
  }
  let text;
  try {
    text = new TextDecoder('utf-8', { fatal: true }).decode(fs.readFileSync(mpath)).replace(/^\uFEFF/, '');
  } catch (e) {
    throw new UcsError(`${mpath}: cannot read (${e.code || 'not UTF-8 text'})`);
  }
  let manifest;
  try {
    manifest = JSON.parse(text);
  } catch (e) {
    if (e instanceof RangeError) throw new UcsError(`${mpath}: nested too deeply to be a manifest written by ucs-export`);
    const at = /position (\d+)/.exec(e.message);
    const line = at ? text.slice(0, Number(at[1])).split('\n').length : null;
    throw new UcsError(`${mpath}${line ? `:${line}` : ''}: not valid JSON (${e.message.split('\n')[0]})`);
  }
  if (!isObject(manifest)) {
    const kind = manifest === null ? 'null' : Array.isArray(manifest) ? 'a list' : typeof manifest;
    throw new UcsError(`${mpath}: key 'format': expected '${FORMAT}', got ${kind}: the manifest is not an object`);
  }
  if (manifest.format !== FORMAT) throw new UcsError(`${mpath}: key 'format': expected '${FORMAT}', got ${shown(manifest.format)}`);
  return { manifest, mpath };
}

// UCSNetConfig.validate's rules, each refusal naming its key 'model.<name>'.
function checkModel(model, mpath) {
  const bad = (key, expected, got) => new UcsError(`${mpath}: key 'model.${key}': expected ${expected}, got ${shown(got)}`);
  const missing = MODEL_KEYS.filter((k) => !(k in model));
  if (missing.length) {
    throw new UcsError(`${mpath}: key 'model.${missing[0]}': missing; the exporter writes every setting of the ` +
      `configuration (${missing.length} missing: ${missing.slice(0, 5).join(', ')})`);
  }
  const { planes } = model;
  if (!Array.isArray(planes) || planes.length !== 3) throw bad('planes', '3 values (one per stage)', planes);
  if (!planes.every((p) => isInt(p) && p >= 8 && p % 8 === 0 && p <= MAX_PLANES)) {
    throw bad('planes', `a positive multiple of 8 planes per stage (the 3D U-Net halves the volume three times), at ` +
      `most ${MAX_PLANES}`, planes);
  }
  const s = model.interval_scale;
  if (typeof s !== 'number' || !(s >= INTERVAL_SCALE_RANGE[0] && s <= INTERVAL_SCALE_RANGE[1])) {
    throw bad('interval_scale', `a number from ${INTERVAL_SCALE_RANGE[0]} to ${INTERVAL_SCALE_RANGE[1]} (lambda; ` +
      'published: 1.5)', s);
  }
  const f = model.depth_interval_factor;
  if (typeof f !== 'number' || !Number.isFinite(f) || !(f > 0)) {
    throw bad('depth_interval_factor', 'a finite number > 0 (published: 1.06 * 191.5)', f);
  }
  const m = model.size_multiple;
  if (!isInt(m) || m < 32 || m % 32 !== 0) {
    throw bad('size_multiple', 'a positive multiple of 32 (stage 1 is at 1/4 size and its 3D U-Net halves it three ' +
      'times)', m);
  }
  if (!sameList(model.feature_scales, FEATURE_SCALES)) {
    throw bad('feature_scales', '[4, 2, 1] (the network\'s stages are at 1/4, 1/2 and full size)', model.feature_scales);
  }
  const b = model.feature_base_channels;
  const channels = typeof b === 'number' ? [4 * b, 2 * b, b] : null;
  if (channels === null || !sameList(model.feature_channels, channels)) {
    throw bad('feature_channels', channels ? `${JSON.stringify(channels)} (with feature_base_channels ${b})`
      : 'the channels of feature_base_channels (a number)', model.feature_channels);
  }
  if (!SAMPLING_CONVENTIONS.includes(model.sampling)) {
    throw bad('sampling', `one of ${SAMPLING_CONVENTIONS.join(', ')}`, model.sampling);
  }
}

// EXPORT_DIR/name for the manifest's key `key`, as common/manifest.py's file_in_export accepts it
// (relative, no NUL, inside the export folder once links are resolved); with `plain`, also a
// plain file name (no folder, no separator), as the portable graph is written.
function fileInExport(exportDir, name, key, mpath, plain) {
  const refuse = (why) => new UcsError(`${mpath}: key '${key}': ${shown(name)} is not a file name inside the export ` +
    `folder${why ? ` (${why})` : ''}`);
  if (typeof name !== 'string' || !name || name.includes('\0') || path.isAbsolute(name)) throw refuse();
  if (plain && (/[/\\]/.test(name) || name === '.' || name === '..')) throw refuse('expected a plain file name');
  const file = path.join(exportDir, name);
  let real, root;
  try {
    root = fs.realpathSync(exportDir);
    real = fs.realpathSync(file);
  } catch (e) {
    if (e.code === 'ENOENT') {
      // A dangling link leads somewhere too: refused where it would lead out.
      let target = null;
      try { target = fs.readlinkSync(file); } catch (_) { /* not a link: simply missing */ }
      if (target !== null) throw refuse(`a link to ${target}, which does not exist`);
      return file;
    }
    throw refuse(e.code === 'ELOOP' ? 'a link loop' : e.code);
  }
  const rel = path.relative(root, real);
  if (!rel || rel.startsWith('..') || path.isAbsolute(rel)) {
    throw refuse(rel ? `a link to ${real}, outside the export` : 'the export folder itself');
  }
  return file;
}

// The portable graph's entry: `portable.file` a file inside the export with `portable.sha256`;
// `portable.inputs` and `portable.outputs`, where given, lists of {name}.
function portableGraph(manifest, exportDir, mpath) {
  const section = manifest.portable;
  if (!isObject(section) || typeof section.file !== 'string') {
    throw new UcsError(`${mpath}: key 'portable': missing; this export has no portable graph (export again with ` +
      'ucs-export --portable)');
  }
  const graph = fileInExport(exportDir, section.file, 'portable.file', mpath, true);
  let stat;
  try {
    stat = fs.statSync(graph);
  } catch (_) {
    throw new UcsError(`${graph}: missing; the manifest names the portable graph in this file (key 'portable.file')`);
  }
  if (!stat.isFile()) throw new UcsError(`${mpath}: key 'portable.file': ${shown(section.file)} is not a file`);
  for (const key of ['inputs', 'outputs']) {
    const list = section[key];
    if (list !== undefined && !(Array.isArray(list) && list.every((e) => isObject(e) && typeof e.name === 'string'))) {
      throw new UcsError(`${mpath}: key 'portable.${key}': expected a list of objects with a 'name', got ${shown(list)}`);
    }
  }
  if (typeof section.sha256 !== 'string') {
    throw new UcsError(`${mpath}: key 'portable.sha256': expected the graph's sha256 (a string), got ${shown(section.sha256)}`);
  }
  const digest = sha256(graph);
  if (digest !== section.sha256) {
    throw new UcsError(`${graph}: does not match the manifest's key 'portable.sha256' (sha256 ${digest.slice(0, 12)}..., ` +
      `it says ${section.sha256.slice(0, 12)}...): truncated, modified or from another export`);
  }
  return graph;
}

// {manifest, graph, manifestSha256} of EXPORT_DIR, every key run.js or the Python reader relies on
// checked first.
function readExport(exportDir) {
  const { manifest, mpath } = loadManifest(exportDir);
  const version = manifest.format_version;
  if (!isInt(version) || version !== FORMAT_VERSION) {
    throw new UcsError(`${mpath}: key 'format_version': expected ${FORMAT_VERSION}, got ${shown(version)}`);
  }
  for (const key of ['model', 'graphs']) {
    if (!isObject(manifest[key])) throw new UcsError(`${mpath}: key '${key}': missing or not an object`);
  }
  checkModel(manifest.model, mpath);
  for (const name of GRAPH_NAMES) {
    const g = manifest.graphs[name];
    if (!isObject(g) || typeof g.file !== 'string' || typeof g.sha256 !== 'string') {
      throw new UcsError(`${mpath}: key 'graphs.${name}': expected an object with 'file' and 'sha256'`);
    }
    fileInExport(exportDir, g.file, `graphs.${name}.file`, mpath, false);
  }
  const graph = portableGraph(manifest, exportDir, mpath);
  return { manifest, graph, manifestSha256: sha256(mpath) };
}

// The loaded graph (an onnxruntime-node session) takes exactly the feeds run.js gives and has
// every map it reads; its inputs are those the manifest's portable.inputs lists (as
// backends/onnxruntime.py check_inputs), in order.
function checkGraphNames(session, graph, manifest) {
  const inputs = [...session.inputNames], outputs = [...session.outputNames];
  const list = (names) => names.join(', ') || 'none';
  if (inputs.length !== FEEDS.length || !FEEDS.every((n) => inputs.includes(n))) {
    throw new UcsError(`${graph}: takes inputs ${list(inputs)}, expected ${list(FEEDS)}: not the portable graph of ` +
      'ucs-export --portable (ucsnet.onnx)');
  }
  const absent = OUTPUTS.filter((n) => !outputs.includes(n));
  if (absent.length) {
    throw new UcsError(`${graph}: has no output ${list(absent)} (it has ${list(outputs)}): not the portable graph of ` +
      'ucs-export --portable (ucsnet.onnx)');
  }
  const declared = (manifest.portable.inputs || []).map((i) => i.name);
  if (declared.length && !sameList(declared, inputs)) {
    throw new UcsError(`${graph}: inputs ${list(inputs)} do not match the manifest's key 'portable.inputs' (${list(declared)})`);
  }
}

module.exports = { readExport, checkGraphNames, FEEDS, OUTPUTS, MANIFEST_NAME };

#!/usr/bin/env node
'use strict';
// Depth maps of a scan from a UCS-Net portable export, in Node.js with onnxruntime-node.
//
//   node run.js EXPORT_DIR SCAN_DIR OUT_DIR [--views 5] [--ref ID | --all]
//               [--max-size 1600x1184] [--threads N] [--use-depth-max]
//
// EXPORT_DIR is written by `ucs-export CHECKPOINT --out EXPORT_DIR --portable`; its manifest.json
// names the graph (portable.file), its inputs and outputs, and the configuration (model.*) this
// script reads instead of repeating. For every reference view: read its image and those of its
// first views-1 sources in pair.txt, resize them by the published rule, compute the relative
// projections on the host (lib/camera.js), run ucsnet.onnx once, and write
// OUT_DIR/{depth,confidence,interval}/<id 8 digits>{,_stage1,_stage2}.pfm.

const crypto = require('crypto');
const fs = require('fs');
const path = require('path');
const ort = require('onnxruntime-node');

const { ScanError, readPair, readCam, camPath, imagePath, writePfm } = require('./lib/scan');
const { loadImage, networkSize, resizeBilinear } = require('./lib/image');
const { relativeProjections } = require('./lib/camera');

const FORMAT = 'ucsnet-deploy/export';
const MAPS = ['depth', 'confidence', 'interval'];
const STAGE_SUFFIXES = ['_stage1', '_stage2', ''];

class UsageError extends Error {}

function parseArgs(argv) {
  const opts = { views: 5, ref: null, all: false, maxWidth: 1600, maxHeight: 1184, threads: 0, useDepthMax: false };
  const positional = [];
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    const value = () => {
      if (i + 1 >= argv.length) throw new UsageError(`${a}: expected a value`);
      return argv[++i];
    };
    const int = (text, min) => {
      const v = Number(text);
      if (!Number.isInteger(v) || v < min) throw new UsageError(`${a} ${text}: expected an integer >= ${min}`);
      return v;
    };
    if (a === '--views') opts.views = int(value(), 2);
    else if (a === '--ref') opts.ref = int(value(), 0);
    else if (a === '--all') opts.all = true;
    else if (a === '--threads') opts.threads = int(value(), 1);
    else if (a === '--use-depth-max') opts.useDepthMax = true;
    else if (a === '--max-size') {
      const m = /^(\d+)x(\d+)$/i.exec(value());
      if (!m) throw new UsageError(`--max-size: expected WIDTHxHEIGHT such as 1600x1184`);
      [opts.maxWidth, opts.maxHeight] = [Number(m[1]), Number(m[2])];
    } else if (a === '-h' || a === '--help') throw new UsageError('');
    else if (a.startsWith('--')) throw new UsageError(`${a}: unknown option`);
    else positional.push(a);
  }
  if (positional.length !== 3) throw new UsageError('expected EXPORT_DIR SCAN_DIR OUT_DIR');
  if (opts.ref !== null && opts.all) throw new UsageError('--ref and --all: give one of them');
  [opts.exportDir, opts.scanDir, opts.outDir] = positional;
  return opts;
}

function sha256(file) {
  return crypto.createHash('sha256').update(fs.readFileSync(file)).digest('hex');
}

function readExport(exportDir) {
  const mpath = path.join(exportDir, 'manifest.json');
  let manifest;
  try {
    manifest = JSON.parse(fs.readFileSync(mpath, 'utf8'));
  } catch (e) {
    throw new ScanError(`${mpath}: ${e.code === 'ENOENT' ? 'missing; expected the manifest written by ucs-export' : e.message}`);
  }
  if (manifest.format !== FORMAT) throw new ScanError(`${mpath}: key 'format': expected '${FORMAT}', got ${JSON.stringify(manifest.format)}`);
  const portable = manifest.portable;
  if (!portable || typeof portable.file !== 'string') {
    throw new ScanError(`${mpath}: key 'portable': missing; export again with ucs-export --portable`);
  }
  const graph = path.join(exportDir, portable.file);
  if (!fs.existsSync(graph)) throw new ScanError(`${graph}: missing; the manifest names the portable graph in this file`);
  if (sha256(graph) !== portable.sha256) {
    throw new ScanError(`${graph}: does not match the manifest's key 'portable.sha256': truncated, modified or from another export`);
  }
  return { manifest, graph };
}

// Reads, resizes and stacks the views' images as (N, 3, H, W); returns the scaled intrinsics too.
function prepareViews(scanDir, ids, opts, model) {
  const cams = [], planes = [];
  let size = null, first = null;
  for (const id of ids) {
    const cam = readCam(camPath(scanDir, id));
    const file = imagePath(scanDir, id);
    const img = loadImage(file);
    if (first === null) first = { w: img.width, h: img.height, file };
    else if (img.width !== first.w || img.height !== first.h) {
      throw new ScanError(`${file}: image is ${img.width}x${img.height}, but ${first.file} is ${first.w}x${first.h}; ` +
        'all views of a scan must be the same size');
    }
    const [newW, newH] = networkSize(img.width, img.height, opts.maxWidth, opts.maxHeight, model.size_multiple, file);
    const resized = resizeBilinear(img, newW, newH);
    const K = cam.intrinsic.map((r) => r.slice());
    K[0] = K[0].map((v) => v * (newW / img.width));
    K[1] = K[1].map((v) => v * (newH / img.height));
    cams.push({ ...cam, intrinsic: K });
    planes.push(resized);
    size = [newW, newH];
  }
  const [W, H] = size;
  const images = new Float32Array(ids.length * 3 * H * W);
  planes.forEach((img, v) => {
    const base = v * 3 * H * W;
    for (let i = 0; i < H * W; i++) {
      for (let c = 0; c < 3; c++) images[base + c * H * W + i] = img.data[i * 3 + c];
    }
  });
  return { images, cams, W, H };
}

async function main(argv) {
  const opts = parseArgs(argv);
  const { manifest, graph } = readExport(opts.exportDir);
  const model = manifest.model;
  const pairs = readPair(path.join(opts.scanDir, 'pair.txt'));
  let todo = pairs;
  if (opts.ref !== null) {
    todo = pairs.filter(([ref]) => ref === opts.ref);
    if (!todo.length) throw new ScanError(`${path.join(opts.scanDir, 'pair.txt')}: view ${opts.ref} is not a reference view`);
  } else if (!opts.all) {
    todo = pairs.slice(0, 1);
  }
  const sessionOptions = { graphOptimizationLevel: 'all', executionMode: 'sequential', enableCpuMemArena: false };
  if (opts.threads) Object.assign(sessionOptions, { intraOpNumThreads: opts.threads, interOpNumThreads: 1 });
  const session = await ort.InferenceSession.create(graph, sessionOptions);

  for (const [ref, allSources] of todo) {
    const sources = allSources.slice(0, opts.views - 1);
    if (!sources.length) throw new ScanError(`${path.join(opts.scanDir, 'pair.txt')}: view ${ref} has no source view`);
    if (sources.length < opts.views - 1) {
      console.error(`note: view ${ref}: ${sources.length} sources used, fewer than --views ${opts.views} asks`);
    }
    const ids = [ref, ...sources];
    const t0 = process.hrtime.bigint();
    const { images, cams, W, H } = prepareViews(opts.scanDir, ids, opts, model);
    const cam = cams[0];
    const dmin = cam.depthMin;
    const dmax = opts.useDepthMax && cam.depthMax !== undefined
      ? cam.depthMax : cam.depthMin + model.depth_interval_factor * cam.depthInterval;
    const projections = relativeProjections(cams.map((c) => c.intrinsic), cams.map((c) => c.extrinsic),
      model.feature_scales);
    const feeds = {
      images: new ort.Tensor('float32', images, [ids.length, 3, H, W]),
      projections: new ort.Tensor('float32', projections, [model.feature_scales.length, ids.length - 1, 4, 4]),
      depth_range: new ort.Tensor('float32', Float32Array.from([dmin, dmax]), [2]),
    };
    const t1 = process.hrtime.bigint();
    const out = await session.run(feeds);
    const t2 = process.hrtime.bigint();
    const name = String(ref).padStart(8, '0');
    STAGE_SUFFIXES.forEach((suffix, s) => {
      const scale = model.feature_scales[s];
      for (const kind of MAPS) {
        const t = out[`${kind}${suffix}`];
        const [h, w] = t.dims;
        if (h !== H / scale || w !== W / scale) throw new Error(`${kind}${suffix}: unexpected shape ${t.dims}`);
        writePfm(path.join(opts.outDir, kind, `${name}${suffix}.pfm`), t.data, w, h);
      }
    });
    const ms = (a, b) => (Number(b - a) / 1e6).toFixed(1);
    console.log(`view ${name}: ${W}x${H}, ${ids.length} views, depth range [${dmin}, ${dmax.toFixed(3)}]: ` +
      `inputs ${ms(t0, t1)} ms, graph ${ms(t1, t2)} ms`);
  }
}

if (require.main === module) {
  main(process.argv.slice(2)).catch((e) => {
    if (e instanceof UsageError) {
      if (e.message) console.error(`error: ${e.message}`);
      console.error('usage: node run.js EXPORT_DIR SCAN_DIR OUT_DIR [--views 5] [--ref ID | --all] ' +
        '[--max-size 1600x1184] [--threads N] [--use-depth-max]');
      process.exit(e.message ? 2 : 0);
    }
    if (e instanceof ScanError) {
      console.error(`error: ${e.message}`);
      process.exit(2);
    }
    console.error(e);
    process.exit(1);
  });
}

module.exports = { main, parseArgs };

#!/usr/bin/env node
'use strict';
// Depth maps of a scan from a UCS-Net portable export, in Node.js with onnxruntime-node.
//
//   node run.js EXPORT_DIR SCAN_DIR OUT_DIR [--views 5] [--ref ID | --all] ...   (--help: all options)
//
// EXPORT_DIR is written by `ucs-export CHECKPOINT --out EXPORT_DIR --portable`; its manifest.json
// names the graph (portable.file), its inputs and outputs, and the configuration (model.*) this
// script reads instead of repeating, each key checked as the Python runtime checks it, the graph a
// file of the export folder whose inputs and outputs are the ones fed and read (lib/manifest.js).
// For every reference view: read its image and those of its first views-1 sources in pair.txt,
// resize them by the published rule, compute the relative projections on the host
// (lib/camera.js), run ucsnet.onnx once, and write the maps, the camera and the image as
// processed. The output is laid out as ucs-run's, so that Python can fuse it:
//
//   OUT_DIR/<scan>/{depth,confidence,interval}/<id 8 digits>{,_stage1,_stage2}.pfm
//   OUT_DIR/<scan>/cams/<id>_cam.txt      intrinsics of the resized image, as formats/mvsnet.py writes
//   OUT_DIR/<scan>/images/<id>.png        the resized image, 8-bit (lossless: fusion colours exact)
//   OUT_DIR/<scan>/report.json            per view: id, sources, size, depth_range, latency_ms
//   OUT_DIR/<scan>/.ucs-node-run.json     the marker: this folder is run.js's, and all it holds
//
// The whole OUT_DIR/<scan> is built in a staging folder beside it and renamed into place at the
// end (lib/outdir.js): a run that fails or is stopped leaves the previous output as it was. Before
// any work, run.js refuses an OUT_DIR/<scan> that is, holds or lies inside the scan or the export,
// and one it would replace that is not a previous output of its own (another scan, ucs-run's
// output, a file a user put there); and every camera it is to use is checked as ucs-run checks it.

const fs = require('fs');
const path = require('path');

const { UcsError, ScanError } = require('./lib/errors');
const { writeFileAtomic } = require('./lib/fsutil');
const { parseArgs, usage } = require('./lib/cli');
const { checkApart, checkReplaceable, cleanStale, Staging } = require('./lib/outdir');
const { readExport, checkGraphNames } = require('./lib/manifest');

const BACKEND = 'onnxruntime-node';
const PROVIDERS = ['cpu'];
const MAPS = ['depth', 'confidence', 'interval'];
const STAGE_SUFFIXES = ['_stage1', '_stage2', ''];
// The keys of ucs-run's latency_ms (runtime/report.py LATENCY_KEYS). The portable graph runs
// features and stages as one: they have no time of their own (null), the total is the graph's.
const LATENCY_KEYS = ['features', 'stage1', 'stage2', 'stage3', 'total'];

// The packages, loaded only once the command line is known good: --help needs none of them.
function requirePackages() {
  try {
    return { ort: require('onnxruntime-node'), ...require('./lib/scan'), ...require('./lib/image'),
      ...require('./lib/camera') };
  } catch (e) {
    if (e.code !== 'MODULE_NOT_FOUND') throw e;
    throw new UcsError(`${path.join(__dirname, 'node_modules')}: ${e.message.split('\n')[0]}; install the ` +
      `example's packages with \`npm run setup\` in ${__dirname} (or \`node ${path.join(__dirname, 'setup.js')}\`)`);
  }
}

function packageVersion(name) {
  try {
    return require(`${name}/package.json`).version;
  } catch (_) {
    return null;
  }
}

// The scan's directory and its name for OUT_DIR/<name>: `.`, `..` and relative paths resolved
// against the current directory, so that `node run.js EXPORT . OUT` names the scan, not ".".
function scanLocation(scanDir) {
  const root = path.resolve(scanDir);
  let stat;
  try {
    stat = fs.statSync(root);
  } catch (_) {
    throw new ScanError(`${scanDir}: no such directory`);
  }
  if (!stat.isDirectory()) throw new ScanError(`${scanDir}: not a directory; expected a scan (pair.txt, images/, cams/)`);
  const name = path.basename(root);
  if (!name) throw new UcsError(`${scanDir}: is ${root}, which has no name for OUT_DIR/<scan name>`);
  return { root, name };
}

// OUT_DIR/<scan name>, refused where it overlaps the scan or the export, or holds what this run
// may not replace (lib/outdir.js); what killed runs left beside it is removed first. Returns
// the folder and the marker of the previous output it replaces (null where none).
function outputLocation(outDir, scan, exportDir) {
  const out = path.join(path.resolve(outDir), scan.name);
  checkApart(out, scan.root, exportDir, outDir);
  cleanStale(out);
  return { out, previous: checkReplaceable(out) };
}

// The views to run, each with its sources, cameras and depth range, every camera read and
// checked before any work (as ucs-run checks them: formats/base.py).
function planViews(pkg, scan, todo, pairFile, opts, model) {
  const cams = new Map();
  const camera = (id) => {
    if (!cams.has(id)) cams.set(id, pkg.readCam(pkg.camPath(scan.root, id)));
    return cams.get(id);
  };
  return todo.map(([ref, allSources, srcLine]) => {
    const sources = allSources.slice(0, opts.views - 1);
    if (!sources.length) throw new ScanError(`${pairFile}:${srcLine}: view ${ref} has no source view`);
    const cam = camera(ref);
    const useMax = opts.useDepthMax && cam.depthMax !== undefined;
    const dmin = cam.depthMin;
    const dmax = useMax ? cam.depthMax : cam.depthMin + model.depth_interval_factor * cam.depthInterval;
    const rule = useMax ? 'DEPTH_MAX of the cam file' : `d_min + ${pkg.fmtG(model.depth_interval_factor)} x DEPTH_INTERVAL`;
    pkg.checkDepthRange(cam, [dmin, dmax], rule);
    for (const s of sources) pkg.checkBaseline(cam, camera(s), dmax, ref, s, `${pairFile}:${srcLine}`);
    return { ref, sources, ids: [ref, ...sources], cams: [ref, ...sources].map(camera), dmin, dmax };
  });
}

// Reads, resizes and stacks the views' images as (N, 3, H, W); returns the processed cameras
// (intrinsics of the resized images) and the resized reference image too.
function prepareViews(pkg, scanDir, ids, readCams, opts, model) {
  const cams = [], planes = [];
  let first = null;
  const [maxW, maxH] = opts.maxSize;
  for (const [v, id] of ids.entries()) {
    const cam = readCams[v];
    const file = pkg.imagePath(scanDir, id);
    const img = pkg.loadImage(file);
    pkg.checkPrincipalPoint(cam.intrinsic, img.width, img.height, file, pkg.camPath(scanDir, id));
    if (first === null) first = { w: img.width, h: img.height, file };
    else if (img.width !== first.w || img.height !== first.h) {
      throw new ScanError(`${file}: image is ${img.width}x${img.height}, but ${first.file} is ${first.w}x${first.h}; ` +
        "the portable graph runs a reference's views as one batch of one size: run views of several sizes with " +
        "ucs-run, whose split graphs take each view at its own size");
    }
    const [newW, newH] = pkg.networkSize(img.width, img.height, maxW, maxH, model.size_multiple, file);
    const K = cam.intrinsic.map((r) => r.slice());
    K[0] = K[0].map((v) => v * (newW / img.width));
    K[1] = K[1].map((v) => v * (newH / img.height));
    cams.push({ ...cam, intrinsic: K });
    planes.push(pkg.resizeBilinear(img, newW, newH));
  }
  const { width: W, height: H } = planes[0];
  const images = new Float32Array(ids.length * 3 * H * W);
  planes.forEach((img, v) => {
    const base = v * 3 * H * W;
    for (let i = 0; i < H * W; i++) {
      for (let c = 0; c < 3; c++) images[base + c * H * W + i] = img.data[i * 3 + c];
    }
  });
  return { images, cams, W, H, refImage: planes[0] };
}

function summarize(views) {
  const mean = (x) => x.reduce((a, b) => a + b, 0) / x.length;
  const total = (x) => x.reduce((a, b) => a + b, 0);
  const median = (x) => {
    const s = [...x].sort((a, b) => a - b), m = s.length >> 1;
    return s.length % 2 ? s[m] : (s[m - 1] + s[m]) / 2;
  };
  const over = (f) => Object.fromEntries(LATENCY_KEYS.map((k) => {
    const x = views.map((v) => v.latency_ms[k]).filter((ms) => ms !== null);
    return [k, x.length ? f(x) : null];
  }));
  return { views: views.length, latency_ms_mean: over(mean), latency_ms_median: over(median),
    latency_ms_total: over(total), peak_rss_mb_process: process.resourceUsage().maxRSS / 1024 };
}

// The staging folder of the run in progress: removed where the run is stopped.
let staging = null;

async function main(argv) {
  const opts = parseArgs(argv);
  if (opts.help) {
    process.stdout.write(usage());
    return;
  }
  const pkg = requirePackages();
  const { ort } = pkg;
  const { manifest, graph, manifestSha256 } = readExport(opts.exportDir);
  const model = manifest.model;
  const scan = scanLocation(opts.scanDir);
  const pairFile = path.join(scan.root, 'pair.txt');
  const pairs = pkg.readPair(pairFile);
  let todo = pairs;
  if (opts.ref !== null) {
    todo = pairs.filter(([ref]) => ref === opts.ref);
    if (!todo.length) throw new ScanError(`${pairFile}: view ${opts.ref} is not a reference view`);
  } else if (!opts.all) {
    todo = pairs.slice(0, 1);
  }
  const { out, previous } = outputLocation(opts.outDir, scan, opts.exportDir);
  const plan = planViews(pkg, scan, todo, pairFile, opts, model);
  const sessionOptions = { executionProviders: PROVIDERS, graphOptimizationLevel: 'all', executionMode: 'sequential',
    enableCpuMemArena: false, intraOpNumThreads: opts.threads, interOpNumThreads: 1 };
  let session;
  try {
    session = await ort.InferenceSession.create(graph, sessionOptions);
  } catch (e) {
    throw new UcsError(`${graph}: onnxruntime-node cannot load this graph (${String(e.message).split('\n')[0].slice(0, 200)})`);
  }
  checkGraphNames(session, graph, manifest);

  staging = new Staging(out, { scan: scan.root, export: path.resolve(opts.exportDir) });
  staging.create();
  try {
    await runViews(pkg, session, plan, staging.dir, { opts, model, scan, manifestSha256 });
    staging.publish();
  } finally {
    staging.discard();
    staging = null;
  }
  if (previous && previous.scan !== scan.root) console.error(`note: replaced the output of ${previous.scan} in ${out}`);
  console.log(`wrote ${plan.length} view${plan.length === 1 ? '' : 's'} to ${out}`);
}

// Every view of `plan` through the graph, its files written in `out` (the staging folder), then
// report.json.
async function runViews(pkg, session, plan, out, { opts, model, scan, manifestSha256 }) {
  const { ort } = pkg;
  const views = [], notes = [];
  for (const { ref, sources, ids, cams: readCams, dmin, dmax } of plan) {
    const name = String(ref).padStart(8, '0');
    if (sources.length < opts.views - 1) {
      const note = `view ${name}: ${sources.length} sources used, fewer than --views ${opts.views} asks`;
      notes.push(note);
      console.error(`note: ${note}`);
    }
    const rolled = sources.filter((s, i) => {
      const roll = pkg.relativeRoll(readCams[0].extrinsic, readCams[i + 1].extrinsic);
      return roll !== null && Math.abs(roll) > pkg.ROLL_WARN_DEG;
    });
    if (rolled.length) {
      const note = `view ${name}: source${rolled.length > 1 ? 's' : ''} ${rolled.join(', ')} rolled more than ` +
        `${pkg.ROLL_WARN_DEG} degrees against it, run as stored (this runner does not turn views; ` +
        'ucs-run --turn-sources auto does, and matches them far better)';
      notes.push(note);
      console.error(`note: ${note}`);
    }
    const t0 = process.hrtime.bigint();
    const { images, cams, W, H, refImage } = prepareViews(pkg, scan.root, ids, readCams, opts, model);
    const cam = cams[0];
    const projections = pkg.relativeProjections(cams.map((c) => c.intrinsic), cams.map((c) => c.extrinsic),
      model.feature_scales);
    const feeds = {
      images: new ort.Tensor('float32', images, [ids.length, 3, H, W]),
      projections: new ort.Tensor('float32', projections, [model.feature_scales.length, ids.length - 1, 4, 4]),
      depth_range: new ort.Tensor('float32', Float32Array.from([dmin, dmax]), [2]),
    };
    const t1 = process.hrtime.bigint();
    const result = await session.run(feeds);
    const t2 = process.hrtime.bigint();
    STAGE_SUFFIXES.forEach((suffix, s) => {
      const scale = model.feature_scales[s];
      for (const kind of MAPS) {
        const t = result[`${kind}${suffix}`];
        const [h, w] = t.dims;
        if (h !== H / scale || w !== W / scale) throw new Error(`${kind}${suffix}: unexpected shape ${t.dims}`);
        pkg.writePfm(path.join(out, kind, `${name}${suffix}.pfm`), t.data, w, h);
      }
    });
    pkg.writeCam(path.join(out, 'cams', `${name}_cam.txt`), cam);
    pkg.writePng(path.join(out, 'images', `${name}.png`), refImage);
    const ms = (a, b) => Number(b - a) / 1e6;
    const latency = Object.fromEntries(LATENCY_KEYS.map((k) => [k, null]));
    latency.total = ms(t1, t2);
    views.push({ id: ref, sources, size: [W, H], depth_range: [dmin, dmax], latency_ms: latency,
      steps_ms: { inputs: ms(t0, t1), end_to_end: ms(t1, t2) } });
    console.log(`view ${name}: ${W}x${H}, ${ids.length} views, depth range [${dmin}, ${dmax.toFixed(3)}]: ` +
      `inputs ${ms(t0, t1).toFixed(1)} ms, graph ${ms(t1, t2).toFixed(1)} ms`);
  }

  const report = {
    scan: scan.name, path: scan.root, views, summary: summarize(views), skipped: [], failed: [], notes,
    backend: BACKEND, providers: PROVIDERS, threads: opts.threads, precision: 'fp32',
    versions: { node: process.versions.node, 'onnxruntime-node': ort.env.versions.node,
      'onnxruntime-common': ort.env.versions.common, pngjs: packageVersion('pngjs'),
      'jpeg-js': packageVersion('jpeg-js'), 'ucsnet-node-example': require('./package.json').version },
    command_line: process.argv, export: path.resolve(opts.exportDir), manifest_sha256: manifestSha256,
    model: { planes: model.planes, interval_scale: model.interval_scale, sampling: model.sampling },
    // Views run as stored: this runner does not turn a rolled view (ucs-run --turn-sources off).
    options: {
      views: opts.views, max_size: opts.maxSize, use_depth_max: opts.useDepthMax, turn_sources: 'off', turn_rule: null,
    },
  };
  writeFileAtomic(path.join(out, 'report.json'), `${JSON.stringify(report, null, 2)}\n`);
}

if (require.main === module) {
  // Files are written synchronously, so a handler runs between two writes, never inside one: the
  // staging folder is removed as a whole and the previous output stays (without a handler Node
  // would exit at once, wherever it was, leaving the staging folder for a later run to remove).
  for (const [signal, code] of [['SIGINT', 130], ['SIGTERM', 143], ['SIGHUP', 129]]) {
    process.on(signal, () => {
      if (staging) staging.discard();
      console.error('interrupted');
      process.exit(code);
    });
  }
  main(process.argv.slice(2)).catch((e) => {
    // One line, no stack: a user error exits 2 (as ucs-run's cli_entry), anything else 1.
    console.error(`error: ${e instanceof UcsError ? e.message : `internal: ${e && e.message ? e.message : e}`}`);
    process.exit(e instanceof UcsError ? 2 : 1);
  });
}

module.exports = { main };

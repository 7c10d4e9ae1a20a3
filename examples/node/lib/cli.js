'use strict';
// The command line of run.js: one table of options, from which both the parser and the usage
// text are made, so that --help cannot leave out an option or misstate its default.
// Needs no installed package: --help and usage errors work before `npm run setup`.

const os = require('os');
const { UsageError } = require('./errors');

const PROG = 'node run.js';
const POSITIONAL = [
  ['EXPORT_DIR', 'export directory written by `ucs-export CHECKPOINT --out EXPORT_DIR --portable`'],
  ['SCAN_DIR', 'a scan in the published (MVSNet) layout: pair.txt, images/, cams/'],
  ['OUT_DIR', 'output root; results go to OUT_DIR/<scan name>/ (the name of SCAN_DIR, `.` and `..` resolved)'],
];

function cores() {
  return typeof os.availableParallelism === 'function' ? os.availableParallelism() : os.cpus().length;
}

function integer(min) {
  return (text, flag) => {
    if (!/^\d+$/.test(text) || Number(text) < min) throw new UsageError(`${flag} ${text}: expected an integer >= ${min}`);
    return Number(text);
  };
}

function size(text, flag) {
  const m = /^(\d+)x(\d+)$/i.exec(text);
  if (!m || Number(m[1]) < 1 || Number(m[2]) < 1) {
    throw new UsageError(`${flag} ${text}: expected WIDTHxHEIGHT such as 1600x1184`);
  }
  return [Number(m[1]), Number(m[2])];
}

// flag, metavar (none: a switch, default off), key in the parsed options, default, the default
// as --help states it (where it is not the value itself), parser, help.
const OPTIONS = [
  { flag: '--views', metavar: 'N', key: 'views', default: 5, parse: integer(2),
    help: 'views per reference view, itself included' },
  { flag: '--ref', metavar: 'ID', key: 'ref', default: null, defaultText: 'the first reference view of pair.txt',
    parse: integer(0), help: 'run this reference view only' },
  { flag: '--all', key: 'all', help: 'run every reference view of pair.txt' },
  { flag: '--max-size', metavar: 'WxH', key: 'maxSize', default: [1600, 1184], defaultText: '1600x1184',
    parse: size, help: 'largest processed image (the published DTU setting); each side is then floored to a ' +
      'multiple of the manifest\'s model.size_multiple' },
  { flag: '--threads', metavar: 'N', key: 'threads', default: cores(), defaultText: `all cores, ${cores()} here`,
    parse: integer(1), help: 'onnxruntime intra-op threads' },
  { flag: '--use-depth-max', key: 'useDepthMax',
    help: 'use the cam file\'s DEPTH_MAX where it has one, instead of the published d_min + ' +
      'model.depth_interval_factor * DEPTH_INTERVAL' },
  { flag: '--help', alias: '-h', key: 'help', help: 'print this text and exit' },
];

function defaultText(o) {
  if (!o.metavar) return 'off';
  return o.defaultText !== undefined ? o.defaultText : String(o.default);
}

// `text` in lines of at most `width` characters after `indent` spaces.
function wrap(text, indent, width) {
  const lines = [];
  let current = '';
  for (const word of text.split(' ')) {
    if (current && current.length + 1 + word.length > width - indent) {
      lines.push(current);
      current = word;
    } else {
      current = current ? `${current} ${word}` : word;
    }
  }
  lines.push(current);
  return lines.join(`\n${' '.repeat(indent)}`);
}

function usage() {
  const col = 22;
  const line = (left, text) => `  ${left.padEnd(col - 3)} ${wrap(text, col, 100)}`;
  const options = OPTIONS.map((o) => {
    const left = [o.alias, o.metavar ? `${o.flag} ${o.metavar}` : o.flag].filter(Boolean).join(', ');
    return line(left, o.key === 'help' ? o.help : `${o.help} (default: ${defaultText(o)})`);
  });
  return [
    `usage: ${PROG} EXPORT_DIR SCAN_DIR OUT_DIR [options]`,
    '',
    'Depth, confidence and interval maps of a scan from a UCS-Net portable export (ucsnet.onnx),',
    'in onnxruntime-node. Writes what ucs-run writes, so that the views can be fused:',
    '  OUT_DIR/<scan>/{depth,confidence,interval}/<id>.pfm (and <id>_stage1.pfm, <id>_stage2.pfm),',
    '  OUT_DIR/<scan>/cams/<id>_cam.txt, OUT_DIR/<scan>/images/<id>.png, OUT_DIR/<scan>/report.json',
    '',
    'Options mean what the ucs-run options of the same name mean.',
    '',
    'arguments:',
    ...POSITIONAL.map(([name, text]) => line(name, text)),
    '',
    'options:',
    ...options,
    '',
  ].join('\n');
}

const HINT = `(${PROG} --help lists the options)`;

// {exportDir, scanDir, outDir, views, ref, all, maxSize, threads, useDepthMax, help}; a
// UsageError for anything else. --opt=value is --opt value; after `--` every word is an argument.
function parseArgs(argv) {
  const opts = {};
  for (const o of OPTIONS) opts[o.key] = o.metavar ? o.default : false;
  const byFlag = new Map();
  for (const o of OPTIONS) {
    byFlag.set(o.flag, o);
    if (o.alias) byFlag.set(o.alias, o);
  }
  const positional = [];
  let onlyArguments = false;
  for (let i = 0; i < argv.length; i++) {
    const word = argv[i];
    if (onlyArguments || word === '-' || !word.startsWith('-')) {
      positional.push(word);
      continue;
    }
    if (word === '--') {
      onlyArguments = true;
      continue;
    }
    const eq = word.indexOf('=');
    const flag = word.startsWith('--') && eq > 0 ? word.slice(0, eq) : word;
    const o = byFlag.get(flag);
    if (!o) throw new UsageError(`${flag}: unknown option ${HINT}`);
    if (!o.metavar) {
      if (flag !== word) throw new UsageError(`${o.flag}: takes no value, got ${JSON.stringify(word.slice(eq + 1))}`);
      opts[o.key] = true;
      continue;
    }
    let value;
    if (flag !== word) value = word.slice(eq + 1);
    else if (i + 1 < argv.length) value = argv[++i];
    else throw new UsageError(`${o.flag}: expected a value ${o.metavar} ${HINT}`);
    opts[o.key] = o.parse(value, o.flag);
  }
  if (opts.help) return opts;
  if (positional.length !== POSITIONAL.length) {
    const got = positional.length ? `: ${positional.map((p) => JSON.stringify(p)).join(' ')}` : '';
    throw new UsageError(`expected ${POSITIONAL.map(([n]) => n).join(' ')}, got ${positional.length} ` +
      `argument${positional.length === 1 ? '' : 's'}${got} ${HINT}`);
  }
  if (opts.ref !== null && opts.all) throw new UsageError('--ref and --all: give one of them');
  [opts.exportDir, opts.scanDir, opts.outDir] = positional;
  return opts;
}

module.exports = { OPTIONS, parseArgs, usage };

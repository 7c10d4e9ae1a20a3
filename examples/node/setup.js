#!/usr/bin/env node
'use strict';
// Installs this example's packages (package-lock.json's exact versions) into its own
// node_modules, from whatever the current directory is:
//
//   npm run setup                    (in this folder)
//   node path/to/examples/node/setup.js [npm ci options, e.g. --offline]
//
// onnxruntime-node's install script would download its CUDA and TensorRT libraries from NuGet,
// which the CPU runtime does not need and which fails offline or behind a registry mirror; its
// bundled CPU binaries work. ONNXRUNTIME_NODE_INSTALL=skip tells the script to skip the download
// (.npmrc says the same for a plain `npm install` here).

const { spawnSync } = require('child_process');

// The npm that runs `npm run setup`, else the one on PATH.
const npmCli = process.env.npm_execpath;
const [command, prefix] = npmCli && /\.c?js$/.test(npmCli)
  ? [process.execPath, [npmCli]]
  : [process.platform === 'win32' ? 'npm.cmd' : 'npm', []];
const args = [...prefix, 'ci', '--no-audit', '--no-fund', ...process.argv.slice(2)];
console.log(`${__dirname}: npm ${args.slice(prefix.length).join(' ')} (ONNXRUNTIME_NODE_INSTALL=skip)`);
const result = spawnSync(command, args, {
  cwd: __dirname,
  stdio: 'inherit',
  shell: process.platform === 'win32' && prefix.length === 0,
  env: { ...process.env, ONNXRUNTIME_NODE_INSTALL: 'skip' },
});
if (result.error) {
  console.error(`error: cannot run ${command}: ${result.error.message}; install Node.js with npm first`);
  process.exit(2);
}
process.exit(result.status === null ? 1 : result.status);

'use strict';
// Atomic writes: a file this example writes is either complete or absent, never half-written
// (an interrupted run leaves only hidden temporaries, as ucsnet_deploy.common.fsutil does).

const crypto = require('crypto');
const fs = require('fs');
const path = require('path');
const { UcsError } = require('./errors');

function makeDirectory(dir) {
  try {
    fs.mkdirSync(dir, { recursive: true });
  } catch (e) {
    throw new UcsError(`${dir}: cannot create this directory (${e.code})`);
  }
}

// Write `data` (Buffer or string) to a temporary name beside `file`, then rename it onto `file`.
function writeFileAtomic(file, data) {
  const dir = path.dirname(file);
  makeDirectory(dir);
  const tmp = path.join(dir, `.${path.basename(file)}.${process.pid}.${crypto.randomBytes(4).toString('hex')}.tmp`);
  try {
    fs.writeFileSync(tmp, data);
    fs.renameSync(tmp, file);
  } catch (e) {
    try { fs.unlinkSync(tmp); } catch (_) { /* never created, or already renamed */ }
    throw new UcsError(`${file}: cannot write (${e.code || e.message})`);
  }
}

module.exports = { makeDirectory, writeFileAtomic };

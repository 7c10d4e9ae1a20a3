'use strict';
// The errors a user can cause, as the Python toolkit's ucsnet_deploy.common.errors has them:
// run.js prints their message on one line (no stack) and exits 2.

// Bad input: the message names the file (and line or key) and what was expected.
class UcsError extends Error {}

// A scan file (pair.txt, a cam file, an image) that cannot be read as the layout says.
class ScanError extends UcsError {}

// A bad command line: unknown option, missing value or argument.
class UsageError extends UcsError {}

module.exports = { UcsError, ScanError, UsageError };

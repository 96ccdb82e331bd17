// Runs the Khronos glTF validator (npm gltf-validator, pinned in clients/viewer/package.json) on each file
// given:
//   node tests/web/validate_gltf.mjs FILE.glb...
// Prints, per file, the issue counts and every message; exits 0 when no file has an error or a warning,
// 1 when one has, 2 on bad usage or when the validator is not installed (scripts/install-deps.sh runs
// `npm ci` in clients/viewer). GLTF_VALIDATOR_DIR overrides where the package is looked for.
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const packageDir =
  process.env.GLTF_VALIDATOR_DIR ||
  path.resolve(here, '..', '..', 'clients', 'viewer', 'node_modules', 'gltf-validator');
const files = process.argv.slice(2);
if (files.length === 0) {
  console.error('usage: node tests/web/validate_gltf.mjs FILE.glb...');
  process.exit(2);
}
if (!fs.existsSync(path.join(packageDir, 'module.mjs'))) {
  console.error(
    `validate_gltf: the glTF validator is not installed: ${packageDir} is missing ` +
      '(run `npm ci` in clients/viewer, as scripts/install-deps.sh does)');
  process.exit(2);
}
const validator = await import(pathToFileURL(path.join(packageDir, 'module.mjs')).href);

const severities = ['error', 'warning', 'info', 'hint'];
let failed = false;
for (const file of files) {
  let bytes;
  try {
    bytes = new Uint8Array(fs.readFileSync(file));
  } catch (e) {
    console.error(`${file}: cannot read: ${e.message}`);
    failed = true;
    continue;
  }
  let report;
  try {
    report = await validator.validateBytes(bytes, {
      uri: path.basename(file),
      maxIssues: 0,  // every issue
      writeTimestamp: false,
      // A .glb carries its buffer inside; an external resource (none is expected) is read beside the file.
      externalResourceFunction: (uri) =>
        fs.promises.readFile(path.resolve(path.dirname(file), decodeURIComponent(uri)))
          .then((data) => new Uint8Array(data)),
    });
  } catch (e) {
    // A rejection: the bytes are neither glTF nor GLB, or the options were wrong.
    console.error(`${file}: the validator could not run: ${e}`);
    failed = true;
    continue;
  }
  const issues = report.issues;
  console.log(
    `${file}: validator ${report.validatorVersion}: ${issues.numErrors} errors, ` +
      `${issues.numWarnings} warnings, ${issues.numInfos} infos, ${issues.numHints} hints`);
  for (const m of issues.messages) {
    const where = m.pointer ? ` at ${m.pointer}` : m.offset !== undefined ? ` at byte ${m.offset}` : '';
    console.log(`  ${severities[m.severity] ?? m.severity} ${m.code}${where}: ${m.message}`);
  }
  if (issues.numErrors > 0 || issues.numWarnings > 0) failed = true;
}
process.exit(failed ? 1 : 0);

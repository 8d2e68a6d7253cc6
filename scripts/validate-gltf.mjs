#!/usr/bin/env node
// Validates a .gltf or .glb with the Khronos glTF-Validator (the npm package `gltf-validator`
// that scripts/setup-debian.sh installs into .tools/gltf-validator) and prints one JSON object:
//   {"file", "validator", "errors", "warnings", "infos", "hints", "messages": [{code, severity,
//    pointer, message}]}
// External resources (.bin, images) are read relative to the file, so they are validated too.
// Exit status: 0 without errors, 1 with errors, 2 when the file or the validator cannot be read.
// `GLTF_VALIDATOR_DIR` names another folder holding node_modules/gltf-validator.
import { createRequire } from "node:module";
import { readFile } from "node:fs/promises";
import path from "node:path";
import { fileURLToPath } from "node:url";

const here = path.dirname(fileURLToPath(import.meta.url));
const toolDir = process.env.GLTF_VALIDATOR_DIR ?? path.join(here, "..", ".tools", "gltf-validator");

async function main() {
  const file = process.argv[2];
  if (!file || process.argv.length > 3) {
    throw new Error("usage: validate-gltf.mjs FILE.gltf|FILE.glb");
  }
  let validator;
  try {
    validator = createRequire(path.join(toolDir, "package.json"))("gltf-validator");
  } catch (e) {
    throw new Error(`gltf-validator is not installed in ${toolDir} (run scripts/setup-debian.sh): ${e.message}`);
  }
  const bytes = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 0, // every issue, not the first 100
    writeTimestamp: false,
    externalResourceFunction: (uri) =>
      readFile(path.resolve(path.dirname(file), decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
  });
  const issues = report.issues;
  const severities = ["error", "warning", "info", "hint"];
  const out = {
    file,
    validator: report.validatorVersion,
    errors: issues.numErrors,
    warnings: issues.numWarnings,
    infos: issues.numInfos,
    hints: issues.numHints,
    messages: issues.messages.map((m) => ({
      code: m.code,
      severity: severities[m.severity] ?? String(m.severity),
      pointer: m.pointer,
      message: m.message,
    })),
  };
  console.log(JSON.stringify(out, null, 2));
  return out.errors > 0 ? 1 : 0;
}

main().then(
  (code) => process.exit(code),
  (e) => {
    console.error(`validate-gltf: ${e.message ?? e}`);
    process.exit(2);
  },
);

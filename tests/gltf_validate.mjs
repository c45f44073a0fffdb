// Validate glTF files with the Khronos glTF-Validator (npm package gltf-validator).
// usage: node tests/gltf_validate.mjs FILE...   (NODE_PATH or MESHSEG_GLTF_VALIDATOR names the
// package's folder); prints one JSON object per file: its counts and every message.
import { readFile } from "node:fs/promises";
import { createRequire } from "node:module";
import path from "node:path";

const require = createRequire(import.meta.url);
const where = process.env.MESHSEG_GLTF_VALIDATOR || "gltf-validator";
const validator = require(where);

for (const file of process.argv.slice(2)) {
  const data = new Uint8Array(await readFile(file));
  let report;
  try {
    report = await validator.validateBytes(data, {
      uri: path.basename(file),
      maxIssues: 0, // every message
      externalResourceFunction: () => Promise.reject(new Error("no external resources")),
    });
  } catch (error) {
    // not glTF at all: one error of its own
    console.log(JSON.stringify({ file, errors: 1, warnings: 0, messages: [String(error)] }));
    continue;
  }
  const issues = report.issues;
  console.log(
    JSON.stringify({
      file,
      validator: report.validatorVersion,
      errors: issues.numErrors,
      warnings: issues.numWarnings,
      infos: issues.numInfos,
      hints: issues.numHints,
      messages: issues.messages,
    }),
  );
}

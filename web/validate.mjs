// Khronos glTF-Validator on .glb files: `node web/validate.mjs A.glb [B.glb ...]` prints one JSON line per file,
// {"file", "errors", "warnings", "infos", "hints", "messages": [{code, severity, pointer, message}]}.
// Severity: 0 error, 1 warning, 2 info, 3 hint. Used by tests/apps/test_gltf_validator.py.
import { readFile } from "node:fs/promises";
import { createRequire } from "node:module";

const validator = createRequire(import.meta.url)("gltf-validator");

for (const file of process.argv.slice(2)) {
  const bytes = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(bytes, { maxIssues: 1000, format: "glb" });
  const i = report.issues;
  console.log(JSON.stringify({ file, errors: i.numErrors, warnings: i.numWarnings, infos: i.numInfos, hints: i.numHints,
    messages: i.messages.map((m) => ({ code: m.code, severity: m.severity, pointer: m.pointer, message: m.message })) }));
}

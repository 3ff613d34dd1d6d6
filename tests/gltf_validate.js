// Validate glTF files with the Khronos glTF-Validator; prints one JSON report per file on a line.
// Usage: node gltf_validate.js VALIDATOR_DIR FILE...
const path = require("path");
const fs = require("fs");
const validator = require(path.resolve(process.argv[2], "node_modules", "gltf-validator"));

(async () => {
  for (const file of process.argv.slice(3)) {
    const report = await validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {
      uri: path.basename(file),
      maxIssues: 200,
    });
    const issues = report.issues;
    console.log(JSON.stringify({
      file,
      errors: issues.numErrors,
      warnings: issues.numWarnings,
      messages: issues.messages.map((m) => ({ code: m.code, severity: m.severity, message: m.message, pointer: m.pointer })),
    }));
  }
})().catch((e) => { console.error(String(e)); process.exit(3); });

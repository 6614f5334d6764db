// The published JSON Schemas of @foxglove/schemas (pinned in package-lock.json), as they are:
//   node foxglove_schemas.mjs            -> one JSON object {name: schema} on stdout
//   node foxglove_schemas.mjs DIR NAME.. -> DIR/NAME.json for each NAME (how the copies in
//                                           tools/recording/data/foxglove/ are made)
import { createRequire } from "node:module";
import { writeFileSync } from "node:fs";
import { join } from "node:path";

const require = createRequire(import.meta.url);
const schemas = require("@foxglove/schemas/jsonschema");
const [dir, ...names] = process.argv.slice(2);
if (dir === undefined) {
  process.stdout.write(JSON.stringify(schemas) + "\n");
} else {
  for (const name of names) {
    if (!(name in schemas)) throw new Error(`@foxglove/schemas has no schema ${name}`);
    writeFileSync(join(dir, `${name}.json`), JSON.stringify(schemas[name], null, 2) + "\n");
  }
}

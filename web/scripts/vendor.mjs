// Copy the chart library (uPlot, as locked in package-lock.json and installed by `npm ci`) into the
// assets that `hpa serve` embeds at compile time, so `cargo build` needs neither npm nor network.
//   node scripts/vendor.mjs          copy node_modules/uplot/dist/* into the embedded assets
//   node scripts/vendor.mjs --check  fail if the committed copy differs from node_modules
import { readFileSync, writeFileSync, mkdirSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const here = dirname(fileURLToPath(import.meta.url));
const web = join(here, "..");
const dest = join(web, "..", "crates", "hpa", "src", "web", "static", "vendor");
const files = ["uPlot.iife.min.js", "uPlot.min.css"];
const check = process.argv.includes("--check");

const lock = JSON.parse(readFileSync(join(web, "package-lock.json"), "utf8"));
const locked = lock.packages["node_modules/uplot"].version;
const installed = JSON.parse(readFileSync(join(web, "node_modules", "uplot", "package.json"), "utf8")).version;
if (installed !== locked) {
  console.error(`node_modules has uplot ${installed} but package-lock.json locks ${locked}: run npm ci`);
  process.exit(1);
}
let bad = 0;
mkdirSync(dest, { recursive: true });
for (const f of files) {
  const src = readFileSync(join(web, "node_modules", "uplot", "dist", f));
  const target = join(dest, f);
  if (check) {
    let cur = null;
    try { cur = readFileSync(target); } catch { /* missing */ }
    if (!cur || !cur.equals(src)) {
      console.error(`${target} differs from uplot ${locked} in node_modules: run npm run vendor`);
      bad++;
    }
  } else {
    writeFileSync(target, src);
  }
}
if (bad) process.exit(1);
console.log(`${check ? "checked" : "vendored"} uplot ${locked}: ${files.join(", ")}`);

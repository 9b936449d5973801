// End-to-end test of `hpa serve` in Debian's headless chromium, driven by playwright-core.
//   HPA_URL=http://127.0.0.1:PORT/ node e2e/e2e.mjs [screenshot.png]
// Loads the page, asks for a recommendation, checks the schedule table, the three charts (drawn,
// hover values), the CSV export and the print layout, and that the page asked nothing of any
// other host (no CDN). Exits non-zero on the first failed check.
import { chromium } from "playwright-core";
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";

const url = process.env.HPA_URL;
const shot = process.argv[2];
const executablePath = process.env.CHROMIUM ?? "/usr/bin/chromium";
if (!url) {
  console.error("set HPA_URL to the address printed by `hpa serve`");
  process.exit(2);
}

let passed = 0;
function check(cond, what) {
  if (!cond) throw new Error(`check failed: ${what}`);
  passed += 1;
  console.log(`ok - ${what}`);
}

const t0 = Date.now();
const profile = mkdtempSync(join(tmpdir(), "hpa-e2e-profile-"));
// A persistent context on a fresh, empty profile folder: the --user-data-dir the flags need.
const context = await chromium.launchPersistentContext(profile, {
  executablePath,
  headless: true,
  acceptDownloads: true,
  viewport: { width: 1400, height: 1000 },
  args: [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
  ],
});
let failed = false;
try {
  const page = context.pages()[0] ?? (await context.newPage());
  const origin = new URL(url).origin;
  const foreign = [];
  const errors = [];
  await page.route("**/*", (route) => {
    const u = route.request().url();
    if (u.startsWith(origin) || u.startsWith("blob:") || u.startsWith("data:")) return route.continue();
    foreign.push(u);
    return route.abort();
  });
  page.on("pageerror", (e) => errors.push(`page error: ${e.message}`));
  let expect400 = false; // the deliberate bad request at the end makes chromium log its 400
  page.on("console", (m) => {
    if (m.type() !== "error") return;
    if (expect400 && m.text().includes("status of 400")) return;
    errors.push(`console: ${m.text()}`);
  });

  await page.goto(url);
  await page.waitForSelector("body[data-ready='1']", { timeout: 10000 });
  const presets = await page.$$eval("#patient option", (os) => os.map((o) => o.value));
  check(presets.join() === "normal,primary,secondary", `patient presets listed (${presets})`);
  const ranges = await page.$$eval("#key-params tbody tr .range", (rs) => rs.map((r) => r.textContent));
  check(ranges.length >= 4 && ranges.every((r) => r.length > 0), `key parameters with their valid range (${ranges.length})`);

  await page.selectOption("#patient", "primary");
  await page.check("input[name=goal][value=constant]");
  await page.fill("#goal-level", "10");
  await page.selectOption("#dose-step", "2.5");
  await page.fill("#measurements", "1, 09:00, 16.5\n2, 15:00, 7.2");
  const tReq = Date.now();
  await page.click("#recommend");
  await page.waitForFunction(() => document.querySelectorAll("#schedule tbody tr").length > 0 && !document.querySelector("#recommend").disabled, null, { timeout: 60000 });
  console.log(`   recommendation shown after ${Date.now() - tReq} ms`);
  const status = await page.textContent("#status");
  check(status.startsWith("Done"), `status says done (${status})`);

  const rows = await page.$$eval("#schedule tbody tr", (rs) => rs.map((r) => Array.from(r.cells, (c) => c.textContent.trim())));
  const doses = rows.filter((r) => /^\d\d:\d\d$/.test(r[1]));
  const totals = rows.filter((r) => r[1] === "Total");
  check(doses.length === 18, `schedule lists 3 doses a day for 6 days (${doses.length})`);
  check(totals.length === 6, `one daily total per day (${totals.length})`);
  check(doses[0][0] === "Day 1" && doses[0][1] === "08:00", `first row is day 1 08:00 (${doses[0]})`);
  check(doses.every((r) => /^\d+(\.\d+)? mg$/.test(r[2])), "every dose in mg");
  check(doses.every((r) => r[3] === "none" || /^(\d*½?) × (5|10|20) mg/.test(r[3])), `every dose in tablets (e.g. "${doses[0][3]}")`);
  check(totals.every((r) => parseFloat(r[2]) <= 30), "no daily total above 30 mg");

  const charts = await page.$$eval(".chart .uplot canvas", (cs) => cs.map((c) => {
    const ctx = c.getContext("2d");
    const d = ctx.getImageData(0, 0, c.width, c.height).data;
    let ink = 0;
    for (let i = 3; i < d.length; i += 4) if (d[i] > 0) ink++;
    return { w: c.width, h: c.height, ink };
  }));
  check(charts.length === 3 && charts.every((c) => c.w > 300 && c.h > 100 && c.ink > 1000), `three charts drawn (${JSON.stringify(charts)})`);
  const legend = await page.$$eval("#chart-cortisol .u-legend th", (ths) => ths.map((t) => t.textContent.trim()));
  check(["Recommended", "Goal", "20 mg/day", "25 mg/day", "Measured", "Dose"].every((s) => legend.some((l) => l.includes(s))), `cortisol chart has goal, standard regimens and measurements (${legend})`);

  await page.locator("#chart-cortisol").scrollIntoViewIfNeeded();
  const box = await page.locator("#chart-cortisol .u-over").boundingBox();
  await page.mouse.move(box.x + box.width * 0.35, box.y + box.height / 2);
  await page.mouse.move(box.x + box.width * 0.4, box.y + box.height / 2, { steps: 4 });
  await page.waitForTimeout(100);
  const hover = await page.$$eval("#chart-cortisol .u-legend .u-value", (vs) => vs.map((v) => v.textContent));
  check(/^d\d \d\d:\d\d$/.test(hover[0]) && /µg\/dL/.test(hover[1]), `hover shows time and value (${hover.slice(0, 2)})`);
  const hoverActh = await page.$$eval("#chart-acth .u-legend .u-value", (vs) => vs.map((v) => v.textContent));
  check(hoverActh[0] === hover[0], "cursor synchronized across charts");
  // Zoom: drag across a third of the cortisol chart; the x range must shrink, double-click restores.
  const span = () => page.evaluate(() => { const x = window.hpaCharts[0].scales.x; return x.max - x.min; });
  const full = await span();
  await page.mouse.move(box.x + box.width * 0.3, box.y + box.height / 2);
  await page.mouse.down();
  await page.mouse.move(box.x + box.width * 0.6, box.y + box.height / 2, { steps: 5 });
  await page.mouse.up();
  const zoomed = await span();
  check(zoomed < full * 0.5, `drag zooms the time axis (${full.toFixed(0)} h -> ${zoomed.toFixed(1)} h)`);
  await page.mouse.dblclick(box.x + box.width * 0.5, box.y + box.height / 2);
  check(Math.abs((await span()) - full) < 1e-6, "double-click zooms out");

  const measuredRows = await page.$$eval("#measured tbody tr", (rs) => rs.length);
  check(measuredRows === 2, "measured cortisol compared with the prediction");
  const fitText = await page.textContent("#kappa-fit");
  check(/Best-fitting kappa/.test(fitText), `a kappa fitted to the measurements is offered (${fitText.slice(0, 70)}…)`);
  const warnings = await page.$$eval("#warnings li", (ls) => ls.map((l) => l.textContent));
  console.log(`   warnings shown: ${warnings.length}`);

  const [download] = await Promise.all([page.waitForEvent("download"), page.click("#export-schedule")]);
  const csvPath = join(profile, "schedule.csv");
  await download.saveAs(csvPath);
  const { readFileSync } = await import("node:fs");
  const csv = readFileSync(csvPath, "utf8").trim().split("\n");
  check(csv[0] === "day,clock,dose_mg,tablets" && csv.length === 19, `schedule CSV exported (${csv.length - 1} rows)`);
  const [dl2] = await Promise.all([page.waitForEvent("download"), page.click("#export-curves")]);
  await dl2.saveAs(join(profile, "curves.csv"));
  const curves = readFileSync(join(profile, "curves.csv"), "utf8").trim().split("\n");
  check(curves[0].startsWith("t_min,crh,acth,cortisol,reference,dose_mg") && curves.length > 1000, `curves CSV exported (${curves.length - 1} rows)`);

  await page.mouse.move(0, 0);
  if (shot) {
    await page.screenshot({ path: shot, fullPage: true });
    console.log(`   screenshot saved to ${shot}`);
  }
  await page.emulateMedia({ media: "print" });
  const formShown = await page.isVisible("#form");
  check(!formShown && (await page.isVisible("#schedule")), "print layout hides the form and keeps the schedule");
  await page.emulateMedia({ media: "screen" });

  // Use the fitted kappa: it goes into the parameters and the recommendation is asked again.
  const fitted = fitText.match(/kappa \(cortisol rise per mg\): ([0-9.]+)/)[1];
  await page.evaluate(() => { document.querySelector("#status").textContent = ""; });
  await page.click("#use-kappa");
  await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Done"), null, { timeout: 60000 });
  const kappaNow = await page.inputValue("input[data-param=kappa]");
  const edited = await page.$$eval("#warnings li", (ls) => ls.some((l) => l.textContent.includes("edited")));
  check(kappaNow === fitted && edited, `"use kappa" recomputes with kappa = ${kappaNow} and warns of edited parameters`);

  // A bad input: the API's error, naming the field, is shown next to the button.
  expect400 = true;
  await page.fill("#dose-times", "08:15");
  await page.click("#recommend");
  await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Error"), null, { timeout: 30000 });
  const err = await page.textContent("#status");
  check(err.includes("dose_times") && err.includes("08:15"), `a bad dosing time is reported with its field (${err})`);

  check(foreign.length === 0, `no request left the server (${foreign.join(", ") || "none"})`);
  check(errors.length === 0, `no page errors (${errors.join("; ") || "none"})`);
} catch (e) {
  failed = true;
  console.error(e.message);
} finally {
  await context.close();
  rmSync(profile, { recursive: true, force: true });
}
console.log(`e2e ${failed ? "FAILED" : "passed"} in ${((Date.now() - t0) / 1000).toFixed(1)} s`);
console.log(`e2e: ${passed} passed, ${failed ? 1 : 0} failed`);
process.exit(failed ? 1 : 0);

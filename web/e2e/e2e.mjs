// End-to-end test of `hpa serve` in Debian's headless chromium, driven by playwright-core.
//   HPA_URL=http://127.0.0.1:PORT/ node e2e/e2e.mjs [screenshot.png]
// Loads the page, checks its safe defaults, an empty goal and a bad field, asks for a
// recommendation, checks the schedule table, the three charts (drawn, hover values, text
// alternatives), the exports, the clinician's print and the patient's handout, saving and
// reopening a patient, the nmol/L unit (relabelled, never converted), keyboard-only use and a
// 390-px phone; the safe outcome of each path to a wrong plan (unit mix-ups in either direction,
// implausible half-life, rise and current regimen, an implausible fit used only when
// acknowledged), the schedule and its warnings in view after Recommend, "Simulate what they take
// now" with the measured values on it, the gated handout and its sick-day items, plain words for
// a 502 and a stopped server, a slow fit's progress and cancel; the clinical hard stops beside the
// limits (no plan below the daily minimum shown or printed, the override ticked on purpose), the
// clinician's sheet, the patient identifier saved and reopened, candidate regimens side by side,
// the first plan for the patient's own regimen in two actions; the formulations compared (doses as
// the API's, µg/dL and nmol/L) and one chosen for the handout (Plenadren, Efmody, the pump's rates
// and their total), stale after a change; and that the page asked nothing of
// any other host (no CDN). Exits non-zero on the first failed check. Saves the screenshot given,
// and screenshot-phone.png, screenshot-phone-first.png, screenshot-plan.png, screenshot-now.png,
// screenshot-fit.png, screenshot-compare.png, screenshot-formulations.png, clinician-sheet.png and
// handout.png next to it.
import { chromium } from "playwright-core";
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { dirname, join } from "node:path";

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
// HPA_STATIC=crates/hpa/src/web/static serves the page's own files from that folder instead of the
// binary's embedded copies: an edit of the page is tried without rebuilding the server.
if (process.env.HPA_STATIC) {
  const { readFileSync: read } = await import("node:fs");
  const types = { "/": "text/html; charset=utf-8", "/app.js": "text/javascript; charset=utf-8", "/style.css": "text/css; charset=utf-8" };
  await context.route((u) => u.origin === new URL(url).origin && u.pathname in types, (route) => {
    const path = new URL(route.request().url()).pathname;
    route.fulfill({ status: 200, contentType: types[path], body: read(join(process.env.HPA_STATIC, path === "/" ? "index.html" : path.slice(1))) });
  });
}
try {
  const page = context.pages()[0] ?? (await context.newPage());
  const origin = new URL(url).origin;
  const foreign = [];
  const errors = [];
  await page.route("**/*", (route) => {
    const u = route.request().url();
    if (u.startsWith(origin) || u.startsWith("blob:") || u.startsWith("data:")) return route.fallback();
    foreign.push(u);
    return route.abort();
  });
  page.on("pageerror", (e) => errors.push(`page error: ${e.message}`));
  let expect400 = false; // the deliberate bad request at the end makes chromium log its 400
  let expectNetFailure = false; // the deliberate 502 and the stopped server
  page.on("console", (m) => {
    if (m.type() !== "error") return;
    if (expect400 && m.text().includes("status of 400")) return;
    if (expectNetFailure && m.text().includes("Failed to load resource")) return;
    errors.push(`console: ${m.text()}`);
  });

  const bad = [];
  page.on("response", (r) => { if (r.status() >= 400 && !expect400) bad.push(`${r.status()} ${r.url()}`); });

  await page.goto(url);
  await page.waitForSelector("body[data-ready='1']", { timeout: 10000 });
  await page.waitForTimeout(300);
  check(bad.length === 0, `no failed request on load, favicon included (${bad.join(", ") || "none"})`);
  const options = await page.$$eval("#patient option", (os) => os.map((o) => ({ v: o.value, t: o.textContent })));
  const names = options.map((o) => o.v);
  const hc = names.filter((n) => n.endsWith("-hc"));
  check(hc.length === 0 || (names.indexOf(hc[hc.length - 1]) < names.indexOf("primary") && (await page.inputValue("#patient")) === hc[0]),
    `hydrocortisone presets offered first and chosen by default (${names}; chosen ${await page.inputValue("#patient")})`);
  check(options.filter((o) => ["primary", "secondary"].includes(o.v)).every((o) => /paper's kinetics \(cortisol half-life 6\.2 h/.test(o.t)),
    "the paper's presets are labelled with their 6.2-h half-life");
  check((await page.inputValue("#start")) === "current_regimen", "the plan starts from the current regimen by default");
  const unlabelled = await page.$$eval("input, select, textarea", (es) => es.filter((e) => !(e.labels?.length) && !e.getAttribute("aria-label")).map((e) => e.id || e.name));
  check(unlabelled.length === 0, `every input has a label (${unlabelled.join(", ") || "all"})`);

  // The physician's terms: half-life and rise per 10 mg, converted to the model's w3 and kappa.
  await page.selectOption("#patient", "primary");
  const hl = Number(await page.inputValue("#half-life"));
  check(Math.abs(hl - Math.LN2 / 0.001871 / 60) < 0.01, `primary's half-life shown as ${hl} h (ln 2 / w3)`);
  await page.fill("#half-life", "1.5");
  const w3 = Number(await page.inputValue("input[data-param=w3]"));
  check(Math.abs(w3 - Math.LN2 / 90) < 1e-8, `a half-life of 1.5 h sets w3 = ${w3} /min`);
  await page.fill("#rise", "12");
  check(Number(await page.inputValue("input[data-param=kappa]")) === 1.2, "a rise of 12 µg/dL per 10 mg sets kappa = 1.2");
  await page.click("#reset-params");
  check(Number(await page.inputValue("input[data-param=w3]")) === 0.001871, "reset restores the model's values");

  // The published healthy profile is the default goal; an empty constant goal is a clear error at
  // the goal, not a zero-dose plan.
  check(await page.isChecked("#goal-healthy"), "the healthy 24-h profile is the default goal");
  await page.check("#goal-constant");
  await page.fill("#goal-level", "");
  await page.click("#recommend");
  const goalErr = await page.evaluate(() => {
    const g = document.querySelector("#goal-level");
    const ids = (g.getAttribute("aria-describedby") ?? "").split(" ");
    const msg = ids.map((i) => document.getElementById(i)).find((e) => e?.classList.contains("field-error"));
    return { invalid: g.getAttribute("aria-invalid"), msg: msg?.textContent ?? "", hidden: document.querySelector("#results").hidden, focused: document.activeElement === g };
  });
  check(goalErr.invalid === "true" && /^Goal: enter the cortisol level/.test(goalErr.msg) && goalErr.hidden && goalErr.focused,
    `an empty goal is refused at the goal field (${goalErr.msg})`);

  await page.check("#goal-constant");
  await page.fill("#goal-level", "10");
  await page.selectOption("#dose-step", "2.5");
  await page.fill("#measurements", "7, 09:00, 16.5\n7, 15:00, 7.2");
  const tReq = Date.now();
  await page.click("#recommend");
  await page.waitForFunction(() => document.querySelectorAll("#schedule tbody tr").length > 0 && !document.querySelector("#recommend").disabled, null, { timeout: 60000 });
  console.log(`   recommendation shown after ${Date.now() - tReq} ms`);
  const status = await page.textContent("#status");
  check(status.startsWith("Done"), `status says done (${status})`);
  check((await page.$$eval("[aria-invalid=true]", (es) => es.length)) === 0, "the goal's error is gone after a good request");

  const rows = await page.$$eval("#schedule tbody tr", (rs) => rs.map((r) => Array.from(r.cells, (c) => c.textContent.trim())));
  const doses = rows.filter((r) => /^\d\d:\d\d$/.test(r[1]));
  const totals = rows.filter((r) => r[1] === "Total");
  check(doses.length === 18, `schedule lists 3 doses a day for 6 days (${doses.length})`);
  check(totals.length === 6, `one daily total per day (${totals.length})`);
  const firstTime = (await page.inputValue("#dose-times")).split(",")[0];
  check(doses[0][0] === "Day 1" && doses[0][1] === firstTime, `first row is day 1 at the first dosing time, ${firstTime} (${doses[0]})`);
  check(doses.every((r) => /^\d+(\.\d+)? mg$/.test(r[2])), "every dose in mg");
  check(doses.every((r) => r[3] === "none" || /^(\d*½?) × (5|10|20) mg/.test(r[3]) || r[2] === "0 mg"), `every dose in tablets (e.g. "${doses[0][3]}")`);
  check(totals.every((r) => parseFloat(r[2]) >= 15 && parseFloat(r[2]) <= 25), "every daily total within the guideline's 15–25 mg");
  const hint = await page.textContent("#schedule-hint");
  check(hint.includes("switching from the current regimen"), "the schedule says it starts from the current regimen");

  const charts = await page.$$eval(".chart .uplot canvas", (cs) => cs.map((c) => {
    const ctx = c.getContext("2d");
    const d = ctx.getImageData(0, 0, c.width, c.height).data;
    let ink = 0;
    for (let i = 3; i < d.length; i += 4) if (d[i] > 0) ink++;
    return { w: c.width, h: c.height, ink };
  }));
  check(charts.length === 3 && charts.every((c) => c.w > 300 && c.h > 100 && c.ink > 1000), `three charts drawn (${JSON.stringify(charts)})`);
  const legend = await page.$$eval("#chart-cortisol .u-legend th", (ths) => ths.map((t) => t.textContent.trim()));
  check(["Recommended", "Goal", "20 mg/day, what they take now", "25 mg/day", "Dose"].every((s) => legend.some((l) => l.includes(s))) && !legend.some((l) => l.includes("Measured")),
    `cortisol chart has goal, the current and the standard regimens, and no measured points on the plan's days (${legend})`);
  // The schedule, its warnings and overrides in view, and the focus on them, after Recommend.
  const inView = await page.evaluate(() => {
    const block = document.querySelector("#plan-block");
    const rect = (e) => e.getBoundingClientRect();
    const within = (e) => rect(e).top >= -1 && rect(e).top < innerHeight - 40;
    const warn = document.querySelector("#warnings .warning");
    return { focused: document.activeElement === block, block: within(block), warn: warn ? within(warn) : null, title: within(document.querySelector("#results-title")) };
  });
  check(inView.focused && inView.block && inView.title && inView.warn !== false, `after Recommend the schedule and its warnings are in view and focused (${JSON.stringify(inView)})`);
  const yMax = await page.evaluate(() => window.hpaCharts.map((c) => c.scales.y.max));
  check(yMax[0] >= 25 && yMax[1] >= 50 && yMax[2] >= 28, `every chart's axis shows the whole normal range (y max ${yMax.map((y) => y.toFixed(0))})`);
  const alt = await page.evaluate(() => ["cortisol", "acth", "crh"].map((k) => document.getElementById(`chart-${k}-text`).textContent));
  check(alt.every((t) => /normal range/.test(t)) && /Cortisol on days 2–6/.test(alt[0]), `each chart has a text summary (${alt[0].slice(0, 60)}…)`);
  const tableRows = await page.$$eval("#chart-table tbody tr", (rs) => rs.length);
  check(tableRows === 24, `the curves as an hourly table (${tableRows} rows)`);

  await page.locator("#chart-cortisol").scrollIntoViewIfNeeded();
  const box = await page.locator("#chart-cortisol .u-over").boundingBox();
  await page.mouse.move(box.x + box.width * 0.35, box.y + box.height / 2);
  await page.mouse.move(box.x + box.width * 0.4, box.y + box.height / 2, { steps: 4 });
  await page.waitForTimeout(100);
  const hover = await page.$$eval("#chart-cortisol .u-legend .u-value", (vs) => vs.map((v) => v.textContent));
  check(/^d\d \d\d:\d\d$/.test(hover[0]) && /µg\/dL/.test(hover[1]), `hover shows time and value (${hover.slice(0, 2)})`);
  const hoverActh = await page.$$eval("#chart-acth .u-legend .u-value", (vs) => vs.map((v) => v.textContent));
  check(hoverActh[0] === hover[0], "cursor synchronized across charts");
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

  check(await page.isHidden("#empty-state"), "the first-visit guide gives way to the results");
  check(await page.isHidden("#fit-result"), "no fit is shown before “Fit” is pressed");
  const warnings = await page.$$eval("#warnings li", (ls) => ls.map((l) => l.textContent));
  console.log(`   warnings shown: ${warnings.length}`);

  const { readFileSync } = await import("node:fs");
  const fetchDownload = async (selector, name) => {
    const [d] = await Promise.all([page.waitForEvent("download"), page.click(selector)]);
    const path = join(profile, name);
    await d.saveAs(path);
    return readFileSync(path, "utf8");
  };
  // The clinician's sheet as printed: its text and daily totals printed on the clinician's sheet and the every-day total of the handout [mg].
  const sheetOf = async () => {
    await page.evaluate(() => { window.print = () => {}; });
    await page.click("#print");
    await page.emulateMedia({ media: "print" });
    const v = await page.evaluate(() => ({
      shown: getComputedStyle(document.querySelector("#sheet")).display !== "none",
      main: getComputedStyle(document.querySelector("main")).display,
      handout: getComputedStyle(document.querySelector("#handout")).display,
      text: document.querySelector("#sheet").innerText,
      totals: [...document.querySelectorAll("#sheet .sheet-plan tbody tr td:nth-child(3)")].map((t) => parseFloat(t.textContent)),
    }));
    await page.emulateMedia({ media: "screen" });
    await page.evaluate(() => document.body.classList.remove("print-sheet"));
    return v;
  };
  const csv = (await fetchDownload("#export-schedule", "schedule.csv")).trim().split("\n");
  check(csv[0] === "day,clock,dose_mg,tablets" && csv.length === 19, `schedule CSV exported (${csv.length - 1} rows)`);
  const curves = (await fetchDownload("#export-curves", "curves.csv")).trim().split("\n");
  check(curves[0].startsWith("t_min,crh,acth,cortisol,reference,dose_mg") && curves.length > 1000, `curves CSV exported (${curves.length - 1} rows)`);

  await page.mouse.move(0, 0);
  await page.emulateMedia({ media: "print" });
  check(!(await page.isVisible("#form")) && (await page.isVisible("#schedule")) && !(await page.isVisible("#handout")) && !(await page.isVisible("#stale")),
    "the clinician's print hides the form, the handout and the (hidden) out-of-date banner, keeps the schedule");
  await page.emulateMedia({ media: "screen" });

  // The handout for the patient: its print view and its download.
  await page.fill("#handout-name", "Test Patient 0042");
  await page.fill("#handout-prescriber", "Dr. Example");
  await page.evaluate(() => { window.print = () => {}; });
  await page.click("#print-handout");
  await page.emulateMedia({ media: "print" });
  const handoutPrint = await page.evaluate(() => ({
    shown: getComputedStyle(document.querySelector("#handout")).display !== "none",
    main: getComputedStyle(document.querySelector("main")).display,
    text: document.querySelector("#handout").innerText,
  }));
  check(handoutPrint.shown && handoutPrint.main === "none", "“Print handout” prints the handout alone");
  await page.emulateMedia({ media: "screen" });
  await page.evaluate(() => document.body.classList.remove("print-handout"));
  const handout = await fetchDownload("#download-handout", "handout.html");
  const timesRows = (handout.match(/<td class="time">/g) ?? []).length;
  check(/Test Patient 0042/.test(handout) && /Dr\. Example/.test(handout) && /Every day/.test(handout) && timesRows >= 1,
    `handout HTML with name, prescriber and a typical day (${timesRows} time rows)`);
  check(/double/.test(handout) && /100 mg/.test(handout) && /research tool/.test(handout) && /tablet/.test(handout) && (/replaces your present hydrocortisone \(20 mg a day\)/.test(handout) || /The first day is the change-over from your present tablets/.test(handout)),
    "handout has the change from the present 20 mg/day (or the change-over day), the sick-day rules, the emergency injection and the disclaimer");
  check(handoutPrint.text.includes("Every day") && handoutPrint.text.includes("Test Patient 0042"), "print view and download say the same");

  // Save the patient, change the form, open the file again: the form comes back.
  await page.fill("#patient-id", "ID 7731");
  const saved = JSON.parse(await fetchDownload("#save-patient", "patient.json"));
  check(saved.format === "hpa-patient" && saved.patient === "primary" && saved.goal.level_ug_dl === 10 && saved.measurements.length === 2 &&
    saved.limits.dose_step_mg === 2.5 && saved.current_regimen === "hc20" && !("name" in saved) && saved.patient_id === "ID 7731" &&
    saved.limits.daily_min_mg === 15 && saved.limits.min_doses_per_day === 2,
    `patient saved as JSON (${Object.keys(saved).join(",")})`);
  await page.selectOption("#patient", "secondary");
  await page.fill("#goal-level", "7");
  await page.fill("#measurements", "");
  await page.fill("#patient-id", "someone else");
  check(await page.isVisible("#stale"), "changing an input marks the results out of date");
  await page.setInputFiles("#load-patient", join(profile, "patient.json"));
  await page.waitForFunction(() => document.querySelector("#file-status").textContent.startsWith("Opened"));
  const restored = await page.evaluate(() => [document.querySelector("#patient").value, document.querySelector("#goal-level").value, document.querySelector("#measurements").value.split("\n").length, document.querySelector("#dose-step").value, document.querySelector("#patient-id").value]);
  check(restored.join() === "primary,10,2,2.5,ID 7731", `opening the file restores the patient and its identifier (${restored})`);

  // A bad input: the error sits at its field in the page's words, and the old results are gone.
  expect400 = true;
  await page.fill("#dose-times", "25:00,14:00");
  await page.click("#recommend");
  await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Not computed"), null, { timeout: 30000 });
  const fieldErr = await page.evaluate(() => {
    const f = document.querySelector("#dose-times");
    const err = document.getElementById((f.getAttribute("aria-describedby") ?? "").split(" ")[0]);
    return { invalid: f.getAttribute("aria-invalid"), text: err?.textContent ?? "", hidden: document.querySelector("#results").hidden, next: f.nextElementSibling === err };
  });
  check(fieldErr.invalid === "true" && fieldErr.next && /^Dosing times: [`“]?25:00[`”]?; expected HH:MM/.test(fieldErr.text) && !/dose_times|ts_min/.test(fieldErr.text),
    `a bad dosing time is shown at its field in the page's words (${fieldErr.text})`);
  check(fieldErr.hidden, "the previous results are gone after the failed request");
  expect400 = false;
  await page.fill("#dose-times", "07:30,12:00,17:00");

  // The unit: nmol/L relabels, never rewrites, the typed values; the results follow; remembered.
  const measuredBefore = await page.inputValue("#measurements");
  await page.selectOption("#unit", "nmol_l");
  check((await page.inputValue("#goal-level")) === "10" && (await page.inputValue("#measurements")) === measuredBefore,
    `the typed goal and measured values keep their numbers under nmol/L (${await page.inputValue("#goal-level")})`);
  const unitNote = await page.textContent("#unit-note");
  check(/kept as typed and now read as nmol\/L: check them/.test(unitNote), `the unit change says the typed numbers were kept (${unitNote})`);
  expect400 = true;
  await page.click("#recommend");
  await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Not computed"), null, { timeout: 30000 });
  const relabelled = await page.evaluate(() => document.getElementById("goal-level-error")?.textContent ?? "");
  check(/^Goal: 10 nmol\/L is below the physiological floor of 41 nmol\/L/.test(relabelled) && await page.isHidden("#results"),
    `a goal of 10 read as nmol/L is refused, not planned (${relabelled})`);
  expect400 = false;
  await page.fill("#goal-level", "");
  await page.click("#recommend");
  const emptyNmol = await page.evaluate(() => document.getElementById("goal-level-error")?.textContent ?? "");
  check(/^Goal: enter the cortisol level to aim for, for example 276 nmol\/L/.test(emptyNmol), `an empty goal under nmol/L is refused in nmol/L (${emptyNmol})`);
  await page.fill("#goal-level", "10");
  await page.reload();
  await page.waitForSelector("body[data-ready='1']");
  check((await page.inputValue("#unit")) === "nmol_l", "the unit is remembered after a reload");
  check(await page.isVisible("#restore-patient"), "the last patient is offered after a reload");
  await page.click("#restore-patient");
  check((await page.inputValue("#goal-level")) === "275.9" && (await page.inputValue("#patient")) === "primary", "the last patient restored in nmol/L");

  // Keyboard only: Tab to the goal, type it, Tab to the button, Enter.
  await page.focus("body");
  let tabs = 0;
  while (tabs < 120 && (await page.evaluate(() => document.activeElement?.id)) !== "goal-level") { await page.keyboard.press("Tab"); tabs++; }
  await page.keyboard.press("Control+A");
  await page.keyboard.type("300");
  while (tabs < 160 && (await page.evaluate(() => document.activeElement?.id)) !== "recommend") { await page.keyboard.press("Tab"); tabs++; }
  await page.keyboard.press("Enter");
  await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Done"), null, { timeout: 60000 });
  const nmolAxis = await page.evaluate(() => window.hpaCharts[0].series[1].label + " " + document.querySelector("#chart-cortisol .u-title").textContent);
  check(/nmol\/L/.test(nmolAxis) && (await page.$$eval("#schedule tbody tr", (r) => r.length)) > 0,
    `recommended with the keyboard alone (${tabs} Tab presses), chart in nmol/L (${nmolAxis})`);

  // Fit this patient: a day curve after a week on hc20 (docs/examples/fit-day-curve.csv, nmol/L).
  const dayCurve = "7, 07:30, 4\n7, 09:00, 489\n7, 10:00, 255\n7, 12:00, 130\n7, 13:30, 60\n7, 15:00, 171\n7, 17:00, 89\n7, 19:30, 27\n7, 22:00, 103";
  // The unit mixed up: nmol/L-sized values under µg/dL are refused at the field, nothing fitted.
  expect400 = true;
  await page.selectOption("#unit", "ug_dl");
  await page.fill("#measurements", dayCurve);
  await page.fill("#fit-days", "7");
  await page.click("#fit");
  await page.waitForFunction(() => document.querySelector("#fit-status").textContent.startsWith("Not fitted"), null, { timeout: 60000 });
  const mixUp = await page.evaluate(() => {
    const f = document.querySelector("#measurements");
    const err = document.getElementById((f.getAttribute("aria-describedby") ?? "").split(" ")[0]);
    return { invalid: f.getAttribute("aria-invalid"), text: err?.textContent ?? "", hidden: document.querySelector("#fit-result").hidden };
  });
  check(mixUp.invalid === "true" && /^Measured cortisol, line 2: cortisol 489 µg\/dL is implausible/.test(mixUp.text) && /choose nmol\/L as the cortisol unit/.test(mixUp.text) && !/cortisol_/.test(mixUp.text) && mixUp.hidden,
    `nmol/L values under µg/dL are refused at the field (${mixUp.text})`);
  expect400 = false;
  // In nmol/L: fitted, in a physician's terms, with its chart and table.
  await page.selectOption("#unit", "nmol_l");
  await page.fill("#measurements", dayCurve);
  await page.click("#fit");
  await page.waitForFunction(() => document.querySelector("#fit-status").textContent.startsWith("Fitted"), null, { timeout: 90000 });
  const fitShown = await page.evaluate(() => {
    const cells = (p) => [...(document.querySelector(`#fit-params tr[data-param=${p}]`)?.querySelectorAll("th, td") ?? [])].map((c) => c.textContent);
    return { w3: cells("w3"), kappa: cells("kappa"), invalid: document.querySelector("#measurements").getAttribute("aria-invalid") };
  });
  const hlFit = fitShown.w3.map((x) => parseFloat(x));
  // The day curve was made with w3 = 0.00722 /min: a half-life of ln 2 / w3 = 1.60 h.
  check(fitShown.w3[0] === "Cortisol half-life" && Math.abs(hlFit[1] - Math.LN2 / 0.00722 / 60) < 0.15 && /^\d\.\d\d–\d\.\d\d h$/.test(fitShown.w3[2]) &&
    parseFloat(fitShown.w3[2]) < hlFit[1] && hlFit[1] < parseFloat(fitShown.w3[2].split("–")[1]) && fitShown.invalid === null,
    `fitted half-life shown with its 95 % interval (${fitShown.w3.join(" | ")})`);
  // kappa = 2.0 µg/dL per mg: 20 µg/dL = 552 nmol/L per 10 mg.
  const rise = parseFloat(fitShown.kappa[1]);
  check(fitShown.kappa[0] === "Rise per 10 mg" && /nmol\/L/.test(fitShown.kappa[1]) && Math.abs(rise - 20 * 27.59) < 80,
    `fitted rise per 10 mg in nmol/L (${fitShown.kappa.join(" | ")})`);
  const fitChart = await page.evaluate(() => ({ labels: window.hpaFitChart?.series.map((s) => s.label) ?? [], canvas: !!document.querySelector("#chart-fit canvas"),
    text: document.querySelector("#chart-fit-text").textContent, rows: document.querySelectorAll("#fit-table tbody tr").length }));
  check(fitChart.canvas && ["Fitted patient", "Model before fitting", "Measured", "90 % band (upper)"].every((l) => fitChart.labels.includes(l)) &&
    /nmol\/L/.test(fitChart.text) && fitChart.rows === 9, `fit chart with measured, fitted, band and population, and its text and table (${fitChart.rows} rows)`);
  // Use the fitted patient: a plan for it, from the regimen it was measured on, said so.
  await page.evaluate(() => { document.querySelector("#status").textContent = ""; });
  await page.click("#use-fit");
  await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Done"), null, { timeout: 60000 });
  const fittedPlan = await page.evaluate(() => ({ note: document.querySelector("#fitted-plan-note").hidden ? "" : document.querySelector("#fitted-plan-note").textContent,
    doses: document.querySelectorAll("#schedule tbody tr:not(.total)").length, hint: document.querySelector("#schedule-hint").textContent }));
  check(/^This plan is for the fitted patient: cortisol half-life/.test(fittedPlan.note) && fittedPlan.doses > 0 && /switching from the current regimen/.test(fittedPlan.hint),
    `“Use the fitted patient” gives a schedule for it (${fittedPlan.doses} doses; ${fittedPlan.note.slice(0, 90)}…)`);
  const postShown = await page.evaluate(() => ({ labels: window.hpaCharts[0].series.map((s) => s.label), text: document.querySelector("#chart-cortisol-text").textContent }));
  const below = fittedPlan.note.match(/falls below 83 nmol\/L in (\d+) % of them/);
  check(below && Number(below[1]) <= 100 && /200 patients the fit allows/.test(fittedPlan.note) && postShown.labels.includes("Fit's 90 % band (upper)") && /the 90 % band/.test(postShown.text),
    `the plan on the fit's uncertainty: band on the cortisol chart, ${below?.[1]} % of the draws below 3 µg/dL`);
  const fittedHandout = await fetchDownload("#download-handout", "handout-fitted.html");
  check(/from your own cortisol measurements \(9 blood tests on 20 mg\/day/.test(fittedHandout) && !/not from measurements of you/.test(fittedHandout),
    "the handout of a plan for the fitted patient says it was made from the patient's measurements");
  const fittedSheet = await sheetOf();
  check(/The fit\n+Quantity\s+Fitted\s+95 % interval\s+Before fitting\n+Cortisol half-life\s+\d\.\d\d h\s+\d\.\d\d–\d\.\d\d h/.test(fittedSheet.text) &&
    /Rise per 10 mg\s+\d+ nmol\/L\s+\d+–\d+ nmol\/L/.test(fittedSheet.text) && /The plan is for the fitted patient/.test(fittedSheet.text) &&
    /7\s+09:00\s+489 nmol\/L/.test(fittedSheet.text), "the clinician's sheet of a plan for the fitted patient has the fit with its 95 % intervals and the values as typed in nmol/L");
  if (shot) {
    await page.locator("#fit-result").screenshot({ path: join(dirname(shot), "screenshot-fit.png") });
  }
  await page.fill("#measurements", "");
  check(await page.isHidden("#fit-result"), "changing the measured values removes the fit");
  await page.click("#recommend");
  await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Done"), null, { timeout: 60000 });
  check(await page.isHidden("#fitted-plan-note"), "“Recommend doses” plans for the model as entered again");
  await page.selectOption("#unit", "ug_dl");


  // ---------- what the patient takes now, and one meaning of "day" ----------
  // The measured values are days on the current regimen (day 7 = after a week on it), the same
  // entries the fit reads; "Simulate what they take now" draws them against that regimen.
  await page.check("#goal-healthy");
  await page.selectOption("#unit", "nmol_l");
  await page.fill("#measurements", dayCurve);
  await page.fill("#fit-days", "");
  await page.click("#simulate-now");
  await page.waitForFunction(() => document.querySelector("#now-status").textContent.startsWith("Simulated"), null, { timeout: 30000 });
  const nowShown = await page.evaluate(() => ({ labels: window.hpaNowChart?.series.map((s) => s.label) ?? [], rows: document.querySelectorAll("#now-table tbody tr").length,
    summary: document.querySelector("#now-summary").textContent, text: document.querySelector("#chart-now-text").textContent,
    points: window.hpaNowChart?.data[2].filter((v) => v !== null).length }));
  check(nowShown.labels.includes("What they take now") && nowShown.labels.includes("Measured") && nowShown.rows === 9 && nowShown.points === 9 &&
    /^20 mg\/day \(hc20\) for 7 days/.test(nowShown.summary) && /9 measured values are drawn/.test(nowShown.text),
    `“Simulate what they take now” draws the 9 measured values (day 7) on the current regimen's curve (${nowShown.summary.slice(0, 60)}…)`);
  check(/day on this regimen/.test(await page.textContent("#measurements-hint")), "the day numbering is explained where it is typed");
  const nowWarn = await page.textContent("#now-warnings");
  check(/differs from the model's prediction/.test(nowWarn) && /“Fit this patient to the measured values”/.test(nowWarn) && !/POST \/api|hpa fit/.test(nowWarn),
    `the mismatch warning names the page's button, not the API (${nowWarn.slice(0, 400)})`);
  if (shot) await page.locator("#now").screenshot({ path: join(dirname(shot), "screenshot-now.png") });
  await page.click("#recommend");
  await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Done"), null, { timeout: 60000 });
  check(true, "“Recommend doses” with day-7 measured values plans (the box has one meaning of day)");

  // ---------- no path to a wrong plan from a unit mistake ----------
  expect400 = true;
  // µg/dL values typed under nmol/L: refused at the box, with the unit to choose.
  const ugCurve = "7, 07:30, 1.2\n7, 09:00, 17.7\n7, 12:00, 4.7\n7, 17:00, 3.2";
  await page.fill("#measurements", ugCurve);
  await page.click("#simulate-now");
  await page.waitForFunction(() => document.querySelector("#now-status").textContent.startsWith("Not simulated"), null, { timeout: 30000 });
  const ugErr = await page.evaluate(() => document.getElementById("measurements-error")?.textContent ?? "");
  check(/^Measured cortisol: .*below 40 nmol\/L/.test(ugErr) && /choose µg\/dL as the cortisol unit/.test(ugErr) && await page.isHidden("#now"),
    `µg/dL values under nmol/L are refused at the box (${ugErr})`);
  // Choosing the unit the message names relabels the values: the numbers stay, now µg/dL.
  await page.selectOption("#unit", "ug_dl");
  check((await page.inputValue("#measurements")) === ugCurve, "choosing µg/dL keeps the typed numbers (never converted)");
  await page.click("#simulate-now");
  await page.waitForFunction(() => document.querySelector("#now-status").textContent.startsWith("Simulated"), null, { timeout: 30000 });
  check(true, "the same numbers read as µg/dL are simulated");

  // Implausible patient fields: refused at the field, never replaced by the preset.
  await page.fill("#measurements", "");
  const fieldRefusal = async (id, value, pattern, what) => {
    await page.click("#reset-params");
    await page.fill(`#${id}`, value);
    await page.click("#recommend");
    await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Not computed"), null, { timeout: 30000 });
    const r = await page.evaluate((id) => ({ err: document.getElementById(`${id}-error`)?.textContent ?? "", invalid: document.getElementById(id).getAttribute("aria-invalid"),
      hidden: document.querySelector("#results").hidden }), id);
    check(pattern.test(r.err) && r.invalid === "true" && r.hidden, `${what} is refused at its field (${r.err})`);
  };
  await fieldRefusal("half-life", "0", /^Cortisol half-life: “0”: enter the cortisol half-life in hours, a positive number/, "a half-life of 0 h");
  await fieldRefusal("half-life", "30", /^Cortisol half-life: a cortisol half-life of 30 h .* is outside 0\.5–12 h/, "a half-life of 30 h");
  await fieldRefusal("rise", "-5", /^Rise per 10 mg: “-5”: enter the rise per 10 mg in µg\/dL, a positive number/, "a rise of −5 µg/dL per 10 mg");
  await fieldRefusal("rise", "549", /^Rise per 10 mg: a rise per 10 mg of 549 µg\/dL .* is outside 2–50 µg\/dL/, "a rise of 549 µg/dL per 10 mg");
  await page.click("#reset-params");
  // A current regimen above 40 mg/day needs the physician's confirmation.
  await page.selectOption("#current-regimen", "custom");
  await page.fill("#custom-regimen", "08:00=60,14:00=30,20:00=20");
  check(await page.isVisible("#confirm-high-box") && /110\.0 mg\/day/.test(await page.textContent("#confirm-high-box")), "a regimen of 110 mg/day asks for confirmation");
  await page.click("#recommend");
  await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Not computed"), null, { timeout: 30000 });
  const highErr = await page.evaluate(() => document.getElementById("custom-regimen-error")?.textContent ?? "");
  check(/^What the patient takes now: 110 mg\/day is above 40 mg\/day/.test(highErr), `an unconfirmed 110 mg/day is refused by the server (${highErr})`);
  await page.selectOption("#current-regimen", "hc20");
  expect400 = false;

  // A fit outside the published kinetics: the day curve typed as day 1 (not day 7 on the regimen).
  await page.selectOption("#unit", "nmol_l");
  await page.fill("#measurements", dayCurve.replace(/^7,/gm, "1,"));
  await page.fill("#fit-days", "");
  await page.click("#fit");
  await page.waitForFunction(() => /^(Fitted|Not fitted)/.test(document.querySelector("#fit-status").textContent), null, { timeout: 90000 });
  const implausible = await page.evaluate(() => ({ status: document.querySelector("#fit-status").textContent, shown: !document.querySelector("#fit-implausible").hidden,
    text: document.querySelector("#fit-implausible").textContent, disabled: document.querySelector("#use-fit").disabled, ack: !document.querySelector("#fit-ack-box").hidden,
    hl: document.querySelector("#fit-params tr[data-param=w3] td")?.textContent }));
  check(implausible.shown && /^This fit is implausible/.test(implausible.text) && /day numbering/.test(implausible.text) && implausible.disabled && implausible.ack,
    `a fit with a half-life of ${implausible.hl} is flagged and cannot be used unacknowledged (${implausible.text.slice(0, 120)}…)`);
  await page.check("#fit-ack");
  check(!(await page.isDisabled("#use-fit")), "the explicit acknowledgement enables “Use the fitted patient”");
  await page.click("#use-fit");
  await page.waitForFunction(() => /^(Done|Not computed)/.test(document.querySelector("#status").textContent), null, { timeout: 60000 });
  const ackPlan = await page.textContent("#status");
  check(/^Done/.test(ackPlan) && await page.isVisible("#fitted-plan-note"), `the acknowledged fit is planned on (the server accepts it with the acknowledgement: ${ackPlan})`);
  check(/Acknowledged, implausible fit: /.test((await sheetOf()).text), "the clinician's sheet lists the implausible fit as acknowledged");

  // A slow fit shows its elapsed time and can be cancelled.
  await page.route("**/api/fit", async (route) => { await new Promise((r) => setTimeout(r, 2500)); try { await route.continue(); } catch (e) { /* cancelled */ } });
  await page.fill("#measurements", dayCurve);
  expectNetFailure = true;
  await page.click("#fit");
  await page.waitForTimeout(1300);
  const slow = await page.textContent("#fit-status");
  check(/^Fitting the patient to the measured values… 1 s so far \(a fit takes 2–10 s\)\./.test(slow) && await page.isVisible("#fit-cancel"), `a slow fit shows its progress (${slow})`);
  await page.click("#fit-cancel");
  await page.waitForFunction(() => document.querySelector("#fit-status").textContent === "Fit cancelled.");
  check(await page.isHidden("#fit-cancel") && !(await page.isDisabled("#fit")), "the fit is cancelled and can be started again");
  await page.unroute("**/api/fit");
  await page.waitForTimeout(1500);

  // A gateway's HTML error page and a stopped server: plain words, no parser or network jargon.
  expect400 = true;
  await page.fill("#measurements", "");
  await page.route("**/api/recommend", (route) => route.fulfill({ status: 502, contentType: "text/html", body: "<html><body><h1>502 Bad Gateway</h1></body></html>" }));
  await page.click("#recommend");
  await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Not computed"), null, { timeout: 30000 });
  const s502 = await page.textContent("#status");
  check(/^Not computed: the server answered with an error page \(HTTP 502/.test(s502) && !/JSON|token|Unexpected/.test(s502), `a 502 page is reported in plain words (${s502})`);
  check(await page.evaluate(() => document.activeElement?.id) === "recommend", "the focus stays on “Recommend doses” after a failure");
  await page.unroute("**/api/recommend");
  await page.route("**/api/recommend", (route) => route.abort("connectionrefused"));
  await page.click("#recommend");
  await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Not computed"), null, { timeout: 30000 });
  const sDown = await page.textContent("#status");
  check(/the hpa server does not answer/.test(sDown) && !/Failed to fetch/.test(sDown), `a stopped server is reported in plain words (${sDown})`);
  await page.unroute("**/api/recommend");
  expect400 = false;
  expectNetFailure = false;

  // ---------- the handout: gated, the warnings, the complete sick-day rules ----------
  await page.selectOption("#unit", "ug_dl");
  await page.selectOption("#patient", "primary-hc");
  await page.click("#recommend");
  await page.waitForFunction(() => /^(Done|Not computed)/.test(document.querySelector("#status").textContent), null, { timeout: 60000 });
  const handoutStatus = await page.textContent("#status");
  check(handoutStatus.startsWith("Done"), `the plan for the handout is made (${handoutStatus})`);
  await page.fill("#handout-phone", "+41 44 555 01 23");
  await page.fill("#handout-emergency", "144");
  await page.fill("#handout-fever2", "37.8");
  const planWarnings = await page.$$eval("#warnings li", (ls) => ls.map((l) => l.textContent));
  const fullHandout = await fetchDownload("#download-handout", "handout-full.html");
  const items = {
    "double from the clinic's fever threshold": /Fever of 37\.8 °C or more[^<]*<\/strong> take <strong>double<\/strong>/,
    "triple for a high fever": /Fever of 39\.0 °C or more, or a severe illness:<\/strong> take <strong>three times<\/strong>/,
    "vomiting or diarrhoea": /vomiting or have diarrhoea/,
    "100 mg IM into the thigh": /100 mg, into the muscle of the outer thigh/,
    "hospital even if better": /go to hospital, <strong>even if you feel better/,
    "the clinic's emergency number": /call <strong>144<\/strong>/,
    "when to call": /Call the clinic<\/strong> \(<strong>\+41 44 555 01 23<\/strong>\) if you have been ill for more than 24–48 hours/,
    "surgery, dental work, exercise": /Operations, dental work under anaesthesia, childbirth, strenuous exercise/,
    "missed dose": /A missed dose:/,
    "emergency card and bracelet": /steroid emergency card<\/strong> and wear a <strong>medical-alert bracelet/,
    "fludrocortisone for primary AI": /Fludrocortisone:/,
    "sources": /Simpson et al\. 2020.*Endocrine Society guideline \(Bornstein et al\. 2016\)/,
    "based on the model": /from a model of the body \(“primary-hc”\), not from measurements of you/,
  };
  for (const [what, re] of Object.entries(items)) check(re.test(fullHandout), `the handout has ${what}`);
  check(!/112 or 911/.test(fullHandout), "no hard-coded emergency number");
  check(planWarnings.length === 0 || planWarnings.every((w) => fullHandout.includes(w.replaceAll("&", "&amp;").replaceAll("<", "&lt;").replaceAll(">", "&gt;").replaceAll('"', "&quot;").replaceAll("'", "&#39;"))),
    `the handout carries the plan's ${planWarnings.length} warnings`);
  await page.selectOption("#patient", "secondary-hc");
  await page.click("#recommend");
  await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Done"), null, { timeout: 60000 });
  check(!/Fludrocortisone/.test(await fetchDownload("#download-handout", "handout-secondary.html")), "no fludrocortisone line for secondary AI");
  // Out of date: nothing can be printed or downloaded.
  await page.fill("#days", "5");
  const gated = await page.evaluate(() => ({ print: document.querySelector("#print-handout").disabled, dl: document.querySelector("#download-handout").disabled,
    sheet: document.querySelector("#print").disabled, note: document.querySelector("#handout-status").textContent }));
  check(gated.print && gated.dl && gated.sheet && /out of date/.test(gated.note), `stale results cannot be printed (${gated.note})`);
  await page.fill("#days", "6");
  await page.selectOption("#patient", "primary-hc");

  // ---------- the clinical hard stops, the clinician's sheet, candidates side by side ----------
  await page.reload();
  await page.waitForSelector("body[data-ready='1']");
  await page.evaluate(() => { window.print = () => {}; });
  const stops = await page.evaluate(() => ({ min: document.querySelector("#daily-min").value, max: document.querySelector("#daily-max").value,
    doses: document.querySelector("#min-doses").value, box: document.querySelector("#beyond-box").hidden, hint: document.querySelector("#limits-hint").textContent }));
  check(stops.min === "15" && stops.max === "25" && stops.doses === "2" && stops.box && /^Guideline: 15–25 mg a day in at least 2 doses/.test(stops.hint), `the hard stops beside the daily maximum: ${stops.min}–${stops.max} mg a day, at least ${stops.doses} doses, no override asked`);
  await page.fill("#patient-id", "MRN 0042-17");
  await page.fill("#measurements", "7, 09:00, 14.2\n7, 16:00, 6.1");
  // Totals of the shown schedule [mg].
  const shownTotals = () => page.$$eval("#schedule tbody tr.total td:nth-child(3)", (ts) => ts.map((t) => parseFloat(t.textContent)));
  const handoutTotals = async (name) => [...(await fetchDownload("#download-handout", name)).matchAll(/<td>All day<\/td><td><\/td><td><strong>([\d.]+) mg/g)].map((m) => Number(m[1]));
  const planWith = async () => {
    await page.click("#recommend");
    await page.waitForFunction(() => /^(Done|Not computed)/.test(document.querySelector("#status").textContent), null, { timeout: 60000 });
    return page.textContent("#status");
  };
  // A daily minimum of 20 mg is kept on every day shown and printed.
  await page.fill("#daily-min", "20");
  check((await planWith()).startsWith("Done"), "a plan with a daily minimum of 20 mg");
  const t20 = await shownTotals();
  const sheet20 = await sheetOf();
  const hand20 = await handoutTotals("handout-min20.html");
  check(t20.length === 6 && t20.every((t) => t >= 20 - 1e-9), `no day of the shown plan below the daily minimum of 20 mg (${t20})`);
  check(sheet20.totals.length === 6 && sheet20.totals.every((t) => t >= 20 - 1e-9) && hand20.length >= 1 && hand20.every((t) => t >= 20 - 1e-9),
    `no day below 20 mg on the clinician's sheet (${sheet20.totals}) or the handout (${hand20})`);
  check(sheet20.shown && sheet20.main === "none" && sheet20.handout === "none", "“Print clinician's sheet” prints the sheet alone");
  const sheetItems = {
    "the patient identifier": /Patient ID: MRN 0042-17/,
    "the current regimen": /Current regimen\n+20 mg\/day \(hc20\)/,
    "the measured values with their unit": /7\s+09:00\s+14\.2 µg\/dL/,
    "no fit": /Not fitted: the plan is for the model as entered/,
    "the limits": /20–25 mg per day; at least 2 doses a day/,
    "the hpa version": /hpa version: \d+\.\d+\.\d+/,
    "the date": new RegExp(`Date: ${new Date().toISOString().slice(0, 10)}`),
    "the warnings acknowledged": /Warnings acknowledged/,
  };
  for (const [what, re] of Object.entries(sheetItems)) check(re.test(sheet20.text), `the clinician's sheet has ${what}`);
  // Below the guideline: refused at the field until the physician ticks the override.
  expect400 = true;
  await page.fill("#daily-min", "10");
  const beyondText = await page.textContent("#beyond-text");
  check(await page.isVisible("#beyond-box") && /a minimum of 10 mg a day, below the guideline's 15 mg/.test(beyondText), `a minimum below the guideline asks for the override (${beyondText})`);
  check((await planWith()).startsWith("Not computed"), "without the tick no plan is made");
  const minErr = await page.evaluate(() => ({ invalid: document.querySelector("#daily-min").getAttribute("aria-invalid"), msg: document.querySelector("#daily-min-error")?.textContent ?? "",
    results: document.querySelector("#results").hidden }));
  check(minErr.invalid === "true" && /^Min per day: 10 mg is below the guideline's 15 mg\/day.*tick/.test(minErr.msg) && !/`/.test(minErr.msg) && minErr.results,
    `refused at the field in the page's words, no plan shown (${minErr.msg})`);
  expect400 = false;
  await page.check("#beyond");
  check((await planWith()).startsWith("Done"), "with the tick the plan is made");
  const t10 = await shownTotals();
  const overrideWarn = await page.$$eval("#warnings li", (ls) => ls.map((l) => l.textContent));
  const sheet10 = await sheetOf();
  check(t10.every((t) => t >= 10 - 1e-9) && sheet10.totals.every((t) => t >= 10 - 1e-9), `the lowered minimum of 10 mg is still kept (${t10})`);
  check(overrideWarn.some((w) => /the minimum per day is 10 mg/.test(w)) && /Beyond the guideline, set on purpose by the physician: the minimum per day is 10 mg \(guideline 15 mg\)/.test(sheet10.text) && !/daily-min|OVERRIDE/.test(sheet10.text + overrideWarn.join(" ")),
    `the override is shown with the warnings and on the sheet (${overrideWarn.find((w) => /10/.test(w))})`);
  await page.fill("#min-doses", "1");
  check(/1 dose a day at the fewest, fewer than the guideline's 2/.test(await page.textContent("#beyond-text")) && !(await page.isChecked("#beyond")),
    "fewer doses than the guideline asks again: new words need a new tick");
  await page.fill("#min-doses", "2");
  await page.fill("#daily-min", "15");
  check(await page.isHidden("#beyond-box"), "back within the guideline: no override asked");

  // Candidates side by side: the plan, what they take now and two typed regimens.
  check((await planWith()).startsWith("Done"), "a plan to compare");
  const planEvery = (await handoutTotals("handout-compare.html"))[0];
  await page.fill("#candidate-1", "07:30=10,12:00=5,17:00=5");
  await page.fill("#candidate-2", "08:00=5,16:00=5");
  const tCmp = Date.now();
  await page.click("#compare");
  await page.waitForFunction(() => /compared|Not compared/.test(document.querySelector("#compare-status").textContent), null, { timeout: 60000 });
  console.log(`   comparison shown after ${Date.now() - tCmp} ms`);
  const cmp = await page.$$eval("#candidates tbody tr", (rs) => rs.map((r) => Array.from(r.cells, (c) => c.textContent.trim())));
  check(cmp.length === 4 && /^Recommended plan, every day/.test(cmp[0][0]) && /^What they take now: 20 mg\/day/.test(cmp[1][0]) && /^Candidate 1/.test(cmp[2][0]) && /^Candidate 2/.test(cmp[3][0]),
    `four candidates: the plan, what they take now, two typed (${cmp.map((r) => r[0]).join(" | ")})`);
  check(Number(cmp[0][1]) === Number(planEvery) && cmp[1][1] === "20.0" && cmp[2][1] === "20.0" && cmp[3][1] === "10.0" && cmp[2][2] === "3" && cmp[3][2] === "2",
    `daily doses and doses per day (${cmp.map((r) => `${r[1]} mg/${r[2]}`).join(", ")}; the plan every day ${planEvery} mg)`);
  check(/below the minimum of 15 mg a day/.test(cmp[3][7]) && cmp[2][7] === "", `a candidate below the daily minimum is marked (${cmp[3][7]})`);
  check(Number(cmp[3][6]) < Number(cmp[2][6]) && parseFloat(cmp[3][4]) > parseFloat(cmp[2][4]) && cmp.every((r) => /%$/.test(r[3]) && /%$/.test(r[5])),
    `10 mg/day leaves the patient lower while awake (lowest ${cmp[3][6]} vs ${cmp[2][6]} µg/dL; below the zone ${cmp[3][4]} vs ${cmp[2][4]})`);
  const cchart = await page.evaluate(() => { const c = window.hpaCompareChart; return { series: c.series.map((s) => s.label), x0: c.data[0][0], x1: c.data[0][c.data[0].length - 1],
    band: c.data[1].some((v, i) => v > c.data[2][i]) } });
  check(cchart.series.length === 8 && cchart.x0 === 0 && cchart.x1 === 24 && cchart.band && cchart.series.includes("Recommended plan") && cchart.series.some((s) => /healthy zone/.test(s)),
    `one 24-h chart of the four candidates over the healthy zone (${cchart.series.join(", ")})`);
  check(/healthy zone/.test(await page.textContent("#chart-candidates-text")), "the comparison chart has a text summary");
  if (shot) await page.locator("#candidates-box").screenshot({ path: join(dirname(shot), "screenshot-compare.png") });
  const sheetCmp = await sheetOf();
  check(/Compared regimens/.test(sheetCmp.text) && /Candidate 2 \(08:00=5, 16:00=5\)/.test(sheetCmp.text), "the clinician's sheet carries the comparison");
  await page.fill("#patient-id", "MRN 0042-18");
  check(await page.isHidden("#stale") && /Patient ID: MRN 0042-18/.test((await sheetOf()).text) && /MRN 0042-18/.test(await fetchDownload("#download-handout", "handout-id.html")),
    "a corrected identifier needs no new plan: the sheet and the handout print it");
  if (shot) {
    await page.click("#print");
    await page.emulateMedia({ media: "print" });
    await page.screenshot({ path: join(dirname(shot), "clinician-sheet.png"), fullPage: true });
    await page.emulateMedia({ media: "screen" });
    await page.evaluate(() => document.body.classList.remove("print-sheet"));
  }
  expect400 = true;
  await page.fill("#candidate-3", "07:30=abc");
  await page.click("#compare");
  await page.waitForFunction(() => /Not compared/.test(document.querySelector("#compare-status").textContent), null, { timeout: 30000 });
  const cErr = await page.evaluate(() => ({ invalid: document.querySelector("#candidate-3").getAttribute("aria-invalid"), msg: document.querySelector("#candidate-3-error")?.textContent ?? "",
    hidden: document.querySelector("#candidates-result").hidden }));
  check(cErr.invalid === "true" && /^Candidate 3: /.test(cErr.msg) && cErr.hidden, `a bad candidate is refused at its box (${cErr.msg})`);
  expect400 = false;
  await page.fill("#candidate-3", "");
  await page.fill("#days", "5");
  check(await page.isDisabled("#compare") && await page.isDisabled("#print"), "out of date: no comparison and no sheet");
  await page.fill("#days", "6");
  await page.fill("#patient-id", "");

  // The first plan for the patient's own regimen from an empty page: two actions, type the
  // regimen (which chooses "Other") and press "Recommend doses" (docs/web.md counts the path).
  await page.reload();
  await page.waitForSelector("body[data-ready='1']");
  const tFirst = Date.now();
  await page.fill("#custom-regimen", "07:00=10,12:00=5,16:00=5");
  await page.click("#recommend");
  await page.waitForFunction(() => /^(Done|Not computed)/.test(document.querySelector("#status").textContent), null, { timeout: 60000 });
  const own = await page.evaluate(() => ({ status: document.querySelector("#status").textContent, sel: document.querySelector("#current-regimen").value,
    now: [...document.querySelectorAll("#comparison tbody tr.current")].map((r) => [r.cells[0].textContent, r.cells[1].textContent]) }));
  check(own.status.startsWith("Done") && own.sel === "custom" && own.now.length === 1 && /what they take now/.test(own.now[0][0]) && own.now[0][1] === "20.0",
    `the first plan for the patient's own regimen in two actions, ${Date.now() - tFirst} ms (${JSON.stringify(own.now)})`);
  await page.selectOption("#current-regimen", "hc20");
  check((await page.inputValue("#custom-regimen")) === "", "choosing a named regimen clears the typed one");

  // Keyboard: one Tab to the skip link, Enter to "Recommend doses", Enter to plan; focus on the plan.
  await page.reload();
  await page.waitForSelector("body[data-ready='1']");
  await page.keyboard.press("Tab");
  const first = await page.evaluate(() => document.activeElement?.id);
  await page.keyboard.press("Enter");
  const second = await page.evaluate(() => document.activeElement?.id);
  await page.keyboard.press("Enter");
  await page.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Done"), null, { timeout: 60000 });
  const after = await page.evaluate(() => document.activeElement?.id);
  check(first === "skip-link" && second === "recommend" && after === "plan-block", `one Tab and two Enters to a plan, the focus on it (${first} → ${second} → ${after})`);

  // A phone: 390 px wide, no horizontal scrolling, the results readable.
  const phone = await context.newPage();
  await phone.setViewportSize({ width: 390, height: 844 });
  phone.on("pageerror", (e) => errors.push(`phone page error: ${e.message}`));
  await phone.goto(url);
  await phone.waitForSelector("body[data-ready='1']");
  const guide = await phone.evaluate(() => ({ top: document.querySelector("#empty-state").getBoundingClientRect().top, form: document.querySelector("#form").getBoundingClientRect().top }));
  check(guide.top < guide.form && guide.top < 844, `on a phone's first visit the guide comes before the form (${JSON.stringify(guide)})`);
  if (shot) await phone.screenshot({ path: join(dirname(shot), "screenshot-phone-first.png") });
  await phone.click("#recommend");
  await phone.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Done"), null, { timeout: 60000 });
  const phoneView = await phone.evaluate(() => {
    const r = document.querySelector("#plan-block").getBoundingClientRect();
    return { focused: document.activeElement?.id, top: r.top };
  });
  check(phoneView.focused === "plan-block" && phoneView.top >= -1 && phoneView.top < 200, `on a phone the schedule and its warnings are scrolled into view (${JSON.stringify(phoneView)})`);
  const widths = await phone.evaluate(() => ({ doc: document.documentElement.scrollWidth, body: document.body.scrollWidth,
    wide: [...document.querySelectorAll("body *")].filter((e) => e.getBoundingClientRect().right > 391 && !e.closest(".table-wrap") && getComputedStyle(e).position !== "absolute").map((e) => e.id || e.className || e.tagName).slice(0, 5) }));
  check(widths.doc <= 390 && widths.body <= 390 && widths.wide.length === 0, `390 px wide without horizontal scroll (${JSON.stringify(widths)})`);
  if (shot) {
    await phone.evaluate(() => document.querySelector("#results").scrollIntoView({ block: "start" }));
    await phone.screenshot({ path: join(dirname(shot), "screenshot-phone.png"), fullPage: false });
  }
  await phone.close();

  // ---------- formulations compared for the default patient, one chosen for the handout ----------
  {
    const fp = await context.newPage();
    await fp.setViewportSize({ width: 1400, height: 1000 });
    await fp.route("**/*", (route) => {
      const u = route.request().url();
      if (u.startsWith(origin) || u.startsWith("blob:") || u.startsWith("data:")) return route.fallback();
      foreign.push(u);
      return route.abort();
    });
    fp.on("pageerror", (e) => errors.push(`page error: ${e.message}`));
    await fp.goto(url);
    await fp.waitForSelector("body[data-ready='1']");
    await fp.selectOption("#unit", "ug_dl");
    await fp.evaluate(() => { window.print = () => {}; });
    const download = async (name) => {
      const [d] = await Promise.all([fp.waitForEvent("download"), fp.click("#download-handout")]);
      const path = join(profile, name);
      await d.saveAs(path);
      return readFileSync(path, "utf8");
    };
    const sheetText = async () => {
      await fp.click("#print");
      const text = await fp.evaluate(() => document.querySelector("#sheet").innerText);
      await fp.evaluate(() => document.body.classList.remove("print-sheet"));
      return text;
    };
    await fp.click("#recommend");
    await fp.waitForFunction(() => /^(Done|Not computed)/.test(document.querySelector("#status").textContent), null, { timeout: 60000 });
    check((await fp.textContent("#status")).startsWith("Done"), "a plan of the default patient to compare formulations for");
    const irHandout = await download("handout-forms-ir.html");
    check(/<td class="time">12:00<\/td>/.test(irHandout), "the recommended plan's handout has a 12:00 tablet line");
    const tF = Date.now();
    await fp.click("#compare-formulations");
    await fp.waitForFunction(() => /planned|Not compared/.test(document.querySelector("#formulations-status").textContent), null, { timeout: 120000 });
    console.log(`   formulations shown after ${Date.now() - tF} ms`);
    const patient = await fp.inputValue("#patient");
    const api = await fp.evaluate(async (p) => (await (await fetch("/api/compare", { method: "POST", headers: { "content-type": "application/json" },
      body: JSON.stringify({ patient: p, reference: "healthy", formulations: ["ir", "plenadren", "efmody", "pump"] }) })).json()), patient);
    const rowsOf = () => fp.$$eval("#formulations tbody tr", (rs) => rs.map((r) => ({ f: r.dataset.formulation, cells: Array.from(r.cells, (c) => c.textContent.trim()) })));
    const rowsF = await rowsOf();
    check(rowsF.length === 4 && rowsF.map((r) => r.f).join() === "ir,plenadren,efmody,pump" && api.rows.map((r) => r.formulation).join() === "ir,plenadren,efmody,pump",
      `four formulations in one table (${rowsF.map((r) => r.cells[1]).join(" | ")})`);
    check(rowsF.every((r, i) => Number(r.cells[3]) === Number(api.rows[i].daily_mg.toFixed(1)) && Number(r.cells[3]) > 0),
      `the daily doses are the API's (${rowsF.map((r) => r.cells[3]).join(", ")} mg; API ${api.rows.map((r) => r.daily_mg).join(", ")})`);
    check(rowsF.slice(0, 3).every((r, i) => Number(r.cells[4]) === api.rows[i].intakes_per_day) && rowsF[3].cells[4] === "pump",
      `intakes per day (${rowsF.map((r) => r.cells[4]).join(", ")})`);
    const wake = (r) => parseFloat(r.cells[5]);
    // For the default patient neither leaves waking time below 3 µg/dL (both 0 %); Efmody's
    // bedtime capsules show before waking: above 3 µg/dL at 07:00 where the tablets are below.
    check(api.rows[2].waking_time_below_3 <= api.rows[0].waking_time_below_3 && wake(rowsF[2]) <= wake(rowsF[0]),
      `Efmody leaves no more waking time below 3 µg/dL than immediate-release tablets (${rowsF[2].cells[5]} vs ${rowsF[0].cells[5]})`);
    check(api.rows[2].cortisol_0700_ug_dl > 3 && api.rows[0].cortisol_0700_ug_dl < 3 && !api.rows[2].below_3_at_0700 && api.rows[0].below_3_at_0700 &&
      Number(rowsF[2].cells[9]) > 3 && Number(rowsF[0].cells[9]) < 3,
      `Efmody is above 3 µg/dL at 07:00, the tablets below (${rowsF[2].cells[9]} vs ${rowsF[0].cells[9]} µg/dL)`);
    check(rowsF.every((r, i) => r.cells[9] === api.rows[i].cortisol_0700_ug_dl.toFixed(2) && r.cells[8] === api.rows[i].min_waking_cortisol_ug_dl.toFixed(2)),
      `lowest waking cortisol and 07:00 in µg/dL (${rowsF.map((r) => `${r.cells[8]}/${r.cells[9]}`).join(", ")})`);
    check(await fp.isChecked("#choose-ir") && /recommended schedule/.test(await fp.textContent("#formulation-choice-note")),
      "immediate-release tablets, the recommended plan, are printed until another is chosen");
    const fchart = await fp.evaluate(() => { const c = window.hpaFormsChart; return { series: c.series.map((s) => s.label), x0: c.data[0][0], x1: c.data[0][c.data[0].length - 1],
      band: c.data[1].some((v, i) => v > c.data[2][i]), y: c.data[6].slice(0, 300) } });
    check(fchart.series.length === 8 && fchart.x0 === 0 && fchart.x1 === 24 && fchart.band && fchart.series.some((s) => /Efmody/.test(s)) && fchart.series.some((s) => /healthy zone/.test(s)),
      `one 24-h chart of the four formulations over the healthy zone (${fchart.series.join(", ")})`);
    // Plenadren to print: its words on the handout, none of the tablets' 12:00 line.
    await fp.check("#choose-plenadren");
    const plen = await download("handout-plenadren.html");
    check(/Plenadren/.test(plen) && /on waking/.test(plen) && /Swallow it whole: do not split or chew it/.test(plen) && !/12:00/.test(plen) && /double/.test(plen) && /100 mg/.test(plen) &&
      /With Plenadren:<\/strong> ask the clinic beforehand how you take the extra hydrocortisone/.test(plen) && !/instead of/.test(plen),
      "choosing Plenadren: the handout says Plenadren, on waking, swallow whole, has no 12:00 line, keeps the sick-day rules and leaves their doses to the clinic");
    const plenTake = /<td class="time">[\d:]+<\/td><td>([^<]+)<\/td>/.exec(plen)?.[1] ?? "";
    const plenDose = api.rows[1].intakes[0];
    check(plenTake.includes(`${plenDose.dose_mg === 20 ? "one 20 mg" : ""}`) && new RegExp(`${plenDose.clock}`).test(plen) && /Plenadren modified-release tablet/.test(plenTake),
      `the Plenadren intake in tablets (${plenTake}, API ${plenDose.clock} ${plenDose.dose_mg} mg)`);
    const sheetPlen = await sheetText();
    check(/Printed for the patient: Plenadren/.test(sheetPlen) && sheetPlen.includes(`${plenDose.clock} ${plenDose.dose_mg} mg`), "the clinician's sheet names Plenadren and its plan");
    // Efmody: the bedtime and the waking capsules.
    await fp.check("#choose-efmody");
    const efm = await download("handout-efmody.html");
    check(/Efmody capsules at bedtime \(23:00\)/.test(efm) && /on waking/.test(efm) && /do not open or chew them/.test(efm),
      `choosing Efmody: bedtime and waking capsules, swallowed whole (${/<p>(Take [^<]+)<\/p>/.exec(efm)?.[1]})`);
    // The pump: its block rates and their total.
    await fp.check("#choose-pump");
    const pump = await download("handout-pump.html");
    const blocks = [...pump.matchAll(/<tr><td class="time">(\d\d:\d\d)–(\d\d:\d\d)<\/td><td>([\d.]+) mg\/h<\/td>/g)].map((m) => ({ start: m[1], end: m[2], rate: Number(m[3]) }));
    const total = Number(/total ([\d.]+) mg\/day/.exec(pump)?.[1]);
    const hoursOf = (c) => Number(c.slice(0, 2)) + Number(c.slice(3)) / 60;
    const sum = blocks.reduce((a, b) => a + b.rate * (hoursOf(b.end) - hoursOf(b.start)), 0);
    check(blocks.length === api.rows[3].rates.length && blocks.length > 0 && blocks.every((b, i) => b.start === api.rows[3].rates[i].start && b.end === api.rows[3].rates[i].end && Math.abs(b.rate - api.rows[3].rates[i].mg_per_h) < 1e-9),
      `choosing the pump: the handout has the API's ${blocks.length} block rates (${blocks.map((b) => `${b.start}–${b.end} ${b.rate}`).join(", ")})`);
    check(Math.abs(sum - total) < 0.01 && Math.abs(total - api.rows[3].daily_mg) < 0.01 && /Solu-Cortef 50 mg\/mL/.test(pump) && /If the pump stops or alarms/.test(pump) && /With the pump:/.test(pump),
      `the pump's total ${total} mg/day is the sum of rate × hours (${sum.toFixed(3)}) and the API's daily dose; Solu-Cortef and the pump-stop line are there`);
    check(/Printed for the patient: Subcutaneous pump/.test(await sheetText()), "the clinician's sheet names the pump");
    await fp.check("#choose-efmody");
    if (shot) await fp.locator("#formulations-box").screenshot({ path: join(dirname(shot), "screenshot-formulations.png") });
    // nmol/L: every cortisol number of the table and the chart converted.
    await fp.selectOption("#unit", "nmol_l");
    const rowsN = await rowsOf();
    const head = await fp.textContent("#formulations thead");
    check(/nmol\/L/.test(head) && !/µg\/dL/.test(head) && rowsN.every((r, i) => r.cells[8] === (api.rows[i].min_waking_cortisol_ug_dl * 27.59).toFixed(1) && r.cells[9] === (api.rows[i].cortisol_0700_ug_dl * 27.59).toFixed(1)),
      `nmol/L: lowest waking and 07:00 cortisol converted (${rowsN.map((r) => `${r.cells[8]}/${r.cells[9]}`).join(", ")})`);
    const yN = await fp.evaluate(() => window.hpaFormsChart.data[6].slice(0, 300));
    check(yN.every((v, i) => Math.abs(v - 27.59 * fchart.y[i]) < 1e-6 * Math.max(1, v)) && /nmol\/L/.test(await fp.textContent("#chart-formulations-text")),
      "nmol/L: the formulations' chart and its text converted");
    check(await fp.isChecked("#choose-efmody"), "the choice survives a change of unit");
    await fp.selectOption("#unit", "ug_dl");
    // Out of date after a change: no choosing, no printing, no new comparison.
    await fp.fill("#days", "5");
    const stale = await fp.evaluate(() => ({ banner: !document.querySelector("#stale").hidden, radios: [...document.querySelectorAll("input[name=formulation-choice]")].every((x) => x.disabled),
      cmp: document.querySelector("#compare-formulations").disabled, dl: document.querySelector("#download-handout").disabled, print: document.querySelector("#print").disabled }));
    check(stale.banner && stale.radios && stale.cmp && stale.dl && stale.print, `a changed input makes the formulations stale: no choice, no print (${JSON.stringify(stale)})`);
    await fp.click("#recommend");
    await fp.waitForFunction(() => /^(Done|Not computed)/.test(document.querySelector("#status").textContent), null, { timeout: 60000 });
    check(await fp.isHidden("#formulations-result") && !/Efmody/.test(await download("handout-forms-new.html")), "a new plan clears the comparison and prints the tablets again");
    await fp.close();
  }

  // The README's screenshot: the page as a physician first meets it (its defaults), recommended.
  if (shot) {
    const desk = await context.newPage();
    await desk.setViewportSize({ width: 1366, height: 900 });
    await desk.goto(url);
    await desk.waitForSelector("body[data-ready='1']");
    await desk.click("#recommend");
    await desk.waitForFunction(() => document.querySelector("#status").textContent.startsWith("Done"), null, { timeout: 60000 });
    const deskView = await desk.evaluate(() => ({ focused: document.activeElement?.id, top: document.querySelector("#plan-block").getBoundingClientRect().top,
      warn: document.querySelector("#warnings .warning")?.getBoundingClientRect().top ?? null }));
    check(deskView.focused === "plan-block" && deskView.top >= -1 && deskView.top < 200 && (deskView.warn === null || deskView.warn < 860),
      `at 1366×900 the schedule and its warnings are in view after Recommend (${JSON.stringify(deskView)})`);
    await desk.screenshot({ path: join(dirname(shot), "screenshot-plan.png") });
    await desk.evaluate(() => { document.activeElement?.blur(); window.scrollTo(0, 0); });
    await desk.mouse.move(0, 0);
    await desk.screenshot({ path: shot, fullPage: true });
    await desk.fill("#patient-id", "ID 0042");
    await desk.fill("#handout-name", "A. Patient");
    await desk.fill("#handout-prescriber", "Dr. B. Endocrinologist");
    const [d] = await Promise.all([desk.waitForEvent("download"), desk.click("#download-handout")]);
    await d.saveAs(join(profile, "handout-default.html"));
    const hp = await context.newPage();
    await hp.setViewportSize({ width: 800, height: 1000 });
    await hp.setContent(readFileSync(join(profile, "handout-default.html"), "utf8"));
    await hp.screenshot({ path: join(dirname(shot), "handout.png"), fullPage: true });
    await hp.close();
    console.log(`   screenshots saved to ${dirname(shot)}: ${shot}, screenshot-phone.png, handout.png`);
    await desk.close();
  }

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

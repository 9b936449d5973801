// The page of `hpa serve`: builds the form from GET /api/presets, asks POST /api/recommend, and
// shows the schedule, the charts (uPlot, vendored) and the exports. No network beyond this server.
"use strict";

const $ = (id) => document.getElementById(id);
let presets = null;   // GET /api/presets
let last = null;      // last /api/recommend response
let lastBody = null;  // the request that gave `last`
let charts = [];

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v;
    else if (k === "text") e.textContent = v;
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}

function fmt(x, digits = 1) {
  return x === null || x === undefined || Number.isNaN(x) ? "–" : Number(x).toFixed(digits);
}

function mg(x) {
  return `${Number(x.toFixed(2))} mg`;
}

function clockOf(tMin) {
  const m = ((Math.round(tMin) % 1440) + 1440) % 1440;
  return `${String(Math.floor(m / 60)).padStart(2, "0")}:${String(m % 60).padStart(2, "0")}`;
}

function setStatus(text, isError = false, id = "status") {
  const s = $(id);
  s.textContent = text;
  s.classList.toggle("error", isError);
}

// ---------- cortisol units (the API speaks µg/dL; the page shows the chosen unit) ----------

const NMOL_PER_UG_DL = 27.59;
const UNITS = {
  ug_dl: { label: "µg/dL", factor: 1, digits: 1 },
  nmol_l: { label: "nmol/L", factor: NMOL_PER_UG_DL, digits: 0 },
};
let unit = UNITS.ug_dl;

function toUnit(ugdl) { return ugdl === null || ugdl === undefined ? ugdl : ugdl * unit.factor; }
function fromUnit(x) { return x / unit.factor; }
function cort(ugdl, extra = 0) { return `${fmt(toUnit(ugdl), Math.max(0, unit.digits + extra))} ${unit.label}`; }
function roundTo(x, digits) { return Number(Number(x).toFixed(digits)); }

// A warning of the API in the page's words: the unit, and the page's buttons for the API's calls.
const STOP_WORDS = {
  "daily-min": "the minimum per day", "daily-max": "the maximum per day", "min-doses-per-day": "the fewest doses per day",
  "largest-first": "the largest dose first", "last-dose-before-bed": "the hours from the last dose to bedtime",
  "max-daily-change": "the largest change of the daily total from one day to the next",
};
function pageWarning(w) {
  return inUnit(w.replace(/ \(POST \/api\/fit, `hpa fit`\)/, " (“Fit this patient to the measured values”)")
    .replace(/^OVERRIDE of the guideline: ([a-z-]+) set to (.*) \(guideline (.*)\)$/, (m, stop, value, g) =>
      `Beyond the guideline, set on purpose by the physician: ${STOP_WORDS[stop] ?? stop} is ${value} (guideline ${g})`));
}

// Rewrite "12.5 µg/dL" and "3–25 µg/dL" in the API's sentences into the page's unit.
function inUnit(text) {
  if (unit.factor === 1) return text;
  return text.replace(/(\d+(?:\.\d+)?)(?:–(\d+(?:\.\d+)?))? µg\/dL/g, (m, a, b) =>
    `${fmt(Number(a) * unit.factor, 0)}${b ? `–${fmt(Number(b) * unit.factor, 0)}` : ""} nmol/L`);
}

// The values the physician typed in a cortisol unit: the measured values and a constant goal.
function typedCortisol() {
  const typed = [];
  if ($("measurements").value.trim() !== "") typed.push("the measured cortisol");
  if ($("goal-constant").checked && $("goal-level").value.trim() !== "") typed.push("the constant goal");
  return typed;
}

// A change of unit relabels: typed numbers are never rewritten (a nmol/L curve typed under
// µg/dL must not become 27 times larger); the model's rise per 10 mg is shown in the new unit.
function setUnit(name, byUser) {
  const next = UNITS[name] ?? UNITS.ug_dl;
  const changed = next !== unit;
  unit = next;
  if (byUser && changed) {
    const typed = typedCortisol();
    $("unit-note").textContent = typed.length
      ? `Cortisol unit: ${unit.label}. The numbers typed in ${typed.join(" and ")} were kept as typed and now read as ${unit.label}: check them.`
      : `Cortisol unit: ${unit.label}.`;
    if (typed.length) { markStale(); if (lastFit) { clearFit(); setStatus("The fit was removed: the cortisol unit changed. Press “Fit” again.", false, "fit-status"); } clearNow(); }
    const rise = $("rise").value.trim();
    if (presets && rise !== "" && Number(rise) > 0) $("rise").value = String(roundTo(toUnit(10 * Number(paramInput("kappa").value)), unit.digits + 1));
  }
  $("unit").value = name;
  try { localStorage.setItem("hpa.unit", name); } catch (e) { /* storage may be off */ }
  for (const s of document.querySelectorAll(".unit-label")) s.textContent = unit.label;
  const goal = $("goal-level");
  goal.step = unit.factor === 1 ? "0.5" : "10";
  goal.min = String(roundTo(1.5 * unit.factor, unit.digits));
  goal.max = String(roundTo(100 * unit.factor, 0));
  $("goal-hint").textContent = `A constant goal must be at least ${cort(1.5)} (the healthy night-time low).`;
  $("goal-healthy").labels[0].textContent =
    `Healthy 24-h profile (peak ${cort(15.5)} at 08:30, below ${cort(2)} around midnight)`;
  $("goal-sin").labels[0].textContent =
    `Sinusoid of the paper (${cort(10)} ± ${cort(5)}, peak at 14:00)`;
  updateKeyHints();
  if (last) renderAll(last);
  if (lastFit) renderFit(lastFit);
  if (lastNow) renderNow();
  if (lastCompare) renderCompare();
  if (lastForms) renderForms();
}

// ---------- form ----------

function rangeText(p) {
  return `${p.range}${p.unit && p.unit !== "-" ? ` (${p.unit})` : ""}`;
}

function currentPreset() {
  return presets.presets.find((p) => p.name === $("patient").value);
}

function paramInput(name) {
  return document.querySelector(`input[data-param="${name}"]`);
}

function halfLifeH(w3) { return Math.LN2 / w3 / 60; }
function sig(x, n = 6) { return Number(Number(x).toPrecision(n)); }

// The physician's two numbers from the model's w3 [1/min] and kappa [µg/dL per mg].
// Under binding kinetics (the -hc presets) the patient has no w3 and kappa: both fields are off.
function syncKeyFromParams() {
  $("half-life").disabled = !paramInput("w3");
  $("rise").disabled = !paramInput("kappa");
  const w3 = Number(paramInput("w3")?.value);
  const kappa = Number(paramInput("kappa")?.value);
  $("half-life").value = Number.isFinite(w3) && w3 > 0 ? String(roundTo(halfLifeH(w3), 2)) : "";
  $("rise").value = Number.isFinite(kappa) && kappa > 0 ? String(roundTo(toUnit(10 * kappa), unit.digits + 1)) : "";
  updateKeyHints();
}

function updateKeyHints() {
  if (!presets) return;
  const p = currentPreset();
  if (!p) return;
  const val = (n) => p.parameters.find((q) => q.name === n)?.value;
  const w3 = val("w3");
  const kappa = val("kappa");
  $("half-life-hint").textContent = w3
    ? `This model: ${fmt(halfLifeH(w3), 1)} h. Hydrocortisone in people: 1.2–2.1 h.`
    : "Hydrocortisone in people: 1.2–2.1 h.";
  if (!kappa) {
    const clFree = val("cl_free"), vFree = val("v_free");
    $("half-life-hint").textContent = clFree && vFree
      ? `Binding kinetics: free cortisol's half-life ${fmt(Math.LN2 * vFree / clFree, 1)} h (cl_free, v_free under All parameters). Hydrocortisone in people: 1.2–2.1 h.`
      : "Hydrocortisone in people: 1.2–2.1 h.";
    $("rise-hint").textContent = "Binding kinetics: cortisol bound to CBG and albumin, so a larger dose raises total cortisol less than in proportion. Measured peaks after a 10 mg tablet: typically 400–600 nmol/L (14–22 µg/dL).";
    return;
  }
  $("rise-hint").textContent =
    `This model: ${fmt(10 * kappa, 1)} µg/dL = ${fmt(10 * kappa * NMOL_PER_UG_DL, 0)} nmol/L, the rise ` +
    `10 mg would give if it reached the blood at once (10 × kappa); absorbed from the gut, the peak ` +
    `is lower and about an hour later. Measured peaks after a 10 mg tablet: typically 400–600 nmol/L (14–22 µg/dL).`;
}

function presetLabel(p) {
  const w3 = p.parameters.find((q) => q.name === "w3")?.value;
  if (p.name.endsWith("-hc") && w3 === undefined) return `${p.description.replace(" (seed Table 2) with", ", with")}: cortisol bound to CBG and albumin`;
  if (p.name.endsWith("-hc")) return `${p.description.replace(" (seed Table 2) with", ", with")}: cortisol half-life ${fmt(halfLifeH(w3), 1)} h`;
  if (p.name === "normal") return `${p.description}: the paper's healthy model, no adrenal insufficiency`;
  return `${p.description}: the paper's kinetics (cortisol half-life ${fmt(halfLifeH(w3), 1)} h, not hydrocortisone's)`;
}

// Hydrocortisone-kinetics presets first, then the paper's.
function presetOrder(a, b) {
  const rank = (p) => (p.name.endsWith("-hc") ? 0 : p.name === "normal" ? 2 : 1);
  return rank(a) - rank(b);
}

function fillParams() {
  const preset = currentPreset();
  $("patient-description").textContent = `${presetLabel(preset)}. Model: ${preset.model}.`;
  const tbody = $("other-params").querySelector("tbody");
  tbody.replaceChildren();
  for (const p of preset.parameters) {
    const id = `param-${p.name}`;
    const input = el("input", {
      type: "number", step: "any", value: String(p.value), "data-param": p.name, id,
      "data-default": String(p.value), "aria-describedby": `${id}-range`,
    });
    if (p.min !== null && !p.min_exclusive) input.min = String(p.min);
    if (p.max !== null) input.max = String(p.max);
    tbody.append(el("tr", {},
      el("td", {}, el("label", { for: id }, el("code", { text: p.name }), el("br"), el("span", { class: "hint", text: p.description }))),
      el("td", {}, input, el("br"), el("span", { class: "hint range", id: `${id}-range`, text: rangeText(p) }))));
  }
  syncKeyFromParams();
}

function changedParams() {
  const params = {};
  for (const input of document.querySelectorAll("input[data-param]")) {
    if (input.value.trim() === "") continue;
    const v = Number(input.value);
    if (v !== Number(input.dataset.default)) params[input.dataset.param] = v;
  }
  return params;
}

// An input error found on the page, shown at its field.
class FieldError extends Error {
  constructor(field, message) { super(message); this.field = field; }
}

// The measured lines as typed: `{day, clock, value}` with the value in the page's unit.
function measurementLines() {
  const lines = $("measurements").value.split("\n").map((l) => l.trim()).filter(Boolean);
  return lines.map((line, i) => {
    const parts = line.split(/[,;\t ]+/).filter(Boolean);
    const value = Number(parts[2]);
    if (parts.length !== 3 || !Number.isFinite(value) || !/^\d+$/.test(parts[0])) {
      throw new FieldError("measurements", `line ${i + 1} (“${line}”): expected “day, HH:MM, value in ${unit.label}”, for example “1, 09:00, ${unit.factor === 1 ? "14.2" : "390"}”`);
    }
    return { day: Number(parts[0]), clock: parts[1], value };
  });
}

function parseMeasurements() {
  return measurementLines().map((m) => ({ day: m.day, clock: m.clock, cortisol_ug_dl: sig(fromUnit(m.value), 6) }));
}

function goalValue() {
  const goal = document.querySelector("input[name=goal]:checked").value;
  if (goal !== "constant") return goal;
  const text = $("goal-level").value.trim();
  if (text === "") throw new FieldError("reference", `enter the cortisol level to aim for, for example ${cort(10, -1)}, or choose the healthy profile`);
  const v = Number(text);
  if (!Number.isFinite(v)) throw new FieldError("reference", `“${text}” is not a number; enter a level in ${unit.label}`);
  if (fromUnit(v) < 1.5 - 1e-9) throw new FieldError("reference", `${text} ${unit.label} is below the physiological floor of ${cort(1.5)} (the healthy night-time low): a lower goal would plan no hydrocortisone at all`);
  return sig(fromUnit(v), 6);
}

// A typed current regimen above 40 mg/day asks for the physician's confirmation.
function updateHighRegimen() {
  const custom = $("current-regimen").value === "custom";
  const total = custom ? currentDailyMg($("custom-regimen").value.trim()) : null;
  const high = total !== null && total > 40;
  $("confirm-high-box").hidden = !high;
  if (high) $("confirm-high-text").textContent = `I confirm that the patient takes ${fmt(total, 1)} mg/day, more than 40 mg/day (replacement rarely exceeds 30 mg/day).`;
  else $("confirm-high").checked = false;
}

// Limits beyond the guideline's hard stops (the clinical controller's): each needs the
// physician's explicit tick, sent as the API's `overrides`.
function beyondGuideline() {
  if (!presets || $("preset").value !== "clinical") return [];
  const g = presets.guideline;
  const num = (id) => ($(id).value.trim() === "" ? NaN : Number($(id).value));
  const [lo, hi, n] = [num("daily-min"), num("daily-max"), num("min-doses")];
  const out = [];
  if (lo < g.daily_min_mg - 1e-9) out.push({ stop: "daily-min", words: `a minimum of ${lo} mg a day, below the guideline's ${g.daily_min_mg} mg` });
  if (hi > g.daily_max_mg + 1e-9) out.push({ stop: "daily-max", words: `a maximum of ${hi} mg a day, above the guideline's ${g.daily_max_mg} mg` });
  if (n < g.min_doses_per_day) out.push({ stop: "min-doses-per-day", words: `${n} dose${n === 1 ? "" : "s"} a day at the fewest, fewer than the guideline's ${g.min_doses_per_day}` });
  return out;
}

function updateBeyond() {
  const b = beyondGuideline();
  const text = `I set ${b.map((x) => x.words).join(", and ")} on purpose for this patient.`;
  $("beyond-box").hidden = !b.length;
  // A tick confirms the words shown: new words need a new tick.
  if (!b.length || $("beyond-text").textContent !== text) $("beyond").checked = false;
  if (b.length) $("beyond-text").textContent = text;
}

function currentRegimen() {
  const v = $("current-regimen").value;
  if (v !== "custom") return v;
  const text = $("custom-regimen").value.trim();
  if (!text) throw new FieldError("current_regimen", "enter the doses the patient takes now, for example 07:00=10,12:00=5,16:00=5");
  return text;
}

function requestBody() {
  const body = {
    patient: $("patient").value,
    reference: goalValue(),
    preset: $("preset").value,
    days: Number($("days").value),
    dose_step_mg: Number($("dose-step").value),
    max_dose_mg: Number($("max-dose").value),
    daily_max_mg: Number($("daily-max").value),
    daily_min_mg: Number($("daily-min").value),
    dose_times: $("dose-times").value.split(",").map((s) => s.trim()).filter(Boolean),
    sample_min: 5,
    dose_model: $("dose-model").value,
    current_regimen: currentRegimen(),
    start: $("start").value,
  };
  if (!$("min-doses-box").hidden) body.min_doses_per_day = Number($("min-doses").value);
  for (const [f, id] of [["days", "days"], ["max_dose_mg", "max-dose"], ["daily_min_mg", "daily-min"], ["daily_max_mg", "daily-max"], ["min_doses_per_day", "min-doses"]]) {
    if (!(f in body)) continue;
    if ($(id).value.trim() === "" || !Number.isFinite(body[f])) throw new FieldError(f, "enter a number");
  }
  if ("min_doses_per_day" in body && !Number.isInteger(body.min_doses_per_day)) throw new FieldError("min_doses_per_day", `“${$("min-doses").value}”: enter a whole number of doses, for example 2`);
  const beyond = beyondGuideline();
  if (beyond.length && $("beyond").checked) body.overrides = beyond.map((b) => b.stop);
  if (!body.dose_times.length) throw new FieldError("dose_times", "enter at least one time, for example 08:00,14:00,20:00");
  const params = patientParams();
  if (Object.keys(params).length) body.params = params;
  if ($("confirm-high").checked && !$("confirm-high-box").hidden) body.confirm_high_regimen = true;
  return body;
}

// The two key numbers as typed: a number that is not positive is refused at its field, never
// replaced by the preset's value; the server checks the bounds. A binding patient has neither
// (both fields are off).
function checkKeyFields() {
  const h = $("half-life").value.trim();
  if (!$("half-life").disabled && (h === "" || !Number.isFinite(Number(h)) || Number(h) <= 0)) {
    throw new FieldError("params.w3", `“${h}”: enter the cortisol half-life in hours, a positive number (hydrocortisone in people: 1.2–2.1 h)`);
  }
  const r = $("rise").value.trim();
  if (!$("rise").disabled && (r === "" || !Number.isFinite(Number(r)) || Number(r) <= 0)) {
    throw new FieldError("params.kappa", `“${r}”: enter the rise per 10 mg in ${unit.label}, a positive number`);
  }
}

function patientParams() {
  checkKeyFields();
  return changedParams();
}

// ---------- errors at their field ----------

const FIELD_LABELS = {
  patient: "Patient model", reference: "Goal", days: "Days to plan", dose_step_mg: "Dose step",
  max_dose_mg: "Max per dose", daily_max_mg: "Max per day", dose_times: "Dosing times",
  preset: "Controller", start: "Start of the plan", current_regimen: "What the patient takes now",
  measurements: "Measured cortisol", ts_min: "the controller's sample time", horizon: "Controller",
  control_horizon: "Controller", quantize: "Controller", dose_model: "Controller", params: "Patient",
  fit_days: "Days on this regimen up to the measured day", fit: "Fit",
  daily_min_mg: "Min per day", min_doses_per_day: "Fewest doses per day", overrides: "Limits beyond the guideline",
  candidate_1: "Candidate 1", candidate_2: "Candidate 2", candidate_3: "Candidate 3", patient_id: "Patient identifier",
};

// The element of the page that a field path of the API (or of the page's own checks) names.
function fieldTarget(field) {
  const [head, ...rest] = field.split(/[.[]/);
  if (head === "params" && rest.length) {
    const name = rest[0];
    if (name === "w3") return { el: $("half-life"), label: "Cortisol half-life" };
    if (name === "kappa") return { el: $("rise"), label: "Rise per 10 mg" };
    $("all-params").open = true;
    return { el: paramInput(name) ?? $("half-life"), label: `Parameter ${name}` };
  }
  if (head === "measurements") {
    const line = field.match(/^measurements\[(\d+)\]/);
    return { el: $("measurements"), label: line ? `Measured cortisol, line ${Number(line[1]) + 1}` : "Measured cortisol" };
  }
  if (head === "current_regimen") {
    const custom = $("current-regimen").value === "custom";
    return { el: custom ? $("custom-regimen") : $("current-regimen"), label: FIELD_LABELS.current_regimen };
  }
  const ids = {
    patient: "patient", days: "days", dose_step_mg: "dose-step", max_dose_mg: "max-dose",
    daily_max_mg: "daily-max", dose_times: "dose-times", preset: "preset", start: "start",
    ts_min: "preset", horizon: "preset", control_horizon: "preset", quantize: "preset", dose_model: "dose-model",
    fit_days: "fit-days", fit: "fit", daily_min_mg: "daily-min", min_doses_per_day: "min-doses", overrides: "beyond",
    candidate_1: "candidate-1", candidate_2: "candidate-2", candidate_3: "candidate-3",
  };
  if (head === "reference") {
    const constant = $("goal-constant").checked;
    return { el: constant ? $("goal-level") : document.querySelector("input[name=goal]:checked"), label: "Goal" };
  }
  return { el: $(ids[head] ?? "half-life"), label: FIELD_LABELS[head] ?? "Patient" };
}

// The API's words for its fields, in the page's labels.
function pageWords(message, field) {
  let m = message.replace(new RegExp(`^invalid ${field.replace(/[.[\]]/g, "\\$&")}: `), "");
  // A limit beyond the guideline: the page's tick is the API's override.
  m = m.replace(/a physician may set it only with an explicit override of `[a-z-]+`/,
    "to plan with it all the same, tick “I set … on purpose for this patient” under the limits");
  m = m.replace(/`?\b(ts_min|dose_times|dose_step_mg|max_dose_mg|daily_max_mg|daily_min_mg|min_doses_per_day|current_regimen|control_horizon)\b`?/g,
    (w, name) => FIELD_LABELS[name].toLowerCase());
  m = m.replace(/\bmultiples of the controller's sample time\b/, "multiples of the controller's sample time (60 min)");
  // The measurement checks speak of the columns of a file; the page has a unit selector instead.
  m = m.replace(/^measurements\[\d+\]\.cortisol_(ug_dl|nmol_l): /, "");
  m = m.replace(/write them under the header cortisol_nmol_l/, "choose nmol/L as the cortisol unit at the top of the page");
  m = m.replace(/write them under the header cortisol_ug_dl/, "choose µg/dL as the cortisol unit at the top of the page");
  m = m.replace(/`([^`]*)`/g, "“$1”");
  return inUnit(m);
}

function clearFieldErrors() {
  for (const e of document.querySelectorAll(".field-error")) e.remove();
  for (const e of document.querySelectorAll("[aria-invalid=true]")) {
    e.removeAttribute("aria-invalid");
    const keep = (e.getAttribute("aria-describedby") ?? "").split(" ").filter((x) => x && !x.endsWith("-error"));
    if (keep.length) e.setAttribute("aria-describedby", keep.join(" ")); else e.removeAttribute("aria-describedby");
  }
}

function showFieldError(field, message, status = { id: "status", prefix: "Not computed" }) {
  const { el: target, label } = fieldTarget(field);
  const id = `${target.id || "field"}-error`;
  const text = `${label}: ${pageWords(message, field)}`;
  const p = el("p", { class: "field-error", id, text });
  // After the field, or after the radio's row for a goal choice.
  const anchor = target.type === "radio" ? target.parentElement : target;
  anchor.insertAdjacentElement("afterend", p);
  target.setAttribute("aria-invalid", "true");
  const ids = (target.getAttribute("aria-describedby") ?? "").split(" ").filter(Boolean);
  target.setAttribute("aria-describedby", [id, ...ids].join(" "));
  const details = target.closest("details");
  if (details) details.open = true;
  target.focus();
  setStatus(`${status.prefix}: ${text}`, true, status.id);
}

// ---------- results stay in step with the inputs ----------

function clearResults() {
  last = null;
  lastBody = null;
  planFit = null;
  clearCompare();
  clearForms();
  for (const c of charts) c.destroy();
  charts = [];
  $("results").hidden = true;
  $("stale").hidden = true;
  $("results").classList.remove("stale");
  $("empty-state").hidden = !$("now").hidden;
}

function markStale() {
  if (!last) return;
  $("stale").hidden = false;
  $("results").classList.add("stale");
  setPrintable(false);
}

// Out-of-date results cannot be printed or downloaded.
function setPrintable(ok) {
  for (const id of ["print", "print-handout", "download-handout", "export-schedule", "export-curves", "compare", "compare-formulations"]) $(id).disabled = !ok;
  // The formulation to print is chosen on up-to-date results only.
  for (const radio of document.querySelectorAll("input[name=formulation-choice]")) radio.disabled = !ok;
  $("handout-status").textContent = ok ? "" : "The results are out of date: press “Recommend doses” again before printing.";
}

// ---------- results ----------

function renderWarnings(r) {
  const box = $("warnings");
  box.replaceChildren();
  const all = (r.overrides ?? []).concat(r.warnings);
  if (!all.length) return;
  const ul = el("ul");
  for (const w of [...new Set(all.map(pageWarning))]) ul.append(el("li", { text: w }));
  box.append(el("div", { class: "warning", role: "alert" }, el("strong", { text: "Warnings" }), ul));
}

function renderSchedule(r) {
  const tbody = $("schedule").querySelector("tbody");
  tbody.replaceChildren();
  $("schedule-hint").textContent =
    `${r.days} days from 00:00 of day 1 (${r.settings.start === "current_regimen" ? "switching from the current regimen" : "untreated start"}), ` +
    `doses at ${r.settings.dose_times.join(", ")}; step ${r.settings.dose_step_mg} mg, at most ` +
    `${r.settings.max_dose_mg} mg per dose and ${r.settings.daily_max_mg} mg per day, at least ${r.settings.daily_min_mg} mg per day` +
    `${r.settings.clinical ? ` in at least ${r.settings.clinical.min_doses_per_day} doses` : ""}. ` +
    `Tablets: hydrocortisone 5, 10 and 20 mg, scored.`;
  for (const d of r.days_summary) {
    const items = r.schedule.filter((s) => s.day === d.day);
    items.forEach((s, i) => {
      const notes = [];
      if (s.at_dose_limit) notes.push("per-dose limit");
      if (s.fallback) notes.push("safe fallback (solver failed)");
      tbody.append(el("tr", { class: s.dose_mg > 0 ? "" : "zero" },
        el("td", { text: i === 0 ? `Day ${d.day}` : "" }),
        el("td", { text: s.clock }),
        el("td", { class: "num", text: mg(s.dose_mg) }),
        el("td", { text: s.tablets ?? "(no tablet combination)" }),
        el("td", { class: "hint", text: notes.join("; ") })));
    });
    tbody.append(el("tr", { class: "total" },
      el("td", {}), el("td", { text: "Total" }),
      el("td", { class: "num", text: mg(d.total_mg) }),
      el("td", {}),
      el("td", { class: "hint", text: d.daily_max_reached ? "daily maximum reached" : "" })));
  }
}

function renderComparison(r) {
  const tbody = $("comparison").querySelector("tbody");
  tbody.replaceChildren();
  const rows = [{ name: "plan", label: "Recommended (MPC)", daily_total_mg: r.days_summary.map((d) => d.total_mg).reduce((a, b) => a + b, 0) / r.days, metrics: r.metrics, clinical: r.clinical }]
    .concat(r.comparison);
  const nr = presets.normal_ranges.cortisol_ug_dl;
  $("comparison").querySelector("thead th:nth-child(4)").textContent = `Time in ${inUnit(`${nr[0]}–${nr[1]} µg/dL`)}`;
  $("comparison").querySelector("thead th:nth-child(5)").textContent = `Waking time below ${cort(3)}`;
  for (const c of rows) {
    const m = c.metrics;
    tbody.append(el("tr", { class: c.name !== "plan" && isCurrent(c) ? "current" : "" },
      el("td", { text: c.name !== "plan" && isCurrent(c) ? `${c.label}: what they take now` : c.label }),
      el("td", { class: "num", text: fmt(c.daily_total_mg, 1) }),
      el("td", { class: "num", text: fmt(toUnit(m.rmse_ug_dl), unit.digits + 1) }),
      el("td", { class: "num", text: `${fmt(100 * m.time_in_range, 0)} %` }),
      el("td", { class: "num", text: `${fmt(100 * c.clinical.waking_time_below_3, 1)} %` }),
      el("td", { class: "num", text: `${fmt(100 * c.clinical.time_above_zone, 0)} %` }),
      el("td", { class: "num", text: `${fmt(toUnit(m.min_cortisol_ug_dl), unit.digits)}–${fmt(toUnit(m.max_cortisol_ug_dl), unit.digits)}` })));
  }
  const ul = $("assumptions");
  ul.replaceChildren();
  for (const a of r.assumptions) ul.append(el("li", { text: inUnit(a) }));
}

// ---------- charts ----------

const COLORS = { dose: "#1f5fbf", mpc: "#1f5fbf", goal: "#2a7d34", hc20: "#b8650f", hc25: "#a63d40", current: "#6a3d9a", measured: "#000" };

function dayClock(h) {
  const day = Math.floor(h / 24) + 1;
  return `d${day} ${clockOf(h * 60)}`;
}

// The normal range as a shaded, labelled band; the y axis always includes it.
function bandPlugin(lo, hi, text) {
  return {
    hooks: {
      drawClear: (u) => {
        const ctx = u.ctx;
        const y0 = u.valToPos(hi, "y", true);
        const y1 = u.valToPos(lo, "y", true);
        const top = Math.max(u.bbox.top, y0);
        const bottom = Math.min(u.bbox.top + u.bbox.height, y1);
        ctx.save();
        ctx.fillStyle = "rgba(42, 157, 58, 0.10)";
        ctx.fillRect(u.bbox.left, top, u.bbox.width, bottom - top);
        ctx.fillStyle = "#2a7d34";
        ctx.font = `${Math.round(11 * devicePixelRatio)}px system-ui, sans-serif`;
        ctx.textBaseline = "top";
        ctx.fillText(text, u.bbox.left + 6 * devicePixelRatio, top + 3 * devicePixelRatio);
        ctx.restore();
      },
    },
  };
}

// Values of `curve[key]` resampled on `t` (all curves of one response share one time grid).
function seriesOn(t, curve, key) {
  if (!curve) return t.map(() => null);
  if (curve.t_min.length === t.length) return curve[key];
  const out = [];
  let j = 0;
  for (const x of t) {
    while (j + 1 < curve.t_min.length && curve.t_min[j + 1] <= x) j++;
    out.push(curve[key][j]);
  }
  return out;
}

// Whether comparison row `c` is the regimen the patient takes now.
function isCurrent(c) {
  const spec = lastBody?.current_regimen ?? "hc20";
  return c.name === "current" || c.name === spec;
}

function regimenLabel(c) {
  const base = c.name === "hc20" ? "20 mg/day" : c.name === "hc25" ? "25 mg/day" : `${fmt(c.daily_total_mg, 1)} mg/day`;
  return isCurrent(c) ? `${base}, what they take now` : base;
}

function chartWidth(target) {
  return Math.max(240, target.clientWidth || 800);
}

function makeChart(target, title, unitLabel, key, range, r, isCortisol) {
  const tr = r.trajectory;
  const scale = isCortisol ? unit.factor : 1;
  const conv = (v) => (v === null || v === undefined ? null : v * scale);
  const th = tr.t_min.map((t) => t / 60);
  const digits = isCortisol ? unit.digits + 1 : 2;
  const value = (u, v) => (v === null || v === undefined ? "–" : `${v.toFixed(digits)} ${unitLabel}`);
  const data = [th, tr[key].map(conv)];
  const series = [
    { label: "time", value: (u, v) => (v === null ? "–" : dayClock(v)) },
    { label: "Recommended", stroke: COLORS.mpc, width: 2, value },
  ];
  const bands = [];
  if (isCortisol && r.posterior) {
    // The plan on the fit's posterior draws: their 5–95 % band.
    const b = r.posterior.band;
    for (const [key, label] of [["p95_ug_dl", "Fit's 90 % band (upper)"], ["p05_ug_dl", "Fit's 90 % band (lower)"]]) {
      data.push(seriesOn(tr.t_min, b, key).map(conv));
      series.push({ label, stroke: "rgba(31, 95, 191, 0.35)", width: 1, value });
    }
    bands.push({ series: [data.length - 2, data.length - 1], fill: "rgba(31, 95, 191, 0.16)" });
  }
  if (isCortisol) {
    data.push(tr.reference.map(conv));
    series.push({ label: "Goal", stroke: COLORS.goal, width: 1.5, dash: [6, 4], value });
  }
  for (const c of r.comparison) {
    data.push(seriesOn(tr.t_min, c.trajectory, key).map(conv));
    const now = isCurrent(c);
    series.push({ label: regimenLabel(c), stroke: now ? COLORS.current : COLORS[c.name] ?? "#888", width: now ? 2 : 1, dash: now ? undefined : [2, 3], value });
  }
  const [lo, hi] = [range[0] * scale, range[1] * scale];
  const axes = [
    { values: (u, vals) => vals.map((v) => (v % 24 === 0 ? `day ${v / 24 + 1}` : clockOf(v * 60))), incrs: [1, 2, 3, 6, 12, 24, 48, 72] },
    { label: unitLabel, size: 56 },
  ];
  const scales = {
    x: { time: false },
    // Every y scale shows the whole normal range, whatever the curves do.
    y: { range: (u, min, max) => [0, Math.max(hi * 1.08, (max ?? hi) * 1.05)] },
  };
  if (isCortisol) {
    // The recommended doses as bars on their own axis (right), so the curve's jumps are explained.
    data.push(tr.dose_mg.map((d) => (d > 0 ? d : null)));
    series.push({
      label: "Dose", scale: "mg", stroke: COLORS.dose, fill: "rgba(31, 95, 191, 0.25)", width: 1,
      paths: uPlot.paths.bars({ size: [0.6, 6], align: 0 }), points: { show: false },
      value: (u, v) => (v === null ? "–" : `${v} mg`),
    });
    scales.mg = { range: [0, Math.max(30, ...r.schedule.map((s) => s.dose_mg)) * 2] };
    axes.push({ scale: "mg", side: 1, label: "dose (mg)", size: 50, grid: { show: false } });
  }
  const fmtR = (x) => fmt(x, isCortisol ? unit.digits : 0);
  const opts = {
    title: `${title} (${unitLabel})`,
    width: chartWidth(target),
    height: 240,
    cursor: { sync: { key: "hpa" }, drag: { x: true, y: false } },
    scales,
    axes,
    series,
    plugins: [bandPlugin(lo, hi, `normal ${fmtR(lo)}–${fmtR(hi)} ${unitLabel}`)],
    bands,
  };
  target.replaceChildren();
  target.setAttribute("aria-label", `Chart: predicted ${title} over ${r.days} days; described below`);
  return new uPlot(opts, data, target);
}

// Minimum and maximum of `values` for t ≥ `from` (minutes).
function span(t, values, from) {
  let lo = Infinity;
  let hi = -Infinity;
  for (let i = 0; i < t.length; i++) {
    if (t[i] < from || values[i] === null) continue;
    lo = Math.min(lo, values[i]);
    hi = Math.max(hi, values[i]);
  }
  return [lo, hi];
}

// A sentence per chart for readers who cannot see it, and an hourly table of the last day.
function renderChartText(r) {
  const tr = r.trajectory;
  const from = r.days > 1 ? 1440 : 0;
  const daysText = r.days > 1 ? `days 2–${r.days}` : "day 1";
  const nr = presets.normal_ranges;
  const [clo, chi] = span(tr.t_min, tr.cortisol, from);
  const std = r.comparison.map((c) => {
    const [a, b] = span(c.trajectory.t_min, c.trajectory.cortisol, from);
    return `${regimenLabel(c)} ${cort(a)}–${cort(b)}`;
  });
  $("chart-cortisol-text").textContent =
    `Cortisol on ${daysText}: the recommended plan ranges from ${cort(clo)} to ${cort(chi)} ` +
    `(normal range ${inUnit(`${nr.cortisol_ug_dl[0]}–${nr.cortisol_ug_dl[1]} µg/dL`)}, in range ` +
    `${fmt(100 * r.metrics.time_in_range, 0)} % of the time); goal: ${inUnit(r.goal.description)}.` +
    (std.length ? ` Standard regimens: ${std.join("; ")}.` : "") +
    (r.posterior ? ` Over the fit's uncertainty the plan's cortisol lies between ${cort(span(r.posterior.band.t_min, r.posterior.band.p05_ug_dl, from)[0])} ` +
      `and ${cort(span(r.posterior.band.t_min, r.posterior.band.p95_ug_dl, from)[1])} (the 90 % band).` : "");
  for (const [key, name, range] of [["acth", "ACTH", nr.acth_pg_ml], ["crh", "CRH", nr.crh_pg_ml]]) {
    const [a, b] = span(tr.t_min, tr[key], from);
    $(`chart-${key}-text`).textContent =
      `${name} on ${daysText}: from ${fmt(a, 2)} to ${fmt(b, 2)} pg/mL with the recommended plan ` +
      `(normal range ${range[0]}–${range[1]} pg/mL).`;
  }
  const table = $("chart-table");
  const head = ["Time", `Cortisol (${unit.label})`, `Goal (${unit.label})`]
    .concat(r.comparison.map((c) => `${regimenLabel(c)} (${unit.label})`), ["ACTH (pg/mL)", "CRH (pg/mL)", "Dose (mg)"]);
  table.querySelector("thead").replaceChildren(el("tr", {}, ...head.map((h) => el("th", { scope: "col", text: h }))));
  const tbody = table.querySelector("tbody");
  tbody.replaceChildren();
  const day0 = (r.days - 1) * 1440;
  const std2 = r.comparison.map((c) => seriesOn(tr.t_min, c.trajectory, "cortisol"));
  for (let h = 0; h < 24; h++) {
    const t = day0 + h * 60;
    const i = tr.t_min.findIndex((x) => x >= t);
    if (i < 0) break;
    let dose = 0;
    for (let j = i; j < tr.t_min.length && tr.t_min[j] < t + 60; j++) dose += tr.dose_mg[j];
    tbody.append(el("tr", {},
      el("td", { text: `Day ${r.days} ${clockOf(t)}` }),
      el("td", { class: "num", text: fmt(toUnit(tr.cortisol[i]), unit.digits + 1) }),
      el("td", { class: "num", text: fmt(toUnit(tr.reference[i]), unit.digits + 1) }),
      ...std2.map((c) => el("td", { class: "num", text: fmt(toUnit(c[i]), unit.digits + 1) })),
      el("td", { class: "num", text: fmt(tr.acth[i], 2) }),
      el("td", { class: "num", text: fmt(tr.crh[i], 2) }),
      el("td", { class: "num", text: dose > 0 ? mg(dose) : "" })));
  }
}

function renderCharts(r) {
  for (const c of charts) c.destroy();
  const nr = presets.normal_ranges;
  charts = [
    makeChart($("chart-cortisol"), "Cortisol", unit.label, "cortisol", nr.cortisol_ug_dl, r, true),
    makeChart($("chart-acth"), "ACTH", "pg/mL", "acth", nr.acth_pg_ml, r, false),
    makeChart($("chart-crh"), "CRH", "pg/mL", "crh", nr.crh_pg_ml, r, false),
  ];
  window.hpaCharts = charts; // for the end-to-end test
  renderChartText(r);
}

function renderAll(r) {
  $("results").hidden = false;
  $("print-header").textContent =
    `${$("patient-id").value.trim() ? `Patient ID: ${$("patient-id").value.trim()}; ` : ""}Patient model: ${r.patient}${planFit ? ", fitted to the measured values" : Object.keys(lastBody?.params ?? {}).length ? " (edited parameters)" : ""}; ` +
    `takes now: ${regimenWords(lastBody?.current_regimen ?? "hc20")}; goal: ${inUnit(r.goal.description)}; hpa ${r.hpa_version}; printed ${new Date().toLocaleString()}`;
  renderWarnings(r);
  renderFittedNote();
  renderSchedule(r);
  renderComparison(r);
  renderCharts(r);
  renderHandout(r);
  $("empty-state").hidden = true;
}

// ---------- fitting the patient to the measured values (POST /api/fit) ----------

let lastFit = null;     // last /api/fit response
let lastFitBody = null; // the request that gave it
let fitChart = null;
let planFit = null;     // the fit the shown plan is for (null: the model as entered)
const FIT_STATUS = { id: "fit-status", prefix: "Not fitted" };
const COLORS_FIT = { fitted: "#1f5fbf", band: "rgba(31, 95, 191, 0.16)", population: "#888", measured: "#000" };

// The fit's request: the form's patient, the current regimen as the history, and the measured
// values in the unit they were typed in (nmol/L is sent as nmol/L, never converted here).
// The measured values in the unit they were typed in (nmol/L is sent as nmol/L, never converted
// here), so the server's unit checks see what the physician typed.
function typedMeasurements() {
  const key = unit.factor === 1 ? "cortisol_ug_dl" : "cortisol_nmol_l";
  return measurementLines().map((m) => ({ day: m.day, clock: m.clock, [key]: m.value }));
}

// The history on the current regimen both "What they take now" and the fit read: the form's
// patient, the regimen, the measured values (days on the regimen) and its length in days.
function historyBody() {
  const measurements = typedMeasurements();
  const body = { patient: $("patient").value, dose_model: $("dose-model").value, regimen: currentRegimen(), measurements };
  const params = patientParams();
  if (Object.keys(params).length) body.params = params;
  const d = $("fit-days").value.trim();
  if (d !== "") {
    const n = Number(d);
    if (!Number.isInteger(n) || n < 1) throw new FieldError("fit_days", `“${d}” is not a whole number of days; enter for example 7, or leave it empty`);
    body.days = n;
  } else {
    body.days = measurements.length ? Math.max(...measurements.map((m) => m.day)) : 7;
  }
  return body;
}

// The fit's request: the history, which needs measured values and hydrocortisone.
function fitBody() {
  const body = historyBody();
  if (!body.measurements.length) {
    throw new FieldError("measurements", `enter the measured day curve to fit, one value per line: “day, HH:MM, value in ${unit.label}”`);
  }
  if (body.regimen === "none") {
    throw new FieldError("current_regimen", "fitting needs the hydrocortisone the measured values were taken on; choose it here");
  }
  if ($("confirm-high").checked && !$("confirm-high-box").hidden) body.confirm_high_regimen = true;
  return body;
}

// The page's field for a field path of /api/fit.
function fitField(field) {
  const head = field.split(/[.[]/)[0];
  if (head === "days" || head === "sample_min") return "fit_days";
  if (head === "regimen" || head === "doses") return "current_regimen";
  if (["fit", "assay_cv", "initial", "seed"].includes(head)) return "fit";
  return field;
}

function clearFit() {
  lastFit = null;
  lastFitBody = null;
  if (fitChart) fitChart.destroy();
  fitChart = null;
  $("fit-result").hidden = true;
}

// POST a JSON body; the answer's JSON, or an error in plain words when the server is down or
// answers something that is not the API's JSON (a gateway's HTML page).
async function postJson(path, body, signal) {
  let resp;
  try {
    resp = await fetch(path, { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body), signal });
  } catch (e) {
    if (e.name === "AbortError") throw e;
    throw new Error("the hpa server does not answer. Check that it is still running (the window where “hpa serve” was started), then try again");
  }
  const text = await resp.text();
  let r = null;
  try { r = JSON.parse(text); } catch (e) { r = null; }
  if (r === null || typeof r !== "object" || (!resp.ok && typeof r.error !== "string")) {
    throw new Error(`the server answered with an error page (HTTP ${resp.status}${resp.statusText ? ` ${resp.statusText}` : ""}) instead of a result. Try again; if it happens again, restart hpa serve`);
  }
  return { ok: resp.ok, r };
}

// A status line that counts the seconds while a computation runs; returns its stop function.
function progress(id, text, expected) {
  const t0 = performance.now();
  const tick = () => setStatus(`${text} ${Math.floor((performance.now() - t0) / 1000)} s so far${expected ? ` (${expected})` : ""}.`, false, id);
  tick();
  const timer = setInterval(tick, 500);
  return () => { clearInterval(timer); return (performance.now() - t0) / 1000; };
}

let fitAbort = null;

async function runFit() {
  clearFieldErrors();
  clearFit();
  let body;
  try {
    body = fitBody();
  } catch (e) {
    if (e instanceof FieldError) showFieldError(e.field.startsWith("params") ? e.field : fitField(e.field), e.message, FIT_STATUS);
    else setStatus(`Not fitted: ${e.message}`, true, "fit-status");
    return;
  }
  $("fit").disabled = true;
  $("fit-cancel").hidden = false;
  fitAbort = new AbortController();
  const stop = progress("fit-status", "Fitting the patient to the measured values…", "a fit takes 2–10 s");
  try {
    const { ok, r } = await postJson("/api/fit", body, fitAbort.signal);
    const secs = stop();
    if (!ok) {
      if (r.field) showFieldError(fitField(r.field), r.error, FIT_STATUS);
      else setStatus(`Not fitted: ${inUnit(r.error)}`, true, "fit-status");
      return;
    }
    lastFit = r;
    lastFitBody = body;
    renderFit(r);
    setStatus(`Fitted to ${r.n_measurements} values in ${secs.toFixed(1)} s.`, false, "fit-status");
  } catch (e) {
    stop();
    setStatus(e.name === "AbortError" ? "Fit cancelled." : `Not fitted: ${e.message}.`, e.name !== "AbortError", "fit-status");
  } finally {
    fitAbort = null;
    $("fit").disabled = false;
    $("fit-cancel").hidden = true;
  }
}

// The fit's numbers in a physician's terms: [label, fitted, 95 % interval, before fitting].
function fitRows(r) {
  const rows = [];
  const order = (n) => { const i = ["w3", "kappa", "ka"].indexOf(n); return i < 0 ? 9 : i; };
  const entries = Object.entries(r.parameters).sort((a, b) => order(a[0]) - order(b[0]) || a[0].localeCompare(b[0]));
  for (const [name, p] of entries) {
    const [lo, hi] = p.ci95;
    if (name === "w3") {
      const h = (w) => `${fmt(halfLifeH(w), 2)} h`;
      rows.push({ name, label: "Cortisol half-life", fitted: h(p.estimate), ci: `${fmt(halfLifeH(hi), 2)}–${h(lo)}`, before: h(p.prior.median) });
    } else if (name === "kappa") {
      const c = (k) => cort(10 * k);
      rows.push({ name, label: "Rise per 10 mg", fitted: c(p.estimate), ci: `${fmt(toUnit(10 * lo), unit.digits)}–${c(hi)}`, before: c(p.prior.median) });
    } else if (name === "ka") {
      const m = (k) => `${fmt(Math.LN2 / k, 0)} min`;
      rows.push({ name, label: "Absorption half-time from the gut", fitted: m(p.estimate), ci: `${fmt(Math.LN2 / hi, 0)}–${m(lo)}`, before: m(p.prior.median) });
    } else {
      rows.push({ name, label: `Parameter ${name}`, fitted: String(sig(p.estimate, 3)), ci: `${sig(lo, 3)}–${sig(hi, 3)}`, before: String(sig(p.prior.median, 3)) });
    }
  }
  return rows;
}

// The core's warnings in the page's words: parameters by their meaning, numbers without exponents.
function plainFitWarning(w) {
  const names = { w3: "the cortisol elimination rate (w3)", kappa: "the rise per dose (kappa)", ka: "the gut absorption rate (ka)" };
  return inUnit(w
    .replace(/\b(w3|kappa|ka)\b/g, (n) => names[n])
    .replace(/-?\d+(?:\.\d+)?e[-+]?\d+/g, (x) => String(sig(Number(x), 3)))
    .replace(/ or widen the prior/, "")
    .replace(/^./, (c) => c.toUpperCase()));
}

function rmsOf(values) {
  return Math.sqrt(values.reduce((a, x) => a + x * x, 0) / Math.max(1, values.length));
}

function regimenWords(spec) {
  const named = presets.regimens.find((x) => x.name === spec);
  if (named) return `${named.daily_total_mg} mg/day (${spec})`;
  const total = currentDailyMg(spec);
  return total === null ? `“${spec}”` : `${Number(total.toFixed(2))} mg/day (${String(spec).replaceAll(",", ", ")})`;
}

// A fit outside the published kinetics: shown with its likely causes, and planning on it needs
// the physician's explicit acknowledgement.
function renderImplausible(r) {
  const box = $("fit-implausible");
  const reasons = r.implausible ?? [];
  box.replaceChildren();
  box.hidden = !reasons.length;
  $("fit-ack-box").hidden = !reasons.length;
  $("fit-ack").checked = false;
  $("use-fit").disabled = reasons.length > 0;
  if (!reasons.length) return;
  const ul = el("ul");
  for (const w of reasons) ul.append(el("li", { text: inUnit(w) }));
  box.append(el("strong", { text: "This fit is implausible" }), ul);
}

function renderFit(r) {
  $("fit-result").hidden = false;
  renderImplausible(r);
  const warn = $("fit-warnings");
  warn.replaceChildren();
  const words = r.warnings.map(plainFitWarning);
  if (!r.converged && !r.warnings.some((w) => /converge/.test(w))) words.unshift("The search for the best fit did not converge: the numbers may not be the best fit.");
  if (words.length) {
    const ul = el("ul");
    for (const w of words) ul.append(el("li", { text: w }));
    warn.append(el("div", { class: "warning", role: "alert" }, el("strong", { text: "Warnings about this fit" }), ul));
  }
  const tbody = $("fit-params").querySelector("tbody");
  tbody.replaceChildren();
  for (const row of fitRows(r)) {
    tbody.append(el("tr", { "data-param": row.name },
      el("th", { scope: "row", text: row.label }),
      el("td", { class: "num", text: row.fitted }),
      el("td", { class: "num", text: row.ci }),
      el("td", { class: "num", text: row.before })));
  }
  const res = r.residuals;
  const popRms = rmsOf(res.map((x) => x.measured_ug_dl - x.population_ug_dl));
  $("fit-summary").textContent =
    `Fitted to ${r.n_measurements} measured values after ${r.days} day${r.days > 1 ? "s" : ""} on ${regimenWords(lastFitBody.regimen)} ` +
    `(${r.patient}, ${r.dose_model} dose model): RMS difference ${cort(r.rmse_ug_dl, 1)}, against ${cort(popRms, 1)} for the model before fitting. ` +
    `The intervals are the fit's 95 % intervals; the band on the chart holds 90 % of the patients the fit allows.`;
  renderFitChart(r);
  renderFitText(r);
}

// Index of the grid point of `t` nearest `x`.
function nearest(t, x) {
  let best = 0;
  for (let i = 0; i < t.length; i++) if (Math.abs(t[i] - x) < Math.abs(t[best] - x)) best = i;
  return best;
}

function renderFitChart(r) {
  const c = r.curves;
  const conv = (v) => (v === null || v === undefined ? null : v * unit.factor);
  const th = c.t_min.map((t) => t / 60);
  const pts = th.map(() => null);
  for (const x of r.residuals) pts[nearest(c.t_min, x.t_min)] = conv(x.measured_ug_dl);
  const value = (u, v) => (v === null || v === undefined ? "–" : `${v.toFixed(unit.digits + 1)} ${unit.label}`);
  const data = [th, c.p95_ug_dl.map(conv), c.p05_ug_dl.map(conv), c.fitted_ug_dl.map(conv), c.population_ug_dl.map(conv), pts];
  const series = [
    { label: "time", value: (u, v) => (v === null ? "–" : dayClock(v)) },
    { label: "90 % band (upper)", stroke: "rgba(31, 95, 191, 0.35)", width: 1, value },
    { label: "90 % band (lower)", stroke: "rgba(31, 95, 191, 0.35)", width: 1, value },
    { label: "Fitted patient", stroke: COLORS_FIT.fitted, width: 2, value },
    { label: "Model before fitting", stroke: COLORS_FIT.population, width: 1.5, dash: [6, 4], value },
    { label: "Measured", stroke: COLORS_FIT.measured, width: 0, paths: () => null, points: { show: true, size: 8, fill: COLORS_FIT.measured }, value },
  ];
  const target = $("chart-fit");
  target.replaceChildren();
  target.setAttribute("aria-label", "Chart: measured cortisol with the fitted patient's curve, its 90 % band and the model before fitting; described below");
  if (fitChart) fitChart.destroy();
  fitChart = new uPlot({
    title: `Cortisol: measured and fitted (${unit.label})`,
    width: chartWidth(target),
    height: 240,
    cursor: { drag: { x: true, y: false } },
    scales: { x: { time: false }, y: { range: (u, min, max) => [0, (max ?? 1) * 1.08] } },
    axes: [
      { values: (u, vals) => vals.map((v) => (v % 24 === 0 ? `day ${v / 24 + 1}` : clockOf(v * 60))), incrs: [1, 2, 3, 6, 12, 24] },
      { label: unit.label, size: 56 },
    ],
    series,
    bands: [{ series: [1, 2], fill: COLORS_FIT.band }],
  }, data, target);
  window.hpaFitChart = fitChart; // for the end-to-end test
}

function renderFitText(r) {
  const c = r.curves;
  const res = r.residuals;
  const days = [...new Set(res.map((x) => x.day))];
  const meas = res.map((x) => x.measured_ug_dl);
  const [flo, fhi] = span(c.t_min, c.fitted_ug_dl, -Infinity);
  const [plo, phi] = span(c.t_min, c.population_ug_dl, -Infinity);
  $("chart-fit-text").textContent =
    `Measured cortisol on day ${days.join(", ")}: ${res.length} values from ${cort(Math.min(...meas))} to ${cort(Math.max(...meas))}. ` +
    `The fitted patient's curve runs from ${cort(flo)} to ${cort(fhi)} and passes the measured values with an RMS difference of ${cort(r.rmse_ug_dl, 1)}; ` +
    `the model before fitting runs from ${cort(plo)} to ${cort(phi)}.`;
  const table = $("fit-table");
  const head = ["Day", "Time", `Measured (${unit.label})`, `Fitted (${unit.label})`, `90 % band (${unit.label})`, `Before fitting (${unit.label})`];
  table.querySelector("thead").replaceChildren(el("tr", {}, ...head.map((h) => el("th", { scope: "col", text: h }))));
  const tbody = table.querySelector("tbody");
  tbody.replaceChildren();
  const d = unit.digits + 1;
  for (const x of res) {
    const i = nearest(c.t_min, x.t_min);
    tbody.append(el("tr", {},
      el("td", { text: `Day ${x.day}` }), el("td", { text: x.time }),
      el("td", { class: "num", text: fmt(toUnit(x.measured_ug_dl), d) }),
      el("td", { class: "num", text: fmt(toUnit(x.predicted_ug_dl), d) }),
      el("td", { class: "num", text: `${fmt(toUnit(c.p05_ug_dl[i]), d)}–${fmt(toUnit(c.p95_ug_dl[i]), d)}` }),
      el("td", { class: "num", text: fmt(toUnit(x.population_ug_dl), d) })));
  }
}

// The recommendation for the fitted patient: the form's goal and limits, the fit's patient, its
// fitted parameters on top of the form's edits, from the regimen the measured values were taken on.
function fittedRequest(body) {
  const b = { ...body };
  b.patient = lastFit.patient;
  b.dose_model = lastFit.dose_model;
  b.params = { ...(lastFitBody.params ?? {}), ...lastFit.params };
  b.start = "current_regimen";
  b.current_regimen = lastFitBody.regimen;
  // What the fit was of travels with it: the server refuses a posterior of another patient.
  b.posterior = { patient: lastFit.patient, dose_model: lastFit.dose_model, params: lastFit.params,
    parameters: lastFit.parameters, correlation: lastFit.correlation };
  if ((lastFit.implausible ?? []).length && $("fit-ack").checked) b.acknowledge_implausible_fit = true;
  return b;
}

function renderFittedNote() {
  const note = $("fitted-plan-note");
  if (!planFit) { note.hidden = true; note.replaceChildren(); return; }
  const rows = fitRows(planFit.fit).map((x) => `${x.label.toLowerCase()} ${x.fitted} (95 % interval ${x.ci})`);
  note.hidden = false;
  const post = last?.posterior;
  const spread = post
    ? ` Over the fit's uncertainty (${post.draws} patients the fit allows, the shaded band on the cortisol chart): ` +
      `cortisol falls below ${cort(3)} in ${fmt(100 * post.probability_below_3_ug_dl, 0)} % of them and rises above ${cort(25)} in ` +
      `${fmt(100 * post.probability_above_25_ug_dl, 0)} % (from day 2, as the other numbers` +
      `${last.goal.kind === "healthy" ? `; the healthy profile itself is below ${cort(3)} at night` : ""}).`
    : "";
  note.textContent =
    `This plan is for the fitted patient: ${rows.join(", ")}, fitted to ${planFit.fit.n_measurements} measured values on ` +
    `${regimenWords(planFit.body.regimen)}. It starts from that regimen.${spread} “Recommend doses” plans for the model as entered again.`;
}

// ---------- what the patient takes now (POST /api/simulate) ----------

let lastNow = null;
let nowChart = null;
const NOW_STATUS = { id: "now-status", prefix: "Not simulated" };

function clearNow() {
  lastNow = null;
  if (nowChart) nowChart.destroy();
  nowChart = null;
  $("now").hidden = true;
  $("empty-state").hidden = !$("results").hidden;
}

// The current regimen simulated over the days on it, with the measured values against it.
async function runNow() {
  clearFieldErrors();
  let body;
  try {
    body = historyBody();
  } catch (e) {
    clearNow();
    if (e instanceof FieldError) showFieldError(e.field.startsWith("params") ? e.field : fitField(e.field), e.message, NOW_STATUS);
    else setStatus(`Not simulated: ${e.message}`, true, "now-status");
    return;
  }
  body.sample_min = 5;
  $("simulate-now").disabled = true;
  const stop = progress("now-status", "Simulating what the patient takes now…");
  try {
    const { ok, r } = await postJson("/api/simulate", body);
    const secs = stop();
    if (!ok) {
      clearNow();
      if (r.field) showFieldError(fitField(r.field), r.error, NOW_STATUS);
      else setStatus(`Not simulated: ${inUnit(r.error)}`, true, "now-status");
      return;
    }
    lastNow = { r, body };
    renderNow();
    setStatus(`Simulated in ${secs.toFixed(1)} s: shown under “What the patient takes now”.`, false, "now-status");
    $("now").scrollIntoView({ block: "start" });
  } catch (e) {
    stop();
    clearNow();
    setStatus(`Not simulated: ${e.message}.`, true, "now-status");
  } finally {
    $("simulate-now").disabled = false;
  }
}

function renderNow() {
  if (!lastNow) return;
  const { r, body } = lastNow;
  $("now").hidden = false;
  $("empty-state").hidden = true;
  const total = r.daily_totals_mg[r.daily_totals_mg.length - 1] ?? 0;
  $("now-summary").textContent =
    `${regimenWords(body.regimen)} for ${r.days} day${r.days > 1 ? "s" : ""} from an untreated start (day 1 is the regimen's first day), ` +
    `${mg(total)} on the last day; patient ${r.patient}, ${r.dose_model} dose model.`;
  const warn = $("now-warnings");
  warn.replaceChildren();
  if (r.warnings.length) {
    const ul = el("ul");
    for (const w of r.warnings) ul.append(el("li", { text: pageWarning(w) }));
    warn.append(el("div", { class: "warning", role: "alert" }, el("strong", { text: "Warnings" }), ul));
  }
  renderNowChart(r);
  renderNowMeasured(r);
}

// The days drawn: from the first measured day (or the last day) to the end of the run.
function nowWindow(r) {
  const days = (r.measurements?.points ?? []).map((p) => p.day);
  const first = days.length ? Math.min(...days) : r.days;
  const from = (first - 1) * 1440;
  const keep = r.trajectory.t_min.map((t, i) => (t >= from ? i : -1)).filter((i) => i >= 0);
  const pick = (a) => keep.map((i) => a[i]);
  return { from, t_min: pick(r.trajectory.t_min), cortisol: pick(r.trajectory.cortisol) };
}

function renderNowChart(r) {
  const tr = nowWindow(r);
  const conv = (v) => (v === null || v === undefined ? null : v * unit.factor);
  const th = tr.t_min.map((t) => t / 60);
  const pts = th.map(() => null);
  for (const p of r.measurements?.points ?? []) pts[nearest(tr.t_min, p.t_min)] = conv(p.measured_ug_dl);
  const value = (u, v) => (v === null || v === undefined ? "–" : `${v.toFixed(unit.digits + 1)} ${unit.label}`);
  const nr = presets.normal_ranges.cortisol_ug_dl;
  const [lo, hi] = [nr[0] * unit.factor, nr[1] * unit.factor];
  const target = $("chart-now");
  target.replaceChildren();
  target.setAttribute("aria-label", "Chart: predicted cortisol on the current regimen with the measured values; described below");
  if (nowChart) nowChart.destroy();
  nowChart = new uPlot({
    title: `Cortisol on what the patient takes now (${unit.label})`,
    width: chartWidth(target), height: 240,
    cursor: { drag: { x: true, y: false } },
    scales: { x: { time: false }, y: { range: (u, min, max) => [0, Math.max(hi * 1.08, (max ?? hi) * 1.05)] } },
    axes: [
      { values: (u, vals) => vals.map((v) => (v % 24 === 0 ? `day ${v / 24 + 1}` : clockOf(v * 60))), incrs: [1, 2, 3, 6, 12, 24, 48, 72] },
      { label: unit.label, size: 56 },
    ],
    series: [
      { label: "time", value: (u, v) => (v === null ? "–" : dayClock(v)) },
      { label: "What they take now", stroke: COLORS.current, width: 2, value },
      { label: "Measured", stroke: COLORS.measured, width: 0, paths: () => null, points: { show: true, size: 8, fill: COLORS.measured }, value },
    ],
    plugins: [bandPlugin(lo, hi, `normal ${fmt(lo, unit.digits)}–${fmt(hi, unit.digits)} ${unit.label}`)],
  }, [th, tr.cortisol.map(conv), pts], target);
  window.hpaNowChart = nowChart; // for the end-to-end test
  const [a, b] = span(tr.t_min, tr.cortisol, (r.days - 1) * 1440);
  const m = r.measurements;
  $("chart-now-text").textContent =
    `On day ${r.days} of the regimen the model's cortisol ranges from ${cort(a)} to ${cort(b)} (normal range ${inUnit(`${nr[0]}–${nr[1]} µg/dL`)}).` +
    (m ? ` ${m.points.length} measured values are drawn as points on this curve.` : " No measured values were typed.");
}

function renderNowMeasured(r) {
  const box = $("now-measured");
  box.replaceChildren();
  const m = r.measurements;
  if (!m) return;
  const t = el("table", { class: "schedule", id: "now-table" },
    el("thead", {}, el("tr", {}, ...["Day on the regimen", "Time", "Measured", "Model"].map((h) => el("th", { scope: "col", text: h })))));
  const b = el("tbody");
  for (const p of m.points) {
    b.append(el("tr", {}, el("td", { text: `Day ${p.day}` }), el("td", { text: p.clock }),
      el("td", { class: "num", text: cort(p.measured_ug_dl) }), el("td", { class: "num", text: cort(p.predicted_ug_dl) })));
  }
  t.append(b);
  box.append(el("p", { text: `Measured against the model on this regimen: mean difference (measured − model) ` +
    `${cort(m.mean_difference_ug_dl, 1)}, RMS ${cort(m.rmse_ug_dl, 1)}.` }), el("div", { class: "table-wrap" }, t));
}

// ---------- exports ----------

function download(name, text, type = "text/csv") {
  const a = el("a", { href: URL.createObjectURL(new Blob([text], { type })), download: name });
  document.body.append(a);
  a.click();
  a.remove();
}

function scheduleCsv(r) {
  const q = (s) => `"${String(s).replaceAll('"', '""')}"`;
  const lines = ["day,clock,dose_mg,tablets"];
  for (const s of r.schedule) lines.push([s.day, s.clock, s.dose_mg, q(s.tablets ?? "")].join(","));
  return lines.join("\n") + "\n";
}

function curvesCsv(r) {
  const tr = r.trajectory;
  const names = r.comparison.map((c) => c.name);
  const head = ["t_min", "crh", "acth", "cortisol", "reference", "dose_mg"].concat(names.map((n) => `cortisol_${n}`));
  const cols = r.comparison.map((c) => seriesOn(tr.t_min, c.trajectory, "cortisol"));
  const lines = [head.join(",")];
  for (let i = 0; i < tr.t_min.length; i++) {
    lines.push([tr.t_min[i], tr.crh[i], tr.acth[i], tr.cortisol[i], tr.reference[i], tr.dose_mg[i]].concat(cols.map((c) => c[i])).join(","));
  }
  return lines.join("\n") + "\n";
}

// ---------- wiring ----------

async function recommend(ev) {
  ev.preventDefault();
  await runRecommend(false);
}

// Ask for a plan: for the model as entered, or (`forFit`) for the last fitted patient.
// Ask for a plan: for the model as entered, or (`forFit`) for the last fitted patient.
async function runRecommend(forFit) {
  clearFieldErrors();
  let body;
  const fitCtx = forFit && lastFit ? { fit: lastFit, body: lastFitBody } : null;
  try {
    body = requestBody();
    if (fitCtx) body = fittedRequest(body);
  } catch (e) {
    clearResults();
    if (e instanceof FieldError) showFieldError(e.field, e.message);
    else setStatus(`Not computed: ${e.message}`, true);
    return;
  }
  const button = $(fitCtx ? "use-fit" : "recommend");
  button.disabled = true;
  $("recommend").disabled = true;
  let failed = false;
  const stop = progress("status", fitCtx ? "Computing the recommendation for the fitted patient…" : "Computing the recommendation…");
  try {
    const { ok, r } = await postJson("/api/recommend", body);
    const secs = stop();
    if (!ok) {
      clearResults();
      if (r.field) showFieldError(r.field, r.error);
      else setStatus(`Not computed: ${inUnit(r.error)}`, true);
      return;
    }
    clearCompare();
    clearForms();
    last = r;
    lastBody = body;
    planFit = fitCtx;
    $("stale").hidden = true;
    $("results").classList.remove("stale");
    setPrintable(true);
    renderAll(r);
    savePatientLocally();
    setStatus(`Done in ${secs.toFixed(1)} s.`);
    showPlan();
  } catch (e) {
    stop();
    clearResults();
    setStatus(`Not computed: ${e.message}.`, true);
    failed = true;
  } finally {
    $("recommend").disabled = false;
    $("use-fit").disabled = !!lastFit && (lastFit.implausible ?? []).length > 0 && !$("fit-ack").checked;
    if (failed) button.focus();
  }
}

// The schedule with its warnings and overrides in view, and the focus on it.
function showPlan() {
  const block = $("plan-block");
  block.scrollIntoView({ block: "start" });
  block.focus({ preventScroll: true });
}

// ---------- candidate regimens side by side (POST /api/compare) ----------

let lastCompare = null; // { r, entries }
let compareChart = null;
const COMPARE_STATUS = { id: "compare-status", prefix: "Not compared" };
const CANDIDATE_COLORS = ["#1f5fbf", "#6a3d9a", "#b8650f", "#a63d40", "#2b8a8a"];

function clearCompare() {
  lastCompare = null;
  if (compareChart) compareChart.destroy();
  compareChart = null;
  $("candidates-result").hidden = true;
  $("compare-status").textContent = "";
}

// The plan's every-day doses (its typical day) as a regimen `HH:MM=mg,…`; "" without doses.
function planRegimen(r) {
  return dayDoses(r, typicalDay(r)).map((s) => `${s.clock}=${Number(s.dose_mg.toFixed(2))}`).join(",");
}

// The comparison's request: the patient, goal, start and days of the shown plan, and the
// candidates: the plan's every-day doses, what the patient takes now and the typed regimens.
function compareRequest() {
  const b = lastBody;
  const entries = [];
  const plan = planRegimen(last);
  if (plan) entries.push({ label: `Recommended plan, every day (${plan.replaceAll(",", ", ")})`, spec: plan, kind: "plan" });
  if (b.current_regimen !== "none") entries.push({ label: `What they take now: ${regimenWords(b.current_regimen)}`, spec: b.current_regimen, kind: "current" });
  for (const i of [1, 2, 3]) {
    const text = $(`candidate-${i}`).value.trim();
    if (text) entries.push({ label: `Candidate ${i} (${text.replaceAll(",", ", ")})`, spec: text, kind: "typed", input: i });
  }
  const body = { patient: b.patient, dose_model: b.dose_model, days: b.days, reference: b.reference, regimens: entries.map((e) => e.spec), sample_min: 5 };
  if (b.params && Object.keys(b.params).length) body.params = b.params;
  if (b.start === "current_regimen" && b.current_regimen !== "none") body.start_regimen = b.current_regimen;
  return { body, entries };
}

async function runCompare() {
  clearFieldErrors();
  if (!last || !$("stale").hidden) return;
  const { body, entries } = compareRequest();
  $("compare").disabled = true;
  const stop = progress("compare-status", "Simulating the candidates…");
  try {
    const { ok, r } = await postJson("/api/compare", body);
    const secs = stop();
    if (!ok) {
      clearCompare();
      const at = /^regimens\[(\d+)\]/.exec(r.field ?? "");
      const entry = at ? entries[Number(at[1])] : null;
      if (entry?.kind === "typed") showFieldError(`candidate_${entry.input}`, r.error.replace(/^invalid regimens\[\d+\]: /, ""), COMPARE_STATUS);
      else setStatus(`Not compared: ${inUnit(r.error)}`, true, "compare-status");
      return;
    }
    lastCompare = { r, entries, dailyMin: last.settings.daily_min_mg, minDoses: last.settings.clinical?.min_doses_per_day ?? null };
    renderCompare();
    setStatus(`${entries.length} regimens compared in ${secs.toFixed(1)} s.`, false, "compare-status");
  } catch (e) {
    stop();
    clearCompare();
    setStatus(`Not compared: ${e.message}.`, true, "compare-status");
  } finally {
    $("compare").disabled = !last || !$("stale").hidden;
  }
}

// One row per candidate: [label, daily mg, doses per day, clinical measures…, note].
function compareRows(c) {
  const { r, entries, dailyMin, minDoses } = c;
  return r.candidates.map((x, i) => {
    const k = x.clinical;
    const doses = k.doses_per_day[k.doses_per_day.length - 1] ?? 0;
    const notes = [];
    if (x.daily_total_mg < dailyMin - 1e-9) notes.push(`below the minimum of ${dailyMin} mg a day`);
    if (minDoses !== null && doses < minDoses) notes.push(`fewer than ${minDoses} doses a day`);
    return {
      kind: entries[i].kind, label: entries[i].label, mg: fmt(x.daily_total_mg, 1), doses: String(doses),
      waking: `${fmt(100 * k.waking_time_below_3, 1)} %`, below: `${fmt(100 * k.time_below_zone, 0)} %`,
      above: `${fmt(100 * k.time_above_zone, 0)} %`,
      lowest: k.min_waking_cortisol_ug_dl === null ? "–" : fmt(toUnit(k.min_waking_cortisol_ug_dl), unit.digits + 1),
      note: notes.join("; "),
    };
  });
}

function renderCompare() {
  if (!lastCompare) return;
  $("candidates-result").hidden = false;
  for (const s of document.querySelectorAll(".low-label")) s.textContent = cort(3, -1);
  const tbody = $("candidates").querySelector("tbody");
  tbody.replaceChildren();
  for (const row of compareRows(lastCompare)) {
    tbody.append(el("tr", { class: row.kind === "current" ? "current" : "" },
      el("td", { text: row.label }), el("td", { class: "num", text: row.mg }), el("td", { class: "num", text: row.doses }),
      el("td", { class: "num", text: row.waking }), el("td", { class: "num", text: row.below }), el("td", { class: "num", text: row.above }),
      el("td", { class: "num", text: row.lowest }), el("td", { class: "hint", text: row.note })));
  }
  renderCompareChart();
}

// The last simulated day of every candidate, by clock time, over the zone around the goal.
function renderCompareChart() {
  const { r, entries } = lastCompare;
  const z = r.zone;
  const conv = (v) => (v === null || v === undefined ? null : v * unit.factor);
  const from = (r.days - 1) * 1440;
  const first = r.candidates[0].trajectory;
  const idx = first.t_min.map((t, i) => (t >= from - 1e-9 ? i : -1)).filter((i) => i >= 0);
  const th = idx.map((i) => (first.t_min[i] - from) / 60);
  const zoneAt = (key) => th.map((h) => conv(z[key][Math.round((h * 60) / 5) % z[key].length]));
  const value = (u, v) => (v === null || v === undefined ? "–" : `${v.toFixed(unit.digits + 1)} ${unit.label}`);
  const healthy = r.reference === "healthy";
  const zoneName = healthy ? "healthy zone" : "zone around the goal";
  const data = [th, zoneAt("upper_ug_dl"), zoneAt("lower_ug_dl"), zoneAt("goal_ug_dl")];
  const series = [
    { label: "time", value: (u, v) => (v === null ? "–" : clockOf(v * 60)) },
    { label: `${zoneName} (upper)`, stroke: "rgba(42, 125, 52, 0.45)", width: 1, value },
    { label: `${zoneName} (lower, waking hours)`, stroke: "rgba(42, 125, 52, 0.45)", width: 1, value },
    { label: healthy ? "Healthy profile" : "Goal", stroke: COLORS.goal, width: 1.5, dash: [6, 4], value },
  ];
  r.candidates.forEach((c, i) => {
    data.push(idx.map((j) => conv(c.trajectory.cortisol[j])));
    const e = entries[i];
    series.push({ label: e.kind === "plan" ? "Recommended plan" : e.kind === "current" ? "What they take now" : `Candidate ${e.input}`,
      stroke: CANDIDATE_COLORS[i % CANDIDATE_COLORS.length], width: e.kind === "plan" ? 2.5 : 1.5, dash: e.kind === "typed" ? [5, 3] : undefined, value });
  });
  const target = $("chart-candidates");
  target.replaceChildren();
  target.setAttribute("aria-label", `Chart: cortisol over day ${r.days} of every candidate regimen over the ${zoneName}; described below`);
  if (compareChart) compareChart.destroy();
  compareChart = new uPlot({
    title: `Cortisol on day ${r.days}, every candidate (${unit.label})`,
    width: chartWidth(target), height: 260,
    cursor: { drag: { x: true, y: false } },
    scales: { x: { time: false }, y: { range: (u, min, max) => [0, Math.max(25 * unit.factor, (max ?? 1) * 1.05)] } },
    axes: [{ values: (u, vals) => vals.map((v) => clockOf(v * 60)), incrs: [1, 2, 3, 6, 12] }, { label: unit.label, size: 56 }],
    series,
    bands: [{ series: [1, 2], fill: "rgba(42, 157, 58, 0.14)" }],
  }, data, target);
  window.hpaCompareChart = compareChart; // for the end-to-end test
  const parts = r.candidates.map((c, i) => {
    const [a, b] = span(idx.map((j) => c.trajectory.t_min[j]), idx.map((j) => c.trajectory.cortisol[j]), from);
    return `${series[4 + i].label} ${cort(a)}–${cort(b)}`;
  });
  $("chart-candidates-text").textContent =
    `Cortisol on day ${r.days} by clock time, shaded: the ${zoneName} (${healthy ? "Debono et al. 2009: 11.7–20.6 µg/dL at the morning peak, scaled by the hour" : "the same proportions around the goal"}; its lower edge holds in the waking hours ${z.waking.replace("-", "–")}). ${parts.join("; ")}.`;
}

// ---------- formulations compared (POST /api/compare with formulations) ----------

let lastForms = null;   // { r, body }: the last formulations' answer and its request
let chosenForm = "ir";  // the formulation the handout and the sheet print
let formsChart = null;
const FORMULATIONS = ["ir", "plenadren", "efmody", "pump"];
const FORM_NAMES = {
  ir: "Immediate-release tablets", plenadren: "Plenadren (dual release)",
  efmody: "Efmody (delayed and sustained release)", pump: "Subcutaneous pump",
};
const FORM_COLORS = { ir: "#1f5fbf", plenadren: "#b8650f", efmody: "#6a3d9a", pump: "#a63d40" };

function clearForms() {
  lastForms = null;
  chosenForm = "ir";
  if (formsChart) formsChart.destroy();
  formsChart = null;
  $("formulations-result").hidden = true;
  $("formulations-status").textContent = "";
}

// The formulations' request: the patient (and changed or fitted parameters) and the goal of the
// shown plan; the curves every 5 min.
function formsRequest() {
  const b = lastBody;
  const body = { patient: b.patient, reference: b.reference, formulations: FORMULATIONS, sample_min: 5 };
  if (b.params && Object.keys(b.params).length) body.params = b.params;
  return body;
}

async function runForms() {
  if (!last || !$("stale").hidden) return;
  const body = formsRequest();
  const forPlan = last;
  $("compare-formulations").disabled = true;
  const stop = progress("formulations-status", "Planning each formulation…");
  try {
    const { ok, r } = await postJson("/api/compare", body);
    const secs = stop();
    // A new plan while this one was planned: the answer is of the old one's patient.
    if (last !== forPlan) { $("formulations-status").textContent = ""; return; }
    if (!ok) {
      clearForms();
      setStatus(`Not compared: ${inUnit(r.error)}`, true, "formulations-status");
      return;
    }
    lastForms = { r, body };
    chosenForm = "ir";
    renderForms();
    setStatus(`${r.rows.length} formulations planned in ${secs.toFixed(1)} s.`, false, "formulations-status");
  } catch (e) {
    stop();
    clearForms();
    setStatus(`Not compared: ${e.message}.`, true, "formulations-status");
  } finally {
    $("compare-formulations").disabled = !last || !$("stale").hidden;
  }
}

// The row of the chosen formulation (null: the recommended plan of immediate-release tablets).
function chosenRow() {
  if (!lastForms || chosenForm === "ir") return null;
  return lastForms.r.rows.find((x) => x.formulation === chosenForm) ?? null;
}

// A plan in the page's words: "07:00 20 mg" for intakes, "00:00–02:00 0.4 mg/h" for the pump.
function formPlanWords(row) {
  const parts = row.intakes.map((i) => `${i.clock} ${mg(i.dose_mg)}`)
    .concat(row.rates.map((b) => `${b.start}–${b.end} ${Number(b.mg_per_h.toFixed(3))} mg/h`));
  return parts.join(", ") || "none";
}

// One row per formulation, as shown: [formulation, plan, daily mg, intakes, measures…].
function formsRows(c) {
  return c.r.rows.map((x) => ({
    formulation: x.formulation, label: FORM_NAMES[x.formulation] ?? x.formulation, plan: formPlanWords(x),
    mg: fmt(x.daily_mg, 1), intakes: x.formulation === "pump" ? "pump" : String(x.intakes_per_day),
    waking: `${fmt(100 * x.waking_time_below_3, 1)} %`, below: `${fmt(100 * x.time_below_zone, 0)} %`,
    above: `${fmt(100 * x.time_above_zone, 0)} %`,
    lowest: x.min_waking_cortisol_ug_dl === null ? "–" : fmt(toUnit(x.min_waking_cortisol_ug_dl), unit.digits + 1),
    at7: fmt(toUnit(x.cortisol_0700_ug_dl), unit.digits + 1),
  }));
}

function renderForms() {
  if (!lastForms) return;
  $("formulations-result").hidden = false;
  for (const s of document.querySelectorAll(".low-label")) s.textContent = cort(3, -1);
  const tbody = $("formulations").querySelector("tbody");
  tbody.replaceChildren();
  const printable = !!last && $("stale").hidden;
  for (const row of formsRows(lastForms)) {
    const radio = el("input", { type: "radio", name: "formulation-choice", value: row.formulation, id: `choose-${row.formulation}`,
      "aria-label": `Print ${row.label}` });
    radio.checked = row.formulation === chosenForm;
    radio.disabled = !printable;
    radio.addEventListener("change", () => chooseForm(row.formulation));
    tbody.append(el("tr", { class: row.formulation === chosenForm ? "chosen" : "", "data-formulation": row.formulation },
      el("td", {}, radio), el("th", { scope: "row", text: row.label }), el("td", { text: row.plan }),
      el("td", { class: "num", text: row.mg }), el("td", { class: "num", text: row.intakes }),
      el("td", { class: "num", text: row.waking }), el("td", { class: "num", text: row.below }), el("td", { class: "num", text: row.above }),
      el("td", { class: "num", text: row.lowest }), el("td", { class: "num", text: row.at7 })));
  }
  renderChoiceNote();
  renderFormsChart();
}

function chooseForm(f) {
  if (!last || !$("stale").hidden || !lastForms) return;
  chosenForm = f;
  for (const tr of $("formulations").querySelectorAll("tbody tr")) tr.classList.toggle("chosen", tr.dataset.formulation === f);
  renderChoiceNote();
}

function renderChoiceNote() {
  const row = chosenRow();
  $("formulation-choice-note").textContent = row
    ? `To print: ${FORM_NAMES[row.formulation]}, ${formPlanWords(row)} (${mg(row.daily_mg)} a day). The handout and the clinician's sheet give this plan instead of the recommended schedule.`
    : "To print: immediate-release tablets, the recommended schedule above (with your limits and dosing times). Its row here is hpa's plan for these tablets under the guideline's rules, for comparison with the other formulations.";
}

// The last planned day of every formulation, by clock time, over the zone around the goal.
function renderFormsChart() {
  const { r } = lastForms;
  const z = r.zone;
  const conv = (v) => (v === null || v === undefined ? null : v * unit.factor);
  const from = (r.days - 1) * 1440;
  const first = r.rows[0].trajectory;
  const idx = first.t_min.map((t, i) => (t >= from - 1e-9 ? i : -1)).filter((i) => i >= 0);
  const th = idx.map((i) => (first.t_min[i] - from) / 60);
  const zoneAt = (key) => th.map((h) => conv(z[key][Math.round((h * 60) / 5) % z[key].length]));
  const value = (u, v) => (v === null || v === undefined ? "–" : `${v.toFixed(unit.digits + 1)} ${unit.label}`);
  const healthy = r.goal.kind === "healthy";
  const zoneName = healthy ? "healthy zone" : "zone around the goal";
  const data = [th, zoneAt("upper_ug_dl"), zoneAt("lower_ug_dl"), zoneAt("goal_ug_dl")];
  const series = [
    { label: "time", value: (u, v) => (v === null ? "–" : clockOf(v * 60)) },
    { label: `${zoneName} (upper)`, stroke: "rgba(42, 125, 52, 0.45)", width: 1, value },
    { label: `${zoneName} (lower, waking hours)`, stroke: "rgba(42, 125, 52, 0.45)", width: 1, value },
    { label: healthy ? "Healthy profile" : "Goal", stroke: COLORS.goal, width: 1.5, dash: [6, 4], value },
  ];
  for (const row of r.rows) {
    data.push(idx.map((j) => conv(row.trajectory.cortisol[j])));
    series.push({ label: FORM_NAMES[row.formulation] ?? row.formulation, stroke: FORM_COLORS[row.formulation] ?? "#2b8a8a", width: 2, value });
  }
  const target = $("chart-formulations");
  target.replaceChildren();
  target.setAttribute("aria-label", `Chart: cortisol over the last planned day of every formulation over the ${zoneName}; described below`);
  if (formsChart) formsChart.destroy();
  formsChart = new uPlot({
    title: `Cortisol on day ${r.days}, every formulation (${unit.label})`,
    width: chartWidth(target), height: 260,
    cursor: { drag: { x: true, y: false } },
    scales: { x: { time: false }, y: { range: (u, min, max) => [0, Math.max(25 * unit.factor, (max ?? 1) * 1.05)] } },
    axes: [{ values: (u, vals) => vals.map((v) => clockOf(v * 60)), incrs: [1, 2, 3, 6, 12] }, { label: unit.label, size: 56 }],
    series,
    bands: [{ series: [1, 2], fill: "rgba(42, 157, 58, 0.14)" }],
  }, data, target);
  window.hpaFormsChart = formsChart; // for the end-to-end test
  const parts = r.rows.map((row, i) => {
    const [a, b] = span(idx.map((j) => row.trajectory.t_min[j]), idx.map((j) => row.trajectory.cortisol[j]), from);
    return `${series[4 + i].label} ${cort(a)}–${cort(b)}, ${cort(row.cortisol_0700_ug_dl)} at 07:00`;
  });
  $("chart-formulations-text").textContent =
    `Cortisol on day ${r.days} by clock time, shaded: the ${zoneName} (its lower edge holds in the waking hours ${z.waking.replace("-", "–")}). ${parts.join("; ")}.`;
}

// ---------- a formulation's plan in the patient's words ----------

const COUNT_WORDS = ["no", "one", "two", "three", "four", "five", "six"];
function countWord(n) { return COUNT_WORDS[n] ?? String(n); }

// "on waking" 05:00–10:00 and "at bedtime" from 20:00: the hours the formulations' rules take.
function whenWords(clock) {
  const h = Number(clock.slice(0, 2));
  if (h >= 5 && h < 10) return `on waking (${clock})`;
  if (h >= 20) return `at bedtime (${clock})`;
  return `at ${clock}`;
}

// An intake's whole tablets or capsules: "one 20 mg Plenadren modified-release tablet".
function unitWords(formulation, intake) {
  const [one, many] = formulation === "plenadren"
    ? ["Plenadren modified-release tablet", "Plenadren modified-release tablets"]
    : ["Efmody capsule", "Efmody capsules"];
  if (!intake.units) return `${mg(intake.dose_mg)} of ${many}`;
  return intake.units.map((u) => `${countWord(u.count)} ${Number(u.strength_mg)} mg ${u.count === 1 ? one : many}`).join(" and ");
}

// The block's hours [h] and its hydrocortisone [mg].
function blockHours(b) {
  const min = (c) => Number(c.slice(0, 2)) * 60 + Number(c.slice(3, 5));
  return (min(b.end) - min(b.start)) / 60;
}

function formHandoutHtml(row) {
  if (row.formulation === "pump") {
    const rows = row.rates.map((b) =>
      `<tr><td class="time">${escapeHtml(b.start)}–${escapeHtml(b.end)}</td><td>${escapeHtml(String(Number(b.mg_per_h.toFixed(3))))} mg/h</td><td>${escapeHtml(mg(b.mg_per_h * blockHours(b)))}</td></tr>`);
    return `<h2>Every day: your pump settings</h2>
<p>Your pump gives hydrocortisone (Solu-Cortef 50 mg/mL) under the skin all day and night at these rates:</p>
<table class="pump"><thead><tr><th>Hours</th><th>Rate</th><th>In these hours</th></tr></thead><tbody>${rows.join("")}` +
      `<tr><td>All day</td><td></td><td><strong>total ${escapeHtml(mg(row.daily_mg))}/day</strong></td></tr></tbody></table>
<p><strong>If the pump stops or alarms</strong> and you cannot put it right at once, do not go without hydrocortisone: take your hydrocortisone tablets as your clinic's back-up plan says, and follow the emergency plan below if you are unwell.</p>`;
  }
  const name = row.formulation === "plenadren" ? "Plenadren" : "Efmody";
  const order = row.formulation === "efmody" ? [...row.intakes].sort((a, b) => (b.clock >= "20:00") - (a.clock >= "20:00")) : row.intakes;
  const sentence = row.formulation === "plenadren" && row.intakes.length === 1
    ? `Take ${unitWords("plenadren", row.intakes[0])} ${whenWords(row.intakes[0].clock)}, once a day. Swallow it whole: do not split or chew it.`
    : `Take ${order.map((i) => `${mg(i.dose_mg)} ${row.formulation === "efmody" ? "Efmody capsules " : ""}${whenWords(i.clock)}`).join(" and ")}, every day. Swallow ${row.formulation === "plenadren" ? "the tablets" : "the capsules"} whole: do not ${row.formulation === "plenadren" ? "split" : "open"} or chew them.`;
  const rows = order.map((i) =>
    `<tr><td class="time">${escapeHtml(i.clock)}</td><td>${escapeHtml(unitWords(row.formulation, i))}, ${escapeHtml(whenWords(i.clock).replace(/ \(.*\)$/, ""))}</td><td>${escapeHtml(mg(i.dose_mg))}</td></tr>`);
  return `<h2>Every day: ${escapeHtml(name)}</h2>
<p>${escapeHtml(sentence)}</p>
<table><thead><tr><th>Time</th><th>Take</th><th>Dose</th></tr></thead><tbody>${rows.join("")}` +
    `<tr><td>All day</td><td></td><td><strong>${escapeHtml(mg(row.daily_mg))}</strong></td></tr></tbody></table>`;
}

// The clinician's sheet's part on the formulations: the one printed and the table compared.
function sheetFormsHtml() {
  if (!lastForms) return "";
  const row = chosenRow();
  const chosen = row
    ? `<p>Printed for the patient: <strong>${escapeHtml(FORM_NAMES[row.formulation])}</strong>, ${escapeHtml(formPlanWords(row))} (${escapeHtml(mg(row.daily_mg))} a day; planned by hpa under the guideline's rules; from day 2: waking time below ${escapeHtml(cort(3, -1))} ${fmt(100 * row.waking_time_below_3, 1)} %, lowest waking cortisol ${row.min_waking_cortisol_ug_dl === null ? "–" : escapeHtml(cort(row.min_waking_cortisol_ug_dl))}, ${escapeHtml(cort(row.cortisol_0700_ug_dl))} at 07:00). The handout gives this plan, not the schedule above.</p>`
    : "<p>Printed for the patient: <strong>immediate-release tablets</strong>, the plan above.</p>";
  return `<h2>Formulation</h2>${chosen}<table><thead><tr><th>Formulation</th><th>Plan</th><th>mg/day</th><th>Intakes</th><th>Waking below ${escapeHtml(cort(3, -1))}</th><th>Below zone</th><th>Above zone</th><th>Lowest waking (${unit.label})</th><th>07:00 (${unit.label})</th></tr></thead><tbody>${formsRows(lastForms).map((x) =>
    `<tr><td>${escapeHtml(x.label)}${x.formulation === (row?.formulation ?? "ir") ? " (printed)" : ""}</td><td>${escapeHtml(x.plan)}</td><td>${x.mg}</td><td>${x.intakes}</td><td>${x.waking}</td><td>${x.below}</td><td>${x.above}</td><td>${x.lowest}</td><td>${x.at7}</td></tr>`).join("")}</tbody></table>`;
}

// ---------- the clinician's sheet (print view) ----------

// The sheet's rows of the plan: every dose with its day, and the daily totals.
function sheetSchedule(r) {
  const rows = [];
  for (const d of r.days_summary) {
    const items = r.schedule.filter((s) => s.day === d.day && s.dose_mg > 0);
    rows.push(`<tr><td>Day ${d.day}</td><td>${items.map((s) => `${escapeHtml(s.clock)} ${escapeHtml(mg(s.dose_mg))} (${escapeHtml(s.tablets ?? "no tablet combination")})`).join("<br>") || "none"}</td>` +
      `<td>${escapeHtml(mg(d.total_mg))}${d.daily_max_reached ? " (daily maximum)" : ""}</td></tr>`);
  }
  return `<table class="sheet-plan"><thead><tr><th>Day</th><th>Doses</th><th>Total</th></tr></thead><tbody>${rows.join("")}</tbody></table>`;
}

// What the physician confirmed or acknowledged for this plan, and its warnings.
function sheetAcknowledged(r, b) {
  const items = [];
  if (b.confirm_high_regimen) items.push(`Confirmed: the patient takes ${fmt(currentDailyMg(b.current_regimen), 1)} mg/day, more than 40 mg/day.`);
  if (b.acknowledge_implausible_fit) for (const w of planFit?.fit.implausible ?? []) items.push(`Acknowledged, implausible fit: ${inUnit(w)}`);
  for (const o of r.overrides ?? []) items.push(pageWarning(o));
  return items.concat([...new Set(r.warnings.map(pageWarning))]);
}

function sheetHtml(r) {
  const b = lastBody;
  const id = $("patient-id").value.trim();
  const field = (label, v) => `<div>${label}: <strong>${v ? escapeHtml(v) : "—"}</strong></div>`;
  const params = Object.entries(b.params ?? {});
  const preset = presets.presets.find((p) => p.name === b.patient);
  let measured = [];
  try { measured = measurementLines(); } catch (e) { measured = []; }
  const measuredHtml = measured.length
    ? `<table><thead><tr><th>Day on the regimen</th><th>Time</th><th>Cortisol (${unit.label})</th></tr></thead><tbody>${measured.map((m) =>
      `<tr><td>${m.day}</td><td>${escapeHtml(m.clock)}</td><td>${escapeHtml(String(m.value))} ${unit.label}</td></tr>`).join("")}</tbody></table>`
    : "<p>None typed.</p>";
  const fitHtml = planFit
    ? `<table><thead><tr><th>Quantity</th><th>Fitted</th><th>95 % interval</th><th>Before fitting</th></tr></thead><tbody>${fitRows(planFit.fit).map((x) =>
      `<tr><td>${escapeHtml(x.label)}</td><td>${escapeHtml(x.fitted)}</td><td>${escapeHtml(x.ci)}</td><td>${escapeHtml(x.before)}</td></tr>`).join("")}</tbody></table>` +
      `<p>Fitted to ${planFit.fit.n_measurements} measured values after ${planFit.fit.days} days on ${escapeHtml(regimenWords(planFit.body.regimen))}: RMS difference ${escapeHtml(cort(planFit.fit.rmse_ug_dl, 1))}. The plan is for the fitted patient.</p>`
    : "<p>Not fitted: the plan is for the model as entered.</p>";
  const s = r.settings;
  const limits = [`dose step ${s.dose_step_mg} mg`, `at most ${s.max_dose_mg} mg per dose`, `${s.daily_min_mg}–${s.daily_max_mg} mg per day`]
    .concat(s.clinical ? [`at least ${s.clinical.min_doses_per_day} doses a day`] : [], [`dosing times ${s.dose_times.join(", ")}`, `controller ${s.preset}`, `${r.days} days`]);
  const k = r.clinical;
  const acknowledged = sheetAcknowledged(r, b);
  const compared = lastCompare
    ? `<h2>Compared regimens (from day 2)</h2><table><thead><tr><th>Regimen</th><th>mg/day</th><th>Doses</th><th>Waking below ${escapeHtml(cort(3, -1))}</th><th>Below zone</th><th>Above zone</th><th>Lowest waking (${unit.label})</th></tr></thead><tbody>${compareRows(lastCompare).map((x) =>
      `<tr><td>${escapeHtml(x.label)}${x.note ? ` — ${escapeHtml(x.note)}` : ""}</td><td>${x.mg}</td><td>${x.doses}</td><td>${x.waking}</td><td>${x.below}</td><td>${x.above}</td><td>${x.lowest}</td></tr>`).join("")}</tbody></table>` : "";
  return `<div class="sheet">
<h1>Clinician's sheet: hydrocortisone plan</h1>
<div class="who">${field("Patient ID", id)}${field("Prescriber", $("handout-prescriber").value.trim())}${field("Date", $("handout-date").value)}${field("hpa version", r.hpa_version)}</div>
<h2>Patient</h2>
<p>${escapeHtml(preset ? presetLabel(preset) : b.patient)} (“${escapeHtml(b.patient)}”); tablets ${b.dose_model === "oral" ? "absorbed from the gut" : "as an instant rise"}; ${params.length ? `changed parameters: ${escapeHtml(params.map(([n, v]) => `${n} = ${sig(v, 4)}`).join(", "))}` : "the model's parameters"}.</p>
<h2>Current regimen</h2>
<p>${escapeHtml(regimenWords(b.current_regimen))}; the plan ${b.start === "current_regimen" ? "starts from it (switching on day 1)" : "starts untreated"}.</p>
<h2>Measured cortisol</h2>
${measuredHtml}
<h2>The fit</h2>
${fitHtml}
<h2>Goal and limits</h2>
<p>Goal: ${escapeHtml(inUnit(r.goal.description))}. Limits: ${escapeHtml(limits.join("; "))}.</p>
<h2>The plan</h2>
${sheetSchedule(r)}
<p>From day 2: waking time below ${escapeHtml(cort(3, -1))} ${fmt(100 * k.waking_time_below_3, 1)} %, below the zone ${fmt(100 * k.time_below_zone, 0)} %, above the zone ${fmt(100 * k.time_above_zone, 0)} %, lowest waking cortisol ${k.min_waking_cortisol_ug_dl === null ? "–" : escapeHtml(cort(k.min_waking_cortisol_ug_dl))}.</p>
${sheetFormsHtml()}
<h2>Warnings acknowledged</h2>
${acknowledged.length ? `<ul>${acknowledged.map((w) => `<li>${escapeHtml(w)}</li>`).join("")}</ul>` : "<p>None.</p>"}
${compared}
<p>A research model of the HPA axis (Joshi et al.), not a medical device; checked by the treating physician. hpa ${escapeHtml(r.hpa_version)}, printed ${escapeHtml(new Date().toLocaleString())}.</p>
<p>Physician's signature: ______________________</p>
</div>`;
}

function printSheet() {
  if (!last || !$("stale").hidden) return;
  $("sheet").innerHTML = sheetHtml(last);
  document.body.classList.remove("print-handout");
  document.body.classList.add("print-sheet");
  window.print();
}

// ---------- the patient's handout ----------

const HANDOUT_CSS = `
body { font: 15px/1.5 system-ui, -apple-system, "Segoe UI", sans-serif; color: #111; margin: 0; }
.handout { max-width: 720px; margin: 0 auto; padding: 18px; }
.handout h1 { font-size: 22px; margin: 0 0 6px; }
.handout h2 { font-size: 17px; margin: 18px 0 6px; }
.handout table { border-collapse: collapse; width: 100%; }
.handout th, .handout td { border: 1px solid #999; padding: 6px 8px; text-align: left; vertical-align: top; }
.handout td.time { font-weight: 700; font-size: 17px; white-space: nowrap; }
.handout .who { display: grid; grid-template-columns: repeat(auto-fit, minmax(190px, 1fr)); gap: 4px 16px; margin: 8px 0; }
.handout .who span { border-bottom: 1px solid #999; display: inline-block; min-width: 8em; }
.handout .emergency { border: 2px solid #b00020; padding: 6px 12px; border-radius: 4px; }
.handout .small { font-size: 12.5px; color: #444; }
.handout ul { padding-left: 20px; }
.handout li { margin: 3px 0; }
`;

function escapeHtml(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
}

// "1½ × 10 mg + ½ × 5 mg" → "1½ tablets of 10 mg and ½ tablet of 5 mg".
function tabletWords(tablets, doseMg) {
  if (!tablets) return `${Number(doseMg.toFixed(2))} mg`;
  return tablets.split(" + ").map((part) => {
    const [n, strength] = part.split(" × ");
    const one = n === "1" || n === "½";
    return `${n} tablet${one ? "" : "s"} of ${strength}`;
  }).join(" and ");
}

function dayDoses(r, day) {
  return r.schedule.filter((s) => s.day === day && s.dose_mg > 0);
}

function dayKey(r, day) {
  return dayDoses(r, day).map((s) => `${s.clock}=${s.dose_mg}`).join(",");
}

// The typical day: the most frequent dose pattern from day 2 on (the later day on a tie).
function typicalDay(r) {
  if (r.days === 1) return 1;
  const counts = new Map();
  for (let d = 2; d <= r.days; d++) counts.set(dayKey(r, d), (counts.get(dayKey(r, d)) ?? 0) + 1);
  let best = r.days;
  for (let d = r.days; d >= 2; d--) if (counts.get(dayKey(r, d)) > counts.get(dayKey(r, best))) best = d;
  return best;
}

function doseTable(r, day) {
  const rows = dayDoses(r, day).map((s) =>
    `<tr><td class="time">${escapeHtml(s.clock)}</td><td>${escapeHtml(tabletWords(s.tablets, s.dose_mg))}</td><td>${escapeHtml(mg(s.dose_mg))}</td></tr>`);
  const total = dayDoses(r, day).reduce((a, s) => a + s.dose_mg, 0);
  if (!rows.length) return "<p><strong>No hydrocortisone on this day.</strong> Ask your doctor before following this.</p>";
  return `<table><thead><tr><th>Time</th><th>Take</th><th>Dose</th></tr></thead><tbody>${rows.join("")}` +
    `<tr><td>All day</td><td></td><td><strong>${escapeHtml(mg(total))}</strong></td></tr></tbody></table>`;
}

// The daily total of the regimen the request named as the current one [mg] (null if unknown).
function currentDailyMg(spec) {
  if (!spec) return null;
  const named = presets.regimens.find((x) => x.name === spec);
  if (named) return named.daily_total_mg;
  if (spec === "none") return 0;
  const doses = String(spec).split(",").map((item) => Number(item.split("=")[1]));
  return doses.every(Number.isFinite) ? doses.reduce((a, b) => a + b, 0) : null;
}

// The current regimen as "HH:MM=mg,…" sorted by time (null if it cannot be read).
function currentRegimenKey(spec) {
  if (!spec) return null;
  const named = presets.regimens.find((x) => x.name === spec);
  const items = named
    ? named.doses.map((d) => [d.clock, Number(d.dose_mg)])
    : String(spec).split(",").map((item) => { const [c, v] = item.split("="); return [c?.trim(), Number(v)]; });
  if (!items.every(([c, v]) => c && Number.isFinite(v))) return null;
  return items.filter(([, v]) => v > 0).sort().map(([c, v]) => `${c}=${v}`).join(",");
}

// The clinic's settings of the handout (remembered on this computer).
function clinicSettings() {
  const num = (id, dflt) => { const v = Number($(id).value); return $(id).value.trim() !== "" && Number.isFinite(v) ? v : dflt; };
  return {
    phone: $("handout-phone").value.trim(), emergency: $("handout-emergency").value.trim(),
    fever2: num("handout-fever2", 38), fever3: num("handout-fever3", 39),
  };
}

// The warnings and overrides of a plan, each once.
function planWarnings(r) {
  return [...new Set((r.overrides ?? []).concat(r.warnings).map(pageWarning))];
}

// What the plan was based on, in the patient's words.
function basisLine(r) {
  if (planFit) {
    return `This plan was worked out from your own cortisol measurements (${planFit.fit.n_measurements} blood tests on ${escapeHtml(regimenWords(planFit.body.regimen))}), with hpa, a research tool that fits a model of the body to them.`;
  }
  return `This plan was worked out with hpa, a research tool, from a model of the body (“${escapeHtml(r.patient)}”), not from measurements of you.`;
}

// `extra`: one more item (HTML) at the head of the list.
function sickDayHtml(r, usual, extra = "") {
  const c = clinicSettings();
  const times = (k) => usual.length ? ` (for example ${usual.map((s) => `${mg(k * s.dose_mg)} instead of ${mg(s.dose_mg)} at ${s.clock}`).join(", ")})` : "";
  const emergency = c.emergency ? `<strong>${escapeHtml(c.emergency)}</strong>` : "the local emergency number: ________";
  const phone = c.phone ? `<strong>${escapeHtml(c.phone)}</strong>` : "________";
  const primary = String(r.patient).startsWith("primary");
  return `<h2>When you are ill (sick-day rules)</h2>
<ul>
${extra}<li><strong>Fever of ${escapeHtml(fmt(c.fever2, 1))} °C or more, or ill enough to stay in bed:</strong> take <strong>double</strong> each dose${escapeHtml(times(2))} until you are well again (usually 2–3 days), then go back to your usual doses.</li>
<li><strong>Fever of ${escapeHtml(fmt(c.fever3, 1))} °C or more, or a severe illness:</strong> take <strong>three times</strong> each dose${escapeHtml(times(3))}, and call the clinic.</li>
<li><strong>Call the clinic</strong> (${phone}) if you have been ill for more than 24–48 hours, if you are not getting better on the extra doses, or before you change your doses for any other reason.</li>
<li><strong>Operations, dental work under anaesthesia, childbirth, strenuous exercise:</strong> you need extra hydrocortisone; ask the clinic for your plan beforehand and show your steroid emergency card.</li>
<li><strong>A missed dose:</strong> take it as soon as you remember, then carry on with the next dose at its usual time. Never stop your hydrocortisone suddenly.</li>
${primary ? "<li><strong>Fludrocortisone:</strong> if you take fludrocortisone, keep taking it as usual every day; it is not doubled on sick days.</li>\n" : ""}<li>Always carry your <strong>steroid emergency card</strong> and wear a <strong>medical-alert bracelet or necklace</strong>, and keep your emergency injection kit with you.</li>
</ul>
<div class="emergency"><p><strong>Emergency:</strong> if you are <strong>vomiting or have diarrhoea</strong>, cannot keep your tablets down, or feel very weak, faint or confused: inject your <strong>emergency hydrocortisone, 100 mg, into the muscle of the outer thigh</strong> at once, call ${emergency}, and go to hospital, <strong>even if you feel better after the injection</strong>. Say that you have adrenal insufficiency and show your card.</p></div>
<p class="small">Sick-day rules after Simpson et al. 2020 (Clin Med, “Guidance for the prevention and emergency management of adult patients with adrenal insufficiency”) and the Endocrine Society guideline (Bornstein et al. 2016); the fever thresholds are the clinic's.</p>`;
}

function handoutHtml(r) {
  const name = $("handout-name").value.trim();
  const prescriber = $("handout-prescriber").value.trim();
  const date = $("handout-date").value;
  const field = (label, v) => `<div>${label}: <span>${v ? escapeHtml(v) : "&nbsp;"}</span></div>`;
  const typical = typicalDay(r);
  const differing = [];
  for (let d = 1; d <= r.days; d++) if (dayKey(r, d) !== dayKey(r, typical)) differing.push(d);
  const usual = dayDoses(r, typical);
  let changes;
  const nowMg = currentDailyMg(lastBody?.current_regimen);
  const planMg = usual.reduce((a, x) => a + x.dose_mg, 0);
  const planKey = usual.filter((x) => x.dose_mg > 0).map((x) => `${x.clock}=${x.dose_mg}`).sort().join(",");
  const changed = Math.abs(nowMg - planMg) > 1e-9 || currentRegimenKey(lastBody?.current_regimen) !== planKey;
  const replaces = r.settings.start === "current_regimen" && nowMg !== null && nowMg > 0 && changed
    ? `<p>This plan replaces your present hydrocortisone (${escapeHtml(mg(nowMg))} a day) from the first day.</p>` : "";
  if (!differing.length) {
    changes = `${replaces}<p>Every day is the same, from the first day on.</p>`;
  } else {
    changes = differing.map((d) =>
      `<p><strong>${d === 1 ? "On the first day" : `On day ${d}`}</strong> take instead:</p>${doseTable(r, d)}`).join("");
    if (differing.includes(1) && r.settings.start === "current_regimen") {
      changes = `${replaces}<p>The first day is the change-over from your present tablets.</p>${changes}`;
    }
    const lastDiffering = Math.max(...differing);
    if (lastDiffering < r.days) changes += `<p>From day ${lastDiffering + 1} on, take the “every day” doses above.</p>`;
  }
  const form = chosenRow();
  if (form) {
    // The extra doses of a modified-release form or the pump are the clinic's to set: the rules
    // are given without doses spelled out, with a line to ask.
    const ask = `<li><strong>With ${form.formulation === "pump" ? "the pump" : escapeHtml(FORM_NAMES[form.formulation].replace(/ \(.*\)$/, ""))}:</strong> ask the clinic beforehand how you take the extra hydrocortisone on sick days.</li>\n`;
    const replacesForm = r.settings.start === "current_regimen" && nowMg !== null && nowMg > 0
      ? `<p>This plan replaces your present hydrocortisone tablets (${escapeHtml(mg(nowMg))} a day) from the first day.</p>` : "";
    return `<div class="handout">
<h1>Your hydrocortisone plan: ${escapeHtml(FORM_NAMES[form.formulation])}</h1>
<div class="who">${field("Name", name)}${field("Patient ID", $("patient-id").value.trim())}${field("Prescribed by", prescriber)}${field("Date", date)}${field("Clinic phone", clinicSettings().phone)}</div>
${formHandoutHtml(form)}
${replacesForm}
${sickDayHtml(r, [], ask)}
<p class="small basis">${basisLine(r)} It is not medical advice and is valid only when your doctor has checked it. If anything is unclear, ask your doctor.</p>
<p class="small">Prescriber's signature: ______________________</p>
</div>`;
  }
  const notes = planWarnings(r);
  const notesHtml = notes.length
    ? `<h2>Points your doctor checked for this plan</h2><ul class="notes">${notes.map((w) => `<li>${escapeHtml(w)}</li>`).join("")}</ul>` : "";
  return `<div class="handout">
<h1>Your hydrocortisone plan</h1>
<div class="who">${field("Name", name)}${field("Patient ID", $("patient-id").value.trim())}${field("Prescribed by", prescriber)}${field("Date", date)}${field("Clinic phone", clinicSettings().phone)}</div>
<h2>Every day</h2>
<p>Take your hydrocortisone tablets at these times, every day. Tablets can be halved along the score line.</p>
${doseTable(r, typical)}
<h2>The first day${r.days > 1 ? " and the days after" : ""}</h2>
${changes}
${sickDayHtml(r, usual)}
${notesHtml}
<p class="small basis">${basisLine(r)} It is not medical advice and is valid only when your doctor has checked it. If anything is unclear, ask your doctor.</p>
<p class="small">Prescriber's signature: ______________________</p>
</div>`;
}

function renderHandout(r) {
  $("handout").innerHTML = handoutHtml(r);
}

function printHandout() {
  if (!last || !$("stale").hidden) return;
  renderHandout(last);
  document.body.classList.add("print-handout");
  window.print();
}

function downloadHandout() {
  if (!last || !$("stale").hidden) return;
  const title = `Hydrocortisone plan${$("handout-name").value.trim() ? ` for ${$("handout-name").value.trim()}` : ""}`;
  const doc = `<!doctype html>\n<html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1">` +
    `<title>${escapeHtml(title)}</title><style>${HANDOUT_CSS}</style></head><body>${handoutHtml(last)}</body></html>\n`;
  download("hydrocortisone-plan.html", doc, "text/html");
}

// ---------- save and reload a patient ----------

const PATIENT_FORMAT = "hpa-patient";
const STORAGE_KEY = "hpa.lastPatient";

// Everything the plan depends on, in the API's units (µg/dL, mg, clock times).
function patientFile() {
  const goal = document.querySelector("input[name=goal]:checked").value;
  const level = Number($("goal-level").value);
  let measurements = [];
  try { measurements = parseMeasurements(); } catch (e) { throw new FieldError("measurements", e.message); }
  return {
    format: PATIENT_FORMAT, version: 1, saved: new Date().toISOString(),
    hpa_version: last?.hpa_version ?? null,
    patient_id: $("patient-id").value.trim(),
    patient: $("patient").value,
    params: changedParams(),
    dose_model: $("dose-model").value,
    current_regimen: $("current-regimen").value,
    custom_regimen: $("custom-regimen").value.trim(),
    start: $("start").value,
    measurements,
    goal: { kind: goal, level_ug_dl: goal === "constant" && Number.isFinite(level) && $("goal-level").value.trim() !== "" ? sig(fromUnit(level), 6) : null },
    limits: {
      controller: $("preset").value, dose_step_mg: Number($("dose-step").value),
      max_dose_mg: Number($("max-dose").value), daily_min_mg: Number($("daily-min").value), daily_max_mg: Number($("daily-max").value),
      min_doses_per_day: $("min-doses-box").hidden ? null : Number($("min-doses").value),
      dose_times: $("dose-times").value, days: Number($("days").value),
    },
    prescriber: $("handout-prescriber").value.trim(),
  };
}

function setSelect(id, value, what) {
  const sel = $(id);
  if (![...sel.options].some((o) => o.value === String(value))) throw new Error(`${what} “${value}” is not offered here`);
  sel.value = String(value);
}

// Put a saved patient into the form; throws with a message naming the bad entry.
function applyPatientFile(f) {
  if (!f || f.format !== PATIENT_FORMAT) throw new Error("not an hpa patient file (expected \"format\": \"hpa-patient\")");
  setSelect("patient", f.patient, "patient model");
  fillParams();
  for (const [name, v] of Object.entries(f.params ?? {})) {
    const input = paramInput(name);
    if (!input) throw new Error(`parameter “${name}” does not exist in the ${f.patient} model`);
    if (typeof v !== "number" || !Number.isFinite(v)) throw new Error(`parameter ${name}: expected a number`);
    input.value = String(v);
  }
  syncKeyFromParams();
  if (f.dose_model) setSelect("dose-model", f.dose_model, "dose model");
  setSelect("current-regimen", f.current_regimen ?? "hc20", "current regimen");
  $("custom-regimen").value = f.custom_regimen ?? "";
  setSelect("start", f.start ?? "current_regimen", "start of the plan");
  $("measurements").value = (f.measurements ?? []).map((m) =>
    `${m.day}, ${m.clock}, ${roundTo(toUnit(m.cortisol_ug_dl), unit.digits + 1)}`).join("\n");
  const kind = f.goal?.kind ?? "constant";
  const radio = document.querySelector(`input[name=goal][value="${kind}"]`);
  if (!radio) throw new Error(`goal “${kind}” is not offered here`);
  radio.checked = true;
  $("goal-level").value = f.goal?.level_ug_dl == null ? "" : String(roundTo(toUnit(f.goal.level_ug_dl), unit.digits + 1));
  const l = f.limits ?? {};
  if (l.controller) setSelect("preset", l.controller, "controller");
  if (l.dose_step_mg !== undefined) setSelect("dose-step", l.dose_step_mg, "dose step");
  if (l.controller) { const c = presets.controllers.find((x) => x.name === l.controller); $("min-doses-box").hidden = c?.min_doses_per_day == null; }
  for (const [id, v] of [["max-dose", l.max_dose_mg], ["daily-min", l.daily_min_mg], ["daily-max", l.daily_max_mg], ["min-doses", l.min_doses_per_day], ["dose-times", l.dose_times], ["days", l.days]]) {
    if (v !== undefined && v !== null) $(id).value = String(v);
  }
  if (f.patient_id !== undefined && typeof f.patient_id !== "string") throw new Error("patient_id: expected text");
  $("patient-id").value = f.patient_id ?? "";
  // A limit beyond the guideline is shown again, never ticked again for the physician.
  updateBeyond();
  $("beyond").checked = false;
  $("handout-prescriber").value = f.prescriber ?? "";
  clearFieldErrors();
  markStale();
}

function savePatientLocally() {
  try { localStorage.setItem(STORAGE_KEY, JSON.stringify(patientFile())); } catch (e) { /* storage may be off */ }
}

function savePatientFile() {
  let f;
  try { f = patientFile(); } catch (e) { showFieldError(e.field ?? "measurements", e.message); return; }
  try { localStorage.setItem(STORAGE_KEY, JSON.stringify(f)); } catch (e) { /* storage may be off */ }
  download(`hpa-patient-${f.saved.slice(0, 10)}.json`, JSON.stringify(f, null, 1) + "\n", "application/json");
  $("file-status").textContent = `Saved${f.patient_id ? ` for ${f.patient_id}` : ""}. The file holds the identifier, the model, its parameters, the current treatment, the measurements, the goal and the limits (no name).`;
}

async function loadPatientFile(file) {
  try {
    applyPatientFile(JSON.parse(await file.text()));
    $("file-status").textContent = `Opened ${file.name}. Press “Recommend doses” to plan.`;
  } catch (e) {
    $("file-status").textContent = `Cannot open ${file.name}: ${e.message}.`;
  }
}

function offerLastPatient() {
  let stored = null;
  try { stored = localStorage.getItem(STORAGE_KEY); } catch (e) { return; }
  if (!stored) return;
  const b = $("restore-patient");
  try {
    const f = JSON.parse(stored);
    b.textContent = `Restore the last patient (${f.patient_id ? `${f.patient_id}, ` : ""}${f.patient}, ${new Date(f.saved).toLocaleString()})`;
    b.hidden = false;
    b.onclick = () => {
      try { applyPatientFile(f); $("file-status").textContent = "Last patient restored. Press “Recommend doses” to plan."; } catch (e) { $("file-status").textContent = `Cannot restore: ${e.message}.`; }
    };
  } catch (e) { /* an unreadable entry is ignored */ }
}

async function init() {
  try {
    const resp = await fetch("/api/presets");
    presets = await resp.json();
  } catch (e) {
    setStatus(`Cannot reach the hpa server: ${e.message}`, true);
    return;
  }
  let stored = null;
  try { stored = localStorage.getItem("hpa.unit"); } catch (e) { /* storage may be off */ }
  setUnit(stored ?? "ug_dl", false);
  const sel = $("patient");
  for (const p of [...presets.presets].sort(presetOrder)) sel.append(el("option", { value: p.name, text: presetLabel(p) }));
  sel.value = (presets.presets.find((p) => p.name.endsWith("-hc")) ?? presets.presets.find((p) => p.name === "primary")).name;
  fillParams();
  // The server's default dose model of the preset (oral for the -hc presets, bolus otherwise).
  const fillDoseModel = () => { $("dose-model").value = currentPreset().default_dose_model; };
  fillDoseModel();
  sel.addEventListener("change", () => { fillParams(); fillDoseModel(); });
  $("reset-params").addEventListener("click", () => { fillParams(); markStale(); });
  $("half-life").addEventListener("input", () => {
    const h = Number($("half-life").value);
    if (paramInput("w3") && $("half-life").value.trim() !== "" && Number.isFinite(h) && h > 0) paramInput("w3").value = String(sig(Math.LN2 / (h * 60)));
  });
  $("rise").addEventListener("input", () => {
    const x = Number($("rise").value);
    if (paramInput("kappa") && $("rise").value.trim() !== "" && Number.isFinite(x) && x > 0) paramInput("kappa").value = String(sig(fromUnit(x) / 10));
  });
  $("other-params").addEventListener("input", (e) => {
    if (["w3", "kappa"].includes(e.target.dataset.param)) {
      const [h, r] = [$("half-life").value, $("rise").value];
      syncKeyFromParams();
      if (e.target.dataset.param === "w3") $("rise").value = r; else $("half-life").value = h;
    }
  });
  // The typed regimen is always at hand: typing it chooses "Other"; a named choice clears it.
  $("current-regimen").addEventListener("change", () => { if ($("current-regimen").value !== "custom") $("custom-regimen").value = ""; updateHighRegimen(); });
  $("custom-regimen").addEventListener("input", () => {
    if ($("custom-regimen").value.trim() !== "" && $("current-regimen").value !== "custom") $("current-regimen").value = "custom";
    updateHighRegimen();
  });
  $("days").max = String(presets.limits.max_days);
  $("days").value = String(presets.limits.default_days);
  $("max-dose").max = String(presets.limits.max_dose_mg);
  $("daily-max").max = String(presets.limits.daily_max_mg);
  const fillLimits = () => {
    const c = presets.controllers.find((x) => x.name === $("preset").value);
    if (!c) return;
    $("dose-step").value = String(c.dose_step_mg);
    $("max-dose").value = String(c.max_dose_mg);
    $("daily-max").value = String(c.daily_max_mg);
    $("dose-times").value = c.dose_times.join(",");
    $("daily-min").value = String(c.daily_min_mg);
    $("min-doses-box").hidden = c.min_doses_per_day === null;
    if (c.min_doses_per_day !== null) $("min-doses").value = String(c.min_doses_per_day);
    updateBeyond();
  };
  fillLimits();
  $("preset").addEventListener("change", fillLimits);
  // Any change of an input makes the shown results out of date.
  // (The identifier is read when printing: it does not change the plan.)
  const staleOn = (e) => { if (e.target.id !== "patient-id") markStale(); };
  $("form").addEventListener("input", staleOn);
  $("form").addEventListener("change", staleOn);
  $("form").addEventListener("submit", recommend);
  for (const id of ["daily-min", "daily-max", "min-doses"]) $(id).addEventListener("input", updateBeyond);
  const g = presets.guideline;
  $("limits-hint").textContent = `Guideline: ${g.daily_min_mg}–${g.daily_max_mg} mg a day in at least ${g.min_doses_per_day} doses. A plan never goes below the minimum or above the maximum per day.`;
  $("daily-min").max = String(presets.limits.daily_max_mg);
  $("fit").addEventListener("click", runFit);
  $("fit-cancel").addEventListener("click", () => fitAbort?.abort());
  $("fit-ack").addEventListener("change", () => { $("use-fit").disabled = !$("fit-ack").checked; });
  $("simulate-now").addEventListener("click", runNow);
  $("skip-link").addEventListener("click", (e) => { e.preventDefault(); $("recommend").scrollIntoView({ block: "center" }); $("recommend").focus(); });
  for (const input of document.querySelectorAll("[data-clinic]")) {
    try { const v = localStorage.getItem(`hpa.clinic.${input.dataset.clinic}`); if (v !== null) input.value = v; } catch (e) { /* storage may be off */ }
    input.addEventListener("input", () => {
      try { localStorage.setItem(`hpa.clinic.${input.dataset.clinic}`, input.value); } catch (e) { /* storage may be off */ }
      if (last) renderHandout(last);
    });
  }
  $("use-fit").addEventListener("click", () => runRecommend(true));
  // A fit is for the inputs it was made from: changing one of them removes it.
  const fitInputs = new Set(["patient", "dose-model", "current-regimen", "custom-regimen", "measurements", "fit-days"]);
  const clearFitOn = (e) => {
    const input = fitInputs.has(e.target.id) || e.target.dataset?.param || ["half-life", "rise", "confirm-high"].includes(e.target.id);
    if (!input) return;
    if (lastFit) { clearFit(); setStatus("The fit was removed: its inputs changed. Press “Fit” again.", false, "fit-status"); }
    if (lastNow) { clearNow(); setStatus("The simulation was removed: its inputs changed. Press “Simulate what they take now” again.", false, "now-status"); }
  };
  $("form").addEventListener("input", clearFitOn);
  $("form").addEventListener("change", clearFitOn);
  $("unit").addEventListener("change", () => setUnit($("unit").value, true));
  $("export-schedule").addEventListener("click", () => last && download("hpa-schedule.csv", scheduleCsv(last)));
  $("export-curves").addEventListener("click", () => last && download("hpa-curves.csv", curvesCsv(last)));
  $("print").addEventListener("click", printSheet);
  $("compare").addEventListener("click", runCompare);
  $("compare-formulations").addEventListener("click", runForms);
  for (const i of [1, 2, 3]) $(`candidate-${i}`).addEventListener("keydown", (e) => { if (e.key === "Enter") runCompare(); });
  $("print-handout").addEventListener("click", printHandout);
  $("download-handout").addEventListener("click", downloadHandout);
  window.addEventListener("afterprint", () => document.body.classList.remove("print-handout", "print-sheet"));
  $("handout-date").value = new Date().toISOString().slice(0, 10);
  $("save-patient").addEventListener("click", savePatientFile);
  $("load-patient").addEventListener("change", (e) => { if (e.target.files[0]) loadPatientFile(e.target.files[0]); e.target.value = ""; });
  offerLastPatient();
  window.addEventListener("resize", () => {
    for (const c of charts) c.setSize({ width: chartWidth(c.root.parentElement), height: 240 });
    if (fitChart) fitChart.setSize({ width: chartWidth(fitChart.root.parentElement), height: 240 });
    if (compareChart) compareChart.setSize({ width: chartWidth(compareChart.root.parentElement), height: 260 });
    if (formsChart) formsChart.setSize({ width: chartWidth(formsChart.root.parentElement), height: 260 });
  });
  document.body.dataset.ready = "1";
}

init();

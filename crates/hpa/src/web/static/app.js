// The page of `hpa serve`: builds the form from GET /api/presets, asks POST /api/recommend, and
// shows the schedule, the charts (uPlot, vendored) and the exports. No network beyond this server.
"use strict";

const $ = (id) => document.getElementById(id);
let presets = null;   // GET /api/presets
let last = null;      // last /api/recommend response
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

function setStatus(text, isError = false) {
  const s = $("status");
  s.textContent = text;
  s.classList.toggle("error", isError);
}

// ---------- form ----------

function rangeText(p) {
  return `${p.range}${p.unit && p.unit !== "-" ? ` (${p.unit})` : ""}`;
}

function fillParams() {
  const preset = presets.presets.find((p) => p.name === $("patient").value);
  $("patient-description").textContent = `${preset.description}; model: ${preset.model}.`;
  for (const [tbodyId, key] of [["key-params", true], ["other-params", false]]) {
    const tbody = $(tbodyId).querySelector("tbody");
    tbody.replaceChildren();
    for (const p of preset.parameters.filter((q) => q.key === key)) {
      const input = el("input", {
        type: "number", step: "any", value: String(p.value), "data-param": p.name,
        "data-default": String(p.value), title: p.description,
      });
      if (p.min !== null && !p.min_exclusive) input.min = String(p.min);
      if (p.max !== null) input.max = String(p.max);
      tbody.append(el("tr", {},
        el("td", { title: p.description }, el("code", { text: p.name }), el("br"), el("span", { class: "hint", text: p.description })),
        el("td", {}, input, el("br"), el("span", { class: "hint range", text: rangeText(p) }))));
    }
  }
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

function parseMeasurements() {
  const text = $("measurements").value.trim();
  if (!text) return [];
  return text.split(/\n+/).map((line, i) => {
    const parts = line.split(/[,;\t ]+/).filter(Boolean);
    if (parts.length !== 3) throw new Error(`measured cortisol, line ${i + 1}: expected "day, HH:MM, µg/dL"`);
    return { day: Number(parts[0]), clock: parts[1], cortisol_ug_dl: Number(parts[2]) };
  });
}

function requestBody() {
  const goal = document.querySelector("input[name=goal]:checked").value;
  const body = {
    patient: $("patient").value,
    reference: goal === "constant" ? Number($("goal-level").value) : goal,
    preset: $("preset").value,
    days: Number($("days").value),
    dose_step_mg: Number($("dose-step").value),
    max_dose_mg: Number($("max-dose").value),
    daily_max_mg: Number($("daily-max").value),
    dose_times: $("dose-times").value.split(",").map((s) => s.trim()).filter(Boolean),
    sample_min: 5,
  };
  const params = changedParams();
  if (Object.keys(params).length) body.params = params;
  const measurements = parseMeasurements();
  if (measurements.length) body.measurements = measurements;
  if ($("start-current").checked) body.start = "current_regimen";
  if (measurements.length || body.start) body.current_regimen = $("current-regimen").value;
  return body;
}

// ---------- results ----------

function renderWarnings(r) {
  const box = $("warnings");
  box.replaceChildren();
  if (!r.warnings.length) return;
  const ul = el("ul");
  for (const w of r.warnings) ul.append(el("li", { text: w }));
  box.append(el("div", { class: "warning" }, el("strong", { text: "Warnings" }), ul));
}

function renderSchedule(r) {
  const tbody = $("schedule").querySelector("tbody");
  tbody.replaceChildren();
  $("schedule-hint").textContent =
    `${r.days} days from 00:00 of day 1, doses at ${r.settings.dose_times.join(", ")}; ` +
    `step ${r.settings.dose_step_mg} mg, at most ${r.settings.max_dose_mg} mg per dose and ` +
    `${r.settings.daily_max_mg} mg per day. Tablets: hydrocortisone 5, 10 and 20 mg, scored.`;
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
  const rows = [{ label: "Recommended (MPC)", daily_total_mg: r.days_summary.map((d) => d.total_mg).reduce((a, b) => a + b, 0) / r.days, metrics: r.metrics }]
    .concat(r.comparison);
  for (const c of rows) {
    const m = c.metrics;
    tbody.append(el("tr", {},
      el("td", { text: c.label }),
      el("td", { class: "num", text: fmt(c.daily_total_mg, 1) }),
      el("td", { class: "num", text: fmt(m.rmse_ug_dl, 2) }),
      el("td", { class: "num", text: `${fmt(100 * m.time_in_range, 0)} %` }),
      el("td", { class: "num", text: `${fmt(m.min_cortisol_ug_dl)}–${fmt(m.max_cortisol_ug_dl)}` })));
  }
  const box = $("measured");
  box.replaceChildren();
  if (r.measurements) {
    const m = r.measurements;
    const t = el("table", { class: "schedule" },
      el("thead", {}, el("tr", {}, ...["Day", "Time", "Measured", "Predicted"].map((h) => el("th", { text: h })))));
    const b = el("tbody");
    for (const p of m.points) {
      b.append(el("tr", {}, el("td", { text: `Day ${p.day}` }), el("td", { text: p.clock }),
        el("td", { class: "num", text: `${fmt(p.measured_ug_dl)} µg/dL` }),
        el("td", { class: "num", text: `${fmt(p.predicted_ug_dl)} µg/dL` })));
    }
    t.append(b);
    box.append(el("h2", { text: "Measured cortisol" }),
      el("p", { text: `Compared with ${m.compared_with}: mean difference (measured − predicted) ` +
        `${fmt(m.mean_difference_ug_dl, 2)} µg/dL, RMS ${fmt(m.rmse_ug_dl, 2)} µg/dL.` }), t);
    const f = m.kappa_fit;
    if (f) {
      const use = el("button", { type: "button", id: "use-kappa", class: "no-print", text: `Use kappa = ${f.kappa} and recompute` });
      use.addEventListener("click", () => {
        const input = document.querySelector("input[data-param=kappa]");
        input.value = String(f.kappa);
        $("form").requestSubmit();
      });
      box.append(el("p", { id: "kappa-fit", text:
        `Best-fitting kappa (cortisol rise per mg): ${f.kappa} µg/dL per mg, RMS ${fmt(f.rmse_ug_dl, 2)} µg/dL ` +
        `(with the current kappa = ${f.current_kappa}: ${fmt(f.current_rmse_ug_dl, 2)} µg/dL). A suggestion only; it is not applied unless you choose it. ` }), use);
    }
  }
  const ul = $("assumptions");
  ul.replaceChildren();
  for (const a of r.assumptions) ul.append(el("li", { text: a }));
}

// ---------- charts ----------

const COLORS = { dose: "#1f5fbf", mpc: "#1f5fbf", goal: "#2a9d3a", hc20: "#d9822b", hc25: "#a63d40", measured: "#000" };

function dayClock(h) {
  const day = Math.floor(h / 24) + 1;
  return `d${day} ${clockOf(h * 60)}`;
}

function bandPlugin(lo, hi) {
  return {
    hooks: {
      drawClear: (u) => {
        const ctx = u.ctx;
        const y0 = u.valToPos(hi, "y", true);
        const y1 = u.valToPos(lo, "y", true);
        ctx.save();
        ctx.fillStyle = "rgba(42, 157, 58, 0.09)";
        ctx.fillRect(u.bbox.left, Math.max(u.bbox.top, y0), u.bbox.width,
          Math.min(u.bbox.top + u.bbox.height, y1) - Math.max(u.bbox.top, y0));
        ctx.restore();
      },
    },
  };
}

// Values of `curves[key]` resampled on `t` (all curves of one response share one time grid).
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

function makeChart(target, title, unit, key, range, r, withGoal) {
  const tr = r.trajectory;
  const th = tr.t_min.map((t) => t / 60);
  const data = [th, tr[key]];
  const series = [
    { label: "time", value: (u, v) => (v === null ? "–" : dayClock(v)) },
    { label: "Recommended", stroke: COLORS.mpc, width: 2, value: (u, v) => (v === null ? "–" : `${v.toFixed(2)} ${unit}`) },
  ];
  if (withGoal) {
    data.push(tr.reference);
    series.push({ label: "Goal", stroke: COLORS.goal, width: 1.5, dash: [6, 4], value: (u, v) => (v === null ? "–" : `${v.toFixed(2)} ${unit}`) });
  }
  for (const c of r.comparison) {
    data.push(seriesOn(tr.t_min, c.trajectory, key));
    series.push({ label: c.name === "hc20" ? "20 mg/day" : c.name === "hc25" ? "25 mg/day" : c.label, stroke: COLORS[c.name] ?? "#888", width: 1, value: (u, v) => (v === null ? "–" : `${v.toFixed(2)} ${unit}`) });
  }
  if (withGoal && r.measurements) {
    const pts = th.map(() => null);
    for (const p of r.measurements.points) {
      let best = 0;
      for (let i = 0; i < tr.t_min.length; i++) if (Math.abs(tr.t_min[i] - p.t_min) < Math.abs(tr.t_min[best] - p.t_min)) best = i;
      pts[best] = p.measured_ug_dl;
    }
    data.push(pts);
    series.push({ label: "Measured", stroke: COLORS.measured, width: 0, paths: () => null, points: { show: true, size: 8, fill: COLORS.measured }, value: (u, v) => (v === null ? "–" : `${v.toFixed(2)} ${unit}`) });
  }
  const axes = [
    { values: (u, vals) => vals.map((v) => (v % 24 === 0 ? `day ${v / 24 + 1}` : clockOf(v * 60))), incrs: [1, 2, 3, 6, 12, 24, 48, 72] },
    { label: unit, size: 56 },
  ];
  const scales = { x: { time: false } };
  if (withGoal) {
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
  const width = Math.max(320, target.clientWidth || 800);
  const opts = {
    title: `${title} (${unit})`,
    width,
    height: 240,
    cursor: { sync: { key: "hpa" }, drag: { x: true, y: false } },
    scales,
    axes,
    series,
    plugins: [bandPlugin(range[0], range[1])],
  };
  target.replaceChildren();
  return new uPlot(opts, data, target);
}

function renderCharts(r) {
  for (const c of charts) c.destroy();
  const nr = presets.normal_ranges;
  charts = [
    makeChart($("chart-cortisol"), "Cortisol", "µg/dL", "cortisol", nr.cortisol_ug_dl, r, true),
    makeChart($("chart-acth"), "ACTH", "pg/mL", "acth", nr.acth_pg_ml, r, false),
    makeChart($("chart-crh"), "CRH", "pg/mL", "crh", nr.crh_pg_ml, r, false),
  ];
  window.hpaCharts = charts; // for the end-to-end test
}

// ---------- exports ----------

function download(name, text) {
  const a = el("a", { href: URL.createObjectURL(new Blob([text], { type: "text/csv" })), download: name });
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
  let body;
  try {
    body = requestBody();
  } catch (e) {
    setStatus(e.message, true);
    return;
  }
  setStatus("Computing the recommendation…");
  $("recommend").disabled = true;
  const t0 = performance.now();
  try {
    const resp = await fetch("/api/recommend", {
      method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body),
    });
    const r = await resp.json();
    if (!resp.ok) {
      setStatus(`Error${r.field ? ` in ${r.field}` : ""}: ${r.error}`, true);
      return;
    }
    last = r;
    $("results").hidden = false;
    $("print-header").textContent =
      `Patient: ${r.patient}${Object.keys(body.params ?? {}).length ? " (edited parameters)" : ""}; goal: ${r.goal.description}; printed ${new Date().toLocaleString()}`;
    renderWarnings(r);
    renderSchedule(r);
    renderComparison(r);
    renderCharts(r);
    setStatus(`Done in ${((performance.now() - t0) / 1000).toFixed(1)} s.`);
  } catch (e) {
    setStatus(`Error: ${e.message}`, true);
  } finally {
    $("recommend").disabled = false;
  }
}

async function init() {
  try {
    const resp = await fetch("/api/presets");
    presets = await resp.json();
  } catch (e) {
    setStatus(`Cannot reach the hpa server: ${e.message}`, true);
    return;
  }
  const sel = $("patient");
  for (const p of presets.presets) sel.append(el("option", { value: p.name, text: `${p.name}: ${p.description}` }));
  sel.value = "primary";
  fillParams();
  sel.addEventListener("change", fillParams);
  $("reset-params").addEventListener("click", fillParams);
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
  };
  fillLimits();
  $("preset").addEventListener("change", fillLimits);
  $("form").addEventListener("submit", recommend);
  $("export-schedule").addEventListener("click", () => last && download("hpa-schedule.csv", scheduleCsv(last)));
  $("export-curves").addEventListener("click", () => last && download("hpa-curves.csv", curvesCsv(last)));
  $("print").addEventListener("click", () => window.print());
  window.addEventListener("resize", () => {
    for (const c of charts) c.setSize({ width: Math.max(320, c.root.parentElement.clientWidth), height: 240 });
  });
  document.body.dataset.ready = "1";
}

init();

"""One table of cases run through the three edges — the `hpa` command, the web API of `hpa serve`
and this package — and compared to the last digit each edge writes: the command's files in
Rust's shortest round-trip form, Python's values bit for bit, and the web API's numbers to the
precision it rounds them to (curves to 5 significant digits, replicated here exactly). Defaults
are part of the cases (no dose model given for an -hc preset, reference names, limits).

A second test keeps the option sets aligned: every flag of a command, every JSON field of its
endpoint and every keyword of its Python function must map onto one option of the table below
(or be listed as an edge's own, with the reason), so an option added to one edge and not the
others fails here.
"""

import csv
import inspect
import io
import json
import math
import re
import subprocess
import urllib.error
import urllib.request

import numpy as np
import pytest

import hpa
from conftest import ROOT, read_csv, read_json

DAY_CURVE = ROOT / "docs" / "examples" / "fit-day-curve.csv"
DOSES_TAKEN = ROOT / "docs" / "examples" / "doses-taken.csv"
MEASURED_DAY_CURVE = ROOT / "docs" / "examples" / "day-curve.csv"


def rows_of(path, value):
    with open(path) as f:
        return [(int(r["day"]), r["time"], float(r[value])) for r in csv.DictReader(f)]


FIT_CURVE = rows_of(DAY_CURVE, "cortisol_nmol_l")
TAKEN = rows_of(DOSES_TAKEN, "dose_mg")
MEASURED = rows_of(MEASURED_DAY_CURVE, "cortisol_nmol_l")
MEASURED_UG = [(d, t, round(v / 27.59, 3)) for d, t, v in MEASURED]
# A salivary day curve (nmol/L) of the same shape: about 6 % of the serum total.
SALIVA = [(d, t, round(0.06 * v, 2)) for d, t, v in FIT_CURVE]
FREE = [(d, t, round(0.06 * v, 2)) for d, t, v in MEASURED]

# ---------------------------------------------------------------- the options of each workflow
# canonical option: (flag of the command, JSON field of the endpoint, Python keyword); None where an
# edge does not take it. The edges' own options (files written, the page's extras) are listed
# apart with the reason.
CONTROLLER = {
    k: (f"--{k.replace('_', '-')}", k, k)
    for k in [
        "preset", "ts_min", "horizon", "control_horizon", "quantize", "dose_step_mg", "max_dose_mg",
        "daily_max_mg", "daily_min_mg", "dose_times", "dose_model", "w_y", "w_u",
        # the clinical preset's hard stops and settings
        "waking", "min_doses_per_day", "largest_first", "bedtime", "last_dose_before_bed_h",
        "max_daily_change_mg",
    ]
}
CONTROLLER["overrides"] = ("--override", "overrides", "overrides")
PATIENT = {
    "patient": ("--patient", "patient", "patient"),
    "params": ("--params", "params", "patient"),
    "kinetics": ("--kinetics", "kinetics", "patient"),
    "cbg_nmol_l": ("--cbg-nmol-l", "cbg_nmol_l", "patient"),
}


def same(*names):
    return {k: (f"--{k.replace('_', '-')}", k, k) for k in names}


WORKFLOWS = {
    "simulate": dict(
        cli="simulate", http="/api/simulate", py=hpa.simulate,
        options={**PATIENT, **same("regimen", "doses", "days", "dose_model", "initial", "sample_min", "method",
                                    "formulation", "rates")},
        own={
            "cli": {"--out": "the CSV file written", "--plot": "the figure file written"},
            "http": {"measurements": "the page draws typed values on the curve (hpa compare / hpa.compare compare them)"},
            "py": {"as_frame": "a pandas DataFrame instead of arrays"},
        },
    ),
    "plan": dict(
        cli="mpc", http="/api/recommend", py=hpa.mpc,
        options={
            **PATIENT, **CONTROLLER,
            **same("reference", "days", "measure_times", "noise_sd", "seed", "posterior"),
            "start_regimen": ("--start-regimen", "current_regimen", "start_regimen"),
            "max_low_risk": ("--max-low-risk", "max_low_risk", "max_low_risk"),
        },
        own={
            "cli": {"--out": "the folder written", "--plot": "the figure file written",
                    "--formulation": "one formulation's daily plan: the command line only so far",
                    **{f: "the pump loop on a sensor, with --formulation pump: the command line only so far"
                       for f in ["--sensor", "--sensor-min", "--sensor-lag-min", "--sensor-noise-cv",
                                 "--sensor-dropout", "--sensor-outage", "--max-rate-mg-per-h", "--window-h",
                                 "--window-max-mg", "--stale-min", "--rates"]}},
            "http": {
                "start": "the page's switch between untreated and current_regimen (one field: start_regimen elsewhere)",
                "measurements": "compared with the current regimen on the page (compare elsewhere)",
                "compare": "the page's comparison with 20 and 25 mg/day (the compare workflow)",
                "sample_min": "the curves' sampling sent to the page",
                "acknowledge_implausible_fit": "the page's tick box for a fit outside the published range (typed patients only)",
                "confirm_high_regimen": "the page's tick box for a current regimen above 40 mg/day (typed patients only)",
            },
            "py": {"as_frame": "pandas DataFrames instead of arrays"},
        },
    ),
    "next": dict(
        cli="next", http="/api/next", py=hpa.next,
        options={**PATIENT, **CONTROLLER, **same("reference", "doses", "measurements", "now", "days")},
        own={
            "cli": {"--out": "the CSV file written"},
            "http": {},
            "py": {"unit": "the unit of measurement rows (a file's header, a JSON field name elsewhere)",
                   "as_frame": "a pandas DataFrame instead of arrays"},
        },
    ),
    "fit": dict(
        cli="fit", http="/api/fit", py=hpa.fit,
        options={
            **PATIENT,
            **same("regimen", "doses", "days", "measurements", "dose_model", "fit", "assay_cv", "prior", "initial", "seed"),
        },
        own={
            "cli": {"--out": "the folder written"},
            "http": {"confirm_high_regimen": "the page's tick box for a regimen above 40 mg/day (typed patients only)"},
            "py": {"unit": "the unit of measurement rows (a file's header, a JSON field name elsewhere)",
                   "curves": "the figure's curves and band on request (the command and the page always draw them)"},
        },
    ),
    "compare": dict(
        cli="compare", http="/api/compare", py=hpa.compare,
        options={
            **PATIENT,
            **same("days", "dose_model", "start_regimen", "reference", "measurements"),
            "regimens": ("--regimen", "regimens", "regimens"),
            "formulations": ("--formulations", "formulations", "formulations"),
        },
        own={
            "cli": {"--out": "the JSON (or with --formulations the CSV) file written",
                    "--plot": "the formulations' figure file written"},
            "http": {"sample_min": "the curves' sampling sent to the page (with formulations: each row's curves, "
                             "sent only when it is given)"},
            "py": {"unit": "the unit of measurement rows", "as_frame": "DataFrames instead of arrays"},
        },
    ),
    "trial": dict(
        cli="trial", http=None, py=hpa.trial,
        options={
            **same("population", "patients", "seed", "days", "reference", "dose_model", "kinetics", "max_dose_mg",
                   "daily_max_mg", "dose_step_mg", "dose_times", "sample_clock", "threads", "shard",
                   "baseline", "information", "measure", "start_regimen", "day_curve", "assay_cv",
                   "assay_loq_nmol_l", "max_low_risk"),
            "policies": ("--policy", None, "policies"),
        },
        own={
            "cli": {"--out": "the folder written"},
            "http": {},
            "py": {"as_frame": "DataFrames instead of arrays"},
        },
    ),
}
# The web has no trial endpoint: a trial runs minutes to hours, sharded on a cluster; its options
# are compared between the command and Python.
for k, (c, _, p) in WORKFLOWS["trial"]["options"].items():
    WORKFLOWS["trial"]["options"][k] = (c, None, p)


def cli_flags(hpa_bin, command):
    text = subprocess.run([str(hpa_bin), command, "--help"], capture_output=True, text=True, check=True).stdout
    return set(re.findall(r"(--[a-z][a-z-]*)", text)) - {"--help", "--version", "--time-limit"}


def http_fields(server, path):
    status, v = server.post(path, {"zz_not_a_field": 1})
    assert status == 400, v
    return set(re.findall(r"`([a-z_]+)`", v["error"].split("expected one of", 1)[1]))


def py_keywords(f):
    return set(inspect.signature(f).parameters)


@pytest.mark.parametrize("workflow", list(WORKFLOWS))
def test_every_option_of_every_edge_is_in_the_table(hpa_bin, server, workflow):
    w = WORKFLOWS[workflow]
    opts = w["options"]
    want_cli = {c for c, _, _ in opts.values() if c} | set(w["own"]["cli"])
    assert cli_flags(hpa_bin, w["cli"]) == want_cli
    if w["http"]:
        want_http = {j for _, j, _ in opts.values() if j} | set(w["own"]["http"])
        assert http_fields(server, w["http"]) == want_http
    want_py = {p for _, _, p in opts.values() if p} | set(w["own"]["py"])
    assert py_keywords(w["py"]) == want_py


# ------------------------------------------------------------------------------ the web server
class Server:
    def __init__(self, hpa_bin):
        self.proc = subprocess.Popen(
            [str(hpa_bin), "serve", "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        line = self.proc.stdout.readline()
        self.url = re.search(r"(http://\S+?)/?\s", line).group(1)

    def post(self, path, body):
        req = urllib.request.Request(
            self.url + path, data=json.dumps(body).encode(), headers={"Content-Type": "application/json"}
        )
        try:
            with urllib.request.urlopen(req, timeout=120) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read())

    def ok(self, path, body):
        status, v = self.post(path, body)
        assert status == 200, v
        return v

    def stop(self):
        self.proc.terminate()
        self.proc.wait(timeout=10)


@pytest.fixture(scope="module")
def server(hpa_bin):
    s = Server(hpa_bin)
    yield s
    s.stop()


# ----------------------------------------------------------------- the web API's number formats
def rust_round(x):
    """Rust's f64::round: half away from zero."""
    t = math.trunc(x)
    return t + math.copysign(1.0, x) if abs(x - t) >= 0.5 else t


def round_sig(x, digits):
    """hpa::app::numbers::round_sig, operation for operation (10^n exact, 10^-n as 1 / 10^n)."""
    if x == 0.0 or not math.isfinite(x):
        return x
    n = digits - 1 - math.floor(math.log10(abs(x)))
    scale = 10.0**n if n >= 0 else 1.0 / 10.0 ** (-n)
    return rust_round(x * scale) / scale


def rounded(values, digits=5):
    return [round_sig(float(v), digits) for v in values]


# ------------------------------------------------------------------------------ the translators
def write_rows(path, header, rows):
    path.write_text(header + "\n" + "".join(f"{d},{t},{v!r}\n" for d, t, v in rows))
    return path


# What a posterior carries: the fit's patient, dose model and parameters (checked against the
# planned patient), its estimates and correlations.
POSTERIOR_KEYS = ("patient", "dose_model", "params", "parameters", "correlation")


def cli_args(opts, tmp):
    """Canonical options as the command's flags (lists and tables written to files)."""
    argv = []
    for k, v in opts.items():
        if k in ("unit", "patient"):
            continue
        if k == "params":
            f = tmp / "params.toml"
            f.write_text("".join(f"{n} = {x!r}\n" for n, x in v.items()))
            argv += ["--params", f]
        elif k == "doses":
            argv += ["--doses", write_rows(tmp / "doses.csv", "day,time,dose_mg", v)]
        elif k == "rates":
            f = tmp / "rates.csv"
            f.write_text("start,end,mg_per_h\n" + "".join(f"{a},{b},{x!r}\n" for a, b, x in v))
            argv += ["--rates", f]
        elif k == "measurements":
            header = "day,time,cortisol_" + opts["unit"]
            argv += ["--measurements", write_rows(tmp / "measured.csv", header, v)]
        elif k == "reference" and isinstance(v, list):
            f = tmp / "reference.csv"
            f.write_text("t_min,cortisol\n" + "".join(f"{t!r},{c!r}\n" for t, c in v))
            argv += ["--reference", f]
        elif k == "posterior":
            f = tmp / "fit.json"
            f.write_text(json.dumps({k: v[k] for k in POSTERIOR_KEYS}))
            argv += ["--posterior", f]
        elif k == "prior":
            f = tmp / "prior.toml"
            f.write_text("".join(f"[{n}]\n" + "".join(f"{a} = {x!r}\n" for a, x in p.items()) for n, p in v.items()))
            argv += ["--prior", f]
        elif k == "regimens":
            for r in v:
                argv += ["--regimen", r]
        elif k == "policies":
            for p in v:
                argv += ["--policy", p]
        elif k == "shard":
            argv += ["--shard", f"{v[0]}/{v[1]}"]
        elif k == "overrides":
            argv += ["--override", ",".join(v)]
        elif k == "largest_first":
            argv += ["--largest-first", "on" if v else "off"]
        elif isinstance(v, list):
            argv += [f"--{k.replace('_', '-')}", ",".join(map(str, v))]
        else:
            argv += [f"--{k.replace('_', '-')}", v]
    return [str(a) for a in argv]


def http_body(workflow, opts):
    """Canonical options as the endpoint's JSON."""
    body = {}
    for k, v in opts.items():
        if k == "unit":
            continue
        if k == "doses":
            body[k] = [{"day": d, "clock": t, "dose_mg": x} for d, t, x in v]
        elif k == "rates":
            body[k] = [{"start": a, "end": b, "mg_per_h": x} for a, b, x in v]
        elif k == "measurements":
            body[k] = [{"day": d, "clock": t, "cortisol_" + opts["unit"]: x} for d, t, x in v]
        elif k == "posterior":
            body[k] = {k2: v[k2] for k2 in POSTERIOR_KEYS}
        elif k == "start_regimen" and workflow == "plan":
            body["current_regimen"], body["start"] = v, "current_regimen"
        else:
            body[k] = v
    if workflow == "plan":
        body["compare"] = False
    return body


def py_call(workflow, opts):
    opts = dict(opts)
    f = WORKFLOWS[workflow]["py"]
    if workflow == "trial":
        return f(opts.pop("population"), **opts)
    patient = hpa.Patient(opts.pop("patient"), kinetics=opts.pop("kinetics", None),
                          cbg_nmol_l=opts.pop("cbg_nmol_l", None), **opts.pop("params", {}))
    if workflow in ("plan", "next"):
        return f(patient, opts.pop("reference"), **opts)
    if workflow == "fit":
        return f(patient, opts.pop("measurements"), **opts)
    if workflow == "compare":
        return f(patient, opts.pop("regimens", None), **opts)
    return f(patient, **opts)


def run_cli(hpa_bin, argv, ok_codes=(0,)):
    p = subprocess.run([str(hpa_bin), *argv], capture_output=True, text=True)
    assert p.returncode in ok_codes, p.stderr
    return p


# ----------------------------------------------------------------------------------- the cases
CASES = [
    # simulate
    ("simulate", dict(patient="primary", regimen="hc20")),  # the defaults: 6 days, 1-min samples, bolus
    ("simulate", dict(patient="primary-hc", regimen="hc20", days=2)),  # default dose model: oral
    ("simulate", dict(patient="secondary-hc", regimen="08:00=10,16:00=5", dose_model="bolus", days=3, sample_min=5)),
    ("simulate", dict(patient="normal", days=2, method="dop853", initial=[10.0, 20.0, 5.0])),
    ("simulate", dict(patient="primary", params={"k2": 2e-5, "delta": 90.0}, doses=[(1, "07:30", 10.0), (2, "12:00", 5.0)], days=2)),
    ("simulate", dict(patient="secondary", regimen="hc25", dose_model="oral", days=1, method="kvaerno745", sample_min=15)),
    ("simulate", dict(patient="primary-hc", doses=[(1, "06:30", 7.5), (1, "19:00", 2.5)], days=1, initial="equilibrium")),
    ("simulate", dict(patient="primary", regimen="hc20", days=14, sample_min=60)),
    # binding kinetics (the -hc presets' default) with a measured CBG; linear on request
    ("simulate", dict(patient="primary-hc", kinetics="binding", cbg_nmol_l=600, regimen="hc20", days=2, sample_min=5)),
    ("simulate", dict(patient="secondary-hc", kinetics="linear", regimen="hc20", days=2, sample_min=10)),
    # the formulations: the modified-release forms and the pump's program (its doses as boluses)
    ("simulate", dict(patient="primary-hc", regimen="07:00=20,12:00=5", formulation="plenadren", days=2, sample_min=5)),
    ("simulate", dict(patient="secondary-hc", regimen="07:00=10,23:00=10", formulation="efmody", days=2)),
    ("simulate", dict(patient="primary-hc", regimen="07:00=2", formulation="pump",
                      rates=[("00:00", "08:00", 1.2), ("19:00", "24:00", 0.4)], days=2)),
    # plan
    ("plan", dict(patient="primary", reference=10, preset="paper", days=3)),
    ("plan", dict(patient="primary-hc", reference="healthy", days=2)),  # default dose model: oral
    ("plan", dict(patient="secondary", reference="sin", days=2, measure_times=["07:00", "13:00", "19:00"], noise_sd=0.5, seed=7)),
    ("plan", dict(patient="primary-hc", reference=8, preset="recommended", days=2, dose_model="oral", dose_step_mg=2.5, max_dose_mg=10, quantize="round")),
    ("plan", dict(patient="primary", reference=10, preset="recommended", days=2, daily_min_mg=20, daily_max_mg=25, dose_times=["08:00", "20:00"])),
    ("plan", dict(patient="secondary-hc", reference=[[0.0, 5.0], [480.0, 15.0], [960.0, 8.0]], days=2)),
    ("plan", dict(patient="primary-hc", reference=10, start_regimen="hc20", days=2)),
    ("plan", dict(patient="primary", reference=10, preset="recommended", days=2, horizon=20, control_horizon=4, w_y=2.0, w_u=0.01, ts_min=30)),
    ("plan", dict(patient="primary", reference=15, days=2)),  # not reachable: said in the notes
    ("plan", dict(patient="primary-hc", kinetics="binding", cbg_nmol_l=700, reference=10, days=2)),
    ("plan", dict(patient="primary", params="FIT", reference=5, days=3, start_regimen="hc20", posterior="FIT",
                  max_low_risk=0.2)),
    # the clinical preset (the default) with every one of its settings
    ("plan", dict(patient="primary-hc", reference="healthy", days=2, start_regimen="07:30=10,12:00=5,17:00=5",
                  dose_times=["07:30", "12:00", "17:00"], waking="08:30-21:00", min_doses_per_day=3, largest_first=True,
                  bedtime="22:30", last_dose_before_bed_h=5, max_daily_change_mg=2.5, overrides=["daily-max"],
                  daily_max_mg=27.5)),
    # next
    ("next", dict(patient="primary", reference=10, doses=TAKEN, measurements=MEASURED, unit="nmol_l", days=2)),
    ("next", dict(patient="primary-hc", reference=10, measurements=MEASURED_UG, unit="ug_dl", now="3,22:00")),
    ("next", dict(patient="primary-hc", kinetics="binding", cbg_nmol_l=900, reference=10, measurements=FREE, unit="free_nmol_l",
                  now="3,22:00")),
    ("next", dict(patient="secondary", reference="sin", doses=TAKEN, days=3, preset="paper")),
    ("next", dict(patient="primary", params={"kappa": 1.5}, reference=10, now="2,08:00", daily_max_mg=25)),
    ("next", dict(patient="primary-hc", reference=10, preset="recommended", doses=TAKEN, days=2, ts_min=30, horizon=40, control_horizon=4,
                  quantize="round", dose_step_mg=2.5, max_dose_mg=10, daily_min_mg=15, dose_times=["07:00", "12:00", "17:00"],
                  dose_model="bolus", w_y=1.0, w_u=0.001)),
    ("next", dict(patient="primary-hc", reference="healthy", doses=TAKEN, days=2, dose_times=["07:30", "12:00", "17:00"],
                  bedtime="23:30", overrides=["max-daily-change"], max_daily_change_mg=7.5)),
    ("next", dict(patient="secondary-hc", reference="healthy", measurements=MEASURED, unit="nmol_l", days=2,
                  waking="08:00-20:30", min_doses_per_day=3, largest_first=True, last_dose_before_bed_h=4.5)),
    # fit
    ("fit", dict(patient="primary", regimen="hc20", days=7, measurements=FIT_CURVE, unit="nmol_l")),
    ("fit", dict(patient="primary-hc", regimen="hc20", days=7, measurements=FIT_CURVE, unit="nmol_l")),  # binding, oral: cl_free, v_free, ka
    ("fit", dict(patient="primary-hc", regimen="hc20", days=7, measurements=SALIVA, unit="saliva_nmol_l", cbg_nmol_l=700)),
    ("fit", dict(patient="primary-hc", kinetics="linear", regimen="hc20", days=7, measurements=FIT_CURVE, unit="nmol_l")),  # w3, kappa, ka
    ("fit", dict(patient="primary", params={"kappa": 2.5}, regimen="hc20", days=7, measurements=FIT_CURVE, unit="nmol_l",
                 fit=["w3", "kappa"], assay_cv=0.15, prior={"w3": {"cv": 1.0}})),
    ("fit", dict(patient="secondary", regimen="08:00=10,13:00=5,18:00=5", doses=[(3, "22:00", 2.5)], days=3,
                 measurements=[(3, "07:30", 2.0), (3, "09:00", 12.5), (3, "12:00", 6.0), (3, "15:00", 7.5), (3, "20:00", 5.0)],
                 unit="ug_dl", seed=3, dose_model="bolus", initial="equilibrium")),
    # compare
    ("compare", dict(patient="primary-hc", regimens=["hc20", "hc25", "07:00=10,12:00=5,17:00=5"])),
    ("compare", dict(patient="primary", params={"w3": 0.002}, regimens=["hc20"], start_regimen="hc25", reference="healthy",
                     days=3)),
    ("compare", dict(patient="secondary-hc", regimens=["hc20", "08:00=15,16:00=5"], measurements=MEASURED, unit="nmol_l",
                     dose_model="bolus", days=3)),
    ("compare", dict(patient="normal", regimens=["none", "hc20"], reference="sin", days=2)),
    ("compare", dict(patient="primary-hc", kinetics="binding", cbg_nmol_l=650, regimens=["hc20", "hc25"],
                     measurements=FREE, unit="free_nmol_l", days=3)),
    ("compare", dict(patient="secondary-hc", kinetics="linear", regimens=["hc20"], days=2)),
    ("compare", dict(patient="primary-hc", formulations=["ir", "plenadren", "efmody", "pump"])),
    ("compare", dict(patient="secondary-hc", kinetics="linear", params={"w3": 0.002}, formulations=["efmody", "ir"],
                     reference=10)),
    # trial (the command and Python)
    ("trial", dict(population="primary", patients=4, seed=3, policies=["hc20", "recommended"], baseline="recommended",
                   days=2)),
    ("trial", dict(population="primary-hc", patients=3, seed=1, policies=["hc25", "regimen:08:00=10,14:00=5,20:00=5"],
                   days=2, sample_clock=["08:00", "20:00"])),
    ("trial", dict(population="primary-hc", kinetics="linear", patients=3, seed=2, policies=["hc20"], days=2)),
    ("trial", dict(population="primary-hc", patients=3, seed=4, policies=["hc20", "clinical"], days=2,
                   reference="healthy")),
    ("trial", dict(population="secondary", patients=3, seed=2, policies=["paper"], days=2, reference="healthy",
                   dose_step_mg=2.5, max_dose_mg=10, daily_max_mg=25, dose_times=["07:00", "12:00", "17:00"],
                   dose_model="bolus")),
    ("trial", dict(population="primary-hc", patients=3, seed=5, policies=["hc20", "recommended"], days=2,
                   information="fitted", measure="hourly", start_regimen="hc25",
                   day_curve=["08:00", "10:00", "14:00", "20:00"], assay_cv=0.15, assay_loq_nmol_l=20)),
    ("trial", dict(population="primary-hc", patients=2, seed=8, policies=["hc20", "clinical"], days=2,
                   max_low_risk=0.2)),
    ("trial", dict(population="primary", patients=2, seed=6, policies=["paper"], days=2, information="population")),
    ("trial", dict(population="primary", patients=2, seed=6, policies=["paper"], days=2, information="oracle")),
]


def test_the_table_holds_at_least_30_cases_through_all_three_edges():
    three = [c for c in CASES if WORKFLOWS[c[0]]["http"]]
    assert len(three) >= 30 and len(CASES) >= 34
    # Every option of every workflow is exercised by some case (the trial's shards and threads by
    # test_fit_trial.py: the files are the same for any thread count, shards join to the whole).
    for workflow, w in WORKFLOWS.items():
        used = {k for wf, o in CASES if wf == workflow for k in o}
        missing = set(w["options"]) - used - {"shard", "threads"}
        assert not missing, (workflow, missing)


@pytest.fixture(scope="module")
def fit_posterior():
    """The fit behind the posterior case: the docs' day curve on hc20."""
    r = hpa.fit(hpa.Patient("primary"), FIT_CURVE, unit="nmol_l", regimen="hc20", days=7)
    return r["params"], {**{k: r[k] for k in POSTERIOR_KEYS if k != "patient"}, "patient": "primary"}


@pytest.mark.parametrize("workflow,opts", CASES, ids=[f"{i:02d}-{c[0]}" for i, c in enumerate(CASES)])
def test_every_edge_gives_the_same_result(hpa_bin, server, tmp_path, fit_posterior, workflow, opts):
    if opts.get("posterior") == "FIT":
        params, posterior = fit_posterior
        opts = dict(opts, params=params, posterior=posterior)
    check = CHECKS[workflow]
    check(hpa_bin, server, tmp_path, opts)


# ------------------------------------------------------------------------------ the comparisons
def check_simulate(hpa_bin, server, tmp, opts):
    cli = read_csv(run_cli(hpa_bin, ["simulate", "--patient", opts["patient"], *cli_args(opts, tmp)]).stdout)
    py = py_call("simulate", opts)
    binding = hpa.Patient(opts["patient"], kinetics=opts.get("kinetics")).kinetics == "binding"
    free = ["cortisol_free"] if binding else []
    assert ("cortisol_free" in cli) == binding and ("cortisol_free" in py) == binding
    for c in ["t_min", "crh", "acth", "cortisol", *free, "circadian", "dose_mg"]:
        assert np.array_equal(py[c], cli[c]), c
    web = server.ok("/api/simulate", http_body("simulate", opts))
    tr = web["trajectory"]
    assert tr["t_min"] == list(cli["t_min"])
    assert ("cortisol_free" in tr) == binding
    for c in ["crh", "acth", "cortisol", *free]:
        assert tr[c] == rounded(cli[c]), c
    assert tr["dose_mg"] == rounded(cli["dose_mg"], 6)
    expected = opts.get("dose_model") or hpa.Patient(opts["patient"]).default_dose_model
    assert web["dose_model"] == expected


def plan_files(hpa_bin, tmp, opts):
    out = tmp / "plan"
    run_cli(hpa_bin, ["mpc", "--patient", opts["patient"], *cli_args(opts, tmp), "--out", out])
    return read_json(out / "summary.json"), read_csv(out / "doses.csv"), read_csv(out / "trajectory.csv"), out


def check_plan(hpa_bin, server, tmp, opts):
    summary, doses, traj, out = plan_files(hpa_bin, tmp, opts)
    py = py_call("plan", opts)
    s = dict(py["summary"])
    for x in (s, summary):
        x["solver"] = {k: v for k, v in x["solver"].items() if k != "solve_time_s"}
    if "params" in opts:  # the CLI read a file; Python was given values
        s["params_file"] = summary["params_file"]
    if isinstance(opts["reference"], list):  # the CLI names its file
        s["reference"] = summary["reference"]
    assert s == summary
    assert list(py["doses"]["dose_mg"]) == list(doses["dose_mg"])
    for c in ["t_min", "crh", "acth", "cortisol", "reference"]:
        assert np.array_equal(py["trajectory"][c], traj[c]), c
    expected = opts.get("dose_model") or hpa.Patient(opts["patient"]).default_dose_model
    assert summary["dose_model"] == expected
    web = server.ok("/api/recommend", http_body("plan", opts))
    assert [d["dose_mg"] for d in web["schedule"]] == list(doses["dose_mg"])
    assert [d["total_mg"] for d in web["days_summary"]] == summary["daily_totals_mg"]
    for k in ["rmse_ug_dl", "mean_cortisol_ug_dl", "min_cortisol_ug_dl", "max_cortisol_ug_dl", "time_in_range"]:
        assert web["metrics"][k] == round_sig(summary[k], 5), k
    assert (web["feasible"], web["notes"], web["parameters"]) == (summary["feasible"], summary["notes"], summary["parameters"])
    config = {k: summary["config"][k] for k in web["settings"] if k in summary["config"]}
    assert config == {k: web["settings"][k] for k in config}
    assert (web["settings"]["assay_noise_sd_ug_dl"], web["settings"]["noise_seed"]) == (
        summary["assay_noise"]["sd_ug_dl"], summary["assay_noise"]["seed"])
    assert web["trajectory"]["cortisol"] == rounded(traj["cortisol"])
    # The clinical measures and the overrides, the same record in every edge.
    assert (web["clinical"], web["overrides"]) == (summary["clinical"], summary["overrides"])
    if "posterior" in opts:
        band = read_csv(out / "band.csv")
        assert {k: v for k, v in web["posterior"].items() if k != "band"} == summary["posterior"]
        assert web["posterior"]["band"]["p05_ug_dl"] == rounded(band["cortisol_p05"])
        assert np.array_equal(py["band"]["cortisol_p95"], band["cortisol_p95"])


def check_next(hpa_bin, server, tmp, opts):
    p = run_cli(hpa_bin, ["next", "--patient", opts["patient"], *cli_args(opts, tmp)])
    cli = read_csv(p.stdout)
    notes = [line.removeprefix("hpa: note: ") for line in p.stderr.splitlines() if line.startswith("hpa: note: ")]
    py = py_call("next", opts)
    assert list(py["doses"]["dose_mg"]) == list(cli["dose_mg"])
    assert py["doses"]["clock"] == cli["clock"] and list(py["doses"]["day"]) == list(cli["day"])
    assert [e["message"] for e in py["events"]] == notes
    web = server.ok("/api/next", http_body("next", opts))
    assert [d["dose_mg"] for d in web["doses"]] == list(cli["dose_mg"])
    assert [d["clock"] for d in web["doses"]] == cli["clock"]
    assert web["notes"] == notes and web["now"]["t_min"] == py["now_t_min"]


FIT_KEYS = ["kinetics", "cbg_nmol_l", "parameters", "half_life_min", "correlation", "objective", "rmse_ug_dl", "n_measurements",
            "converged", "warnings", "residuals"]


def check_fit(hpa_bin, server, tmp, opts):
    out = tmp / "fitted"
    run_cli(hpa_bin, ["fit", "--patient", opts["patient"], *cli_args(opts, tmp), "--out", out], ok_codes=(0, 3))
    cli = read_json(out / "fit.json")
    toml = {}
    for line in (out / "patient.toml").read_text().splitlines():
        if line and not line.startswith("#"):
            name, value = line.split("#")[0].split("=")
            toml[name.strip()] = float(value)
    py = py_call("fit", opts)
    web = server.ok("/api/fit", http_body("fit", opts))
    for k in FIT_KEYS:
        assert py[k] == cli[k], k
        assert web[k] == cli[k], k
    assert py["params"] == toml == web["params"]
    assert py["dose_model"] == web["dose_model"]
    expected = opts.get("dose_model") or hpa.Patient(opts["patient"]).default_dose_model
    assert py["dose_model"] == expected and f"({expected})" in (out / "patient.toml").read_text()


# The columns of `hpa compare --formulations`'s table and the decimals it writes them with.
FORMULATION_COLUMNS = {"waking_time_below_3": 4, "time_below_zone": 4, "time_above_zone": 4,
                       "min_waking_cortisol_ug_dl": 3, "cortisol_0700_ug_dl": 3, "cost": 5}


def check_formulations(hpa_bin, server, tmp, opts):
    text = run_cli(hpa_bin, ["compare", "--patient", opts["patient"], *cli_args(opts, tmp)]).stdout
    cli = list(csv.DictReader(io.StringIO(text)))
    py = py_call("compare", opts)
    web = server.ok("/api/compare", http_body("compare", opts))
    assert web == py
    assert [r["formulation"] for r in py["rows"]] == [r["formulation"] for r in cli] == opts["formulations"]
    for p, c in zip(py["rows"], cli):
        assert p["plan"] == c["plan"] and p["daily_mg"] == float(c["daily_mg"])
        assert p["intakes_per_day"] == int(c["intakes_per_day"])
        assert str(p["below_3_at_0700"]).lower() == c["below_3_at_0700"]
        for k, d in FORMULATION_COLUMNS.items():
            assert f"{p[k]:.{d}f}" == c[k], k


def check_compare(hpa_bin, server, tmp, opts):
    if "formulations" in opts:
        return check_formulations(hpa_bin, server, tmp, opts)
    cli = json.loads(run_cli(hpa_bin, ["compare", "--patient", opts["patient"], *cli_args(opts, tmp)]).stdout)
    py = py_call("compare", opts)
    web = server.ok("/api/compare", http_body("compare", opts))
    for c in py["candidates"] + web["candidates"]:
        c.pop("trajectory")
    assert py == cli
    assert web == cli


def check_trial(hpa_bin, server, tmp, opts):
    out = tmp / "trial"
    run_cli(hpa_bin, ["trial", *cli_args(opts, tmp), "--out", out])
    py = py_call("trial", opts)
    for table, name in [("patients", "patients.csv"), ("doses", "doses.csv")] + (
        [("samples", "samples.csv")] if "sample_clock" in opts else []
    ):
        with open(out / name) as f:  # a regimen policy's name holds commas: quoted
            rows = list(csv.DictReader(f))
        cli = {c: [r[c] for r in rows] for c in rows[0]}
        assert list(py[table]) == list(cli), table
        for c, col in py[table].items():
            want = cli[c]
            if c in ("policy", "status", "clock"):
                assert list(col) == list(want), (table, c)
            else:
                want = [float(x) if x else math.nan for x in want]
                assert np.array_equal(np.asarray(col, dtype=float), np.asarray(want), equal_nan=True), (table, c)
    # Provenance differs by edge: the command records its command line and the files it wrote;
    # a Python call records the call and no files.
    provenance = ("command_line", "files")
    cli_summary, cli_manifest = read_json(out / "summary.json"), read_json(out / "trial.json")
    call = py["summary"]["command_line"]
    assert call[0] == "hpa.trial" and f"seed={opts['seed']}" in call, call
    assert py["summary"]["files"] == {}
    assert cli_summary["command_line"][:2] == ["hpa", "trial"] and set(cli_summary["files"]) >= {"patients.csv"}
    drop = lambda d: {k: v for k, v in d.items() if k not in provenance}
    assert drop(py["summary"]) == drop(cli_summary)
    assert drop(py["manifest"]) == drop(cli_manifest)
    expected = opts.get("dose_model") or hpa.Patient(opts["population"]).default_dose_model
    assert py["summary"]["dose_model"] == expected


CHECKS = dict(simulate=check_simulate, plan=check_plan, next=check_next, fit=check_fit, compare=check_compare,
              trial=check_trial)

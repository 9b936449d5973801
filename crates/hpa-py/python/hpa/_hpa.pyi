"""Type stubs of the compiled module hpa._hpa (see the docstrings for units)."""

import os
from typing import Any, Callable, Literal, Sequence, TypedDict, Union

import numpy as np
import numpy.typing as npt

__version__: str

Array = npt.NDArray[np.float64]
PathLike = Union[str, os.PathLike[str]]
Regimen = Union[str, Sequence[tuple[str, float]]]  # "hc20", "08:00=12,14:00=4" or ("HH:MM", mg) pairs
Rows = Sequence[tuple[int, str, float]]  # (day from 1, "HH:MM", value)
Reference = Union[float, str, PathLike, Sequence[tuple[float, float]]]  # level, "sin", "healthy", CSV, (t_min, µg/dL)
Clocks = Union[str, Sequence[str]]  # "08:00,14:00" or ["08:00", "14:00"]
DoseModel = Literal["bolus", "oral"]  # None: the preset's (oral for the -hc presets)
Formulation = Literal["ir", "plenadren", "efmody", "pump"]  # docs/formulations.md
Kinetics = Literal["linear", "binding"]  # None: the preset's (binding for the -hc presets)
Preset = Literal["clinical", "recommended", "paper"]  # None: clinical

class Decision(TypedDict):
    day: int  # calendar day, from 1
    clock: str  # HH:MM
    t_min: float  # min from 00:00 of day 1
    dose_mg: float  # recommended dose [mg]
    continuous_mg: float  # the QP's optimal first dose before quantization [mg] (NaN if it failed)
    fallback: bool  # True if the QP failed and the fallback decided

class Estimate(TypedDict):
    t_min: float
    cortisol_ug_dl: float  # estimated cortisol [µg/dL]
    disturbance_ug_dl: float  # estimated output disturbance [µg/dL]

class Event(TypedDict, total=False):
    kind: Literal["infeasible_reference", "qp_failed", "exact_capped"]
    message: str  # the note the CLI prints
    reference_mean_ug_dl: float
    highest_ug_dl: float
    deliverable_daily_mg: float
    day: int
    clock: str
    error: str
    fallback_mg: float
    max_nodes: int

class Step(TypedDict):
    t_min: float
    dose_mg: float  # 0 when t_min is not a dosing time
    decision: Decision | None
    estimate: Estimate
    events: list[Event]

class ParamRow(TypedDict):
    name: str
    value: float
    unit: str
    domain: str
    description: str

def presets() -> list[str]:
    """Patient presets: normal, primary, secondary, primary-hc, secondary-hc."""

def controller_presets() -> list[str]:
    """Controller presets: recommended, paper, clinical (the default)."""

class Patient:
    """A preset with overrides: Patient(preset, params=TOML path, **{name: value})."""

    def __init__(
        self,
        preset: str,
        params: PathLike | None = None,
        kinetics: Kinetics | None = None,
        cbg_nmol_l: float | None = None,
        **overrides: float,
    ) -> None: ...
    @property
    def preset(self) -> str: ...
    @property
    def params(self) -> dict[str, float]:
        """Every parameter value by name (model, circadian, dose model)."""
    def parameter_table(self) -> list[ParamRow]: ...
    def with_params(self, **overrides: float) -> Patient: ...
    @property
    def default_dose_model(self) -> DoseModel:
        """The dose model a call uses when it names none: oral for the -hc presets."""
    def equilibrium(self) -> dict[str, Any]:
        """As `hpa equilibrium --json`: state (crh, acth pg/mL; cortisol µg/dL), circadian_mean,
        jacobian [1/min], eigenvalues [1/min], residual, positive_roots_found."""

def simulate(
    patient: Patient,
    *,
    regimen: Regimen | None = None,
    doses: PathLike | Rows | None = None,
    days: int = 6,
    dose_model: DoseModel | None = None,
    initial: str | Sequence[float] | None = None,
    sample_min: float = 1.0,
    method: Literal["dopri5", "dop853", "kvaerno745", "stiff"] | None = None,
    formulation: Formulation | None = None,
    rates: PathLike | Sequence[tuple[str, str, float]] | None = None,
    as_frame: bool = False,
) -> dict[str, Array] | Any:
    """{t_min [min], crh, acth [pg/mL], cortisol [µg/dL], circadian, dose_mg [mg]} as numpy
    arrays, or a pandas DataFrame with as_frame=True. doses: a CSV day,time,dose_mg or (day,
    "HH:MM", dose_mg) rows besides the regimen; formulation: the doses' form; rates: the pump's
    program, a CSV start,end,mg_per_h or ("HH:MM", "HH:MM", mg_per_h) rows."""

def mpc(
    patient: Patient,
    reference: Reference,
    *,
    preset: Preset | None = None,
    days: int = 6,
    ts_min: float | None = None,
    horizon: int | None = None,
    control_horizon: int | None = None,
    quantize: Literal["round", "exact", "none"] | None = None,
    dose_step_mg: float | None = None,
    max_dose_mg: float | None = None,
    daily_max_mg: float | None = None,
    daily_min_mg: float | None = None,
    dose_times: Clocks | None = None,
    dose_model: DoseModel | None = None,
    w_y: float | None = None,
    w_u: float | None = None,
    waking: str | None = None,
    min_doses_per_day: int | None = None,
    largest_first: bool | None = None,
    bedtime: str | None = None,
    last_dose_before_bed_h: float | None = None,
    max_daily_change_mg: float | None = None,
    overrides: str | Sequence[str] | None = None,
    max_low_risk: float | None = None,
    measure_times: Clocks | None = None,
    noise_sd: float | None = None,
    seed: int | None = None,
    start_regimen: Regimen | None = None,
    posterior: dict[str, Any] | PathLike | None = None,
    as_frame: bool = False,
) -> dict[str, Any]:
    """{trajectory: t_min, crh, acth, cortisol, reference, dose_mg arrays (1 per minute);
    doses: day, clock, t_min, dose_mg, continuous_mg, fallback; summary: summary.json as a dict;
    events: list of events; band (with posterior=): t_min, cortisol_p05/p50/p95}."""

def next(
    patient: Patient,
    reference: Reference,
    *,
    doses: PathLike | Rows | None = None,
    measurements: PathLike | Rows | None = None,
    unit: Literal["ug_dl", "nmol_l"] | None = None,
    now: str | None = None,
    days: int = 1,
    preset: Preset | None = None,
    ts_min: float | None = None,
    horizon: int | None = None,
    control_horizon: int | None = None,
    quantize: Literal["round", "exact", "none"] | None = None,
    dose_step_mg: float | None = None,
    max_dose_mg: float | None = None,
    daily_max_mg: float | None = None,
    daily_min_mg: float | None = None,
    dose_times: Clocks | None = None,
    dose_model: DoseModel | None = None,
    w_y: float | None = None,
    w_u: float | None = None,
    waking: str | None = None,
    min_doses_per_day: int | None = None,
    largest_first: bool | None = None,
    bedtime: str | None = None,
    last_dose_before_bed_h: float | None = None,
    max_daily_change_mg: float | None = None,
    overrides: str | Sequence[str] | None = None,
    as_frame: bool = False,
) -> dict[str, Any]:
    """`hpa next`: {doses: day, clock, t_min, dose_mg (as shown); now_t_min; events}."""

class FitParameter(TypedDict):
    estimate: float  # MAP estimate, in the parameter's unit (w3 [1/min], kappa [µg/dL per mg], ka [1/min])
    se: float  # standard error, same unit
    rse_percent: float  # relative standard error [%]
    ci95: list[float]  # 95 % interval [low, high]
    prior: dict[str, float]  # median, cv of the log-normal prior

class FitResidual(TypedDict):
    day: int
    time: str  # HH:MM
    t_min: float  # min from 00:00 of day 1
    measured_ug_dl: float
    predicted_ug_dl: float  # the fitted patient
    population_ug_dl: float  # the unfitted (prior median) patient

class FitResult(TypedDict, total=False):
    parameters: dict[str, FitParameter]
    half_life_min: float  # cortisol half-life of the fitted patient [min]
    correlation: dict[str, dict[str, float]]
    objective: float
    rmse_ug_dl: float
    n_measurements: int
    converged: bool
    warnings: list[str]
    residuals: list[FitResidual]
    params: dict[str, float]  # the fitted patient's values, as patient.toml holds them
    dose_model: DoseModel
    days: int
    curves: dict[str, Array]  # with curves=True: t_min, fitted_ug_dl, population_ug_dl, p05_ug_dl, p95_ug_dl
    patient: Patient  # the fitted patient

def fit(
    patient: Patient,
    measurements: PathLike | Rows,
    *,
    unit: Literal["ug_dl", "nmol_l"] | None = None,
    regimen: Regimen | None = None,
    doses: PathLike | Rows | None = None,
    days: int | None = None,
    dose_model: DoseModel | None = None,
    fit: str | Sequence[str] | None = None,
    assay_cv: float = 0.1,
    prior: PathLike | dict[str, dict[str, float]] | None = None,
    initial: str | Sequence[float] | None = None,
    seed: int = 1,
    curves: bool = False,
) -> FitResult:
    """`hpa fit`: fit.json as a dict plus params, dose_model, days, the fitted `patient` (and the
    figure's curves). measurements: a CSV day,time,cortisol_ug_dl|cortisol_nmol_l, or (day,
    "HH:MM", value) rows with unit=."""

def compare(
    patient: Patient,
    regimens: Sequence[Regimen] | None = None,
    *,
    days: int = 6,
    dose_model: DoseModel | None = None,
    start_regimen: Regimen | None = None,
    reference: Reference | None = None,
    measurements: PathLike | Rows | None = None,
    unit: Literal["ug_dl", "nmol_l"] | None = None,
    formulations: Sequence[Formulation] | None = None,
    as_frame: bool = False,
) -> dict[str, Any]:
    """`hpa compare`'s record: per candidate name, daily_total_mg, metrics, measurements (the
    measured values against its prediction) and trajectory (arrays). With formulations instead
    of regimens: each formulation's plan, `rows` of `hpa compare --formulations`'s table."""

def trial(
    population: str | PathLike,
    *,
    patients: int,
    seed: int,
    policies: str | Callable[[dict[str, Any]], float] | Sequence[str | Callable[[dict[str, Any]], float]],
    baseline: str | None = None,
    days: int = 6,
    reference: Reference | None = None,
    dose_model: DoseModel | None = None,
    kinetics: Kinetics | None = None,
    max_dose_mg: float | None = None,
    daily_max_mg: float | None = None,
    dose_step_mg: float | None = None,
    dose_times: Clocks | None = None,
    sample_clock: Clocks | None = None,
    threads: int | None = None,
    shard: tuple[int, int] | None = None,
    information: Literal["oracle", "population", "fitted"] = "fitted",
    measure: str | None = None,
    start_regimen: str = "hc20",
    day_curve: Clocks | None = None,
    assay_cv: float = 0.1,
    assay_loq_nmol_l: float = 14.0,
    max_low_risk: float | None = None,
    as_frame: bool = False,
) -> dict[str, Any]:
    """`hpa trial`'s every table: patients (patients.csv: patient, policy, <drawn parameters>,
    fit_<fitted parameters> (information="fitted"), rmse_ug_dl, time_in_range, time_below_3, time_above_25, min/max_cortisol_ug_dl,
    mean_daily_mg, limit_violations, status; NaN where failed), doses (doses.csv), samples
    (samples.csv, with sample_clock; else None), profile_counts (profile_counts.csv), summary
    (summary.json) and manifest (trial.json). shard=(k, n): patient block k of n.
    information: what the controller policies know of each patient (the true parameters, the
    population's typical patient, or a fit of a day curve drawn after a week on start_regimen
    at day_curve with assay_cv and censored below assay_loq_nmol_l); measure: what they read
    during the run: "none", "hourly" (noise-free, every hour) or "day-curve-every N" (fitted:
    a new day curve at day_curve, assay_cv, assay_loq_nmol_l on days N, 2N, …); default hourly
    under oracle, none otherwise. max_low_risk (fitted): the clinical policy keeps this largest
    share of 100 draws of each fit's posterior with waking cortisol below 3 µg/dL (default
    off). A lone name or callable is a list of one. A callable in policies is a policy of its own (named
    python:<its __name__>): called every hour of each patient's run with the step's state, a dict
    of patient, step, t_min, day, clock ("HH:MM"), clock_min, measured_t_min and measured_ug_dl
    (the cortisol it was given so far under measure, this step's last), doses_t_min and doses_mg
    (what it gave so far), it returns the dose [mg]; an exception is raised as RuntimeError, a
    dose that is not finite and in [0, 500] as ValueError, each naming the policy, the patient
    and the step."""

class Controller:
    """The stepping controller: Controller(patient, reference, preset="clinical", **settings)."""

    def __init__(
        self,
        patient: Patient,
        reference: Reference,
        *,
        preset: Preset | None = None,
        ts_min: float | None = None,
        horizon: int | None = None,
        control_horizon: int | None = None,
        quantize: Literal["round", "exact", "none"] | None = None,
        dose_step_mg: float | None = None,
        max_dose_mg: float | None = None,
        daily_max_mg: float | None = None,
        daily_min_mg: float | None = None,
        dose_times: Clocks | None = None,
        dose_model: DoseModel | None = None,
        w_y: float | None = None,
            w_u: float | None = None,
        waking: str | None = None,
        min_doses_per_day: int | None = None,
        largest_first: bool | None = None,
        bedtime: str | None = None,
        last_dose_before_bed_h: float | None = None,
        max_daily_change_mg: float | None = None,
        overrides: str | Sequence[str] | None = None,
    ) -> None: ...
    def step(self, t_min: float, measured_ug_dl: float | None = None) -> Step: ...
    def record_dose(self, dose_mg: float) -> None: ...
    def is_dosing_time(self, t_min: float) -> bool: ...
    @property
    def next_t_min(self) -> float: ...
    @property
    def ts_min(self) -> float: ...
    @property
    def daily_totals_mg(self) -> list[float]: ...
    @property
    def operating_point(self) -> dict[str, float]: ...
    @property
    def feasible(self) -> bool: ...
    @property
    def highest_sustainable_ug_dl(self) -> float: ...
    @property
    def design_events(self) -> list[Event]: ...
    @property
    def stats(self) -> dict[str, float]: ...

class Plant:
    """The simulated patient stepped in time, as in `hpa mpc`'s closed loop."""

    def __init__(
        self,
        patient: Patient,
        dose_model: DoseModel | None = None,
        initial: str | Sequence[float] | None = None,
    ) -> None: ...
    @property
    def t_min(self) -> float: ...
    @property
    def cortisol_ug_dl(self) -> float: ...
    def step(self, dose_mg: float, t_next_min: float) -> None: ...
    def trajectory(self) -> dict[str, Array]: ...

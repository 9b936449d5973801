"""hpa from Python: HPA-axis models of adrenal insufficiency, hydrocortisone simulation and MPC
dose recommendations, over the same Rust core as the `hpa` command.

Units: time in minutes from 00:00 of day 1 (`t_min`), CRH and ACTH in pg/mL, cortisol in µg/dL
(1 µg/dL = 27.59 nmol/L), doses in mg of hydrocortisone. Keyword arguments are the command's
flags with underscores (`dose_step_mg=2.5` is `--dose-step-mg 2.5`) and take the same values;
bad input raises ValueError with the command's message.
"""

from ._hpa import (  # noqa: F401
    Controller,
    Patient,
    Plant,
    __version__,
    controller_presets,
    fit,
    mpc,
    presets,
    simulate,
    trial,
)

__all__ = [
    "Controller",
    "Patient",
    "Plant",
    "controller_presets",
    "fit",
    "mpc",
    "presets",
    "simulate",
    "trial",
]

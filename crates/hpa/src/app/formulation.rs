//! A formulation's delivery for the workflows: its dose model, its depot and its input from the
//! doses a request gives (whole tablets and capsules of the modified-release forms), and the
//! pump's program. `ir` is the `oral` dose model; the modified-release forms and the pump need
//! its depot, so `bolus` is refused with them.

use hpa_core::dosing::{DoseEvent, DoseModel, format_clock, parse_clock};
use hpa_core::formulation::{DepotInput, Formulation, PumpBlock, PumpProgram};
use hpa_core::model::circadian::DAY_MIN;
use hpa_core::num;

use super::error::{Error, Field, Result, core_detail};

/// The dose model a formulation runs under: `oral` (`ir` is it), unless the request asked for
/// another.
pub fn dose_model(formulation: Formulation, requested: Option<DoseModel>) -> Result<DoseModel> {
    match requested {
        None | Some(DoseModel::Oral) => Ok(DoseModel::Oral),
        Some(other) => Err(Error::setting(
            Field::DoseModel,
            format!(
                "{}: the {} formulation releases into the depot of the oral dose model; leave \
                 --dose-model out or set it to oral",
                other.name(),
                formulation.name()
            ),
        )),
    }
}

/// Block `index` of a pump program given as clock times `start` and `end` (HH:MM; an end of
/// 24:00 is the day's end) and a rate [mg/h], for the edges that take rows rather than a file.
pub fn pump_block(index: usize, start: &str, end: &str, mg_per_h: f64) -> Result<PumpBlock> {
    let clock = |column: &'static str, text: &str| {
        if column == "end" && text.trim() == "24:00" {
            return Ok(DAY_MIN);
        }
        parse_clock(text)
            .map_err(|e| Error::entry(Field::Rates, index, Some(column), core_detail(e)))
    };
    Ok(PumpBlock {
        start_min: clock("start", start)?,
        end_min: clock("end", end)?,
        rate_mg_per_h: mg_per_h,
    })
}

/// The pump's program from its blocks.
pub fn pump_program(blocks: Vec<PumpBlock>) -> Result<PumpProgram> {
    PumpProgram::new(blocks, vec![]).map_err(|e| Error::setting(Field::Rates, core_detail(e)))
}

/// The depot input of `doses` of `formulation` over `days` days (the pump's: its `program`
/// plus the doses as boluses). Modified-release doses must be whole units.
pub fn depot_input(
    formulation: Formulation,
    doses: &[DoseEvent],
    program: Option<&PumpProgram>,
    days: u32,
) -> Result<DepotInput> {
    match (formulation, program) {
        (Formulation::Pump, None) => {
            return Err(Error::setting(
                Field::Rates,
                "none given: the pump formulation needs its program of blocks \
                 (start,end,mg_per_h)",
            ));
        }
        (Formulation::Pump, Some(_)) => {}
        (f, Some(_)) => {
            return Err(Error::setting(
                Field::Rates,
                format!(
                    "given with the {} formulation: only the pump takes a program of rates",
                    f.name()
                ),
            ));
        }
        (_, None) => {}
    }
    if matches!(formulation, Formulation::Plenadren | Formulation::Efmody) {
        whole_units(formulation, doses)?;
    }
    let input = formulation.depot_input(doses);
    Ok(match program {
        Some(p) => p.depot_input(days).merged(input),
        None => input,
    })
}

/// Every dose of a modified-release form is a sum of its whole units (they are not split).
fn whole_units(formulation: Formulation, doses: &[DoseEvent]) -> Result<()> {
    let step = formulation.dose_step_mg();
    if let Some(e) = doses
        .iter()
        .find(|e| !formulation.is_whole_units(e.dose_mg))
    {
        let strengths: Vec<String> = formulation.strengths_mg().iter().map(|s| num(*s)).collect();
        return Err(Error::setting(
            Field::Formulation,
            format!(
                "{}: {} mg at {} on day {} is not made of whole {} mg units (they cannot be \
                 split); use a multiple of {} mg",
                formulation.name(),
                num(e.dose_mg),
                format_clock(e.t_min),
                (e.t_min / DAY_MIN).floor() as u32 + 1,
                strengths.join(", "),
                num(step)
            ),
        ));
    }
    Ok(())
}

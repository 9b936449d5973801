//! A dose in mg as tablets a patient can take: hydrocortisone comes as 5, 10 and 20 mg tablets,
//! all scored, so halves (2.5, 5 and 10 mg) are available too (FACTS.md, "Tablets").
//!
//! Among the combinations of whole and half tablets that make the dose exactly, the one shown is
//! the easiest to take: fewest pieces to swallow (a half is one piece, so "1½" is two), then
//! fewest different strengths, then fewest tablets to break, then the larger strengths.

/// Tablet strengths on the market [mg], largest first.
pub const TABLET_STRENGTHS_MG: [f64; 3] = [20.0, 10.0, 5.0];

/// The smallest dose a patient can take: half of the 5 mg tablet [mg].
pub const SMALLEST_PIECE_MG: f64 = 2.5;

/// Largest dose formatted as tablets [mg]; above this the API reports only mg.
const MAX_FORMATTED_MG: f64 = 200.0;

/// How many halves of each strength (20, 10, 5 mg) make up a dose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TabletCombination {
    /// Halves of each strength, in the order of [`TABLET_STRENGTHS_MG`].
    pub halves: [u32; 3],
}

impl TabletCombination {
    fn pieces(&self) -> u32 {
        self.halves.iter().map(|h| h / 2 + h % 2).sum()
    }
    fn strengths(&self) -> u32 {
        self.halves.iter().filter(|&&h| h > 0).count() as u32
    }
    fn broken(&self) -> u32 {
        self.halves.iter().map(|h| h % 2).sum()
    }
}

/// The easiest combination making exactly `dose_mg`, or `None` if the dose is not a multiple of
/// 2.5 mg (or is negative, not finite or above 200 mg).
pub fn combination(dose_mg: f64) -> Option<TabletCombination> {
    if !dose_mg.is_finite() || !(0.0..=MAX_FORMATTED_MG).contains(&dose_mg) {
        return None;
    }
    let units = dose_mg / SMALLEST_PIECE_MG;
    if (units - units.round()).abs() > 1e-6 {
        return None;
    }
    // In units of 2.5 mg: a half of 20 mg is 4 units, of 10 mg 2 units, of 5 mg 1 unit.
    let units = units.round() as u32;
    let mut best: Option<(TabletCombination, (u32, u32, u32))> = None;
    for h20 in 0..=units / 4 {
        for h10 in 0..=(units - 4 * h20) / 2 {
            let h5 = units - 4 * h20 - 2 * h10;
            let c = TabletCombination {
                halves: [h20, h10, h5],
            };
            let key = (c.pieces(), c.strengths(), c.broken());
            // Enumeration runs from the most 20 mg halves down, so a strict `<` keeps the
            // combination with the larger strengths on ties.
            if best.as_ref().is_none_or(|(_, k)| key < *k) {
                best = Some((c, key));
            }
        }
    }
    best.map(|(c, _)| c)
}

/// "1", "½", "1½", "2" … for a number of halves.
fn count_text(halves: u32) -> String {
    match (halves / 2, halves % 2) {
        (0, _) => "½".to_string(),
        (w, 0) => w.to_string(),
        (w, _) => format!("{w}½"),
    }
}

/// A dose as tablets, e.g. 15 mg → "1½ × 10 mg", 12.5 mg → "1 × 10 mg + ½ × 5 mg",
/// 0 mg → "none". `None` when the dose cannot be made from whole and half tablets.
pub fn format_tablets(dose_mg: f64) -> Option<String> {
    let c = combination(dose_mg)?;
    if c.halves == [0, 0, 0] {
        return Some("none".to_string());
    }
    let parts: Vec<String> = c
        .halves
        .iter()
        .zip(TABLET_STRENGTHS_MG)
        .filter(|(h, _)| **h > 0)
        .map(|(h, s)| format!("{} × {s} mg", count_text(*h)))
        .collect();
    Some(parts.join(" + "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn common_doses_read_as_a_patient_would_take_them() {
        for (mg, text) in [
            (0.0, "none"),
            (2.5, "½ × 5 mg"),
            (5.0, "1 × 5 mg"),
            (7.5, "1½ × 5 mg"),
            (10.0, "1 × 10 mg"),
            (12.5, "1 × 10 mg + ½ × 5 mg"),
            (15.0, "1½ × 10 mg"),
            (17.5, "1 × 10 mg + 1½ × 5 mg"),
            (20.0, "1 × 20 mg"),
            (22.5, "1 × 20 mg + ½ × 5 mg"),
            (25.0, "1 × 20 mg + 1 × 5 mg"),
            (30.0, "1½ × 20 mg"),
            (40.0, "2 × 20 mg"),
        ] {
            assert_eq!(format_tablets(mg).as_deref(), Some(text), "{mg} mg");
        }
    }

    #[test]
    fn every_multiple_of_the_half_tablet_adds_up_to_the_dose() {
        for units in 0..=80u32 {
            let mg = f64::from(units) * 2.5;
            let c = combination(mg).expect("a multiple of 2.5 mg");
            let total: f64 = c
                .halves
                .iter()
                .zip(TABLET_STRENGTHS_MG)
                .map(|(h, s)| f64::from(*h) * s / 2.0)
                .sum();
            assert_eq!(total, mg);
            // Never more pieces than the 20 mg tablets plus at most one of each smaller one.
            assert!(c.pieces() <= units / 8 + 3, "{mg} mg: {c:?}");
        }
    }

    #[test]
    fn doses_that_no_tablets_make_are_not_formatted() {
        for mg in [1.0, 7.3, -5.0, f64::NAN, f64::INFINITY, 1000.0] {
            assert_eq!(format_tablets(mg), None, "{mg}");
        }
    }
}

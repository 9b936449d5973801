//! Numbers as a person reads them: doses to the precision of the dose step, other values to a
//! few significant digits, huge and tiny ones in exponent form ([`hpa_core::num`]).

/// `x` rounded to `digits` significant digits (non-finite and zero unchanged).
pub fn round_sig(x: f64, digits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(digits - 1 - x.abs().log10().floor() as i32);
    (x * scale).round() / scale
}

/// Most decimals a shown dose has [digits after the point].
const MAX_DOSE_DECIMALS: i32 = 3;

/// How doses are shown: quantized doses (multiples of the step) to the step's decimals, so
/// `122 × 0.1 mg` reads `12.2`, not `12.200000000000001`; unquantized doses rounded down to
/// 0.001 mg, so the shown doses of a day never add up to more than was given (nor above the
/// daily maximum).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DoseDisplay {
    decimals: i32,
    quantized: bool,
}

impl DoseDisplay {
    /// Doses on a step of `step_mg` (quantized) or continuous.
    pub fn new(step_mg: f64, quantized: bool) -> Self {
        let decimals = (0..MAX_DOSE_DECIMALS)
            .find(|&d| {
                let scaled = step_mg * 10f64.powi(d);
                (scaled - scaled.round()).abs() < 1e-9 * scaled.abs().max(1.0)
            })
            .unwrap_or(MAX_DOSE_DECIMALS);
        DoseDisplay {
            decimals: if quantized {
                decimals
            } else {
                MAX_DOSE_DECIMALS
            },
            quantized,
        }
    }

    /// The dose as shown [mg].
    pub fn value(self, dose_mg: f64) -> f64 {
        if !dose_mg.is_finite() {
            return dose_mg;
        }
        let scale = 10f64.powi(self.decimals);
        let scaled = dose_mg * scale;
        // A hair of tolerance so that 0.3 given as 0.29999999999999998 stays 0.3.
        let shown = if self.quantized {
            scaled.round()
        } else {
            (scaled + 1e-9 * scaled.abs().max(1.0)).floor()
        };
        shown / scale + 0.0 // + 0.0 turns -0 into 0
    }

    /// The dose as CSV text (`12.2`, `15`).
    pub fn text(self, dose_mg: f64) -> String {
        hpa_core::num(self.value(dose_mg))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantized_doses_show_the_steps_decimals_exactly() {
        let d = DoseDisplay::new(0.1, true);
        let dose = (12.2f64 / 0.1).round() * 0.1; // 12.200000000000001
        assert_ne!(dose.to_string(), "12.2");
        assert_eq!(d.text(dose), "12.2");
        assert_eq!(DoseDisplay::new(5.0, true).text(15.000000000000002), "15");
        assert_eq!(DoseDisplay::new(2.5, true).text(7.499999999999999), "7.5");
        assert_eq!(DoseDisplay::new(0.25, true).text(0.75), "0.75");
    }

    #[test]
    fn continuous_doses_never_add_up_to_more_than_was_given() {
        let d = DoseDisplay::new(5.0, false);
        // Three doses of 10 mg per day limit 30, given as 9.9996 + 9.9996 + 10.0008 = 30.
        let given = [9.9996, 9.9996, 10.0008];
        let shown: f64 = given.iter().map(|&g| d.value(g)).sum();
        assert!(shown <= 30.0 + 1e-12, "{shown}");
        for g in given {
            assert!(d.value(g) <= g + 1e-9 && g - d.value(g) < 1e-3, "{g}");
        }
        assert_eq!(d.text(0.3), "0.3");
    }

    #[test]
    fn significant_digits() {
        assert_eq!(round_sig(4.56789, 3), 4.57);
        assert_eq!(round_sig(0.000123456, 2), 0.00012);
        assert_eq!(round_sig(0.0, 3), 0.0);
    }
}

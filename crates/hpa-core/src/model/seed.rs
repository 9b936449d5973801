//! The seed's proposed HPA-axis model, eqs. 1–3, implemented as written:
//!
//! dx1/dt = k0 (1 - psi x3^gamma / (x3^gamma + c3^gamma)) x3 + C(t) - w1 x1      (1)
//! dx2/dt = k1 (1 - rho x3^alpha / (x3^alpha + c^alpha)) x1 - w2 x2             (2)
//! dx3/dt = k2 x2 - w3 x3 + u                                                    (3)
//!
//! x1 = CRH, x2 = ACTH (pg/mL), x3 = cortisol (µg/dL). Presets from the seed's Table 2.

use super::{HpaModel, Mat3, State, hill_and_derivative};
use crate::error::Result;
use crate::params::{Domain, MAX_HILL_EXPONENT, ParamSpec, param_struct};

param_struct! {
    /// The seed model's parameters (Table 2).
    pub struct SeedModel {
        k0: "pg·dL/(mL·µg·min)", Domain::NonNegative, "stimulus rate of CRH by cortisol (eq. 1)";
        k1: "1/min", Domain::NonNegative, "stimulus rate of ACTH by CRH (eq. 2)";
        k2: "µg·mL/(dL·pg·min)", Domain::NonNegative, "stimulus rate of cortisol by ACTH (eq. 3)";
        w1: "1/min", Domain::Positive, "depletion rate of CRH";
        w2: "1/min", Domain::Positive, "depletion rate of ACTH";
        w3: "1/min", Domain::Positive, "depletion rate of cortisol";
        rho: "-", Domain::Closed(0.0, 1.0), "receptor-count factor of the ACTH inhibition";
        psi: "-", Domain::Closed(0.0, 1.0), "inhibition constant of CRH by cortisol binding to MR";
        alpha: "-", Domain::LeftOpen(0.0, MAX_HILL_EXPONENT), "Hill exponent of the ACTH inhibition";
        gamma: "-", Domain::LeftOpen(0.0, MAX_HILL_EXPONENT), "Hill exponent of the CRH inhibition";
        c: "µg/dL", Domain::Positive, "half-saturation cortisol of the ACTH inhibition";
        c3: "µg/dL", Domain::Positive, "half-saturation cortisol of the CRH inhibition";
    }
}

impl SeedModel {
    /// Primary AI (adrenal failure), seed Table 2.
    pub fn primary() -> Self {
        Self {
            k0: 43.809,
            k1: 0.02,
            k2: 0.00001,
            ..Self::common()
        }
    }

    /// Secondary AI (hypothalamic–pituitary failure), seed Table 2.
    pub fn secondary() -> Self {
        Self {
            k0: 0.12885,
            k1: 0.0055,
            k2: 0.0009,
            ..Self::common()
        }
    }

    fn common() -> Self {
        Self {
            k0: 0.0,
            k1: 0.0,
            k2: 0.0,
            w1: 0.12731,
            w2: 0.0348,
            w3: 0.001871,
            rho: 0.5,
            psi: 1.0,
            alpha: 1.0,
            gamma: 5.0,
            c: 5.06,
            c3: 1.42,
        }
    }
}

impl HpaModel for SeedModel {
    fn name(&self) -> &'static str {
        "seed (Joshi et al.)"
    }

    fn rhs(&self, x: &State, circadian: f64) -> State {
        let (h_mr, _) = hill_and_derivative(x[2], self.c3, self.gamma);
        let (h_gr, _) = hill_and_derivative(x[2], self.c, self.alpha);
        [
            self.k0 * (1.0 - self.psi * h_mr) * x[2] + circadian - self.w1 * x[0],
            self.k1 * (1.0 - self.rho * h_gr) * x[0] - self.w2 * x[1],
            self.k2 * x[1] - self.w3 * x[2],
        ]
    }

    fn jacobian(&self, x: &State, _circadian: f64) -> Mat3 {
        let (h_mr, dh_mr) = hill_and_derivative(x[2], self.c3, self.gamma);
        let (h_gr, dh_gr) = hill_and_derivative(x[2], self.c, self.alpha);
        [
            [
                -self.w1,
                0.0,
                self.k0 * ((1.0 - self.psi * h_mr) - self.psi * dh_mr * x[2]),
            ],
            [
                self.k1 * (1.0 - self.rho * h_gr),
                -self.w2,
                -self.k1 * self.rho * dh_gr * x[0],
            ],
            [0.0, self.k2, -self.w3],
        ]
    }

    fn specs(&self) -> Vec<ParamSpec> {
        SeedModel::specs(self)
    }

    fn equilibrium_key(&self) -> Option<Vec<f64>> {
        // The parameter table is every value the equations read.
        Some(self.specs().iter().map(|s| s.value).collect())
    }

    fn set(&mut self, key: &str, value: f64) -> Result<bool> {
        SeedModel::set(self, key, value)
    }

    fn equilibrium_guess(&self) -> State {
        // From the reduced scalar equation: x2 = w3 x3 / k2, x1 ≈ w2 x2 / k1; start at low cortisol.
        let x3 = 0.5;
        let x2 = if self.k2 > 0.0 {
            self.w3 * x3 / self.k2
        } else {
            1.0
        };
        let x1 = if self.k1 > 0.0 {
            self.w2 * x2 / self.k1
        } else {
            1.0
        };
        [x1, x2, x3]
    }

    fn balance_at_cortisol(&self, x3: f64, _circadian: f64, u: f64) -> Option<[f64; 2]> {
        // eq. 3: x2 = (w3 x3 - u) / k2;  eq. 2: x1 = w2 x2 / (k1 (1 - rho h_GR(x3))).
        let x2 = (self.w3 * x3 - u) / self.k2;
        let (h_gr, _) = hill_and_derivative(x3, self.c, self.alpha);
        let x1 = self.w2 * x2 / (self.k1 * (1.0 - self.rho * h_gr));
        (x1 > 0.0 && x2 > 0.0 && x1.is_finite() && x2.is_finite()).then_some([x1, x2])
    }

    fn boxed_clone(&self) -> Box<dyn HpaModel> {
        Box::new(self.clone())
    }

    fn cortisol_elimination(&self) -> Option<(&'static str, f64)> {
        Some(("w3", self.w3))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_support::assert_jacobian_matches;

    #[test]
    fn rhs_matches_hand_computation_primary() {
        let m = SeedModel::primary();
        let x = [2.0, 30.0, 4.0];
        let c = 0.3;
        let h5 = 4f64.powi(5) / (4f64.powi(5) + 1.42f64.powi(5));
        let h1 = 4.0 / (4.0 + 5.06);
        let expected = [
            43.809 * (1.0 - h5) * 4.0 + 0.3 - 0.12731 * 2.0,
            0.02 * (1.0 - 0.5 * h1) * 2.0 - 0.0348 * 30.0,
            0.00001 * 30.0 - 0.001871 * 4.0,
        ];
        let f = m.rhs(&x, c);
        for i in 0..3 {
            assert!(
                (f[i] - expected[i]).abs() <= 1e-13 * expected[i].abs().max(1.0),
                "{i}"
            );
        }
    }

    #[test]
    fn rhs_matches_hand_computation_secondary() {
        let m = SeedModel::secondary();
        let x = [0.7, 0.1, 1.0];
        let h5 = 1.0 / (1.0 + 1.42f64.powi(5));
        let h1 = 1.0 / (1.0 + 5.06);
        let expected = [
            0.12885 * (1.0 - h5) * 1.0 + 0.05 - 0.12731 * 0.7,
            0.0055 * (1.0 - 0.5 * h1) * 0.7 - 0.0348 * 0.1,
            0.0009 * 0.1 - 0.001871 * 1.0,
        ];
        let f = m.rhs(&x, 0.05);
        for i in 0..3 {
            assert!(
                (f[i] - expected[i]).abs() <= 1e-14,
                "{i}: {} vs {}",
                f[i],
                expected[i]
            );
        }
    }

    #[test]
    fn analytic_jacobian_matches_finite_differences() {
        for m in [SeedModel::primary(), SeedModel::secondary()] {
            for x in [
                [2.0, 30.0, 4.0],
                [0.5, 0.2, 0.8],
                [10.0, 5.0, 1.42],
                [1.0, 1.0, 20.0],
            ] {
                assert_jacobian_matches(&m, &x, 0.2);
            }
        }
    }

    #[test]
    fn out_of_domain_parameter_is_rejected_by_name() {
        let mut m = SeedModel::primary();
        let e = m.set("w3", -1.0).unwrap_err().to_string();
        assert!(e.contains("w3") && e.contains("> 0"), "{e}");
        assert!(m.set("rho", 1.5).is_err());
        assert!(m.set("k0", f64::NAN).is_err());
        assert_eq!(m.set("nonexistent", 1.0), Ok(false));
        assert_eq!(m.set("k0", 40.0), Ok(true));
        assert_eq!(m.k0, 40.0);
    }
}

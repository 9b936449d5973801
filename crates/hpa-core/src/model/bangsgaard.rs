//! The healthy "normal individual" of the seed, from Bangsgaard & Ottesen 2017 (Math. Biosci. 287,
//! 24–35), healthy control subject "f" (parameters in `shared/domain/FACTS.md`):
//!
//! dCRH/dt  = a0 + C(t) · a1 / (1 + a2 · cort²) · CRH / (mu + CRH) - w1 · CRH
//! dACTH/dt = a3 · CRH / (1 + a4 · cort) - w2 · ACTH
//! dcort/dt = a5 · ACTH² - w3 · cort (+ u)

use super::{HpaModel, Mat3, State};
use crate::error::Result;
use crate::params::{Domain, ParamSpec, param_struct};

param_struct! {
    /// Parameters of the Bangsgaard & Ottesen 2017 model.
    pub struct Bangsgaard2017 {
        a0: "pg/(mL·min)", Domain::NonNegative, "basal CRH secretion";
        a1: "pg/(mL·min)", Domain::NonNegative, "circadian CRH secretion gain";
        a2: "(dL/µg)^2", Domain::NonNegative, "cortisol feedback on CRH";
        a3: "1/min", Domain::NonNegative, "ACTH secretion by CRH";
        a4: "dL/µg", Domain::NonNegative, "cortisol feedback on ACTH";
        a5: "µg·mL²/(dL·pg²·min)", Domain::NonNegative, "cortisol secretion by ACTH";
        mu: "pg/mL", Domain::Positive, "half-saturation CRH";
        w1: "1/min", Domain::Positive, "elimination rate of CRH";
        w2: "1/min", Domain::Positive, "elimination rate of ACTH";
        w3: "1/min", Domain::Positive, "elimination rate of cortisol";
    }
}

impl Bangsgaard2017 {
    /// Healthy control subject "f" (the seed's normal individual).
    pub fn normal() -> Self {
        Self {
            a0: 3.9031e-4,
            a1: 6.839e12,
            a2: 1.7809e9,
            a3: 2.2803e4,
            a4: 1.7745e5,
            a5: 4.617e-4,
            mu: 583.0,
            w1: 0.0337,
            w2: 0.0205,
            w3: 0.0238,
        }
    }
}

impl HpaModel for Bangsgaard2017 {
    fn name(&self) -> &'static str {
        "Bangsgaard & Ottesen 2017"
    }

    fn rhs(&self, x: &State, circadian: f64) -> State {
        let (crh, acth, cort) = (x[0], x[1], x[2]);
        [
            self.a0 + circadian * self.a1 / (1.0 + self.a2 * cort * cort) * crh / (self.mu + crh)
                - self.w1 * crh,
            self.a3 * crh / (1.0 + self.a4 * cort) - self.w2 * acth,
            self.a5 * acth * acth - self.w3 * cort,
        ]
    }

    fn jacobian(&self, x: &State, circadian: f64) -> Mat3 {
        let (crh, acth, cort) = (x[0], x[1], x[2]);
        let fb = 1.0 / (1.0 + self.a2 * cort * cort);
        let sat = crh / (self.mu + crh);
        let dsat = self.mu / ((self.mu + crh) * (self.mu + crh));
        let g = 1.0 / (1.0 + self.a4 * cort);
        [
            [
                circadian * self.a1 * fb * dsat - self.w1,
                0.0,
                -circadian * self.a1 * sat * 2.0 * self.a2 * cort * fb * fb,
            ],
            [self.a3 * g, -self.w2, -self.a3 * crh * self.a4 * g * g],
            [0.0, 2.0 * self.a5 * acth, -self.w3],
        ]
    }

    fn specs(&self) -> Vec<ParamSpec> {
        Bangsgaard2017::specs(self)
    }

    fn equilibrium_key(&self) -> Option<Vec<f64>> {
        // The parameter table is every value the equations read.
        Some(self.specs().iter().map(|s| s.value).collect())
    }

    fn set(&mut self, key: &str, value: f64) -> Result<bool> {
        Bangsgaard2017::set(self, key, value)
    }

    fn equilibrium_guess(&self) -> State {
        // Subject f's measured state at midnight (FACTS.md).
        [2.0, 8.725, 1.159]
    }

    fn balance_at_cortisol(&self, cort: f64, _circadian: f64, u: f64) -> Option<[f64; 2]> {
        // dcort/dt = 0: ACTH = sqrt((w3 cort - u) / a5);  dACTH/dt = 0: CRH = w2 ACTH (1 + a4 cort) / a3.
        let acth = ((self.w3 * cort - u) / self.a5).sqrt();
        let crh = self.w2 * acth * (1.0 + self.a4 * cort) / self.a3;
        (crh > 0.0 && acth > 0.0 && crh.is_finite() && acth.is_finite()).then_some([crh, acth])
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
    fn rhs_matches_hand_computation() {
        let m = Bangsgaard2017::normal();
        let (crh, acth, cort, c) = (2.0, 8.725, 1.159, 0.0052);
        let expected = [
            3.9031e-4 + c * 6.839e12 / (1.0 + 1.7809e9 * cort * cort) * crh / (583.0 + crh)
                - 0.0337 * crh,
            2.2803e4 * crh / (1.0 + 1.7745e5 * cort) - 0.0205 * acth,
            4.617e-4 * acth * acth - 0.0238 * cort,
        ];
        let f = m.rhs(&[crh, acth, cort], c);
        for i in 0..3 {
            assert!(
                (f[i] - expected[i]).abs() <= 1e-13 * expected[i].abs().max(1e-3),
                "{i}"
            );
        }
    }

    #[test]
    fn analytic_jacobian_matches_finite_differences() {
        let m = Bangsgaard2017::normal();
        for x in [[2.0, 8.725, 1.159], [20.0, 30.0, 7.0], [0.5, 3.0, 0.4]] {
            for c in [0.0052, 0.2, 0.5] {
                assert_jacobian_matches(&m, &x, c);
            }
        }
    }
}

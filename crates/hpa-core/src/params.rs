//! Named, validated parameters. Each model (and the circadian drive, and the dose model) lists its
//! parameters as [`ParamSpec`]s, so that overrides from a file, the web page and the docs all use
//! the paper's names, units and physical domains from one table.

use crate::error::{HpaError, Result};

/// Largest Hill exponent accepted (seed model alpha and gamma, circadian k and l). Measured
/// cooperativities of hormone–receptor binding lie near 1–4 and the presets use 1–6; beyond about
/// 20 a Hill function is a step to rounding and the equilibrium and the integrator lose meaning.
pub const MAX_HILL_EXPONENT: f64 = 20.0;

/// The physical domain of a parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Domain {
    /// Any finite number.
    Finite,
    /// Strictly positive.
    Positive,
    /// Zero or positive.
    NonNegative,
    /// Closed interval `[lo, hi]`.
    Closed(f64, f64),
    /// Half-open interval `(lo, hi]`.
    LeftOpen(f64, f64),
}

impl Domain {
    /// Whether `v` is finite and inside the domain.
    pub fn contains(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Domain::Finite => true,
                Domain::Positive => v > 0.0,
                Domain::NonNegative => v >= 0.0,
                Domain::Closed(lo, hi) => (lo..=hi).contains(&v),
                Domain::LeftOpen(lo, hi) => v > lo && v <= hi,
            }
    }

    /// Human-readable description, e.g. "a finite number > 0".
    pub fn describe(self) -> String {
        match self {
            Domain::Finite => "a finite number".into(),
            Domain::Positive => "a finite number > 0".into(),
            Domain::NonNegative => "a finite number >= 0".into(),
            Domain::Closed(lo, hi) => format!("a number in [{lo}, {hi}]"),
            Domain::LeftOpen(lo, hi) => format!("a number in ({lo}, {hi}]"),
        }
    }
}

/// One parameter: its name as in the paper, its value, unit, domain and meaning.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamSpec {
    pub name: &'static str,
    pub value: f64,
    pub unit: &'static str,
    pub domain: Domain,
    pub description: &'static str,
}

/// Check `value` against `domain`, naming `key` in the error.
pub fn check(key: &str, value: f64, domain: Domain) -> Result<f64> {
    if domain.contains(value) {
        Ok(value)
    } else {
        Err(HpaError::InvalidParameter {
            key: key.to_string(),
            value,
            expected: domain.describe(),
        })
    }
}

/// Declares a parameter struct with named `f64` fields, a spec table and checked setters.
///
/// Each entry is `field: "unit", Domain, "description"`; the field name is the parameter key.
macro_rules! param_struct {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $field:ident : $unit:literal, $domain:expr, $desc:literal ; )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq)]
        #[allow(non_snake_case)] // parameter names follow the papers (Nc, F)
        pub struct $name {
            $( #[doc = concat!($desc, " [", $unit, "]")] pub $field: f64, )+
        }

        impl $name {
            /// The parameter table: names, current values, units, domains.
            pub fn specs(&self) -> Vec<$crate::params::ParamSpec> {
                vec![ $( $crate::params::ParamSpec {
                    name: stringify!($field),
                    value: self.$field,
                    unit: $unit,
                    domain: $domain,
                    description: $desc,
                }, )+ ]
            }

            /// Set one parameter by name, checking its domain. `Ok(false)` if the name is not ours.
            pub fn set(&mut self, key: &str, value: f64) -> $crate::error::Result<bool> {
                match key {
                    $( stringify!($field) => {
                        self.$field = $crate::params::check(key, value, $domain)?;
                        Ok(true)
                    } )+
                    _ => Ok(false),
                }
            }

            /// Check every parameter against its domain.
            pub fn validate(&self) -> $crate::error::Result<()> {
                $( $crate::params::check(stringify!($field), self.$field, $domain)?; )+
                Ok(())
            }
        }
    };
}
pub(crate) use param_struct;

//! Physical quantities in scenario files: a bare number is SI; a string carries a unit,
//! `"40.9 MPa"`, `"3 cP"`, `"0.001 mD"`, `"90 bbl/min"`, `"1 MPa m^0.5"`.

use serde::{Deserialize, Serialize};

/// What a key measures; each has an SI unit and the units accepted for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dimension {
    Length,
    Time,
    Pressure,
    Viscosity,
    Permeability,
    Rate,
    Volume,
    Compressibility,
    Toughness,
    Density,
    /// Rise of a stress with depth.
    StressGradient,
}

impl Dimension {
    /// The SI unit, as printed in messages.
    pub fn si(self) -> &'static str {
        match self {
            Dimension::Length => "m",
            Dimension::Time => "s",
            Dimension::Pressure => "Pa",
            Dimension::Viscosity => "Pa·s",
            Dimension::Permeability => "m²",
            Dimension::Rate => "m³/s",
            Dimension::Volume => "m³",
            Dimension::Compressibility => "1/Pa",
            Dimension::Toughness => "Pa·m^0.5",
            Dimension::Density => "kg/m³",
            Dimension::StressGradient => "Pa/m",
        }
    }

    /// Examples of accepted units, for messages.
    pub fn examples(self) -> &'static str {
        match self {
            Dimension::Length => "m, cm, mm, um, ft, in",
            Dimension::Time => "s, min, h",
            Dimension::Pressure => "Pa, kPa, MPa, GPa, psi, bar",
            Dimension::Viscosity => "Pa s, mPa s, cP, P",
            Dimension::Permeability => "m2, um2, mD, D, nD",
            Dimension::Rate => "m3/s, m3/min, L/s, bbl/min",
            Dimension::Volume => "m3, L, bbl, gal",
            Dimension::Compressibility => "1/Pa, 1/MPa, 1/psi",
            Dimension::Toughness => "Pa m^0.5, MPa m^0.5, psi in^0.5",
            Dimension::Density => "kg/m3, g/cm3",
            Dimension::StressGradient => "Pa/m, kPa/m, MPa/m, MPa/km, psi/ft",
        }
    }
}

const PSI: f64 = 6894.757293168361;
const FT: f64 = 0.3048;
const INCH: f64 = 0.0254;
const BBL: f64 = 0.158987294928;
const DARCY: f64 = 9.869233e-13;

/// Known units: (spelling after normalisation, dimension, factor to SI).
const UNITS: &[(&str, Dimension, f64)] = &[
    ("m", Dimension::Length, 1.0),
    ("cm", Dimension::Length, 1e-2),
    ("mm", Dimension::Length, 1e-3),
    ("um", Dimension::Length, 1e-6),
    ("km", Dimension::Length, 1e3),
    ("ft", Dimension::Length, FT),
    ("in", Dimension::Length, INCH),
    ("s", Dimension::Time, 1.0),
    ("ms", Dimension::Time, 1e-3),
    ("min", Dimension::Time, 60.0),
    ("h", Dimension::Time, 3600.0),
    ("hr", Dimension::Time, 3600.0),
    ("pa", Dimension::Pressure, 1.0),
    ("kpa", Dimension::Pressure, 1e3),
    ("mpa", Dimension::Pressure, 1e6),
    ("gpa", Dimension::Pressure, 1e9),
    ("psi", Dimension::Pressure, PSI),
    ("ksi", Dimension::Pressure, 1e3 * PSI),
    ("bar", Dimension::Pressure, 1e5),
    ("pas", Dimension::Viscosity, 1.0),
    ("mpas", Dimension::Viscosity, 1e-3),
    ("cp", Dimension::Viscosity, 1e-3),
    ("p", Dimension::Viscosity, 0.1),
    ("m2", Dimension::Permeability, 1.0),
    ("um2", Dimension::Permeability, 1e-12),
    ("d", Dimension::Permeability, DARCY),
    ("md", Dimension::Permeability, 1e-3 * DARCY),
    ("ud", Dimension::Permeability, 1e-6 * DARCY),
    ("nd", Dimension::Permeability, 1e-9 * DARCY),
    ("m3/s", Dimension::Rate, 1.0),
    ("m3/min", Dimension::Rate, 1.0 / 60.0),
    ("l/s", Dimension::Rate, 1e-3),
    ("bbl/min", Dimension::Rate, BBL / 60.0),
    ("bpm", Dimension::Rate, BBL / 60.0),
    ("m3", Dimension::Volume, 1.0),
    ("l", Dimension::Volume, 1e-3),
    ("bbl", Dimension::Volume, BBL),
    ("gal", Dimension::Volume, 3.785411784e-3),
    ("1/pa", Dimension::Compressibility, 1.0),
    ("1/mpa", Dimension::Compressibility, 1e-6),
    ("1/gpa", Dimension::Compressibility, 1e-9),
    ("1/psi", Dimension::Compressibility, 1.0 / PSI),
    ("pam^0.5", Dimension::Toughness, 1.0),
    ("kpam^0.5", Dimension::Toughness, 1e3),
    ("mpam^0.5", Dimension::Toughness, 1e6),
    ("psiin^0.5", Dimension::Toughness, PSI * 0.15937816),
    ("kg/m3", Dimension::Density, 1.0),
    ("g/cm3", Dimension::Density, 1e3),
    ("pa/m", Dimension::StressGradient, 1.0),
    ("kpa/m", Dimension::StressGradient, 1e3),
    ("mpa/m", Dimension::StressGradient, 1e6),
    ("mpa/km", Dimension::StressGradient, 1e3),
    ("psi/ft", Dimension::StressGradient, PSI / FT),
];

/// Normalises a unit spelling: case-folded, without spaces, `·`, `*` or a `.` between
/// letters, µ as u, ² and ³ as 2 and 3, `sqrt(m)` as `m^0.5`.
fn normalise(unit: &str) -> String {
    let mut s = unit
        .trim()
        .replace("µ", "u")
        .replace("μ", "u")
        .replace('²', "2")
        .replace('³', "3");
    s = s
        .replace("sqrt(m)", "m^0.5")
        .replace("√m", "m^0.5")
        .replace("sqrt(in)", "in^0.5");
    let chars: Vec<char> = s.chars().collect();
    let mut out = String::new();
    for (i, c) in chars.iter().enumerate() {
        let between_letters = i > 0
            && i + 1 < chars.len()
            && chars[i - 1].is_alphabetic()
            && chars[i + 1].is_alphabetic();
        match c {
            ' ' | '·' | '*' => {}
            '.' if between_letters => {}
            _ => out.extend(c.to_lowercase()),
        }
    }
    // "mD" (millidarcy) and "MPa" collide only through case for "md" vs "Md": Md is not a unit.
    out
}

/// A value as written: a bare number (SI) or a string with a unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Quantity {
    Number(f64),
    Text(String),
}

/// Why a quantity could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UnitError {
    #[error("'{0}' is not a number followed by a unit")]
    Malformed(String),
    #[error("unknown unit '{unit}' (for this key use {expected})")]
    Unknown {
        unit: String,
        expected: &'static str,
    },
    #[error("unit '{unit}' measures {found}, but this key needs {expected}")]
    WrongDimension {
        unit: String,
        found: &'static str,
        expected: &'static str,
    },
    #[error("the value is not a finite number")]
    NotFinite,
}

fn dimension_name(d: Dimension) -> &'static str {
    match d {
        Dimension::Length => "a length",
        Dimension::Time => "a time",
        Dimension::Pressure => "a pressure",
        Dimension::Viscosity => "a viscosity",
        Dimension::Permeability => "a permeability",
        Dimension::Rate => "a volume rate",
        Dimension::Volume => "a volume",
        Dimension::Compressibility => "a compressibility",
        Dimension::Toughness => "a fracture toughness",
        Dimension::Density => "a density",
        Dimension::StressGradient => "a stress gradient",
    }
}

impl Quantity {
    /// The value in SI units of `dim`.
    pub fn si(&self, dim: Dimension) -> Result<f64, UnitError> {
        let v = match self {
            Quantity::Number(v) => *v,
            Quantity::Text(text) => {
                let t = text.trim();
                // The number ends at the first space, or else at the first letter that is
                // not an exponent ("318um").
                let chars: Vec<(usize, char)> = t.char_indices().collect();
                let split = t.find(char::is_whitespace).or_else(|| {
                    chars.iter().enumerate().find_map(|(k, &(i, c))| {
                        let exponent = matches!(c, 'e' | 'E')
                            && k > 0
                            && chars
                                .get(k + 1)
                                .is_some_and(|&(_, n)| n.is_ascii_digit() || n == '-' || n == '+');
                        (i > 0 && c.is_alphabetic() && !exponent || c == 'µ' || c == 'μ')
                            .then_some(i)
                    })
                });
                let split = split.ok_or_else(|| UnitError::Malformed(text.clone()))?;
                let (num, unit) = t.split_at(split);
                let value: f64 = num
                    .trim()
                    .parse()
                    .map_err(|_| UnitError::Malformed(text.clone()))?;
                let key = normalise(unit);
                let entry = UNITS.iter().find(|(u, _, _)| *u == key);
                match entry {
                    None => {
                        return Err(UnitError::Unknown {
                            unit: unit.trim().to_string(),
                            expected: dim.examples(),
                        })
                    }
                    Some((_, d, f)) if *d == dim => value * f,
                    Some((_, d, _)) => {
                        return Err(UnitError::WrongDimension {
                            unit: unit.trim().to_string(),
                            found: dimension_name(*d),
                            expected: dimension_name(dim),
                        })
                    }
                }
            }
        };
        if v.is_finite() {
            Ok(v)
        } else {
            Err(UnitError::NotFinite)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q(s: &str) -> Quantity {
        Quantity::Text(s.into())
    }

    #[test]
    fn engineering_units_convert_to_si() {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        assert!(close(
            q("40.9 MPa").si(Dimension::Pressure).unwrap(),
            40.9e6
        ));
        assert!(close(
            q("50.33 GPa").si(Dimension::Pressure).unwrap(),
            50.33e9
        ));
        assert!(close(
            q("6500 psi").si(Dimension::Pressure).unwrap(),
            6500.0 * PSI
        ));
        assert!(close(q("3 cP").si(Dimension::Viscosity).unwrap(), 3e-3));
        assert!(close(
            q("0.001 mD").si(Dimension::Permeability).unwrap(),
            9.869233e-19
        ));
        assert!(close(
            q("1e-6 um2").si(Dimension::Permeability).unwrap(),
            1e-18
        ));
        assert!(close(
            q("1e-6 µm²").si(Dimension::Permeability).unwrap(),
            1e-18
        ));
        assert!(close(q("0.24 m3/s").si(Dimension::Rate).unwrap(), 0.24));
        assert!(close(
            q("90 bbl/min").si(Dimension::Rate).unwrap(),
            90.0 * BBL / 60.0
        ));
        assert!(close(q("30 ft").si(Dimension::Length).unwrap(), 9.144));
        assert!(close(q("318 um").si(Dimension::Length).unwrap(), 318e-6));
        assert!(close(q("2 min").si(Dimension::Time).unwrap(), 120.0));
        assert!(close(
            q("1 MPa m^0.5").si(Dimension::Toughness).unwrap(),
            1e6
        ));
        assert!(close(
            q("1e-9 1/Pa").si(Dimension::Compressibility).unwrap(),
            1e-9
        ));
        assert!(close(
            q("0.003 Pa·s").si(Dimension::Viscosity).unwrap(),
            3e-3
        ));
        assert!(close(
            q("0.003 Pa.s").si(Dimension::Viscosity).unwrap(),
            3e-3
        ));
        assert_eq!(Quantity::Number(2.5).si(Dimension::Length).unwrap(), 2.5);
    }

    #[test]
    fn bad_units_are_named() {
        let e = q("3 furlongs").si(Dimension::Length).unwrap_err();
        assert!(e.to_string().contains("unknown unit 'furlongs'"), "{e}");
        let e = q("3 MPa").si(Dimension::Length).unwrap_err();
        assert!(e.to_string().contains("measures a pressure"), "{e}");
        assert!(matches!(
            q("MPa").si(Dimension::Pressure),
            Err(UnitError::Malformed(_))
        ));
        assert!(matches!(
            Quantity::Number(f64::NAN).si(Dimension::Pressure),
            Err(UnitError::NotFinite)
        ));
        assert!(matches!(
            q("inf MPa").si(Dimension::Pressure),
            Err(UnitError::NotFinite)
        ));
    }
}

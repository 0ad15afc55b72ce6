//! Physical units of quantities, checked at compile time and converted to the model's
//! canonical units: millimetres, seconds, millimetres per second, degrees.

use std::fmt;

/// What a quantity measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dimension {
    Length,
    Time,
    Speed,
    Angle,
    /// A plain number: probabilities, counts.
    None,
}

impl Dimension {
    /// An example quantity, for hints.
    pub fn example(self) -> &'static str {
        match self {
            Dimension::Length => "12 mm",
            Dimension::Time => "8 s",
            Dimension::Speed => "50 mm/s",
            Dimension::Angle => "5 deg",
            Dimension::None => "0.5",
        }
    }

    pub fn canonical(self) -> &'static str {
        match self {
            Dimension::Length => "mm",
            Dimension::Time => "s",
            Dimension::Speed => "mm/s",
            Dimension::Angle => "deg",
            Dimension::None => "",
        }
    }
}

impl fmt::Display for Dimension {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Dimension::Length => "a length",
            Dimension::Time => "a time",
            Dimension::Speed => "a speed",
            Dimension::Angle => "an angle",
            Dimension::None => "a plain number",
        })
    }
}

const LENGTHS: [(&str, f64); 5] = [
    ("mm", 1.0),
    ("cm", 10.0),
    ("m", 1000.0),
    ("um", 0.001),
    ("in", 25.4),
];
const TIMES: [(&str, f64); 4] = [("s", 1.0), ("ms", 0.001), ("min", 60.0), ("h", 3600.0)];
const ANGLES: [(&str, f64); 2] = [("deg", 1.0), ("rad", 180.0 / std::f64::consts::PI)];

/// A unit as understood: its dimension and the factor to the canonical unit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Unit {
    pub dimension: Dimension,
    pub factor: f64,
}

/// Reads a unit such as `mm`, `min` or `mm/s`; `None` when unknown.
pub fn parse_unit(text: &str) -> Option<Unit> {
    let find = |table: &[(&str, f64)], t: &str| table.iter().find(|(n, _)| *n == t).map(|x| x.1);
    if let Some((num, den)) = text.split_once('/') {
        let l = find(&LENGTHS, num)?;
        let t = find(&TIMES, den)?;
        return Some(Unit {
            dimension: Dimension::Speed,
            factor: l / t,
        });
    }
    let (dimension, factor) = if let Some(f) = find(&LENGTHS, text) {
        (Dimension::Length, f)
    } else if let Some(f) = find(&TIMES, text) {
        (Dimension::Time, f)
    } else if let Some(f) = find(&ANGLES, text) {
        (Dimension::Angle, f)
    } else {
        return None;
    };
    Some(Unit { dimension, factor })
}

/// Every unit name, for "did you mean" suggestions.
pub fn known_units() -> Vec<String> {
    let mut all: Vec<String> = LENGTHS
        .iter()
        .chain(&TIMES)
        .chain(&ANGLES)
        .map(|(n, _)| n.to_string())
        .collect();
    for (l, _) in LENGTHS {
        for (t, _) in TIMES {
            all.push(format!("{l}/{t}"));
        }
    }
    all
}

/// Length units a mesh file may be in (`units: mm`).
pub fn length_factor(text: &str) -> Option<f64> {
    LENGTHS.iter().find(|(n, _)| *n == text).map(|x| x.1)
}

pub fn length_unit_names() -> Vec<&'static str> {
    LENGTHS.iter().map(|x| x.0).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_convert_to_canonical() {
        let u = |t| parse_unit(t).map(|u| (u.dimension, u.factor));
        assert_eq!(u("cm"), Some((Dimension::Length, 10.0)));
        assert_eq!(u("min"), Some((Dimension::Time, 60.0)));
        assert_eq!(u("m/s"), Some((Dimension::Speed, 1000.0)));
        assert_eq!(u("mm/min"), Some((Dimension::Speed, 1.0 / 60.0)));
        assert_eq!(u("deg"), Some((Dimension::Angle, 1.0)));
        assert!((parse_unit("rad").map_or(0.0, |u| u.factor) - 57.29577951308232).abs() < 1e-12);
    }

    #[test]
    fn nonsense_units_are_unknown() {
        for t in ["mmm", "s/mm", "deg/s", "", "mm/", "/s"] {
            assert_eq!(parse_unit(t), None, "{t}");
        }
    }
}

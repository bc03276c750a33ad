//! `--targets k=0.005%,heading=0.5arcmin`: accuracy targets with their units.

use odoins_attitude::{RAD_PER_ARCMIN, RAD_PER_ARCSEC};
use odoins_filter::idx;
use serde::{Deserialize, Serialize};

/// The quantity a target constrains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetKey {
    /// Odometer scale factor `k` (dimensionless).
    K,
    /// Mounting angle αx (rad).
    AlphaX,
    /// Mounting angle αz (rad).
    AlphaZ,
    /// Lever arm, x (m).
    LeverX,
    /// Lever arm, y (m).
    LeverY,
    /// Lever arm, z (m).
    LeverZ,
    /// Lever arm, the largest axis σ (m).
    Lever,
    /// Pitch (rad).
    Pitch,
    /// Roll (rad).
    Roll,
    /// Heading (rad).
    Heading,
}

/// What the value of a key is measured in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dimension {
    Ratio,
    Angle,
    Length,
}

impl TargetKey {
    const ALL: [(&'static str, Self); 10] = [
        ("k", Self::K),
        ("alpha_x", Self::AlphaX),
        ("alpha_z", Self::AlphaZ),
        ("lever_x", Self::LeverX),
        ("lever_y", Self::LeverY),
        ("lever_z", Self::LeverZ),
        ("lever", Self::Lever),
        ("pitch", Self::Pitch),
        ("roll", Self::Roll),
        ("heading", Self::Heading),
    ];

    /// The key as written in `--targets`.
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(_, k)| *k == self)
            .map_or("?", |(n, _)| n)
    }

    fn dimension(self) -> Dimension {
        match self {
            Self::K => Dimension::Ratio,
            Self::AlphaX | Self::AlphaZ | Self::Pitch | Self::Roll | Self::Heading => {
                Dimension::Angle
            }
            Self::LeverX | Self::LeverY | Self::LeverZ | Self::Lever => Dimension::Length,
        }
    }

    /// This quantity's σ (SI) from the state σ and the Euler-angle σ.
    pub fn sigma_in(self, sigma: &[f64; idx::N], euler_rad: &[f64; 3]) -> f64 {
        let l = idx::LEVER.start;
        match self {
            Self::K => sigma[idx::K],
            Self::AlphaX => sigma[idx::AX],
            Self::AlphaZ => sigma[idx::AZ],
            Self::LeverX => sigma[l],
            Self::LeverY => sigma[l + 1],
            Self::LeverZ => sigma[l + 2],
            Self::Lever => sigma[l].max(sigma[l + 1]).max(sigma[l + 2]),
            Self::Pitch => euler_rad[0],
            Self::Roll => euler_rad[1],
            Self::Heading => euler_rad[2],
        }
    }

    /// A value in SI in the key's display unit, with the unit.
    pub fn display(self, si: f64) -> String {
        match self.dimension() {
            Dimension::Ratio => format!("{:.5} %", si * 100.0),
            Dimension::Angle => format!("{:.4}′", si / RAD_PER_ARCMIN),
            Dimension::Length => format!("{:.4} m", si),
        }
    }
}

/// One target: the σ a quantity must reach (SI).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// The quantity.
    pub key: TargetKey,
    /// The largest acceptable 1σ (SI: dimensionless, rad, m).
    pub sigma_si: f64,
}

/// Parses `key=value+unit` items separated by commas. Units: `k` in `%` or `ppm`;
/// angles (`alpha_x`, `alpha_z`, `pitch`, `roll`, `heading`) in `arcmin`
/// (or `′`, `'`), `arcsec` or `deg`; lever arm (`lever`, `lever_x`, …) in `m`, `cm`
/// or `mm`. The unit is required: a bare number is refused.
pub fn parse_targets(s: &str) -> Result<Vec<Target>, &'static str> {
    let mut out = Vec::new();
    for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
        let (name, value) = item
            .split_once('=')
            .ok_or("each target is key=value with a unit, e.g. k=0.005%")?;
        let key = TargetKey::ALL
            .iter()
            .find(|(n, _)| *n == name.trim())
            .map(|(_, k)| *k)
            .ok_or(
                "unknown key (k, alpha_x, alpha_z, lever, lever_x, lever_y, lever_z, pitch, roll, heading)",
            )?;
        let value = value.trim();
        let split = value
            .find(|c: char| {
                !(c.is_ascii_digit() || c == '.' || c == 'e' || c == 'E' || c == '-' || c == '+')
            })
            .ok_or("a value needs its unit (%, ppm, arcmin, arcsec, deg, m, cm, mm)")?;
        let (num, unit) = value.split_at(split);
        let x: f64 = num.parse().map_err(|_| "not a number before the unit")?;
        if !(x.is_finite() && x > 0.0) {
            return Err("a target must be a positive, finite σ");
        }
        let scale = match (key.dimension(), unit.trim()) {
            (Dimension::Ratio, "%") => 1e-2,
            (Dimension::Ratio, "ppm") => 1e-6,
            (Dimension::Angle, "arcmin" | "′" | "'") => RAD_PER_ARCMIN,
            (Dimension::Angle, "arcsec" | "″" | "\"") => RAD_PER_ARCSEC,
            (Dimension::Angle, "deg" | "°") => 1f64.to_radians(),
            (Dimension::Length, "m") => 1.0,
            (Dimension::Length, "cm") => 1e-2,
            (Dimension::Length, "mm") => 1e-3,
            _ => {
                return Err(
                    "wrong unit for this key (k: % or ppm; angles: arcmin, arcsec or deg; lever arm: m, cm or mm)",
                );
            }
        };
        if out.iter().any(|t: &Target| t.key == key) {
            return Err("a key is given twice");
        }
        out.push(Target {
            key,
            sigma_si: x * scale,
        });
    }
    if out.is_empty() {
        return Err("no target given");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_units_and_refuses_bare_numbers() {
        let t = parse_targets("k=0.005%,heading=0.5arcmin, lever=5cm").expect("valid");
        assert_eq!(t.len(), 3);
        assert_eq!(t[0].key, TargetKey::K);
        assert!((t[0].sigma_si - 5e-5).abs() < 1e-18);
        assert!((t[1].sigma_si - 0.5 * RAD_PER_ARCMIN).abs() < 1e-18);
        assert!((t[2].sigma_si - 0.05).abs() < 1e-15);
        assert!((parse_targets("k=18ppm").expect("ppm")[0].sigma_si - 18e-6).abs() < 1e-18);
        for bad in [
            "k=0.005",
            "heading=0.5%",
            "lever=1arcmin",
            "speed=1m",
            "k=-1%",
            "k=1%,k=2%",
            "",
        ] {
            assert!(parse_targets(bad).is_err(), "{bad}");
        }
    }
}

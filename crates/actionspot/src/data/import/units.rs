//! Length units of a KIT-format source. The motion-capture sample writes millimetres, the ZED
//! depth-camera sample metres (`../shared/kit-bimacs-zed/README.md`); nothing in the files says
//! which, so the importer decides from the box sizes and `--units` overrides it.

use super::kit::Object;
use std::str::FromStr;

/// A source's length unit: the factor from its boxes to the importer's millimetres.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Units {
    /// Millimetres (e.g. the KIT motion-capture sample).
    Mm,
    /// Metres (e.g. the KIT ZED sample and the shipped data).
    M,
}

impl Units {
    /// Factor that turns this unit into millimetres (the importer's internal unit).
    pub fn to_mm(self) -> f64 {
        match self {
            Units::Mm => 1.0,
            Units::M => 1000.0,
        }
    }
    /// The unit as `--units` and the import summary spell it.
    pub fn name(self) -> &'static str {
        match self {
            Units::Mm => "mm",
            Units::M => "m",
        }
    }
}

/// `--units`: decided from the data, or forced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnitsChoice {
    /// Decide from the median box size ([`decide`]).
    Auto,
    /// This unit, whatever the boxes look like.
    Fixed(Units),
}

impl FromStr for UnitsChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(UnitsChoice::Auto),
            "mm" => Ok(UnitsChoice::Fixed(Units::Mm)),
            "m" => Ok(UnitsChoice::Fixed(Units::M)),
            _ => Err(format!("expected auto, mm or m, found {s:?}")),
        }
    }
}

/// Median box extent below which a source is in metres. Tabletop objects and hands are
/// 50-300 mm across (0.05-0.3 m): the median largest box side is about 200 in millimetres
/// (motion-capture sample) and about 0.15 in metres (ZED sample). 5 separates the two by a
/// factor of 25 or more on either side: a 5 m box or a 5 mm box is not a hand or a bowl.
pub const METRES_BELOW: f64 = 5.0;

/// Median over all boxes of their largest side, in the source's unit (`None` without boxes).
pub fn median_extent<'a>(objects: impl Iterator<Item = &'a Object>) -> Option<f64> {
    let mut sides: Vec<f64> = objects
        .map(|o| {
            let b = &o.bounding_box;
            (b.x1 - b.x0)
                .abs()
                .max((b.y1 - b.y0).abs())
                .max((b.z1 - b.z0).abs())
        })
        .collect();
    if sides.is_empty() {
        return None;
    }
    sides.sort_by(f64::total_cmp);
    Some(sides[sides.len() / 2])
}

/// The unit implied by a median box extent (see [`METRES_BELOW`]).
pub fn decide(median: f64) -> Units {
    if median < METRES_BELOW {
        Units::M
    } else {
        Units::Mm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_follow_the_box_sizes() {
        assert_eq!(decide(200.0), Units::Mm);
        assert_eq!(decide(0.15), Units::M);
        assert_eq!("m".parse::<UnitsChoice>(), Ok(UnitsChoice::Fixed(Units::M)));
        assert!("cm".parse::<UnitsChoice>().is_err());
        assert_eq!(median_extent(std::iter::empty()), None);
    }
}

//! Standard displacement shapes for tests and benchmarks of deformed rendering: a press
//! (a smooth dent under a hand) and a wind billow. They stand in for the physics solver's
//! fields and are plain DESIGN §8 grids, so the generator renders them exactly
//! ([`crate::generate_tapestry`] with `displacement`) and the renderer maps through the
//! very same bilinear field.

use std::fmt;
use std::str::FromStr;

use selvedge_types::scene::{DisplacementField, SheetSpec};

use crate::SynthError;

/// Default node spacing of the shape grids, metres (the bilinear field is what both the
/// generator and the renderer use, so this only sets how smooth the shape is).
pub const SHAPE_SPACING_M: f64 = 0.01;

/// A named shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DisplacementShape {
    /// [`PressShape::default_for`]: a 6 cm dent at the sheet centre.
    Press,
    /// [`WindShape::default_for`]: a 4 cm billow, zero along the pinned top edge.
    Wind,
}

impl DisplacementShape {
    /// Every shape, in order.
    pub const ALL: [DisplacementShape; 2] = [DisplacementShape::Press, DisplacementShape::Wind];

    /// The shape's name (`press`, `wind`).
    pub fn name(self) -> &'static str {
        match self {
            DisplacementShape::Press => "press",
            DisplacementShape::Wind => "wind",
        }
    }

    /// The shape's default field on `sheet` (node spacing [`SHAPE_SPACING_M`]).
    pub fn field(self, sheet: &SheetSpec) -> Result<DisplacementField, SynthError> {
        match self {
            DisplacementShape::Press => PressShape::default_for(sheet).field(sheet, SHAPE_SPACING_M),
            DisplacementShape::Wind => WindShape::default_for(sheet).field(sheet, SHAPE_SPACING_M),
        }
    }
}

impl fmt::Display for DisplacementShape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for DisplacementShape {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "press" => Ok(DisplacementShape::Press),
            "wind" => Ok(DisplacementShape::Wind),
            other => Err(format!("unknown displacement shape {other:?} (available: press, wind)")),
        }
    }
}

/// A press: u_n = −depth·b(r), b = (1 − r²/R²)² inside radius R (zero value and slope at
/// r = R), plus an in-plane pull of the weave towards the centre, −pull·b(r)·(r⃗/R).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PressShape {
    /// Material coordinates (s, t) of the centre, metres.
    pub centre_m: [f64; 2],
    /// Radius R, metres.
    pub radius_m: f64,
    /// Depth at the centre, metres (positive: into the sheet, along −n).
    pub depth_m: f64,
    /// Scale of the in-plane pull, metres (the largest in-plane motion is 0.29 × this).
    pub pull_m: f64,
}

impl PressShape {
    /// 6 cm deep, R = 0.25 m, at the sheet centre, with a 1 cm pull scale (≈ 3 mm motion).
    pub fn default_for(sheet: &SheetSpec) -> Self {
        PressShape {
            centre_m: [0.5 * sheet.width_m, 0.5 * sheet.height_m],
            radius_m: 0.25,
            depth_m: 0.06,
            pull_m: 0.01,
        }
    }

    /// The displacement at (s, t).
    pub fn displacement(&self, s: f64, t: f64) -> [f64; 3] {
        let r = self.radius_m;
        let (ds, dt) = (s - self.centre_m[0], t - self.centre_m[1]);
        let q = 1.0 - (ds * ds + dt * dt) / (r * r);
        if q <= 0.0 {
            return [0.0; 3];
        }
        let b = q * q;
        [-self.pull_m * b * ds / r, -self.pull_m * b * dt / r, -self.depth_m * b]
    }

    /// The field on `sheet` with nodes about `spacing_m` apart.
    pub fn field(&self, sheet: &SheetSpec, spacing_m: f64) -> Result<DisplacementField, SynthError> {
        if !(self.radius_m.is_finite() && self.radius_m > 0.0) {
            return Err(SynthError::option("radius_m", format!("must be positive (found {})", self.radius_m)));
        }
        grid(sheet, spacing_m, |s, t| self.displacement(s, t))
    }
}

/// A wind billow: u_n = A·w(t)·(0.7 + 0.3 sin(3π s/W + 0.4))·(0.9 + 0.1 cos(4π t/H)) with
/// w(t) = sin(π/2 · (H − t)/H), zero at the pinned top edge t = H and largest at the hem;
/// the hem also rises and sways a little in-plane (a few mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindShape {
    /// Amplitude A, metres (positive: towards +n).
    pub amplitude_m: f64,
    /// Largest in-plane sway of the hem along s, metres.
    pub sway_m: f64,
    /// Largest rise of the hem along t, metres.
    pub lift_m: f64,
    /// Sheet width W, metres.
    pub width_m: f64,
    /// Sheet height H, metres.
    pub height_m: f64,
}

impl WindShape {
    /// A = 4 cm, 3 mm sway, 2 mm lift.
    pub fn default_for(sheet: &SheetSpec) -> Self {
        WindShape { amplitude_m: 0.04, sway_m: 0.003, lift_m: 0.002, width_m: sheet.width_m, height_m: sheet.height_m }
    }

    /// The displacement at (s, t).
    pub fn displacement(&self, s: f64, t: f64) -> [f64; 3] {
        use std::f64::consts::PI;
        let (w, h) = (self.width_m, self.height_m);
        let fade = (0.5 * PI * ((h - t) / h).clamp(0.0, 1.0)).sin();
        let across = 0.7 + 0.3 * (3.0 * PI * s / w + 0.4).sin();
        let along = 0.9 + 0.1 * (4.0 * PI * t / h).cos();
        [
            self.sway_m * fade * fade * (PI * s / w).sin(),
            self.lift_m * fade * fade,
            self.amplitude_m * fade * across * along,
        ]
    }

    /// The field on `sheet` with nodes about `spacing_m` apart.
    pub fn field(&self, sheet: &SheetSpec, spacing_m: f64) -> Result<DisplacementField, SynthError> {
        grid(sheet, spacing_m, |s, t| self.displacement(s, t))
    }
}

fn grid(
    sheet: &SheetSpec,
    spacing_m: f64,
    f: impl FnMut(f64, f64) -> [f64; 3],
) -> Result<DisplacementField, SynthError> {
    if !(spacing_m.is_finite() && spacing_m > 0.0) {
        return Err(SynthError::option("spacing_m", format!("must be positive (found {spacing_m})")));
    }
    let nodes = |extent: f64| ((extent / spacing_m).round() as usize).clamp(1, 4096) + 1;
    Ok(DisplacementField::from_fn(nodes(sheet.width_m), nodes(sheet.height_m), sheet.width_m, sheet.height_m, f)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn press_and_wind_have_their_stated_sizes() {
        let sheet = crate::tapestry_scene().sheet;
        let p = DisplacementShape::Press.field(&sheet).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((p.nx(), p.ny()), (101, 141));
        let c = p.sample(0.5, 0.7);
        assert!((c[2] + 0.06).abs() < 1e-12 && c[0].abs() < 1e-12, "{c:?}");
        let in_plane = p.u_s().iter().zip(p.u_t()).map(|(a, b)| a.hypot(*b)).fold(0.0, f64::max);
        assert!(in_plane > 0.002 && in_plane < 0.004, "{in_plane}");
        assert_eq!(p.sample(0.1, 0.2), [0.0; 3]);
        let w = DisplacementShape::Wind.field(&sheet).unwrap_or_else(|e| panic!("{e}"));
        let top = (0..w.nx()).map(|i| w.node(i, w.ny() - 1)).fold(0.0f64, |m, u| m.max(u[2].abs()));
        assert_eq!(top, 0.0, "the pinned edge stays put");
        let peak = w.u_n().iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((0.035..=0.04).contains(&peak), "{peak}");
        assert_eq!("wind".parse::<DisplacementShape>(), Ok(DisplacementShape::Wind));
        assert!("poke".parse::<DisplacementShape>().is_err());
    }
}

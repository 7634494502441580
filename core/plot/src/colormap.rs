//! The diverging blue–grey–red scale of the RL-SHAP diagram, normalized to the action range.

use serde::Serialize;

/// An sRGB colour, 8 bits per channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct Rgb(pub u8, pub u8, pub u8);

/// Colour of −1 (the strongest negative SHAP value: pushes the action towards braking).
pub const BLUE: Rgb = Rgb(30, 70, 220);
/// Colour of 0 (no influence).
pub const GREY: Rgb = Rgb(165, 165, 165);
/// Colour of +1 (the strongest positive SHAP value: pushes the action towards accelerating).
pub const RED: Rgb = Rgb(215, 30, 30);

/// The colour of a SHAP value `v` (action units): blue at −1, grey at 0, red at +1, linear in
/// sRGB in between and clamped outside [−1, 1]. NaN maps to grey.
pub fn colormap(v: f64) -> Rgb {
    let v = if v.is_nan() { 0.0 } else { v.clamp(-1.0, 1.0) };
    let (end, t) = if v < 0.0 { (BLUE, -v) } else { (RED, v) };
    let mix = |g: u8, e: u8| (f64::from(g) + (f64::from(e) - f64::from(g)) * t).round() as u8;
    Rgb(mix(GREY.0, end.0), mix(GREY.1, end.1), mix(GREY.2, end.2))
}

/// Number of colour steps the curves are drawn with (runs of equal step share one path).
pub(crate) const BUCKETS: i32 = 64;

/// The colour step of `v`: `-BUCKETS..=BUCKETS`.
pub(crate) fn bucket(v: f64) -> i32 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(-1.0, 1.0) };
    (v * f64::from(BUCKETS)).round() as i32
}

/// The colour of a colour step.
pub(crate) fn bucket_colour(b: i32) -> Rgb {
    colormap(f64::from(b) / f64::from(BUCKETS))
}

impl Rgb {
    /// A darker shade (for outlines).
    pub fn darker(self, f: f64) -> Rgb {
        let d = |c: u8| (f64::from(c) * (1.0 - f)).round() as u8;
        Rgb(d(self.0), d(self.1), d(self.2))
    }

    /// Whether a pixel reads as the red end of the scale (used by the figure tests).
    pub fn is_reddish(self) -> bool {
        let (r, g, b) = (i32::from(self.0), i32::from(self.1), i32::from(self.2));
        r >= 170 && r - g >= 60 && r - b >= 60
    }

    /// Whether a pixel reads as the blue end of the scale.
    pub fn is_bluish(self) -> bool {
        let (r, g, b) = (i32::from(self.0), i32::from(self.1), i32::from(self.2));
        b >= 170 && b - r >= 60 && b - g >= 40
    }
}

impl From<Rgb> for plotters::style::RGBColor {
    fn from(c: Rgb) -> Self {
        plotters::style::RGBColor(c.0, c.1, c.2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_and_centre() {
        assert_eq!(colormap(-1.0), BLUE);
        assert_eq!(colormap(0.0), GREY);
        assert_eq!(colormap(1.0), RED);
        assert!(colormap(-1.0).is_bluish() && !colormap(-1.0).is_reddish());
        assert!(colormap(1.0).is_reddish() && !colormap(1.0).is_bluish());
        let g = colormap(0.0);
        assert!(!g.is_reddish() && !g.is_bluish());
        assert!(g.0 == g.1 && g.1 == g.2, "0 is a neutral grey: {g:?}");
    }

    #[test]
    fn clamped_outside_the_action_range() {
        assert_eq!(colormap(-3.5), BLUE);
        assert_eq!(colormap(1.0001), RED);
        assert_eq!(colormap(f64::INFINITY), RED);
        assert_eq!(colormap(f64::NEG_INFINITY), BLUE);
        assert_eq!(colormap(f64::NAN), GREY);
    }

    #[test]
    fn monotone_and_symmetric() {
        // Red channel rises and blue channel falls from −1 to +1 (never backwards).
        let mut prev = colormap(-1.0);
        for i in -99..=100 {
            let c = colormap(f64::from(i) / 100.0);
            assert!(c.0 >= prev.0 && c.2 <= prev.2, "{i}: {prev:?} -> {c:?}");
            prev = c;
        }
        // Half way is half way between grey and the end, and still reads as its side.
        assert_eq!(colormap(0.5), Rgb(190, 98, 98));
        assert!(colormap(0.5).is_reddish());
        assert!(colormap(-0.5).is_bluish());
        // Weak influences stay greyish (the paper's "mostly grey" diagrams).
        assert!(!colormap(0.1).is_reddish() && !colormap(-0.1).is_bluish());
    }

    #[test]
    fn buckets_cover_the_scale() {
        assert_eq!(bucket(-1.0), -BUCKETS);
        assert_eq!(bucket(0.0), 0);
        assert_eq!(bucket(7.0), BUCKETS);
        assert_eq!(bucket_colour(BUCKETS), RED);
        assert_eq!(bucket_colour(-BUCKETS), BLUE);
        assert_eq!(bucket_colour(bucket(0.004)), GREY);
    }
}

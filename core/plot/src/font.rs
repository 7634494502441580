//! The embedded font: DejaVu Sans (Bitstream Vera licence) from the `dejavu` crate, registered
//! with plotters' `ab_glyph` text backend under the family `DejaVu Sans, sans-serif` (the SVG
//! figures name it so viewers pick DejaVu Sans or their own sans-serif). No system fonts needed.

use crate::PlotError;
use std::sync::OnceLock;

/// Font family name the figures use.
pub(crate) const FAMILY: &str = "DejaVu Sans, sans-serif";

/// Registers the font once per process.
pub(crate) fn ensure() -> Result<(), PlotError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font(
            FAMILY,
            plotters::style::FontStyle::Normal,
            dejavu::sans::regular(),
        )
        .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

/// The embedded font for the raster backend's own text drawing.
pub(crate) fn font_ref() -> Result<ab_glyph::FontRef<'static>, PlotError> {
    static FONT: OnceLock<Option<ab_glyph::FontRef<'static>>> = OnceLock::new();
    FONT.get_or_init(|| ab_glyph::FontRef::try_from_slice(dejavu::sans::regular()).ok())
        .clone()
        .ok_or(PlotError::Font)
}

/// Registers the font also as `sans-serif`, the family plotters' default label, mesh and
/// legend styles ask for (the learning curve draws through plotters' own text).
pub(crate) fn ensure_sans_serif() -> Result<(), PlotError> {
    ensure()?;
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font(
            "sans-serif",
            plotters::style::FontStyle::Normal,
            dejavu::sans::regular(),
        )
        .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

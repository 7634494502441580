//! A wrapper around a raster backend that fixes two things plotters 0.3 draws poorly:
//! text (its `ab_glyph` path drops each glyph's side bearing, so letters sit unevenly) and
//! thick lines (its polygon outline of a long polyline leaves notches at every joint).
//! Everything else goes to the wrapped backend unchanged.

use ab_glyph::{point, Font, FontRef, PxScale, ScaleFont};
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingBackend, DrawingErrorKind,
};

pub(crate) struct Crisp<B> {
    inner: B,
    font: FontRef<'static>,
}

impl<B: DrawingBackend> Crisp<B> {
    pub(crate) fn new(inner: B, font: FontRef<'static>) -> Self {
        Crisp { inner, font }
    }
}

type Res<B> = Result<(), DrawingErrorKind<<B as DrawingBackend>::ErrorType>>;

impl<B: DrawingBackend> DrawingBackend for Crisp<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }

    fn ensure_prepared(&mut self) -> Res<B> {
        self.inner.ensure_prepared()
    }

    fn present(&mut self) -> Res<B> {
        self.inner.present()
    }

    fn draw_pixel(&mut self, p: BackendCoord, c: BackendColor) -> Res<B> {
        self.inner.draw_pixel(p, c)
    }

    fn draw_line<S: BackendStyle>(&mut self, a: BackendCoord, b: BackendCoord, s: &S) -> Res<B> {
        if s.stroke_width() <= 1 {
            return self.inner.draw_line(a, b, s);
        }
        self.draw_path([a, b], s)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        a: BackendCoord,
        b: BackendCoord,
        s: &S,
        fill: bool,
    ) -> Res<B> {
        self.inner.draw_rect(a, b, s, fill)
    }

    /// Thick paths as `w` parallel one-pixel lines (offset across each segment's major axis)
    /// with a `w × w` square at every vertex, so joints are solid.
    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        s: &S,
    ) -> Res<B> {
        let w = s.stroke_width() as i32;
        if w <= 1 {
            return self.inner.draw_path(path, s);
        }
        let c = s.color();
        if c.alpha == 0.0 {
            return Ok(());
        }
        let lo = -(w - 1) / 2;
        let hi = lo + w - 1;
        let mut prev: Option<BackendCoord> = None;
        for p in path {
            if let Some(a) = prev {
                let x_major = (p.0 - a.0).abs() >= (p.1 - a.1).abs();
                for o in lo..=hi {
                    let (oa, ob) = if x_major {
                        ((a.0, a.1 + o), (p.0, p.1 + o))
                    } else {
                        ((a.0 + o, a.1), (p.0 + o, p.1))
                    };
                    self.inner.draw_line(oa, ob, &c)?;
                }
            }
            self.inner
                .draw_rect((p.0 + lo, p.1 + lo), (p.0 + hi, p.1 + hi), &c, true)?;
            prev = Some(p);
        }
        Ok(())
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        s: &S,
        fill: bool,
    ) -> Res<B> {
        self.inner.draw_circle(center, radius, s, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        s: &S,
    ) -> Res<B> {
        self.inner.fill_polygon(vert, s)
    }

    /// Text laid out with advances, kerning and side bearings, anchored on the font's ascent
    /// and descent, rotated as asked, blended by glyph coverage.
    fn draw_text<S: BackendTextStyle>(&mut self, text: &str, s: &S, pos: BackendCoord) -> Res<B> {
        let colour = s.color();
        if colour.alpha == 0.0 {
            return Ok(());
        }
        let scale = PxScale::from(s.size() as f32);
        let font = self.font.as_scaled(scale);
        let mut pen = 0.0f32;
        let mut prev = None;
        let mut glyphs = Vec::with_capacity(text.len());
        for ch in text.chars() {
            let id = font.glyph_id(ch);
            if let Some(p) = prev {
                pen += font.kern(p, id);
            }
            glyphs.push((id, pen));
            pen += font.h_advance(id);
            prev = Some(id);
        }
        let anchor = s.anchor();
        let dx = match anchor.h_pos {
            HPos::Left => 0.0,
            HPos::Center => -pen / 2.0,
            HPos::Right => -pen,
        };
        let (ascent, descent) = (font.ascent(), font.descent());
        let baseline = match anchor.v_pos {
            VPos::Top => ascent,
            VPos::Center => (ascent + descent) / 2.0,
            VPos::Bottom => descent,
        }
        .round();
        let transform = s.transform();
        let (w, h) = self.inner.get_size();
        let (w, h) = (w as i32, h as i32);
        for (id, x) in glyphs {
            let g = id.with_scale_and_position(scale, point((x + dx).round(), baseline));
            let Some(outline) = self.font.outline_glyph(g) else {
                continue; // spaces
            };
            let b = outline.px_bounds();
            let (bx, by) = (b.min.x as i32, b.min.y as i32);
            let mut pixels = Vec::new();
            outline.draw(|x, y, cov| {
                if cov > 0.0 {
                    pixels.push((bx + x as i32, by + y as i32, cov));
                }
            });
            for (x, y, cov) in pixels {
                let (x, y) = transform.transform(x, y);
                let (x, y) = (pos.0 + x, pos.1 + y);
                if x >= 0 && y >= 0 && x < w && y < h {
                    self.inner
                        .draw_pixel((x, y), colour.mix(f64::from(cov.min(1.0))))?;
                }
            }
        }
        Ok(())
    }

    fn estimate_text_size<S: BackendTextStyle>(
        &self,
        text: &str,
        s: &S,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        self.inner.estimate_text_size(text, s)
    }

    fn blit_bitmap(&mut self, pos: BackendCoord, size: (u32, u32), src: &[u8]) -> Res<B> {
        self.inner.blit_bitmap(pos, size, src)
    }
}

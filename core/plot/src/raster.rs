//! Decoded PNG figures and pixel queries, for checking what a figure shows.

use crate::{PixelRect, PlotError, Rgb};

/// An RGB image, row-major, 3 bytes a pixel.
#[derive(Debug, Clone)]
pub struct Raster {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl Raster {
    /// Decodes an 8-bit RGB or RGBA PNG (alpha is dropped).
    pub fn decode_png(bytes: &[u8]) -> Result<Raster, PlotError> {
        let e = |e: png::DecodingError| PlotError::Png(crate::Cause::new(e));
        let mut dec = png::Decoder::new(bytes);
        dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
        let mut reader = dec.read_info().map_err(e)?;
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).map_err(e)?;
        let channels = match info.color_type {
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            other => return Err(PlotError::PngColour(format!("{other:?}"))),
        };
        let rgb = buf[..info.buffer_size()]
            .chunks_exact(channels)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        Ok(Raster {
            width: info.width,
            height: info.height,
            rgb,
        })
    }

    /// The pixel at `(x, y)` (white outside the image).
    pub fn pixel(&self, x: u32, y: u32) -> Rgb {
        if x >= self.width || y >= self.height {
            return Rgb(255, 255, 255);
        }
        let i = 3 * (y as usize * self.width as usize + x as usize);
        Rgb(self.rgb[i], self.rgb[i + 1], self.rgb[i + 2])
    }

    /// Number of pixels in `r` for which `pred` holds.
    pub fn count(&self, r: PixelRect, pred: impl Fn(Rgb) -> bool) -> usize {
        (r.y0..r.y1.min(self.height))
            .map(|y| {
                (r.x0..r.x1.min(self.width))
                    .filter(|&x| pred(self.pixel(x, y)))
                    .count()
            })
            .sum()
    }

    /// The row of `r` with the most pixels for which `pred` holds: `(row, count)`.
    pub fn best_row(&self, r: PixelRect, pred: impl Fn(Rgb) -> bool) -> (u32, u32) {
        let mut best = (r.y0, 0);
        for y in r.y0..r.y1.min(self.height) {
            let n = (r.x0..r.x1.min(self.width))
                .filter(|&x| pred(self.pixel(x, y)))
                .count() as u32;
            if n > best.1 {
                best = (y, n);
            }
        }
        best
    }

    /// The column of `r` with the most pixels for which `pred` holds: `(column, count)`.
    pub fn best_column(&self, r: PixelRect, pred: impl Fn(Rgb) -> bool) -> (u32, u32) {
        let mut best = (r.x0, 0);
        for x in r.x0..r.x1.min(self.width) {
            let n = (r.y0..r.y1.min(self.height))
                .filter(|&y| pred(self.pixel(x, y)))
                .count() as u32;
            if n > best.1 {
                best = (x, n);
            }
        }
        best
    }

    /// The share of pixels in `r` that differ from white.
    pub fn ink(&self, r: PixelRect) -> f64 {
        let total = u64::from(r.x1.saturating_sub(r.x0)) * u64::from(r.y1.saturating_sub(r.y0));
        if total == 0 {
            return 0.0;
        }
        self.count(r, |p| p != Rgb(255, 255, 255)) as f64 / total as f64
    }
}

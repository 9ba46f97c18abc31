//! Text for the PNGs without plotters' glyph clipping.
//!
//! plotters 0.3.7 (`ttf` feature) rasterises each glyph on a canvas whose left edge is the
//! glyph's origin, so ink left of the origin is cut off: DejaVu Sans's `j` hooks to the left,
//! and at most sizes (10, 12, 13, 20 px; not 14, 16) only its descender survived, the
//! `period ,itter` of `latency-percentiles.png`. [`Unclipped`] wraps a backend and draws text
//! with the same font, metrics and layout but a margin around each glyph's canvas.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use font_kit::canvas::{Canvas, Format, RasterizationOptions};
use font_kit::family_name::FamilyName;
use font_kit::font::Font;
use font_kit::hinting::HintingOptions;
use font_kit::properties::{Properties, Style, Weight};
use font_kit::source::SystemSource;
use pathfinder_geometry::transform2d::Transform2F;
use pathfinder_geometry::vector::{Vector2F, Vector2I};
use plotters::prelude::*;
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind, FontStyle,
    text_anchor::{HPos, VPos},
};

/// A backend whose text keeps the ink left of each glyph's origin.
pub struct Unclipped<DB>(pub DB);

/// The bytes of each (family, style) font, or None where fontconfig has none.
type FontFiles = HashMap<(String, String), Option<Arc<Vec<u8>>>>;

/// Fonts by (family, style), loaded once (font-kit's `Font` is not `Sync`: kept as bytes).
fn font(family: &str, style: FontStyle) -> Option<Font> {
    static FONTS: OnceLock<Mutex<FontFiles>> = OnceLock::new();
    let mut fonts = FONTS.get_or_init(Default::default).lock().ok()?;
    let bytes = fonts
        .entry((family.to_string(), style.as_str().to_string()))
        .or_insert_with(|| {
            let mut properties = Properties::new();
            match style {
                FontStyle::Normal => properties.style(Style::Normal),
                FontStyle::Italic => properties.style(Style::Italic),
                FontStyle::Oblique => properties.style(Style::Oblique),
                FontStyle::Bold => properties.weight(Weight::BOLD),
            };
            let name = match family {
                "serif" => FamilyName::Serif,
                "sans-serif" => FamilyName::SansSerif,
                "monospace" => FamilyName::Monospace,
                other => FamilyName::Title(other.to_string()),
            };
            let handle = SystemSource::new()
                .select_best_match(&[name, FamilyName::SansSerif], &properties)
                .ok()?;
            handle.load().ok()?.copy_font_data()
        })
        .clone()?;
    Font::from_bytes(bytes, 0).ok()
}

/// Calls `draw(x, y, alpha)` for the pixels of `text` at `size` px, with plotters' metrics
/// (em = size / 1.24, baseline 0.24 em up from the bottom of the line box).
fn draw_glyphs(font: &Font, size: f64, text: &str, mut draw: impl FnMut(i32, i32, f32)) {
    let em = (size / 1.24) as f32;
    let units = font.metrics().units_per_em as f32;
    let margin = (size / 2.0).ceil() as i32;
    let side = size.ceil() as i32 + 2 * margin;
    let base_y = -((0.24 * em) as i32);
    let mut x = 0f32;
    let mut canvas = Canvas::new(Vector2I::splat(side), Format::A8);
    for c in text.chars() {
        let Some(glyph) = font.glyph_for_char(c).or_else(|| font.glyph_for_char('?')) else {
            continue;
        };
        canvas.pixels.fill(0);
        let at = Transform2F::from_translation(Vector2F::new(margin as f32, em + margin as f32));
        if font
            .rasterize_glyph(
                &mut canvas,
                glyph,
                em,
                at,
                HintingOptions::None,
                RasterizationOptions::GrayscaleAa,
            )
            .is_ok()
        {
            let origin_x = x as i32 - margin;
            let origin_y = base_y - margin;
            for dy in 0..side {
                for dx in 0..side {
                    let a = canvas.pixels[(dy * canvas.stride as i32 + dx) as usize];
                    if a > 0 {
                        draw(origin_x + dx, origin_y + dy, f32::from(a) / 255.0);
                    }
                }
            }
        }
        x += font.advance(glyph).map_or(0.0, |a| a.x()) * em / units;
    }
}

impl<DB: DrawingBackend> DrawingBackend for Unclipped<DB> {
    type ErrorType = DB::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }
    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        self.0.ensure_prepared()
    }
    fn present(&mut self) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        self.0.present()
    }
    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        self.0.draw_pixel(point, color)
    }
    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        self.0.draw_line(from, to, style)
    }
    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        self.0.draw_rect(upper_left, bottom_right, style, fill)
    }
    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        self.0.draw_path(path, style)
    }
    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        self.0.draw_circle(center, radius, style, fill)
    }
    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        self.0.fill_polygon(vert, style)
    }
    fn estimate_text_size<S: BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
    ) -> Result<(u32, u32), DrawingErrorKind<DB::ErrorType>> {
        self.0.estimate_text_size(text, style)
    }
    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        (iw, ih): (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        self.0.blit_bitmap(pos, (iw, ih), src)
    }

    /// plotters' default `draw_text` (layout box, anchor, rotation) over [`draw_glyphs`].
    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let Some(font) = font(style.family().as_str(), style.style()) else {
            return self.0.draw_text(text, style, pos);
        };
        let ((min_x, min_y), (max_x, max_y)) = style
            .layout_box(text)
            .map_err(|e| DrawingErrorKind::FontError(Box::new(e)))?;
        let (width, height) = (max_x - min_x, max_y - min_y);
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let transform = style.transform();
        let (w, h) = self.get_size();
        let mut result = Ok(());
        draw_glyphs(&font, style.size(), text, |x, y, alpha| {
            let (x, y) = transform.transform(x + dx - min_x, y + dy - min_y);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if result.is_ok() && x >= 0 && x < w as i32 && y >= 0 && y < h as i32 {
                let c = BackendColor {
                    alpha: color.alpha * f64::from(alpha),
                    rgb: color.rgb,
                };
                result = self.0.draw_pixel((x, y), c);
            }
        });
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ink (summed alpha) of `text` drawn at `size` px through `Unclipped`.
    fn ink(text: &str, size: f64) -> u64 {
        let mut buf = vec![255u8; 200 * 100 * 3];
        {
            let root =
                Unclipped(BitMapBackend::with_buffer(&mut buf, (200, 100))).into_drawing_area();
            root.draw(&Text::new(
                text.to_string(),
                (50, 30),
                ("sans-serif", size).into_font(),
            ))
            .unwrap();
            root.present().unwrap();
        }
        buf.iter().map(|&v| u64::from(255 - v)).sum()
    }

    #[test]
    fn a_j_keeps_its_stem_at_every_size() {
        // At 14 px plotters' own glyphs happen to be whole; at 12 and 13 px they lost all but
        // the descender of `j`. Ink grows with the square of the size.
        let whole = ink("j", 14.0) as f64 / 14.0f64.powi(2);
        for size in [10.0, 12.0, 13.0, 20.0] {
            let per_px2 = ink("j", size) as f64 / f64::powi(size, 2);
            assert!(
                (0.7..1.4).contains(&(per_px2 / whole)),
                "`j` at {size} px has {per_px2:.1} ink per px², at 14 px {whole:.1}"
            );
        }
    }
}

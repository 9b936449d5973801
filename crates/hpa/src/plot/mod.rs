//! Figures: one plotting code path for `hpa simulate --plot`, `hpa mpc --plot` and
//! `hpa reproduce`.
//!
//! A figure is plain data ([`StackFigure`]: panels of time series over a shared time axis;
//! [`BarFigure`]: grouped bars per case), built from a run's record by [`figures`], and rendered
//! to SVG or PNG by [`render`]. Text is set in DejaVu Sans, compiled into the binary, so a PNG
//! renders the same on a machine without any system font.

pub mod bars;
pub mod decimate;
pub mod figures;
pub mod stack;
pub mod style;

use std::path::Path;
use std::sync::Once;

use anyhow::{Result, anyhow, bail};
use plotters::prelude::*;

pub use bars::BarFigure;
pub use stack::StackFigure;

/// The font family name the figures ask for (registered from the embedded TTF files).
pub const FONT: &str = "sans-serif";

static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static DEJAVU_SANS_BOLD: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans-Bold.ttf");

/// Register the embedded fonts with plotters (once per process).
pub fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a fixed, known-good TTF; failure would be a build defect.
        plotters::style::register_font(FONT, FontStyle::Normal, DEJAVU_SANS)
            .map_err(|_| ())
            .expect("embedded DejaVuSans.ttf is a valid font");
        plotters::style::register_font(FONT, FontStyle::Bold, DEJAVU_SANS_BOLD)
            .map_err(|_| ())
            .expect("embedded DejaVuSans-Bold.ttf is a valid font");
    });
}

/// An image format, chosen by the output file's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Svg,
    Png,
}

impl Format {
    /// The format for `path` by its extension (`.svg` or `.png`, any case).
    pub fn from_path(path: &Path) -> Result<Format> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("svg") => Ok(Format::Svg),
            Some("png") => Ok(Format::Png),
            _ => bail!(
                "cannot plot to {}: unknown figure format; expected a file name ending in .svg or .png",
                path.display()
            ),
        }
    }

    /// The file extension.
    pub fn ext(self) -> &'static str {
        match self {
            Format::Svg => "svg",
            Format::Png => "png",
        }
    }
}

/// A figure of any kind.
#[derive(Debug, Clone)]
pub enum Figure {
    Stack(StackFigure),
    Bars(BarFigure),
}

impl From<StackFigure> for Figure {
    fn from(f: StackFigure) -> Self {
        Figure::Stack(f)
    }
}

impl From<BarFigure> for Figure {
    fn from(f: BarFigure) -> Self {
        Figure::Bars(f)
    }
}

impl Figure {
    /// Size in pixels (SVG user units; PNG pixels).
    pub fn size(&self) -> (u32, u32) {
        match self {
            Figure::Stack(f) => f.size(),
            Figure::Bars(f) => f.size(),
        }
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
        format: Format,
    ) -> Result<()> {
        match self {
            Figure::Stack(f) => f.draw(root, format == Format::Png),
            Figure::Bars(f) => f.draw(root),
        }
    }
}

/// Turn a plotters error into an anyhow error.
pub(crate) fn draw_err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing the figure failed: {e}")
}

/// Render `fig` to the bytes of an SVG or PNG file.
pub fn render(fig: &Figure, format: Format) -> Result<Vec<u8>> {
    register_fonts();
    let (w, h) = fig.size();
    match format {
        Format::Svg => {
            let mut s = String::new();
            {
                let root = SVGBackend::with_string(&mut s, (w, h)).into_drawing_area();
                fig.draw(&root, format)?;
                root.present().map_err(draw_err)?;
            }
            Ok(s.into_bytes())
        }
        Format::Png => {
            let mut buf = vec![0u8; (w as usize) * (h as usize) * 3];
            {
                let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
                fig.draw(&root, format)?;
                root.present().map_err(draw_err)?;
            }
            encode_png(&buf, w, h)
        }
    }
}

/// Encode an RGB8 buffer as PNG, at the encoder's default compression: the best one made files
/// 3–5 % smaller and took 0.14 s more for a trial's four figures.
fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Default);
        let mut writer = enc
            .write_header()
            .map_err(|e| anyhow!("PNG encoding failed: {e}"))?;
        writer
            .write_image_data(rgb)
            .map_err(|e| anyhow!("PNG encoding failed: {e}"))?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::stack::{Line, Panel, TimeAxis};
    use super::*;

    fn tiny() -> Figure {
        let mut f = StackFigure::new("Title text", TimeAxis::Days, 0.0, 1440.0);
        let mut p = Panel::new("(a) x", "x [unit]", 200);
        p.lines.push(Line::new(
            "line",
            RGBColor(0, 0, 0),
            vec![0.0, 720.0, 1440.0],
            vec![1.0, 2.0, 1.0],
        ));
        f.panels.push(p);
        f.into()
    }

    #[test]
    fn the_format_follows_the_extension_and_anything_else_is_an_error() {
        assert_eq!(
            Format::from_path(Path::new("a/b.svg")).unwrap(),
            Format::Svg
        );
        assert_eq!(Format::from_path(Path::new("b.PNG")).unwrap(), Format::Png);
        for bad in ["b.pdf", "b", "b.svg.txt", ".png"] {
            let e = Format::from_path(Path::new(bad)).unwrap_err().to_string();
            assert!(e.contains(".svg or .png"), "{bad}: {e}");
        }
    }

    #[test]
    fn png_title_text_is_drawn_with_the_embedded_font() {
        let fig = tiny();
        let (w, h) = fig.size();
        let bytes = render(&fig, Format::Png).unwrap();
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (w, h));
        // The title band (rows 16..46) holds dark glyph pixels, centred.
        let dark_columns: Vec<usize> = (0..w as usize)
            .filter(|&x| (16..46).any(|y| buf[(y * w as usize + x) * 3] < 100))
            .collect();
        assert!(
            dark_columns.len() > 60,
            "{} dark columns",
            dark_columns.len()
        );
        let mid = dark_columns.iter().sum::<usize>() / dark_columns.len();
        assert!(
            (mid as i64 - i64::from(w) / 2).abs() < 40,
            "title centred at {mid}"
        );
    }

    #[test]
    fn svg_is_text_with_the_registered_family_and_the_figure_size() {
        let fig = tiny();
        let (w, h) = fig.size();
        let svg = String::from_utf8(render(&fig, Format::Svg).unwrap()).unwrap();
        assert!(
            svg.contains(&format!("width=\"{w}\"")) && svg.contains(&format!("height=\"{h}\""))
        );
        assert!(svg.contains("font-family=\"sans-serif\"") && svg.contains("Title text"));
    }
}

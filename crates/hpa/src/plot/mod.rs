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

use crate::io::output::write_atomic;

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

/// Encode an RGB8 buffer as PNG.
fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Best);
        let mut writer = enc
            .write_header()
            .map_err(|e| anyhow!("PNG encoding failed: {e}"))?;
        writer
            .write_image_data(rgb)
            .map_err(|e| anyhow!("PNG encoding failed: {e}"))?;
    }
    Ok(out)
}

/// Render `fig` and write it to `path` atomically, in the format its extension names.
pub fn save(fig: &Figure, path: &Path) -> Result<()> {
    let format = Format::from_path(path)?;
    let bytes = render(fig, format)?;
    write_atomic(path, &bytes)
}

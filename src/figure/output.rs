//! Writing a figure: SVG (text) or PNG (an RGB buffer drawn by plotters' bitmap backend,
//! encoded by `png`), chosen by the output's extension. Text goes through the bundled
//! DejaVu Sans (Bitstream Vera licence, `DejaVuSans-LICENSE.txt`), registered with plotters'
//! `ab_glyph` backend: no system font is looked up, so a PNG is the same on every machine.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use super::FigureError;
use super::style::FONT;
use crate::output::Overwrite;

static FONT_TTF: &[u8] = include_bytes!("DejaVuSans.ttf");

/// The output formats, by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Scalable vector graphics text (`.svg`).
    Svg,
    /// An 8-bit RGB raster drawn by plotters' bitmap backend (`.png`).
    Png,
}

impl Format {
    /// From `path`'s extension (`.svg` or `.png`, any case).
    pub fn of(path: &Path) -> Result<Self, FigureError> {
        match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("svg") => Ok(Format::Svg),
            Some("png") => Ok(Format::Png),
            _ => Err(FigureError::Format { path: path.to_path_buf() }),
        }
    }
}

/// Something that draws itself on any plotters backend.
pub trait Figure {
    /// Width and height \[px\].
    fn size(&self) -> (u32, u32);
    /// Draws on `root` (already cleared to white); the error is the backend's, as text.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Maps a plotters drawing error to the text kept in [`FigureError::Draw`] (the error type
/// is generic over the backend, so it cannot be held typed).
pub trait DrawResult<T> {
    /// The drawing's value, or its error as the backend's message.
    fn drawn(self) -> Result<T, String>;
}

impl<T, E: std::error::Error + Send + Sync> DrawResult<T> for Result<T, DrawingAreaErrorKind<E>> {
    fn drawn(self) -> Result<T, String> {
        self.map_err(|e| e.to_string())
    }
}

fn register_font() -> Result<(), FigureError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_TTF).is_ok());
    if ok { Ok(()) } else { Err(FigureError::Font) }
}

/// What may already be at a figure's path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Existing {
    /// Nothing: an existing entry is refused.
    Refuse,
    /// An earlier figure of the same format (`plot --force`, the experiments' `--plot`); never
    /// another file (a recording, a profile) nor a symbolic link.
    ReplaceFigure,
}

/// Draws `figure` and writes it to `path` (SVG or PNG by extension), whole or not at all
/// (`crate::output`): rendered in memory, written to a temporary, renamed into place.
pub fn save(figure: &impl Figure, path: &Path, existing: Existing) -> Result<(), FigureError> {
    let format = Format::of(path)?;
    let overwrite = check_existing(path, format, existing)?;
    register_font()?;
    let bytes = render(figure, format).map_err(|message| FigureError::Draw { path: path.to_path_buf(), message })?;
    crate::output::write_whole(path, &bytes, overwrite)?;
    Ok(())
}

/// Refuses, before any drawing, an output that exists and may not be replaced.
pub fn check_existing(path: &Path, format: Format, existing: Existing) -> Result<Overwrite, FigureError> {
    let Ok(meta) = path.symlink_metadata() else { return Ok(Overwrite::Refuse) };
    let refuse = |reason: &str| FigureError::NotReplaced { path: path.to_path_buf(), reason: reason.to_string() };
    if existing == Existing::Refuse {
        return Err(refuse("it already exists (--force replaces an earlier figure)"));
    }
    if meta.file_type().is_symlink() {
        return Err(refuse("it is a symbolic link (a figure is never written through one)"));
    }
    if !meta.is_file() {
        return Err(refuse("it is not a regular file"));
    }
    let mut head = [0u8; 512];
    let n = std::fs::File::open(path).and_then(|mut f| std::io::Read::read(&mut f, &mut head)).unwrap_or(0);
    let head = &head[..n];
    let is_figure = match format {
        Format::Png => head.starts_with(b"\x89PNG\r\n\x1a\n"),
        Format::Svg => std::str::from_utf8(head).is_ok_and(|t| {
            let t = t.trim_start();
            (t.starts_with("<svg") || t.starts_with("<?xml")) && t.contains("<svg")
        }),
    };
    if is_figure {
        Ok(Overwrite::Replace)
    } else {
        Err(refuse(match format {
            Format::Png => "it is not a PNG figure (a recording, a profile?): only an earlier figure is replaced",
            Format::Svg => "it is not an SVG figure (a recording, a profile?): only an earlier figure is replaced",
        }))
    }
}

/// `figure` as the bytes of an SVG or PNG file.
pub fn render(figure: &impl Figure, format: Format) -> Result<Vec<u8>, String> {
    register_font().map_err(|e| e.to_string())?;
    let (w, h) = figure.size();
    match format {
        Format::Svg => {
            let mut svg = String::new();
            {
                let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
                root.fill(&WHITE).drawn()?;
                figure.draw(&root)?;
                root.present().drawn()?;
            }
            Ok(svg.into_bytes())
        }
        Format::Png => {
            let mut rgb = vec![0_u8; w as usize * h as usize * 3];
            {
                let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
                root.fill(&WHITE).drawn()?;
                figure.draw(&root)?;
                root.present().drawn()?;
            }
            encode_png(&rgb, w, h).map_err(|e| format!("PNG encoding: {e}"))
        }
    }
}

fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    // Figures are mostly flat white: fast compression already makes them small, and the
    // default level is most of a large figure's time.
    enc.set_compression(png::Compression::Fast);
    let mut writer = enc.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(out)
}

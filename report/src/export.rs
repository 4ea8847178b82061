//! Paper-ready copies of every SVG figure: a PNG at 300 dpi and a PDF, rendered in pure Rust
//! (usvg parses, resvg and tiny-skia rasterise, svg2pdf converts) with the fonts the report ships
//! (DejaVu Sans and DejaVu Sans Mono, `report/assets/fonts/`), so neither needs a system font
//! library or any font installed.
//!
//! A figure [`crate::plot::COLUMN_PX`] pixels wide is 3.3 in at 300 dpi: the PNG keeps the SVG's
//! pixel size and records 300 dpi, the PDF page is the same size in inches.

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use resvg::tiny_skia;
use resvg::usvg::{self, fontdb};

use super::ReportError;

/// DejaVu Sans 2.37: the figures' `sans-serif`.
const SANS: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
/// DejaVu Sans Mono 2.37: the figures' `monospace` (equations).
const MONO: &[u8] = include_bytes!("../assets/fonts/DejaVuSansMono.ttf");
/// The resolution the PNGs record and the PDFs are laid out at.
pub const DPI: f32 = 300.0;

/// The shipped fonts, loaded once, as the SVGs' generic families.
fn fonts() -> Arc<fontdb::Database> {
    static DB: OnceLock<Arc<fontdb::Database>> = OnceLock::new();
    DB.get_or_init(|| {
        let mut db = fontdb::Database::new();
        db.load_font_data(SANS.to_vec());
        db.load_font_data(MONO.to_vec());
        db.set_sans_serif_family("DejaVu Sans");
        db.set_monospace_family("DejaVu Sans Mono");
        db.set_serif_family("DejaVu Sans");
        Arc::new(db)
    })
    .clone()
}

fn draw_error(path: &Path, reason: impl std::fmt::Display) -> ReportError {
    ReportError::Draw {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    }
}

/// The SVG `svg` (the text of the file `path`) parsed with the shipped fonts.
fn parse(path: &Path, svg: &str) -> Result<usvg::Tree, ReportError> {
    let options = usvg::Options {
        font_family: "DejaVu Sans".into(),
        fontdb: fonts(),
        ..usvg::Options::default()
    };
    usvg::Tree::from_str(svg, &options).map_err(|e| draw_error(path, e))
}

/// The PNG of an SVG: its pixel size, on white, with 300 dpi recorded.
pub fn png(path: &Path, svg: &str) -> Result<Vec<u8>, ReportError> {
    let tree = parse(path, svg)?;
    let size = tree.size().to_int_size();
    let mut pixmap = tiny_skia::Pixmap::new(size.width(), size.height())
        .ok_or_else(|| draw_error(path, "the figure has no area"))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        tiny_skia::Transform::identity(),
        &mut pixmap.as_mut(),
    );
    let rgba: Vec<u8> = pixmap
        .pixels()
        .iter()
        .flat_map(|p| {
            let c = p.demultiply();
            [c.red(), c.green(), c.blue(), c.alpha()]
        })
        .collect();
    let mut bytes = Vec::new();
    {
        let mut encoder = ::png::Encoder::new(&mut bytes, size.width(), size.height());
        encoder.set_color(::png::ColorType::Rgba);
        encoder.set_depth(::png::BitDepth::Eight);
        let per_metre = (DPI / 0.0254).round() as u32;
        encoder.set_pixel_dims(Some(::png::PixelDimensions {
            xppu: per_metre,
            yppu: per_metre,
            unit: ::png::Unit::Meter,
        }));
        let mut writer = encoder.write_header().map_err(|e| draw_error(path, e))?;
        writer
            .write_image_data(&rgba)
            .map_err(|e| draw_error(path, e))?;
    }
    Ok(bytes)
}

/// The PDF of an SVG: one page of its size at 300 dpi, text as text in the shipped fonts.
pub fn pdf(path: &Path, svg: &str) -> Result<Vec<u8>, ReportError> {
    let tree = parse(path, svg)?;
    svg2pdf::to_pdf(
        &tree,
        svg2pdf::ConversionOptions::default(),
        svg2pdf::PageOptions { dpi: DPI },
    )
    .map_err(|e| draw_error(path, e))
}

/// Writes `NAME.png` and `NAME.pdf` beside the SVG file `svg_path`; returns their paths.
pub fn beside(svg_path: &Path) -> Result<[PathBuf; 2], ReportError> {
    let svg = std::fs::read_to_string(svg_path).map_err(|source| ReportError::Io {
        path: svg_path.to_path_buf(),
        source,
    })?;
    let out = [
        svg_path.with_extension("png"),
        svg_path.with_extension("pdf"),
    ];
    for (file, bytes) in out.iter().zip([png(svg_path, &svg)?, pdf(svg_path, &svg)?]) {
        std::fs::write(file, bytes).map_err(|source| ReportError::Io {
            path: file.clone(),
            source,
        })?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SVG: &str = r#"<svg xmlns="http://www.w3.org/2000/svg" width="200" height="100">
<rect width="200" height="100" fill="white"/>
<text x="10" y="60" font-family="sans-serif" font-size="40" fill="black">R² 8</text>
</svg>"#;

    #[test]
    fn text_renders_with_the_shipped_font() {
        let bytes = png(Path::new("t.svg"), SVG).unwrap();
        let decoder = ::png::Decoder::new(std::io::Cursor::new(bytes));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (200, 100));
        let dark = buf.chunks(4).filter(|p| p[0] < 128).count();
        assert!(dark > 200, "the text was drawn: {dark} dark pixels");
        let dims = reader.info().pixel_dims.unwrap();
        assert_eq!(dims.xppu, 11811);
    }

    #[test]
    fn pdf_is_a_pdf_with_the_font_embedded() {
        let bytes = pdf(Path::new("t.svg"), SVG).unwrap();
        assert!(bytes.starts_with(b"%PDF-"));
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.contains("DejaVu"), "font named in the PDF");
    }

    #[test]
    fn a_broken_svg_names_the_file() {
        let err = png(Path::new("broken.svg"), "<svg").unwrap_err();
        assert!(err.to_string().contains("broken.svg"), "{err}");
    }
}

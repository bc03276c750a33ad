//! PNGs rasterised by resvg from the SVGs, with a system font found at run time.

use super::*;

/// PNGs are drawn at this many pixels per SVG unit, so their text stays legible.
pub const PNG_SCALE: f32 = 2.0;

/// The font families the SVGs' `sans-serif` text is drawn with, in order of preference.
pub(super) const SANS_FAMILIES: [&str; 5] = [
    "DejaVu Sans",
    "Liberation Sans",
    "Noto Sans",
    "Arial",
    "Helvetica",
];

/// The fonts for PNG text, loaded once per process: the system's, plus
/// `ODOINS_FONT_DIR`; `None` when there is no font at all.
pub(super) fn font_database() -> Option<&'static (Arc<resvg::usvg::fontdb::Database>, String)> {
    static FONTS: OnceLock<Option<(Arc<resvg::usvg::fontdb::Database>, String)>> = OnceLock::new();
    FONTS
        .get_or_init(|| {
            let mut db = resvg::usvg::fontdb::Database::new();
            db.load_system_fonts();
            if let Some(dir) = std::env::var_os("ODOINS_FONT_DIR") {
                db.load_fonts_dir(dir);
            }
            let has = |family: &str| {
                db.faces()
                    .any(|f| f.families.iter().any(|(name, _)| name == family))
            };
            let family = SANS_FAMILIES
                .iter()
                .find(|f| has(f))
                .map(|f| (*f).to_owned())
                .or_else(|| {
                    db.faces()
                        .find_map(|f| f.families.first().map(|(name, _)| name.clone()))
                })?;
            db.set_sans_serif_family(family.clone());
            Some((Arc::new(db), family))
        })
        .as_ref()
}

/// Why PNGs cannot be drawn on this machine, if they cannot.
pub fn png_unavailable() -> Option<String> {
    font_database().is_none().then(|| {
        "no TrueType/OpenType font found among the system's fonts or in ODOINS_FONT_DIR \
         (PNG text needs one; e.g. install fonts-dejavu-core or set ODOINS_FONT_DIR)"
            .to_owned()
    })
}

/// The PNG of an SVG text drawn by [`render_svg`]: white background,
/// [`PNG_SCALE`] pixels per SVG unit; `None` when no font is available
/// ([`png_unavailable`] says why).
pub fn render_png(svg: &str, figure: &str) -> Result<Option<Vec<u8>>, PlotError> {
    let Some((fonts, family)) = font_database() else {
        return Ok(None);
    };
    let draw = |message: String| PlotError::Draw {
        figure: figure.to_owned(),
        message,
    };
    let options = resvg::usvg::Options {
        font_family: family.clone(),
        fontdb: Arc::clone(fonts),
        ..resvg::usvg::Options::default()
    };
    let tree = resvg::usvg::Tree::from_str(svg, &options)
        .map_err(|e| draw(format!("re-reading the SVG for PNG: {e}")))?;
    let size = tree.size();
    // Plain f32 → u32 of a figure's size in pixels (a few thousand at most).
    let (w, h) = (
        (size.width() * PNG_SCALE).ceil() as u32,
        (size.height() * PNG_SCALE).ceil() as u32,
    );
    let mut pixmap = resvg::tiny_skia::Pixmap::new(w, h)
        .ok_or_else(|| draw(format!("a {w}×{h} px PNG cannot be allocated")))?;
    pixmap.fill(resvg::tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::from_scale(PNG_SCALE, PNG_SCALE),
        &mut pixmap.as_mut(),
    );
    pixmap
        .encode_png()
        .map(Some)
        .map_err(|e| draw(format!("encoding the PNG: {e}")))
}

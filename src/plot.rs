//! Shared figure support: plotters draws text through its ab_glyph backend, which has no
//! system fonts, so every figure module registers the embedded DejaVu Sans once through here.
use std::sync::OnceLock;

/// The family name the figures use.
pub const FONT: &str = "sans-serif";

/// Register the embedded font (idempotent). Returns false if it could not be registered;
/// callers that only lose labels may ignore that.
pub fn ensure_font() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| {
        plotters::style::register_font(
            FONT,
            plotters::style::FontStyle::Normal,
            dejavu::sans::regular(),
        )
        .is_ok()
    })
}

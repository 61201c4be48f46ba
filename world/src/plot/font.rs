//! The font of every figure, embedded so that text renders in PNGs on a
//! machine without system fonts (DejaVu Sans subset, see
//! `world/assets/DejaVuSans-LICENSE.txt`).

use std::sync::OnceLock;

/// The embedded TrueType font.
pub static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans-subset.ttf");

/// The family name the figures use (plotters' default family).
pub const FAMILY: &str = "sans-serif";

/// Registers [`FONT`] with plotters once per process as the regular face of
/// [`FAMILY`] (plotters falls back to it for the other styles).
pub fn register() -> Result<(), String> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font(FAMILY, plotters::style::FontStyle::Normal, FONT)
            .map_err(|_| "the embedded font DejaVuSans-subset.ttf is not a valid font".to_string())
    })
    .clone()
}

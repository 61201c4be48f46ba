//! The look shared by every figure: font sizes, margins, colours.

use super::font::FAMILY;
use plotters::prelude::*;

/// Font sizes (pixels).
pub(super) const TITLE: u32 = 26;
pub(super) const CAPTION: u32 = 20;
pub(super) const AXIS: u32 = 18;
pub(super) const TICK: u32 = 15;
pub(super) const LEGEND: u32 = 16;

/// Chart margins and label areas (pixels).
pub(super) const MARGIN: u32 = 12;
pub(super) const MARGIN_RIGHT: u32 = 28;
pub(super) const X_LABELS: u32 = 48;
pub(super) const Y_LABELS: u32 = 72;

/// Width of a legend column (pixels).
pub(super) const SIDE: u32 = 280;

pub(super) const GREY: RGBColor = RGBColor(120, 120, 120);
pub(super) const LINK: RGBColor = RGBColor(80, 80, 80);
pub(super) const OBSTACLE: RGBColor = RGBColor(105, 105, 105);
pub(super) const THRESHOLD: RGBColor = RGBColor(200, 30, 30);

/// The mesh lines of every chart: bold, then light.
pub(super) const MESH_BOLD: RGBColor = RGBColor(215, 215, 215);
pub(super) const MESH_LIGHT: RGBColor = RGBColor(242, 242, 242);

/// Matplotlib's tab10, then plotters' 99-colour palette.
pub(super) const TAB10: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The colour of robot `id` (the same in every figure).
pub(super) fn colour(id: u32) -> RGBColor {
    let i = id.saturating_sub(1) as usize;
    if i < TAB10.len() {
        TAB10[i]
    } else {
        let (r, g, b) = Palette99::pick(i).rgb();
        RGBColor(r, g, b)
    }
}

/// Black text of `size` pixels in the embedded font.
pub(super) fn font(size: u32) -> TextStyle<'static> {
    TextStyle::from((FAMILY, size as f64).into_font()).color(&BLACK)
}

/// The stroke width of robot curves: thinner when many are drawn.
pub(super) fn curve_width(robots_drawn: usize) -> u32 {
    if robots_drawn <= 12 {
        2
    } else {
        1
    }
}

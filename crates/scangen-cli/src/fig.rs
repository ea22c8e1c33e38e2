//! The style every figure shares: sized for one journal column, a colour-blind-safe palette, and each figure
//! written twice, as PNG (bitmap backend, the bundled font) and as SVG (plotters' SVG backend) beside it.
//!
//! Size: a figure is [`WIDTH`] = 1050 px wide, i.e. 3.5 in (one column) at 300 dpi; text is at least
//! [`TEXT`] = 34 px, 8.2 pt at that size ([`pt`]). The SVG has the same pixel geometry, so it prints the same.
//! Palette: Okabe and Ito's eight colours ("Color Universal Design", 2002), distinguishable under the common
//! colour-vision deficiencies; figures also tell series apart by marker shape or line width, never by colour
//! alone.

use plotters::style::RGBColor;

/// Figure width (px): 3.5 in at [`DPI`].
pub const WIDTH: u32 = 1050;
/// Print resolution the sizes are chosen for.
#[cfg_attr(not(test), allow(dead_code))]
pub const DPI: f64 = 300.0;
/// Tick labels, legends, annotations (8.2 pt).
pub const TEXT: u32 = 34;
/// Axis descriptions (8.6 pt).
pub const LABEL: u32 = 36;
/// Panel captions and titles (9.1 pt).
pub const CAPTION: u32 = 38;

/// Points at print size of a text `px` high.
#[cfg_attr(not(test), allow(dead_code))]
pub fn pt(px: u32) -> f64 {
    px as f64 / DPI * 72.0
}

/// Okabe-Ito palette.
pub const BLACK: RGBColor = RGBColor(0, 0, 0);
pub const ORANGE: RGBColor = RGBColor(230, 159, 0);
pub const SKY_BLUE: RGBColor = RGBColor(86, 180, 233);
pub const BLUISH_GREEN: RGBColor = RGBColor(0, 158, 115);
pub const YELLOW: RGBColor = RGBColor(240, 228, 66);
pub const BLUE: RGBColor = RGBColor(0, 114, 178);
pub const VERMILLION: RGBColor = RGBColor(213, 94, 0);
pub const REDDISH_PURPLE: RGBColor = RGBColor(204, 121, 167);
/// Neutral grey for guides (not a data colour).
pub const GREY: RGBColor = RGBColor(120, 120, 120);

/// `("sans-serif", px)`, the bundled DejaVu Sans.
pub fn font(px: u32) -> (&'static str, u32) {
    ("sans-serif", px)
}

/// Draw a figure into `$png` and into the `.svg` beside it with the same drawing code: `$draw` is called with
/// the root area of each backend (`|root| plot(&root, ...)`, `plot` generic over the backend). Evaluates to the
/// SVG's path; errors name the file.
#[macro_export]
macro_rules! figure {
    ($png:expr, $size:expr, |$root:ident| $draw:expr) => {{
        use plotters::prelude::IntoDrawingArea as _;
        $crate::cmd_plot::init_fonts();
        let png: &std::path::Path = $png;
        let svg = png.with_extension("svg");
        {
            let $root = plotters::prelude::BitMapBackend::new(png, $size).into_drawing_area();
            $root.fill(&plotters::style::WHITE).map_err(|e| format!("{}: {e}", png.display()))?;
            $draw.map_err(|e| format!("{}: {e}", png.display()))?;
            $root.present().map_err(|e| format!("{}: {e}", png.display()))?;
        }
        {
            let $root = plotters::prelude::SVGBackend::new(&svg, $size).into_drawing_area();
            $root.fill(&plotters::style::WHITE).map_err(|e| format!("{}: {e}", svg.display()))?;
            $draw.map_err(|e| format!("{}: {e}", svg.display()))?;
            $root.present().map_err(|e| format!("{}: {e}", svg.display()))?;
        }
        svg
    }};
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_at_least_8_pt_in_one_column() {
        assert!((WIDTH as f64 / DPI - 3.5).abs() < 1e-9);
        for px in [TEXT, LABEL, CAPTION] {
            assert!(pt(px) >= 8.0, "{px} px is {} pt", pt(px));
        }
    }
}

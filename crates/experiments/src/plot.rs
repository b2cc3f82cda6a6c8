//! PNG line charts for experiment figures, with the DejaVu Sans font embedded so that no system
//! font library is needed.

use anyhow::{Result, anyhow};
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Register the embedded font under plotters' "sans-serif" family (idempotent).
pub fn register_font() {
    REGISTER.call_once(|| {
        // The font is a constant asset; failing to parse it is a build defect, reported on first use.
        if plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_err() {
            tracing::error!("embedded DejaVuSans.ttf could not be registered; plot text will be missing");
        }
    });
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Style {
    Line,
    Points,
    /// A dashed-looking thin line (drawn thinner, for fits and references).
    Thin,
}

/// One named series of (x, y) points.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub style: Style,
}

/// A palette of distinguishable colours (ten, so that a sweep plot's lines for up to ten cells of
/// the other axes do not share a colour).
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Draw `series` as a line chart into a PNG at `path` (`width`×`height` pixels).
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    size: (u32, u32),
) -> Result<()> {
    register_font();
    let pts = series.iter().flat_map(|s| s.points.iter()).filter(|(x, y)| x.is_finite() && y.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        return Err(anyhow!("plot {}: no finite points to draw", path.display()));
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0).abs() * 0.05).max(1e-9);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("plot {}: {e}", path.display()))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| anyhow!("plot {}: {e}", path.display()))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| anyhow!("plot {}: {e}", path.display()))?;
        for s in series {
            let color = s.color;
            let pts: Vec<(f64, f64)> =
                s.points.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
            let anno = match s.style {
                Style::Line => chart.draw_series(LineSeries::new(pts, color.stroke_width(2))),
                Style::Thin => chart.draw_series(LineSeries::new(pts, color.stroke_width(1))),
                Style::Points => {
                    chart.draw_series(pts.into_iter().map(move |p| Circle::new(p, 2, color.filled())))
                }
            }
            .map_err(|e| anyhow!("plot {}: {e}", path.display()))?;
            // an empty label keeps a series out of the legend (e.g. the second outline of one object)
            if !s.label.is_empty() {
                anno.label(s.label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(|e| anyhow!("plot {}: {e}", path.display()))?;
        root.present().map_err(|e| anyhow!("plot {}: {e}", path.display()))?;
    }
    write_rgb_png(path, size, buf)?;
    Ok(())
}

/// Write an RGB8 buffer of `size` (as plotters' bitmap backend fills it) to `path` as PNG, atomically.
pub fn write_rgb_png(path: &Path, size: (u32, u32), buf: Vec<u8>) -> Result<()> {
    let img = stereo_vision::Image::from_vec(size.0 as usize, size.1 as usize, 3, buf)
        .map_err(|e| anyhow!("plot {}: {e}", path.display()))?;
    stereo_vision::image::write_png_u8(&img, path)
        .map_err(|e| anyhow!("writing plot {}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_png_with_drawn_pixels() {
        let dir = std::env::temp_dir().join(format!("bench-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("c.png");
        let s = Series {
            label: "y=x".into(),
            points: (0..50).map(|i| (i as f64, i as f64)).collect(),
            color: PALETTE[0],
            style: Style::Line,
        };
        line_chart(&p, "test", "x", "y", &[s], (320, 240)).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(bytes.len() > 2000, "a chart with axes and text is more than a blank image");
        let empty = Series { label: "none".into(), points: vec![], color: PALETTE[1], style: Style::Line };
        assert!(line_chart(&dir.join("e.png"), "t", "x", "y", &[empty], (100, 100)).is_err());
    }
}

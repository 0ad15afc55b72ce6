//! psi as the paper's Fig. 3 draws it: a map over (theta, phi), free green, blocked red,
//! with the geometry-derived directions ringed.

use crate::directions::Origin;
use crate::psi::{Analysis, Bits};
use plotters::prelude::*;

/// Writes an SVG map of `free` (one bit per direction of `a`) with `title`.
pub fn svg(a: &Analysis, free: &Bits, title: &str) -> Result<String, PlotError> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (900, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(PlotError::draw)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(48)
            .build_cartesian_2d(0.0..360.0, 180.0..0.0)
            .map_err(PlotError::draw)?;
        chart
            .configure_mesh()
            .x_desc("phi (deg)")
            .y_desc("theta (deg)")
            .x_labels(9)
            .y_labels(7)
            .draw()
            .map_err(PlotError::draw)?;
        let points = |want: bool| {
            (0..a.directions.len())
                .filter(move |&k| free.get(k) == want)
                .map(|k| a.directions.spherical(k))
                .map(|(t, p)| (p, t))
                .collect::<Vec<_>>()
        };
        let free_style = RGBColor(40, 170, 70).filled();
        let blocked_style = RGBColor(210, 60, 50).filled();
        chart
            .draw_series(
                points(false)
                    .into_iter()
                    .map(|c| Circle::new(c, 3, blocked_style)),
            )
            .map_err(PlotError::draw)?
            .label("blocked")
            .legend(move |(x, y)| Circle::new((x, y), 4, blocked_style));
        chart
            .draw_series(
                points(true)
                    .into_iter()
                    .map(|c| Circle::new(c, 4, free_style)),
            )
            .map_err(PlotError::draw)?
            .label("free")
            .legend(move |(x, y)| Circle::new((x, y), 4, free_style));
        let derived = (0..a.directions.len())
            .filter(|&k| {
                matches!(
                    a.directions.origins[k],
                    Origin::Axis | Origin::Feature | Origin::Contact | Origin::Slide
                )
            })
            .map(|k| a.directions.spherical(k))
            .map(|(t, p)| Circle::new((p, t), 7, BLACK.stroke_width(1)));
        chart
            .draw_series(derived)
            .map_err(PlotError::draw)?
            .label("axis / geometry-derived")
            .legend(|(x, y)| Circle::new((x, y), 6, BLACK.stroke_width(1)));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(PlotError::draw)?;
        root.present().map_err(PlotError::draw)?;
    }
    Ok(out)
}

/// Why a map could not be drawn (plotters' SVG backend reports drawing failures).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlotError {
    #[error("cannot draw the map: {0}")]
    Draw(String),
}

impl PlotError {
    /// Wraps a plotters drawing error.
    pub fn draw(e: impl std::fmt::Display) -> PlotError {
        PlotError::Draw(e.to_string())
    }
}

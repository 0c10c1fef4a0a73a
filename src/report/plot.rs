//! Line plots as SVG text for `report.html`, drawn with `plotters`' SVG backend. That backend
//! writes text as `<text>` elements and, without the `ttf` feature, sizes labels with its
//! built-in estimate, so no system fonts are read and the build pulls in no font stack.

use plotters::prelude::*;

/// A plot that `plotters` could not draw.
#[derive(Debug, thiserror::Error)]
#[error("drawing the plot {name}: {message}")]
pub struct PlotError {
    pub name: String,
    pub message: String,
}

/// A 420×260 SVG line plot of `points` titled `name`, x axis labelled `x_label`.
pub fn line_svg(name: &str, x_label: &str, points: &[(f64, f64)]) -> Result<String, PlotError> {
    let err = |e: &dyn std::fmt::Display| PlotError {
        name: name.to_string(),
        message: e.to_string(),
    };
    let finite: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in &finite {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if finite.is_empty() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    // A flat series still needs a non-empty range; pad the y range by 5 % for legibility.
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-6 * y1.abs().max(1.0));
    let (y0, y1) = (y0 - pad, y1 + pad);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (420, 260)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(name, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .x_labels(6)
            .y_labels(6)
            .draw()
            .map_err(|e| err(&e))?;
        chart
            .draw_series(LineSeries::new(finite, &BLUE))
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    #[test]
    fn draws_an_svg_with_its_title_and_a_path() {
        let pts: Vec<(f64, f64)> = (0..50)
            .map(|i| (i as f64 * 10.0, (i as f64).sqrt()))
            .collect();
        let svg = super::line_svg("PSNR", "step", &pts).unwrap();
        assert!(svg.contains("<svg") && svg.contains("PSNR") && svg.contains("step"));
        assert!(
            svg.contains("<polyline") || svg.contains("<path"),
            "no line drawn"
        );
        // Degenerate input (one point, a NaN) still draws rather than failing.
        assert!(super::line_svg("flat", "step", &[(1.0, 2.0), (f64::NAN, 1.0)]).is_ok());
    }
}

//! SVG pictures of a run (plotters). Plotters' text layout needs a registered font file,
//! which the service does not ship, so the charts carry no plotters text; titles and legends
//! are plain SVG `<text>` added afterwards (the viewer's font renders them).

use plotters::prelude::*;

const W: u32 = 720;
const H: u32 = 420;
const PALETTE: [RGBColor; 10] = [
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

fn add_text(svg: String, lines: &[(u32, u32, &str, &str)]) -> String {
    let mut extra = String::new();
    for (x, y, color, text) in lines {
        let escaped = text
            .replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('>', "&gt;");
        extra.push_str(&format!(
            "<text x=\"{x}\" y=\"{y}\" font-family=\"sans-serif\" font-size=\"13\" fill=\"{color}\">{escaped}</text>\n"
        ));
    }
    match svg.rfind("</svg>") {
        Some(at) => format!("{}{extra}{}", &svg[..at], &svg[at..]),
        None => svg,
    }
}

/// Loss (blue, scaled to its first value) and accuracy (orange, 0..1) per epoch.
pub fn curve_svg(loss: &[f32], accuracy: &[f32], title: &str) -> Result<String, String> {
    let mut svg = String::new();
    let first = loss.first().copied().unwrap_or(1.0).max(1e-6);
    let epochs = loss.len().max(2) as f64;
    {
        let root = SVGBackend::with_string(&mut svg, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let area = root.margin(40, 20, 40, 20);
        let mut chart = ChartBuilder::on(&area)
            .build_cartesian_2d(0f64..epochs, 0f64..1.05f64)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_labels(0)
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(
                loss.iter()
                    .enumerate()
                    .map(|(e, l)| (e as f64 + 1.0, f64::from(*l / first))),
                &PALETTE[0],
            ))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(
                accuracy
                    .iter()
                    .enumerate()
                    .map(|(e, a)| (e as f64 + 1.0, f64::from(*a))),
                &PALETTE[1],
            ))
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    let last_loss = loss.last().copied().unwrap_or(f32::NAN);
    let last_acc = accuracy.last().copied().unwrap_or(f32::NAN);
    Ok(add_text(
        svg,
        &[
            (20, 24, "black", title),
            (
                20,
                H - 12,
                "#1f77b4",
                &format!("loss / {first:.3} (final {last_loss:.4})"),
            ),
            (
                300,
                H - 12,
                "#ff7f0e",
                &format!("accuracy (final {last_acc:.4}); x: epoch 1..{}", loss.len()),
            ),
        ],
    ))
}

/// t-SNE points colored by cluster; the selected CP as a black ring.
pub fn tsne_svg(
    points: &[[f32; 2]],
    labels: &[usize],
    selected: Option<usize>,
    title: &str,
) -> Result<String, String> {
    let mut svg = String::new();
    let (mut x0, mut x1, mut y0, mut y1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for p in points {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    if points.is_empty() || x1 <= x0 || y1 <= y0 {
        (x0, x1, y0, y1) = (-1.0, 1.0, -1.0, 1.0);
    }
    let pad_x = (x1 - x0) * 0.05;
    let pad_y = (y1 - y0) * 0.05;
    {
        let root = SVGBackend::with_string(&mut svg, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let area = root.margin(40, 20, 20, 20);
        let mut chart = ChartBuilder::on(&area)
            .build_cartesian_2d(
                f64::from(x0 - pad_x)..f64::from(x1 + pad_x),
                f64::from(y0 - pad_y)..f64::from(y1 + pad_y),
            )
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(points.iter().zip(labels).map(|(p, &l)| {
                Circle::new(
                    (f64::from(p[0]), f64::from(p[1])),
                    4,
                    PALETTE[l % PALETTE.len()].filled(),
                )
            }))
            .map_err(|e| e.to_string())?;
        if let Some(p) = selected.and_then(|i| points.get(i)) {
            chart
                .draw_series(std::iter::once(Circle::new(
                    (f64::from(p[0]), f64::from(p[1])),
                    9,
                    BLACK.stroke_width(2),
                )))
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    let k = labels.iter().max().map_or(0, |m| m + 1);
    let mut lines: Vec<(u32, u32, String, String)> = vec![(20, 24, "black".into(), title.into())];
    for c in 0..k {
        let RGBColor(r, g, b) = PALETTE[c % PALETTE.len()];
        lines.push((
            W - 110,
            24 + 16 * (c as u32 + 1),
            format!("#{r:02x}{g:02x}{b:02x}"),
            format!("cluster {c}"),
        ));
    }
    lines.push((20, H - 6, "black".into(), "ring: selected CP".into()));
    let refs: Vec<(u32, u32, &str, &str)> = lines
        .iter()
        .map(|(x, y, c, t)| (*x, *y, c.as_str(), t.as_str()))
        .collect();
    Ok(add_text(svg, &refs))
}

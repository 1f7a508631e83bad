//! SVG pictures of a run, written directly: labelled axes with ticks, the loss on a log
//! scale with the accuracy on an axis of its own, and a cluster legend with each cluster's
//! size and success rate. Text is plain SVG `<text>` (the viewer's font renders it), so no
//! font file ships with the service.

use std::fmt::Write;

const W: f64 = 760.0;
const H: f64 = 440.0;
const PALETTE: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];
const LOSS: &str = PALETTE[0];
const ACCURACY: &str = PALETTE[1];

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The plot area inside the margins.
struct Frame {
    left: f64,
    right: f64,
    top: f64,
    bottom: f64,
}

impl Frame {
    fn x(&self, t: f64) -> f64 {
        self.left + t * (self.right - self.left)
    }

    fn y(&self, t: f64) -> f64 {
        self.bottom - t * (self.bottom - self.top)
    }
}

struct Svg(String);

impl Svg {
    fn new(title: &str) -> Self {
        let mut s = String::new();
        let _ = write!(
            s,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" viewBox=\"0 0 {W} {H}\" \
             font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"{W}\" height=\"{H}\" fill=\"white\"/>\n"
        );
        let mut svg = Svg(s);
        svg.text(16.0, 22.0, "start", "black", 14.0, title);
        svg
    }

    fn text(&mut self, x: f64, y: f64, anchor: &str, color: &str, size: f64, text: &str) {
        let _ = writeln!(
            self.0,
            "<text x=\"{x:.1}\" y=\"{y:.1}\" text-anchor=\"{anchor}\" fill=\"{color}\" font-size=\"{size}\">{}</text>",
            escape(text)
        );
    }

    /// Text turned to run upwards along a vertical axis.
    fn vertical_text(&mut self, x: f64, y: f64, color: &str, text: &str) {
        let _ = writeln!(
            self.0,
            "<text x=\"{x:.1}\" y=\"{y:.1}\" text-anchor=\"middle\" fill=\"{color}\" transform=\"rotate(-90 {x:.1} {y:.1})\">{}</text>",
            escape(text)
        );
    }

    fn line(&mut self, x1: f64, y1: f64, x2: f64, y2: f64, color: &str) {
        let _ = writeln!(
            self.0,
            "<line x1=\"{x1:.1}\" y1=\"{y1:.1}\" x2=\"{x2:.1}\" y2=\"{y2:.1}\" stroke=\"{color}\"/>"
        );
    }

    fn polyline(&mut self, points: impl Iterator<Item = (f64, f64)>, color: &str) {
        let mut d = String::new();
        for (x, y) in points {
            let _ = write!(d, "{x:.1},{y:.1} ");
        }
        let _ = writeln!(
            self.0,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{color}\" stroke-width=\"1.8\"/>",
            d.trim_end()
        );
    }

    fn finish(mut self) -> String {
        self.0.push_str("</svg>\n");
        self.0
    }
}

/// Round tick steps (1, 2 or 5 times a power of ten) giving about `want` ticks over `span`.
fn nice_step(span: f64, want: f64) -> f64 {
    let raw = (span / want).max(f64::MIN_POSITIVE);
    let power = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * power)
        .find(|step| *step >= raw)
        .unwrap_or(10.0 * power)
}

fn tick_label(value: f64) -> String {
    if value == 0.0 {
        "0".into()
    } else if value.abs() >= 1e4 || value.abs() < 1e-3 {
        format!("{value:.0e}")
    } else {
        let text = format!("{value:.4}");
        text.trim_end_matches('0').trim_end_matches('.').to_owned()
    }
}

/// Loss per epoch on a log scale (left axis) and accuracy (right axis, 0–100%).
pub fn curve_svg(loss: &[f32], accuracy: &[f32], title: &str) -> String {
    let f = Frame {
        left: 70.0,
        right: W - 70.0,
        top: 60.0,
        bottom: H - 50.0,
    };
    let mut svg = Svg::new(title);
    let epochs = loss.len().max(2) as f64;
    let x = |epoch: f64| f.x((epoch - 1.0) / (epochs - 1.0));

    // Loss: whole decades around the values, log10.
    let finite = loss
        .iter()
        .map(|l| f64::from(*l))
        .filter(|l| l.is_finite() && *l > 0.0);
    let (lo, hi) = finite.fold((f64::MAX, f64::MIN), |(lo, hi), l| (lo.min(l), hi.max(l)));
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (0.1, 1.0) };
    let (d0, mut d1) = (lo.log10().floor(), hi.log10().ceil());
    if d1 <= d0 {
        d1 = d0 + 1.0;
    }
    let y_loss = |l: f64| f.y((l.max(lo).log10() - d0) / (d1 - d0));
    let mut decade = d0;
    while decade <= d1 + 1e-9 {
        let y = f.y((decade - d0) / (d1 - d0));
        svg.line(f.left, y, f.right, y, "#e6e6e6");
        svg.line(f.left - 5.0, y, f.left, y, "black");
        svg.text(
            f.left - 8.0,
            y + 4.0,
            "end",
            LOSS,
            12.0,
            &tick_label(10f64.powf(decade)),
        );
        // Minor ticks at 2..9 times the decade.
        if decade < d1 {
            for m in 2..10 {
                let y = y_loss(f64::from(m) * 10f64.powf(decade));
                svg.line(f.left - 3.0, y, f.left, y, "black");
            }
        }
        decade += 1.0;
    }
    // Accuracy: 0..1 on the right.
    for k in 0..=4 {
        let a = f64::from(k) / 4.0;
        let y = f.y(a);
        svg.line(f.right, y, f.right + 5.0, y, "black");
        svg.text(
            f.right + 8.0,
            y + 4.0,
            "start",
            ACCURACY,
            12.0,
            &format!("{:.0}%", a * 100.0),
        );
    }
    // Epochs.
    let step = nice_step(epochs, 8.0).max(1.0);
    let mut e = step;
    svg.line(x(1.0), f.bottom, x(1.0), f.bottom + 5.0, "black");
    svg.text(x(1.0), f.bottom + 18.0, "middle", "black", 12.0, "1");
    while e <= epochs + 1e-9 {
        if e > 1.0 + step / 3.0 {
            svg.line(x(e), f.bottom, x(e), f.bottom + 5.0, "black");
            svg.text(
                x(e),
                f.bottom + 18.0,
                "middle",
                "black",
                12.0,
                &tick_label(e),
            );
        }
        e += step;
    }
    svg.line(f.left, f.top, f.left, f.bottom, "black");
    svg.line(f.right, f.top, f.right, f.bottom, "black");
    svg.line(f.left, f.bottom, f.right, f.bottom, "black");
    svg.text(
        (f.left + f.right) / 2.0,
        H - 12.0,
        "middle",
        "black",
        12.0,
        "epoch",
    );
    svg.vertical_text(
        18.0,
        (f.top + f.bottom) / 2.0,
        LOSS,
        "loss (cross-entropy, log scale)",
    );
    svg.vertical_text(W - 14.0, (f.top + f.bottom) / 2.0, ACCURACY, "accuracy");

    svg.polyline(
        loss.iter()
            .enumerate()
            .filter(|(_, l)| l.is_finite())
            .map(|(i, l)| (x(i as f64 + 1.0), y_loss(f64::from(*l)))),
        LOSS,
    );
    svg.polyline(
        accuracy
            .iter()
            .enumerate()
            .map(|(i, a)| (x(i as f64 + 1.0), f.y(f64::from(*a).clamp(0.0, 1.0)))),
        ACCURACY,
    );
    let last_loss = loss.last().copied().unwrap_or(f32::NAN);
    let last_acc = accuracy.last().copied().unwrap_or(f32::NAN);
    svg.text(
        f.left,
        44.0,
        "start",
        LOSS,
        12.0,
        &format!("— loss (left), final {last_loss:.4}"),
    );
    svg.text(
        f.left + 250.0,
        44.0,
        "start",
        ACCURACY,
        12.0,
        &format!("— accuracy (right), final {:.1}%", last_acc * 100.0),
    );
    svg.finish()
}

/// One cluster's line in the t-SNE legend.
pub struct ClusterLegend {
    pub size: usize,
    pub success_rate: f64,
}

/// t-SNE points coloured by cluster, a legend with each cluster's size and success rate,
/// and the selected CP ringed and named.
pub fn tsne_svg(
    points: &[[f32; 2]],
    labels: &[usize],
    legend: &[ClusterLegend],
    selected: Option<(usize, &str)>,
    title: &str,
) -> String {
    let f = Frame {
        left: 60.0,
        right: W - 200.0,
        top: 40.0,
        bottom: H - 50.0,
    };
    let mut svg = Svg::new(title);
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in points {
        x0 = x0.min(f64::from(p[0]));
        x1 = x1.max(f64::from(p[0]));
        y0 = y0.min(f64::from(p[1]));
        y1 = y1.max(f64::from(p[1]));
    }
    if points.is_empty() || x1 <= x0 || y1 <= y0 {
        (x0, x1, y0, y1) = (-1.0, 1.0, -1.0, 1.0);
    }
    let (px, py) = ((x1 - x0) * 0.05, (y1 - y0) * 0.05);
    let (x0, x1, y0, y1) = (x0 - px, x1 + px, y0 - py, y1 + py);
    let x = |v: f64| f.x((v - x0) / (x1 - x0));
    let y = |v: f64| f.y((v - y0) / (y1 - y0));

    // Axes: t-SNE units mean nothing by themselves, but ticks let a reader compare distances.
    for (lo, hi, horizontal) in [(x0, x1, true), (y0, y1, false)] {
        let step = nice_step(hi - lo, 6.0);
        let mut t = (lo / step).ceil() * step;
        while t <= hi {
            let label = tick_label(if t.abs() < step * 1e-6 { 0.0 } else { t });
            if horizontal {
                svg.line(x(t), f.bottom, x(t), f.bottom + 5.0, "black");
                svg.text(x(t), f.bottom + 18.0, "middle", "black", 12.0, &label);
            } else {
                svg.line(f.left - 5.0, y(t), f.left, y(t), "black");
                svg.text(f.left - 8.0, y(t) + 4.0, "end", "black", 12.0, &label);
            }
            t += step;
        }
    }
    svg.line(f.left, f.top, f.left, f.bottom, "black");
    svg.line(f.left, f.bottom, f.right, f.bottom, "black");
    svg.text(
        (f.left + f.right) / 2.0,
        H - 12.0,
        "middle",
        "black",
        12.0,
        "t-SNE 1",
    );
    svg.vertical_text(18.0, (f.top + f.bottom) / 2.0, "black", "t-SNE 2");

    for (p, &label) in points.iter().zip(labels) {
        let _ = writeln!(
            svg.0,
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"4\" fill=\"{}\" fill-opacity=\"0.85\"/>",
            x(f64::from(p[0])),
            y(f64::from(p[1])),
            PALETTE[label % PALETTE.len()]
        );
    }
    if let Some((i, name)) = selected
        && let Some(p) = points.get(i)
    {
        let (cx, cy) = (x(f64::from(p[0])), y(f64::from(p[1])));
        let _ = writeln!(
            svg.0,
            "<circle cx=\"{cx:.1}\" cy=\"{cy:.1}\" r=\"9\" fill=\"none\" stroke=\"black\" stroke-width=\"2\"/>"
        );
        let anchor = if cx > (f.left + f.right) / 2.0 {
            "end"
        } else {
            "start"
        };
        let dx = if anchor == "end" { -13.0 } else { 13.0 };
        svg.text(
            cx + dx,
            cy - 10.0,
            anchor,
            "black",
            12.0,
            &format!("selected: {name}"),
        );
    }

    let lx = f.right + 20.0;
    svg.text(
        lx,
        f.top + 4.0,
        "start",
        "black",
        12.0,
        "cluster: CPs, success",
    );
    for (c, entry) in legend.iter().enumerate() {
        let ly = f.top + 24.0 + 20.0 * c as f64;
        let _ = writeln!(
            svg.0,
            "<rect x=\"{lx:.1}\" y=\"{:.1}\" width=\"11\" height=\"11\" fill=\"{}\"/>",
            ly - 10.0,
            PALETTE[c % PALETTE.len()]
        );
        svg.text(
            lx + 17.0,
            ly,
            "start",
            "black",
            12.0,
            &format!(
                "{c}: {} CPs, {:.1}%",
                entry.size,
                entry.success_rate * 100.0
            ),
        );
    }
    svg.text(
        lx,
        f.top + 40.0 + 20.0 * legend.len() as f64,
        "start",
        "black",
        12.0,
        "ring: selected CP",
    );
    svg.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_loss_axis_is_logarithmic_with_decade_ticks() {
        let loss: Vec<f32> = (0..100).map(|e| 2.0 * 0.95f32.powi(e)).collect();
        let accuracy: Vec<f32> = (0..100).map(|e| e as f32 / 100.0).collect();
        let svg = curve_svg(&loss, &accuracy, "t");
        // 2.0 .. 0.012: decades 0.01, 0.1, 1 and 10.
        for tick in [">0.01<", ">0.1<", ">1<", ">10<", ">100%<", ">epoch<"] {
            assert!(svg.contains(tick), "{tick} missing");
        }
        assert!(svg.contains("log scale"));
    }

    #[test]
    fn the_cluster_legend_names_sizes_success_and_the_selected_cp() {
        let points = [[0.0, 0.0], [1.0, 1.0], [2.0, 0.5]];
        let legend = [
            ClusterLegend {
                size: 2,
                success_rate: 0.5,
            },
            ClusterLegend {
                size: 1,
                success_rate: 0.0,
            },
        ];
        let svg = tsne_svg(
            &points,
            &[0, 0, 1],
            &legend,
            Some((1, "CP 7: <top> & co")),
            "t",
        );
        assert!(svg.contains("0: 2 CPs, 50.0%"));
        assert!(svg.contains("1: 1 CPs, 0.0%"));
        assert!(svg.contains("selected: CP 7: &lt;top&gt; &amp; co"));
        assert_eq!(
            svg.matches("<circle").count(),
            3 + 1,
            "every CP and the ring"
        );
    }

    #[test]
    fn ticks_are_round_numbers() {
        assert_eq!(nice_step(2000.0, 8.0), 500.0);
        assert_eq!(nice_step(50.0, 8.0), 10.0);
        assert_eq!(nice_step(3.0, 6.0), 0.5);
        assert_eq!(tick_label(0.5000), "0.5");
        assert_eq!(tick_label(1000.0), "1000");
    }
}

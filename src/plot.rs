//! Figures of line plots, drawn with `plotters` into SVG text or PNG files.
//!
//! A [`Figure`] is a grid of [`Panel`]s; each panel holds [`Curve`]s, each a line with an
//! optional shaded band (mean +- std over seeds, say). A curve's colour follows its label, so
//! one setting has one colour in every panel of a figure.
//!
//! Text is drawn with DejaVu Sans, compiled into the binary (`assets/fonts`), so a PNG needs no
//! font on the machine that draws it; SVG files name the family `sans-serif` and leave the
//! font to the viewer.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::TrainError;

/// One line of a panel.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Curve {
    /// Legend label. Curves whose labels agree up to a bracketed suffix (`VPG-50 (3 seeds)`
    /// and `VPG-50 (2 seeds)`) share a colour in a figure.
    pub label: String,
    /// `(x, y)` points in order of x.
    pub points: Vec<(f64, f64)>,
    /// `(x, low, high)` of a shaded band around the line, in order of x; empty for none.
    pub band: Vec<(f64, f64, f64)>,
}

/// One plot of a figure.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Panel {
    /// Caption above the plot.
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// Label of the y axis.
    pub y_label: String,
    /// The lines; a panel without any shows its empty frame.
    pub curves: Vec<Curve>,
    /// Draw x on a log10 scale (points at x <= 0 are left out).
    pub log_x: bool,
    /// Draw y on a log10 scale (points at y <= 0 are left out).
    pub log_y: bool,
    /// Draw a dot at each point of each line (for lines of a few points), and leave a margin
    /// on the x axis so that the first and last dots show whole.
    pub markers: bool,
}

/// A grid of panels under one title.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Figure {
    /// Title above the grid.
    pub title: String,
    /// Panels per row.
    pub columns: usize,
    /// The panels, row by row.
    pub panels: Vec<Panel>,
}

/// Pixel size of one panel.
const PANEL_SIZE: (u32, u32) = (520, 380);
/// Height of the figure's title.
const TITLE_HEIGHT: u32 = 44;
/// Matplotlib's "tab10" colours.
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

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font (the file is part of the crate).
        if plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_err() {
            panic!("assets/fonts/DejaVuSans.ttf is not a font");
        }
    });
}

impl Figure {
    /// Rows of panels.
    fn rows(&self) -> usize {
        self.panels.len().div_ceil(self.columns.max(1)).max(1)
    }

    /// Pixel size of the whole figure.
    pub fn size(&self) -> (u32, u32) {
        let cols = self.columns.clamp(1, self.panels.len().max(1)) as u32;
        (
            PANEL_SIZE.0 * cols,
            PANEL_SIZE.1 * self.rows() as u32 + TITLE_HEIGHT,
        )
    }

    /// The figure as an SVG document.
    pub fn to_svg(&self) -> Result<String, TrainError> {
        register_font();
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, self.size()).into_drawing_area();
            self.draw(&root)?;
        }
        Ok(text)
    }

    /// Writes the figure as a PNG file (through a temporary file, renamed into place).
    pub fn write_png(&self, path: &Path) -> Result<(), TrainError> {
        register_font();
        let tmp = path.with_extension("tmp.png");
        {
            let root = BitMapBackend::new(&tmp, self.size()).into_drawing_area();
            self.draw(&root)?;
        }
        std::fs::rename(&tmp, path).map_err(|e| TrainError::io("write", &path, e))
    }

    /// Writes `DIR/NAME.svg` and `DIR/NAME.png`.
    pub fn write(&self, dir: &Path, name: &str) -> Result<(), TrainError> {
        crate::run::checkpoint::write_durably(
            &dir.join(format!("{name}.svg")),
            self.to_svg()?.as_bytes(),
        )?;
        self.write_png(&dir.join(format!("{name}.png")))
    }

    /// Every colour key in the figure, in order of first appearance: the colour index of each.
    fn labels(&self) -> Vec<&str> {
        let mut labels: Vec<&str> = Vec::new();
        for curve in self.panels.iter().flat_map(|p| &p.curves) {
            if !labels.contains(&color_key(&curve.label)) {
                labels.push(color_key(&curve.label));
            }
        }
        labels
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), TrainError> {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| TrainError::Plot {
            title: self.title.clone(),
            message: e.to_string(),
        };
        root.fill(&WHITE).map_err(err)?;
        let (title, body) = root.split_vertically(TITLE_HEIGHT);
        title
            .draw(&Text::new(
                self.title.clone(),
                (12, 12),
                ("sans-serif", 20).into_font(),
            ))
            .map_err(err)?;
        let cols = self.columns.clamp(1, self.panels.len().max(1));
        let areas = body.split_evenly((self.rows(), cols));
        let labels = self.labels();
        for (area, panel) in areas.iter().zip(&self.panels) {
            draw_panel(area, panel, &labels).map_err(err)?;
        }
        root.present().map_err(err)
    }
}

/// The part of a label that picks its colour: all before a bracketed suffix.
fn color_key(label: &str) -> &str {
    label.split(" (").next().unwrap_or(label)
}

/// `v` transformed for an axis: `log10(v)` on a log axis (`None` when `v <= 0`).
fn axis(v: f64, log: bool) -> Option<f64> {
    match log {
        true if v > 0.0 => Some(v.log10()),
        true => None,
        false => v.is_finite().then_some(v),
    }
}

/// A tick label: `12k`, `1.5M`, `0.25`; on a log axis the value `10^t` of tick `t`.
fn tick_label(t: f64, log: bool) -> String {
    let v = if log { 10f64.powf(t) } else { t };
    let a = v.abs();
    let short = |x: f64| {
        let s = format!("{:.2}", x);
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    };
    if a >= 1e6 {
        format!("{}M", short(v / 1e6))
    } else if a >= 1e4 {
        format!("{}k", short(v / 1e3))
    } else if a >= 100.0 || log && a >= 1.0 {
        format!("{:.0}", v)
    } else if a >= 0.01 || a == 0.0 {
        short(v)
    } else {
        format!("{v:.1e}")
    }
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    labels: &[&str],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let point = |x: f64, y: f64| Some((axis(x, panel.log_x)?, axis(y, panel.log_y)?));
    let lines: Vec<Vec<(f64, f64)>> = panel
        .curves
        .iter()
        .map(|c| c.points.iter().filter_map(|&(x, y)| point(x, y)).collect())
        .collect();
    let bands: Vec<Vec<(f64, f64, f64)>> = panel
        .curves
        .iter()
        .map(|c| {
            c.band
                .iter()
                .filter_map(|&(x, lo, hi)| {
                    let (x, hi) = point(x, hi)?;
                    // On a log axis a band reaching down to 0 or below is left out there.
                    let lo = axis(lo, panel.log_y).unwrap_or(hi);
                    Some((x, lo, hi))
                })
                .collect()
        })
        .collect();
    let xs = lines.iter().flatten().map(|p| p.0);
    let ys = lines
        .iter()
        .flatten()
        .map(|p| p.1)
        .chain(bands.iter().flatten().flat_map(|b| [b.1, b.2]));
    let (mut x0, mut x1) = min_max(xs).unwrap_or((0.0, 1.0));
    let (mut y0, mut y1) = min_max(ys).unwrap_or((0.0, 1.0));
    if x1 - x0 < 1e-12 {
        (x0, x1) = (x0 - 0.5, x1 + 0.5);
    }
    if panel.markers {
        let margin = (x1 - x0) * 0.04;
        (x0, x1) = (x0 - margin, x1 + margin);
    }
    if y1 - y0 < 1e-12 {
        (y0, y1) = (y0 - 0.5, y1 + 0.5);
    }
    let pad = (y1 - y0) * 0.05;
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(62)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))?;
    // A log axis spanning a decade or more labels the powers of ten only.
    let powers = |log: bool, span: f64| log && span >= 1.0;
    let (x_powers, y_powers) = (powers(panel.log_x, x1 - x0), powers(panel.log_y, y1 - y0));
    let fmt = |v: f64, log: bool, powers_only: bool| {
        if powers_only && (v - v.round()).abs() > 1e-6 {
            String::new()
        } else {
            tick_label(v, log)
        }
    };
    let x_fmt = |v: &f64| fmt(*v, panel.log_x, x_powers);
    let y_fmt = |v: &f64| fmt(*v, panel.log_y, y_powers);
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        // A panel with markers labels the x of each dot instead (below).
        .x_labels(match (panel.markers, x_powers) {
            (true, _) => 0,
            (false, true) => 20,
            (false, false) => 6,
        })
        .y_labels(if y_powers { 20 } else { 6 })
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(220, 220, 220))
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .draw()?;
    let mut labelled = false;
    for ((curve, line), band) in panel.curves.iter().zip(&lines).zip(&bands) {
        let i = labels
            .iter()
            .position(|l| *l == color_key(&curve.label))
            .unwrap_or(0);
        let color = PALETTE[i % PALETTE.len()];
        if band.len() >= 2 {
            let outline: Vec<(f64, f64)> = band
                .iter()
                .map(|b| (b.0, b.2))
                .chain(band.iter().rev().map(|b| (b.0, b.1)))
                .collect();
            chart.draw_series(std::iter::once(Polygon::new(
                outline,
                color.mix(0.18).filled(),
            )))?;
        }
        if panel.markers {
            chart.draw_series(line.iter().map(|&p| Circle::new(p, 4, color.filled())))?;
        }
        let series =
            chart.draw_series(LineSeries::new(line.iter().copied(), color.stroke_width(2)))?;
        if !curve.label.is_empty() {
            labelled = true;
            series.label(curve.label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
        }
    }
    if panel.markers {
        // Each dot's x, under the axis where a tick label goes: a few learning rates, say.
        let mut ticks: Vec<f64> = lines.iter().flatten().map(|p| p.0).collect();
        ticks.sort_by(f64::total_cmp);
        ticks.dedup();
        let base = area.get_base_pixel();
        let style = TextStyle::from(("sans-serif", 12).into_font()).pos(
            plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Top,
            ),
        );
        for t in ticks {
            let (x, y) = chart.backend_coord(&(t, y0 - pad));
            area.draw(&Text::new(
                tick_label(t, panel.log_x),
                (x - base.0, y - base.1 + 6),
                style.clone(),
            ))?;
        }
    }
    if labelled {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(200, 200, 200))
            .label_font(("sans-serif", 12))
            .draw()?;
    }
    Ok(())
}

fn min_max(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure() -> Figure {
        let curve = |label: &str, k: f64| Curve {
            label: label.into(),
            points: (0..10).map(|i| (i as f64 * 1e5, k * i as f64)).collect(),
            band: (0..10)
                .map(|i| (i as f64 * 1e5, k * i as f64 - 1.0, k * i as f64 + 1.0))
                .collect(),
        };
        Figure {
            title: "returns".into(),
            columns: 2,
            panels: vec![
                Panel {
                    title: "Hopper-v5".into(),
                    x_label: "env steps".into(),
                    y_label: "return".into(),
                    curves: vec![curve("VPG-50", 2.0), curve("PPO", 3.0)],
                    ..Panel::default()
                },
                Panel {
                    title: "empty".into(),
                    log_y: true,
                    ..Panel::default()
                },
            ],
        }
    }

    #[test]
    fn svg_has_the_titles_and_one_path_per_line() {
        let svg = figure().to_svg().unwrap();
        assert!(svg.starts_with("<svg"), "{}", &svg[..80]);
        for text in ["returns", "Hopper-v5", "VPG-50", "PPO", "env steps"] {
            assert!(svg.contains(text), "no `{text}` in the SVG");
        }
        // Each curve is a line in its colour plus its legend entry; the second panel has none.
        for color in ["#1F77B4", "#FF7F0E"] {
            let line = format!("<polyline fill=\"none\" opacity=\"1\" stroke=\"{color}\"");
            assert_eq!(svg.matches(&line).count(), 2, "{color}");
        }
        assert_eq!(figure().size(), (1040, 424));
    }

    #[test]
    fn png_is_written_with_the_figure_size() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.png");
        figure().write_png(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        // IHDR: width and height, big-endian, at bytes 16..24.
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        assert_eq!((w, h), (1040, 424));
    }

    #[test]
    fn one_setting_has_one_colour_whatever_its_seed_count() {
        let mut f = figure();
        f.panels[1].curves = vec![Curve {
            label: "PPO (1 seed)".into(),
            ..Curve::default()
        }];
        f.panels[0].curves[1].label = "PPO (3 seeds)".into();
        assert_eq!(f.labels(), vec!["VPG-50", "PPO"]);
    }

    #[test]
    fn a_panel_with_markers_dots_and_labels_each_point() {
        let panel = Panel {
            title: "Hopper-v5".into(),
            curves: vec![Curve {
                label: "VPG-50".into(),
                points: vec![(1e-4, 1.0), (3e-4, 2.0), (3e-3, 0.5)],
                band: Vec::new(),
            }],
            log_x: true,
            markers: true,
            ..Panel::default()
        };
        let figure = Figure {
            title: "lr".into(),
            columns: 1,
            panels: vec![panel],
        };
        let svg = figure.to_svg().unwrap();
        assert_eq!(svg.matches("<circle").count(), 3, "{svg}");
        for label in ["1.0e-4", "3.0e-4", "3.0e-3"] {
            assert!(svg.contains(label), "no x label {label}");
        }
        // Without markers: no dots, and the log axis labels powers of ten only.
        let mut plain = figure.clone();
        plain.panels[0].markers = false;
        let svg = plain.to_svg().unwrap();
        assert_eq!(svg.matches("<circle").count(), 0);
        assert!(!svg.contains("3.0e-4"));
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(tick_label(1_000_000.0, false), "1M");
        assert_eq!(tick_label(250_000.0, false), "250k");
        assert_eq!(tick_label(2500.0, false), "2500");
        assert_eq!(tick_label(0.25, false), "0.25");
        assert_eq!(tick_label(3.0, true), "1000");
        assert_eq!(tick_label(-2.0, true), "0.01");
    }
}

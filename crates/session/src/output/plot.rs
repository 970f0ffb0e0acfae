//! `trajectory.png`: odometry, optimised trajectory, ground truth and loop closures, top view.
//!
//! Drawn with plotters' bitmap backend and a bundled font (no system fonts needed). The plot
//! shows x forward (of the first scan) upwards and y (right) to the right, so a right turn
//! looks like a right turn, with equal scales on both axes.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSansMono.ttf");
static REGISTER: Once = Once::new();

/// What to draw; every path is (x, y) in metres, our sensor/map convention.
pub struct PlotInput<'a> {
    /// Dead-reckoned odometry positions.
    pub odometry: &'a [[f64; 2]],
    /// Optimised positions.
    pub optimised: &'a [[f64; 2]],
    /// Ground-truth positions (aligned to the first scan), if any.
    pub ground_truth: Option<&'a [[f64; 2]]>,
    /// Loop-closure segments between the two optimised keyframe positions.
    pub loops: &'a [([f64; 2], [f64; 2])],
    /// Title line.
    pub title: &'a str,
}

fn register_font() {
    REGISTER.call_once(|| {
        // The bytes are a known-good TTF shipped with the crate; failing here means a broken
        // build, and plotting then falls back to plotters' error (no text), never a panic.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Plot size, pixels.
const WIDTH: u32 = 1000;
const HEIGHT: u32 = 1060;

/// Renders the plot to a PNG file (written atomically).
pub fn write(path: &Path, input: &PlotInput) -> anyhow::Result<()> {
    register_font();
    let mut rgb = vec![255u8; (WIDTH * HEIGHT * 3) as usize];
    draw(&mut rgb, input).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, WIDTH, HEIGHT);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header()?;
        w.write_image_data(&rgb)?;
    }
    radar_io::polar::write_atomically(path, &png_bytes)?;
    Ok(())
}

fn draw(buffer: &mut [u8], input: &PlotInput) -> Result<(), Box<dyn std::error::Error>> {
    // Plot coordinates: horizontal = y (right), vertical = x (forward).
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let all = input
        .odometry
        .iter()
        .chain(input.optimised)
        .chain(input.ground_truth.unwrap_or(&[]));
    for p in all {
        for a in 0..2 {
            if p[a].is_finite() {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
    }
    if !lo[0].is_finite() {
        lo = [-1.0, -1.0];
        hi = [1.0, 1.0];
    }
    // Equal scale: a square window around the centre, 5% margin.
    let span = ((hi[0] - lo[0]).max(hi[1] - lo[1]) * 1.05).max(10.0);
    let cx = (lo[0] + hi[0]) / 2.0;
    let cy = (lo[1] + hi[1]) / 2.0;
    let (x0, x1) = (cx - span / 2.0, cx + span / 2.0);
    let (y0, y1) = (cy - span / 2.0, cy + span / 2.0);

    let root = BitMapBackend::with_buffer(buffer, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(input.title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(y0..y1, x0..x1)?;
    chart
        .configure_mesh()
        .x_desc("y (right) [m]")
        .y_desc("x (forward) [m]")
        .label_style(("sans-serif", 14))
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    let flip = |p: &[f64; 2]| (p[1], p[0]);
    if let Some(gt) = input.ground_truth {
        chart
            .draw_series(LineSeries::new(gt.iter().map(flip), BLACK.stroke_width(2)))?
            .label("ground truth")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    }
    let odo_colour = RGBColor(230, 140, 20);
    chart
        .draw_series(LineSeries::new(
            input.odometry.iter().map(flip),
            odo_colour.stroke_width(2),
        ))?
        .label("odometry")
        .legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 20, y)], odo_colour.stroke_width(2))
        });
    let opt_colour = RGBColor(30, 90, 220);
    chart
        .draw_series(LineSeries::new(
            input.optimised.iter().map(flip),
            opt_colour.stroke_width(2),
        ))?
        .label("optimised")
        .legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 20, y)], opt_colour.stroke_width(2))
        });
    let loop_colour = RGBColor(220, 30, 30);
    chart
        .draw_series(
            input.loops.iter().map(|(a, b)| {
                PathElement::new(vec![flip(a), flip(b)], loop_colour.stroke_width(2))
            }),
        )?
        .label(format!("loop closures ({})", input.loops.len()))
        .legend(move |(x, y)| Circle::new((x + 10, y), 4, loop_colour.filled()));
    chart.draw_series(
        input
            .loops
            .iter()
            .map(|(_, b)| Circle::new(flip(b), 4, loop_colour.filled())),
    )?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    root.present()?;
    Ok(())
}

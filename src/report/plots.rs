//! The report's figures (inline SVG drawn with `plotters`' SVG backend: text is SVG `<text>`,
//! no font files are read) and the self-contained HTML page around them.

use super::{Fig5Plan, Flight, Report, StepSample, Trial};
use crate::config::Config;
use plotters::prelude::*;
use std::fmt::Write;

const WIDTH: u32 = 880;
const HEIGHT: u32 = 380;

/// One line of a chart.
struct Series {
    name: String,
    color: RGBColor,
    points: Vec<(f64, f64)>,
}

/// Most points drawn per line (longer series are thinned evenly: a 20 Hz flight of minutes
/// has thousands, more than the chart has pixels).
const MAX_POINTS: usize = 1200;

fn series(name: impl Into<String>, color: RGBColor, points: Vec<(f64, f64)>) -> Series {
    let every = points.len().div_ceil(MAX_POINTS).max(1);
    let last = points.last().copied();
    let mut points: Vec<(f64, f64)> = points.into_iter().step_by(every).collect();
    if let Some(l) = last
        && points.last() != Some(&l)
    {
        points.push(l);
    }
    Series {
        name: name.into(),
        color,
        points,
    }
}

/// A horizontal reference line.
struct HLine {
    name: String,
    y: f64,
    color: RGBColor,
}

const PALETTE: [RGBColor; 9] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(23, 190, 207),
];

fn light(c: RGBColor) -> RGBColor {
    let mix = |v: u8| ((u16::from(v) + 2 * 235) / 3) as u8;
    RGBColor(mix(c.0), mix(c.1), mix(c.2))
}

/// Range of the points (padded by 5%, never empty).
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad, hi + pad)
}

/// A line chart as SVG text; drawing errors become a short SVG saying so.
fn chart(title: &str, x_desc: &str, y_desc: &str, lines: &[Series], hlines: &[HLine]) -> String {
    let mut svg = String::new();
    let drawn = draw(&mut svg, title, x_desc, y_desc, lines, hlines);
    match drawn {
        Ok(()) => svg,
        Err(e) => format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{WIDTH}\" height=\"40\"><text x=\"10\" \
             y=\"25\">{}: {}</text></svg>",
            escape(title),
            escape(&e)
        ),
    }
}

fn draw(
    svg: &mut String,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    lines: &[Series],
    hlines: &[HLine],
) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let (x0, x1) = range(lines.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let (y0, y1) = range(
        lines
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .chain(hlines.iter().map(|h| h.y)),
    );
    let root = SVGBackend::with_string(svg, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut c = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(&e))?;
    c.configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .light_line_style(RGBColor(238, 238, 238))
        .draw()
        .map_err(|e| err(&e))?;
    for h in hlines {
        let color = h.color;
        c.draw_series(LineSeries::new(
            [(x0, h.y), (x1, h.y)],
            color.stroke_width(1),
        ))
        .map_err(|e| err(&e))?
        .label(h.name.clone())
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], color));
    }
    for s in lines {
        let color = s.color;
        c.draw_series(LineSeries::new(
            s.points.iter().copied(),
            color.stroke_width(2),
        ))
        .map_err(|e| err(&e))?
        .label(s.name.clone())
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2)));
    }
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

fn over_time(f: &Flight, v: impl Fn(&StepSample) -> f64) -> Vec<(f64, f64)> {
    f.samples.iter().map(|s| (s.t_s, v(s))).collect()
}

/// Top view of the circle: each robot and the payload's centre of mass against its reference.
fn tracks(f: &Flight) -> String {
    let mut lines = Vec::new();
    for (i, &c) in PALETTE.iter().enumerate().take(3) {
        lines.push(series(
            format!("robot {} reference", i + 1),
            light(c),
            f.samples
                .iter()
                .map(|s| (s.references_m[i].x, s.references_m[i].y))
                .collect(),
        ));
        lines.push(series(
            format!("robot {}", i + 1),
            c,
            f.samples
                .iter()
                .map(|s| (s.robots_m[i].x, s.robots_m[i].y))
                .collect(),
        ));
    }
    let c = PALETTE[3];
    lines.push(series(
        "payload CoM reference",
        light(c),
        f.samples
            .iter()
            .map(|s| (s.desired.position_m.x, s.desired.position_m.y))
            .collect(),
    ));
    lines.push(series(
        "payload CoM",
        c,
        f.samples
            .iter()
            .map(|s| (s.payload.position_m.x, s.payload.position_m.y))
            .collect(),
    ));
    chart(
        "Circle (trial 1): tracks seen from above against their references",
        "x (m)",
        "y (m)",
        &lines,
        &[],
    )
}

fn errors(f: &Flight) -> String {
    let mean = |e: &[f64; 3]| e.iter().sum::<f64>() / 3.0;
    let m = chart(
        "Circle (trial 1): errors against time",
        "t (s)",
        "error (m)",
        &[
            series(
                "robot cross-track (mean of 3)",
                PALETTE[0],
                over_time(f, |s| mean(&s.cross_track_m)),
            ),
            series(
                "robot along-track (mean of 3)",
                PALETTE[1],
                over_time(f, |s| mean(&s.along_track_m)),
            ),
            series(
                "payload CoM",
                PALETTE[3],
                over_time(f, StepSample::com_error_m),
            ),
        ],
        &[],
    );
    let deg = chart(
        "Circle (trial 1): payload orientation error",
        "t (s)",
        "error (deg)",
        &[series(
            "payload orientation",
            PALETTE[4],
            over_time(f, StepSample::orientation_error_deg),
        )],
        &[],
    );
    m + &deg
}

fn cone(f: &Flight) -> String {
    let mut lines = Vec::new();
    for i in 0..3 {
        for j in 0..3 {
            lines.push(series(
                format!("eta {}{}", i + 1, j + 1),
                PALETTE[3 * i + j],
                f.samples
                    .iter()
                    .filter_map(|s| s.eta.map(|e| (s.t_s, e[i][j])))
                    .collect(),
            ));
        }
    }
    chart(
        "Fig. 6: cone coordinates of the measured robots' equilibrium, rotate120",
        "t (s)",
        "eta_ij",
        &lines,
        &[HLine {
            name: "0 (cone boundary)".into(),
            y: 0.0,
            color: BLACK,
        }],
    )
}

fn deviation(d: &Flight, f: &Flight) -> String {
    let shifted = |fl: &Flight| {
        let t0 = fl.impulse_at_s.unwrap_or(0.0);
        fl.samples
            .iter()
            .map(|s| (s.t_s - t0, s.com_error_m()))
            .collect()
    };
    chart(
        "Fig. 5: payload deviation from its reference, impulse at t = 0",
        "t - t_impulse (s)",
        "deviation (m)",
        &[
            series("distance plan", PALETTE[0], shifted(d)),
            series("frequency plan", PALETTE[1], shifted(f)),
        ],
        &[],
    )
}

fn tensions(f: &Flight, config: &Config) -> String {
    let lines: Vec<Series> = (0..3)
        .map(|i| {
            series(
                format!("cable {}", i + 1),
                PALETTE[i],
                over_time(f, |s| s.tensions_n[i]),
            )
        })
        .collect();
    chart(
        "Circle (trial 1): estimated cable tensions",
        "t (s)",
        "tension (N)",
        &lines,
        &[HLine {
            name: "lambda_max".into(),
            y: config.limits.max_tension_n,
            color: RGBColor(200, 0, 0),
        }],
    )
}

/// Every figure, by file name.
pub(super) fn figures(report: &Report, config: &Config) -> Vec<(&'static str, String)> {
    let fl = &report.flights;
    vec![
        ("tracks.svg", tracks(&fl.circle)),
        ("errors.svg", errors(&fl.circle)),
        ("fig6_cone.svg", cone(&fl.rotate120)),
        (
            "fig5_deviation.svg",
            deviation(&fl.line_distance, &fl.line_frequency),
        ),
        ("tensions.svg", tensions(&fl.circle, config)),
    ]
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map_or("n/a".into(), |v| format!("{v:.2} {unit}"))
}

fn trial_row(t: &Trial) -> String {
    format!(
        "<tr><td>{}</td><td>{:.3}</td><td>{:.3}</td><td>{:.3}</td><td>{:.2}</td><td>{}</td></tr>",
        t.seed,
        t.columns.robot_rms_m,
        t.columns.robot_along_track_rms_m,
        t.columns.payload_com_rms_m,
        t.columns.payload_orientation_rms_deg,
        if t.completed {
            "completed".to_string()
        } else {
            escape(
                &t.failsafe_reason
                    .as_ref()
                    .map_or("did not complete".to_string(), |r| r.to_string()),
            )
        }
    )
}

fn fig5_row(name: &str, p: &Fig5Plan) -> String {
    format!(
        "<tr><td>{name}</td><td>{:.3}</td><td>{:.3}</td><td>{:.3}</td><td>{}</td><td>{:.3}</td><td>{}</td><td>{}</td></tr>",
        p.min_natural_frequency_hz,
        p.natural_frequencies_at_impulse_hz[0],
        p.peak_deviation_m,
        opt(p.settling_time_s, "s"),
        p.robot_peak_deviation_m,
        opt(p.robot_settling_time_s, "s"),
        if p.failsafe { "yes" } else { "no" }
    )
}

/// The whole page: tables, findings and the figures inline.
pub(super) fn html(report: &Report, config: &Config) -> String {
    let t = &report.table1;
    let mut h = String::new();
    h += "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>skyhook report</title><style>\
          body{font-family:sans-serif;max-width:920px;margin:2em auto;color:#222}\
          table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}\
          th{background:#f4f4f4}td:first-child{text-align:left}svg{display:block;margin:1em 0}</style></head><body>";
    h += "<h1>skyhook: the paper's experiments in lockstep</h1><p>Fink, Michael, Kim, Kumar (ISRR 2009), \
          flown by the ground station against the simulator on the virtual clock (in-memory MAVLink).</p>";
    h += "<h2>Table 1: the circle, one trial per simulator seed, the lab's realism</h2>";
    h += "<table><tr><th>seed</th><th>robot cross-track RMS (m)</th><th>robot along-track RMS (m)</th>\
          <th>payload CoM RMS (m)</th><th>payload orientation RMS (deg)</th><th>outcome</th></tr>";
    for tr in &t.trials {
        h += &trial_row(tr);
    }
    let _ = write!(
        h,
        "<tr><th>mean &plusmn; std</th><td>{:.3} &plusmn; {:.3}</td><td>{:.3} &plusmn; {:.3}</td><td>{:.3} &plusmn; {:.3}</td><td>{:.2} &plusmn; {:.2}</td><td></td></tr>\
         <tr><th>paper, trials 1-6</th><td>{:.3} &plusmn; {:.3}</td><td>-</td><td>{:.3} &plusmn; {:.3}</td><td>{:.2} &plusmn; {:.2}</td><td></td></tr></table>",
        t.mean.robot_rms_m,
        t.std.robot_rms_m,
        t.mean.robot_along_track_rms_m,
        t.std.robot_along_track_rms_m,
        t.mean.payload_com_rms_m,
        t.std.payload_com_rms_m,
        t.mean.payload_orientation_rms_deg,
        t.std.payload_orientation_rms_deg,
        t.paper_mean.robot_rms_m,
        t.paper_std.robot_rms_m,
        t.paper_mean.payload_com_rms_m,
        t.paper_std.payload_com_rms_m,
        t.paper_mean.payload_orientation_rms_deg,
        t.paper_std.payload_orientation_rms_deg,
    );
    let figs = figures(report, config);
    let fig = |name: &str| {
        figs.iter()
            .find(|(n, _)| *n == name)
            .map_or(String::new(), |(_, s)| s.clone())
    };
    h += &fig("tracks.svg");
    h += &fig("errors.svg");
    h += &fig("tensions.svg");

    let f5 = &report.fig5;
    let _ = write!(
        h,
        "<h2>Fig. 5: the same impulse ({} N s, +x, through the centre of mass) on both plans of the line</h2>",
        f5.impulse_n_s
    );
    h += "<table><tr><th>plan</th><th>lowest natural frequency (Hz)</th><th>lowest at the impulse (Hz)</th>\
          <th>peak deviation (m)</th><th>settling</th><th>robot peak (m)</th><th>robot settling</th><th>failsafe</th></tr>";
    h += &fig5_row("distance", &f5.distance);
    h += &fig5_row("frequency", &f5.frequency);
    h += "</table>";
    let _ = write!(h, "<p>{}</p>", escape(&f5.finding));
    h += &fig("fig5_deviation.svg");

    let f6 = &report.fig6;
    let _ = write!(
        h,
        "<h2>Fig. 6: rotate120 with the lab's realism</h2><p>Smallest of the nine cone coordinates of the \
         measured robots' equilibrium over {} control steps: <b>{:.4}</b> (at {:.1} s; {} steps without a rigid \
         equilibrium). Final yaw {:.2} deg, error {:.2} deg. Payload CoM RMS {:.3} m, orientation RMS {:.2} deg. \
         Failsafe: {}.</p>",
        f6.control_steps,
        f6.min_eta,
        f6.min_eta_at_s,
        f6.steps_without_equilibrium,
        f6.final_yaw_deg,
        f6.final_yaw_error_deg,
        f6.payload_com_rms_m,
        f6.payload_orientation_rms_deg,
        if f6.failsafe {
            escape(
                &f6.failsafe_reason
                    .as_ref()
                    .map_or("yes".to_string(), |r| r.to_string()),
            )
        } else {
            "no".into()
        }
    );
    h += &fig("fig6_cone.svg");

    let fc = &report.frequency_check;
    let _ = write!(
        h,
        "<h2>Frequency check</h2><p>Robots pinned at the middle waypoint of the line's distance plan, the payload \
         displaced 1 cm along its lowest mode and released: predicted {:.4} Hz (reduced Hessian), measured {:.4} Hz \
         over {} periods (simulator physics), relative error {:.2}%.</p>",
        fc.predicted_hz,
        fc.measured_hz,
        fc.periods,
        100.0 * fc.relative_error
    );
    h += "</body></html>\n";
    h
}

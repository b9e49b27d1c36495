//! The report's figures: four multi-panel figures, PNG and SVG, drawn from the numbers of
//! [`super::aggregate`] with the report's chart layer (`report::chart`).
//!
//! 1. `fig1_loops.png`: seed-averaged last-cycle loops σ(γ) (AQS) and σ̃(γ̃) (AQRD at the
//!    reference ξ), each seed centred on its loop centre σ_c, at up to four amplitudes, with the
//!    95 % t band of the mean per branch; one seed's loops over all cycles, shaded by cycle, the
//!    last cycle highlighted.
//! 2. `fig2_pattern_kappa.png`: 𝔉/𝔉₀^AQS and κ at the last snapshot versus the effective strain
//!    √κ₀·γ̃max (AQS at γmax), one curve per ξ; κ₀(ξ) and 𝔉₀(ξ)/𝔉₀^AQS on log-log axes with
//!    their power-law fits.
//! 3. `fig3_rescaled.png`: σ̃max/√κ₀, √κ₀·γ̃₀ and Ĩ versus √κ₀·γ̃max (AQS black, AQRD coloured by
//!    ξ, κ₀ ≡ 1 for AQS), linear (top) and log-log (bottom).
//! 4. `fig4_msd_drops.png`: MSD(t, t−1) versus t for each amplitude at the reference ξ and for
//!    AQS; the AQS + all-ξ overlay at the reference strain (per ξ the amplitude whose √κ₀γ̃max is
//!    closest on a log scale); the last-cycle stress-drop size distribution of the same tasks,
//!    AQRD sizes divided by √κ₀ (log bins, pooled over seeds).
//!
//! Every figure is always written. A panel without data (e.g. AQRD panels of an AQS-only file,
//! loops of a file written without curves) is drawn empty with a note saying why, and listed
//! in [`Figures::empty_panels`]. Error bars and bands are 95 % intervals (t over seeds; bootstrap
//! for κ₀(ξ) and 𝔉₀(ξ)). MSD values below [`MSD_FLOOR`] are drawn at the floor (the panel says
//! so).
//!
//! The figures are a pure function of the [`Report`] (it holds the loops, cycles and drop sizes
//! they draw); nothing here reads the sweep file. This module owns what the figures show (their
//! panels, series, colours, labels, notes and captions); how a panel is drawn (axes, ticks, log
//! scales, legends, notes, the PNG and SVG backends) is the chart layer's.

use super::aggregate::{self, Estimate, Group, Quantity, Report};
pub use super::chart::SIZE;
use super::chart::{draw_figure, register_font, tick, Band, Corner, Entry, Panel, Pt, Series};
use super::ReportError;
use crate::task::Protocol;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// MSD values below this are drawn at it on log axes: a limit cycle returns every particle to
/// round-off, MSD ≈ (1e-16·L)² ≲ 1e-27, and an exact zero cannot be drawn at all.
pub const MSD_FLOOR: f64 = 1e-30;
/// Amplitudes shown in the loop panels.
const LOOP_AMPLITUDES: usize = 4;
/// Log bins of the stress-drop histogram.
const DROP_BINS: usize = 12;

/// File of figure 1, the loops (its SVG beside it).
pub const FIG_LOOPS: &str = "fig1_loops.png";
/// File of figure 2, 𝔉 and κ versus the effective strain, κ₀(ξ) and 𝔉₀(ξ)/𝔉₀^AQS.
pub const FIG_PATTERN: &str = "fig2_pattern_kappa.png";
/// File of figure 3, the rescaled loop measures versus the effective strain.
pub const FIG_RESCALED: &str = "fig3_rescaled.png";
/// File of figure 4, MSD(t, t−1) and the stress-drop sizes.
pub const FIG_MSD: &str = "fig4_msd_drops.png";

/// What [`write_figures`] wrote.
#[derive(Debug, Clone, Default)]
pub struct Figures {
    /// The PNG files, one per figure, in order (each with its SVG beside it).
    pub files: Vec<PathBuf>,
    /// (file name, caption) for the summary.
    pub captions: Vec<(String, String)>,
    /// "fig (panel): reason" for every panel drawn without data.
    pub empty_panels: Vec<String>,
}

const AQS_COLOR: RGBColor = BLACK;
/// Tableau 10: ξ colours, by the ξ's index among all ξ of the file (stable across figures).
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(127, 127, 127),
];
/// Viridis anchors for sequences (amplitudes).
const VIRIDIS: [(u8, u8, u8); 5] = [
    (68, 1, 84),
    (59, 82, 139),
    (33, 145, 140),
    (94, 201, 98),
    (200, 205, 30),
];

fn lerp_color(a: (u8, u8, u8), b: (u8, u8, u8), t: f64) -> RGBColor {
    let l = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * t).round() as u8;
    RGBColor(l(a.0, b.0), l(a.1, b.1), l(a.2, b.2))
}

/// Colour i of m along viridis (dark to light; the lightest end is cut for contrast on white).
fn sequential(i: usize, m: usize) -> RGBColor {
    let t = if m <= 1 {
        0.0
    } else {
        0.85 * i as f64 / (m - 1) as f64
    };
    let s = t * (VIRIDIS.len() - 1) as f64;
    let k = (s.floor() as usize).min(VIRIDIS.len() - 2);
    lerp_color(VIRIDIS[k], VIRIDIS[k + 1], s - k as f64)
}

fn xi_color(r: &Report, xi: f64) -> RGBColor {
    let i = r
        .xis
        .iter()
        .position(|x| x.xi.to_bits() == xi.to_bits())
        .unwrap_or(0);
    PALETTE[i % PALETTE.len()]
}

/// Up to `max` evenly spread indices of 0..n.
fn spread(n: usize, max: usize) -> Vec<usize> {
    if n <= max {
        return (0..n).collect();
    }
    let mut v: Vec<usize> = (0..max)
        .map(|i| ((i * (n - 1)) as f64 / (max - 1) as f64).round() as usize)
        .collect();
    v.dedup();
    v
}

fn seeds_text(n: usize) -> String {
    if n == 1 {
        "n = 1, no CI".into()
    } else {
        format!("n = {n}")
    }
}

const EFF: &str = "effective strain √κ₀·γ̃max (AQS: γmax)";

fn amp_text(g: &Group) -> String {
    match g.key.protocol {
        Protocol::Aqs => format!("γmax = {}", g.key.amplitude),
        Protocol::Aqrd => format!("ũmax/L = {}", g.key.amplitude),
    }
}

/// Figure 1 (a, b): the seed-averaged last cycles of up to [`LOOP_AMPLITUDES`] amplitudes of a
/// protocol, each seed centred on its loop centre, with the 95 % t band per branch.
fn mean_loops_panel(r: &Report, proto: Protocol, xi: Option<f64>) -> Panel {
    let xi_text = xi.map_or("–".into(), |x| x.to_string());
    let (gl, sl) = if proto == Protocol::Aqs {
        ("γ", "σ − σ_c")
    } else {
        ("γ̃", "σ̃ − σ̃_c")
    };
    let title = match proto {
        Protocol::Aqs => "(a) AQS: last cycle, mean over seeds".to_string(),
        Protocol::Aqrd => format!("(b) AQRD ξ = {xi_text}: last cycle, mean over seeds"),
    };
    let mut p = Panel::new(title, gl, sl);
    p.legend = Some(Corner::TopLeft);
    let groups = r.groups_of(proto, xi);
    p.empty = no_loops_text(proto, !groups.is_empty());
    let pick = spread(groups.len(), LOOP_AMPLITUDES);
    // Largest amplitude first: its wide loop and band at the bottom, the small loops on top.
    for (j, &i) in pick.iter().enumerate().rev() {
        let g = groups[i];
        let Some(avg) = &g.last_cycle else { continue };
        let c = sequential(j, pick.len());
        let pts: Vec<Pt> = avg
            .strain
            .iter()
            .zip(&avg.stress)
            .map(|(&x, e)| Pt::new(x, e.mean))
            .collect();
        p.series.push(Series::line(
            Some(format!("{} ({})", amp_text(g), seeds_text(avg.seeds))),
            c,
            2,
            pts,
        ));
        if avg.seeds > 1 {
            for (a, b) in [(0, avg.half), (avg.half, avg.strain.len() - 1)] {
                p.bands.push(Band {
                    color: c,
                    x: avg.strain[a..=b].to_vec(),
                    lo: avg.stress[a..=b].iter().map(Estimate::low).collect(),
                    hi: avg.stress[a..=b].iter().map(Estimate::high).collect(),
                });
            }
        }
    }
    p.notes.push("each seed centred on its loop centre σ_c = ½[σ(+A) + σ(−A)]; band: 95 % t interval over seeds".into());
    p
}

/// Why a loop panel is empty: no rows of the protocol, or no curves in the file.
fn no_loops_text(proto: Protocol, has_rows: bool) -> String {
    if !has_rows {
        format!("no {} data", proto.name().to_uppercase())
    } else {
        "no curves in this file ([record] curve = false)".to_string()
    }
}

/// Figure 1 (c, d): the lowest seed's cycles 1..T at the largest amplitude of a protocol, raw
/// stress, shaded light to dark, the last in red.
fn seed_cycles_panel(r: &Report, proto: Protocol, xi: Option<f64>) -> Panel {
    let xi_text = xi.map_or("–".into(), |x| x.to_string());
    let (gl, sl) = if proto == Protocol::Aqs {
        ("γ", "σ")
    } else {
        ("γ̃", "σ̃")
    };
    let groups = r.groups_of(proto, xi);
    let g = groups.last();
    let title = match (proto, g) {
        (Protocol::Aqs, Some(g)) => format!(
            "(c) AQS γmax = {}, seed {}: cycles 1..{}",
            g.key.amplitude, g.seeds[0], r.cycles
        ),
        (Protocol::Aqrd, Some(g)) => format!(
            "(d) AQRD ξ = {xi_text}, ũmax/L = {}, seed {}: cycles 1..{}",
            g.key.amplitude, g.seeds[0], r.cycles
        ),
        (Protocol::Aqs, None) => "(c) AQS: one seed, all cycles".into(),
        (Protocol::Aqrd, None) => "(d) AQRD: one seed, all cycles".into(),
    };
    let mut p = Panel::new(title, gl, sl);
    p.legend = Some(Corner::TopLeft);
    p.empty = no_loops_text(proto, g.is_some());
    let Some(cycles) = g.and_then(|g| g.first_seed.as_ref()) else {
        return p;
    };
    let t = cycles.paths.len();
    for (i, (x, y)) in cycles.paths.iter().enumerate() {
        let last = i + 1 == t;
        let shade = if t > 2 {
            i as f64 / (t - 2) as f64
        } else {
            0.0
        };
        let color = if last {
            RGBColor(214, 39, 40)
        } else {
            lerp_color((190, 190, 190), (40, 60, 130), shade)
        };
        let label = if last {
            Some(format!("cycle {t} (last)"))
        } else if i == 0 {
            Some("cycle 1".to_string())
        } else if i + 2 == t {
            Some(format!("cycle {}", i + 1))
        } else {
            None
        };
        let pts = x.iter().zip(y).map(|(&a, &b)| Pt::new(a, b)).collect();
        p.series
            .push(Series::line(label, color, if last { 3 } else { 2 }, pts));
    }
    p.notes
        .push("raw stress (not centred); earlier cycles light, later dark, the last in red".into());
    p
}

/// Figure 1: loops.
fn loops_figure(r: &Report, path: &Path) -> Result<Vec<String>, ReportError> {
    let xi = r.reference_xi();
    let panels = [
        mean_loops_panel(r, Protocol::Aqs, None),
        mean_loops_panel(r, Protocol::Aqrd, xi),
        seed_cycles_panel(r, Protocol::Aqs, None),
        seed_cycles_panel(r, Protocol::Aqrd, xi),
    ];
    draw_figure(path, "Figure 1: stress–strain loops", (2, 2), &panels, &[])
}

fn eff_series(
    r: &Report,
    proto: Protocol,
    xi: Option<f64>,
    f: impl Fn(&Group) -> Estimate,
) -> Option<Series> {
    let groups = r.groups_of(proto, xi);
    if groups.is_empty() {
        return None;
    }
    let pts: Vec<Pt> = groups
        .iter()
        .map(|g| Pt::est(g.effective_strain.value, &f(g)))
        .collect();
    let (label, color) = match xi {
        None => ("AQS".to_string(), AQS_COLOR),
        Some(x) => (format!("AQRD ξ = {x}"), xi_color(r, x)),
    };
    Some(Series::new(Some(label), color, pts))
}

/// AQS and every ξ with data, as series of `f` versus the effective strain.
fn protocol_series(r: &Report, aqs: bool, f: impl Fn(&Group) -> Estimate + Copy) -> Vec<Series> {
    let mut v = Vec::new();
    if aqs {
        v.extend(eff_series(r, Protocol::Aqs, None, f));
    }
    for x in r.xis_with_data() {
        v.extend(eff_series(r, Protocol::Aqrd, Some(x), f));
    }
    v
}

/// Legend entries of AQS (if it has data) and every ξ with data.
fn protocol_entries(r: &Report) -> Vec<Entry> {
    let mut v = Vec::new();
    if !r.groups_of(Protocol::Aqs, None).is_empty() {
        v.push(Entry {
            label: "AQS".into(),
            color: AQS_COLOR,
            line: true,
            marker: true,
        });
    }
    for x in r.xis_with_data() {
        v.push(Entry {
            label: format!("AQRD ξ = {x}"),
            color: xi_color(r, x),
            line: true,
            marker: true,
        });
    }
    v
}

/// Figure 2 (a): 𝔉(end)/𝔉₀^AQS versus the effective strain, one curve per protocol and ξ.
fn pattern_end_panel(r: &Report) -> Panel {
    let mut a =
        Panel::new("(a) 𝔉/𝔉₀^AQS at the last snapshot", EFF, "𝔉(end) / 𝔉₀^AQS").log(true, false);
    a.legend = None;
    a.series = protocol_series(r, true, |g| g.get(Quantity::PatternRatioEnd));
    a.notes.push(
        "𝔉: pattern variance (§9; F in the PNG), per task over the same task's 𝔉₀^AQS; bars: 95 % t interval"
            .into(),
    );
    a.empty = "no pattern variances in this file (moduli disabled?)".into();
    a
}

/// Figure 2 (b): κ(end) versus the effective strain per ξ, with κ₀(ξ) dashed.
fn kappa_end_panel(r: &Report) -> Panel {
    let xis = r.xis_with_data();
    let mut b =
        Panel::new("(b) κ = μ_AQRD/μ_AQS at the last snapshot", EFF, "κ(end)").log(true, false);
    b.legend = None;
    b.series = protocol_series(r, false, |g| g.get(Quantity::KappaEnd));
    for &x in &xis {
        let k0 = r.xi(x).map_or(f64::NAN, |s| s.kappa0.ratio.value);
        let groups = r.groups_of(Protocol::Aqrd, Some(x));
        if k0.is_finite() && !groups.is_empty() {
            let (lo, hi) = (
                groups[0].effective_strain.value,
                groups[groups.len() - 1].effective_strain.value,
            );
            let mut s = Series::line(
                None,
                xi_color(r, x),
                2,
                vec![Pt::new(lo, k0), Pt::new(hi, k0)],
            );
            s.dashed = true;
            b.series.push(s);
        }
    }
    b.notes
        .push("dashed: κ₀(ξ) of the initial state; AQS has κ ≡ 1; bars: 95 % t interval".into());
    b.empty = if xis.is_empty() {
        "no AQRD data".into()
    } else {
        "no κ values in this file (moduli disabled?)".into()
    };
    b
}

/// Figure 2 (c, d): a ratio of seed means versus ξ on log-log axes with its bootstrap bars and
/// the fitted power law A·ξ^β.
fn xi_ratio_panel(
    r: &Report,
    (title, ylab): (&str, &str),
    fit: &Option<aggregate::PowerLaw>,
    get: fn(&aggregate::XiSummary) -> aggregate::RatioEstimate,
) -> Panel {
    let xis = r.xis_with_data();
    let mut p = Panel::new(title, "ξ", ylab).log(true, true);
    p.legend = Some(Corner::TopRight);
    let pts: Vec<Pt> = r
        .xis
        .iter()
        .filter(|x| !x.seeds.is_empty())
        .map(|x| {
            let e = get(x);
            Pt {
                x: x.xi,
                y: e.ratio.value,
                lo: e.ratio.low,
                hi: e.ratio.high,
            }
        })
        .collect();
    if pts.iter().any(|q| q.y.is_finite()) {
        let mut s = Series::new(
            Some("ratio of seed means".into()),
            RGBColor(31, 119, 180),
            pts,
        );
        s.line = false;
        p.series.push(s);
    }
    if let Some(f) = fit {
        let (lo, hi) = (xis[0], xis[xis.len() - 1]);
        let grid: Vec<Pt> = (0..=40)
            .map(|i| {
                let x = lo * (hi / lo).powf(i as f64 / 40.0);
                Pt::new(x, f.at(x))
            })
            .collect();
        let ci = if f.beta.low.is_nan() {
            "(no CI)".into()
        } else {
            format!("[{}, {}]", tick(f.beta.low), tick(f.beta.high))
        };
        p.series.push(Series::line(
            Some(format!("fit A·ξ^β, β = {} {ci}", tick(f.beta.value))),
            RGBColor(214, 39, 40),
            2,
            grid,
        ));
        p.notes.push("bars: 95 % paired bootstrap over seeds; fit: least squares in log-log, β with bootstrap 95 % CI".into());
    } else {
        p.notes.push(
            "bars: 95 % paired bootstrap over seeds; no fit (needs two or more ξ with an estimate)"
                .into(),
        );
    }
    p.empty = if xis.is_empty() {
        "no AQRD data".into()
    } else {
        "no moduli in this file (moduli disabled?)".into()
    };
    p
}

/// Figure 2: pattern variance and κ at the end; κ₀(ξ), 𝔉₀(ξ).
fn pattern_figure(r: &Report, path: &Path) -> Result<Vec<String>, ReportError> {
    let panels = [
        pattern_end_panel(r),
        kappa_end_panel(r),
        xi_ratio_panel(
            r,
            ("(c) κ₀(ξ) = ⟨μ₀_AQRD⟩/⟨μ₀_AQS⟩", "κ₀"),
            &r.kappa0_fit,
            |x| x.kappa0,
        ),
        xi_ratio_panel(
            r,
            ("(d) 𝔉₀(ξ)/𝔉₀^AQS = ⟨𝔉₀⟩/⟨𝔉₀^AQS⟩", "𝔉₀ / 𝔉₀^AQS"),
            &r.pattern0_fit,
            |x| x.pattern0,
        ),
    ];
    draw_figure(
        path,
        "Figure 2: pattern variance and modulus ratio",
        (2, 2),
        &panels,
        &protocol_entries(r),
    )
}

/// Figure 3: rescaled loop measures versus the effective strain.
fn rescaled_figure(r: &Report, path: &Path) -> Result<Vec<String>, ReportError> {
    type Getter = fn(&Group) -> Estimate;
    let cols: [(&str, &str, Getter); 3] = [
        (
            "σmax (AQS), σ̃max/√κ₀ (AQRD)",
            "σmax/√κ₀",
            |g| g.sigma_max_rescaled,
        ),
        ("γ₀ (AQS), √κ₀·γ̃₀ (AQRD)", "√κ₀·γ₀", |g| g.gamma_0_rescaled),
        ("I (AQS), Ĩ (AQRD)", "loop area I", |g| {
            g.get(Quantity::LoopArea)
        }),
    ];
    let mut panels = Vec::new();
    for (row, log) in [(0, false), (1, true)] {
        for (c, (ylab, short, get)) in cols.iter().enumerate() {
            let letter = (b'a' + (row * 3 + c) as u8) as char;
            let scale = if log { "log-log" } else { "linear" };
            let mut p =
                Panel::new(format!("({letter}) {short}, {scale}"), EFF, *ylab).log(log, log);
            p.legend = None;
            p.series = protocol_series(r, true, *get);
            p.notes.push("bars: 95 % t interval over seeds".into());
            if log && c > 0 {
                // γ₀ and I of a reversible loop are zero up to round-off (≈ 1e-15): drawn at
                // the resolution, 1e-6 of the smallest loop's scale (γmax, σmax·γmax), not as data.
                let min_pos = |v: Vec<f64>| {
                    v.into_iter()
                        .filter(|x| x.is_finite() && *x > 0.0)
                        .fold(f64::INFINITY, f64::min)
                };
                let scale = if c == 1 {
                    min_pos(r.groups.iter().map(|g| g.effective_strain.value).collect())
                } else {
                    min_pos(
                        r.groups
                            .iter()
                            .map(|g| (g.get(Quantity::SigmaMax).mean * g.strain_amplitude).abs())
                            .collect(),
                    )
                };
                if scale.is_finite() {
                    p.y_floor = Some(1e-6 * scale);
                    p.notes
                        .push("below 1e-6 of the loop scale: round-off (reversible)".into());
                }
            }
            panels.push(p);
        }
    }
    draw_figure(
        path,
        "Figure 3: loop measures versus effective strain, rescaled by κ₀",
        (2, 3),
        &panels,
        &protocol_entries(r),
    )
}

/// MSD(t, t−1) of a group: the median over seeds, bars from the first to the third quartile
/// (MSD spans decades between seeds; a mean's t interval would cross zero on the log axis).
fn msd_series(g: &Group, label: String, color: RGBColor) -> Series {
    let pts = g
        .msd_quartiles
        .iter()
        .enumerate()
        .map(|(i, &(q1, med, q3))| Pt {
            x: (i + 1) as f64,
            y: med,
            lo: q1,
            hi: q3,
        })
        .collect();
    Series::new(Some(label), color, pts)
}

fn msd_panel(title: String) -> Panel {
    let mut p = Panel::new(title, "cycle t", "MSD(t, t−1)").log(false, true);
    p.y_floor = Some(MSD_FLOOR);
    p.x_integer = true;
    p.legend = Some(Corner::TopRight);
    p
}

/// Figure 4 (a, b): MSD(t, t−1) per amplitude of a protocol (at the reference ξ for AQRD).
fn msd_protocol_panel(r: &Report, proto: Protocol, xi: Option<f64>, letter: char) -> Panel {
    let title = match proto {
        Protocol::Aqrd => format!(
            "({letter}) AQRD ξ = {}: MSD(t, t−1) per amplitude",
            xi.map_or("–".into(), |x| x.to_string())
        ),
        Protocol::Aqs => format!("({letter}) AQS: MSD(t, t−1) per amplitude"),
    };
    let mut p = msd_panel(title);
    let groups = r.groups_of(proto, xi);
    for (i, g) in groups.iter().enumerate() {
        p.series
            .push(msd_series(g, amp_text(g), sequential(i, groups.len())));
    }
    p.notes
        .push("median over seeds; bars: first to third quartile".into());
    p.empty = format!("no {} data", proto.name().to_uppercase());
    p
}

/// A group of the cross-protocol overlay: its label, colour and the factor that brings its
/// stress-drop sizes onto the AQS scale (1/√κ₀ for AQRD).
struct Overlay<'a> {
    group: &'a Group,
    label: String,
    color: RGBColor,
    drop_scale: f64,
}

/// The overlay at the reference strain: the AQS group at it and, per ξ, the amplitude whose
/// √κ₀γ̃max is closest on a log scale.
fn overlay_groups(r: &Report) -> Vec<Overlay<'_>> {
    let Some(t) = r.reference_strain() else {
        return Vec::new();
    };
    let mut chosen = Vec::new();
    if let Some(g) = r
        .groups_of(Protocol::Aqs, None)
        .into_iter()
        .find(|g| g.strain_amplitude == t)
    {
        chosen.push(Overlay {
            group: g,
            label: format!("AQS γmax = {}", g.key.amplitude),
            color: AQS_COLOR,
            drop_scale: 1.0,
        });
    }
    for x in r.xis_with_data() {
        if let Some(g) = r.closest_effective(x, t) {
            chosen.push(Overlay {
                group: g,
                label: format!("ξ = {x}: √κ₀γ̃max = {}", tick(g.effective_strain.value)),
                color: xi_color(r, x),
                drop_scale: 1.0 / g.sqrt_kappa0,
            });
        }
    }
    chosen
}

/// Figure 4 (d): the last-cycle stress-drop size densities of the overlay's groups (log bins
/// over their common range, pooled over seeds; AQRD sizes divided by √κ₀).
fn drops_panel(chosen: &[Overlay<'_>], target: &str) -> Panel {
    let mut d = Panel::new(
        format!("(d) last-cycle stress drops at effective strain ≈ {target}"),
        "drop size |Δσ| (AQS), |Δσ̃|/√κ₀ (AQRD)",
        "probability density",
    )
    .log(true, true);
    let samples: Vec<Vec<f64>> = chosen
        .iter()
        .map(|o| {
            o.group
                .drop_sizes
                .iter()
                .map(|s| s * o.drop_scale)
                .filter(|s| s.is_finite() && *s > 0.0)
                .collect()
        })
        .collect();
    if let Some(h) = aggregate::log_histogram(&samples, DROP_BINS) {
        let centres: Vec<f64> = h.edges.windows(2).map(|e| (e[0] * e[1]).sqrt()).collect();
        for (o, (dens, s)) in chosen.iter().zip(h.density.iter().zip(&samples)) {
            if s.is_empty() {
                d.notes.push(format!(
                    "{}: no stress drops in the last cycle ({} seeds)",
                    o.label, o.group.status.done
                ));
                continue;
            }
            // Empty bins break the line rather than being drawn at zero.
            let pts = centres
                .iter()
                .zip(dens)
                .map(|(&x, &y)| Pt::new(x, if y > 0.0 { y } else { f64::NAN }))
                .collect();
            d.series.push(Series::new(
                Some(format!(
                    "{} ({} drops, {} seeds)",
                    o.label,
                    s.len(),
                    o.group.status.done
                )),
                o.color,
                pts,
            ));
        }
        d.notes.push(format!(
            "{DROP_BINS} log bins over the common range, pooled over seeds; empty bins left out"
        ));
    }
    d.empty = if chosen.is_empty() {
        "no data".into()
    } else {
        "no stress drops in the last cycle".into()
    };
    d
}

/// Figure 4: MSD and stress drops.
fn msd_figure(r: &Report, path: &Path) -> Result<Vec<String>, ReportError> {
    let chosen = overlay_groups(r);
    let tt = r.reference_strain().map_or("–".into(), tick);
    let mut c = msd_panel(format!("(c) MSD(t, t−1) at effective strain ≈ {tt}"));
    for o in &chosen {
        c.series.push(msd_series(o.group, o.label.clone(), o.color));
    }
    c.notes.push("per ξ the amplitude whose √κ₀γ̃max is closest to the target (log scale); median, bars: quartiles".into());
    c.empty = "no data".into();
    let panels = [
        msd_protocol_panel(r, Protocol::Aqrd, r.reference_xi(), 'a'),
        msd_protocol_panel(r, Protocol::Aqs, None, 'b'),
        c,
        drops_panel(&chosen, &tt),
    ];
    draw_figure(
        path,
        "Figure 4: memory (MSD between cycles) and stress drops",
        (2, 2),
        &panels,
        &[],
    )
}

/// Writes the four figures into `dir`.
pub fn write_figures(r: &Report, dir: &Path) -> Result<Figures, ReportError> {
    register_font()?;
    let mut out = Figures::default();
    let mut add = |name: &str, caption: String, empty: Vec<String>| {
        out.files.push(dir.join(name));
        out.captions.push((name.to_string(), caption));
        out.empty_panels.extend(empty);
    };
    let ref_xi = r.reference_xi().map_or("–".into(), |x| x.to_string());
    let target = r.reference_strain().map_or("–".into(), tick);

    let p = dir.join(FIG_LOOPS);
    let e = loops_figure(r, &p)?;
    add(FIG_LOOPS, format!("(a, b) seed-averaged last-cycle loops σ − σ_c versus γ (AQS) and σ̃ − σ̃_c versus γ̃ (AQRD at the reference ξ = {ref_xi}, the lower median of the ξ with data) at up to {LOOP_AMPLITUDES} amplitudes spread over the range; each seed's loop is centred on its own loop centre σ_c = ½[σ(+A) + σ(−A)] before averaging, since residual stresses differ between seeds by more than a small loop's σmax; shaded: 95 % t interval of the mean, per branch. (c, d) the lowest seed at the largest amplitude, raw stress, cycles 1..T shaded light to dark, the last cycle in red."), e);

    let p = dir.join(FIG_PATTERN);
    let e = pattern_figure(r, &p)?;
    add(FIG_PATTERN, "(a) 𝔉(end)/𝔉₀^AQS (per task, then averaged) and (b) κ(end) versus √κ₀·γ̃max (AQS at γmax), one curve per ξ, 95 % t bars; dashed: κ₀(ξ). (c) κ₀(ξ) and (d) 𝔉₀(ξ)/𝔉₀^AQS, ratios of seed means with 95 % paired bootstrap bars, and the least-squares power law in log-log (β with its bootstrap interval).".into(), e);

    let p = dir.join(FIG_RESCALED);
    let e = rescaled_figure(r, &p)?;
    add(FIG_RESCALED, "σ̃max/√κ₀, √κ₀·γ̃₀ and Ĩ versus √κ₀·γ̃max (κ₀ ≡ 1 for AQS): linear (top), log-log (bottom, non-positive values left out and counted in the panel). Bars: 95 % t interval over seeds scaled by the point estimate of √κ₀ (κ₀'s own uncertainty is in conversion.csv).".into(), e);

    let p = dir.join(FIG_MSD);
    let e = msd_figure(r, &p)?;
    add(FIG_MSD, format!("(a) MSD(t, t−1) per amplitude at ξ = {ref_xi}, (b) for AQS, (c) AQS at γmax = {target} with, per ξ, the amplitude whose √κ₀γ̃max is closest (log scale); log y, values below {MSD_FLOOR:.0e} (round-off in a limit cycle) drawn at {MSD_FLOOR:.0e}; the median over seeds, bars from the first to the third quartile. (d) last-cycle stress-drop sizes of the same tasks, AQRD |Δσ̃| divided by √κ₀, pooled over seeds, {DROP_BINS} log bins, probability density."), e);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_keeps_the_ends() {
        assert_eq!(spread(3, 4), vec![0, 1, 2]);
        assert_eq!(spread(10, 4), vec![0, 3, 6, 9]);
    }
}

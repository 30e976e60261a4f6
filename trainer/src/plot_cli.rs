//! `pgmorl plot`: pictures of a run (the Pareto front with its families and their continuous curves,
//! the paper's Figure 5; the t-SNE embedding coloured by family; HV and SP against env steps) or of
//! an experiment's learning curves (HV against env steps per algorithm, Figure 4), as SVG and PNG.
//!
//! Text needs a TrueType font: `PGMORL_FONT=/path/font.ttf`, else DejaVu Sans or Liberation Sans at
//! their Debian paths (`apt-get install fonts-dejavu-core`). Without one the pictures are drawn
//! without text, and the command says so.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow};
use pgmorl_trainer::analysis::Analysis;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::usage;

/// The command line of `pgmorl plot`.
#[derive(clap::Args)]
pub struct Args {
    /// A run directory of `pgmorl train` (its analysis.json, if any, colours the families).
    #[arg(required_unless_present = "curves", conflicts_with = "curves")]
    pub run: Option<PathBuf>,
    /// Learning curves of `scripts/experiments.py` (curves.csv): HV against env steps per algorithm.
    #[arg(long)]
    pub curves: Option<PathBuf>,
    /// Directory for the pictures (default: RUN/plots, or the curves file's directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

const SIZE: (u32, u32) = (900, 650);

pub fn run(args: Args) -> Result<()> {
    let labels = load_font();
    if !labels {
        println!(
            "no TrueType font found (PGMORL_FONT, or /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf): pictures without text"
        );
    }
    let written = match (&args.run, &args.curves) {
        (Some(run), _) => {
            let out = args.out.clone().unwrap_or_else(|| run.join("plots"));
            plot_run(run, &out, labels)?
        }
        (None, Some(curves)) => {
            let out = args
                .out
                .clone()
                .unwrap_or_else(|| curves.parent().map_or_else(|| PathBuf::from("."), Path::to_path_buf));
            plot_curves(curves, &out, labels)?
        }
        (None, None) => return Err(usage("give a run directory or --curves FILE")),
    };
    for w in written {
        println!("wrote {}", w.display());
    }
    Ok(())
}

fn load_font() -> bool {
    let candidates: Vec<PathBuf> = std::env::var_os("PGMORL_FONT")
        .map(PathBuf::from)
        .into_iter()
        .chain(
            [
                "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
                "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
                "/usr/share/fonts/TTF/DejaVuSans.ttf",
            ]
            .map(PathBuf::from),
        )
        .collect();
    for path in candidates {
        if let Ok(bytes) = std::fs::read(&path) {
            // plotters keeps registered fonts for the process: leaked once, on purpose.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return true;
            }
        }
    }
    false
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// A figure drawn on any backend: called once for SVG and once for PNG.
type Figure<'a> = dyn Fn(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<()> + 'a;
type FigurePng<'a> = dyn Fn(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()> + 'a;

/// Writes `stem.svg` and `stem.png` in `out`.
fn both(out: &Path, stem: &str, svg: &Figure<'_>, png: &FigurePng<'_>) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let (s, p) = (out.join(format!("{stem}.svg")), out.join(format!("{stem}.png")));
    {
        let root = SVGBackend::new(&s, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        svg(&root)?;
        root.present().map_err(|e| anyhow!("{}: {e}", s.display()))?;
    }
    {
        let root = BitMapBackend::new(&p, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        png(&root)?;
        root.present().map_err(|e| anyhow!("{}: {e}", p.display()))?;
    }
    Ok(vec![s, p])
}

/// Axis range with a 5 % margin.
fn range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)));
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let pad = if hi > lo { 0.05 * (hi - lo) } else { lo.abs().max(1.0) * 0.05 };
    (lo - pad)..(hi + pad)
}

/// Scatter of points (with optional polylines) in a 2-D chart: the front, its projections, the
/// embedding.
struct Scatter<'a> {
    title: String,
    x_label: &'a str,
    y_label: &'a str,
    /// (x, y, group).
    points: Vec<(f64, f64, usize)>,
    /// Polylines, one per group.
    curves: Vec<(usize, Vec<(f64, f64)>)>,
    groups: Vec<String>,
}

fn draw_scatter<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, s: &Scatter<'_>, labels: bool) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let xr = range(s.points.iter().map(|p| p.0));
    let yr = range(s.points.iter().map(|p| p.1));
    let mut builder = ChartBuilder::on(area);
    builder.margin(20).x_label_area_size(if labels { 45 } else { 10 }).y_label_area_size(if labels { 70 } else { 10 });
    if labels {
        builder.caption(&s.title, ("sans-serif", 22));
    }
    let mut chart = builder.build_cartesian_2d(xr, yr).map_err(|e| anyhow!("{e}"))?;
    let mut mesh = chart.configure_mesh();
    if labels {
        mesh.x_desc(s.x_label).y_desc(s.y_label);
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(|e| anyhow!("{e}"))?;
    for (g, curve) in &s.curves {
        chart
            .draw_series(LineSeries::new(curve.iter().copied(), colour(*g).stroke_width(2)))
            .map_err(|e| anyhow!("{e}"))?;
    }
    for (g, name) in s.groups.iter().enumerate() {
        let series = chart
            .draw_series(s.points.iter().filter(|p| p.2 == g).map(|p| Circle::new((p.0, p.1), 5, colour(g).filled())))
            .map_err(|e| anyhow!("{e}"))?;
        if labels {
            series.label(name.as_str()).legend(move |(x, y)| Circle::new((x, y), 5, colour(g).filled()));
        }
    }
    if labels && s.groups.len() > 1 {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
    }
    Ok(())
}

/// Line chart: (name, points) per series.
struct Lines<'a> {
    title: String,
    x_label: &'a str,
    y_label: &'a str,
    series: Vec<(String, Vec<(f64, f64)>)>,
}

fn draw_lines<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, l: &Lines<'_>, labels: bool) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let xr = range(l.series.iter().flat_map(|s| s.1.iter().map(|p| p.0)));
    let yr = range(l.series.iter().flat_map(|s| s.1.iter().map(|p| p.1)));
    let mut builder = ChartBuilder::on(area);
    builder.margin(20).x_label_area_size(if labels { 45 } else { 10 }).y_label_area_size(if labels { 80 } else { 10 });
    if labels {
        builder.caption(&l.title, ("sans-serif", 22));
    }
    let mut chart = builder.build_cartesian_2d(xr, yr).map_err(|e| anyhow!("{e}"))?;
    let mut mesh = chart.configure_mesh();
    let sci = |v: &f64| format!("{v:.3e}");
    if labels {
        mesh.x_desc(l.x_label).y_desc(l.y_label).x_label_formatter(&sci).y_label_formatter(&sci);
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(|e| anyhow!("{e}"))?;
    for (i, (name, points)) in l.series.iter().enumerate() {
        let series = chart
            .draw_series(LineSeries::new(points.iter().copied(), colour(i).stroke_width(2)).point_size(3))
            .map_err(|e| anyhow!("{e}"))?;
        if labels {
            series
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour(i).stroke_width(2)));
        }
    }
    if labels && l.series.len() > 1 {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
    }
    Ok(())
}

/// A run: front (with families), embedding, metrics.
fn plot_run(run: &Path, out: &Path, labels: bool) -> Result<Vec<PathBuf>> {
    let csv = run.join("objectives.csv");
    let text = std::fs::read_to_string(&csv)
        .map_err(|e| usage(format!("{}: {e} (not a run directory of `pgmorl train`?)", csv.display())))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let m = header.iter().filter(|h| !h.starts_with("weight_")).count().saturating_sub(2);
    if m < 2 {
        return Err(usage(format!("{}: no objectives in its header", csv.display())));
    }
    let names: Vec<&str> = header[2..2 + m].to_vec();
    let mut archive: Vec<(u64, Vec<f64>)> = Vec::new();
    for (i, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let bad = || usage(format!("{} line {}: not policy,generation,objectives…", csv.display(), i + 2));
        let id: u64 = cells.first().and_then(|c| c.parse().ok()).ok_or_else(bad)?;
        let objectives: Option<Vec<f64>> =
            cells.get(2..2 + m).map(|c| c.iter().filter_map(|v| v.parse().ok()).collect());
        let objectives = objectives.filter(|o| o.len() == m).ok_or_else(bad)?;
        archive.push((id, objectives));
    }
    let analysis: Option<Analysis> = match std::fs::read_to_string(run.join("analysis.json")) {
        Ok(text) => Some(serde_json::from_str(&text).with_context(|| format!("{}/analysis.json", run.display()))?),
        Err(_) => None,
    };
    let family_of = |id: u64| -> usize {
        analysis.as_ref().and_then(|a| a.families.iter().position(|f| f.anchors.contains(&id))).unwrap_or(0)
    };
    let groups: Vec<String> = match &analysis {
        Some(a) => (0..a.families.len()).map(|f| format!("family {f}")).collect(),
        None => vec!["archive".into()],
    };
    let mut written = Vec::new();
    // The front: every pair of objectives (one picture for 2 objectives, three projections for 3).
    for a in 0..m {
        for b in a + 1..m {
            let objectives = |id: u64| archive.iter().find(|x| x.0 == id).map(|x| (x.1[a], x.1[b]));
            let curves = analysis
                .as_ref()
                .map(|an| {
                    an.families
                        .iter()
                        .enumerate()
                        .map(|(f, fam)| (f, fam.anchors.iter().filter_map(|&id| objectives(id)).collect()))
                        .collect()
                })
                .unwrap_or_default();
            let s = Scatter {
                title: format!("Pareto archive: {} vs {}", names[a], names[b]),
                x_label: names[a],
                y_label: names[b],
                points: archive.iter().map(|(id, o)| (o[a], o[b], family_of(*id))).collect(),
                curves: if m == 2 { curves } else { Vec::new() },
                groups: groups.clone(),
            };
            let stem = if m == 2 { "front".to_owned() } else { format!("front-{}-{}", names[a], names[b]) };
            written.extend(both(out, &stem, &|r| draw_scatter(r, &s, labels), &|r| draw_scatter(r, &s, labels))?);
        }
    }
    if let Some(an) = &analysis {
        let s = Scatter {
            title: "t-SNE embedding of the policies' parameters".into(),
            x_label: "t-SNE 1",
            y_label: "t-SNE 2",
            points: an.policies.iter().map(|p| (p.embedding[0], p.embedding[1], p.family)).collect(),
            curves: Vec::new(),
            groups: groups.clone(),
        };
        written.extend(both(out, "embedding", &|r| draw_scatter(r, &s, labels), &|r| draw_scatter(r, &s, labels))?);
    }
    // HV and SP against training env steps.
    let metrics =
        std::fs::read_to_string(run.join("metrics.csv")).with_context(|| format!("{}/metrics.csv", run.display()))?;
    let rows: Vec<Vec<f64>> = metrics
        .lines()
        .skip(1)
        .map(|l| l.split(',').filter_map(|v| v.parse().ok()).collect())
        .filter(|r: &Vec<f64>| r.len() >= 10)
        .collect();
    for (stem, col, what) in [("hypervolume", 8, "hypervolume"), ("sparsity", 9, "sparsity")] {
        let l = Lines {
            title: format!("{what} of the archive against training env steps"),
            x_label: "training env steps",
            y_label: what,
            series: vec![(what.into(), rows.iter().map(|r| (r[5], r[col])).collect())],
        };
        written.extend(both(out, stem, &|r| draw_lines(r, &l, labels), &|r| draw_lines(r, &l, labels))?);
    }
    Ok(written)
}

/// Per algorithm, per generation: (env steps, HV) of each seed.
type Algos = BTreeMap<String, BTreeMap<u64, Vec<(f64, f64)>>>;

/// An experiment's curves.csv (problem, algo, seed, generation, train_steps, hypervolume, sparsity):
/// per problem, the mean HV over seeds at each generation against the mean env steps, per algorithm.
fn plot_curves(curves: &Path, out: &Path, labels: bool) -> Result<Vec<PathBuf>> {
    let text = std::fs::read_to_string(curves).map_err(|e| usage(format!("--curves {}: {e}", curves.display())))?;
    let mut table: BTreeMap<String, Algos> = BTreeMap::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let c: Vec<&str> = line.split(',').collect();
        let bad = || {
            usage(format!(
                "--curves {} line {}: expected problem,algo,seed,generation,train_steps,hypervolume,sparsity",
                curves.display(),
                i + 1
            ))
        };
        if c.len() < 7 {
            return Err(bad());
        }
        let (g, steps, hv) = (c[3].parse::<u64>(), c[4].parse::<f64>(), c[5].parse::<f64>());
        let (Ok(g), Ok(steps), Ok(hv)) = (g, steps, hv) else { return Err(bad()) };
        table.entry(c[0].into()).or_default().entry(c[1].into()).or_default().entry(g).or_default().push((steps, hv));
    }
    let mut written = Vec::new();
    for (problem, algos) in &table {
        let series = algos
            .iter()
            .map(|(algo, gens)| {
                let points = gens
                    .values()
                    .map(|v| {
                        let n = v.len() as f64;
                        (v.iter().map(|p| p.0).sum::<f64>() / n, v.iter().map(|p| p.1).sum::<f64>() / n)
                    })
                    .collect();
                (algo.clone(), points)
            })
            .collect();
        let l = Lines {
            title: format!("{problem}: hypervolume against training env steps (mean over seeds)"),
            x_label: "training env steps",
            y_label: "hypervolume",
            series,
        };
        written.extend(both(out, &format!("hv-{problem}"), &|r| draw_lines(r, &l, labels), &|r| {
            draw_lines(r, &l, labels)
        })?);
    }
    Ok(written)
}

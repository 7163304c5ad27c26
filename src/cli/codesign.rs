//! `anguilla codesign [--parametrization control|high-level|multilevel] … --out DIR`: the eel
//! robot's control co-design (CLI.md). The baseline is the `control` optimum at the baseline
//! shape and the baseline speed 0.13 m/s; the chosen problem then runs at its speed (0.66 body
//! lengths per second by default), both by SQP on the swimming body's graph, each with a
//! history that `--resume` replays. Writes summary.json, history.jsonl (and
//! baseline_history.jsonl), report.md with our Table II beside the paper's,
//! cross_sections.svg, convergence.svg, and the optimized design's swim (swim.pvd + frames).

use super::run_dir::{CommonArgs, RunDir, log_line, provenance, run_in};
use super::swim_output::{SwimResult, evaluate_swim, write_swim_files};
use super::swim_settings::SwimSettingsArgs;
use super::{CliError, EXIT_NOT_CONVERGED, print_line};
use anguilla::models::eel::{
    BASELINE_SPEED_M_S, BODY_LENGTHS_PER_SECOND, CodesignGraph, ModuleDesign, Parametrization, SwimPoint, SwimSetup,
};
use anguilla::models::geometry::{Design, EelGeometry};
use anguilla::models::io::{LinePlot, Series};
use anguilla::solvers::{Control, History, Iteration, Observer, Problem, SqpOptions, Status, check_sizes, sqp};
use clap::{Args, Parser};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `anguilla codesign`.
#[derive(Debug, Args)]
pub struct CodesignArgs {
    /// The problem: control (f, p at the baseline shape), high-level (f, p, one width delta,
    /// height) or multilevel (f, p, four width deltas, height).
    #[arg(long, default_value = "multilevel")]
    pub parametrization: String,
    /// Swimming speed in m/s [default: 0.66 body lengths per second (0.2974 m/s); 0.13 m/s, the
    /// paper's baseline, for control].
    #[arg(long, allow_hyphen_values = true)]
    pub speed_m_s: Option<f64>,
    /// Start frequency (Hz), within [0.5, 1].
    #[arg(long, default_value_t = 0.7, allow_hyphen_values = true)]
    pub frequency_hz: f64,
    /// Start pressure (kPa), within [5, 37.5].
    #[arg(long, default_value_t = 25.0, allow_hyphen_values = true)]
    pub pressure_kpa: f64,
    /// The swimming body.
    #[command(flatten)]
    pub swim: SwimSettingsArgs,
    /// SQP iterations at most, per problem.
    #[arg(long, default_value_t = 40)]
    pub max_iterations: usize,
    /// Continue the runs recorded in DIR (baseline_history.jsonl, history.jsonl): recorded
    /// evaluations are replayed, not re-evaluated.
    #[arg(long)]
    pub resume: bool,
    /// Stop cleanly after N iterations of the problem being solved (exit 3; continue with
    /// --resume).
    #[arg(long, value_name = "N")]
    pub stop_after_iterations: Option<usize>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// `--threads`.
    #[command(flatten)]
    pub common: CommonArgs,
    /// Print the summary on stdout (off when `bench B6` runs the command).
    #[arg(skip = true)]
    pub print_summary: bool,
}

/// Runs the command.
///
/// # Errors
/// Exit 3 when a problem stopped without converging (the summary is written); exit 1 for bad
/// input or a failed model, leaving `--out` as it was plus `error.txt`.
pub fn run(args: CodesignArgs) -> Result<(), CliError> {
    match run_in(&args.out, |out| execute(&args, out))? {
        Status::Converged => Ok(()),
        status => Err(CliError {
            code: EXIT_NOT_CONVERGED,
            message: format!(
                "codesign stopped without converging: {status} (see {})",
                args.out.join("summary.json").display()
            ),
        }),
    }
}

/// One solved problem: where it ended and how.
struct Solved {
    parametrization: Parametrization,
    status: Status,
    point: SwimPoint,
    optimality: f64,
    feasibility: f64,
    n_fev: usize,
    n_gev: usize,
    /// (iteration, CoT) of every iteration.
    convergence: Vec<(usize, f64)>,
    result: SwimResult,
    /// Seconds: building the graph, the structure's load paths, the rest of the evaluations.
    timing: [f64; 3],
}

fn execute(args: &CodesignArgs, out: &mut RunDir) -> Result<Status, CliError> {
    args.common.threads()?;
    let started = Instant::now();
    let parametrization = Parametrization::parse(&args.parametrization).map_err(|e| CliError::error(e.to_string()))?;
    let setup = args.swim.setup()?;
    let geo = EelGeometry::baseline().map_err(|e| CliError::error(format!("codesign: {e}")))?;
    let body_length_m = geo.baseline.length_m;
    let design_speed = BODY_LENGTHS_PER_SECOND * body_length_m;
    let speed_m_s = args.speed_m_s.unwrap_or(match parametrization {
        Parametrization::Control => BASELINE_SPEED_M_S,
        _ => design_speed,
    });
    let baseline_design = ModuleDesign::baseline_design().map_err(|e| CliError::error(e.to_string()))?;
    let start = |speed_m_s: f64| SwimPoint {
        design: baseline_design,
        pressure_pa: args.pressure_kpa * 1e3,
        frequency_hz: args.frequency_hz,
        speed_m_s,
    };
    anguilla::models::eel::check_control(&start(speed_m_s)).map_err(|e| CliError::error(e.to_string()))?;
    if args.max_iterations == 0 {
        return Err(CliError::error("--max-iterations: must be at least 1"));
    }
    let settings = args.swim.to_json(&setup);
    let options = SqpOptions { max_iterations: args.max_iterations, ..SqpOptions::default() };
    let baseline_start = start(BASELINE_SPEED_M_S);
    // The control problem at the baseline speed is the baseline itself: one run, history.jsonl.
    let baseline_only = parametrization == Parametrization::Control && speed_m_s == BASELINE_SPEED_M_S;
    let baseline_history = if baseline_only { "history.jsonl" } else { "baseline_history.jsonl" };
    let baseline = solve(
        &setup,
        &baseline_start,
        Parametrization::Control,
        &options,
        args,
        &out.path().join(baseline_history),
        args.stop_after_iterations,
    )?;
    let main = if baseline_only {
        None
    } else if baseline.status == Status::IterationLimit {
        // Stopped by --stop-after-iterations or --max-iterations: --resume goes on from here.
        return finish(args, out, &setup, &settings, parametrization, &baseline, None, started);
    } else {
        // The baseline's control at the baseline shape, at this problem's speed.
        let main_start = SwimPoint { speed_m_s, design: baseline_design, ..baseline.point };
        Some(solve(
            &setup,
            &main_start,
            parametrization,
            &options,
            args,
            &out.path().join("history.jsonl"),
            args.stop_after_iterations,
        )?)
    };
    finish(args, out, &setup, &settings, parametrization, &baseline, main.as_ref(), started)
}

/// Prints progress on stderr, records the history and stops after `--stop-after-iterations`.
struct CodesignObserver {
    label: &'static str,
    history: History,
    stop_after: Option<usize>,
    convergence: Vec<(usize, f64)>,
    last: Instant,
}

impl Observer for CodesignObserver {
    fn iteration(&mut self, problem: &Problem, it: &Iteration) -> Control {
        self.convergence.push((it.iteration, it.f));
        let net_force = it.constraints.first().copied().unwrap_or(f64::NAN);
        log_line(&format!(
            "codesign {}: iteration {:>3}  CoT {:.6} J/m  net force {:+.3e} N  optimality {:.2e}  feasibility {:.2e}  evaluations {}/{}  {:.1} s{}",
            self.label,
            it.iteration,
            it.f,
            net_force,
            it.optimality,
            it.feasibility,
            it.n_fev,
            it.n_gev,
            self.last.elapsed().as_secs_f64(),
            if it.replayed { " (replayed)" } else { "" }
        ));
        self.last = Instant::now();
        if self.history.iteration(problem, it) == Control::Stop {
            return Control::Stop;
        }
        match self.stop_after {
            Some(n) if it.iteration >= n => Control::Stop,
            _ => Control::Continue,
        }
    }
}

/// Solves one problem from `start`, with its history at `history_path`.
fn solve(
    setup: &SwimSetup,
    start: &SwimPoint,
    parametrization: Parametrization,
    options: &SqpOptions,
    args: &CodesignArgs,
    history_path: &Path,
    stop_after: Option<usize>,
) -> Result<Solved, CliError> {
    let label = parametrization.name();
    log_line(&format!(
        "codesign {label}: building the swimming body (module level {}, {} element, {} steps per cycle) at {} m/s",
        setup.level, setup.element, setup.dynamic.steps_per_cycle, start.speed_m_s
    ));
    let built = Instant::now();
    let cg =
        CodesignGraph::new(setup, start, parametrization).map_err(|e| CliError::error(format!("codesign: {e}")))?;
    check_start_carries(&cg, start)?;
    let (mut problem, clock) = cg.problem().map_err(|e| CliError::error(format!("codesign {label}: {e}")))?;
    let t_build_s = built.elapsed().as_secs_f64();
    let sqp_started = Instant::now();
    let (n, m) = (problem.n(), problem.m());
    let provenance = provenance(0);
    let (history, records) = if args.resume {
        History::resume_with(history_path, provenance, &|r| check_sizes(r, n, m, n))
    } else {
        History::create(history_path, provenance).map(|h| (h, Vec::new()))
    }
    .map_err(|e| CliError::error(e.to_string()))?;
    problem.set_replay(records);
    let mut observer = CodesignObserver { label, history, stop_after, convergence: Vec::new(), last: Instant::now() };
    let report = sqp(&mut problem, options, &mut observer);
    let t_sqp_s = sqp_started.elapsed().as_secs_f64();
    observer.history.finish().map_err(|e| CliError::error(e.to_string()))?;
    if problem.replay_diverged() {
        log_line(&format!("warning: codesign {label}: the run left the recorded history; it continued from there"));
    }
    let point = point_at(&cg, start, &report.x);
    let result = evaluate_swim(setup, &point).map_err(|e| CliError::error(format!("codesign {label}: {e}")))?;
    log_line(&format!(
        "codesign {label}: {} after {} iterations: CoT {:.6} J/m, f {:.4} Hz, p {:.3} kPa, net force {:+.3e} N",
        report.status,
        report.iterations,
        result.cost_of_transport_j_per_m,
        point.frequency_hz,
        point.pressure_pa / 1e3,
        result.net_force_mean_n
    ));
    Ok(Solved {
        parametrization,
        status: report.status,
        point,
        optimality: report.optimality,
        feasibility: report.feasibility,
        n_fev: report.n_fev,
        n_gev: report.n_gev,
        convergence: observer.convergence,
        result,
        timing: [t_build_s, clock.seconds(), t_sqp_s - clock.seconds()],
    })
}

/// The structure must carry the start pressure: a start it cannot carry is the user's to
/// change, not the optimizer's to back off from.
fn check_start_carries(cg: &CodesignGraph, start: &SwimPoint) -> Result<(), CliError> {
    cg.swim.structure_solution().map_err(|e| {
        CliError::error(format!(
            "--pressure-kpa: the module cannot carry {} kPa at the start design: {e}",
            start.pressure_pa / 1e3
        ))
    })?;
    Ok(())
}

/// The swim point of a solution vector `x` (model units, in the order the variables were marked).
fn point_at(cg: &CodesignGraph, start: &SwimPoint, x: &[f64]) -> SwimPoint {
    let mut point = SwimPoint { frequency_hz: x[0], pressure_pa: x[1], ..*start };
    match cg.parametrization {
        Parametrization::Control => {}
        Parametrization::HighLevel => {
            point.design = Design { width_deltas_m: [x[2]; 4], height_m: x[3] };
        }
        Parametrization::Multilevel => {
            point.design = Design { width_deltas_m: [x[2], x[3], x[4], x[5]], height_m: x[6] };
        }
    }
    point
}

fn point_json(point: &SwimPoint, result: &SwimResult) -> Value {
    json!({
        "cost_of_transport_j_per_m": result.cost_of_transport_j_per_m,
        "speed_m_s": point.speed_m_s,
        "frequency_hz": point.frequency_hz,
        "pressure_kpa": point.pressure_pa / 1e3,
        "height_m": point.design.height_m,
        "width_deltas_m": point.design.width_deltas_m,
        "net_force_mean_n": result.net_force_mean_n,
        "thrust_pressure_mean_n": result.thrust_pressure_mean_n,
        "drag_friction_mean_n": result.drag_friction_mean_n,
        "work_j": result.work_j,
    })
}

#[allow(clippy::too_many_arguments)]
fn finish(
    args: &CodesignArgs,
    out: &mut RunDir,
    setup: &SwimSetup,
    settings: &Value,
    parametrization: Parametrization,
    baseline: &Solved,
    main: Option<&Solved>,
    started: Instant,
) -> Result<Status, CliError> {
    let final_problem = main.unwrap_or(baseline);
    let status = final_problem.status;
    let base_cot = baseline.result.cost_of_transport_j_per_m;
    // A reduction compares two trimmed designs; without both it is not reported.
    let trimmed = |s: &Solved| s.status == Status::Converged;
    let reduction = (trimmed(baseline) && trimmed(final_problem))
        .then(|| 1.0 - final_problem.result.cost_of_transport_j_per_m / base_cot);
    let mut optimized = point_json(&final_problem.point, &final_problem.result);
    optimized["optimality"] = json!(final_problem.optimality);
    optimized["feasibility"] = json!(final_problem.feasibility);
    let mut base = point_json(&baseline.point, &baseline.result);
    base["status"] = json!(baseline.status.to_string());
    let n_fev = baseline.n_fev + main.map_or(0, |m| m.n_fev);
    let n_gev = baseline.n_gev + main.map_or(0, |m| m.n_gev);
    let wall_s = started.elapsed().as_secs_f64();
    let summary = json!({
        "parametrization": parametrization.name(),
        "status": status.to_string(),
        "baseline": base,
        "optimized": optimized,
        "reduction": reduction,
        "n_model_evaluations": n_fev,
        "n_gradient_evaluations": n_gev,
        "wall_s": wall_s,
        "timing": timing_json(baseline, main),
        "settings": settings,
        "provenance": provenance(0),
    });
    let text = serde_json::to_string_pretty(&summary).map_err(|e| CliError::error(format!("summary.json: {e}")))?;
    out.write("summary.json", format!("{text}\n"))?;
    // No zero net force inside the bounds: show where the net force is over f and p.
    // No zero net force found: show where the net force is over f and p — unless the run was
    // only paused by --stop-after-iterations.
    let untrimmed = final_problem.result.net_force_mean_n.abs() > TRIM_TOLERANCE_N;
    let paused = args.stop_after_iterations.is_some() && status == Status::IterationLimit;
    let map = if untrimmed && !paused { Some(net_force_map(setup, &final_problem.point)?) } else { None };
    let mut report = report_md(parametrization, baseline, main, settings, reduction, wall_s);
    if let Some((csv, plot, rows)) = &map {
        out.write("net_force_map.csv", csv)?;
        out.write("net_force_map.svg", plot.to_svg())?;
        report.push_str(&map_section(&final_problem.point, rows, setup));
    }
    out.write("report.md", report)?;
    out.write("cross_sections.svg", cross_sections(baseline, main)?.to_svg())?;
    out.write("convergence.svg", convergence_plot(baseline, main).to_svg())?;
    write_swim_files(out, &final_problem.point, &final_problem.result)?;
    out.commit()?;
    if args.print_summary {
        print_line(&summary.to_string())?;
    }
    Ok(status)
}

/// The paper's Table II (reference study §1): CoT, speed, f, p, Δwidth 1..4 (%), height (cm).
const PAPER_TABLE: [(&str, [&str; 4]); 7] = [
    ("Energy-cost surrogate (J/m)", ["2.408", "0.914", "0.649", "1.316"]),
    ("Swim speed (m/s)", ["0.13", "0.297", "0.297", "0.297"]),
    ("Actuation frequency (Hz)", ["0.679", "0.708", "0.716", "0.730"]),
    ("Max pump pressure (kPa)", ["28.3", "26.7", "24.7", "36.6"]),
    ("Δwidth 1 / 2 / 3 / 4 (%)", ["0", "−31.9 (one DV)", "+28.7 / −33.3 / −39.8 / −40", "+19.7 / −33.4 / −39.4 / −40"]),
    ("Height (cm)", ["6.67", "8.33", "7.93", "5.59"]),
    ("Reduction", ["—", "−55 %", "−73 %", "−45 %"]),
];

/// Baseline width of the mid-section (m) the paper's Δwidth percentages refer to: Δ% = 2δ/w₀.
fn width_percent(delta_m: f64) -> f64 {
    let w0 = EelGeometry::baseline().map(|g| g.baseline.width_m).unwrap_or(f64::NAN);
    100.0 * 2.0 * delta_m / w0
}

fn column(s: &Solved, reduction: Option<f64>) -> [String; 7] {
    let p = &s.point;
    let d = p.design.width_deltas_m;
    let widths = if s.parametrization == Parametrization::Control {
        "0".to_string()
    } else {
        d.iter().map(|&v| format!("{:+.1}", width_percent(v))).collect::<Vec<_>>().join(" / ")
    };
    [
        format!("{:.3}", s.result.cost_of_transport_j_per_m),
        format!("{:.4}", p.speed_m_s),
        format!("{:.3}", p.frequency_hz),
        format!("{:.1}", p.pressure_pa / 1e3),
        widths,
        format!("{:.2}", 100.0 * p.design.height_m),
        reduction.map_or("—".to_string(), |r| format!("{:+.0} %", -100.0 * r)),
    ]
}

fn report_md(
    parametrization: Parametrization,
    baseline: &Solved,
    main: Option<&Solved>,
    settings: &Value,
    reduction: Option<f64>,
    wall_s: f64,
) -> String {
    let paper_col = match parametrization {
        Parametrization::Control => 0,
        Parametrization::HighLevel => 1,
        Parametrization::Multilevel => 2,
    };
    let ours_base = column(baseline, None);
    let ours_main = main.map(|m| column(m, reduction));
    let mut md = format!("# Co-design: {}\n\n", parametrization.name());
    md.push_str(&format!(
        "Status: baseline (control at 0.13 m/s) {}; {} {}. Wall time {:.1} s.\n\n",
        baseline.status,
        parametrization.name(),
        main.map_or_else(|| baseline.status.to_string(), |m| m.status.to_string()),
        wall_s
    ));
    md.push_str("## Table II, ours beside the paper's\n\n");
    let main_header = if main.is_some() { format!(" Ours: {} |", parametrization.name()) } else { String::new() };
    let paper_main = if paper_col > 0 { format!(" Paper: {} |", parametrization.name()) } else { String::new() };
    md.push_str(&format!("| | Ours: baseline |{main_header} Paper: baseline |{paper_main}\n"));
    md.push_str(&format!(
        "|---|---|{}---|{}\n",
        if main.is_some() { "---|" } else { "" },
        if paper_col > 0 { "---|" } else { "" }
    ));
    for (row, (name, paper)) in PAPER_TABLE.iter().enumerate() {
        let mut line = format!("| {name} | {} |", ours_base[row]);
        if let Some(m) = &ours_main {
            line.push_str(&format!(" {} |", m[row]));
        }
        line.push_str(&format!(" {} |", paper[0]));
        if paper_col > 0 {
            line.push_str(&format!(" {} |", paper[paper_col]));
        }
        md.push_str(&line);
        md.push('\n');
    }
    md.push_str("\nΔwidth is 2δ/w₀ with w₀ the baseline mid-section width; the paper's updated-materials column is ");
    md.push_str(&format!(
        "{} (run with `--param E=250000,nu=0.42 --stiff-param E=8e8,nu=0.12`).\n\n",
        PAPER_TABLE[0].1[3]
    ));
    md.push_str("## Forces and work at the solutions\n\n| | work W (J) | pressure thrust (N) | friction drag (N) | net force (N) | optimality | feasibility | evaluations (f/∇) |\n|---|---|---|---|---|---|---|---|\n");
    for s in std::iter::once(baseline).chain(main) {
        md.push_str(&format!(
            "| {} | {:.5} | {:+.4e} | {:.4e} | {:+.3e} | {:.2e} | {:.2e} | {}/{} |\n",
            s.parametrization.name(),
            s.result.work_j,
            s.result.thrust_pressure_mean_n,
            s.result.drag_friction_mean_n,
            s.result.net_force_mean_n,
            s.optimality,
            s.feasibility,
            s.n_fev,
            s.n_gev
        ));
    }
    md.push_str("\nThe pressure thrust and friction drag are the fluid model's raw forces; the net force is ");
    md.push_str("`inviscid_scale`·pressure + `friction_scale`·friction (the paper's 1.8 and 24 by default).\n\n");
    md.push_str(&format!(
        "## Settings\n\n```json\n{}\n```\n",
        serde_json::to_string_pretty(settings).unwrap_or_default()
    ));
    md
}

fn cross_sections(baseline: &Solved, main: Option<&Solved>) -> Result<LinePlot, CliError> {
    let s = main.unwrap_or(baseline);
    let d = &s.point.design;
    let run = anguilla::models::geometry::run_geometry(Some(d.height_m), d.width_deltas_m, 0, f64::INFINITY)
        .map_err(|e| CliError::error(format!("cross_sections.svg: {e}")))?;
    let mut plot = run.cross_sections;
    plot.title = format!("{} (module mid-plane)", plot.title);
    if let Some(series) = plot.series.get_mut(1) {
        series.name = format!("optimized ({})", s.parametrization.name());
    }
    Ok(plot)
}

fn convergence_plot(baseline: &Solved, main: Option<&Solved>) -> LinePlot {
    let series = std::iter::once(baseline)
        .chain(main)
        .zip(["gray", "#d62728"])
        .map(|(s, color)| Series {
            name: format!("{} ({})", s.parametrization.name(), s.status),
            points: s.convergence.iter().map(|&(k, f)| [k as f64, f]).collect(),
            color: color.into(),
            width: 2.0,
            dashed: false,
            closed: false,
        })
        .collect();
    LinePlot {
        title: "SQP convergence of the energy cost".into(),
        x_label: "iteration".into(),
        y_label: "CoT (J/m)".into(),
        series,
        equal_aspect: false,
    }
}

/// The net force (N) below which a design counts as trimmed (the issue's |mean net force| ≤ 1e-6 N).
const TRIM_TOLERANCE_N: f64 = 1e-6;

/// Frequencies and pressures of the net-force map written when no design trims.
const MAP_FREQUENCIES_HZ: [f64; 3] = [0.5, 0.75, 1.0];
const MAP_PRESSURES_KPA: [f64; 4] = [5.0, 15.0, 25.0, 35.0];

/// The cycle-mean net force over a grid of frequencies and pressures at `point`'s shape and
/// speed: `net_force_map.csv` (frequency_hz,pressure_kpa,net_force_mean_n,
/// thrust_pressure_mean_n,drag_friction_mean_n; empty force cells where the module cannot
/// carry the pressure) and its plot.
/// One point of the net-force map: f (Hz), p (kPa), net, pressure thrust and friction drag (N).
type MapRow = (f64, f64, f64, f64, f64);

fn net_force_map(setup: &SwimSetup, point: &SwimPoint) -> Result<(String, LinePlot, Vec<MapRow>), CliError> {
    let mut rows = Vec::new();
    let mut csv =
        String::from("frequency_hz,pressure_kpa,net_force_mean_n,thrust_pressure_mean_n,drag_friction_mean_n\n");
    let mut series = Vec::new();
    for (k, &f) in MAP_FREQUENCIES_HZ.iter().enumerate() {
        let mut points = Vec::new();
        for &p in &MAP_PRESSURES_KPA {
            log_line(&format!("codesign: net-force map at {f} Hz, {p} kPa"));
            let at = SwimPoint { frequency_hz: f, pressure_pa: p * 1e3, ..*point };
            match evaluate_swim(setup, &at) {
                Ok(r) => {
                    csv.push_str(&format!(
                        "{f},{p},{},{},{}\n",
                        r.net_force_mean_n, r.thrust_pressure_mean_n, r.drag_friction_mean_n
                    ));
                    points.push([p, 1e3 * r.net_force_mean_n]);
                    rows.push((f, p, r.net_force_mean_n, r.thrust_pressure_mean_n, r.drag_friction_mean_n));
                }
                Err(_) => csv.push_str(&format!("{f},{p},,,\n")),
            }
        }
        series.push(Series {
            name: format!("{f} Hz"),
            points,
            color: ["#1f77b4", "#2ca02c", "#d62728"][k].into(),
            width: 2.0,
            dashed: false,
            closed: false,
        });
    }
    let plot = LinePlot {
        title: format!("Cycle-mean net force at {:.4} m/s (zero is trim)", point.speed_m_s),
        x_label: "peak pressure (kPa)".into(),
        y_label: "net force along +x (mN)".into(),
        series,
        equal_aspect: false,
    };
    Ok((csv, plot, rows))
}

/// Why no design trims, from the map's numbers.
fn map_section(point: &SwimPoint, rows: &[MapRow], setup: &SwimSetup) -> String {
    let (a, b) = (setup.fluid.inviscid_scale, setup.fluid.friction_scale);
    let best = rows.iter().copied().fold(None, |acc: Option<MapRow>, r| match acc {
        Some(x) if x.2 >= r.2 => Some(x),
        _ => Some(r),
    });
    let mut md = format!(
        "\n## No zero net force found\n\nSQP ended without a trimmed design. The map of the cycle-mean net force over f and p at the final shape and {:.4} m/s (`net_force_map.csv`, `net_force_map.svg`):\n\n| f (Hz) | p (kPa) | net (N) | pressure thrust (N) | friction drag (N) |\n|---|---|---|---|---|\n",
        point.speed_m_s
    );
    for r in rows {
        md.push_str(&format!("| {} | {} | {:+.4e} | {:+.4e} | {:.4e} |\n", r.0, r.1, r.2, r.3, r.4));
    }
    if let Some(r) = best {
        md.push_str(&format!(
            "\nThe largest net force on the map is {:+.4e} N (at {} Hz, {} kPa): {a} × the pressure thrust {:+.4e} N against {b} × the friction drag {:.4e} N = {:.4e} N. The pressure thrust would have to reach {:.4e} N for trim. {} so the zero-net-force constraint has no solution here and the run says so instead of forcing it.\n",
            r.2,
            r.0,
            r.1,
            r.3,
            r.4,
            b * r.4,
            b * r.4 / a,
            if b > 1.0 {
                "The friction multiplier (fitted by the paper to its robot's towed drag) makes the drag larger than any thrust the module's strokes produce inside the bounds,"
            } else {
                "The module's strokes inside the bounds produce no pressure thrust as large as the drag,"
            }
        ));
    }
    md
}

/// `anguilla bench B6`: `codesign --parametrization multilevel` at default settings from a
/// cold start (baseline included) in a scratch directory, reported as BENCHMARKS.md fixes it.
///
/// # Errors
/// A failed run.
pub fn bench_b6() -> Result<Value, CliError> {
    let out = std::env::temp_dir().join(format!("anguilla-b6-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let cli = super::Cli::try_parse_from(["anguilla", "codesign", "--out", &out.display().to_string()])
        .map_err(|e| CliError::error(format!("B6: {e}")))?;
    let super::Command::Codesign(mut args) = cli.command else {
        return Err(CliError::error("B6: not a codesign command line"));
    };
    args.print_summary = false;
    let started = Instant::now();
    let status = run_in(&args.out, |dir| execute(&args, dir)).map(|_| ());
    let wall_s = started.elapsed().as_secs_f64();
    let summary = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        .ok_or_else(|| CliError::error(format!("B6: the run wrote no summary ({status:?})")))?;
    let _ = std::fs::remove_dir_all(&out);
    Ok(json!({
        "bench": "B6",
        "parametrization": "multilevel",
        "status": summary["status"],
        "wall_s": wall_s,
        "n_model_evaluations": summary["n_model_evaluations"],
        "n_gradient_evaluations": summary["n_gradient_evaluations"],
        "reduction": summary["reduction"],
        "t_structure_s": summary["timing"]["t_structure_s"],
        "t_fluid_s": summary["timing"]["t_chain_s"],
        "t_geometry_s": summary["timing"]["t_build_s"],
        "timing": summary["timing"],
    }))
}

/// Where the time went, summed over the problems solved.
fn timing_json(baseline: &Solved, main: Option<&Solved>) -> Value {
    let mut t = [0.0; 3];
    for s in std::iter::once(baseline).chain(main) {
        for (a, b) in t.iter_mut().zip(s.timing) {
            *a += b;
        }
    }
    json!({"t_build_s": t[0], "t_structure_s": t[1], "t_chain_s": t[2]})
}

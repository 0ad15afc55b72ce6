//! The paper's experiment (Fig. 6) on any product: for every system x scenario x planner,
//! solve, simulate, and tabulate the disassembly-time distribution; and the system
//! assignment the paper closes with. Input: compiled graphs; output: rows, CSV, markdown,
//! SVG box plots.

use dsm_geometry::plot::PlotError;
use dsm_runtime::model::graph::{GiveUp, Graph};
use dsm_runtime::planner::{self, Planner};
use dsm_runtime::policy::PolicyFile;
use dsm_runtime::simulate;
use dsm_runtime::solve::qlearning;
use plotters::prelude::*;

#[derive(Clone, Debug)]
pub struct Config {
    /// Scenario names; empty: every scenario of the product.
    pub scenarios: Vec<String>,
    pub planners: Vec<String>,
    pub episodes: usize,
    pub seed: u64,
    /// Q-learning's training episodes (the paper's 5,000 by default).
    pub q_episodes: usize,
    /// When the plans may give up: `unreachable` reproduces the paper (its planners give up
    /// only when nothing can reach the goal). Under another mode, every cell where giving
    /// up economically changes the policy's worth is reported a second time, as
    /// `PLANNER (economic)`.
    pub give_up: GiveUp,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            scenarios: vec![],
            planners: vec!["deterministic".into(), "qlearning".into(), "exact".into()],
            episodes: 1000,
            seed: 1,
            q_episodes: 5000,
            give_up: GiveUp::Unreachable,
        }
    }
}

/// One cell of the experiment: a planner's policy on one system and scenario, simulated.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub product: String,
    pub system: String,
    pub scenario: String,
    pub planner: String,
    pub mean_time: f64,
    pub std_time: f64,
    pub p50: f64,
    pub p90: f64,
    pub success_rate: f64,
    pub destroyed_value: f64,
    pub solve_ms: f64,
    /// The planner's own evaluation (exact for all but pbvi).
    pub expected_time: f64,
    pub success_probability: f64,
    pub total_reward: f64,
    pub first_action: String,
    /// Every simulated episode's time, for the plots.
    pub times: Vec<f64>,
}

/// Why a cell is missing: the planner refused the model.
#[derive(Clone, Debug, PartialEq)]
pub struct Skipped {
    pub system: String,
    pub scenario: String,
    pub planner: String,
    pub reason: String,
}

pub fn planner_by_name(name: &str, cfg: &Config) -> Option<Box<dyn Planner>> {
    let q = qlearning::Config {
        episodes: cfg.q_episodes,
        seed: cfg.seed,
        ..Default::default()
    };
    planner::by_name(name, q, dsm_runtime::solve::DISCOUNT)
}

/// Runs the grid on the graphs (one per system).
pub fn run(graphs: &[Graph], cfg: &Config) -> (Vec<Row>, Vec<Skipped>) {
    let (mut rows, mut skipped) = (vec![], vec![]);
    for g in graphs {
        let scenarios: Vec<String> = if cfg.scenarios.is_empty() {
            g.scenarios.iter().map(|s| s.name.clone()).collect()
        } else {
            cfg.scenarios.clone()
        };
        for sc in &scenarios {
            for name in &cfg.planners {
                let skip = |reason: String| Skipped {
                    system: g.system.clone(),
                    scenario: sc.clone(),
                    planner: name.clone(),
                    reason,
                };
                let Some(p) = planner_by_name(name, cfg) else {
                    skipped.push(skip(format!("no planner `{name}`")));
                    continue;
                };
                let mut graph = g.clone();
                graph.give_up = cfg.give_up;
                let file = match planner::solve(p.as_ref(), &graph, Some(sc)) {
                    Ok(file) => file,
                    Err(e) => {
                        skipped.push(skip(e.to_string()));
                        continue;
                    }
                };
                rows.push(row(&file, cfg));
                if cfg.give_up != GiveUp::Economic {
                    graph.give_up = GiveUp::Economic;
                    if let Ok(other) = planner::solve(p.as_ref(), &graph, Some(sc)) {
                        let (a, b) = (&file.evaluation, &other.evaluation);
                        if (a.total_reward - b.total_reward).abs() > 1e-6
                            || (a.expected_time - b.expected_time).abs() > 1e-6
                        {
                            let mut r = row(&other, cfg);
                            r.planner = format!("{name} (economic)");
                            rows.push(r);
                        }
                    }
                }
            }
        }
    }
    (rows, skipped)
}

fn row(file: &PolicyFile, cfg: &Config) -> Row {
    let exec = file.executor();
    let sim = simulate::Config {
        episodes: cfg.episodes,
        seed: cfg.seed,
        truth: None,
    };
    let eps = simulate::episodes(&exec, &sim, 0..cfg.episodes);
    let s = simulate::summarize(&file.graph, &eps);
    let first = s
        .first_actions
        .iter()
        .max_by_key(|(_, n)| **n)
        .map_or(String::new(), |(a, _)| a.clone());
    Row {
        product: file.graph.product.clone(),
        system: file.graph.system.clone(),
        scenario: file.scenario.clone().unwrap_or_default(),
        planner: file.planner.clone(),
        mean_time: s.mean_time,
        std_time: s.std_time,
        p50: s.p50,
        p90: s.p90,
        success_rate: s.success_rate,
        destroyed_value: s.destroyed_value,
        solve_ms: file.solve_ms,
        expected_time: file.evaluation.expected_time,
        success_probability: file.evaluation.success_probability,
        total_reward: file.evaluation.total_reward,
        first_action: first,
        times: eps.iter().map(|e| e.time_s).collect(),
    }
}

/// `results.csv`: the documented columns, one row per cell.
pub fn csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "system,scenario,planner,mean_time,std_time,p50,p90,success_rate,destroyed_value,solve_ms\n",
    );
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{:.3},{:.3},{:.3},{:.3},{:.4},{:.3},{:.3}\n",
            r.system,
            r.scenario,
            r.planner,
            r.mean_time,
            r.std_time,
            r.p50,
            r.p90,
            r.success_rate,
            r.destroyed_value,
            r.solve_ms
        ));
    }
    s
}

/// The table as markdown (simulated figures, and the planner's exact expectation).
pub fn markdown(rows: &[Row], skipped: &[Skipped]) -> String {
    let mut s = String::from(
        "| system | scenario | planner | mean time (s) | std (s) | p50 | p90 | success | destroyed value (s) | exact E[time] | first action |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} % | {:.1} | {:.1} | {} |\n",
            r.system,
            r.scenario,
            r.planner,
            r.mean_time,
            r.std_time,
            r.p50,
            r.p90,
            100.0 * r.success_rate,
            r.destroyed_value,
            r.expected_time,
            r.first_action
        ));
    }
    for k in skipped {
        s.push_str(&format!(
            "| {} | {} | {} | - | - | - | - | - | - | - | refused: {} |\n",
            k.system, k.scenario, k.planner, k.reason
        ));
    }
    s
}

const COLOURS: [RGBColor; 5] = [
    RGBColor(198, 40, 40),
    RGBColor(21, 101, 192),
    RGBColor(46, 125, 50),
    RGBColor(239, 108, 0),
    RGBColor(106, 27, 154),
];

/// Box plots of time per scenario, planners side by side (the paper's Fig. 6), one system.
pub fn plot(rows: &[Row], system: &str) -> Result<String, PlotError> {
    let rows: Vec<&Row> = rows.iter().filter(|r| r.system == system).collect();
    let mut scenarios: Vec<&str> = vec![];
    let mut planners: Vec<&str> = vec![];
    for r in &rows {
        if !scenarios.contains(&r.scenario.as_str()) {
            scenarios.push(&r.scenario);
        }
        if !planners.contains(&r.planner.as_str()) {
            planners.push(&r.planner);
        }
    }
    let product = rows.first().map_or("", |r| r.product.as_str());
    let top = rows
        .iter()
        .flat_map(|r| r.times.iter().copied())
        .fold(1.0f64, f64::max)
        * 1.08;
    // Scenario i is centred on x = i; its planners sit side by side around it.
    let step = 0.8 / planners.len().max(1) as f64;
    let width = scenarios.len() as f64 - 0.5;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (960, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(PlotError::draw)?;
        let labels = scenarios.clone();
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{product} on system {system}: disassembly time by scenario (boxes: quartiles and median; whiskers: fastest to slowest run)"
                ),
                ("sans-serif", 18),
            )
            .margin(14)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(-0.5..width, 0.0f32..top as f32)
            .map_err(PlotError::draw)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(scenarios.len())
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 {
                    labels
                        .get(i as usize)
                        .map_or(String::new(), |s| format!("scenario {s}"))
                } else {
                    String::new()
                }
            })
            .y_desc("time (s)")
            .draw()
            .map_err(PlotError::draw)?;
        for (pi, p) in planners.iter().enumerate() {
            let colour = COLOURS[pi % COLOURS.len()];
            // Whiskers at the data's extremes (plotters' own reach 1.5 IQR past the box,
            // below the fastest run when the times cluster); the caption says so.
            let half = step * 0.3;
            let drawn: Vec<(f64, [f64; 5])> = rows
                .iter()
                .filter(|r| r.planner == *p && !r.times.is_empty())
                .filter_map(|r| {
                    let si = scenarios.iter().position(|s| *s == r.scenario)?;
                    let x = si as f64 + (pi as f64 - (planners.len() - 1) as f64 / 2.0) * step;
                    Some((x, five_numbers(&r.times)))
                })
                .collect();
            let f = |v: f64| v as f32;
            chart
                .draw_series(drawn.iter().map(|(x, v)| {
                    Rectangle::new([(x - half, f(v[1])), (x + half, f(v[3]))], colour)
                }))
                .map_err(PlotError::draw)?
                .label(p.to_string())
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled())
                });
            let lines = drawn.iter().flat_map(|(x, v)| {
                let (x, cap) = (*x, half * 0.6);
                [
                    vec![(x - half, f(v[2])), (x + half, f(v[2]))],
                    vec![(x, f(v[3])), (x, f(v[4]))],
                    vec![(x, f(v[1])), (x, f(v[0]))],
                    vec![(x - cap, f(v[4])), (x + cap, f(v[4]))],
                    vec![(x - cap, f(v[0])), (x + cap, f(v[0]))],
                ]
            });
            chart
                .draw_series(lines.map(|pts| PathElement::new(pts, colour)))
                .map_err(PlotError::draw)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(PlotError::draw)?;
        root.present().map_err(PlotError::draw)?;
    }
    Ok(out)
}

/// Fastest, first quartile, median, third quartile, slowest (quartiles by linear
/// interpolation between order statistics): what a box plot draws.
pub fn five_numbers(times: &[f64]) -> [f64; 5] {
    let mut t = times.to_vec();
    t.sort_by(f64::total_cmp);
    let at = |q: f64| {
        if t.is_empty() {
            return 0.0;
        }
        let pos = q * (t.len() - 1) as f64;
        let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
        t[lo] + (t[hi] - t[lo]) * (pos - lo as f64)
    };
    [at(0.0), at(0.25), at(0.5), at(0.75), at(1.0)]
}

/// One product's figures on one system, for the assignment.
#[derive(Clone, Debug, PartialEq)]
pub struct Capability {
    pub product: String,
    pub system: String,
    pub expected_time: f64,
    pub success_probability: f64,
}

/// The chosen system per product and the facility's expected throughput.
#[derive(Clone, Debug, PartialEq)]
pub struct Assignment {
    /// (product, system, reason).
    pub choice: Vec<(String, String, String)>,
    /// Successfully disassembled products per hour, with every system working in parallel.
    pub throughput_per_hour: f64,
    /// The busiest system's share of the cycle: what limits the facility.
    pub bottleneck: String,
}

/// Assigns each product (with its share of the arrivals) to one system so that successful
/// disassemblies per hour are highest; each system works its queue in parallel with the
/// others, so the busiest one sets the pace. Exhaustive over assignments (few products).
pub fn assign(caps: &[Capability], mix: &[(String, f64)]) -> Option<Assignment> {
    let products: Vec<&str> = mix.iter().map(|(p, _)| p.as_str()).collect();
    let mut systems: Vec<&str> = caps.iter().map(|c| c.system.as_str()).collect();
    systems.sort_unstable();
    systems.dedup();
    let options: Vec<Vec<&Capability>> = products
        .iter()
        .map(|p| caps.iter().filter(|c| c.product == *p).collect())
        .collect();
    if options.iter().any(Vec::is_empty) {
        return None;
    }
    let total_weight: f64 = mix.iter().map(|m| m.1).sum();
    let mut best: Option<(f64, f64, Vec<usize>, String)> = None;
    let count: usize = options.iter().map(Vec::len).product();
    for code in 0..count {
        let mut pick = vec![];
        let mut c = code;
        for o in &options {
            pick.push(c % o.len());
            c /= o.len();
        }
        // Seconds of work per arriving product, per system.
        let mut load = vec![0.0; systems.len()];
        let mut good = 0.0;
        for (i, &k) in pick.iter().enumerate() {
            let cap = options[i][k];
            let w = mix[i].1 / total_weight;
            let s = systems.iter().position(|x| *x == cap.system).unwrap_or(0);
            load[s] += w * cap.expected_time;
            good += w * cap.success_probability;
        }
        let (bi, busiest) = load
            .iter()
            .enumerate()
            .fold((0, 0.0f64), |b, (i, &l)| if l > b.1 { (i, l) } else { b });
        let per_hour = if busiest > 0.0 {
            3600.0 / busiest * good
        } else {
            0.0
        };
        let time: f64 = load.iter().sum();
        let better = best.as_ref().is_none_or(|b| {
            per_hour > b.0 + 1e-9 || ((per_hour - b.0).abs() <= 1e-9 && time < b.1 - 1e-9)
        });
        if better {
            best = Some((per_hour, time, pick, systems[bi].to_string()));
        }
    }
    let (per_hour, _, pick, bottleneck) = best?;
    let choice = pick
        .iter()
        .enumerate()
        .map(|(i, &k)| {
            let cap = options[i][k];
            let others: Vec<String> = options[i]
                .iter()
                .filter(|c| c.system != cap.system)
                .map(|c| {
                    format!(
                        "{}: {:.1} s, success {:.1} %",
                        c.system,
                        c.expected_time,
                        100.0 * c.success_probability
                    )
                })
                .collect();
            let reason = format!(
                "{}: {:.1} s, success {:.1} %{}",
                cap.system,
                cap.expected_time,
                100.0 * cap.success_probability,
                if others.is_empty() {
                    String::new()
                } else {
                    format!(" (vs {})", others.join("; "))
                }
            );
            (cap.product.clone(), cap.system.clone(), reason)
        })
        .collect();
    Some(Assignment {
        choice,
        throughput_per_hour: per_hour,
        bottleneck,
    })
}

#[cfg(test)]
mod tests {
    use super::five_numbers;

    /// Whiskers end at the fastest and slowest run: nothing is drawn below 147 s when no
    /// run took less (the old plots reached 0 s).
    #[test]
    fn box_plot_numbers_are_the_data_extremes_and_quartiles() {
        let times = [147.0, 150.0, 152.0, 190.0, 400.0];
        assert_eq!(five_numbers(&times), [147.0, 150.0, 152.0, 190.0, 400.0]);
        assert_eq!(
            five_numbers(&[3.0, 1.0, 2.0, 4.0]),
            [1.0, 1.75, 2.5, 3.25, 4.0]
        );
        assert_eq!(five_numbers(&[5.0]), [5.0; 5]);
    }
}

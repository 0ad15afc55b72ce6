//! The paper's claims (Sec. VII, Fig. 6) as tests of the experiment pipeline: compiled
//! products, every planner solved, policies simulated (modest episode counts, fixed seed).

use crate::common;

use common::compile;
use dsm_pipeline::experiment::{self, Config, Row};

fn grid(product: &str, system: &str) -> Vec<Row> {
    let cfg = Config {
        episodes: 400,
        seed: 7,
        ..Config::default()
    };
    let (rows, skipped) = experiment::run(&[compile(product, system)], &cfg);
    assert!(skipped.is_empty(), "{skipped:?}");
    let main = rows.iter().filter(|r| !r.planner.ends_with("(economic)"));
    assert_eq!(main.count(), 15, "5 scenarios x 3 planners");
    rows
}

fn cell<'r>(rows: &'r [Row], scenario: &str, planner: &str) -> &'r Row {
    rows.iter()
        .find(|r| r.scenario == scenario && r.planner == planner)
        .unwrap_or_else(|| panic!("no cell {scenario} {planner}"))
}

#[test]
fn claims_on_the_single_lid_motor_with_milling() {
    let rows = grid("motor_one_lid", "B");
    // 1. No EOL conditions: every planner takes the same time, with no spread.
    let det = cell(&rows, "I", "deterministic");
    for p in ["qlearning", "exact"] {
        let r = cell(&rows, "I", p);
        assert_eq!((r.mean_time, r.std_time), (det.mean_time, 0.0), "{p}");
    }
    // 2. As the stuck prior rises, the probabilistic policy's mean and spread fall below the
    //    baseline's (milling is the alternative strategy).
    for s in ["III", "IV", "V"] {
        let (d, e) = (cell(&rows, s, "deterministic"), cell(&rows, s, "exact"));
        assert!(
            e.mean_time < d.mean_time && e.std_time < d.std_time,
            "{s}: {e:?} vs {d:?}"
        );
    }
    // 3. At high uncertainty the policy mills the lid off directly, with zero variance.
    let v = cell(&rows, "V", "exact");
    assert_eq!(v.first_action, "destroy lid (mill)");
    assert!(v.std_time < 1e-9 && v.success_rate == 1.0, "{v:?}");
    // 6. Never worse than the paper's Q-learning in expectation.
    for s in ["I", "II", "III", "IV", "V"] {
        let (q, e) = (cell(&rows, s, "qlearning"), cell(&rows, s, "exact"));
        assert!(
            e.total_reward >= q.total_reward - 1e-9,
            "{s}: {e:?} vs {q:?}"
        );
    }
}

#[test]
fn claims_on_the_two_lid_motor() {
    let rows = grid("motor_two_lids", "A");
    // 4. Moderate doubt: still try the doubtful screw (screw2, which the baseline leaves for
    //    second) first; high doubt: the small lid.
    for s in ["II", "III"] {
        assert_eq!(
            cell(&rows, s, "exact").first_action,
            "remove screw2 (screwdriver)"
        );
        assert_eq!(
            cell(&rows, s, "deterministic").first_action,
            "remove screw1 (screwdriver)"
        );
    }
    let high = &cell(&rows, "IV", "exact").first_action;
    assert!(
        ["screw3", "screw4", "screw5"]
            .iter()
            .any(|s| high.contains(s)),
        "{high}"
    );
    let (d, e) = (
        cell(&rows, "IV", "deterministic"),
        cell(&rows, "IV", "exact"),
    );
    assert!(
        e.mean_time < d.mean_time && e.std_time < d.std_time,
        "{e:?} vs {d:?}"
    );
    for s in ["I", "II", "III", "IV", "V"] {
        let (q, e) = (cell(&rows, s, "qlearning"), cell(&rows, s, "exact"));
        assert!(e.total_reward >= q.total_reward - 1e-9, "{s}");
    }
}

#[test]
fn claims_on_the_angle_grinder_without_milling() {
    let rows = grid("angle_grinder", "A");
    // 5. No alternative strategy: the baseline is already optimal (giving up only when the
    //    goal is unreachable, the paper's rule and the experiment's default), and the
    //    success probability every planner reports falls with the stuck prior. Giving up
    //    economically, the exact policy gives up at once in V (7.6 % success left): reported
    //    beside it as `exact (economic)`.
    let mut last = 1.1;
    for s in ["I", "II", "III", "IV", "V"] {
        let (d, e) = (cell(&rows, s, "deterministic"), cell(&rows, s, "exact"));
        assert!((d.total_reward - e.total_reward).abs() < 1e-9, "{s}");
        if s == "V" {
            let economic = cell(&rows, s, "exact (economic)");
            assert!(
                economic.total_reward > e.total_reward && economic.first_action == "give up",
                "{economic:?}"
            );
        }
        for p in ["deterministic", "qlearning", "exact"] {
            let r = cell(&rows, s, p);
            assert!(
                (r.success_rate - r.success_probability).abs() < 0.08,
                "{s} {p}: simulated {} vs reported {}",
                r.success_rate,
                r.success_probability
            );
        }
        assert!(d.success_probability < last, "{s}");
        last = d.success_probability;
    }
}

#[test]
fn the_outputs_are_the_documented_files() {
    let rows = grid("motor_one_lid", "B");
    let csv = experiment::csv(&rows);
    assert!(csv.starts_with(
        "system,scenario,planner,mean_time,std_time,p50,p90,success_rate,destroyed_value,solve_ms\n"
    ));
    // A header, then one line per row: 15 cells, and those where giving up economically
    // would change the result once more.
    assert_eq!(csv.lines().count(), rows.len() + 1);
    let svg = experiment::plot(&rows, "B").expect("plots");
    assert!(
        svg.contains("scenario V") && svg.contains("qlearning"),
        "labels and legend"
    );
    let md = experiment::markdown(&rows, &[]);
    assert_eq!(md.lines().count(), rows.len() + 2);
}

#[test]
fn assignment_prefers_the_system_that_succeeds() {
    use experiment::Capability;
    let cap = |p: &str, s: &str, t: f64, ok: f64| Capability {
        product: p.into(),
        system: s.into(),
        expected_time: t,
        success_probability: ok,
    };
    // The motor needs the mill (B); the grinder runs the same on both, so it goes where
    // it does not queue behind the motor.
    let caps = [
        cap("motor", "A", 120.0, 0.2),
        cap("motor", "B", 100.0, 1.0),
        cap("grinder", "A", 60.0, 0.8),
        cap("grinder", "B", 60.0, 0.8),
    ];
    let mix = [("motor".to_string(), 1.0), ("grinder".to_string(), 1.0)];
    let a = experiment::assign(&caps, &mix).expect("assigns");
    let chosen: Vec<(&str, &str)> = a
        .choice
        .iter()
        .map(|(p, s, _)| (p.as_str(), s.as_str()))
        .collect();
    assert_eq!(chosen, [("motor", "B"), ("grinder", "A")]);
    // Busiest system B: 0.5 * 100 s per arrival; successes 0.5 * 1.0 + 0.5 * 0.8.
    assert!((a.throughput_per_hour - 3600.0 / 50.0 * 0.9).abs() < 1e-9);
    assert_eq!(a.bottleneck, "B");
}

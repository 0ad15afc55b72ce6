//! The SARSOP-class planner against the published reference values of the classic models in
//! tests/fixtures/pomdp (VALUES.md there): its bounds bracket the exact value and close to
//! the target gap; a backup budget stops it with valid bounds; the same model gives the same
//! vectors.

use crate::common;

use common::bench;
use dsm_runtime::pomdp::parse;
use dsm_runtime::solve::sarsop::{Config, solve};

const MODELS: [(&str, f64); 3] = [
    ("tiger.95.pomdp", 19.371368),
    ("tiger.aaai.pomdp", 1.933439),
    ("1d.pomdp", 1.260344),
];

#[test]
fn bounds_bracket_the_published_values_within_the_target_gap() {
    for (file, exact) in MODELS {
        let m = parse(&bench(file)).expect("parses");
        let p = solve(&m, Config::default()).expect("solves");
        assert!(p.converged, "{file}: stopped at gap {}", p.gap());
        assert!(p.gap() <= 1e-3, "{file}: gap {}", p.gap());
        assert!(
            p.lower <= exact + 1e-6,
            "{file}: lower {} above {exact}",
            p.lower
        );
        assert!(
            p.upper >= exact - 1e-6,
            "{file}: upper {} below {exact}",
            p.upper
        );
        // At the uniform start the tiger is behind either door: listen first.
        if file.starts_with("tiger") {
            let first = p.action(&m.start).map(|a| m.actions[a].as_str());
            assert_eq!(first, Some("listen"), "{file}");
        }
    }
}

#[test]
fn a_backup_budget_stops_the_search_with_valid_bounds() {
    let m = parse(&bench("tiger.95.pomdp")).expect("parses");
    let cfg = Config {
        max_backups: 20,
        ..Config::default()
    };
    let p = solve(&m, cfg).expect("solves");
    assert!(!p.converged);
    assert!(p.backups <= 20 + 1, "{} backups", p.backups);
    assert!(p.lower <= 19.371368 && p.upper >= 19.371368);
    assert!(
        p.gap() > 1e-3,
        "20 backups cannot close tiger: gap {}",
        p.gap()
    );
}

#[test]
fn the_same_model_gives_the_same_vectors() {
    for (file, _) in MODELS {
        let m = parse(&bench(file)).expect("parses");
        let a = solve(&m, Config::default()).expect("solves");
        let b = solve(&m, Config::default()).expect("solves");
        assert_eq!(a.alphas, b.alphas, "{file}");
        assert_eq!((a.lower, a.upper, a.backups), (b.lower, b.upper, b.backups));
    }
}

//! The point-based planner against the published reference values of the classic models in
//! tests/fixtures/pomdp (SARSOP bounds and pomdp-solve's exact values at the start belief,
//! listed in that folder's SOURCE.md).

use crate::common;

use common::bench;
use dsm_runtime::pomdp::parse;
use dsm_runtime::solve::pbvi::{Config, solve};

#[test]
fn bounds_bracket_the_published_values() {
    for (file, exact) in [
        ("tiger.95.pomdp", 19.371368),
        ("tiger.aaai.pomdp", 1.933439),
        ("1d.pomdp", 1.260344),
    ] {
        let m = parse(&bench(file)).expect("parses");
        let p = solve(&m, Config::default()).expect("solves");
        assert!(
            p.lower <= exact + 1e-3,
            "{file}: lower bound {} above the exact value {exact}",
            p.lower
        );
        assert!(
            p.upper >= exact - 1e-3,
            "{file}: upper bound {} below the exact value {exact}",
            p.upper
        );
        assert!(
            exact - p.lower < 0.02 * exact.abs().max(1.0),
            "{file}: lower bound {} far from {exact}",
            p.lower
        );
    }
}

//! Each EOL operator of the paper's Table I, on a psi written by hand: two parts, the six
//! axis directions, `a` free against `b` along +z only (a peg in a blind hole). Conditions
//! have prior 0.5 (at prior 0 or 1 in every scenario they are constants, not variables).

use dsm_builder::eol::Eol;
use dsm_frontend::source::MemProvider;
use dsm_geometry::directions::Directions;
use dsm_geometry::psi::{Analysis, Bits};

fn bits(free: &[usize]) -> Bits {
    let mut b = Bits::new(6, false);
    free.iter().for_each(|&k| b.set(k, true));
    b
}

/// psi(a, b) = {+z}; psi(b, a) = {-z}; they touch.
fn analysis() -> Analysis {
    Analysis {
        names: vec!["a".into(), "b".into()],
        directions: Directions::build(&[], 0),
        tolerance_mm: 0.1,
        psi: vec![
            bits(&[0, 1, 2, 3, 4, 5]),
            bits(&[4]),
            bits(&[5]),
            bits(&[0, 1, 2, 3, 4, 5]),
        ],
        contacts: vec![(0, 1)],
        interferences: vec![],
    }
}

fn model(conditions: &str) -> dsm_frontend::model::Model {
    let src = format!(
        "product p {{ targets: [a] }}\ntool g {{ motion: pull separates: any time: 1 s }}\npart a {{ shape: box(size: [1, 1, 1] mm) }}\npart b {{ shape: box(size: [1, 1, 1] mm) }}\n{conditions}"
    );
    let checked = dsm_frontend::check(
        std::path::Path::new("t.dsm"),
        &MemProvider::default().with("t.dsm", src),
    );
    checked
        .model
        .unwrap_or_else(|| panic!("{:?}", checked.errors))
}

/// The free table of `part` with both present, as (variables, entries).
fn table(conditions: &str, part: usize) -> (Vec<usize>, Vec<bool>) {
    let m = model(conditions);
    let a = analysis();
    let t = Eol::new(&m, &a)
        .free_table(part, &[true, true])
        .expect("table");
    (t.vars, t.table)
}

#[test]
fn stuck_blocks_every_direction_and_holds_its_neighbour() {
    let c = "condition s { effect: stuck(a) prior: 0.5 }";
    assert_eq!(
        table(c, 0),
        (vec![0], vec![true, false]),
        "a is free unless stuck"
    );
    // b rests on a: when a is rusted to it, b cannot leave either.
    assert_eq!(table(c, 1), (vec![0], vec![true, false]));
}

#[test]
fn loosened_adds_free_directions() {
    // b free along -z only; loosened it may also leave along +x.
    let m = model("condition l { effect: loosened(b, with: a, add: [+x]) prior: 0.5 }");
    let a = analysis();
    let eol = Eol::new(&m, &a);
    let t = eol.free_table(1, &[true, true]).expect("table");
    assert_eq!(
        (t.vars.clone(), t.table.clone()),
        (vec![0], vec![true, true])
    );
    // With the condition true, +x is among the pull directions now found free.
    let stuck_nominal = model(
        "condition s { effect: stuck(b) prior: 0.5 }\ncondition l { effect: loosened(b, add: [+x]) prior: 0.5 }",
    );
    let t = Eol::new(&stuck_nominal, &a)
        .free_table(1, &[true, true])
        .expect("table");
    // Order matters: stuck then loosened gives exactly {+x}: free when loosened.
    assert_eq!(t.table, vec![true, false, true, true]);
}

#[test]
fn deformed_rotates_the_free_directions() {
    // Rotating psi by 180 degrees in theta turns {+z} into {-z}: still free, other way.
    let (vars, t) = table(
        "condition d { effect: deformed(a, d_theta: 180 deg) prior: 0.5 }",
        0,
    );
    assert_eq!((vars, t), (vec![0], vec![true, true]));
    // psi(theta + 90, phi): no axis direction lands on +z (theta would be -90), so a bent
    // part that was free along +z only is stuck on this direction set...
    assert_eq!(
        table(
            "condition d { effect: deformed(a, d_theta: 90 deg) prior: 0.5 }",
            0
        )
        .1,
        vec![true, false]
    );
    // ...while theta - 90 maps the horizontal axes onto +z: free again, sideways.
    let m = model("condition d { effect: deformed(a, d_theta: -90 deg) prior: 0.5 }");
    let a = analysis();
    let eol = Eol::new(&m, &a);
    let t = eol.free_table(0, &[true, true]).expect("table");
    assert_eq!(t.table, vec![true, true]);
}

#[test]
fn damaged_replaces_the_relation() {
    let (_, t) = table(
        "condition x { effect: damaged(a, with: b, free: []) prior: 0.5 }",
        0,
    );
    assert_eq!(t, vec![true, false], "an empty free set blocks");
}

#[test]
fn missing_parts_block_nothing() {
    // b is stuck in place... but if b is missing, a is free in every direction.
    let m = model("condition gone { effect: missing(b) prior: 0.5 }");
    let mut an = analysis();
    an.psi[1] = bits(&[]); // a blocked by b everywhere
    let t = Eol::new(&m, &an)
        .free_table(0, &[true, true])
        .expect("table");
    assert_eq!((t.vars, t.table), (vec![0], vec![false, true]));
}

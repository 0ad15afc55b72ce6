//! Completion by context: what may be typed at the cursor. The context is read from the
//! text before the cursor by a small scanner, not from the syntax tree, because a spec
//! being typed rarely parses; the names offered come from the last analysis.

use crate::model::{ConditionKind, GiveUpMode, Motion};
use crate::resolve::properties;
use dsm_grammar::ast::DeclKind;

/// Where the cursor is.
#[derive(Clone, Debug, PartialEq)]
pub enum Context {
    /// Between declarations: keywords and declaration snippets.
    Top,
    /// Where a property key goes, in a declaration of `decl` (unknown keyword: `None`),
    /// with the keys it already sets.
    Key {
        decl: Option<DeclKind>,
        present: Vec<String>,
    },
    /// In the value of `key`; `call` names the innermost open call (`kind(` in
    /// `separates: [kind(`).
    Value {
        decl: Option<DeclKind>,
        key: String,
        call: Option<String>,
    },
    /// Inside a string or a comment: nothing to offer.
    Nothing,
}

/// Where a property stands in the scanner.
#[derive(Clone, Copy, PartialEq)]
enum Phase {
    /// A key may start (or is being typed).
    Key,
    /// After `key:`, before any value token.
    Expect,
    /// Right after a value token, no space yet (`motion: pu|`).
    Touching,
    /// After a number and a space: a unit may follow (`50 mm`).
    AfterNumber,
    /// A complete value and a space: the next word is a key.
    Done,
}

struct Scan<'a> {
    decl: Option<Option<DeclKind>>,
    /// The last two words between declarations: `part lid` before a `{`.
    top_words: [Option<&'a str>; 2],
    phase: Phase,
    key: Option<&'a str>,
    pending: Option<&'a str>,
    present: Vec<String>,
    /// Open `[` and `(`, the latter with its callee.
    nesting: Vec<Option<&'a str>>,
    last_word: Option<&'a str>,
}

/// The context at byte `offset` of `text`.
pub fn context(text: &str, offset: usize) -> Context {
    let before = text.get(..offset.min(text.len())).unwrap_or(text);
    let bytes = before.as_bytes();
    let mut s = Scan {
        decl: None,
        top_words: [None, None],
        phase: Phase::Key,
        key: None,
        pending: None,
        present: vec![],
        nesting: vec![],
        last_word: None,
    };
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        if c == b'/' && bytes.get(i + 1) == Some(&b'/') {
            match before[i..].find('\n') {
                Some(n) => i += n,
                None => return Context::Nothing,
            }
            continue;
        }
        if c == b'"' {
            let mut j = i + 1;
            while j < bytes.len() && bytes[j] != b'"' && bytes[j] != b'\n' {
                j += if bytes[j] == b'\\' { 2 } else { 1 };
            }
            if j >= bytes.len() {
                return Context::Nothing;
            }
            s.value_token(false);
            i = j + 1;
            continue;
        }
        if c.is_ascii_alphabetic() || c == b'_' {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                i += 1;
            }
            s.word(&before[start..i]);
            continue;
        }
        if c.is_ascii_digit() || c == b'.' {
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'.') {
                i += 1;
            }
            s.value_token(true);
            continue;
        }
        s.punct(c);
        i += 1;
    }
    s.finish()
}

impl<'a> Scan<'a> {
    fn in_body(&self) -> bool {
        self.decl.is_some()
    }

    fn word(&mut self, w: &'a str) {
        self.last_word = Some(w);
        if !self.in_body() {
            self.top_words = [self.top_words[1], Some(w)];
            return;
        }
        if !self.nesting.is_empty() {
            return;
        }
        // Any word may turn out to be a key: the colon after it says so.
        self.pending = Some(w);
        match self.phase {
            Phase::Key | Phase::Done => {
                self.phase = Phase::Key;
                self.key = None;
            }
            Phase::Expect | Phase::AfterNumber => self.phase = Phase::Touching,
            Phase::Touching => {}
        }
    }

    fn value_token(&mut self, number: bool) {
        self.last_word = None;
        if self.in_body() && self.nesting.is_empty() && self.phase != Phase::Key {
            self.phase = if number {
                Phase::AfterNumber
            } else {
                Phase::Touching
            };
        }
    }

    fn punct(&mut self, c: u8) {
        let word = self.last_word.take();
        match c {
            b'{' if !self.in_body() => {
                self.decl = Some(self.top_words[0].and_then(DeclKind::from_keyword));
                self.phase = Phase::Key;
                self.key = None;
                self.present.clear();
                self.nesting.clear();
            }
            b'}' if self.nesting.is_empty() => {
                self.decl = None;
                self.top_words = [None, None];
            }
            b':' if self.in_body() && self.nesting.is_empty() => {
                if let Some(k) = self.pending.take() {
                    self.key = Some(k);
                    self.present.push(k.to_string());
                    self.phase = Phase::Expect;
                }
            }
            b'[' if self.in_body() => self.nesting.push(None),
            b'(' if self.in_body() => self.nesting.push(word),
            b']' | b')' if self.in_body() => {
                self.nesting.pop();
                if self.nesting.is_empty() {
                    self.phase = Phase::Touching;
                }
            }
            b' ' | b'\t' | b'\r' | b'\n' if self.nesting.is_empty() => {
                // A unit may follow a number on its line, never on the next.
                self.phase = match (self.phase, c) {
                    (Phase::Touching, _) | (Phase::AfterNumber, b'\n') => Phase::Done,
                    (p, _) => p,
                };
                self.last_word = None;
            }
            b'\n' | b' ' | b'\t' | b'\r' | b',' => self.last_word = None,
            _ => {}
        }
    }

    fn finish(self) -> Context {
        let Some(decl) = self.decl else {
            return Context::Top;
        };
        let key_position =
            self.nesting.is_empty() && matches!(self.phase, Phase::Key | Phase::Done);
        match self.key {
            Some(key) if !key_position => Context::Value {
                decl,
                key: key.to_string(),
                call: self
                    .nesting
                    .iter()
                    .rev()
                    .flatten()
                    .next()
                    .map(|c| c.to_string()),
            },
            _ => Context::Key {
                decl,
                present: self.present,
            },
        }
    }
}

/// What a completion item is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ItemKind {
    Keyword,
    Property,
    /// A fixed word of the language (`pull`, `any`, `direct_state`).
    Word,
    /// A declared (or STEP-provided) name of this kind.
    Name(DeclKind),
    /// A template with placeholders (`kind($1)`, a whole declaration).
    Snippet,
}

/// One completion item: its label, what it is, a line of detail, and the text to insert
/// when it differs from the label (an LSP snippet with `$1`-style placeholders).
#[derive(Clone, Debug, PartialEq)]
pub struct Item {
    pub label: String,
    pub kind: ItemKind,
    pub detail: String,
    pub snippet: Option<String>,
}

impl Item {
    fn plain(label: &str, kind: ItemKind, detail: &str) -> Item {
        Item {
            label: label.to_string(),
            kind,
            detail: detail.to_string(),
            snippet: None,
        }
    }

    fn snippet(label: &str, detail: &str, text: &str) -> Item {
        Item {
            label: label.to_string(),
            kind: ItemKind::Snippet,
            detail: detail.to_string(),
            snippet: Some(text.to_string()),
        }
    }
}

/// The names an analysis knows, by kind, for the items of a context.
#[derive(Default)]
pub struct Names {
    pub parts: Vec<String>,
    pub kinds: Vec<String>,
    pub tags: Vec<String>,
    pub tools: Vec<String>,
    pub systems: Vec<String>,
    pub observers: Vec<String>,
    pub conditions: Vec<String>,
}

/// The items that fit `context`.
pub fn items(context: &Context, names: &Names) -> Vec<Item> {
    match context {
        Context::Nothing => vec![],
        Context::Top => top(),
        Context::Key { decl: None, .. } => vec![],
        Context::Key {
            decl: Some(DeclKind::Scenario),
            present,
        } => names
            .conditions
            .iter()
            .filter(|c| !present.contains(c))
            .map(|c| {
                Item::plain(
                    c,
                    ItemKind::Name(DeclKind::Condition),
                    "condition: its prior in this scenario",
                )
            })
            .collect(),
        Context::Key {
            decl: Some(d),
            present,
        } => properties(*d)
            .iter()
            .filter(|k| !present.iter().any(|p| p == *k))
            .map(|k| Item::plain(k, ItemKind::Property, key_detail(*d, k)))
            .collect(),
        Context::Value { decl, key, call } => {
            values(decl.as_ref().copied(), key, call.as_deref(), names)
        }
    }
}

fn top() -> Vec<Item> {
    let mut out = vec![
        Item::snippet(
            "import",
            "import a library of tools and systems",
            "import \"$1\"",
        ),
        Item::snippet(
            "assembly",
            "the parts of a STEP assembly (AP203/AP214/AP242)",
            "assembly \"$1\"",
        ),
    ];
    for d in DeclKind::ALL {
        let k = d.keyword();
        let required: Vec<String> = match d {
            DeclKind::Product => vec!["targets: [$2]".into(), "system: $3".into()],
            DeclKind::Part => vec!["mesh: \"$2\"".into()],
            DeclKind::Tool => vec!["motion: $2".into(), "separates: $3".into()],
            DeclKind::System => vec!["tools: [$2]".into()],
            DeclKind::Observer => vec!["mode: $2".into(), "detects: $3".into()],
            DeclKind::Condition => vec!["effect: $2".into(), "prior: $3".into()],
            DeclKind::Scenario => vec!["$2".into()],
        };
        let body = required
            .iter()
            .map(|l| format!("  {l}\n"))
            .collect::<String>();
        out.push(Item::snippet(
            k,
            &format!("declare a {k}"),
            &format!("{k} ${{1:name}} {{\n{body}}}"),
        ));
    }
    out
}

/// What a property means, with its units where it has them (completion details and
/// hover on a key).
pub fn key_detail(decl: DeclKind, key: &str) -> &'static str {
    match (decl, key) {
        (DeclKind::Part, "shape") => {
            "box(size: [x, y, z] mm) | cylinder(radius, length) | tube(outer_radius, inner_radius, length)"
        }
        (DeclKind::Part, "mesh") => "path of an STL or OBJ file, relative to this file",
        (DeclKind::Part, "step") => "path of a STEP file holding this part",
        (DeclKind::Part, "instance") => "the instance's name in the STEP file",
        (DeclKind::Part, "object") => "the object's name in an OBJ file",
        (DeclKind::Part, "units") => "the mesh's length unit: mm (default), cm, m, um, in",
        (DeclKind::Part, "at") => "translation [x, y, z], length (mm)",
        (DeclKind::Part, "rotate") => "rotation [rx, ry, rz], angles (deg)",
        (DeclKind::Part, "kind") => "a kind the tools select by (`kind(screw)`)",
        (DeclKind::Part, "tags") => "tags the tools select by (`tag(...)`)",
        (DeclKind::Part, "value") => "what the part is worth, time (s)",
        (DeclKind::Part, "on") => "the part it is threaded on (a nut on a bolt)",
        (DeclKind::Tool, "motion") => "pull | unscrew | mill | cut",
        (DeclKind::Tool, "separates") => "parts it may take: any, kind(..), tag(..), names",
        (DeclKind::Tool, "except") => "parts it may not take: kind(..), tag(..), names",
        (DeclKind::Tool, "p_success") => "probability that an action succeeds",
        (DeclKind::Tool, "time") => "a fixed time per action, time (s)",
        (DeclKind::Tool, "speed") => "travel speed, length/time (mm/s)",
        (DeclKind::Tool, "pull_distance") => "how far a pull goes, length (mm)",
        (DeclKind::Tool, "feed") => "milling feed along the toolpath, length/time (mm/s)",
        (DeclKind::Tool, "depth") => "milling depth per pass, length (mm)",
        (DeclKind::Tool, "reach") => {
            "the volume the tool needs along its approach: cylinder(diameter, length) | box(width, depth, length), lengths (mm); an action is kept only where no part present is in it"
        }
        (DeclKind::Observer, "mode") => "action_feedback | direct_state | inspection",
        (DeclKind::Observer, "time") => "an inspection's duration, time (s)",
        (DeclKind::Observer, "detects") => "the condition kind it reads (stuck, missing, ...)",
        (DeclKind::Observer, "parts") => "the parts it watches",
        (DeclKind::Observer, "p_tp") => "probability it reports the condition when present",
        (DeclKind::Observer, "p_fp") => "probability it reports the condition when absent",
        (DeclKind::Observer, "p_tn") => {
            "old name: probability it misses a present condition (use p_tp)"
        }
        (DeclKind::Observer, "p_fn") => {
            "old name: probability it clears an absent condition (use p_fp)"
        }
        (DeclKind::System, "tools") => "the tools of the cell",
        (DeclKind::System, "observers") => "the observers of the cell",
        (DeclKind::System, "t_change") => "time to change tools, time (s)",
        (DeclKind::System, "t_place") => "time to put a removed part away, time (s)",
        (DeclKind::Condition, "effect") => {
            "stuck(p) | missing(p) | loosened(p) | deformed(p) | damaged(p)"
        }
        (DeclKind::Condition, "prior") => "probability the condition holds (0..1 or %)",
        (DeclKind::Product, "title") => "a title for reports",
        (DeclKind::Product, "targets") => "the parts to recover",
        (DeclKind::Product, "keep") => "parts that must not be destroyed",
        (DeclKind::Product, "fixed") => "parts the cell clamps: never removed",
        (DeclKind::Product, "system") => "the robot system that takes it apart",
        (DeclKind::Product, "give_up") => "never | unreachable | economic",
        _ => "",
    }
}

/// What a call means where it stands (hover on `cylinder` in `reach: cylinder(...)`).
pub fn call_detail(decl: DeclKind, key: &str, callee: &str) -> &'static str {
    match (decl, key, callee) {
        (DeclKind::Part, "shape", "box") => {
            "a box of `size: [x, y, z]` (mm), centred on the origin"
        }
        (DeclKind::Part, "shape", "cylinder") => {
            "a cylinder of `radius` and `length` (mm) along z, centred on the origin"
        }
        (DeclKind::Part, "shape", "tube") => {
            "a tube of `outer_radius`, `inner_radius` and `length` (mm) along z, centred on the origin"
        }
        (DeclKind::Tool, "reach", "cylinder") => {
            "a driver's bit and shank: a cylinder of `diameter` (mm) coaxial with the approach axis, from the part's face `length` (mm) back along the approach; every part present but the one acted on must stay out of it"
        }
        (DeclKind::Tool, "reach", "box") => {
            "gripper fingers: a box `width` (mm) across the part's narrowest extent, `depth` (mm) across the other way, from the part's face `length` (mm) back along the approach; every part present but the one acted on must stay out of it"
        }
        _ => "",
    }
}

fn values(decl: Option<DeclKind>, key: &str, call: Option<&str>, names: &Names) -> Vec<Item> {
    let named = |list: &[String], kind: DeclKind, detail: &str| -> Vec<Item> {
        list.iter()
            .map(|n| Item::plain(n, ItemKind::Name(kind), detail))
            .collect()
    };
    let words = |list: &[&str], detail: &str| -> Vec<Item> {
        list.iter()
            .map(|w| Item::plain(w, ItemKind::Word, detail))
            .collect()
    };
    let parts = || named(&names.parts, DeclKind::Part, "part");
    match (call, decl, key) {
        (Some("kind"), ..) => names
            .kinds
            .iter()
            .map(|k| Item::plain(k, ItemKind::Word, "part kind"))
            .collect(),
        (Some("tag"), ..) => names
            .tags
            .iter()
            .map(|k| Item::plain(k, ItemKind::Word, "part tag"))
            .collect(),
        (Some(c), Some(DeclKind::Condition), "effect")
            if ConditionKind::ALL.iter().any(|k| k.name() == c) =>
        {
            parts()
        }
        (Some(_), ..) => vec![],
        (None, Some(DeclKind::Tool), "motion") => {
            let m: Vec<&str> = Motion::ALL.iter().map(|m| m.name()).collect();
            words(&m, "motion")
        }
        (None, Some(DeclKind::Tool), "separates" | "except") => {
            let mut out = vec![];
            if key == "separates" {
                out.push(Item::plain("any", ItemKind::Word, "every part"));
            }
            out.push(Item::snippet("kind", "parts of a kind", "kind($1)"));
            out.push(Item::snippet("tag", "parts with a tag", "tag($1)"));
            out.extend(parts());
            out
        }
        (None, Some(DeclKind::Product), "targets" | "keep" | "fixed")
        | (None, Some(DeclKind::Part), "on")
        | (None, Some(DeclKind::Observer), "parts") => parts(),
        (None, Some(DeclKind::Product), "system") => {
            named(&names.systems, DeclKind::System, "system")
        }
        (None, Some(DeclKind::Product), "give_up") => {
            let m: Vec<&str> = GiveUpMode::ALL.iter().map(|m| m.name()).collect();
            words(&m, "when a plan may give up")
        }
        (None, Some(DeclKind::System), "tools") => named(&names.tools, DeclKind::Tool, "tool"),
        (None, Some(DeclKind::System), "observers") => {
            named(&names.observers, DeclKind::Observer, "observer")
        }
        (None, Some(DeclKind::Observer), "mode") => words(
            &["action_feedback", "direct_state", "inspection"],
            "observer mode",
        ),
        (None, Some(DeclKind::Observer), "detects") => {
            let k: Vec<&str> = ConditionKind::ALL.iter().map(|k| k.name()).collect();
            words(&k, "condition kind")
        }
        (None, Some(DeclKind::Condition), "effect") => ConditionKind::ALL
            .iter()
            .map(|k| {
                let n = k.name();
                Item::snippet(n, "condition kind", &format!("{n}($1)"))
            })
            .collect(),
        (None, Some(DeclKind::Part), "units") => {
            words(&crate::units::length_unit_names(), "length unit")
        }
        (None, Some(DeclKind::Part), "kind") => names
            .kinds
            .iter()
            .map(|k| Item::plain(k, ItemKind::Word, "a kind in use"))
            .collect(),
        (None, Some(DeclKind::Tool), "reach") => vec![
            Item::snippet(
                "cylinder",
                "a driver's envelope, coaxial with the approach",
                "cylinder(diameter: $1 mm, length: $2 mm)",
            ),
            Item::snippet(
                "box",
                "gripper fingers' envelope",
                "box(width: $1 mm, depth: $2 mm, length: $3 mm)",
            ),
        ],
        (None, Some(DeclKind::Part), "shape") => vec![
            Item::snippet("box", "a box, centred", "box(size: [$1, $2, $3] mm)"),
            Item::snippet(
                "cylinder",
                "a cylinder along z",
                "cylinder(radius: $1 mm, length: $2 mm)",
            ),
            Item::snippet(
                "tube",
                "a tube along z",
                "tube(outer_radius: $1 mm, inner_radius: $2 mm, length: $3 mm)",
            ),
        ],
        _ => vec![],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The context at the `|` of `text`.
    fn at(text: &str) -> Context {
        let offset = text.find('|').expect("a cursor");
        context(&text.replace('|', ""), offset)
    }

    fn key(decl: DeclKind, present: &[&str]) -> Context {
        Context::Key {
            decl: Some(decl),
            present: present.iter().map(|s| s.to_string()).collect(),
        }
    }

    fn value(decl: DeclKind, key: &str, call: Option<&str>) -> Context {
        Context::Value {
            decl: Some(decl),
            key: key.into(),
            call: call.map(Into::into),
        }
    }

    #[test]
    fn the_cursor_between_declarations_is_at_the_top() {
        assert_eq!(at("|"), Context::Top);
        assert_eq!(at("part a { mesh: \"a.stl\" }\n|"), Context::Top);
        assert_eq!(at("import \"cells.dsm\"\npa|"), Context::Top);
    }

    #[test]
    fn keys_go_where_a_property_starts() {
        assert_eq!(at("tool t {\n  |"), key(DeclKind::Tool, &[]));
        assert_eq!(at("tool t {\n  mo|"), key(DeclKind::Tool, &[]));
        assert_eq!(
            at("tool t {\n  motion: pull\n  |"),
            key(DeclKind::Tool, &["motion"])
        );
        // A unit belongs to its number; the next word is a key.
        assert_eq!(
            at("tool t {\n  speed: 50 mm/s\n  time: 3 s\n  |"),
            key(DeclKind::Tool, &["speed", "time"])
        );
        assert_eq!(
            at("tool t {\n  separates: [kind(screw), lid]\n  ex|"),
            key(DeclKind::Tool, &["separates"])
        );
        assert_eq!(
            at("thing t {\n  |"),
            Context::Key {
                decl: None,
                present: vec![]
            }
        );
    }

    #[test]
    fn values_go_after_the_colon_and_inside_lists_and_calls() {
        assert_eq!(
            at("tool t {\n  motion: |"),
            value(DeclKind::Tool, "motion", None)
        );
        assert_eq!(
            at("tool t {\n  motion: pu|"),
            value(DeclKind::Tool, "motion", None)
        );
        assert_eq!(
            at("tool t {\n  separates: [kind(screw), |"),
            value(DeclKind::Tool, "separates", None)
        );
        assert_eq!(
            at("tool t {\n  separates: [kind(|"),
            value(DeclKind::Tool, "separates", Some("kind"))
        );
        assert_eq!(
            at("product p {\n  targets: [\n    rotor,\n    |"),
            value(DeclKind::Product, "targets", None)
        );
        assert_eq!(
            at("part p {\n  speed: 50 |"),
            value(DeclKind::Part, "speed", None)
        );
    }

    #[test]
    fn strings_and_comments_offer_nothing() {
        assert_eq!(at("part p {\n  mesh: \"meshes/|"), Context::Nothing);
        assert_eq!(at("part p {\n  // the lid |"), Context::Nothing);
        // A comment that ends does not hide what follows it.
        assert_eq!(at("part p { // a { brace\n  |"), key(DeclKind::Part, &[]));
    }

    fn labels(items: &[Item]) -> Vec<&str> {
        items.iter().map(|i| i.label.as_str()).collect()
    }

    #[test]
    fn each_context_offers_only_what_fits() {
        let names = Names {
            parts: vec!["lid".into(), "rotor".into()],
            kinds: vec!["screw".into()],
            systems: vec!["A".into()],
            tools: vec!["gripper".into()],
            conditions: vec!["screw1_stuck".into()],
            ..Default::default()
        };
        let motions = items(&value(DeclKind::Tool, "motion", None), &names);
        assert_eq!(labels(&motions), ["pull", "unscrew", "mill", "cut"]);
        let separates = items(&value(DeclKind::Tool, "separates", None), &names);
        assert_eq!(labels(&separates), ["any", "kind", "tag", "lid", "rotor"]);
        let kinds = items(&value(DeclKind::Tool, "separates", Some("kind")), &names);
        assert_eq!(labels(&kinds), ["screw"]);
        let targets = items(&value(DeclKind::Product, "targets", None), &names);
        assert_eq!(labels(&targets), ["lid", "rotor"]);
        let system = items(&value(DeclKind::Product, "system", None), &names);
        assert_eq!(labels(&system), ["A"]);
        // Keys not yet set, each with its meaning and units.
        let keys = items(&key(DeclKind::System, &["tools"]), &names);
        assert_eq!(labels(&keys), ["observers", "t_change", "t_place"]);
        assert!(keys[1].detail.contains("(s)"), "{:?}", keys[1]);
        let scenario = items(&key(DeclKind::Scenario, &[]), &names);
        assert_eq!(labels(&scenario), ["screw1_stuck"]);
        let top = items(&Context::Top, &names);
        assert!(labels(&top).contains(&"assembly") && labels(&top).contains(&"part"));
        assert!(items(&Context::Nothing, &names).is_empty());
        let reach = items(&value(DeclKind::Tool, "reach", None), &names);
        assert_eq!(labels(&reach), ["cylinder", "box"]);
        assert!(reach[0].detail.contains("approach"), "{:?}", reach[0]);
        // A number's value offers no names.
        assert!(items(&value(DeclKind::Tool, "time", None), &names).is_empty());
        // Observers: the three modes, and an inspection's time with its unit.
        let modes = items(&value(DeclKind::Observer, "mode", None), &names);
        assert_eq!(
            labels(&modes),
            ["action_feedback", "direct_state", "inspection"]
        );
        let keys = items(&key(DeclKind::Observer, &["mode", "detects"]), &names);
        let time = keys.iter().find(|k| k.label == "time").expect("time");
        assert!(time.detail.contains("inspection") && time.detail.contains("(s)"));
    }
}

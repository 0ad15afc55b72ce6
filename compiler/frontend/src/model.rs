//! The resolved model: every name bound, every quantity in canonical units
//! (mm, s, mm/s, deg), every probability in [0, 1]. What geometry and graph building consume.

use crate::source::Loc;
use serde::{Serialize, Serializer};
use std::marker::PhantomData;
use std::path::PathBuf;

/// A resolved reference to a declaration of kind `K`: its index in the model's list, and
/// its name for messages. Serialises as the name, so snapshots read like the source.
pub struct Ref<K> {
    pub index: usize,
    pub name: String,
    kind: PhantomData<fn() -> K>,
}

impl<K> Ref<K> {
    pub fn new(index: usize, name: impl Into<String>) -> Self {
        Ref {
            index,
            name: name.into(),
            kind: PhantomData,
        }
    }
}

impl<K> Clone for Ref<K> {
    fn clone(&self) -> Self {
        Ref::new(self.index, self.name.clone())
    }
}
impl<K> PartialEq for Ref<K> {
    fn eq(&self, o: &Self) -> bool {
        self.index == o.index
    }
}
impl<K> std::fmt::Debug for Ref<K> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}#{}", self.name, self.index)
    }
}
impl<K> Serialize for Ref<K> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.name)
    }
}

pub type PartRef = Ref<Part>;
pub type ToolRef = Ref<Tool>;
pub type SystemRef = Ref<System>;
pub type ObserverRef = Ref<Observer>;
pub type ConditionRef = Ref<Condition>;

/// Everything one `.dsm` file and its imports declare.
#[derive(Debug, Default, Serialize)]
pub struct Model {
    pub product: Option<Product>,
    pub parts: Vec<Part>,
    pub tools: Vec<Tool>,
    pub systems: Vec<System>,
    pub observers: Vec<Observer>,
    pub conditions: Vec<Condition>,
    pub scenarios: Vec<Scenario>,
}

impl Model {
    /// The prior of every condition under `scenario` (or the declared priors for `None`),
    /// in the order of `conditions`.
    pub fn priors(&self, scenario: Option<&Scenario>) -> Vec<f64> {
        self.conditions
            .iter()
            .enumerate()
            .map(|(i, c)| {
                scenario
                    .and_then(|s| s.priors.iter().find(|p| p.condition.index == i))
                    .map_or(c.prior, |p| p.prior)
            })
            .collect()
    }

    pub fn scenario(&self, name: &str) -> Option<&Scenario> {
        self.scenarios.iter().find(|s| s.name == name)
    }

    pub fn system(&self, name: &str) -> Option<&System> {
        self.systems.iter().find(|s| s.name == name)
    }
}

#[derive(Debug, Serialize)]
pub struct Product {
    pub name: String,
    pub title: Option<String>,
    /// The parts to recover, intact.
    pub targets: Vec<PartRef>,
    /// Parts that must not be destroyed.
    pub keep: Vec<PartRef>,
    /// Parts the cell clamps: never removed, destroyed or acted on; they stay as obstacles.
    pub fixed: Vec<PartRef>,
    /// Where the product is declared (its name), for product-level findings.
    #[serde(skip)]
    pub at: Loc,
    /// The robot cell commands use when none is named.
    pub system: Option<SystemRef>,
    /// When a plan may give up (`give_up:`); `None`: economic, the default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub give_up: Option<GiveUpMode>,
}

/// When giving up is a choice (docs/model.md): never while some action can still make
/// progress, only once the goal is unreachable (the paper), or whenever it pays.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GiveUpMode {
    Never,
    Unreachable,
    Economic,
}

impl GiveUpMode {
    pub const ALL: [GiveUpMode; 3] = [
        GiveUpMode::Never,
        GiveUpMode::Unreachable,
        GiveUpMode::Economic,
    ];

    pub fn name(self) -> &'static str {
        match self {
            GiveUpMode::Never => "never",
            GiveUpMode::Unreachable => "unreachable",
            GiveUpMode::Economic => "economic",
        }
    }
}

#[derive(Debug, Serialize)]
pub struct Part {
    pub name: String,
    pub geometry: Geometry,
    pub placement: Placement,
    pub kind: Option<String>,
    pub tags: Vec<String>,
    /// The paper's r_value: the penalty for destroying the part, in seconds of robot time.
    pub value_s: f64,
    /// `on: P`: the part is threaded on P (a nut on a bolt). While it is present P cannot
    /// move, and it leaves only by an unscrewing tool along P's axis (or is destroyed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub on: Option<PartRef>,
    /// Where its geometry is declared, for geometry diagnostics.
    #[serde(skip)]
    pub geometry_at: Loc,
    /// Where `on:` names P, for diagnostics on threads.
    #[serde(skip)]
    pub on_at: Option<Loc>,
}

/// A part's shape in its own frame; primitives are centred on the origin, axis along +z.
#[derive(Debug, Serialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum Geometry {
    Mesh {
        /// Resolved against the declaring file's folder.
        path: PathBuf,
        format: MeshFormat,
        /// The object or group of a multi-object OBJ file.
        object: Option<String>,
        /// Factor from the file's units to mm.
        scale_to_mm: f64,
    },
    /// One instance of a STEP assembly, placed where the assembly says.
    Step {
        /// Resolved against the declaring file's folder.
        path: PathBuf,
        /// The instance's part name (`bolt_3`).
        instance: String,
    },
    Box {
        size_mm: [f64; 3],
    },
    Cylinder {
        radius_mm: f64,
        length_mm: f64,
    },
    Tube {
        outer_radius_mm: f64,
        inner_radius_mm: f64,
        length_mm: f64,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MeshFormat {
    Stl,
    Obj,
}

/// Where a part sits in the product frame: first rotated about the fixed x, y and z axes
/// (in that order, degrees), then translated.
#[derive(Debug, Default, Serialize)]
pub struct Placement {
    pub translation_mm: [f64; 3],
    pub rotation_deg: [f64; 3],
}

/// A tool of a robot cell: the paper's capability (T_k, pi_k) and its tool matrix C_k.
#[derive(Debug, Serialize)]
pub struct Tool {
    pub name: String,
    pub motion: Motion,
    /// Which parts the tool can separate (the tool matrix C_k, by name, kind or tag)...
    pub separates: Vec<Selector>,
    /// ...except these.
    pub except: Vec<Selector>,
    pub p_success: f64,
    pub time: ActionTime,
    /// How far a pulled part travels before it counts as removed (pull motions only).
    pub pull_distance_mm: Option<f64>,
    /// Destructive tools: the depth of one pass; a cut through a part of thickness t takes
    /// ceil(t / depth) passes. `None`: one pass, whatever the thickness.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub depth_mm: Option<f64>,
    /// Non-destructive tools: the volume the tool needs along its approach (a driver's bit
    /// and shank, gripper fingers); an action is kept only where it is free of the parts
    /// present (docs/model.md). `None`: reach is not checked.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reach: Option<Envelope>,
}

/// A tool's envelope in its own frame: its axis is the approach axis, its tip at the
/// acted-on part's face, and it extends `length_mm` away from the part (docs/model.md).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum Envelope {
    /// Coaxial with the approach: a driver's bit and shank.
    Cylinder { diameter_mm: f64, length_mm: f64 },
    /// `width_mm` across the part's narrowest extent (where parallel fingers close),
    /// `depth_mm` across the other way: gripper fingers.
    Box {
        width_mm: f64,
        depth_mm: f64,
        length_mm: f64,
    },
}

impl Envelope {
    pub const SHAPES: [&'static str; 2] = ["cylinder", "box"];

    pub fn length_mm(&self) -> f64 {
        match *self {
            Envelope::Cylinder { length_mm, .. } | Envelope::Box { length_mm, .. } => length_mm,
        }
    }
}

impl Tool {
    /// Whether the tool matrix C_k admits part `index`.
    pub fn separates_part(&self, index: usize, part: &Part) -> bool {
        self.separates.iter().any(|s| s.matches(index, part))
            && !self.except.iter().any(|s| s.matches(index, part))
    }
}

/// The motion policy of a tool, which also says whether it destroys.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Motion {
    Pull,
    Unscrew,
    Mill,
    Cut,
}

impl Motion {
    pub const ALL: [Motion; 4] = [Motion::Pull, Motion::Unscrew, Motion::Mill, Motion::Cut];

    pub fn name(self) -> &'static str {
        match self {
            Motion::Pull => "pull",
            Motion::Unscrew => "unscrew",
            Motion::Mill => "mill",
            Motion::Cut => "cut",
        }
    }

    /// Destructive motions remove material and always succeed (the paper's T_mill).
    pub fn is_destructive(self) -> bool {
        matches!(self, Motion::Mill | Motion::Cut)
    }
}

#[derive(Debug, Serialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum ActionTime {
    /// A measured duration.
    Fixed { seconds: f64 },
    /// A pull at constant speed over the pull distance.
    FromSpeed { speed_mm_s: f64 },
    /// A destructive cut: toolpath length from geometry over the feed rate.
    FromToolpath { feed_mm_s: f64 },
}

/// A set of parts named in a tool matrix or an observer.
#[derive(Debug, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Selector {
    Any,
    Part(PartRef),
    Kind(String),
    Tag(String),
}

impl Selector {
    pub fn matches(&self, index: usize, part: &Part) -> bool {
        match self {
            Selector::Any => true,
            Selector::Part(r) => r.index == index,
            Selector::Kind(k) => part.kind.as_deref() == Some(k),
            Selector::Tag(t) => part.tags.iter().any(|x| x == t),
        }
    }
}

/// A robot cell: its tools and observers, and the times around every action.
#[derive(Debug, Serialize)]
pub struct System {
    pub name: String,
    pub tools: Vec<ToolRef>,
    pub observers: Vec<ObserverRef>,
    pub t_change_s: f64,
    pub t_place_s: f64,
}

/// A sensor pipeline mapped to symbolic observations (the paper's O and its rates).
#[derive(Debug, Serialize)]
pub struct Observer {
    pub name: String,
    pub mode: ObserverMode,
    pub detects: ConditionKind,
    /// Which parts it observes.
    pub parts: Vec<Selector>,
    /// P(reports the condition | condition holds).
    pub p_tp: f64,
    /// P(reports the condition | condition does not hold).
    pub p_fp: f64,
    /// An inspection's duration (`time:`, seconds); only `mode: inspection` has one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_s: Option<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ObserverMode {
    /// After every attempt on a part: did it move? (O_a)
    ActionFeedback,
    /// Once, at the start, irrespective of actions (O_s).
    DirectState,
    /// On request, as an action the planner may take in any state, at a price: reads the
    /// condition of one part.
    Inspection,
}

/// The EOL operators of the paper's Table I, plus a missing part.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ConditionKind {
    Stuck,
    Loosened,
    Deformed,
    Damaged,
    Missing,
}

impl ConditionKind {
    pub const ALL: [ConditionKind; 5] = [
        ConditionKind::Stuck,
        ConditionKind::Loosened,
        ConditionKind::Deformed,
        ConditionKind::Damaged,
        ConditionKind::Missing,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ConditionKind::Stuck => "stuck",
            ConditionKind::Loosened => "loosened",
            ConditionKind::Deformed => "deformed",
            ConditionKind::Damaged => "damaged",
            ConditionKind::Missing => "missing",
        }
    }
}

/// A hidden EOL variable: an operator f_c on psi^0 that holds with some prior.
#[derive(Debug, Serialize)]
pub struct Condition {
    pub name: String,
    pub effect: Effect,
    /// The prior when a scenario does not say otherwise (0: the nominal CAD model).
    pub prior: f64,
}

/// What a condition does to the nominal relation psi^0 of `part` against `with` (or
/// against every part when `with` is `None`).
#[derive(Debug, Serialize)]
#[serde(rename_all = "snake_case", tag = "type")]
pub enum Effect {
    /// psi = 0: fretting corrosion, aged adhesive.
    Stuck {
        part: PartRef,
        with: Option<PartRef>,
    },
    /// psi = psi^0 OR these directions: wear, loosening.
    Loosened {
        part: PartRef,
        with: Option<PartRef>,
        add: Vec<[f64; 3]>,
    },
    /// psi(theta, phi) = psi^0(theta + d_theta, phi + d_phi): plastic deformation.
    Deformed {
        part: PartRef,
        with: Option<PartRef>,
        d_theta_deg: f64,
        d_phi_deg: f64,
    },
    /// psi = exactly these free directions: structural damage.
    Damaged {
        part: PartRef,
        with: Option<PartRef>,
        free: Vec<[f64; 3]>,
    },
    /// The part is absent: removed from the start.
    Missing { part: PartRef },
}

impl Effect {
    pub fn kind(&self) -> ConditionKind {
        match self {
            Effect::Stuck { .. } => ConditionKind::Stuck,
            Effect::Loosened { .. } => ConditionKind::Loosened,
            Effect::Deformed { .. } => ConditionKind::Deformed,
            Effect::Damaged { .. } => ConditionKind::Damaged,
            Effect::Missing { .. } => ConditionKind::Missing,
        }
    }

    pub fn part(&self) -> &PartRef {
        match self {
            Effect::Stuck { part, .. }
            | Effect::Loosened { part, .. }
            | Effect::Deformed { part, .. }
            | Effect::Damaged { part, .. }
            | Effect::Missing { part } => part,
        }
    }
}

/// A named set of priors (the paper's scenarios I-V), overriding the conditions' own.
#[derive(Debug, Serialize)]
pub struct Scenario {
    pub name: String,
    pub priors: Vec<ScenarioPrior>,
}

#[derive(Debug, Serialize)]
pub struct ScenarioPrior {
    pub condition: ConditionRef,
    pub prior: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenario_priors_override_declared_ones() {
        let cond = |name: &str, prior| Condition {
            name: name.into(),
            effect: Effect::Missing {
                part: Ref::new(0, "a"),
            },
            prior,
        };
        let model = Model {
            conditions: vec![cond("c0", 0.1), cond("c1", 0.0)],
            scenarios: vec![Scenario {
                name: "II".into(),
                priors: vec![ScenarioPrior {
                    condition: Ref::new(1, "c1"),
                    prior: 0.4,
                }],
            }],
            ..Model::default()
        };
        assert_eq!(model.priors(None), [0.1, 0.0]);
        assert_eq!(model.priors(model.scenario("II")), [0.1, 0.4]);
    }
}

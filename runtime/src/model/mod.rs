//! What planners and execution share: the compiled graph format ([`graph`]), the names of
//! actions independent of states ([`key`]), what has been learnt about the hidden
//! variables ([`knowledge`]), the observer models ([`observation`]) and the sizes every
//! table is capped at ([`limits`]) and what every loaded file goes through ([`input`]), stored plain or compressed ([`encoding`]). Everything else in the runtime builds on this module;
//! it uses nothing outside itself.

pub mod encoding;
pub mod graph;
pub mod input;
pub mod key;
pub mod knowledge;
pub mod limits;
pub mod observation;
pub mod space;
pub mod subgraph;

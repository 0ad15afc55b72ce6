//! Renaming a declaration: which name the cursor is on, whether a new name may replace it,
//! and every place that must change. Each kind of declaration has its own namespace, so a
//! rename touches only names of the same kind; the editor protocol (and the search for
//! importers on disk) is `dsmc lsp`'s.

use crate::ide::Analysis;
use crate::source::FileId;
use dsm_grammar::Span;
use dsm_grammar::ast::DeclKind;
use std::fmt;
use std::path::PathBuf;

/// The declaration a rename is about, and the occurrence the cursor is on (what the editor
/// highlights while the user types the new name).
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    pub kind: DeclKind,
    pub name: String,
    pub file: FileId,
    pub span: Span,
    /// The file that declares it.
    pub declared_in: FileId,
}

/// Why a rename is refused; the message is shown to the user as is.
#[derive(Clone, Debug, PartialEq)]
pub enum RenameError {
    /// The cursor is on no name of a declaration.
    NoName,
    /// The name is a part a STEP assembly provides: its name comes from the STEP file.
    FromAssembly { name: String, assembly: PathBuf },
    /// The new name is not an identifier of the grammar.
    NotAnIdentifier { name: String },
    /// The new name is a keyword of the language.
    Keyword { name: String },
    /// `any` means every part in a tool's `separates:`; a part cannot be called so.
    Reserved { name: String },
    /// Another declaration of the same kind has the new name.
    Taken {
        kind: DeclKind,
        name: String,
        file: String,
    },
}

impl fmt::Display for RenameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RenameError::NoName => f.write_str(
                "nothing to rename here: put the cursor on the name of a part, tool, system, observer, condition, scenario or product",
            ),
            RenameError::FromAssembly { name, assembly } => write!(
                f,
                "`{name}` is an instance of the STEP assembly `{}`: its name comes from the STEP file; rename the product there",
                assembly.display()
            ),
            RenameError::NotAnIdentifier { name } => write!(
                f,
                "`{name}` is not a name: names start with a letter or `_` and go on with letters, digits and `_`"
            ),
            RenameError::Keyword { name } => {
                write!(f, "`{name}` is a keyword of the language, not a name")
            }
            RenameError::Reserved { name } => write!(
                f,
                "`{name}` means every part in a tool's `separates:`; a part cannot be called so"
            ),
            RenameError::Taken { kind, name, file } => write!(
                f,
                "a {} called `{name}` already exists (in {file})",
                kind.keyword()
            ),
        }
    }
}

impl std::error::Error for RenameError {}

/// The words the grammar reads as keywords at the top of a file.
const KEYWORDS: [&str; 9] = [
    "import",
    "assembly",
    "product",
    "part",
    "tool",
    "system",
    "observer",
    "condition",
    "scenario",
];

/// Whether `s` is an identifier of the grammar: `(ASCII_ALPHA | "_") ~ (ASCII_ALPHANUMERIC
/// | "_")*` (grammar/src/dsm.pest, `ident`).
pub fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

impl Analysis {
    /// The declaration a rename at byte `offset` of `file` would change; refused on a
    /// part a STEP assembly provides (declared again in the spec or not: the spec's
    /// declaration only adds properties to the STEP instance of that name).
    pub fn rename_target(&self, file: FileId, offset: u32) -> Result<Target, RenameError> {
        let o = self.at(file, offset).ok_or(RenameError::NoName)?;
        if o.kind == DeclKind::Part {
            if let Some((_, from)) = self.assembly_parts.iter().find(|(i, _)| i.name == o.name) {
                return Err(RenameError::FromAssembly {
                    name: o.name,
                    assembly: from.clone(),
                });
            }
        }
        let declared = self
            .symbols()
            .into_iter()
            .find(|s| s.kind == o.kind && s.name == o.name)
            .ok_or(RenameError::NoName)?;
        Ok(Target {
            kind: o.kind,
            name: o.name,
            file: o.file,
            span: o.span,
            declared_in: declared.file,
        })
    }

    /// Whether `new` may replace the target's name in this analysis: an identifier, no
    /// keyword, and no other declaration of the same kind (nor a STEP instance, for a
    /// part) already called so.
    pub fn check_new_name(&self, target: &Target, new: &str) -> Result<(), RenameError> {
        let name = || new.to_string();
        if !is_identifier(new) {
            return Err(RenameError::NotAnIdentifier { name: name() });
        }
        if KEYWORDS.contains(&new) {
            return Err(RenameError::Keyword { name: name() });
        }
        if target.kind == DeclKind::Part && new == "any" {
            return Err(RenameError::Reserved { name: name() });
        }
        if new == target.name {
            return Ok(());
        }
        if let Some(s) = self
            .symbols()
            .into_iter()
            .find(|s| s.kind == target.kind && s.name == new)
        {
            return Err(RenameError::Taken {
                kind: target.kind,
                name: name(),
                file: self.db.display_path(s.file),
            });
        }
        if target.kind == DeclKind::Part {
            if let Some((_, from)) = self.assembly_parts.iter().find(|(i, _)| i.name == new) {
                return Err(RenameError::Taken {
                    kind: DeclKind::Part,
                    name: name(),
                    file: from.display().to_string(),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::MemProvider;
    use std::path::Path;

    const LIB: &str = "tool gripper {\n  motion: pull\n  separates: [any]\n}\n\nsystem A {\n  tools: [gripper]\n}\n";
    const SPEC: &str = "import \"lib.dsm\"\n\nproduct p {\n  targets: [lid]\n  system: A\n}\n\npart lid {\n  shape: box(size: [1, 1, 1] mm)\n  kind: lid\n}\n\npart A {\n  shape: box(size: [1, 1, 1] mm)\n  at: [0, 0, 5] mm\n}\n\ncondition lid_stuck {\n  effect: stuck(lid)\n}\n\nscenario s {\n  lid_stuck: 0.5\n}\n";

    fn analysis() -> Analysis {
        let p = MemProvider::default()
            .with("lib.dsm", LIB)
            .with("spec.dsm", SPEC);
        Analysis::new(Path::new("spec.dsm"), &p)
    }

    fn offset(text: &str, needle: &str) -> u32 {
        text.find(needle).map_or(0, |i| i as u32)
    }

    #[test]
    fn names_follow_the_grammar() {
        assert!(is_identifier("_a1") && is_identifier("lid_2"));
        assert!(!is_identifier("") && !is_identifier("2lid") && !is_identifier("a-b"));
        assert!(!is_identifier("lid ") && !is_identifier("déjà"));
    }

    /// The part `lid` is renamed in its declaration, `targets:`, `stuck(..)`; the word
    /// `kind: lid` stays (a kind, not the part), and so does the system `A` when the part
    /// `A` is renamed.
    #[test]
    fn a_rename_changes_only_names_of_its_kind() {
        let a = analysis();
        let spec = a.file(Path::new("spec.dsm")).expect("loaded");
        let t = a
            .rename_target(spec, offset(SPEC, "lid {") + 1)
            .expect("a part");
        assert_eq!((t.kind, t.name.as_str()), (DeclKind::Part, "lid"));
        let spans: Vec<u32> = a
            .occurrences_of(t.kind, &t.name)
            .iter()
            .map(|o| o.span.start)
            .collect();
        assert_eq!(
            spans,
            [
                offset(SPEC, "lid]"),
                offset(SPEC, "lid {"),
                offset(SPEC, "lid)")
            ]
        );
        let part_a = a
            .rename_target(spec, offset(SPEC, "A {"))
            .expect("the part A");
        assert_eq!(part_a.kind, DeclKind::Part);
        assert_eq!(a.occurrences_of(DeclKind::Part, "A").len(), 1);
        let cond = a
            .rename_target(spec, offset(SPEC, "lid_stuck: 0.5"))
            .expect("a scenario key names a condition");
        assert_eq!(cond.kind, DeclKind::Condition);
        assert_eq!(a.occurrences_of(DeclKind::Condition, "lid_stuck").len(), 2);
    }

    #[test]
    fn new_names_are_checked() {
        let a = analysis();
        let spec = a.file(Path::new("spec.dsm")).expect("loaded");
        let t = a
            .rename_target(spec, offset(SPEC, "lid {"))
            .expect("a part");
        assert_eq!(a.check_new_name(&t, "cover"), Ok(()));
        assert_eq!(
            a.check_new_name(&t, "A").map_err(|e| e.to_string()),
            Err("a part called `A` already exists (in spec.dsm)".to_string())
        );
        assert_eq!(
            a.check_new_name(&t, "2x"),
            Err(RenameError::NotAnIdentifier { name: "2x".into() })
        );
        assert_eq!(
            a.check_new_name(&t, "tool"),
            Err(RenameError::Keyword {
                name: "tool".into()
            })
        );
        assert_eq!(
            a.check_new_name(&t, "any"),
            Err(RenameError::Reserved { name: "any".into() })
        );
        // `gripper` is a tool: a part may take its name.
        assert_eq!(a.check_new_name(&t, "gripper"), Ok(()));
        assert_eq!(
            a.rename_target(spec, offset(SPEC, "kind: lid") + 6),
            Err(RenameError::NoName)
        );
    }
}

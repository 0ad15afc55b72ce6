//! `dsmc lsp`: the language server (stdio). Open documents are checked as the user types
//! (parse, resolve, the model checks; geometry stays out of the keystroke loop), and the
//! server answers hover, definition, references, completion, outline and formatting from
//! `dsm_frontend::ide`. It never exits on a broken document: every request gets an answer.

use dsm_frontend::diagnostic::{Diagnostic, Severity};
use dsm_frontend::highlight::{Token, TokenKind};
use dsm_frontend::ide::{Analysis, InstanceDefinition};
use dsm_frontend::rename::RenameError;
use dsm_frontend::source::{FileId, Provider, World};
use dsm_grammar::ast::DeclKind;
use lsp_server::{Connection, ErrorCode, Message, Notification, Request, Response};
use lsp_types as lt;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::str::FromStr;

/// `file:///a%20b/c.dsm` -> `/a b/c.dsm`: percent-decoded as UTF-8, the host `localhost`
/// (or none) accepted, and a Windows drive (`file:///c%3A/x` or `file:///C:/x`) kept as
/// `c:/x`. Another host, or a scheme other than `file`, is not a path.
fn path_of(uri: &lt::Uri) -> Option<PathBuf> {
    let rest = uri.as_str().strip_prefix("file://")?;
    let rest = rest.strip_prefix("localhost").unwrap_or(rest);
    if !rest.starts_with('/') {
        return None;
    }
    let decoded = percent_decoded(rest)?;
    // `/c:/x` is the drive letter form; the leading slash is not part of the path.
    let b = decoded.as_bytes();
    if b.len() >= 3 && b[0] == b'/' && b[1].is_ascii_alphabetic() && b[2] == b':' {
        return Some(PathBuf::from(&decoded[1..]));
    }
    Some(PathBuf::from(decoded))
}

/// `%XX` sequences decoded; `None` when the bytes are not UTF-8 (no path the editor
/// opened), so a broken URI is refused rather than guessed.
fn percent_decoded(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%'
            && let Some(x) = s
                .get(i + 1..i + 3)
                .and_then(|h| u8::from_str_radix(h, 16).ok())
        {
            out.push(x);
            i += 3;
            continue;
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8(out).ok()
}

/// A path as a `file:` URI: every byte outside the unreserved set and `/` percent-encoded
/// (spaces, `#`, `?`, `%`, non-ASCII names), Windows separators as `/` and a drive as
/// `/C:/...`.
fn uri_of(path: &Path) -> Option<lt::Uri> {
    let mut text = path.to_string_lossy().into_owned();
    let drive =
        text.len() >= 2 && text.as_bytes()[0].is_ascii_alphabetic() && text.as_bytes()[1] == b':';
    let mut s = String::from("file://");
    if drive {
        // A Windows path: its separators are `/` in a URI (elsewhere `\\` is a name's).
        text = text.replace('\\', "/");
        s.push('/');
    }
    let b = text.as_bytes();
    for (i, &c) in b.iter().enumerate() {
        let drive_colon = drive && i == 1;
        if c.is_ascii_alphanumeric() || b"-._~/".contains(&c) || drive_colon {
            s.push(c as char);
        } else {
            s.push_str(&format!("%{c:02X}"));
        }
    }
    lt::Uri::from_str(&s).ok()
}

/// Byte offset -> LSP position (UTF-16 columns).
fn position(text: &str, offset: u32) -> lt::Position {
    let mut offset = (offset as usize).min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() as u32;
    let start = before.rfind('\n').map_or(0, |i| i + 1);
    let character = before[start..].encode_utf16().count() as u32;
    lt::Position { line, character }
}

/// LSP position -> byte offset (clamped to the text).
fn offset(text: &str, p: lt::Position) -> u32 {
    let mut line_start = 0usize;
    for _ in 0..p.line {
        match text[line_start..].find('\n') {
            Some(i) => line_start += i + 1,
            None => return text.len() as u32,
        }
    }
    let line_end = text[line_start..]
        .find('\n')
        .map_or(text.len(), |i| line_start + i);
    let mut units = 0u32;
    for (i, c) in text[line_start..line_end].char_indices() {
        if units >= p.character {
            return (line_start + i) as u32;
        }
        units += c.len_utf16() as u32;
    }
    line_end as u32
}

fn range(text: &str, span: dsm_grammar::Span) -> lt::Range {
    lt::Range {
        start: position(text, span.start),
        end: position(text, span.end),
    }
}

/// The server's state: one World holding the open buffers over the disk, so that files
/// that did not change (imports, meshes, STEP assemblies) are read and parsed once; the
/// open documents with their versions; whether their diagnostics are stale.
struct Server {
    world: World,
    open: std::collections::BTreeMap<String, (lt::Uri, Option<i32>)>,
    stale: bool,
    /// The workspace folders the editor named at initialize (where importers are looked
    /// for, and what untitled documents' imports are relative to).
    roots: Vec<PathBuf>,
    /// The stand-in paths of open untitled documents, with their URIs.
    untitled: std::collections::BTreeMap<PathBuf, lt::Uri>,
}

/// The folder untitled documents stand in when the editor named no workspace folder: one
/// that does not exist, so that their imports are reported unresolvable, never resolved
/// against the server's working directory.
const NO_FOLDER: &str = "/nonexistent-dsm-workspace";

/// What an untitled document's unresolvable import says when no workspace folder is open.
const UNTITLED_IMPORT: &str = "imports of an untitled document resolve against the workspace folder, and the editor opened none: open the folder of the files it imports, or save the document beside them";

/// At most this many `.dsm` files are read when looking for a library's importers on disk:
/// one request's work stays bounded in a large folder.
const MAX_SCANNED_FILES: usize = 400;

/// At most this many folders are listed in that search (a tree of folders without specs
/// costs no more).
const MAX_SCANNED_FOLDERS: usize = 2000;

/// Folders never looked into for importers: build output and dependencies.
const SKIPPED_FOLDERS: [&str; 2] = ["target", "node_modules"];

impl Server {
    fn analysis(&self, root: &Path) -> Analysis {
        Analysis::new(root, &self.world)
    }

    /// The path a document's URI stands for: a `file:` URI's path; for an `untitled:`
    /// document (a buffer with no file yet), a path of its own in the first workspace
    /// folder, so that its imports and meshes resolve there.
    fn path(&self, uri: &lt::Uri) -> Option<PathBuf> {
        match uri.as_str().strip_prefix("untitled:") {
            Some(name) => Some(self.untitled_path(name)),
            None => path_of(uri),
        }
    }

    /// Where an untitled document stands: `untitled:NAME` in the first workspace folder
    /// (no file of a workspace is called so in practice); with no folder, under
    /// [`NO_FOLDER`], where nothing it imports exists (its diagnostics say why).
    fn untitled_path(&self, name: &str) -> PathBuf {
        let name = format!("untitled:{}", name.replace(['/', '\\'], "_"));
        match self.roots.first() {
            Some(root) => root.join(name),
            None => Path::new(NO_FOLDER).join(name),
        }
    }

    /// The URI of a path an analysis loaded (an untitled document's own URI for its
    /// stand-in path).
    fn uri(&self, path: &Path) -> Option<lt::Uri> {
        match self.untitled.get(path) {
            Some(uri) => Some(uri.clone()),
            None => uri_of(path),
        }
    }

    /// Whether `path` is an untitled document's while the editor named no workspace
    /// folder: the case where its imports cannot resolve.
    fn untitled_without_folder(&self, path: &Path) -> bool {
        self.roots.is_empty() && self.untitled.contains_key(path)
    }

    /// The `.dsm` files that may import a library: the open documents, then the files of
    /// the workspace folders (the library's own folder when the editor named none),
    /// breadth first in name order, skipping hidden folders, `target/`, `node_modules/`
    /// and links to folders, at most [`MAX_SCANNED_FILES`] files in
    /// [`MAX_SCANNED_FOLDERS`] folders.
    fn candidates(&self, library: &Path) -> Vec<PathBuf> {
        let mut out: Vec<PathBuf> = self
            .open
            .values()
            .filter_map(|(u, _)| self.path(u))
            .collect();
        let mut folders: std::collections::VecDeque<PathBuf> = if self.roots.is_empty() {
            library
                .parent()
                .map(Path::to_path_buf)
                .into_iter()
                .collect()
        } else {
            self.roots.iter().cloned().collect()
        };
        let (mut scanned, mut visited) = (0, 0);
        while let Some(dir) = folders.pop_front() {
            visited += 1;
            if visited > MAX_SCANNED_FOLDERS {
                break;
            }
            let Ok(entries) = std::fs::read_dir(&dir) else {
                continue;
            };
            // Symbolic links to folders are not followed: a link back up is no endless walk.
            let mut entries: Vec<(PathBuf, bool)> = entries
                .filter_map(|e| {
                    let e = e.ok()?;
                    Some((e.path(), e.file_type().ok()?.is_dir()))
                })
                .collect();
            entries.sort();
            for (path, is_dir) in entries {
                let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
                let name = name.unwrap_or_default();
                if is_dir {
                    if !name.starts_with('.') && !SKIPPED_FOLDERS.contains(&name.as_str()) {
                        folders.push_back(path);
                    }
                } else if path.extension().is_some_and(|e| e == "dsm") {
                    if scanned == MAX_SCANNED_FILES {
                        return out;
                    }
                    scanned += 1;
                    out.push(path);
                }
            }
        }
        out
    }

    /// Analyses of the files that import `library` (directly or through other imports)
    /// and mention `name`: the uses of its declarations that its own analysis cannot see.
    /// Files are read through the World, so open buffers count and unchanged files are
    /// not read again.
    fn importers(&self, library: &Path, name: &str) -> Vec<Analysis> {
        let lib = self.world.canonical(library);
        let mut seen = std::collections::BTreeSet::new();
        let mut out = vec![];
        for path in self.candidates(library) {
            let canonical = self.world.canonical(&path);
            if canonical == lib || !seen.insert(canonical) {
                continue;
            }
            let Ok(text) = self.world.read(&path) else {
                continue;
            };
            if !text.contains("import") || !text.contains(name) {
                continue;
            }
            let a = self.analysis(&path);
            if a.db
                .iter()
                .any(|(_, f)| self.world.canonical(&f.path) == lib)
            {
                out.push(a);
            }
        }
        out
    }

    /// Every occurrence of the declaration of `kind` called `name` in the files of
    /// `a` and of `importers` (the declaring file's importers on disk), each place once
    /// (the shared library is in all of them), with whether it is the declaration.
    fn occurrences_everywhere(
        &self,
        a: &Analysis,
        importers: &[Analysis],
        kind: DeclKind,
        name: &str,
    ) -> Vec<(lt::Location, bool)> {
        let mut seen = std::collections::BTreeSet::new();
        let mut out = vec![];
        for an in std::iter::once(a).chain(importers.iter()) {
            for o in an.occurrences_of(kind, name) {
                let Some(loc) = self.location(an, o.file, o.span) else {
                    continue;
                };
                let key = (
                    loc.uri.as_str().to_string(),
                    loc.range.start.line,
                    loc.range.start.character,
                );
                if seen.insert(key) {
                    out.push((loc, o.is_declaration));
                }
            }
        }
        out
    }

    /// Where the name at an offset is defined: its declaration; for a part a STEP assembly
    /// provides, the STEP file at its PRODUCT entity's line (or the `assembly` string).
    fn definition(&self, a: &Analysis, file: FileId, off: u32) -> Option<lt::Location> {
        if let Some(s) = a.definition(file, off) {
            return self.location(a, s.file, s.name_span);
        }
        match a.instance_definition(file, off)? {
            InstanceDefinition::Step { path, line } => {
                let at = lt::Position {
                    line: line.saturating_sub(1) as u32,
                    character: 0,
                };
                Some(lt::Location {
                    uri: self.uri(&path)?,
                    range: lt::Range { start: at, end: at },
                })
            }
            InstanceDefinition::Assembly { file, span } => self.location(a, file, span),
        }
    }

    /// The references of the name at a position, across the analysis's files and the
    /// importers on disk of the file that declares it.
    fn references(&self, p: &lt::ReferenceParams) -> Vec<lt::Location> {
        let Some((a, file, off)) = self.at(&p.text_document_position) else {
            return vec![];
        };
        let Some(o) = a.at(file, off) else {
            return vec![];
        };
        let declared_in = a
            .symbols()
            .into_iter()
            .find(|s| s.kind == o.kind && s.name == o.name)
            .map_or(o.file, |s| s.file);
        let importers = self.importers(&a.db.get(declared_in).path, &o.name);
        self.occurrences_everywhere(&a, &importers, o.kind, &o.name)
            .into_iter()
            .filter(|(_, decl)| p.context.include_declaration || !decl)
            .map(|(l, _)| l)
            .collect()
    }

    /// The range a rename at a position would change, or why it cannot.
    fn prepare_rename(
        &self,
        p: &lt::TextDocumentPositionParams,
    ) -> Result<lt::PrepareRenameResponse, RenameError> {
        let (a, file, off) = self.at(p).ok_or(RenameError::NoName)?;
        let t = a.rename_target(file, off)?;
        Ok(lt::PrepareRenameResponse::RangeWithPlaceholder {
            range: range(&a.db.get(file).text, t.span),
            placeholder: t.name,
        })
    }

    /// The edits of a rename, by document URI in sorted order (a JSON object, so the
    /// answer is the same on every run): every occurrence in the analysis and in the
    /// declaring file's importers on disk, after the new name was checked in each.
    fn rename(&self, p: &lt::RenameParams) -> Result<serde_json::Value, RenameError> {
        let (a, file, off) = self
            .at(&p.text_document_position)
            .ok_or(RenameError::NoName)?;
        let t = a.rename_target(file, off)?;
        a.check_new_name(&t, &p.new_name)?;
        let importers = self.importers(&a.db.get(t.declared_in).path, &t.name);
        for other in &importers {
            other.check_new_name(&t, &p.new_name)?;
        }
        let mut changes: std::collections::BTreeMap<String, Vec<lt::TextEdit>> = Default::default();
        for (loc, _) in self.occurrences_everywhere(&a, &importers, t.kind, &t.name) {
            changes
                .entry(loc.uri.as_str().to_string())
                .or_default()
                .push(lt::TextEdit {
                    range: loc.range,
                    new_text: p.new_name.clone(),
                });
        }
        Ok(serde_json::json!({ "changes": changes }))
    }

    fn location(
        &self,
        a: &Analysis,
        file: FileId,
        span: dsm_grammar::Span,
    ) -> Option<lt::Location> {
        let f = a.db.get(file);
        Some(lt::Location {
            uri: self.uri(&f.path)?,
            range: range(&f.text, span),
        })
    }

    /// The diagnostics of one document, as LSP wants them.
    fn diagnostics(&self, path: &Path) -> Vec<lt::Diagnostic> {
        let a = self.analysis(path);
        let file = a.file(path);
        a.diagnostics()
            .iter()
            .map(|d: &Diagnostic| {
                // Problems in an imported file show at the top of the importer, named.
                let (r, mut message) = match &d.primary {
                    Some(l) if Some(l.loc.file) == file => (
                        range(&a.db.get(l.loc.file).text, l.loc.span),
                        d.message.clone(),
                    ),
                    Some(l) => (
                        lt::Range::default(),
                        format!("{}: {}", a.db.display_path(l.loc.file), d.message),
                    ),
                    None => (lt::Range::default(), d.message.clone()),
                };
                if d.code == "unreadable-file" && self.untitled_without_folder(path) {
                    message = UNTITLED_IMPORT.to_string();
                } else if let Some(h) = &d.hint {
                    message = format!("{message}\nhint: {h}");
                }
                lt::Diagnostic {
                    range: r,
                    severity: Some(match d.severity {
                        Severity::Error => lt::DiagnosticSeverity::ERROR,
                        Severity::Warning => lt::DiagnosticSeverity::WARNING,
                    }),
                    code: Some(lt::NumberOrString::String(d.code.to_string())),
                    source: Some("dsmc".into()),
                    message,
                    ..Default::default()
                }
            })
            .collect()
    }

    fn publish(&self, conn: &Connection, uri: lt::Uri, version: Option<i32>) {
        let Some(path) = self.path(&uri) else { return };
        let diagnostics = self.diagnostics(&path);
        send_diagnostics(conn, uri, diagnostics, version);
    }

    /// Diagnostics for every open document, once the edits queued so far are applied: a
    /// burst of keystrokes is analysed at its newest version only, and an edit to an
    /// imported file reaches its open importers.
    fn publish_stale(&mut self, conn: &Connection) {
        if !std::mem::take(&mut self.stale) {
            return;
        }
        for (uri, version) in self.open.values() {
            self.publish(conn, uri.clone(), *version);
        }
    }

    fn notify(&mut self, conn: &Connection, n: Notification) {
        match n.method.as_str() {
            "textDocument/didOpen" => {
                if let Ok(p) = serde_json::from_value::<lt::DidOpenTextDocumentParams>(n.params) {
                    let doc = p.text_document;
                    if let Some(path) = self.path(&doc.uri) {
                        if doc.uri.as_str().starts_with("untitled:") {
                            self.untitled.insert(path.clone(), doc.uri.clone());
                        }
                        self.world.set_buffer(path, doc.text);
                    }
                    self.open
                        .insert(doc.uri.as_str().to_string(), (doc.uri, Some(doc.version)));
                    self.stale = true;
                }
            }
            "textDocument/didChange" => {
                if let Ok(p) = serde_json::from_value::<lt::DidChangeTextDocumentParams>(n.params) {
                    let doc = p.text_document;
                    if let (Some(path), Some(change)) =
                        (self.path(&doc.uri), p.content_changes.into_iter().last())
                    {
                        self.world.set_buffer(path, change.text);
                    }
                    self.open
                        .insert(doc.uri.as_str().to_string(), (doc.uri, Some(doc.version)));
                    self.stale = true;
                }
            }
            "textDocument/didSave" => self.stale = true,
            "textDocument/didClose" => {
                if let Ok(p) = serde_json::from_value::<lt::DidCloseTextDocumentParams>(n.params) {
                    let uri = p.text_document.uri;
                    if let Some(path) = self.path(&uri) {
                        self.world.close_buffer(&path);
                        self.untitled.remove(&path);
                    }
                    self.open.remove(uri.as_str());
                    // A closed document keeps no diagnostics; its importers see the disk.
                    send_diagnostics(conn, uri, vec![], None);
                    self.stale = true;
                }
            }
            _ => {}
        }
    }

    /// The document and byte offset a positional request is about.
    fn at(&self, doc: &lt::TextDocumentPositionParams) -> Option<(Analysis, FileId, u32)> {
        let path = self.path(&doc.text_document.uri)?;
        let a = self.analysis(&path);
        let file = a.file(&path)?;
        let off = offset(&a.db.get(file).text, doc.position);
        Some((a, file, off))
    }

    fn request(&self, req: Request) -> Response {
        let id = req.id.clone();
        let ok = |v: serde_json::Value| Response::new_ok(id.clone(), v);
        let bad = |e: serde_json::Error| {
            Response::new_err(id.clone(), ErrorCode::InvalidParams as i32, e.to_string())
        };
        let json = |v: Option<serde_json::Value>| ok(v.unwrap_or(serde_json::Value::Null));
        // A refused rename says why: a bad new name is a bad parameter, a name that
        // cannot be renamed a failed request.
        let refused = |e: RenameError| {
            let code = match e {
                RenameError::NoName | RenameError::FromAssembly { .. } => ErrorCode::RequestFailed,
                _ => ErrorCode::InvalidParams,
            };
            Response::new_err(id.clone(), code as i32, e.to_string())
        };
        match req.method.as_str() {
            "textDocument/hover" => match serde_json::from_value::<lt::HoverParams>(req.params) {
                Ok(p) => json(
                    self.at(&p.text_document_position_params)
                        .and_then(|(a, f, o)| {
                            let text = a.hover(f, o)?;
                            serde_json::to_value(lt::Hover {
                                contents: lt::HoverContents::Markup(lt::MarkupContent {
                                    kind: lt::MarkupKind::Markdown,
                                    value: text,
                                }),
                                range: None,
                            })
                            .ok()
                        }),
                ),
                Err(e) => bad(e),
            },
            "textDocument/definition" => {
                match serde_json::from_value::<lt::GotoDefinitionParams>(req.params) {
                    Ok(p) => json(self.at(&p.text_document_position_params).and_then(
                        |(a, f, o)| serde_json::to_value(self.definition(&a, f, o)?).ok(),
                    )),
                    Err(e) => bad(e),
                }
            }
            "textDocument/references" => {
                match serde_json::from_value::<lt::ReferenceParams>(req.params) {
                    Ok(p) => json(serde_json::to_value(self.references(&p)).ok()),
                    Err(e) => bad(e),
                }
            }
            "textDocument/prepareRename" => {
                match serde_json::from_value::<lt::TextDocumentPositionParams>(req.params) {
                    Ok(p) => match self.prepare_rename(&p) {
                        Ok(r) => json(serde_json::to_value(r).ok()),
                        Err(e) => refused(e),
                    },
                    Err(e) => bad(e),
                }
            }
            "textDocument/rename" => match serde_json::from_value::<lt::RenameParams>(req.params) {
                Ok(p) => match self.rename(&p) {
                    Ok(edit) => ok(edit),
                    Err(e) => refused(e),
                },
                Err(e) => bad(e),
            },
            "textDocument/completion" => {
                match serde_json::from_value::<lt::CompletionParams>(req.params) {
                    Ok(p) => json(self.at(&p.text_document_position).map(|(a, f, o)| {
                        let items: Vec<lt::CompletionItem> = a
                            .completions_at(f, o)
                            .into_iter()
                            .map(completion_item)
                            .collect();
                        serde_json::to_value(items).unwrap_or_default()
                    })),
                    Err(e) => bad(e),
                }
            }
            "textDocument/documentSymbol" => {
                match serde_json::from_value::<lt::DocumentSymbolParams>(req.params) {
                    Ok(p) => json(self.path(&p.text_document.uri).map(|path| {
                        let a = self.analysis(&path);
                        let file = a.file(&path);
                        let text = file.map(|f| a.db.get(f).text.clone()).unwrap_or_default();
                        #[allow(deprecated)]
                        let symbols: Vec<lt::DocumentSymbol> = a
                            .symbols()
                            .into_iter()
                            .filter(|s| Some(s.file) == file)
                            .map(|s| lt::DocumentSymbol {
                                name: s.name,
                                detail: Some(s.kind.keyword().into()),
                                kind: match s.kind {
                                    dsm_grammar::ast::DeclKind::Part => lt::SymbolKind::OBJECT,
                                    dsm_grammar::ast::DeclKind::Tool => lt::SymbolKind::FUNCTION,
                                    dsm_grammar::ast::DeclKind::Condition => lt::SymbolKind::EVENT,
                                    dsm_grammar::ast::DeclKind::Product => lt::SymbolKind::MODULE,
                                    _ => lt::SymbolKind::STRUCT,
                                },
                                tags: None,
                                deprecated: None,
                                range: range(&text, s.span),
                                selection_range: range(&text, s.name_span),
                                children: None,
                            })
                            .collect();
                        serde_json::to_value(symbols).unwrap_or_default()
                    })),
                    Err(e) => bad(e),
                }
            }
            "textDocument/semanticTokens/full" => {
                match serde_json::from_value::<lt::SemanticTokensParams>(req.params) {
                    Ok(p) => json(self.path(&p.text_document.uri).and_then(|path| {
                        let a = self.analysis(&path);
                        let file = a.file(&path)?;
                        let tokens = a.semantic_tokens(file)?;
                        serde_json::to_value(lt::SemanticTokens {
                            result_id: None,
                            data: encode_tokens(&a.db.get(file).text, &tokens),
                        })
                        .ok()
                    })),
                    Err(e) => bad(e),
                }
            }
            "textDocument/formatting" => {
                match serde_json::from_value::<lt::DocumentFormattingParams>(req.params) {
                    Ok(p) => json(self.path(&p.text_document.uri).and_then(|path| {
                        let text = self.world.buffer(&path)?;
                        // A document that does not parse is left alone (its errors are shown).
                        let ast = dsm_grammar::parse(text).ok()?;
                        let formatted = dsm_grammar::format::format(&ast, text);
                        let edit = lt::TextEdit {
                            range: lt::Range {
                                start: lt::Position::default(),
                                end: position(text, text.len() as u32),
                            },
                            new_text: formatted,
                        };
                        serde_json::to_value(vec![edit]).ok()
                    })),
                    Err(e) => bad(e),
                }
            }
            other => Response::new_err(
                id.clone(),
                ErrorCode::MethodNotFound as i32,
                format!("dsmc lsp does not handle `{other}`"),
            ),
        }
    }
}

fn capabilities() -> lt::ServerCapabilities {
    lt::ServerCapabilities {
        text_document_sync: Some(lt::TextDocumentSyncCapability::Kind(
            lt::TextDocumentSyncKind::FULL,
        )),
        hover_provider: Some(lt::HoverProviderCapability::Simple(true)),
        definition_provider: Some(lt::OneOf::Left(true)),
        references_provider: Some(lt::OneOf::Left(true)),
        rename_provider: Some(lt::OneOf::Right(lt::RenameOptions {
            prepare_provider: Some(true),
            work_done_progress_options: Default::default(),
        })),
        // Completion is by context: after `:`, `[`, `(` and `,` the editor asks unprompted.
        completion_provider: Some(lt::CompletionOptions {
            trigger_characters: Some([":", "[", "(", ","].map(String::from).to_vec()),
            ..Default::default()
        }),
        document_symbol_provider: Some(lt::OneOf::Left(true)),
        document_formatting_provider: Some(lt::OneOf::Left(true)),
        semantic_tokens_provider: Some(
            lt::SemanticTokensServerCapabilities::SemanticTokensOptions(
                lt::SemanticTokensOptions {
                    legend: lt::SemanticTokensLegend {
                        token_types: TOKEN_TYPES.to_vec(),
                        token_modifiers: vec![lt::SemanticTokenModifier::DECLARATION],
                    },
                    full: Some(lt::SemanticTokensFullOptions::Bool(true)),
                    range: None,
                    work_done_progress_options: Default::default(),
                },
            ),
        ),
        ..Default::default()
    }
}

/// The legend of semantic tokens: the standard types editors' themes colour, one per
/// [`TokenKind`] (a kind of declaration each: products are namespaces, parts classes,
/// tools functions, systems structs, observers interfaces, conditions events, scenarios
/// enums; units are types, words enum members, callees macros).
const TOKEN_TYPES: [lt::SemanticTokenType; 16] = [
    lt::SemanticTokenType::KEYWORD,
    lt::SemanticTokenType::NAMESPACE,
    lt::SemanticTokenType::CLASS,
    lt::SemanticTokenType::FUNCTION,
    lt::SemanticTokenType::STRUCT,
    lt::SemanticTokenType::INTERFACE,
    lt::SemanticTokenType::EVENT,
    lt::SemanticTokenType::ENUM,
    lt::SemanticTokenType::PROPERTY,
    lt::SemanticTokenType::PARAMETER,
    lt::SemanticTokenType::STRING,
    lt::SemanticTokenType::NUMBER,
    lt::SemanticTokenType::TYPE,
    lt::SemanticTokenType::ENUM_MEMBER,
    lt::SemanticTokenType::MACRO,
    lt::SemanticTokenType::COMMENT,
];

/// The index of a token's type in [`TOKEN_TYPES`].
fn token_type(kind: TokenKind) -> u32 {
    match kind {
        TokenKind::Keyword => 0,
        TokenKind::Name(k) => match k {
            DeclKind::Product => 1,
            DeclKind::Part => 2,
            DeclKind::Tool => 3,
            DeclKind::System => 4,
            DeclKind::Observer => 5,
            DeclKind::Condition => 6,
            DeclKind::Scenario => 7,
        },
        TokenKind::Property => 8,
        TokenKind::Parameter => 9,
        TokenKind::String => 10,
        TokenKind::Number => 11,
        TokenKind::Unit => 12,
        TokenKind::Word => 13,
        TokenKind::Call => 14,
        TokenKind::Comment => 15,
    }
}

/// Tokens in the protocol's relative encoding: each one's line and start from the
/// previous token's, lengths and columns in UTF-16 units (every token is on one line).
fn encode_tokens(text: &str, tokens: &[Token]) -> Vec<lt::SemanticToken> {
    let mut out = Vec::with_capacity(tokens.len());
    let mut last = lt::Position::default();
    for t in tokens {
        let (start, end) = (position(text, t.span.start), position(text, t.span.end));
        if end.line != start.line {
            continue;
        }
        let delta_line = start.line - last.line;
        out.push(lt::SemanticToken {
            delta_line,
            delta_start: if delta_line == 0 {
                start.character - last.character
            } else {
                start.character
            },
            length: end.character - start.character,
            token_type: token_type(t.kind),
            token_modifiers_bitset: u32::from(t.declaration),
        });
        last = start;
    }
    out
}

/// `dsmc lsp` takes no options: the editor configures it through LSP.
#[derive(clap::Args)]
pub struct Args {}

impl Args {
    pub fn run(self) -> ExitCode {
        serve()
    }
}

/// The largest LSP frame the server reads (64 MiB): a spec far beyond any written by hand,
/// as JSON with its escapes. A larger frame ends the session with the figure.
const MAX_FRAME: usize = 64 << 20;

/// The longest header line of a frame (`Content-Length: ...`, `Content-Type: ...`).
const MAX_HEADER_LINE: usize = 1024;

/// Reads one frame's body, its size checked against [`MAX_FRAME`] before a byte of it is
/// allocated (lsp-server would allocate whatever `Content-Length` announces). `Ok(None)`
/// at the end of input.
fn read_frame(input: &mut impl std::io::BufRead) -> std::io::Result<Option<Vec<u8>>> {
    use std::io::{BufRead, Error, ErrorKind, Read};
    let mut size = None;
    loop {
        let mut line = Vec::new();
        let n = input
            .by_ref()
            .take(MAX_HEADER_LINE as u64)
            .read_until(b'\n', &mut line)?;
        if n == 0 {
            return Ok(None);
        }
        if !line.ends_with(b"\n") {
            return Err(Error::new(ErrorKind::InvalidData, "header line too long"));
        }
        let text = String::from_utf8_lossy(&line);
        let text = text.trim_end();
        if text.is_empty() {
            break;
        }
        if let Some((name, value)) = text.split_once(':')
            && name.trim().eq_ignore_ascii_case("Content-Length")
        {
            let n: usize = value.trim().parse().map_err(|_| {
                Error::new(
                    ErrorKind::InvalidData,
                    format!("bad Content-Length `{value}`"),
                )
            })?;
            if n > MAX_FRAME {
                return Err(Error::new(
                    ErrorKind::InvalidData,
                    format!("a frame of {n} bytes; the limit is {MAX_FRAME}"),
                ));
            }
            size = Some(n);
        }
    }
    let n = size.ok_or_else(|| Error::new(ErrorKind::InvalidData, "no Content-Length"))?;
    // Grows with the bytes that arrive, not with the size announced.
    let mut body = Vec::new();
    input.by_ref().take(n as u64).read_to_end(&mut body)?;
    if body.len() < n {
        return Err(Error::new(
            ErrorKind::UnexpectedEof,
            "the frame ended early",
        ));
    }
    Ok(Some(body))
}

/// The server's stdio transport: lsp-server's, with frames read by [`read_frame`]. Returns
/// the connection and the writer thread, which must finish before the process does; the
/// reader may still wait on stdin after `exit` and is left to end with the process.
fn stdio() -> (Connection, std::thread::JoinHandle<std::io::Result<()>>) {
    let (to_writer, from_server) = crossbeam_channel::bounded::<Message>(0);
    let writer = std::thread::spawn(move || {
        let mut out = std::io::stdout().lock();
        from_server.into_iter().try_for_each(|m| m.write(&mut out))
    });
    let (to_server, from_reader) = crossbeam_channel::bounded::<Message>(0);
    let reader = std::thread::spawn(move || {
        let mut input = std::io::stdin().lock();
        let result: std::io::Result<()> = (|| {
            while let Some(body) = read_frame(&mut input)? {
                let frame = [
                    format!("Content-Length: {}\r\n\r\n", body.len()).as_bytes(),
                    &body,
                ]
                .concat();
                // A frame that is not a JSON-RPC message (malformed, or JSON nested past
                // the parser's limit) is skipped with a note: its length was read, so the
                // next frame is found all the same, and one bad message ends no session.
                let msg = match Message::read(&mut std::io::Cursor::new(frame)) {
                    Ok(Some(msg)) => msg,
                    Ok(None) => break,
                    Err(e) => {
                        eprintln!("dsmc lsp: skipped a frame that is not a JSON-RPC message: {e}");
                        continue;
                    }
                };
                let exit = matches!(&msg, Message::Notification(n) if n.method == "exit");
                if to_server.send(msg).is_err() || exit {
                    break;
                }
            }
            Ok(())
        })();
        if let Err(e) = &result {
            eprintln!("error: dsmc lsp: {e}");
        }
        result
    });
    let conn = Connection {
        sender: to_writer,
        receiver: from_reader,
    };
    drop(reader);
    (conn, writer)
}

fn serve() -> ExitCode {
    let (conn, writer) = stdio();
    let caps = serde_json::to_value(capabilities()).unwrap_or_default();
    let init = match conn.initialize(caps) {
        Ok(init) => init,
        Err(e) => {
            eprintln!("error: dsmc lsp: {e}");
            return ExitCode::from(1);
        }
    };
    // Its own World, not the process's: the server holds editors' buffers in it.
    let mut server = Server {
        world: dsm_pipeline::disk_world(),
        open: Default::default(),
        stale: false,
        roots: workspace_roots(init),
        untitled: Default::default(),
    };
    for msg in &conn.receiver {
        match msg {
            Message::Request(req) => {
                if conn.handle_shutdown(&req).unwrap_or(true) {
                    break;
                }
                let _ = conn.sender.send(Message::Response(server.request(req)));
            }
            Message::Notification(n) => server.notify(&conn, n),
            Message::Response(_) => {}
        }
        // Edits still queued supersede the ones applied: publish when the queue is empty.
        if conn.receiver.is_empty() {
            server.publish_stale(&conn);
        }
    }
    drop(conn);
    let _ = writer.join();
    ExitCode::SUCCESS
}

/// The workspace folders of the initialize request: its `workspaceFolders`, else the
/// older `rootUri`; none when the editor opened single files.
fn workspace_roots(init: serde_json::Value) -> Vec<PathBuf> {
    let Ok(p) = serde_json::from_value::<lt::InitializeParams>(init) else {
        return vec![];
    };
    let folders: Vec<PathBuf> = p
        .workspace_folders
        .iter()
        .flatten()
        .filter_map(|f| path_of(&f.uri))
        .collect();
    #[allow(deprecated)]
    let root = p.root_uri.as_ref().and_then(path_of);
    if folders.is_empty() {
        root.into_iter().collect()
    } else {
        folders
    }
}

fn send_diagnostics(
    conn: &Connection,
    uri: lt::Uri,
    diagnostics: Vec<lt::Diagnostic>,
    version: Option<i32>,
) {
    let params = lt::PublishDiagnosticsParams {
        uri,
        diagnostics,
        version,
    };
    let _ = conn.sender.send(Message::Notification(Notification::new(
        "textDocument/publishDiagnostics".into(),
        params,
    )));
}

/// A completion in the protocol's terms; snippets keep their `$1` placeholders.
fn completion_item(item: dsm_frontend::complete::Item) -> lt::CompletionItem {
    use dsm_frontend::complete::ItemKind;
    let kind = match item.kind {
        ItemKind::Keyword => lt::CompletionItemKind::KEYWORD,
        ItemKind::Property => lt::CompletionItemKind::PROPERTY,
        ItemKind::Word => lt::CompletionItemKind::ENUM_MEMBER,
        ItemKind::Name(_) => lt::CompletionItemKind::REFERENCE,
        ItemKind::Snippet => lt::CompletionItemKind::SNIPPET,
    };
    let snippet = item.snippet.is_some();
    lt::CompletionItem {
        kind: Some(kind),
        detail: (!item.detail.is_empty()).then_some(item.detail),
        insert_text: item.snippet,
        insert_text_format: snippet.then_some(lt::InsertTextFormat::SNIPPET),
        label: item.label,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uri(s: &str) -> lt::Uri {
        lt::Uri::from_str(s).expect("a URI")
    }

    #[test]
    fn file_uris_and_paths_round_trip_whatever_the_name() {
        for p in [
            "/a b/c#1?.dsm",
            "/tmp/100%/x.dsm",
            "/home/zoë/moteur ü.dsm",
            "/plain/x.dsm",
        ] {
            let u = uri_of(Path::new(p)).expect("encodes");
            assert!(u.as_str().is_ascii(), "{}", u.as_str());
            assert_eq!(path_of(&u), Some(PathBuf::from(p)), "{}", u.as_str());
        }
    }

    #[test]
    fn localhost_drives_and_foreign_hosts() {
        assert_eq!(
            path_of(&uri("file://localhost/a/b.dsm")),
            Some(PathBuf::from("/a/b.dsm"))
        );
        assert_eq!(
            path_of(&uri("file:///c%3A/Users/x.dsm")),
            Some(PathBuf::from("c:/Users/x.dsm"))
        );
        assert_eq!(
            path_of(&uri("file:///C:/Users/x.dsm")),
            Some(PathBuf::from("C:/Users/x.dsm"))
        );
        assert_eq!(
            uri_of(Path::new("C:\\Users\\x.dsm")).map(|u| u.as_str().to_string()),
            Some("file:///C:/Users/x.dsm".into())
        );
        assert_eq!(path_of(&uri("file://server/share/x.dsm")), None);
        assert_eq!(path_of(&uri("untitled:Untitled-1")), None);
        // Not UTF-8 once decoded: refused, not guessed.
        assert_eq!(path_of(&uri("file:///a%FF.dsm")), None);
    }
}

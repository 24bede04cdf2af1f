//! Module cycles inside one crate: which top-level modules refer to which
//! through `crate::`, `super::` and `self::` paths, and the strongly
//! connected components of that graph.
//!
//! A cycle between top-level modules means neither can move into a crate
//! of its own without the other. Test code counts, `#[cfg(test)]` blocks
//! and `tests.rs` files alike: a test that reaches into a sibling module
//! ties the two together as firmly as the code under test does.
//!
//! The scan is textual (a small Rust lexer, no type resolution), so it
//! sees only paths spelled out from `crate`, `super` or `self`: a name
//! used through a root re-export (`crate::Error` from `pub use
//! error::Error`) is not followed back to its module.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::Path;

/// One lexical token; string, char and number literals and comments are
/// dropped, since a path inside them is not a reference.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Tok {
    Ident(String),
    /// `::`
    PathSep,
    Punct(char),
}

fn is_ident_start(c: char) -> bool {
    c == '_' || c.is_alphabetic()
}

fn is_ident_continue(c: char) -> bool {
    c == '_' || c.is_alphanumeric()
}

/// Skips a quoted string whose opening `"` is at `i`; returns the index
/// after the closing quote.
fn skip_string(s: &[char], mut i: usize) -> usize {
    i += 1;
    while i < s.len() {
        match s[i] {
            '\\' => i += 2,
            '"' => return i + 1,
            _ => i += 1,
        }
    }
    i
}

/// Skips a raw string whose `r` is at `i` (`r"…"`, `r#"…"#`, …), or
/// returns `None` when `i` does not start one.
fn skip_raw_string(s: &[char], i: usize) -> Option<usize> {
    let mut j = i + 1;
    let mut hashes = 0;
    while s.get(j) == Some(&'#') {
        hashes += 1;
        j += 1;
    }
    if s.get(j) != Some(&'"') {
        return None;
    }
    j += 1;
    while j < s.len() {
        if s[j] == '"' && (1..=hashes).all(|k| s.get(j + k) == Some(&'#')) {
            return Some(j + 1 + hashes);
        }
        j += 1;
    }
    Some(j)
}

/// Skips a char literal or a lifetime whose `'` is at `i`.
fn skip_quote(s: &[char], i: usize) -> usize {
    match (s.get(i + 1), s.get(i + 2)) {
        (Some('\\'), _) => {
            // Past the backslash and the escaped char, which may itself be
            // a quote: `'\''`.
            let mut j = i + 3;
            while j < s.len() && s[j] != '\'' {
                j += 1;
            }
            j + 1
        }
        (Some(_), Some('\'')) => i + 3,
        _ => {
            let mut j = i + 1;
            while j < s.len() && is_ident_continue(s[j]) {
                j += 1;
            }
            j
        }
    }
}

fn tokenize(src: &str) -> Vec<Tok> {
    let s: Vec<char> = src.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < s.len() {
        let c = s[i];
        let next = s.get(i + 1).copied();
        if c.is_whitespace() {
            i += 1;
        } else if c == '/' && next == Some('/') {
            while i < s.len() && s[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            // Block comments nest in Rust.
            let mut depth = 0usize;
            while i < s.len() {
                if s[i] == '/' && s.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                } else if s[i] == '*' && s.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
        } else if c == '"' {
            i = skip_string(&s, i);
        } else if c == '\'' {
            i = skip_quote(&s, i);
        } else if c.is_ascii_digit() {
            while i < s.len() && is_ident_continue(s[i]) {
                i += 1;
            }
        } else if is_ident_start(c) {
            let start = i;
            while i < s.len() && is_ident_continue(s[i]) {
                i += 1;
            }
            let word: String = s[start..i].iter().collect();
            let after = s.get(i).copied();
            match (word.as_str(), after) {
                ("b" | "c", Some('"')) => i = skip_string(&s, i),
                ("b", Some('\'')) => i = skip_quote(&s, i),
                ("r" | "br" | "cr", Some('"' | '#')) => match skip_raw_string(&s, i - 1) {
                    Some(end) => i = end,
                    None if word == "r" => {
                        // `r#ident`: a raw identifier.
                        let from = i + 1;
                        let mut j = from;
                        while j < s.len() && is_ident_continue(s[j]) {
                            j += 1;
                        }
                        out.push(Tok::Ident(s[from..j].iter().collect()));
                        i = j;
                    }
                    None => out.push(Tok::Ident(word)),
                },
                _ => out.push(Tok::Ident(word)),
            }
        } else if c == ':' && next == Some(':') {
            out.push(Tok::PathSep);
            i += 2;
        } else {
            out.push(Tok::Punct(c));
            i += 1;
        }
    }
    out
}

fn ident(toks: &[Tok], i: usize) -> Option<&str> {
    match toks.get(i) {
        Some(Tok::Ident(s)) => Some(s),
        _ => None,
    }
}

/// Expands the use tree starting at `*pos` into full paths, each prefixed
/// by `prefix`: `a::{b, c::{self, d as e}, *}` gives `a::b`, `a::c::self`,
/// `a::c::d` and `a`. A leading `::` becomes a `::` segment, which no
/// resolution accepts. `None` when the tokens are not a use tree (the
/// `use<'a>` bound, say).
fn use_tree(
    toks: &[Tok],
    pos: &mut usize,
    prefix: Vec<String>,
    out: &mut Vec<Vec<String>>,
) -> Option<()> {
    let mut path = prefix;
    if toks.get(*pos) == Some(&Tok::PathSep) {
        path.push("::".to_owned());
        *pos += 1;
    }
    loop {
        match toks.get(*pos)? {
            Tok::Punct('{') => {
                *pos += 1;
                loop {
                    if toks.get(*pos) == Some(&Tok::Punct('}')) {
                        *pos += 1;
                        return Some(());
                    }
                    use_tree(toks, pos, path.clone(), out)?;
                    match toks.get(*pos)? {
                        Tok::Punct(',') => *pos += 1,
                        Tok::Punct('}') => {}
                        _ => return None,
                    }
                }
            }
            Tok::Punct('*') => {
                *pos += 1;
                out.push(path);
                return Some(());
            }
            Tok::Ident(name) => {
                path.push(name.clone());
                *pos += 1;
                if toks.get(*pos) == Some(&Tok::PathSep) {
                    *pos += 1;
                    continue;
                }
                if ident(toks, *pos) == Some("as") {
                    *pos += 2;
                }
                out.push(path);
                return Some(());
            }
            _ => return None,
        }
    }
}

/// The absolute module path that `path`, written in module `here`, names;
/// `None` unless it starts from `crate`, `super` or `self` and stays inside
/// the crate.
fn resolve(here: &[String], path: &[String]) -> Option<Vec<String>> {
    let (first, rest) = path.split_first()?;
    let mut abs = match first.as_str() {
        "crate" => Vec::new(),
        "self" => here.to_vec(),
        "super" => {
            let mut up = here.to_vec();
            up.pop()?;
            up
        }
        _ => return None,
    };
    for seg in rest {
        match seg.as_str() {
            "super" => {
                abs.pop()?;
            }
            "self" => {}
            other => abs.push(other.to_owned()),
        }
    }
    Some(abs)
}

/// A path written in module `from` that names `to` (both absolute).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reference {
    pub from: Vec<String>,
    pub to: Vec<String>,
}

/// What one source file contributes: the inline modules it declares and
/// the crate-internal paths it writes.
#[derive(Debug, Default)]
pub struct FileScan {
    /// Absolute paths of `mod name { … }` blocks.
    pub inline_modules: Vec<Vec<String>>,
    pub references: Vec<Reference>,
}

/// Scans one file whose module path is `module`.
pub fn scan(src: &str, module: &[String]) -> FileScan {
    let toks = tokenize(src);
    let mut scan = FileScan::default();
    // Inline modules open here, each with the brace depth its body is at.
    let mut inline: Vec<(String, usize)> = Vec::new();
    let mut depth = 0usize;
    let here = |inline: &[(String, usize)]| -> Vec<String> {
        module
            .iter()
            .cloned()
            .chain(inline.iter().map(|(n, _)| n.clone()))
            .collect()
    };
    let mut i = 0;
    while i < toks.len() {
        match &toks[i] {
            Tok::Ident(kw) if kw == "use" => {
                let mut pos = i + 1;
                let mut paths = Vec::new();
                if use_tree(&toks, &mut pos, Vec::new(), &mut paths).is_some() {
                    let from = here(&inline);
                    for p in paths {
                        if let Some(to) = resolve(&from, &p) {
                            scan.references.push(Reference {
                                from: from.clone(),
                                to,
                            });
                        }
                    }
                    i = pos;
                } else {
                    i += 1;
                }
            }
            Tok::Ident(kw)
                if kw == "mod"
                    && toks.get(i + 2) == Some(&Tok::Punct('{'))
                    && ident(&toks, i + 1).is_some() =>
            {
                let name = ident(&toks, i + 1).unwrap_or_default().to_owned();
                depth += 1;
                inline.push((name, depth));
                scan.inline_modules.push(here(&inline));
                i += 3;
            }
            Tok::Ident(kw)
                if matches!(kw.as_str(), "crate" | "super" | "self")
                    && toks.get(i + 1) == Some(&Tok::PathSep)
                    && (i == 0 || toks[i - 1] != Tok::PathSep) =>
            {
                let mut path = vec![kw.clone()];
                let mut j = i + 1;
                while toks.get(j) == Some(&Tok::PathSep) {
                    let Some(seg) = ident(&toks, j + 1) else {
                        break;
                    };
                    path.push(seg.to_owned());
                    j += 2;
                }
                let from = here(&inline);
                if let Some(to) = resolve(&from, &path) {
                    scan.references.push(Reference { from, to });
                }
                i = j;
            }
            Tok::Punct('{') => {
                depth += 1;
                i += 1;
            }
            Tok::Punct('}') => {
                if inline.last().is_some_and(|(_, d)| *d == depth) {
                    inline.pop();
                }
                depth = depth.saturating_sub(1);
                i += 1;
            }
            _ => i += 1,
        }
    }
    scan
}

/// The module path of a source file, from its path relative to the
/// crate's `src/`: `lib.rs` and `main.rs` are the root, `foo.rs` and
/// `foo/mod.rs` are `foo`, `foo/bar.rs` is `foo::bar`. `None` for a file
/// that is not Rust source.
pub fn module_path(rel: &Path) -> Option<Vec<String>> {
    if rel.extension()? != "rs" {
        return None;
    }
    let mut segs: Vec<String> = rel
        .with_extension("")
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if segs.len() == 1 && (segs[0] == "lib" || segs[0] == "main") {
        return Some(Vec::new());
    }
    if segs.last().map(String::as_str) == Some("mod") {
        segs.pop();
    }
    Some(segs)
}

/// Strongly connected components with more than one node, each sorted,
/// in order of their smallest node (Tarjan's algorithm).
pub fn cycles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct Tarjan<'g> {
        graph: &'g BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'g str, usize>,
        low: BTreeMap<&'g str, usize>,
        stack: Vec<&'g str>,
        on_stack: BTreeSet<&'g str>,
        found: Vec<Vec<String>>,
    }
    impl<'g> Tarjan<'g> {
        fn visit(&mut self, v: &'g str) {
            let n = self.index.len();
            self.index.insert(v, n);
            self.low.insert(v, n);
            self.stack.push(v);
            self.on_stack.insert(v);
            for w in self.graph.get(v).into_iter().flatten() {
                let w = w.as_str();
                if !self.index.contains_key(w) {
                    self.visit(w);
                    let lw = self.low[w];
                    let lv = self.low[v];
                    self.low.insert(v, lv.min(lw));
                } else if self.on_stack.contains(w) {
                    let iw = self.index[w];
                    let lv = self.low[v];
                    self.low.insert(v, lv.min(iw));
                }
            }
            if self.low[v] == self.index[v] {
                let mut component = Vec::new();
                while let Some(w) = self.stack.pop() {
                    self.on_stack.remove(w);
                    component.push(w.to_owned());
                    if w == v {
                        break;
                    }
                }
                if component.len() > 1 {
                    component.sort();
                    self.found.push(component);
                }
            }
        }
    }
    let mut t = Tarjan {
        graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on_stack: BTreeSet::new(),
        found: Vec::new(),
    };
    // Nodes only ever pointed at are still nodes.
    let nodes: BTreeSet<&str> = graph
        .iter()
        .flat_map(|(k, vs)| std::iter::once(k.as_str()).chain(vs.iter().map(String::as_str)))
        .collect();
    for v in nodes {
        if !t.index.contains_key(v) {
            t.visit(v);
        }
    }
    t.found.sort();
    t.found
}

/// A closed walk through every module of a strongly connected component,
/// from its first module and back, each step a real reference: always
/// heading for the nearest module not yet passed.
pub fn walk(graph: &BTreeMap<String, BTreeSet<String>>, component: &[String]) -> Vec<String> {
    let inside: BTreeSet<&str> = component.iter().map(String::as_str).collect();
    // The shortest walk of at least one step from `from` to a module
    // that `to` accepts, without `from` itself.
    let shortest = |from: &str, to: &dyn Fn(&str) -> bool| -> Option<Vec<String>> {
        let mut came: BTreeMap<&str, &str> = BTreeMap::new();
        let mut queue = VecDeque::from([from]);
        while let Some(v) = queue.pop_front() {
            for w in graph.get(v).into_iter().flatten().map(String::as_str) {
                if !inside.contains(w) || w == from || came.contains_key(w) {
                    continue;
                }
                came.insert(w, v);
                if to(w) {
                    let mut path = vec![w.to_owned()];
                    let mut at = w;
                    while let Some(&p) = came.get(at) {
                        if p == from {
                            break;
                        }
                        path.push(p.to_owned());
                        at = p;
                    }
                    path.reverse();
                    return Some(path);
                }
                queue.push_back(w);
            }
        }
        None
    };
    let Some(start) = component.first() else {
        return Vec::new();
    };
    let mut seen: BTreeSet<String> = BTreeSet::from([start.clone()]);
    let mut out = vec![start.clone()];
    while seen.len() < component.len() {
        let at = out.last().cloned().unwrap_or_default();
        let Some(path) = shortest(&at, &|w| !seen.contains(w)) else {
            break;
        };
        seen.extend(path.iter().cloned());
        out.extend(path);
    }
    let at = out.last().cloned().unwrap_or_default();
    if let Some(path) = shortest(&at, &|w| w == start) {
        out.extend(path);
    }
    out
}

/// The graph between the top-level modules of one crate whose source
/// folder is `src`: an edge `a → b` when code in `a` (or below it) names
/// `b` (or something below it).
///
/// A package's library and binary share `src/` and so one graph. That
/// finds no false cycle: a module's references hold in every crate that
/// compiles it, and each module it names must be in that crate too, so a
/// cycle in the shared graph lies wholly inside one crate.
pub fn crate_graph(src: &Path) -> Result<BTreeMap<String, BTreeSet<String>>, String> {
    let mut files = Vec::new();
    collect_rs(src, &mut files)?;
    let mut scans = Vec::new();
    let mut top: BTreeSet<String> = BTreeSet::new();
    for file in files {
        let rel = file.strip_prefix(src).unwrap_or(&file);
        let Some(module) = module_path(rel) else {
            continue;
        };
        let text = std::fs::read_to_string(&file)
            .map_err(|e| format!("cannot read {}: {e}", file.display()))?;
        let scan = scan(&text, &module);
        top.extend(module.first().cloned());
        top.extend(
            scan.inline_modules
                .iter()
                .filter_map(|m| m.first().cloned()),
        );
        scans.push(scan);
    }
    let mut graph: BTreeMap<String, BTreeSet<String>> =
        top.iter().map(|m| (m.clone(), BTreeSet::new())).collect();
    for r in scans.iter().flat_map(|s| &s.references) {
        let (Some(from), Some(to)) = (r.from.first(), r.to.first()) else {
            continue;
        };
        if from != to && top.contains(to) {
            graph.entry(from.clone()).or_default().insert(to.clone());
        }
    }
    Ok(graph)
}

fn collect_rs(dir: &Path, out: &mut Vec<std::path::PathBuf>) -> Result<(), String> {
    let entries =
        std::fs::read_dir(dir).map_err(|e| format!("cannot read {}: {e}", dir.display()))?;
    let mut paths: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    paths.sort();
    for p in paths {
        if p.is_dir() {
            collect_rs(&p, out)?;
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(s: &str) -> Vec<String> {
        if s.is_empty() {
            Vec::new()
        } else {
            s.split("::").map(str::to_owned).collect()
        }
    }

    fn targets(src: &str, module: &str) -> Vec<String> {
        scan(src, &v(module))
            .references
            .into_iter()
            .map(|r| r.to.join("::"))
            .collect()
    }

    #[test]
    fn use_groups_expand_nested_braces_self_and_renames() {
        let src = "use crate::{\n    caps::{self, clocks::Clock as C},\n    grants,\n    plugin::{Plugin, reload::{Watch, *}},\n    self as root,\n};\n";
        assert_eq!(
            targets(src, "skills"),
            [
                "caps",
                "caps::clocks::Clock",
                "grants",
                "plugin::Plugin",
                "plugin::reload::Watch",
                "plugin::reload",
                "",
            ]
        );
    }

    #[test]
    fn use_trees_resolve_super_and_self_from_the_module() {
        let src = "use super::{super::world::World, sibling};\nuse self::inner::X;\n";
        assert_eq!(
            targets(src, "caps::state"),
            ["world::World", "caps::sibling", "caps::state::inner::X"]
        );
        // `super` above the root leaves the crate.
        assert!(targets("use super::x;", "").is_empty());
    }

    #[test]
    fn use_trees_of_other_crates_and_use_bounds_are_not_references() {
        let src = "use std::{fmt, io};\nuse ::crate_name::x;\nfn f() -> impl Sized + use<> {}\nuse momastage_ssg::{self};\n";
        assert!(targets(src, "a").is_empty());
    }

    #[test]
    fn inline_paths_are_references() {
        let src = "fn f() { crate::world::render::draw(super::super::x::Y::<u8>::new()); let _ = self::z; }";
        assert_eq!(
            targets(src, "a::b"),
            ["world::render::draw", "x::Y", "a::b::z"]
        );
    }

    #[test]
    fn comments_strings_and_chars_hide_paths() {
        let src = r##"
            // crate::a
            /* crate::b /* nested crate::c */ crate::d */
            /// crate::e
            const S: &str = "crate::f \" crate::g";
            const R: &str = r#"crate::h "# ;
            const B: &[u8] = b"crate::i";
            const Q: char = '"';
            const P: char = '\'';
            fn l<'a>(x: &'a str) -> &'a str { crate::real::x(x) }
        "##;
        assert_eq!(targets(src, "m"), ["real::x"]);
    }

    #[test]
    fn inline_modules_deepen_super_and_end_at_their_brace() {
        let src = "mod tests { use super::helper; fn f() { if true {} } }\nuse super::after;";
        let s = scan(src, &v("caps"));
        assert_eq!(s.inline_modules, [v("caps::tests")]);
        let refs: Vec<(String, String)> = s
            .references
            .iter()
            .map(|r| (r.from.join("::"), r.to.join("::")))
            .collect();
        assert_eq!(
            refs,
            [
                ("caps::tests".into(), "caps::helper".into()),
                ("caps".into(), "after".into()),
            ]
        );
    }

    #[test]
    fn raw_identifiers_are_identifiers() {
        assert_eq!(targets("use crate::r#type::X;", "a"), ["type::X"]);
    }

    #[test]
    fn files_map_to_module_paths() {
        let m = |p: &str| module_path(Path::new(p)).map(|m| m.join("::"));
        assert_eq!(m("lib.rs").as_deref(), Some(""));
        assert_eq!(m("main.rs").as_deref(), Some(""));
        assert_eq!(m("caps.rs").as_deref(), Some("caps"));
        assert_eq!(m("caps/mod.rs").as_deref(), Some("caps"));
        assert_eq!(m("caps/clocks.rs").as_deref(), Some("caps::clocks"));
        assert_eq!(m("caps/clocks/mod.rs").as_deref(), Some("caps::clocks"));
        assert_eq!(m("caps/lib.rs").as_deref(), Some("caps::lib"));
        assert_eq!(m("protocol/tests.rs").as_deref(), Some("protocol::tests"));
        assert_eq!(m("bundled-grants.toml"), None);
    }

    fn graph(edges: &[(&str, &str)]) -> BTreeMap<String, BTreeSet<String>> {
        let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (a, b) in edges {
            g.entry((*a).to_owned())
                .or_default()
                .insert((*b).to_owned());
        }
        g
    }

    #[test]
    fn components_with_more_than_one_module_are_cycles() {
        let g = graph(&[
            ("caps", "grants"),
            ("grants", "plugin"),
            ("plugin", "caps"),
            ("plugin", "config"),
            ("world", "render"),
            ("render", "world"),
            ("render", "report"),
            ("db", "db"),
        ]);
        assert_eq!(cycles(&g), [v("caps::grants::plugin"), v("render::world")]);
        assert!(cycles(&graph(&[("a", "b"), ("b", "c")])).is_empty());
    }

    #[test]
    fn walks_pass_every_module_of_a_component_and_return() {
        let g = graph(&[
            ("caps", "grants"),
            ("grants", "plugin"),
            ("plugin", "caps"),
            ("caps", "skills"),
            ("skills", "caps"),
        ]);
        let c = v("caps::grants::plugin::skills");
        assert_eq!(
            walk(&g, &c),
            ["caps", "grants", "plugin", "caps", "skills", "caps"]
        );
        let g = graph(&[("render", "world"), ("world", "render")]);
        assert_eq!(walk(&g, &v("render::world")), ["render", "world", "render"]);
    }
}

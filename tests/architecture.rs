//! The architecture test: data flows one way through homer's modules, and this keeps it so.
//!
//! It reads every `src/` file's `use` declarations and `crate::`/`super::`/`homer::` paths
//! (comments and test-only code left out), resolves each to the module file it names, and fails
//! on
//! - an import circle between files (A uses B and B, directly or through others, uses A; a child
//!   using its parent's items is not an edge, the parent is the child's face),
//! - an import circle between top-level folders (`image`, `geometry`, `train`, ..., and the
//!   binary's `cli`),
//! - an import that runs against the layer order written in `src/lib.rs`'s `//!` note (a folder
//!   may import only from its own layer or a lower one).
//!
//! A plain text scan rather than `syn`: the crate's own style (one `use` tree per statement,
//! paths spelled from `crate`, `super` or `homer`) is all it has to read, and the test must
//! build in seconds. The parser is checked on a planted tree below, so a broken scan fails too.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A module: which crate it is in (`lib` or `bin`) and its path inside it.
type Module = (&'static str, Vec<String>);

struct Tree {
    /// Module → the file's text (with comments and test code removed).
    sources: BTreeMap<Module, String>,
}

impl Tree {
    /// Reads `root` (a `src/` folder): the library from `lib.rs`, the binary from `main.rs`.
    fn read(root: &Path) -> Self {
        let mut files = Vec::new();
        collect_rs(root, &mut files);
        let texts: BTreeMap<PathBuf, String> = files
            .into_iter()
            .map(|p| {
                let text = std::fs::read_to_string(&p).unwrap();
                (p, text)
            })
            .collect();
        Self::from_files(root, &texts)
    }

    fn from_files(root: &Path, texts: &BTreeMap<PathBuf, String>) -> Self {
        let test_only = test_only_files(texts);
        let mut sources = BTreeMap::new();
        for (path, text) in texts {
            if test_only.contains(path) {
                continue;
            }
            sources.insert(module_of(root, path), strip(text));
        }
        Self { sources }
    }

    /// Every import edge between distinct modules (child → ancestor edges left out).
    fn edges(&self) -> BTreeMap<Module, BTreeSet<Module>> {
        let mut edges: BTreeMap<Module, BTreeSet<Module>> = BTreeMap::new();
        for (module, text) in &self.sources {
            let targets = edges.entry(module.clone()).or_default();
            for path in paths_in(text) {
                let Some(target) = self.resolve(module, &path) else {
                    continue;
                };
                let is_ancestor =
                    target.0 == module.0 && module.1.starts_with(&target.1) && target != *module;
                if target != *module && !is_ancestor {
                    targets.insert(target);
                }
            }
        }
        edges
    }

    /// The module a path (`crate::a::b::Item`, `super::x`, `homer::a`) names: the longest prefix
    /// that is a module.
    fn resolve(&self, from: &Module, path: &[String]) -> Option<Module> {
        let (krate, mut base, rest): (&'static str, Vec<String>, &[String]) =
            match path.first()?.as_str() {
                "crate" => (from.0, Vec::new(), &path[1..]),
                "homer" if from.0 == "bin" => ("lib", Vec::new(), &path[1..]),
                "super" | "self" => {
                    let mut base = from.1.clone();
                    let mut i = 0;
                    while i < path.len() && (path[i] == "super" || path[i] == "self") {
                        if path[i] == "super" {
                            base.pop();
                        }
                        i += 1;
                    }
                    (from.0, base, &path[i..])
                }
                _ => return None,
            };
        let start = base.len();
        base.extend(rest.iter().cloned());
        (start..=base.len())
            .rev()
            .map(|n| (krate, base[..n].to_vec()))
            .find(|m| self.sources.contains_key(m))
    }
}

fn collect_rs(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            collect_rs(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// `src/a/b.rs` and `src/a/b/mod.rs` → `a::b` of the library; `main.rs` and `cli/` → the binary.
fn module_of(root: &Path, path: &Path) -> Module {
    let rel = path.strip_prefix(root).unwrap().with_extension("");
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let krate = if parts.first().is_some_and(|p| p == "main" || p == "cli") {
        "bin"
    } else {
        "lib"
    };
    if parts
        .last()
        .is_some_and(|p| p == "mod" || p == "lib" || p == "main")
    {
        parts.pop();
    }
    (krate, parts)
}

/// Files declared only for tests (`#[cfg(test)] mod x;`, `#[cfg(all(test, ...))] mod x;`).
fn test_only_files(texts: &BTreeMap<PathBuf, String>) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    for (path, text) in texts {
        let lines: Vec<&str> = text.lines().map(str::trim).collect();
        for (i, line) in lines.iter().enumerate() {
            let Some(name) = declared_module(line) else {
                continue;
            };
            let gated = i > 0 && {
                let attr = lines[i - 1];
                attr.starts_with("#[cfg(test)]") || attr.starts_with("#[cfg(all(test")
            };
            if !gated {
                continue;
            }
            let dir = match path.file_stem().and_then(|s| s.to_str()) {
                Some("mod" | "lib" | "main") => path.parent().unwrap().to_path_buf(),
                _ => path.with_extension(""),
            };
            out.insert(dir.join(format!("{name}.rs")));
            out.insert(dir.join(name).join("mod.rs"));
        }
    }
    out
}

/// `mod x;` / `pub mod x;` / `pub(crate) mod x;` → `x`.
fn declared_module(line: &str) -> Option<&str> {
    let rest = line
        .strip_prefix("pub(crate) ")
        .or_else(|| line.strip_prefix("pub "))
        .unwrap_or(line);
    let name = rest.strip_prefix("mod ")?.strip_suffix(';')?;
    Some(name.trim())
}

/// The text without comments, string or character literals, or `#[cfg(test)] mod x { ... }`
/// blocks.
fn strip(text: &str) -> String {
    let chars: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let next = chars.get(i + 1).copied();
        let ident_before = i > 0 && (chars[i - 1].is_alphanumeric() || chars[i - 1] == '_');
        if c == '/' && next == Some('/') {
            while i < chars.len() && chars[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            i += 2;
            while i + 1 < chars.len() && !(chars[i] == '*' && chars[i + 1] == '/') {
                i += 1;
            }
            i += 2;
        } else if c == 'r' && !ident_before && matches!(next, Some('"' | '#')) {
            // A raw string: r"..." or r#"..."#, ended by a quote and as many hashes.
            let mut j = i + 1;
            let mut hashes = 0;
            while chars.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            if chars.get(j) != Some(&'"') {
                out.push(c);
                i += 1;
                continue;
            }
            j += 1;
            while j < chars.len() {
                if chars[j] == '"' && (1..=hashes).all(|k| chars.get(j + k) == Some(&'#')) {
                    j += 1 + hashes;
                    break;
                }
                j += 1;
            }
            out.push_str("\"\"");
            i = j;
        } else if c == '"' {
            i += 1;
            while i < chars.len() && chars[i] != '"' {
                i += if chars[i] == '\\' { 2 } else { 1 };
            }
            i += 1;
            out.push_str("\"\"");
        } else if c == '\'' && next == Some('\\') {
            // An escaped character literal: '\n', '\'', '\u{..}'.
            i += 2;
            while i < chars.len() && chars[i] != '\'' {
                i += 1;
            }
            i += 1;
        } else if c == '\'' && chars.get(i + 2) == Some(&'\'') {
            i += 3;
        } else {
            out.push(c);
            i += 1;
        }
    }
    remove_test_blocks(&out)
}

/// Drops every `#[cfg(test)]` (or `cfg(all(test, ..))`) item written as `mod name { ... }`.
fn remove_test_blocks(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    loop {
        let next = ["#[cfg(test)]", "#[cfg(all(test"]
            .iter()
            .filter_map(|m| rest.find(m))
            .min();
        let Some(at) = next else {
            out.push_str(rest);
            return out;
        };
        out.push_str(&rest[..at]);
        let after = &rest[at..];
        let attr_end = after.find(']').map(|i| i + 1).unwrap_or(after.len());
        let item = after[attr_end..].trim_start();
        let is_mod_block = item.starts_with("mod ")
            && item
                .find(['{', ';'])
                .is_some_and(|i| item.as_bytes()[i] == b'{');
        if !is_mod_block {
            out.push_str(&after[..attr_end]);
            rest = &after[attr_end..];
            continue;
        }
        let open = after.find('{').unwrap();
        let mut depth = 0usize;
        let mut end = after.len();
        for (i, c) in after[open..].char_indices() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = open + i + 1;
                        break;
                    }
                }
                _ => {}
            }
        }
        rest = &after[end..];
    }
}

/// Every path a file names from `crate`, `super`, `self` (in `use`) or `homer`, as segments.
fn paths_in(text: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    // `use` trees, expanded.
    let mut rest = text;
    while let Some(at) = find_word(rest, "use") {
        let after = &rest[at + 3..];
        let Some(end) = after.find(';') else { break };
        for path in expand_tree(after[..end].trim()) {
            out.push(path);
        }
        rest = &after[end..];
    }
    // Paths written inline.
    let bytes = text.as_bytes();
    for root in ["crate::", "super::", "homer::"] {
        let mut from = 0;
        while let Some(i) = text[from..].find(root) {
            let start = from + i;
            from = start + root.len();
            if start > 0 && (bytes[start - 1].is_ascii_alphanumeric() || bytes[start - 1] == b'_') {
                continue;
            }
            let end = text[start..]
                .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == ':'))
                .map(|e| start + e)
                .unwrap_or(text.len());
            let segments: Vec<String> = text[start..end]
                .split("::")
                .filter(|s| !s.is_empty())
                .map(str::to_string)
                .collect();
            out.push(segments);
        }
    }
    out
}

fn find_word(text: &str, word: &str) -> Option<usize> {
    let bytes = text.as_bytes();
    let mut from = 0;
    while let Some(i) = text[from..].find(word) {
        let at = from + i;
        let before_ok =
            at == 0 || !(bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_');
        let after = bytes.get(at + word.len()).copied();
        if before_ok && after.is_some_and(|b| b == b' ' || b == b'\n') {
            return Some(at);
        }
        from = at + word.len();
    }
    None
}

/// `a::{b, c::{d as e}}` → [[a, b], [a, c, d]].
fn expand_tree(tree: &str) -> Vec<Vec<String>> {
    let tree = tree.split_whitespace().collect::<Vec<_>>().join(" ");
    let mut out = Vec::new();
    expand_into(&tree, &mut Vec::new(), &mut out);
    out
}

fn segments(path: &str) -> impl Iterator<Item = String> + '_ {
    path.split("::")
        .map(str::trim)
        .filter(|s| !s.is_empty() && *s != "*")
        .map(str::to_string)
}

fn expand_into(tree: &str, prefix: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    let tree = tree.trim();
    let Some(open) = tree.find('{') else {
        let path = tree.split(" as ").next().unwrap_or(tree);
        let mut full = prefix.clone();
        full.extend(segments(path));
        out.push(full);
        return;
    };
    let head: Vec<String> = segments(&tree[..open]).collect();
    let body = &tree[open + 1..tree.rfind('}').unwrap_or(tree.len())];
    let n = prefix.len();
    prefix.extend(head);
    let mut depth = 0;
    let mut start = 0;
    for (i, c) in body.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                let part = body[start..i].trim();
                if part == "self" {
                    out.push(prefix.clone());
                } else if !part.is_empty() {
                    expand_into(part, prefix, out);
                }
                start = i + 1;
            }
            _ => {}
        }
    }
    let part = body[start..].trim();
    if !part.is_empty() {
        if part == "self" {
            out.push(prefix.clone());
        } else {
            expand_into(part, prefix, out);
        }
    }
    prefix.truncate(n);
}

/// Strongly connected components with more than one member (the circles).
fn circles<N: Ord + Clone>(edges: &BTreeMap<N, BTreeSet<N>>) -> Vec<Vec<N>> {
    // Kosaraju: order by finish time, then walk the reversed graph.
    let nodes: BTreeSet<N> = edges
        .iter()
        .flat_map(|(a, bs)| std::iter::once(a.clone()).chain(bs.iter().cloned()))
        .collect();
    let mut seen = BTreeSet::new();
    let mut order = Vec::new();
    for n in &nodes {
        if seen.contains(n) {
            continue;
        }
        let mut stack = vec![(n.clone(), false)];
        while let Some((v, done)) = stack.pop() {
            if done {
                order.push(v);
                continue;
            }
            if !seen.insert(v.clone()) {
                continue;
            }
            stack.push((v.clone(), true));
            for w in edges.get(&v).into_iter().flatten() {
                if !seen.contains(w) {
                    stack.push((w.clone(), false));
                }
            }
        }
    }
    let mut reversed: BTreeMap<N, BTreeSet<N>> = BTreeMap::new();
    for (a, bs) in edges {
        for b in bs {
            reversed.entry(b.clone()).or_default().insert(a.clone());
        }
    }
    let mut assigned = BTreeSet::new();
    let mut out = Vec::new();
    for n in order.into_iter().rev() {
        if assigned.contains(&n) {
            continue;
        }
        let mut component = Vec::new();
        let mut stack = vec![n];
        while let Some(v) = stack.pop() {
            if !assigned.insert(v.clone()) {
                continue;
            }
            component.push(v.clone());
            for w in reversed.get(&v).into_iter().flatten() {
                if !assigned.contains(w) {
                    stack.push(w.clone());
                }
            }
        }
        if component.len() > 1 {
            component.sort();
            out.push(component);
        }
    }
    out
}

/// The top-level folder a module belongs to (`cli` for the binary, `lib` for the crate root).
fn folder(module: &Module) -> String {
    match module {
        ("bin", _) => "cli".to_string(),
        (_, path) => path.first().cloned().unwrap_or_else(|| "lib".to_string()),
    }
}

fn folder_edges(
    edges: &BTreeMap<Module, BTreeSet<Module>>,
) -> BTreeMap<String, BTreeMap<String, (Module, Module)>> {
    let mut out: BTreeMap<String, BTreeMap<String, (Module, Module)>> = BTreeMap::new();
    for (a, bs) in edges {
        for b in bs {
            let (fa, fb) = (folder(a), folder(b));
            if fa != fb && fa != "lib" && fb != "lib" {
                out.entry(fa)
                    .or_default()
                    .entry(fb)
                    .or_insert_with(|| (a.clone(), b.clone()));
            }
        }
    }
    out
}

/// The layers `lib.rs`'s `//!` note lists, lowest first: lines `//! N. `a`, `b` — ...`.
fn layers(lib_rs: &str) -> BTreeMap<String, usize> {
    let mut out = BTreeMap::new();
    for line in lib_rs.lines() {
        let Some(rest) = line.strip_prefix("//! ") else {
            continue;
        };
        let Some((number, items)) = rest.split_once(". ") else {
            continue;
        };
        let Ok(layer) = number.trim().parse::<usize>() else {
            continue;
        };
        let names = items.split('—').next().unwrap_or(items);
        for name in names.split('`').skip(1).step_by(2) {
            out.insert(name.to_string(), layer);
        }
    }
    out
}

fn show(m: &Module) -> String {
    format!("{}:{}", m.0, m.1.join("/"))
}

/// Everything wrong with `tree` under the layer order `layer_of`.
fn violations(tree: &Tree, layer_of: &BTreeMap<String, usize>) -> Vec<String> {
    let edges = tree.edges();
    let mut problems = Vec::new();
    for circle in circles(&edges) {
        let names: Vec<String> = circle.iter().map(show).collect();
        problems.push(format!("import circle between files: {}", names.join(", ")));
    }
    let folders = folder_edges(&edges);
    let simple: BTreeMap<String, BTreeSet<String>> = folders
        .iter()
        .map(|(a, bs)| (a.clone(), bs.keys().cloned().collect()))
        .collect();
    for circle in circles(&simple) {
        let members: BTreeSet<&String> = circle.iter().collect();
        let mut why = Vec::new();
        for a in &circle {
            for (b, (fa, fb)) in &folders[a] {
                if members.contains(b) {
                    why.push(format!("{} uses {}", show(fa), show(fb)));
                }
            }
        }
        problems.push(format!(
            "import circle between folders {}: {}",
            circle.join(", "),
            why.join("; ")
        ));
    }
    for (a, bs) in &folders {
        for (b, (fa, fb)) in bs {
            match (layer_of.get(a), layer_of.get(b)) {
                (Some(la), Some(lb)) if la < lb => problems.push(format!(
                    "{} (layer {la}) uses {} (layer {lb}), a higher layer",
                    show(fa),
                    show(fb)
                )),
                (None, _) => problems.push(format!("folder {a} is missing from lib.rs's layers")),
                (_, None) => problems.push(format!("folder {b} is missing from lib.rs's layers")),
                _ => {}
            }
        }
    }
    problems
}

#[test]
fn imports_are_acyclic_and_follow_the_layers() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let tree = Tree::read(&root);
    let lib = std::fs::read_to_string(root.join("lib.rs")).unwrap();
    let layer_of = layers(&lib);
    assert!(
        layer_of.len() >= 10,
        "lib.rs's //! note lists too few layers: {layer_of:?}"
    );
    // Every top-level module of the library is placed in a layer.
    for module in tree
        .sources
        .keys()
        .filter(|m| m.0 == "lib" && m.1.len() == 1)
    {
        assert!(
            layer_of.contains_key(&module.1[0]),
            "src/{} is in no layer of lib.rs's //! note",
            module.1[0]
        );
    }
    let edges = tree.edges();
    assert!(
        edges.values().map(BTreeSet::len).sum::<usize>() > 200,
        "the scan found too few imports to be reading the tree"
    );
    let problems = violations(&tree, &layer_of);
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// A planted tree with a file circle, a folder circle and a layer violation: each is found, and
/// comments, strings, test modules and child → parent imports are not edges.
#[test]
fn the_scan_finds_planted_circles_and_ignores_what_is_not_an_import() {
    let root = Path::new("/planted/src");
    let file = |p: &str, text: &str| (root.join(p), text.to_string());
    let texts: BTreeMap<PathBuf, String> = [
        file(
            "lib.rs",
            "//! 1. `low`\n//! 2. `high`\npub mod low;\npub mod high;\n",
        ),
        file(
            "low/mod.rs",
            "pub mod a;\npub mod b;\n// use crate::high::x;\n",
        ),
        file("low/a.rs", "use super::b::Thing;\n"),
        file(
            "low/b.rs",
            "use crate::low::a::{self, Other};\nfn f() { let s = \"crate::high::x\"; }\n",
        ),
        file(
            "high/mod.rs",
            "use super::low::a;\npub mod c;\n#[cfg(test)]\nmod tests {\n    use crate::low::b;\n}\n",
        ),
        file("high/c.rs", "use super::Parent;\n"),
    ]
    .into_iter()
    .collect();
    let tree = Tree::from_files(root, &texts);
    let edges = tree.edges();
    let m = |p: &str| ("lib", p.split('/').map(str::to_string).collect::<Vec<_>>());
    assert!(edges[&m("low/a")].contains(&m("low/b")));
    assert!(edges[&m("low/b")].contains(&m("low/a")));
    assert!(edges[&m("high/c")].is_empty(), "child → parent is no edge");
    assert_eq!(edges[&m("high")], BTreeSet::from([m("low/a")]));
    let problems = violations(&tree, &layers(&texts[&root.join("lib.rs")]));
    assert_eq!(problems.len(), 1, "{problems:?}");
    assert!(problems[0].contains("circle between files"), "{problems:?}");

    // A low layer using a high one is both a folder circle (high uses low) and a layer breach.
    let mut texts = texts;
    texts.insert(root.join("low/a.rs"), "use crate::high::c;\n".to_string());
    let tree = Tree::from_files(root, &texts);
    let problems = violations(&tree, &layers(&texts[&root.join("lib.rs")]));
    assert!(
        problems
            .iter()
            .any(|p| p.contains("circle between folders")),
        "{problems:?}"
    );
    assert!(
        problems.iter().any(|p| p.contains("a higher layer")),
        "{problems:?}"
    );
}

#[test]
fn use_trees_expand_to_every_path() {
    let paths = expand_tree("crate::a::{b, c::{d as e, f}, self}");
    let joined: Vec<String> = paths.iter().map(|p| p.join("::")).collect();
    assert_eq!(
        joined,
        [
            "crate::a::b",
            "crate::a::c::d",
            "crate::a::c::f",
            "crate::a"
        ]
    );
}

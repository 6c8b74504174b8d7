//! The crate's layering, checked against its imports: every module of `src/` may use only the
//! modules before it in [`LAYERS`] (the order `src/lib.rs`'s doc states, compared here too), and
//! within one folder the sibling files must not use each other in a circle.
//!
//! Why a test and not a convention: the documented order drifted from the real one once (the
//! model layer stored a data type, a data module reached up to analysis for a hash), and
//! nothing noticed. The check reads the sources as text, so it needs no features and no build
//! of the library's dependencies: it strips comments and literals, drops `#[cfg(test)]` items
//! (test code may use any layer: the rule is about what the library is built from), reads every
//! `crate::`, `super::` and `self::` path (use trees with braces included), resolves it to the
//! module file it names and records an edge between the two siblings below their deepest
//! common folder. Uses of a parent's items by its child, and of a child by its parent, are not
//! sibling edges and are not checked.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The top-level modules, lowest first; a module may use the groups before its own. Modules
/// in one group (the three consumers of extraction) may not use each other.
const LAYERS: &[&[&str]] = &[
    &["error"],
    &["names"],
    &["rng"],
    &["progress"],
    &["params"],
    &["fsutil"],
    &["data"],
    &["metrics"],
    &["model"],
    &["backend"],
    &["testkit"],
    &["train"],
    &["extract"],
    &["evaluate", "analysis"],
    &["report"],
];

/// One finding: where, and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Finding {
    file: String,
    line: usize,
    msg: String,
}

impl std::fmt::Display for Finding {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "src/{}:{}: {}", self.file, self.line, self.msg)
    }
}

/// Comments and the contents of string and char literals replaced by spaces, newlines kept
/// (so line numbers stay), so a path in a doc comment or a message is not read as a use.
fn strip(src: &str) -> String {
    let c: Vec<char> = src.chars().collect();
    let mut out = String::with_capacity(src.len());
    let blank = |out: &mut String, ch: char| out.push(if ch == '\n' { '\n' } else { ' ' });
    let mut i = 0;
    while i < c.len() {
        let at = |j: usize| c.get(j).copied().unwrap_or('\0');
        if c[i] == '/' && at(i + 1) == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if c[i] == '/' && at(i + 1) == '*' {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && at(i + 1) == '*' {
                    depth += 1;
                    out.push_str("  ");
                    i += 2;
                } else if c[i] == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    out.push_str("  ");
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    blank(&mut out, c[i]);
                    i += 1;
                }
            }
        } else if (c[i] == 'r' || (c[i] == 'b' && at(i + 1) == 'r'))
            && !c
                .get(i.wrapping_sub(1))
                .is_some_and(|p| p.is_alphanumeric() || *p == '_')
            && {
                let s = if c[i] == 'b' { i + 2 } else { i + 1 };
                let mut j = s;
                while c.get(j) == Some(&'#') {
                    j += 1;
                }
                c.get(j) == Some(&'"')
            }
        {
            // A raw string: r"..", r#".."#, br"..".
            let mut j = if c[i] == 'b' { i + 2 } else { i + 1 };
            let mut hashes = 0;
            while c[j] == '#' {
                hashes += 1;
                j += 1;
            }
            for _ in i..=j {
                out.push(' ');
            }
            i = j + 1;
            while i < c.len() {
                if c[i] == '"' && (1..=hashes).all(|h| c.get(i + h) == Some(&'#')) {
                    for _ in 0..=hashes {
                        out.push(' ');
                    }
                    i += hashes + 1;
                    break;
                }
                blank(&mut out, c[i]);
                i += 1;
            }
        } else if c[i] == '"' {
            out.push(' ');
            i += 1;
            while i < c.len() && c[i] != '"' {
                if c[i] == '\\' {
                    out.push(' ');
                    i += 1;
                }
                if i < c.len() {
                    blank(&mut out, c[i]);
                    i += 1;
                }
            }
            out.push(' ');
            i += 1;
        } else if c[i] == '\'' && (at(i + 1) == '\\' || at(i + 2) == '\'') {
            // A char literal ('x', '\n', '\u{..}'); a lifetime ('a) has no closing quote.
            out.push(' ');
            i += 1;
            if c[i] == '\\' {
                out.push_str("  ");
                i += 2;
            }
            while i < c.len() && c[i] != '\'' {
                blank(&mut out, c[i]);
                i += 1;
            }
            out.push(' ');
            i += 1;
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Ident(String),
    Path,
    Open,
    Close,
    Comma,
    Semi,
    Other(char),
}

/// Identifiers, `::`, braces, commas and semicolons with their line; anything else as `Other`.
fn tokens(code: &str) -> Vec<(usize, Tok)> {
    let c: Vec<char> = code.chars().collect();
    let mut out = Vec::new();
    let (mut i, mut line) = (0, 1);
    while i < c.len() {
        let ch = c[i];
        if ch == '\n' {
            line += 1;
            i += 1;
        } else if ch.is_whitespace() {
            i += 1;
        } else if ch.is_alphabetic() || ch == '_' {
            let s = i;
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
            out.push((line, Tok::Ident(c[s..i].iter().collect())));
        } else if ch.is_ascii_digit() {
            // A number, `1.5e3` included; `0..crate::X` keeps its path.
            while i < c.len()
                && (c[i].is_alphanumeric()
                    || c[i] == '_'
                    || (c[i] == '.' && c.get(i + 1).is_some_and(|d| d.is_ascii_digit())))
            {
                i += 1;
            }
            out.push((line, Tok::Other('0')));
        } else if ch == ':' && c.get(i + 1) == Some(&':') {
            out.push((line, Tok::Path));
            i += 2;
        } else {
            out.push((
                line,
                match ch {
                    '{' => Tok::Open,
                    '}' => Tok::Close,
                    ',' => Tok::Comma,
                    ';' => Tok::Semi,
                    _ => Tok::Other(ch),
                },
            ));
            i += 1;
        }
    }
    out
}

/// The tokens without the items under `#[cfg(test)]`, and the names of the `mod x;` files
/// declared under it (test-only files).
fn drop_test_items(toks: Vec<(usize, Tok)>) -> (Vec<(usize, Tok)>, Vec<String>) {
    let is = |t: &Tok, s: &str| matches!(t, Tok::Ident(x) if x == s);
    let mut out = Vec::new();
    let mut test_mods = Vec::new();
    let mut i = 0;
    while i < toks.len() {
        let cfg_test = i + 6 < toks.len()
            && toks[i].1 == Tok::Other('#')
            && toks[i + 1].1 == Tok::Other('[')
            && is(&toks[i + 2].1, "cfg")
            && toks[i + 3].1 == Tok::Other('(')
            && is(&toks[i + 4].1, "test")
            && toks[i + 5].1 == Tok::Other(')')
            && toks[i + 6].1 == Tok::Other(']');
        if !cfg_test {
            out.push(toks[i].clone());
            i += 1;
            continue;
        }
        i += 7;
        // Further attributes of the same item.
        while i + 1 < toks.len() && toks[i].1 == Tok::Other('#') && toks[i + 1].1 == Tok::Other('[')
        {
            let mut depth = 0;
            loop {
                match toks[i].1 {
                    Tok::Other('[') => depth += 1,
                    Tok::Other(']') => {
                        depth -= 1;
                        if depth == 0 {
                            i += 1;
                            break;
                        }
                    }
                    _ => {}
                }
                i += 1;
            }
        }
        // The item: up to its `;` or through its balanced braces.
        let start = i;
        let mut depth = 0;
        while i < toks.len() {
            match toks[i].1 {
                Tok::Open => depth += 1,
                Tok::Close => {
                    depth -= 1;
                    if depth == 0 {
                        i += 1;
                        break;
                    }
                }
                Tok::Semi if depth == 0 => {
                    i += 1;
                    break;
                }
                _ => {}
            }
            i += 1;
        }
        let item = &toks[start..i];
        if let Some(p) = item.iter().position(|t| is(&t.1, "mod")) {
            if let (Some((_, Tok::Ident(name))), Some((_, Tok::Semi))) =
                (item.get(p + 1), item.get(p + 2))
            {
                test_mods.push(name.clone());
            }
        }
    }
    (out, test_mods)
}

/// Every path that starts with `crate`, `super` or `self`, with its line: use trees expanded
/// (`use crate::{a::X, b}` gives `crate::a::X` and `crate::b`), other paths as written. For
/// the crate root, also the names it re-exports (`pub use a::X` gives `X -> a::X`).
fn paths(toks: &[(usize, Tok)]) -> Vec<(usize, Vec<String>)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < toks.len() {
        match &toks[i].1 {
            Tok::Ident(k) if k == "use" => {
                let mut j = i + 1;
                use_tree(toks, &mut j, &mut Vec::new(), &mut out);
                i = j;
            }
            Tok::Ident(first) if ["crate", "super", "self"].contains(&first.as_str()) => {
                let line = toks[i].0;
                let mut segs = vec![first.clone()];
                let mut j = i + 1;
                while j + 1 < toks.len() && toks[j].1 == Tok::Path {
                    match &toks[j + 1].1 {
                        Tok::Ident(s) => segs.push(s.clone()),
                        _ => break,
                    }
                    j += 2;
                }
                if segs.len() > 1 {
                    out.push((line, segs));
                }
                i = j;
            }
            _ => i += 1,
        }
    }
    out
}

/// One use tree from `toks[*j]` with the path so far in `prefix`; stops after its `;`, `,` or
/// before a closing brace.
fn use_tree(
    toks: &[(usize, Tok)],
    j: &mut usize,
    prefix: &mut Vec<String>,
    out: &mut Vec<(usize, Vec<String>)>,
) {
    let depth0 = prefix.len();
    let mut line = toks.get(*j).map_or(0, |t| t.0);
    loop {
        match toks.get(*j).map(|t| &t.1) {
            Some(Tok::Path) => *j += 1,
            Some(Tok::Ident(s)) if s == "as" => {
                *j += 2;
            }
            Some(Tok::Ident(s)) => {
                line = toks[*j].0;
                prefix.push(s.clone());
                *j += 1;
            }
            Some(Tok::Other('*')) => *j += 1,
            Some(Tok::Open) => {
                *j += 1;
                loop {
                    let mut inner = prefix.clone();
                    use_tree(toks, j, &mut inner, out);
                    match toks.get(*j).map(|t| &t.1) {
                        Some(Tok::Comma) => *j += 1,
                        Some(Tok::Close) => {
                            *j += 1;
                            break;
                        }
                        _ => break,
                    }
                    if toks.get(*j).map(|t| &t.1) == Some(&Tok::Close) {
                        *j += 1;
                        break;
                    }
                }
                prefix.truncate(depth0);
                if toks.get(*j).map(|t| &t.1) == Some(&Tok::Semi) {
                    *j += 1;
                }
                return;
            }
            _ => break,
        }
    }
    if prefix.len() > 1 && ["crate", "super", "self"].contains(&prefix[0].as_str()) {
        out.push((line, prefix.clone()));
    }
    prefix.truncate(depth0);
    if toks.get(*j).map(|t| &t.1) == Some(&Tok::Semi) {
        *j += 1;
    }
}

/// The module path of a file under `src/`: `lib.rs` is the root, `a/mod.rs` is `a`.
fn module_of(rel: &str) -> Vec<String> {
    let rel = rel.strip_suffix(".rs").unwrap_or(rel);
    let mut m: Vec<String> = rel.split('/').map(str::to_string).collect();
    if m.last().is_some_and(|l| l == "mod" || l == "lib") {
        m.pop();
    }
    m
}

/// The layering and sibling-circle findings of a crate given as (path under `src/`, source).
fn check(files: &[(String, String)], layers: &[&[&str]]) -> Vec<Finding> {
    let mut findings = Vec::new();
    let rank = |name: &str| layers.iter().position(|g| g.contains(&name));
    let mut parsed = Vec::new();
    let mut test_only: Vec<Vec<String>> = Vec::new();
    for (rel, src) in files {
        let m = module_of(rel);
        let (toks, test_mods) = drop_test_items(tokens(&strip(src)));
        for t in test_mods {
            let mut p = m.clone();
            p.push(t);
            test_only.push(p);
        }
        parsed.push((rel.clone(), m, toks));
    }
    parsed.retain(|(_, m, _)| !test_only.iter().any(|t| m.starts_with(t)));
    let modules: BTreeSet<Vec<String>> = parsed.iter().map(|p| p.1.clone()).collect();
    // The root's re-exports: `crate::Error` is a use of `error`.
    let mut reexports: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for (_, m, toks) in &parsed {
        if !m.is_empty() {
            continue;
        }
        for w in 0..toks.len() {
            let is = |k: usize, s: &str| matches!(&toks.get(k).map(|t| &t.1), Some(Tok::Ident(x)) if x == s);
            if is(w, "pub") && is(w + 1, "use") {
                let mut j = w + 2;
                let mut got = Vec::new();
                // Relative paths in the root's use trees name its children: read as `crate::`.
                let mut prefix = vec!["crate".to_string()];
                use_tree(toks, &mut j, &mut prefix, &mut got);
                for (_, p) in got {
                    if let Some(name) = p.last() {
                        reexports.insert(name.clone(), p[1..].to_vec());
                    }
                }
            }
        }
    }
    for (_, m, _) in &parsed {
        if m.len() == 1 && rank(&m[0]).is_none() {
            let file = parsed.iter().find(|p| &p.1 == m).map(|p| p.0.clone());
            findings.push(Finding {
                file: file.unwrap_or_default(),
                line: 1,
                msg: format!("module `{}` is not in the layer table", m[0]),
            });
        }
    }
    // (folder, from, to) -> first (file, line) seen.
    let mut edges: BTreeMap<(Vec<String>, String, String), (String, usize)> = BTreeMap::new();
    for (rel, m, toks) in &parsed {
        for (line, p) in paths(toks) {
            let mut abs: Vec<String> = match p[0].as_str() {
                "crate" => Vec::new(),
                "self" => m.clone(),
                _ => {
                    let mut b = m.clone();
                    let mut k = 0;
                    while p.get(k).is_some_and(|s| s == "super") {
                        b.pop();
                        k += 1;
                    }
                    b.extend(p[k..].iter().cloned());
                    b
                }
            };
            if p[0] == "crate" || p[0] == "self" {
                abs.extend(p[1..].iter().cloned());
            }
            if let Some(target) = abs.first().and_then(|n| reexports.get(n)) {
                if !modules.contains(&vec![abs[0].clone()]) {
                    abs = target.clone();
                }
            }
            let target = (0..=abs.len())
                .rev()
                .map(|n| abs[..n].to_vec())
                .find(|t| modules.contains(t))
                .unwrap_or_default();
            let k = m.iter().zip(&target).take_while(|(a, b)| a == b).count();
            if k == m.len() || k == target.len() {
                continue;
            }
            edges
                .entry((m[..k].to_vec(), m[k].clone(), target[k].clone()))
                .or_insert((rel.clone(), line));
        }
    }
    for ((folder, from, to), (file, line)) in &edges {
        if folder.is_empty() {
            if let (Some(a), Some(b)) = (rank(from), rank(to)) {
                if b >= a {
                    findings.push(Finding {
                        file: file.clone(),
                        line: *line,
                        msg: format!(
                            "`{from}` uses `{to}`, which is {} in the layer order",
                            if b == a { "beside it" } else { "above it" }
                        ),
                    });
                }
            }
        }
    }
    // Circles between siblings: a strongly connected component of more than one module.
    let folders: BTreeSet<&Vec<String>> = edges.keys().map(|k| &k.0).collect();
    for folder in folders {
        let graph: BTreeMap<&str, Vec<&str>> =
            edges
                .keys()
                .filter(|k| &k.0 == folder)
                .fold(BTreeMap::new(), |mut g, k| {
                    g.entry(k.1.as_str()).or_default().push(k.2.as_str());
                    g
                });
        let reach = |from: &str| {
            let mut seen = BTreeSet::new();
            let mut stack = vec![from];
            while let Some(n) = stack.pop() {
                for &t in graph.get(n).into_iter().flatten() {
                    if seen.insert(t) {
                        stack.push(t);
                    }
                }
            }
            seen
        };
        let mut reported = BTreeSet::new();
        for &node in graph.keys() {
            if reported.contains(node) || !reach(node).contains(node) {
                continue;
            }
            let mut members: Vec<&str> = graph
                .keys()
                .copied()
                .filter(|&n| reach(node).contains(n) && reach(n).contains(node))
                .collect();
            members.sort();
            reported.extend(members.iter().copied());
            let (a, b) = (members[0], members.get(1).copied().unwrap_or(members[0]));
            let key = |x: &str, y: &str| (folder.clone(), x.to_string(), y.to_string());
            let shown = |f: &Vec<String>, n: &str| {
                if f.is_empty() {
                    n.to_string()
                } else {
                    format!("{}/{n}", f.join("/"))
                }
            };
            let (file, line) = edges
                .get(&key(a, b))
                .or_else(|| {
                    members
                        .iter()
                        .find_map(|&t| edges.get(&key(a, t)).filter(|_| t != a))
                })
                .cloned()
                .unwrap_or_default();
            let evidence: Vec<String> = members
                .iter()
                .flat_map(|&x| members.iter().map(move |&y| (x, y)))
                .filter_map(|(x, y)| edges.get(&key(x, y)).map(|(f, l)| format!("src/{f}:{l}")))
                .collect();
            findings.push(Finding {
                file,
                line,
                msg: format!(
                    "circle between {} (uses at {})",
                    members
                        .iter()
                        .map(|n| format!("`{}`", shown(folder, n)))
                        .collect::<Vec<_>>()
                        .join(", "),
                    evidence.join(", ")
                ),
            });
        }
    }
    findings.sort();
    findings.dedup();
    findings
}

fn read_tree(dir: &Path, root: &Path, out: &mut Vec<(String, String)>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            read_tree(&p, root, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            let rel = p
                .strip_prefix(root)
                .unwrap()
                .to_string_lossy()
                .replace('\\', "/");
            out.push((rel, std::fs::read_to_string(&p).unwrap()));
        }
    }
}

/// The library's sources: the binary (`main.rs`) is its own crate, above everything.
fn library_sources() -> Vec<(String, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    read_tree(&root, &root, &mut files);
    files.retain(|(rel, _)| rel != "main.rs");
    files
}

#[test]
fn no_module_uses_a_higher_layer_or_a_sibling_in_a_circle() {
    let files = library_sources();
    assert!(files.len() > 50, "read {} files", files.len());
    let findings = check(&files, LAYERS);
    assert!(
        findings.is_empty(),
        "{} layering violation(s):\n{}",
        findings.len(),
        findings
            .iter()
            .map(|f| f.to_string())
            .collect::<Vec<_>>()
            .join("\n")
    );
}

/// Every top-level module of the library is in the table, and every table entry exists.
#[test]
fn the_table_names_every_module() {
    let files = library_sources();
    let tops: BTreeSet<String> = files
        .iter()
        .map(|(rel, _)| module_of(rel))
        .filter(|m| !m.is_empty())
        .map(|m| m[0].clone())
        .collect();
    let table: BTreeSet<String> = LAYERS
        .iter()
        .flat_map(|g| g.iter().map(|s| s.to_string()))
        .collect();
    assert_eq!(tops, table);
}

/// `src/lib.rs`'s doc states the same order: its paragraph starting "Each module is a layer"
/// lists the modules as `[`name`]` links in groups separated by `->`.
#[test]
fn lib_doc_states_the_table_order() {
    let lib =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs")).unwrap();
    let doc: Vec<&str> = lib
        .lines()
        .filter_map(|l| l.strip_prefix("//!"))
        .map(str::trim)
        .collect();
    let start = doc
        .iter()
        .position(|l| l.starts_with("Each module is a layer"))
        .expect("lib.rs's doc has a paragraph starting \"Each module is a layer\"");
    let para: String = doc[start..]
        .iter()
        .take_while(|l| !l.is_empty())
        .copied()
        .collect::<Vec<_>>()
        .join(" ");
    // Without parenthesised remarks, the sentence after the first colon.
    let mut plain = String::new();
    let mut depth = 0;
    for ch in para.chars() {
        match ch {
            '(' => depth += 1,
            ')' => depth -= 1,
            _ if depth == 0 => plain.push(ch),
            _ => {}
        }
    }
    let list = &plain[plain.find(':').expect("a colon before the list") + 1..];
    let list = list.split(". ").next().unwrap();
    let groups: Vec<Vec<String>> = list
        .split("->")
        .map(|g| {
            g.split("[`")
                .skip(1)
                .filter_map(|s| s.split_once("`]").map(|(n, _)| n.to_string()))
                .collect()
        })
        .collect();
    let table: Vec<Vec<String>> = LAYERS
        .iter()
        .map(|g| g.iter().map(|s| s.to_string()).collect())
        .collect();
    assert_eq!(
        groups, table,
        "lib.rs's layer order differs from tests/layering.rs's table"
    );
}

fn synthetic(files: &[(&str, &str)]) -> Vec<(String, String)> {
    files
        .iter()
        .map(|(p, s)| (p.to_string(), s.to_string()))
        .collect()
}

/// The checker fails where it must: an upward use (plain, in a use tree, through the root's
/// re-export, by `super::`), a circle of siblings, a module missing from the table; and passes
/// uses that only look like imports (comments, strings, test code, a test-only file).
#[test]
fn checker_finds_violations_in_a_synthetic_crate() {
    let layers: &[&[&str]] = &[&["low"], &["mid"], &["high"], &["cli"]];
    let clean = synthetic(&[
        ("lib.rs", "pub mod low; pub mod mid; pub mod high; pub use low::Thing;"),
        ("low.rs", "pub struct Thing;\n#[cfg(test)]\nmod tests { use crate::high::Top; }\n"),
        (
            "mid/mod.rs",
            "pub mod a; pub mod b;\n// crate::high::Top in a comment\nconst S: &str = \"crate::high::Top\";\n#[cfg(test)]\nmod t;",
        ),
        ("mid/t.rs", "use crate::high::Top;"),
        ("mid/a.rs", "use super::b::B; use crate::Thing;\nlet c = 'x'; fn f<'a>(x: &'a str) {}"),
        ("mid/b.rs", "pub struct B; use crate::low::Thing;"),
        ("high.rs", "use crate::{low::Thing, mid::{a, b::B}};"),
        ("cli.rs", ""),
    ]);
    assert_eq!(check(&clean, layers), vec![]);

    let bad = synthetic(&[
        (
            "lib.rs",
            "pub mod low; pub mod mid; pub mod high; pub use high::Top;",
        ),
        (
            "low.rs",
            "pub struct Thing;\n\nfn f() -> crate::Top { todo!() }\n",
        ),
        ("mid/mod.rs", "pub mod a; pub mod b;"),
        ("mid/a.rs", "use super::b::B;"),
        ("mid/b.rs", "\nuse crate::mid::a::A;"),
        ("high.rs", "pub struct Top;"),
        ("extra.rs", "use crate::{low::Thing,\n mid::a, high::Top};"),
        ("cli.rs", "use crate::low::Thing;"),
    ]);
    let found: Vec<String> = check(&bad, layers).iter().map(|f| f.to_string()).collect();
    assert_eq!(
        found,
        vec![
            "src/extra.rs:1: module `extra` is not in the layer table".to_string(),
            "src/low.rs:3: `low` uses `high`, which is above it in the layer order".to_string(),
            "src/mid/a.rs:1: circle between `mid/a`, `mid/b` (uses at src/mid/a.rs:1, src/mid/b.rs:2)"
                .to_string(),
        ]
    );

    let sideways = synthetic(&[
        ("lib.rs", ""),
        ("low/mod.rs", "pub mod x;"),
        ("low/x.rs", "\n\nuse super::super::mid::M;"),
        ("mid.rs", "use crate::low::x;"),
    ]);
    let layers: &[&[&str]] = &[&["low", "mid"]];
    let found: Vec<String> = check(&sideways, layers)
        .iter()
        .map(|f| f.to_string())
        .collect();
    assert_eq!(
        found,
        vec![
            "src/low/x.rs:3: `low` uses `mid`, which is beside it in the layer order".to_string(),
            "src/low/x.rs:3: circle between `low`, `mid` (uses at src/low/x.rs:3, src/mid.rs:1)"
                .to_string(),
            "src/mid.rs:1: `mid` uses `low`, which is beside it in the layer order".to_string(),
        ]
    );
}

#[test]
fn strip_keeps_lines_and_blanks_literals() {
    let s = strip("a // crate::x\n\"crate::y\" r#\"crate::\"z\"# '\\'' b'c' /* crate::\n w */ d");
    assert_eq!(s.lines().count(), 3);
    assert!(!s.contains("crate"), "{s}");
    assert!(s.starts_with("a ") && s.ends_with(" d"), "{s}");
}

//! Architecture checks read from the source text (std only, no build of the crate needed):
//! top-level modules only import from their own layer or lower, and no two modules import
//! each other in a cycle. Test code (`#[cfg(test)]` to end of file) and comments are ignored.
// Tests report what they measured and skipped on stdout/stderr.
#![allow(clippy::print_stdout, clippy::print_stderr)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Layers, lowest first: a module may use its own layer or lower, never higher. Edit freely.
const LAYERS: &[(u32, &[&str])] = &[
    (0, &["model", "profile", "usage", "shard", "interrupt", "allocator"]), // plain data and utilities
    (1, &["kernel"]),
    (2, &["spectral", "engine"]),
    (3, &["indices"]),
    (4, &["io"]),
    (5, &["fleet"]),
    (6, &["job", "synth"]),
    (7, &["cli", "analysis", "dev"]),
];

/// One reference found in a file's code: where it is, how it was written, what it names.
struct Ref {
    line: usize,
    text: String,
    abs: Vec<String>,
}
/// One source file: its path under the package root, its module path, its references.
struct File {
    path: String,
    module: Vec<String>,
    refs: Vec<Ref>,
}

fn src_dir() -> PathBuf {
    Path::new(option_env!("CARGO_MANIFEST_DIR").unwrap_or(".")).join("src")
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display())) {
        let p = e.unwrap().path();
        if p.is_dir() {
            rs_files(&p, out)
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p)
        }
    }
}

/// Tokens of `code` with line numbers: identifiers, `::`, and single punctuation characters.
/// String and char literals and comments are dropped (their braces must not count).
fn tokens(code: &str) -> Vec<(String, usize)> {
    let c: Vec<char> = code.chars().collect();
    let (mut out, mut i, mut line) = (Vec::new(), 0, 1);
    let ident = |ch: char| ch.is_alphanumeric() || ch == '_';
    while i < c.len() {
        let ch = c[i];
        let next = c.get(i + 1).copied();
        if ch == '\n' {
            line += 1;
            i += 1;
        } else if ch.is_whitespace() {
            i += 1;
        } else if ch == '/' && next == Some('/') {
            while i < c.len() && c[i] != '\n' {
                i += 1
            }
        } else if ch == '/' && next == Some('*') {
            i += 2;
            while i + 1 < c.len() && !(c[i] == '*' && c[i + 1] == '/') {
                if c[i] == '\n' {
                    line += 1
                }
                i += 1
            }
            i += 2;
        } else if ch == '"' || (ch == 'r' && matches!(next, Some('"' | '#')) && (i == 0 || !ident(c[i - 1]))) {
            // "..." with escapes, or r#"..."# ending at a quote followed by as many #s
            let raw = ch == 'r';
            let mut hashes = 0;
            if raw {
                i += 1;
                while c.get(i) == Some(&'#') {
                    hashes += 1;
                    i += 1
                }
            }
            if c.get(i) != Some(&'"') {
                continue;
            } // `r#ident`: drop the `#`s, the ident follows
            i += 1;
            while i < c.len() {
                if c[i] == '\n' {
                    line += 1
                }
                if !raw && c[i] == '\\' {
                    if c.get(i + 1) == Some(&'\n') {
                        line += 1
                    }
                    i += 2;
                    continue;
                }
                if c[i] == '"' && (0..hashes).all(|k| c.get(i + 1 + k) == Some(&'#')) {
                    i += 1 + hashes;
                    break;
                }
                i += 1;
            }
        } else if ch == '\'' {
            // char literal ('x', '\n', '\u{..}') or a lifetime ('a): only the former is skipped
            if next == Some('\\') {
                i += 3;
                while i < c.len() && c[i] != '\'' {
                    i += 1
                }
                i += 1
            } else if c.get(i + 2) == Some(&'\'') {
                i += 3
            } else {
                i += 1
            }
        } else if ident(ch) {
            let s = i;
            while i < c.len() && ident(c[i]) {
                i += 1
            }
            out.push((c[s..i].iter().collect(), line));
        } else if ch == ':' && next == Some(':') {
            out.push(("::".into(), line));
            i += 2;
        } else {
            out.push((ch.to_string(), line));
            i += 1;
        }
    }
    out
}

fn is_ident(s: &str) -> bool {
    s.chars().next().is_some_and(|c| c.is_alphabetic() || c == '_')
}

/// Parses a path or use tree at `t[i]` (`a::b`, `a::{b, c::{self, d}}`, `a::*`, `a as x`),
/// pushing every expanded path; a path ending in `!` is a macro call and is dropped.
fn tree(t: &[(String, usize)], mut i: usize, mut path: Vec<String>, out: &mut Vec<Vec<String>>) -> usize {
    let tok = |i: usize| t.get(i).map_or("", |x| x.0.as_str());
    loop {
        match tok(i) {
            "{" => {
                i += 1;
                while i < t.len() && tok(i) != "}" {
                    let j = if tok(i) == "," { i + 1 } else { tree(t, i, path.clone(), out) };
                    i = j.max(i + 1);
                }
                return i + 1;
            }
            "*" => {
                out.push(path);
                return i + 1;
            }
            s if is_ident(s) => {
                path.push(s.to_string());
                i += 1;
                match tok(i) {
                    "::" => i += 1,
                    "!" => return i,
                    "as" => {
                        out.push(path);
                        return i + 2;
                    }
                    _ => {
                        out.push(path);
                        return i;
                    }
                }
            }
            _ => {
                out.push(path);
                return i;
            } // `a::<T>` and the like: the path so far
        }
    }
}

/// Module path of a file: src/a/b.rs -> [a, b], src/a/mod.rs -> [a].
fn module_of(rel: &Path) -> Vec<String> {
    let mut m: Vec<String> = rel.with_extension("").iter().map(|s| s.to_string_lossy().into_owned()).collect();
    if m.last().is_some_and(|s| s == "mod") {
        m.pop();
    }
    m
}

/// Reads every file under src/ (lib.rs and main.rs aside) and resolves its references to
/// absolute module paths. Asserts the scan found enough to make the checks meaningful.
fn scan() -> Vec<File> {
    let src = src_dir();
    let mut paths = Vec::new();
    rs_files(&src, &mut paths);
    paths.sort();
    let mut files = Vec::new();
    for p in paths {
        let rel = p.strip_prefix(&src).unwrap();
        if rel == Path::new("lib.rs") || rel == Path::new("main.rs") {
            continue;
        }
        let text = std::fs::read_to_string(&p).unwrap();
        // Code only: up to a test module, without `//` lines (blank lines keep numbering).
        let code: Vec<&str> = text
            .lines()
            .take_while(|l| !l.starts_with("#[cfg(test)]") && !l.starts_with("#[cfg(all(test"))
            .map(|l| if l.trim_start().starts_with("//") { "" } else { l })
            .collect();
        let t = tokens(&code.join("\n"));
        let module = module_of(rel);
        // Children declared with `mod x;` make a bare `x::...` a reference to module::x.
        let children: BTreeSet<&str> =
            (0..t.len().saturating_sub(2)).filter(|&i| t[i].0 == "mod" && t[i + 2].0 == ";").map(|i| t[i + 1].0.as_str()).collect();
        let (mut refs, mut depth, mut inline) = (Vec::new(), 0usize, Vec::<(String, usize)>::new());
        let mut i = 0;
        while i < t.len() {
            let s = t[i].0.as_str();
            match s {
                "{" => depth += 1,
                "}" => {
                    depth = depth.saturating_sub(1);
                    inline.retain(|m| m.1 <= depth)
                }
                "mod" if t.get(i + 2).is_some_and(|x| x.0 == "{") => inline.push((t[i + 1].0.clone(), depth + 1)),
                _ => {}
            }
            let starts = is_ident(s) && t.get(i + 1).is_some_and(|x| x.0 == "::") && (i == 0 || t[i - 1].0 != "::");
            if !starts {
                i += 1;
                continue;
            }
            let here: Vec<String> = module.iter().cloned().chain(inline.iter().map(|m| m.0.clone())).collect();
            let mut out = Vec::new();
            let line = t[i].1;
            i = tree(&t, i, Vec::new(), &mut out);
            for path in out {
                let (base, rest): (Vec<String>, &[String]) = match path[0].as_str() {
                    "crate" => (Vec::new(), &path[1..]),
                    "self" => (here.clone(), &path[1..]),
                    "super" => {
                        let ups = path.iter().take_while(|s| *s == "super").count();
                        (here[..here.len().saturating_sub(ups)].to_vec(), &path[ups..])
                    }
                    c if inline.is_empty() && children.contains(c) => (module.clone(), &path[..]),
                    _ => continue, // std, external crates, local names
                };
                let abs = base.into_iter().chain(rest.iter().filter(|s| *s != "self").cloned()).collect();
                let text =
                    path.iter().enumerate().filter(|(k, s)| *k == 0 || *s != "self").map(|x| x.1.as_str()).collect::<Vec<_>>().join("::");
                refs.push(Ref { line, text, abs });
            }
        }
        files.push(File { path: format!("src/{}", rel.display()), module, refs });
    }
    assert!(files.len() > 50, "only {} files under {}: the scan is broken", files.len(), src.display());
    files
}

fn layer_of(m: &str) -> Option<u32> {
    LAYERS.iter().find(|l| l.1.contains(&m)).map(|l| l.0)
}

fn top_modules(files: &[File]) -> BTreeSet<String> {
    files.iter().map(|f| f.module[0].clone()).collect()
}

/// Macros exported at the crate root (`crate::diagln`) are not modules.
fn root_macros() -> BTreeSet<String> {
    let lib = std::fs::read_to_string(src_dir().join("lib.rs")).unwrap_or_default();
    let t = tokens(&lib);
    t.windows(3).filter(|w| w[0].0 == "macro_rules" && w[1].0 == "!").map(|w| w[2].0.clone()).collect()
}

#[test]
fn layer_table_matches_src() {
    let found = top_modules(&scan());
    let listed: BTreeSet<String> = LAYERS.iter().flat_map(|l| l.1.iter().map(|s| s.to_string())).collect();
    let mut errors: Vec<String> = found.difference(&listed).map(|m| format!("src/ has module `{m}`: add it to the layer table")).collect();
    errors.extend(listed.difference(&found).map(|m| format!("layer table lists `{m}`, which src/ does not have (stale)")));
    assert!(errors.is_empty(), "\n{}\n", errors.join("\n"));
}

#[test]
fn imports_never_run_upward() {
    let files = scan();
    let mut violations = BTreeMap::<String, Vec<usize>>::new();
    for f in &files {
        let from = &f.module[0];
        let Some(m) = layer_of(from) else { continue }; // reported by layer_table_matches_src
        for r in &f.refs {
            let Some(to) = r.abs.first().filter(|to| *to != from) else { continue };
            if let Some(n) = layer_of(to).filter(|&n| n > m) {
                let msg = format!("{}: uses crate::{to} (layer {n}) from module {from} (layer {m})", f.path);
                violations.entry(msg).or_default().push(r.line);
            }
        }
    }
    let list: Vec<String> = violations.iter().map(|(v, l)| format!("{v} at line {l:?}")).collect();
    assert!(list.is_empty(), "{} upward imports:\n{}\n", list.len(), list.join("\n"));
}

/// Module edges (from, to), each with its `file:line path` sites.
type Edges = BTreeMap<(String, String), Vec<String>>;

/// Edges between file modules, keyed (from, to), each with its `file:line path` sites.
/// Edges from a module to one of its ancestors (`io::publish` -> `io`) are left out: a
/// child using its parent's items is the normal Rust pattern, not a cycle.
fn module_graph(files: &[File]) -> (Edges, Vec<String>) {
    let nodes: BTreeSet<Vec<String>> = files.iter().map(|f| f.module.clone()).collect();
    let macros = root_macros();
    let (mut edges, mut unresolved) = (BTreeMap::<(String, String), Vec<String>>::new(), Vec::new());
    for f in files {
        for r in &f.refs {
            let Some(k) = (1..=r.abs.len()).rev().find(|&k| nodes.contains(&r.abs[..k])) else {
                if !(r.abs.len() == 1 && macros.contains(&r.abs[0])) {
                    unresolved.push(format!("{}:{}: `{}` names no module under src/", f.path, r.line, r.text));
                }
                continue;
            };
            let to = &r.abs[..k];
            if f.module.starts_with(to) {
                continue;
            } // itself or an ancestor
            let (at, sites) = (format!("{}:{} ", f.path, r.line), edges.entry((f.module.join("::"), to.join("::"))).or_default());
            if !sites.iter().any(|s| s.starts_with(&at)) {
                sites.push(format!("{at}`{}`", r.text))
            } // a site once per line
        }
    }
    (edges, unresolved)
}

/// Tarjan's strongly connected components; returns those with more than one module.
fn cycles(edges: &BTreeMap<(String, String), Vec<String>>) -> Vec<Vec<String>> {
    struct S<'a> {
        adj: BTreeMap<&'a str, Vec<&'a str>>,
        idx: BTreeMap<&'a str, (usize, usize)>,
        stack: Vec<&'a str>,
        on: BTreeSet<&'a str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'a>(s: &mut S<'a>, v: &'a str) {
        let n = s.idx.len();
        s.idx.insert(v, (n, n));
        s.stack.push(v);
        s.on.insert(v);
        for w in s.adj.get(v).cloned().unwrap_or_default() {
            if !s.idx.contains_key(w) {
                visit(s, w);
                let lw = s.idx[w].1;
                let e = s.idx.get_mut(v).unwrap();
                e.1 = e.1.min(lw)
            } else if s.on.contains(w) {
                let iw = s.idx[w].0;
                let e = s.idx.get_mut(v).unwrap();
                e.1 = e.1.min(iw)
            }
        }
        if s.idx[v].0 == s.idx[v].1 {
            let mut comp = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on.remove(w);
                comp.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                s.out.push(comp)
            }
        }
    }
    let mut s = S { adj: BTreeMap::new(), idx: BTreeMap::new(), stack: Vec::new(), on: BTreeSet::new(), out: Vec::new() };
    for (a, b) in edges.keys() {
        s.adj.entry(a.as_str()).or_default().push(b.as_str());
    }
    let starts: Vec<&str> = s.adj.keys().copied().collect();
    for v in starts {
        if !s.idx.contains_key(v) {
            visit(&mut s, v)
        }
    }
    s.out
}

#[test]
fn no_import_cycle_between_modules() {
    let (edges, _) = module_graph(&scan());
    let mut report = Vec::new();
    for comp in cycles(&edges) {
        report.push(format!("cycle among {}:", comp.join(", ")));
        let mutual: Vec<String> = edges
            .keys()
            .filter(|(a, b)| a < b && comp.contains(a) && edges.contains_key(&(b.clone(), a.clone())))
            .map(|(a, b)| format!("{a} <-> {b}"))
            .collect();
        if !mutual.is_empty() {
            report.push(format!("  importing each other: {}", mutual.join(", ")))
        }
        for ((a, b), sites) in edges.iter().filter(|((a, b), _)| comp.contains(a) && comp.contains(b)) {
            report.push(format!("  {a} -> {b}: {}", sites.join(", ")));
        }
    }
    assert!(report.is_empty(), "\n{}\n", report.join("\n"));
}

/// Guards against a parser that finds nothing and lets the checks above pass vacuously.
#[test]
fn parser_sees_known_edges() {
    let files = scan();
    let (edges, unresolved) = module_graph(&files);
    for u in &unresolved {
        println!("note: {u}")
    } // visible with --nocapture
    let tops = |a: &str, b: &str| edges.keys().any(|(x, y)| x.split("::").next() == Some(a) && y.split("::").next() == Some(b));
    assert!(tops("job", "engine"), "no file in job references engine: the parser is broken");
    assert!(
        edges.contains_key(&("io::results::writer".into(), "io::results::publish".into())),
        "super::publish in io/results/writer.rs not seen"
    );
    assert!(edges.len() > 50, "only {} module edges found", edges.len());
}

/// The library prints nothing: it returns warnings and notes in its results and
/// reports progress through the job's observer; only the command line (`src/cli/`,
/// `main.rs`) writes to the terminal.
#[test]
fn only_the_command_line_writes_to_the_terminal() {
    let src = src_dir();
    let mut paths = Vec::new();
    rs_files(&src, &mut paths);
    paths.sort();
    let printing = ["diag!", "diagln!", "println!", "eprintln!", "print!(", "eprint!(", "stdout()", "stderr()"];
    let mut found = Vec::new();
    for p in &paths {
        let rel = p.strip_prefix(&src).unwrap();
        if rel.starts_with("cli") || rel == Path::new("main.rs") || rel == Path::new("lib.rs") {
            continue;
        }
        let text = std::fs::read_to_string(p).unwrap();
        let code = text.lines().take_while(|l| !l.starts_with("#[cfg(test)]") && !l.starts_with("#[cfg(all(test"));
        for (n, line) in code.enumerate() {
            if line.trim_start().starts_with("//") {
                continue;
            }
            if let Some(what) = printing.iter().find(|w| line.contains(*w)) {
                found.push(format!("src/{}:{}: {what}", rel.display(), n + 1));
            }
        }
    }
    assert!(paths.len() > 50, "only {} files found", paths.len());
    assert!(found.is_empty(), "the library writes to the terminal (return it to the caller instead):\n{}", found.join("\n"));
}

/// A file over 600 lines of code (its inline tests aside) holds more than
/// one concept: split it by concept (issue 19).
#[test]
fn no_source_file_is_over_600_lines_of_code() {
    let src = src_dir();
    let mut paths = Vec::new();
    rs_files(&src, &mut paths);
    let long: Vec<String> = paths
        .iter()
        .filter_map(|p| {
            let text = std::fs::read_to_string(p).unwrap();
            let n = text.lines().take_while(|l| !l.starts_with("#[cfg(test)]") && !l.starts_with("#[cfg(all(test")).count();
            (n > 600).then(|| format!("{}: {n} lines", p.strip_prefix(&src).unwrap().display()))
        })
        .collect();
    assert!(paths.len() > 50, "only {} files found", paths.len());
    assert!(long.is_empty(), "split these by concept:\n{}", long.join("\n"));
}

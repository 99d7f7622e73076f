//! The layout's rules, checked on the source: no two files of `src/` import each other,
//! directly or through others (ARCHITECTURE.md, "Rules at the boundaries").

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Every `.rs` file under `dir` as its module path (`scan::stream`; a `mod.rs` is its folder's
/// module, `lib.rs` the crate root `""`) and its text.
fn modules(root: &Path, dir: &Path, out: &mut BTreeMap<String, String>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            modules(root, &p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            let rel = p.strip_prefix(root).unwrap().with_extension("");
            let mut parts: Vec<String> = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
            if parts.last().is_some_and(|l| l == "mod") {
                parts.pop();
            }
            if parts == ["lib"] || parts == ["main"] {
                parts.clear();
            }
            out.insert(parts.join("::"), std::fs::read_to_string(&p).unwrap());
        }
    }
}

/// The module a path names (`crate::a::b::C`, `super::x`), the longest one that exists.
fn target(mods: &BTreeMap<String, String>, from: &str, path: &[&str]) -> Option<String> {
    let mut base: Vec<&str> = if from.is_empty() { vec![] } else { from.split("::").collect() };
    let mut segs = path;
    match segs.first() {
        Some(&"crate") => {
            base.clear();
            segs = &segs[1..];
        }
        Some(&"super") => {
            while segs.first() == Some(&"super") {
                base.pop();
                segs = &segs[1..];
            }
        }
        Some(&"self") => segs = &segs[1..],
        _ => return None,
    }
    let mut best = None;
    for i in 0..=segs.len() {
        let m: Vec<&str> = base.iter().copied().chain(segs[..i].iter().copied()).collect();
        let m = m.join("::");
        if mods.contains_key(&m) {
            best = Some(m);
        }
    }
    best
}

/// Which modules each module's code (tests and comments left out) names.
fn imports(mods: &BTreeMap<String, String>) -> BTreeMap<String, BTreeSet<String>> {
    let mut edges = BTreeMap::new();
    for (m, text) in mods {
        let code = text.split("#[cfg(test)]\nmod tests").next().unwrap_or("");
        let mut out = BTreeSet::new();
        for line in code.lines().filter(|l| !l.trim_start().starts_with("//")) {
            // Paths, with `a::{b, c::D}` groups expanded.
            let mut rest = line;
            while let Some(i) = ["crate::", "super::", "self::"].iter().filter_map(|k| rest.find(k)).min() {
                let tail = &rest[i..];
                let end = tail.find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':')).unwrap_or(tail.len());
                let head: Vec<&str> = tail[..end].split("::").filter(|s| !s.is_empty()).collect();
                let mut paths = vec![head.clone()];
                if tail[end..].starts_with('{')
                    && let Some(close) = tail[end..].find('}')
                {
                    for item in tail[end + 1..end + close].split(',') {
                        let item: Vec<&str> = item.trim().split("::").filter(|s| !s.is_empty()).collect();
                        paths.push(head.iter().copied().chain(item).collect());
                    }
                }
                for p in paths {
                    if let Some(t) = target(mods, m, &p)
                        && t != *m
                        && !t.is_empty()
                        && !m.starts_with(&format!("{t}::"))
                    {
                        out.insert(t);
                    }
                }
                rest = &tail[end.max(1)..];
            }
        }
        edges.insert(m.clone(), out);
    }
    edges
}

#[test]
fn no_file_of_src_imports_itself_through_others() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut mods = BTreeMap::new();
    modules(&root, &root, &mut mods);
    let edges = imports(&mods);
    // A circle is a path from a module back to itself: search from each module.
    let mut circles = Vec::new();
    for start in mods.keys() {
        let mut seen = BTreeSet::new();
        let mut stack: Vec<(String, Vec<String>)> = vec![(start.clone(), vec![start.clone()])];
        while let Some((m, path)) = stack.pop() {
            for t in &edges[&m] {
                if t == start {
                    circles.push(path.join(" -> ") + " -> " + start);
                } else if seen.insert(t.clone()) {
                    let mut p = path.clone();
                    p.push(t.clone());
                    stack.push((t.clone(), p));
                }
            }
        }
    }
    assert!(circles.is_empty(), "import circles:\n{}", circles.join("\n"));
    // The check sees the imports it is about (it would pass on a parse that found none).
    assert!(edges["scan::stream"].contains("scan::gridfile"), "{:?}", edges["scan::stream"]);
    assert!(edges["sim::gpu::context"].contains("sim::gpu::device"));
}

//! No import rings: within each crate, no top-level module uses another
//! that uses it back, directly or around a ring (`use crate::a` in `b`,
//! `crate::b::f` in `a`). Comments and doc links are not imports; a
//! module's own submodules (`a/x.rs`) count as `a`; `lib.rs` is the root
//! that declares the modules and is left out.
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use amb_integration_tests::root;

/// The top-level modules of a crate's `src` and, per module, the other
/// top-level modules it names through `crate::`.
fn graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut files = Vec::new();
    let mut stack = vec![src.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                files.push(p);
            }
        }
    }
    let module_of = |p: &Path| -> Option<String> {
        let rel = p.strip_prefix(src).unwrap();
        let first = rel.components().next()?.as_os_str().to_str()?.to_string();
        let name = first.trim_end_matches(".rs").to_string();
        (name != "lib" && name != "main" && name != "bin").then_some(name)
    };
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &files {
        if let Some(m) = module_of(f) {
            g.entry(m).or_default();
        }
    }
    let modules: BTreeSet<String> = g.keys().cloned().collect();
    for f in &files {
        let Some(m) = module_of(f) else { continue };
        let text = std::fs::read_to_string(f).unwrap();
        for line in text.lines() {
            let code = line.split("//").next().unwrap_or("");
            for (i, _) in code.match_indices("crate::") {
                let rest = &code[i + "crate::".len()..];
                let name: String = rest
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                // `use crate::{a, b}` names each.
                let names: Vec<String> = if rest.starts_with('{') {
                    rest[1..rest.find('}').unwrap_or(rest.len())]
                        .split(',')
                        .map(|s| s.trim().split("::").next().unwrap_or("").to_string())
                        .collect()
                } else {
                    vec![name]
                };
                for n in names {
                    if n != m && modules.contains(&n) {
                        g.get_mut(&m).unwrap().insert(n);
                    }
                }
            }
        }
    }
    g
}

/// A ring of `g`, if any: the modules along it, first repeated at the end.
fn ring(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == n) {
            let mut r = path[i..].to_vec();
            r.push(n.to_string());
            return Some(r);
        }
        if done.contains(n) {
            return None;
        }
        path.push(n.to_string());
        for m in &g[n] {
            if let Some(r) = visit(m, g, path, done) {
                return Some(r);
            }
        }
        path.pop();
        done.insert(n.to_string());
        None
    }
    let mut done = BTreeSet::new();
    g.keys()
        .find_map(|n| visit(n, g, &mut Vec::new(), &mut done))
}

#[test]
fn the_ring_finder_finds_a_ring_and_only_a_ring() {
    let g = |edges: &[(&str, &str)]| {
        let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (a, b) in edges {
            g.entry(a.to_string()).or_default().insert(b.to_string());
            g.entry(b.to_string()).or_default();
        }
        g
    };
    assert!(ring(&g(&[("a", "b"), ("b", "c"), ("a", "c")])).is_none());
    let r = ring(&g(&[("a", "b"), ("b", "c"), ("c", "a")])).unwrap();
    assert_eq!(r.first(), r.last());
    assert_eq!(r.len(), 4);
}

#[test]
fn no_crate_has_an_import_ring() {
    let crates = root().join("crates");
    let mut checked = 0;
    for e in std::fs::read_dir(&crates).unwrap() {
        let src = e.unwrap().path().join("src");
        if !src.is_dir() {
            continue;
        }
        let g = graph(&src);
        checked += g.len();
        if let Some(r) = ring(&g) {
            panic!("{}: import ring {}", src.display(), r.join(" -> "));
        }
    }
    assert!(checked > 50, "only {checked} modules found");
}

//! The source tree's rules (README "Layout", `src/lib.rs`): imports run downhill through the
//! stages, no two modules import each other even through others, and no file or function grows
//! past a screenful of screens. Read from the source text, so it needs no build of its own.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The stages in pipeline order: a module may use its own stage and those before it.
const STAGES: &[&[&str]] = &[
    &["error"],
    &["io", "progress", "backend", "random"],
    &["spectra"],
    &["physics"],
    &["render"],
    &["photo"],
    &["scene"],
    &["decoder"],
    &["simulate"],
    &["inspect"],
    &["learn"],
    &["video"],
    &["dataset"],
    &["rppg"],
    &["bench"],
    &["cli"],
];

const MAX_FILE_LINES: usize = 700;
const MAX_FN_LINES: usize = 150;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let path = entry.expect("a directory entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|x| x == "rs") {
            out.push(path);
        }
    }
}

/// `src/learn/refine/scene.rs` → `learn::refine::scene`; `src/video/mod.rs` → `video`.
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).expect("a file under src");
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if parts.last().is_some_and(|p| p == "mod") {
        parts.pop();
    }
    parts.join("::")
}

/// A file's text without its comment lines (a doc comment may name a module it does not use).
fn code_of(file: &Path) -> String {
    std::fs::read_to_string(file)
        .unwrap_or_else(|e| panic!("{}: {e}", file.display()))
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The modules of the crate and the modules each one names (`crate::a::b::…`, resolved to
/// the longest known module path).
fn import_graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let texts: BTreeMap<String, String> = files
        .iter()
        .filter(|f| !f.ends_with("main.rs") && !f.ends_with("lib.rs"))
        .map(|f| (module_of(&src, f), code_of(f)))
        .collect();
    let modules: BTreeSet<String> = texts.keys().cloned().collect();
    let mut graph = BTreeMap::new();
    for (module, text) in &texts {
        let mut uses = BTreeSet::new();
        for (at, _) in text.match_indices("crate::") {
            let path: String = text[at + 7..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
                .collect();
            let parts: Vec<&str> = path.split("::").filter(|p| !p.is_empty()).collect();
            let target = (1..=parts.len())
                .rev()
                .map(|k| parts[..k].join("::"))
                .find(|p| modules.contains(p));
            if let Some(t) = target.filter(|t| t != module) {
                uses.insert(t);
            }
        }
        graph.insert(module.clone(), uses);
    }
    graph
}

fn stage(module: &str) -> usize {
    let top = module.split("::").next().unwrap_or(module);
    STAGES
        .iter()
        .position(|s| s.contains(&top))
        .unwrap_or_else(|| panic!("module `{module}` is in no stage: add it to STAGES and lib.rs"))
}

#[test]
fn imports_run_downhill_through_the_stages() {
    let graph = import_graph();
    assert!(graph.len() > 30, "found only {} modules", graph.len());
    let mut uphill = Vec::new();
    for (module, uses) in &graph {
        for used in uses {
            if stage(used) > stage(module) {
                uphill.push(format!("{module} → {used}"));
            }
        }
    }
    assert!(
        uphill.is_empty(),
        "imports against the pipeline: {uphill:?}"
    );
}

#[test]
fn no_module_imports_itself_through_others() {
    let graph = import_graph();
    // Depth-first search for a back edge; report the cycle it closes.
    fn visit(
        m: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(m.to_string(), 1);
        stack.push(m.to_string());
        for next in graph.get(m).into_iter().flatten() {
            match state.get(next.as_str()).copied().unwrap_or(0) {
                1 => {
                    let from = stack.iter().position(|s| s == next).unwrap_or(0);
                    let mut cycle = stack[from..].to_vec();
                    cycle.push(next.clone());
                    return Some(cycle);
                }
                0 => {
                    if let Some(c) = visit(next, graph, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(m.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for m in graph.keys() {
        if state.get(m.as_str()).copied().unwrap_or(0) == 0 {
            let mut stack = Vec::new();
            if let Some(cycle) = visit(m, &graph, &mut state, &mut stack) {
                panic!("import cycle: {}", cycle.join(" → "));
            }
        }
    }
}

/// Lines of each `fn` body, as rustfmt lays them out (the closing brace at the fn's indent).
fn long_functions(text: &str) -> Vec<(usize, String, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let trimmed = line.trim_start();
        let indent = line.len() - trimmed.len();
        let signature = trimmed
            .trim_start_matches("pub ")
            .trim_start_matches("pub(crate) ")
            .trim_start_matches("pub(super) ")
            .trim_start_matches("const ");
        if !signature.starts_with("fn ") || line.trim_end().ends_with(';') {
            continue;
        }
        let close = " ".repeat(indent) + "}";
        if let Some(end) = lines[i + 1..].iter().position(|l| *l == close) {
            let name: String = signature[3..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            out.push((i + 1, name, end + 2));
        }
    }
    out
}

#[test]
fn files_and_functions_fit_on_screens() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    rust_files(&root.join("src"), &mut files);
    rust_files(&root.join("examples"), &mut files);
    let mut too_long = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).expect("a source file");
        let n = text.lines().count();
        if n > MAX_FILE_LINES {
            too_long.push(format!("{}: {n} lines", f.display()));
        }
        for (line, name, len) in long_functions(&text) {
            if len > MAX_FN_LINES {
                too_long.push(format!("{}:{line} fn {name}: {len} lines", f.display()));
            }
        }
    }
    assert!(files.len() > 30, "found only {} files", files.len());
    assert!(too_long.is_empty(), "split these: {too_long:?}");
}

#[test]
fn the_function_measure_counts_what_it_should() {
    let text = "fn a() {\n    1\n}\n\npub fn b(\n    x: u8,\n) -> u8 {\n    x\n}\n";
    let got = long_functions(text);
    assert_eq!(got, vec![(1, "a".to_string(), 3), (5, "b".to_string(), 5)]);
}

//! The docs cannot rot: every command in a fenced `sh` block of README.md
//! and docs/*.md is run here, from the repository root, and must end with
//! the exit status the doc gives it (0 unless marked). The README stays a
//! front door of at most 400 lines, every relative link in the docs
//! points at a file (and heading) that exists, and every repository path
//! the prose names exists.
//!
//! The conventions (written down for authors in docs/testing.md):
//! - A block opened with ```` ```sh ```` holds commands; anything else
//!   (text, a config excerpt, output) goes in ```` ```text ````,
//!   ```` ```toml ```` and so on. Every fence names its language, so no
//!   command hides in an unmarked block.
//! - A command is a line; it goes on over a line that ends with `\` or
//!   while a quote is open. Lines that start with `#` are comments.
//! - A trailing comment can mark the command:
//!   - `# exit N`: the expected exit status is N;
//!   - `# exit N or M: WHY`: either (a real-time run whose outcome
//!     depends on the machine's load: 0 levitated, 1 the rotor touched
//!     down unasked; the example's text says so);
//!   - `# long`: a reproduction run of minutes; run only with
//!     `AMB_DOCS_LONG=1`, else skipped with a note;
//!   - `# needs PROGRAM`: skipped with a note when PROGRAM is not on `PATH`;
//!   - `# not run: REASON`: never run (root, real hardware, writes into the
//!     checkout), printed with its reason. A command with `sudo` must carry
//!     this mark.
//! - `target/release/` in a command is the directory of the built binaries
//!   (`$CARGO_TARGET_DIR/release`), and `cargo run --release --bin NAME --`
//!   runs that binary directly. Other `cargo` commands are not run (cargo
//!   inside `cargo test` would wait on the build directory's lock): the
//!   packages (`-p`), test targets (`--test`) and benches (`--bench`) they
//!   name must exist.
//! - `hil/vcan-guest` commands run only where the guest runs
//!   ([`amb_integration_tests::guest`]: not with `AMB_SKIP_GUEST=1`), else
//!   they are skipped with a note.
//! - `hil/run-tests` cannot run inside a test (it runs this test); the test
//!   asserts instead that `.ci/run` executes it. `hil/fuzz` and
//!   `hil/bench-sweep` call cargo and are `# long` or not run.
//! - Outputs go under `/tmp`; the test checks that no command left a new
//!   file in the checkout.
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use amb_integration_tests::{bin_dir, guest, root, serial};

/// The longest a documented command may take before it is killed.
const COMMAND_TIMEOUT: Duration = Duration::from_secs(600);

/// README.md and docs/*.md, relative to the root, in a fixed order.
fn doc_files() -> Vec<PathBuf> {
    let mut v = vec![PathBuf::from("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root().join("docs"))
        .expect("docs/ exists")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .map(|p| p.strip_prefix(root()).unwrap().to_path_buf())
        .collect();
    docs.sort();
    v.extend(docs);
    v
}

fn read(rel: &Path) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{}: {e}", rel.display()))
}

/// A fenced block: the line its fence opens on (1-based), its language and
/// its lines (the fence's indentation removed).
struct Block {
    line: usize,
    lang: String,
    lines: Vec<(usize, String)>,
}

/// Every fenced block of `text`; panics naming `file` on an unclosed fence.
fn blocks(file: &Path, text: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut open: Option<(Block, usize, String)> = None;
    for (i, l) in text.lines().enumerate() {
        let trimmed = l.trim_start();
        let indent = l.len() - trimmed.len();
        match &mut open {
            None => {
                if let Some(rest) = trimmed.strip_prefix("```") {
                    let fence = "`".repeat(3 + rest.chars().take_while(|c| *c == '`').count());
                    let lang = rest.trim_start_matches('`').trim().to_string();
                    open = Some((
                        Block {
                            line: i + 1,
                            lang,
                            lines: Vec::new(),
                        },
                        indent,
                        fence,
                    ));
                }
            }
            Some((b, ind, fence)) => {
                if trimmed.starts_with(fence.as_str()) && trimmed.trim_matches('`').is_empty() {
                    out.push(open.take().unwrap().0);
                } else {
                    let cut = l.len().min(*ind).min(indent);
                    b.lines.push((i + 1, l[cut..].to_string()));
                }
            }
        }
    }
    if let Some((b, _, _)) = open {
        panic!("{}:{}: fence never closed", file.display(), b.line);
    }
    out
}

/// Scans shell text `s` from quote state `q` (None: outside quotes) up to
/// its comment: the quote state at the end (or where the comment starts)
/// and the byte index of the comment's `#` (unquoted, at the start or
/// after whitespace), if any.
fn scan(s: &str, mut q: Option<char>) -> (Option<char>, Option<usize>) {
    let mut esc = false;
    let mut prev_ws = true;
    for (i, c) in s.char_indices() {
        match q {
            Some('\'') => {
                if c == '\'' {
                    q = None
                }
            }
            Some(_) => {
                if esc {
                    esc = false
                } else if c == '\\' {
                    esc = true
                } else if c == '"' {
                    q = None
                }
            }
            None => {
                if esc {
                    esc = false
                } else if c == '\\' {
                    esc = true
                } else if c == '\'' || c == '"' {
                    q = Some(c)
                } else if c == '#' && prev_ws {
                    return (None, Some(i));
                }
            }
        }
        prev_ws = c.is_whitespace();
    }
    (q, None)
}

/// The quote state after the line `s`, starting from `q`.
fn quote_state(s: &str, q: Option<char>) -> Option<char> {
    scan(s, q).0
}

/// The byte index of the comment `#` of the command `cmd`, if any.
fn comment_start(cmd: &str) -> Option<usize> {
    scan(cmd, None).1
}

/// What a command's trailing comment asks for.
#[derive(Debug, Default, PartialEq)]
struct Marks {
    exit: i32,
    /// `# exit N or M`: M is accepted too.
    exit_or: Option<i32>,
    long: bool,
    needs: Vec<String>,
    not_run: Option<String>,
}

fn marks(comment: &str, at: &str) -> Marks {
    let mut m = Marks::default();
    let c = comment.trim_start_matches('#').trim();
    if let Some(rest) = c.strip_prefix("exit ") {
        let n: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
        m.exit = n
            .parse()
            .unwrap_or_else(|_| panic!("{at}: `# exit N` needs a number: {comment}"));
        if let Some(alt) = rest[n.len()..].trim_start().strip_prefix("or ") {
            let k: String = alt.chars().take_while(|c| c.is_ascii_digit()).collect();
            m.exit_or =
                Some(k.parse().unwrap_or_else(|_| {
                    panic!("{at}: `# exit N or M` needs two numbers: {comment}")
                }));
        }
    } else if c == "long" || c.starts_with("long:") || c.starts_with("long ") {
        m.long = true;
    } else if let Some(rest) = c.strip_prefix("needs ") {
        for w in rest.split_whitespace() {
            m.needs.push(w.trim_end_matches([':', ',']).to_string());
            if w.ends_with(':') {
                break;
            }
        }
    } else if let Some(rest) = c.strip_prefix("not run:") {
        m.not_run = Some(rest.trim().to_string());
    }
    m
}

/// One documented command.
#[derive(Debug)]
struct DocCommand {
    at: String,
    shell: String,
    marks: Marks,
}

/// The commands of an `sh` block.
fn commands(file: &Path, b: &Block) -> Vec<DocCommand> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut start = 0;
    let mut q: Option<char> = None;
    for (n, l) in &b.lines {
        if cur.is_empty() {
            let t = l.trim();
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            start = *n;
        }
        q = quote_state(l, q);
        if q.is_none() && l.trim_end().ends_with('\\') {
            cur.push_str(l.trim_end().trim_end_matches('\\'));
            cur.push(' ');
            continue;
        }
        cur.push_str(l);
        if q.is_some() {
            cur.push('\n');
            continue;
        }
        let at = format!("{}:{start}", file.display());
        let (shell, comment) = match comment_start(&cur) {
            Some(i) => (cur[..i].trim().to_string(), cur[i..].trim().to_string()),
            None => (cur.trim().to_string(), String::new()),
        };
        let marks = marks(&comment, &at);
        out.push(DocCommand { at, shell, marks });
        cur.clear();
    }
    assert!(
        cur.is_empty(),
        "{}:{start}: command never ends (open quote or trailing `\\`)",
        file.display()
    );
    out
}

/// Every documented command, in document order.
fn all_commands() -> Vec<DocCommand> {
    let mut v = Vec::new();
    for f in doc_files() {
        let text = read(&f);
        for b in blocks(&f, &text) {
            if b.lang == "sh" {
                v.extend(commands(&f, &b));
            }
        }
    }
    v
}

fn on_path(program: &str) -> bool {
    std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).any(|d| d.join(program).is_file()))
        .unwrap_or(false)
}

/// The workspace packages: name -> directory.
fn packages() -> Vec<(String, PathBuf)> {
    let mut v = Vec::new();
    let mut dirs = vec![root().join("tests")];
    for e in std::fs::read_dir(root().join("crates")).unwrap() {
        dirs.push(e.unwrap().path());
    }
    for d in dirs {
        let Ok(t) = std::fs::read_to_string(d.join("Cargo.toml")) else {
            continue;
        };
        if let Some(name) = t
            .lines()
            .skip_while(|l| l.trim() != "[package]")
            .find_map(|l| l.trim().strip_prefix("name = "))
        {
            v.push((name.trim_matches('"').to_string(), d));
        }
    }
    v
}

/// A `cargo` command is checked, not run: its `-p`, `--test`, `--bench`
/// must name what exists. Returns the note to print.
fn check_cargo(c: &DocCommand) -> String {
    let words: Vec<&str> = c.shell.split_whitespace().collect();
    let pkgs = packages();
    let mut dirs: Vec<PathBuf> = Vec::new();
    let mut i = 0;
    while i < words.len() {
        let w = words[i];
        let arg = words.get(i + 1).copied().unwrap_or("");
        match w {
            "-p" | "--package" => {
                let d = pkgs.iter().find(|(n, _)| n == arg).unwrap_or_else(|| {
                    panic!("{}: no workspace package `{arg}`: {}", c.at, c.shell)
                });
                dirs.push(d.1.clone());
                i += 1;
            }
            "--lib" if arg.contains("::") => {
                let module: Vec<&str> = arg.split("::").collect();
                let search: Vec<PathBuf> = if dirs.is_empty() {
                    pkgs.iter().map(|p| p.1.clone()).collect()
                } else {
                    dirs.clone()
                };
                let rel = module.join("/");
                assert!(
                    search.iter().any(|d| {
                        let src = d.join("src");
                        src.join(format!("{rel}.rs")).is_file()
                            || src.join(&rel).join("mod.rs").is_file()
                    }),
                    "{}: no module file src/{rel}.rs in {search:?}: {}",
                    c.at,
                    c.shell
                );
                i += 1;
            }
            "--test" | "--bench" | "--example" => {
                let sub = match w {
                    "--test" => "tests",
                    "--bench" => "benches",
                    _ => "examples",
                };
                let search: Vec<PathBuf> = if dirs.is_empty() {
                    pkgs.iter().map(|p| p.1.clone()).collect()
                } else {
                    dirs.clone()
                };
                assert!(
                    search
                        .iter()
                        .any(|d| d.join(sub).join(format!("{arg}.rs")).is_file()),
                    "{}: no {sub}/{arg}.rs in {search:?}: {}",
                    c.at,
                    c.shell
                );
                i += 1;
            }
            _ => {}
        }
        i += 1;
    }
    format!(
        "{}: checked, not run (cargo inside cargo test): {}",
        c.at, c.shell
    )
}

/// `cargo run --release --bin NAME -- ARGS` as the built binary.
fn cargo_run_as_binary(shell: &str) -> Option<String> {
    let rest = shell.strip_prefix("cargo run --release --bin ")?;
    let (name, args) = rest.split_once(" -- ").unwrap_or((rest, ""));
    Some(format!("target/release/{} {args}", name.trim()))
}

fn untracked() -> Option<BTreeSet<String>> {
    let out = Command::new("git")
        .args(["status", "--porcelain", "--untracked-files=all"])
        .current_dir(root())
        .output()
        .ok()?;
    out.status.success().then(|| {
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(str::to_string)
            .collect()
    })
}

/// Runs `shell` with bash from the root; its exit status (`None`: killed
/// by a signal or the timeout) and its output for a failure message.
fn run(shell: &str) -> (Option<i32>, String) {
    let bins = bin_dir();
    let script = shell.replace("target/release/", &format!("{}/", bins.display()));
    let out_path = std::env::temp_dir().join(format!("amb-docs-{}.out", std::process::id()));
    let out_file = std::fs::File::create(&out_path).unwrap();
    let mut child = Command::new("bash")
        .args(["-c", &script])
        .current_dir(root())
        .stdin(Stdio::null())
        .stdout(out_file.try_clone().unwrap())
        .stderr(out_file)
        .spawn()
        .expect("spawn bash");
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s.code();
        }
        if t0.elapsed() > COMMAND_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let text = std::fs::read_to_string(&out_path).unwrap_or_default();
    let _ = std::fs::remove_file(&out_path);
    (status, text)
}

fn tail(s: &str, n: usize) -> String {
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

#[test]
fn every_documented_command_runs_with_its_documented_exit_status() {
    let _serial = serial();
    let cmds = all_commands();
    assert!(cmds.len() > 20, "only {} commands found", cmds.len());
    let long = std::env::var("AMB_DOCS_LONG").as_deref() == Ok("1");
    let have_guest = guest().is_some();
    let before = untracked();
    let mut notes = Vec::new();
    let mut failures = Vec::new();
    let mut ran = 0;
    let t_all = Instant::now();
    for c in &cmds {
        let s = c.shell.as_str();
        if s.split_whitespace().any(|w| w == "sudo") {
            assert!(
                c.marks.not_run.is_some(),
                "{}: a sudo command needs `# not run: REASON`: {s}",
                c.at
            );
        }
        if let Some(why) = &c.marks.not_run {
            notes.push(format!("{}: not run ({why}): {s}", c.at));
            continue;
        }
        let words: Vec<&str> = s.split_whitespace().collect();
        let first_cmd = words
            .iter()
            .find(|w| !w.contains('='))
            .copied()
            .unwrap_or("");
        if first_cmd == "hil/run-tests" {
            let ci = read(Path::new(".ci/run"));
            assert!(
                ci.lines().any(|l| {
                    let l = l.trim();
                    !l.starts_with('#') && l.split_whitespace().any(|w| w == "hil/run-tests")
                }),
                ".ci/run does not run hil/run-tests:\n{ci}"
            );
            notes.push(format!(
                "{}: not run inside a test; .ci/run executes it: {s}",
                c.at
            ));
            continue;
        }
        let shell = match cargo_run_as_binary(s) {
            Some(b) => b,
            None if first_cmd == "cargo" => {
                notes.push(check_cargo(c));
                continue;
            }
            None => s.to_string(),
        };
        if c.marks.long && !long {
            notes.push(format!("{}: long, run with AMB_DOCS_LONG=1: {s}", c.at));
            continue;
        }
        if let Some(p) = c.marks.needs.iter().find(|p| !on_path(p)) {
            notes.push(format!("{}: skipped, `{p}` is not on PATH: {s}", c.at));
            continue;
        }
        if s.contains("hil/vcan-guest") && !have_guest {
            notes.push(format!(
                "{}: skipped, no vcan guest (AMB_SKIP_GUEST=1): {s}",
                c.at
            ));
            continue;
        }
        let t0 = Instant::now();
        let (status, out) = run(&shell);
        ran += 1;
        eprintln!(
            "docs: {:6.1} s  exit {:?}  {}: {s}",
            t0.elapsed().as_secs_f64(),
            status,
            c.at
        );
        if status != Some(c.marks.exit) && (status.is_none() || status != c.marks.exit_or) {
            failures.push(format!(
                "{}: exit {status:?}, the doc says {}: {s}\n{}",
                c.at,
                c.marks.exit,
                tail(&out, 15)
            ));
        }
    }
    eprintln!(
        "docs: {ran} commands run in {:.1} s, {} not run:",
        t_all.elapsed().as_secs_f64(),
        notes.len()
    );
    for n in &notes {
        eprintln!("  {n}");
    }
    if let (Some(b), Some(a)) = (before, untracked()) {
        let new: Vec<&String> = a.difference(&b).collect();
        assert!(
            new.is_empty(),
            "documented commands wrote into the checkout: {new:?}"
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn the_readme_is_a_front_door_of_at_most_400_lines() {
    let n = read(Path::new("README.md")).lines().count();
    assert!(
        n <= 400,
        "README.md has {n} lines (at most 400): move detail into docs/"
    );
}

#[test]
fn every_fence_names_its_language() {
    for f in doc_files() {
        for b in blocks(&f, &read(&f)) {
            assert!(
                !b.lang.is_empty(),
                "{}:{}: a fence without a language (sh for commands, text for the rest)",
                f.display(),
                b.line
            );
        }
    }
}

/// GitHub's anchor of a heading: lower case, punctuation other than `-`
/// and `_` dropped, spaces as `-`.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == '-' || *c == '_' || *c == ' ')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The lines of `text` outside fenced blocks (the fence lines dropped too),
/// with their line numbers (1-based).
fn prose_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    let mut fence = false;
    text.lines().enumerate().filter_map(move |(i, l)| {
        if l.trim_start().starts_with("```") {
            fence = !fence;
            return None;
        }
        (!fence).then_some((i + 1, l))
    })
}

fn anchors(text: &str) -> BTreeSet<String> {
    prose_lines(text)
        .filter(|(_, l)| l.starts_with('#'))
        .map(|(_, l)| anchor(l.trim_start_matches('#')))
        .collect()
}

/// The targets of the inline links `[text](target)` of `text`, outside
/// code, with their line numbers.
fn links(text: &str) -> Vec<(usize, String)> {
    let mut v = Vec::new();
    for (line, l) in prose_lines(text) {
        // drop inline code spans
        let mut plain = String::new();
        let mut in_code = false;
        for c in l.chars() {
            if c == '`' {
                in_code = !in_code;
            } else if !in_code {
                plain.push(c);
            }
        }
        let mut rest = plain.as_str();
        while let Some(p) = rest.find("](") {
            let after = &rest[p + 2..];
            let Some(end) = after.find(')') else { break };
            v.push((line, after[..end].to_string()));
            rest = &after[end..];
        }
    }
    v
}

#[test]
fn every_relative_link_points_at_a_file_that_exists() {
    let mut bad = Vec::new();
    let mut n = 0;
    for f in doc_files() {
        let text = read(&f);
        let dir = f.parent().unwrap_or(Path::new(""));
        for (line, target) in links(&text) {
            if target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            n += 1;
            let (path, frag) = target.split_once('#').unwrap_or((&target, ""));
            let file = if path.is_empty() {
                f.clone()
            } else {
                dir.join(path)
            };
            let full = root().join(&file);
            if !full.exists() {
                bad.push(format!("{}:{line}: {target}: no such file", f.display()));
                continue;
            }
            if !frag.is_empty() && full.extension().is_some_and(|e| e == "md") {
                let text = std::fs::read_to_string(&full).unwrap();
                if !anchors(&text).contains(frag) {
                    bad.push(format!("{}:{line}: {target}: no such heading", f.display()));
                }
            }
        }
    }
    assert!(n > 10, "only {n} relative links found");
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn the_parser_splits_commands_and_reads_their_marks() {
    let text = "```sh\n# a comment\na --x \\\n  --y  # exit 4\nb 'q # not a comment\n still q' # long\nc # not run: root\nd # needs cyclictest\n```\n";
    let bs = blocks(Path::new("t.md"), text);
    assert_eq!(bs.len(), 1);
    let cs = commands(Path::new("t.md"), &bs[0]);
    let shells: Vec<&str> = cs.iter().map(|c| c.shell.as_str()).collect();
    assert_eq!(
        shells,
        ["a --x    --y", "b 'q # not a comment\n still q'", "c", "d"]
    );
    assert_eq!(cs[0].marks.exit, 4);
    let m = marks("# exit 0 or 1: timing", "here");
    assert_eq!((m.exit, m.exit_or), (0, Some(1)));
    assert!(cs[1].marks.long);
    assert_eq!(cs[2].marks.not_run.as_deref(), Some("root"));
    assert_eq!(cs[3].marks.needs, ["cyclictest"]);
    assert_eq!(
        cargo_run_as_binary("cargo run --release --bin amb -- hil --json").as_deref(),
        Some("target/release/amb hil --json")
    );
    assert_eq!(
        anchor("Known limits of this version"),
        "known-limits-of-this-version"
    );
    assert_eq!(
        anchor("Sensitivity (ISO 14839-3)"),
        "sensitivity-iso-14839-3"
    );
}

/// Paths the docs name that are not in the checkout on purpose.
const NOT_IN_THE_CHECKOUT: &[(&str, &str)] = &[
    (
        "configs/boards/myboard.toml",
        "the reader's own board profile (board-bringup.md, step 2)",
    ),
    (
        "configs/boards/myboard.dbc",
        "the reader's own board's DBC (board-bringup.md, step 3)",
    ),
    ("hil/.cache", "made by hil/install-deps, gitignored"),
    (
        "hil/.cache/py",
        "the checkers' Python venv, made by hil/install-deps",
    ),
    ("hil/.cache/last-console.log", "written by hil/vcan-guest"),
];

/// `a{b,c}d` as `abd`, `acd` (one brace group).
fn expand_braces(p: &str) -> Vec<String> {
    match (p.find('{'), p.find('}')) {
        (Some(a), Some(b)) if a < b => p[a + 1..b]
            .split(',')
            .map(|alt| format!("{}{alt}{}", &p[..a], &p[b + 1..]))
            .collect(),
        _ => vec![p.to_string()],
    }
}

/// The repository paths named in the prose of `text` (outside fences):
/// words that start with a top-level directory of the checkout.
fn named_paths(text: &str) -> Vec<(usize, String)> {
    const TOP: &[&str] = &[
        "crates/", "configs/", "tests/", "hil/", "systemd/", "docs/", ".ci/",
    ];
    let mut v = Vec::new();
    for (line, l) in prose_lines(text) {
        for w in l.split(|c: char| c.is_whitespace() || "`()[]|\"'".contains(c)) {
            let w = w.trim_end_matches([':', ',', '.', ';']);
            if !TOP.iter().any(|t| w.starts_with(t)) || w.contains(['<', '*', '$']) {
                continue;
            }
            v.extend(expand_braces(w).into_iter().map(|p| (line, p)));
        }
    }
    v
}

#[test]
fn every_path_the_docs_name_exists() {
    let mut bad = Vec::new();
    let mut n = 0;
    for f in doc_files() {
        for (line, p) in named_paths(&read(&f)) {
            n += 1;
            let p = p.trim_end_matches('/');
            if NOT_IN_THE_CHECKOUT.iter().any(|(q, _)| *q == p) {
                continue;
            }
            if !root().join(p).exists() {
                bad.push(format!("{}:{line}: {p}", f.display()));
            }
        }
    }
    assert!(n > 50, "only {n} paths found");
    assert!(
        bad.is_empty(),
        "paths named in the docs that do not exist:\n{}",
        bad.join("\n")
    );
}

/// The rows `| N | meaning |` of the README's "Exit codes" table.
fn readme_exit_codes() -> Vec<(u8, String)> {
    let text = read(Path::new("README.md"));
    let section = text
        .split("\n## Exit codes\n")
        .nth(1)
        .expect("README.md has an `## Exit codes` section");
    let section = section.split("\n## ").next().unwrap();
    section
        .lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l
                .trim()
                .trim_matches('|')
                .split('|')
                .map(str::trim)
                .collect();
            let code = cells.first()?.parse().ok()?;
            Some((code, cells.get(1)?.to_string()))
        })
        .collect()
}

#[test]
fn the_readme_exit_code_table_is_the_one_the_binaries_print() {
    let table = readme_exit_codes();
    let codes: Vec<u8> = table.iter().map(|r| r.0).collect();
    let expected: Vec<u8> = (0..codes.len() as u8).collect();
    assert_eq!(codes, expected, "README.md: codes 0.. in order, once each");
    for bin in ["amb", "amb-plant", "amb-ctrl"] {
        let out = Command::new(bin_dir().join(bin))
            .arg("--help")
            .current_dir(root())
            .output()
            .expect("spawn");
        let help = String::from_utf8_lossy(&out.stdout);
        let Some(rest) = help.split("Exit codes:\n").nth(1) else {
            eprintln!("{bin} --help prints no exit-code table: README.md's table not compared");
            continue;
        };
        let printed: Vec<(u8, String)> = rest
            .lines()
            .map_while(|l| {
                let l = l.trim();
                let (code, meaning) = l.split_once(char::is_whitespace)?;
                Some((code.parse().ok()?, meaning.trim().to_string()))
            })
            .collect();
        assert_eq!(
            table, printed,
            "README.md's exit codes against `{bin} --help`"
        );
    }
}

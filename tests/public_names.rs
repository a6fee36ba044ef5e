//! One vocabulary: no two public types of the workspace share a name.
//!
//! Scans the library and binary sources of every package (`crates/*/src`, `src`,
//! `shaders`) for public `struct`, `enum`, `trait`, `type` and `union` items and fails,
//! naming the files and lines, when a name is defined twice. Not counted: items with a
//! restricted visibility (`pub(crate)`, `pub(super)`, `pub(in ...)`, `pub(self)`),
//! `#[deprecated]` items (the old names kept for one release), items inside
//! `#[cfg(test)]` modules, and each crate's own `Error` and `Result` (one of each per
//! crate is the convention; two in one crate are still a collision).
//!
//! The scanner is a small lexer, not a parser: comments, string and character literals
//! are blanked first, so braces and keywords inside them do not count.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A public type item found in a source file.
#[derive(Clone, Debug, PartialEq)]
struct Item {
    name: String,
    kind: String,
    line: usize,
}

/// Names every crate may define once for itself.
const PER_CRATE: [&str; 2] = ["Error", "Result"];

#[derive(Clone, Debug, PartialEq)]
enum Token {
    Ident(String),
    Punct(char),
}

/// `source` with comments, string literals and character literals replaced by spaces
/// (newlines kept, so line numbers stay).
fn blank_literals(source: &str) -> String {
    let c: Vec<char> = source.chars().collect();
    let mut out = String::with_capacity(source.len());
    let blank = |out: &mut String, ch: char| out.push(if ch == '\n' { '\n' } else { ' ' });
    let mut i = 0;
    while i < c.len() {
        if c[i] == '/' && at(&c, i + 1) == Some('/') {
            while i < c.len() && c[i] != '\n' {
                out.push(' ');
                i += 1;
            }
        } else if c[i] == '/' && at(&c, i + 1) == Some('*') {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && at(&c, i + 1) == Some('*') {
                    depth += 1;
                    out.push_str("  ");
                    i += 2;
                } else if c[i] == '*' && at(&c, i + 1) == Some('/') {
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
        } else if (c[i] == 'r' || (c[i] == 'b' && at(&c, i + 1) == Some('r')))
            && (i == 0 || !is_ident_char(c[i - 1]))
            && {
                let start = if c[i] == 'b' { i + 2 } else { i + 1 };
                let hashes = c[start..].iter().take_while(|&&h| h == '#').count();
                c.get(start + hashes) == Some(&'"')
            }
        {
            // Raw string: r"..." or r#"..."# (also br).
            let start = if c[i] == 'b' { i + 2 } else { i + 1 };
            let hashes = c[start..].iter().take_while(|&&h| h == '#').count();
            let body = start + hashes + 1;
            for _ in i..body {
                out.push(' ');
            }
            i = body;
            while i < c.len() {
                if c[i] == '"'
                    && c[i + 1..]
                        .iter()
                        .take(hashes)
                        .filter(|&&h| h == '#')
                        .count()
                        == hashes
                {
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
                if c[i] == '\\' && i + 1 < c.len() {
                    blank(&mut out, c[i]);
                    i += 1;
                }
                blank(&mut out, c[i]);
                i += 1;
            }
            out.push(' ');
            i += 1;
        } else if c[i] == '\'' {
            // A character literal ('x', '\n', '\u{7f}'), not a lifetime ('a).
            let end = if at(&c, i + 1) == Some('\\') {
                // Past the escaped character, so that '\'' ends at its last quote.
                c.get(i + 3..)
                    .and_then(|tail| tail.iter().position(|&q| q == '\''))
                    .map(|p| i + 3 + p)
            } else if at(&c, i + 2) == Some('\'') {
                Some(i + 2)
            } else {
                None
            };
            match end {
                Some(end) => {
                    for _ in i..=end {
                        out.push(' ');
                    }
                    i = end + 1;
                }
                None => {
                    out.push('\'');
                    i += 1;
                }
            }
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out
}

/// `c[j]`, if any.
fn at(c: &[char], j: usize) -> Option<char> {
    c.get(j).copied()
}

fn is_ident_char(ch: char) -> bool {
    ch.is_alphanumeric() || ch == '_'
}

/// Identifiers and punctuation of blanked source, with their line numbers.
fn tokens(code: &str) -> Vec<(Token, usize)> {
    let mut out = Vec::new();
    for (n, line) in code.lines().enumerate() {
        let mut chars = line.char_indices().peekable();
        while let Some((start, ch)) = chars.next() {
            if is_ident_char(ch) {
                let mut end = start + ch.len_utf8();
                while let Some(&(k, next)) = chars.peek() {
                    if !is_ident_char(next) {
                        break;
                    }
                    end = k + next.len_utf8();
                    chars.next();
                }
                out.push((Token::Ident(line[start..end].to_string()), n + 1));
            } else if !ch.is_whitespace() {
                out.push((Token::Punct(ch), n + 1));
            }
        }
    }
    out
}

fn ident(t: Option<&(Token, usize)>) -> Option<&str> {
    match t {
        Some((Token::Ident(s), _)) => Some(s),
        _ => None,
    }
}

fn punct(t: Option<&(Token, usize)>, ch: char) -> bool {
    matches!(t, Some((Token::Punct(p), _)) if *p == ch)
}

/// The index after the group opened at `open` (a `(`, `[` or `{`).
fn skip_group(toks: &[(Token, usize)], open: usize) -> usize {
    let mut depth = 0i32;
    let mut i = open;
    while i < toks.len() {
        if let Token::Punct(p) = toks[i].0 {
            match p {
                '(' | '[' | '{' => depth += 1,
                ')' | ']' | '}' => {
                    depth -= 1;
                    if depth == 0 {
                        return i + 1;
                    }
                }
                _ => {}
            }
        }
        i += 1;
    }
    toks.len()
}

/// The public type items of one source file (see the module documentation).
fn public_types(source: &str) -> Vec<Item> {
    scan(source).0
}

/// The public type items of one source file, and the names of the file modules it
/// declares under `#[cfg(test)]` (`#[cfg(test)] mod tests;`), whose files are skipped.
fn scan(source: &str) -> (Vec<Item>, Vec<String>) {
    let toks = tokens(&blank_literals(source));
    let mut items = Vec::new();
    let mut test_files = Vec::new();
    let (mut deprecated, mut cfg_test) = (false, false);
    let mut i = 0;
    while i < toks.len() {
        // Attributes: remember `deprecated` and `cfg(test)` for the next item.
        if punct(toks.get(i), '#') {
            let mut open = i + 1;
            let inner = punct(toks.get(open), '!');
            if inner {
                open += 1;
            }
            if punct(toks.get(open), '[') {
                let end = skip_group(&toks, open);
                let words: Vec<&str> = toks[open..end]
                    .iter()
                    .filter_map(|(t, _)| match t {
                        Token::Ident(s) => Some(s.as_str()),
                        _ => None,
                    })
                    .collect();
                if !inner {
                    match words.first() {
                        Some(&"deprecated") => deprecated = true,
                        Some(&"cfg") if words.contains(&"test") && !words.contains(&"not") => {
                            cfg_test = true
                        }
                        _ => {}
                    }
                }
                i = end;
                continue;
            }
        }
        match ident(toks.get(i)) {
            Some("mod") if cfg_test => {
                // A test module: skip its body (or its `;`).
                let mut j = i + 1;
                while j < toks.len() && !punct(toks.get(j), '{') && !punct(toks.get(j), ';') {
                    j += 1;
                }
                i = if punct(toks.get(j), '{') {
                    skip_group(&toks, j)
                } else {
                    if let Some(name) = ident(toks.get(j - 1)) {
                        test_files.push(name.to_string());
                    }
                    j + 1
                };
                (deprecated, cfg_test) = (false, false);
                continue;
            }
            Some("pub") => {
                let mut j = i + 1;
                let restricted = punct(toks.get(j), '(');
                if restricted {
                    j = skip_group(&toks, j);
                }
                while matches!(
                    ident(toks.get(j)),
                    Some("unsafe" | "const" | "async" | "extern" | "auto")
                ) {
                    j += 1;
                }
                if let Some(kind @ ("struct" | "enum" | "trait" | "type" | "union")) =
                    ident(toks.get(j))
                    && let Some(name) = ident(toks.get(j + 1))
                    && !restricted
                    && !deprecated
                {
                    items.push(Item {
                        name: name.to_string(),
                        kind: kind.to_string(),
                        line: toks[j + 1].1,
                    });
                }
                // `mod` keeps the attributes: the `mod` arm below reads them.
                if ident(toks.get(j)).is_some_and(|k| k != "mod") {
                    (deprecated, cfg_test) = (false, false);
                }
                i = j;
                continue;
            }
            Some(
                "struct" | "enum" | "trait" | "type" | "union" | "fn" | "const" | "static" | "impl"
                | "use" | "mod" | "macro_rules" | "let",
            ) => (deprecated, cfg_test) = (false, false),
            _ => {}
        }
        if punct(toks.get(i), ';') || punct(toks.get(i), '{') || punct(toks.get(i), '}') {
            (deprecated, cfg_test) = (false, false);
        }
        i += 1;
    }
    (items, test_files)
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<_> = entries.filter_map(|e| e.ok()).map(|e| e.path()).collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// `(package directory, source files)` of every package's library and binaries.
fn workspace_sources(root: &Path) -> Vec<(PathBuf, Vec<PathBuf>)> {
    let mut packages = vec![(root.to_path_buf(), root.join("src"))];
    let mut crates: Vec<PathBuf> = std::fs::read_dir(root.join("crates"))
        .expect("the workspace's crates/ directory")
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.join("Cargo.toml").is_file())
        .collect();
    crates.sort();
    packages.extend(crates.into_iter().map(|p| (p.clone(), p.join("src"))));
    packages.push((root.join("shaders"), root.join("shaders")));
    packages
        .into_iter()
        .map(|(package, dir)| {
            let mut files = Vec::new();
            rust_files(&dir, &mut files);
            (package, files)
        })
        .collect()
}

#[test]
fn no_two_public_types_share_a_name() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // name -> (package, file, line, kind)
    let mut found: BTreeMap<String, Vec<(PathBuf, PathBuf, usize, String)>> = BTreeMap::new();
    let mut files = 0;
    for (package, sources) in workspace_sources(root) {
        // Files of modules declared `#[cfg(test)] mod name;` are test code.
        let mut skipped: Vec<PathBuf> = Vec::new();
        let mut scanned = Vec::new();
        for file in &sources {
            let source = std::fs::read_to_string(file).expect("a readable source file");
            let (items, test_modules) = scan(&source);
            let stem = file
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or_default();
            let dir = file.parent().unwrap_or(root);
            let module_dir = if matches!(stem, "mod" | "lib" | "main") {
                dir.to_path_buf()
            } else {
                dir.join(stem)
            };
            for m in test_modules {
                skipped.push(module_dir.join(format!("{m}.rs")));
                skipped.push(module_dir.join(&m).join("mod.rs"));
            }
            scanned.push((file.clone(), items));
        }
        for (file, items) in scanned {
            if skipped.contains(&file) {
                continue;
            }
            files += 1;
            for item in items {
                let relative = file.strip_prefix(root).unwrap_or(&file).to_path_buf();
                found.entry(item.name).or_default().push((
                    package.clone(),
                    relative,
                    item.line,
                    item.kind,
                ));
            }
        }
    }
    let total: usize = found.values().map(Vec::len).sum();
    println!(
        "{total} public type items in {files} files, {} names",
        found.len()
    );
    // The scan found the workspace (an empty scan would pass vacuously).
    assert!(files > 50 && total > 100, "{files} files, {total} items");
    for known in [
        "TriMesh",
        "MassSpringSimulation",
        "FemSimulation",
        "BonePalette",
    ] {
        assert!(found.contains_key(known), "`{known}` not found by the scan");
    }

    let mut collisions = Vec::new();
    for (name, places) in &found {
        let clash = if PER_CRATE.contains(&name.as_str()) {
            let mut packages: Vec<&PathBuf> = places.iter().map(|p| &p.0).collect();
            packages.sort();
            packages.windows(2).any(|w| w[0] == w[1])
        } else {
            places.len() > 1
        };
        if clash {
            let list: Vec<String> = places
                .iter()
                .map(|(_, file, line, kind)| format!("    {kind} at {}:{line}", file.display()))
                .collect();
            collisions.push(format!(
                "`{name}` is defined {} times:\n{}",
                places.len(),
                list.join("\n")
            ));
        }
    }
    for c in &collisions {
        println!("{c}");
    }
    assert!(
        collisions.is_empty(),
        "{} public type names are used more than once (rename one, or mark the old one \
         #[deprecated]):\n{}",
        collisions.len(),
        collisions.join("\n")
    );
}

/// The scanner on the cases it must get right.
#[test]
fn scanner_handles_attributes_visibility_and_test_modules() {
    let source = r##"
/// A counted item.
#[derive(Clone)]
pub struct Counted;

/// Renamed.
#[deprecated(since = "0.2.0", note = "renamed to `Counted`")]
/// More docs after the attribute.
#[allow(dead_code)]
pub type Old = Counted;

pub(crate) struct Crate;
pub(super) enum Super {}
pub(in crate::a) trait Path {}
pub(self) type Own = u8;

// pub struct InAComment;
/* pub struct InABlock; /* nested */ pub struct StillInABlock; */
const TEXT: &str = "pub struct InAString { ";
const RAW: &str = r#"pub struct InARawString }"#;
const BRACE: char = '{';
const QUOTE: char = '\'';
const BYTE: u8 = b'}';

pub unsafe trait Marker {}
pub enum Choice { A, B }
pub union Bits { a: u32 }

#[cfg(test)]
mod tests {
    pub struct InTests;
    fn f() { let _ = '}'; }
}

#[cfg(test)]
pub(crate) mod shared {
    pub struct InPublicTests;
}

#[cfg(test)]
mod file_tests;

#[cfg(not(test))]
pub struct NotTest;

impl Counted {
    pub fn method<'a>(&'a self) -> &'a Self { self }
}

pub struct After<'a>(&'a u8);
"##;
    let names: Vec<String> = public_types(source).into_iter().map(|i| i.name).collect();
    assert_eq!(scan(source).1, ["file_tests"]);
    assert_eq!(
        names,
        ["Counted", "Marker", "Choice", "Bits", "NotTest", "After"],
        "{names:?}"
    );
    let after = public_types(source).into_iter().last().unwrap();
    assert_eq!(
        after.line,
        source.lines().position(|l| l.contains("After")).unwrap() + 1
    );
}

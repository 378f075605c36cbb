//! Docs that cannot rot: every relative link of README.md, CONTRIBUTING.md and docs/ resolves
//! (to a file, and a `#anchor` to a heading of it), every `critic` command line in their `sh`
//! and `bash` code blocks parses (run without training: `--print-config`, `--dry-run` or
//! `--help` appended), and docs/config.md lists exactly the keys `critic --print-config`
//! prints, each with the default it prints.
//!
//! Fast: no command here trains, so the whole file runs in a few seconds.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Pages that another change writes (the library's API, being redesigned): a link to them is
/// allowed while they do not exist. Once they do, their links and anchors are checked like any.
const PAGES_WRITTEN_ELSEWHERE: [&str; 0] = [];

/// The repository root: the nearest folder above this crate's manifest that has README.md and
/// docs/ (this file may live in the root crate or in a crate below it).
fn repo_root() -> PathBuf {
    let mut dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    loop {
        if dir.join("README.md").is_file() && dir.join("docs").is_dir() {
            return dir;
        }
        assert!(
            dir.pop(),
            "no folder above the crate has README.md and docs/"
        );
    }
}

/// README.md, CONTRIBUTING.md and every `.md` file under docs/, relative to the root.
fn doc_files(root: &Path) -> Vec<PathBuf> {
    fn walk(dir: &Path, root: &Path, out: &mut Vec<PathBuf>) {
        let mut entries: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for path in entries {
            if path.is_dir() {
                walk(&path, root, out);
            } else if path.extension().is_some_and(|e| e == "md") {
                out.push(path.strip_prefix(root).unwrap().to_path_buf());
            }
        }
    }
    let mut files = vec![PathBuf::from("README.md"), PathBuf::from("CONTRIBUTING.md")];
    walk(&root.join("docs"), root, &mut files);
    files
}

/// The lines of `text` outside fenced code blocks, with inline code spans blanked out.
fn prose_lines(text: &str) -> Vec<String> {
    let mut fenced = false;
    let mut out = Vec::new();
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        let mut kept = String::new();
        let mut in_code = false;
        for c in line.chars() {
            if c == '`' {
                in_code = !in_code;
                kept.push(' ');
            } else {
                kept.push(if in_code { ' ' } else { c });
            }
        }
        out.push(kept);
    }
    out
}

/// The targets of the inline links and images `[text](target)` of `text`.
fn link_targets(text: &str) -> Vec<String> {
    let mut targets = Vec::new();
    for line in prose_lines(text) {
        let mut rest = line.as_str();
        while let Some(at) = rest.find("](") {
            let after = &rest[at + 2..];
            let Some(end) = after.find(')') else { break };
            // `[text](target "title")`: the target is the first word.
            let target = after[..end].split_whitespace().next().unwrap_or("");
            targets.push(target.to_string());
            rest = &after[end..];
        }
    }
    targets
}

/// GitHub's anchor of a heading: lower case, punctuation dropped (but `-` and `_`), spaces
/// as `-`; the n-th repeat of a slug gets `-n`.
fn heading_anchors(text: &str) -> BTreeSet<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut anchors = BTreeSet::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced || !line.starts_with('#') {
            continue;
        }
        let title = line.trim_start_matches('#');
        if !title.starts_with(' ') {
            continue;
        }
        // A link in a heading contributes its text only.
        let mut plain = String::new();
        let mut rest = title.trim();
        while let Some(at) = rest.find("](") {
            let Some(end) = rest[at..].find(')') else {
                break;
            };
            plain.push_str(&rest[..at]);
            rest = &rest[at + end + 1..];
        }
        plain.push_str(rest);
        let slug: String = plain
            .to_lowercase()
            .chars()
            .filter(|c| c.is_alphanumeric() || *c == ' ' || *c == '-' || *c == '_')
            .map(|c| if c == ' ' { '-' } else { c })
            .collect();
        let n = seen.entry(slug.clone()).or_insert(0);
        anchors.insert(if *n == 0 {
            slug.clone()
        } else {
            format!("{slug}-{n}")
        });
        *n += 1;
    }
    anchors
}

#[test]
fn every_relative_link_resolves() {
    let root = repo_root();
    let mut broken = Vec::new();
    let mut checked = 0;
    for file in doc_files(&root) {
        let text = std::fs::read_to_string(root.join(&file))
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", file.display()));
        for target in link_targets(&text) {
            if target.is_empty() || target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            checked += 1;
            let (path, anchor) = match target.split_once('#') {
                Some((p, a)) => (p, Some(a)),
                None => (target.as_str(), None),
            };
            let resolved = if path.is_empty() {
                file.clone()
            } else {
                normalize(&file.parent().unwrap().join(path))
            };
            let full = root.join(&resolved);
            if !full.exists() {
                let elsewhere = PAGES_WRITTEN_ELSEWHERE
                    .iter()
                    .any(|p| Path::new(p) == resolved);
                if !elsewhere {
                    broken.push(format!(
                        "{}: `{target}`: no file {}",
                        file.display(),
                        resolved.display()
                    ));
                }
                continue;
            }
            if let Some(anchor) = anchor {
                let page = std::fs::read_to_string(&full).unwrap_or_default();
                if !heading_anchors(&page).contains(anchor) {
                    broken.push(format!(
                        "{}: `{target}`: {} has no heading with the anchor #{anchor}",
                        file.display(),
                        resolved.display()
                    ));
                }
            }
        }
    }
    assert!(
        checked > 20,
        "only {checked} relative links found: is the parser broken?"
    );
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

/// `a/b/../c` as `a/c`, without touching the filesystem.
fn normalize(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for part in path.components() {
        match part {
            std::path::Component::ParentDir => {
                out.pop();
            }
            std::path::Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

/// The command lines of the `sh` and `bash` code blocks of `text`, a block per entry: `\`
/// continuations joined, comments dropped.
fn shell_blocks(text: &str) -> Vec<Vec<String>> {
    let mut blocks = Vec::new();
    // Inside a fence: `Some(true)` for a shell block, `Some(false)` for any other.
    let mut fence: Option<bool> = None;
    let mut block = Vec::new();
    let mut pending = String::new();
    for line in text.lines() {
        if let Some(info) = line.trim_start().strip_prefix("```") {
            match fence.take() {
                Some(true) => blocks.push(std::mem::take(&mut block)),
                Some(false) => {}
                None => fence = Some(matches!(info.trim(), "sh" | "bash")),
            }
            continue;
        }
        if fence != Some(true) {
            continue;
        }
        let line = strip_comment(line);
        if let Some(head) = line.trim_end().strip_suffix('\\') {
            pending.push_str(head);
            pending.push(' ');
            continue;
        }
        pending.push_str(&line);
        let command = std::mem::take(&mut pending).trim().to_string();
        if !command.is_empty() {
            block.push(command);
        }
    }
    blocks
}

/// `line` without a trailing `# comment` (a `#` that starts a word outside quotes).
fn strip_comment(line: &str) -> String {
    let (mut single, mut double) = (false, false);
    let mut prev = ' ';
    for (i, c) in line.char_indices() {
        match c {
            '\'' if !double => single = !single,
            '"' if !single => double = !double,
            '#' if !single && !double && prev.is_whitespace() => return line[..i].to_string(),
            _ => {}
        }
        prev = c;
    }
    line.to_string()
}

/// Shell words of `line` (quotes removed), as far as the shell syntax these docs use goes.
fn words(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut word = String::new();
    let mut in_word = false;
    let (mut single, mut double) = (false, false);
    for c in line.chars() {
        match c {
            '\'' if !double => {
                single = !single;
                in_word = true;
            }
            '"' if !single => {
                double = !double;
                in_word = true;
            }
            c if c.is_whitespace() && !single && !double => {
                if in_word {
                    out.push(std::mem::take(&mut word));
                    in_word = false;
                }
            }
            c => {
                word.push(c);
                in_word = true;
            }
        }
    }
    if in_word {
        out.push(word);
    }
    out
}

/// A `critic` command of the docs: its arguments, and the file its stdout is redirected to.
struct Invocation {
    args: Vec<String>,
    stdout_to: Option<String>,
}

/// The `critic` arguments of a command line: `critic ARGS`, `target/release/critic ARGS` or
/// `cargo run ... -- ARGS`, after any `NAME=value` prefixes; `None` for other programs.
fn invocation(line: &str) -> Option<Invocation> {
    let mut words = words(line);
    while words.first().is_some_and(|w| {
        w.split_once('=').is_some_and(|(k, _)| {
            !k.is_empty() && k.chars().all(|c| c.is_ascii_uppercase() || c == '_')
        })
    }) {
        words.remove(0);
    }
    let args: Vec<String> = match words.first().map(String::as_str) {
        Some("critic" | "target/release/critic" | "./target/release/critic") => words[1..].to_vec(),
        Some("cargo") if words.get(1).is_some_and(|w| w == "run") => {
            let at = words.iter().position(|w| w == "--").unwrap_or(words.len());
            // An example is not the `critic` command.
            if words[2..at].iter().any(|w| w.starts_with("--example")) {
                return None;
            }
            words.get(at + 1..).map_or(Vec::new(), <[String]>::to_vec)
        }
        _ => return None,
    };
    // The command ends at a shell operator; `> FILE` redirects its output.
    let mut out = Invocation {
        args: Vec::new(),
        stdout_to: None,
    };
    let mut iter = args.into_iter();
    while let Some(word) = iter.next() {
        match word.as_str() {
            ">" => {
                out.stdout_to = iter.next();
                break;
            }
            "|" | "&&" | ";" | "||" | "&" => break,
            w if w.starts_with('>') => {
                out.stdout_to = Some(w[1..].to_string());
                break;
            }
            _ => out.args.push(word),
        }
    }
    Some(out)
}

/// The arguments that make the documented command check itself without training.
fn without_training(args: &[String]) -> Vec<String> {
    let mut args = args.to_vec();
    let has = |f: &str| args.iter().any(|a| a == f);
    match args.first().map(String::as_str) {
        Some("sweep") => {
            if !has("--dry-run") {
                args.push("--dry-run".into());
            }
        }
        Some("plot" | "bench" | "bench-memory" | "sweep-task") => args.push("--help".into()),
        _ if has("--print-config") || has("--list-envs") || has("--help") || has("--version") => {}
        // A run or a policy to load, which the docs' folders do not hold here: the flags and
        // their values are still parsed before `--help` is answered.
        _ if has("--resume") || has("--evaluate") => args.push("--help".into()),
        _ => args.push("--print-config".into()),
    }
    args
}

#[test]
fn every_documented_critic_command_parses() {
    let root = repo_root();
    let bin = env!("CARGO_BIN_EXE_critic");
    let mut failures = Vec::new();
    let mut ran = 0;
    let mut files = vec![PathBuf::from("README.md"), PathBuf::from("CONTRIBUTING.md")];
    files.extend(
        doc_files(&root)
            .into_iter()
            .filter(|f| f.starts_with("docs")),
    );
    for file in files {
        let text = std::fs::read_to_string(root.join(&file)).unwrap();
        for block in shell_blocks(&text) {
            // One folder per block, so that a block's commands may build on each other
            // (`--print-config > my.toml`, then `--config my.toml`).
            let cwd = tempfile::tempdir().unwrap();
            for line in block {
                if line.starts_with("bash ") || line.starts_with("sh ") {
                    let script = words(&line)[1].clone();
                    if !root.join(&script).is_file() {
                        failures.push(format!("{}: `{line}`: no script {script}", file.display()));
                    }
                    continue;
                }
                let Some(inv) = invocation(&line) else {
                    continue;
                };
                if inv.args.iter().any(|a| a.contains("...")) {
                    failures.push(format!(
                        "{}: `{line}`: a placeholder in a sh block (use a text block for it)",
                        file.display()
                    ));
                    continue;
                }
                let args = without_training(&inv.args);
                let output = Command::new(bin)
                    .args(&args)
                    .current_dir(cwd.path())
                    .output()
                    .unwrap();
                ran += 1;
                if !output.status.success() {
                    failures.push(format!(
                        "{}: `{line}` (run as `critic {}`): {}\n{}",
                        file.display(),
                        args.join(" "),
                        output.status,
                        String::from_utf8_lossy(&output.stderr).trim()
                    ));
                } else if let Some(to) = &inv.stdout_to {
                    std::fs::write(cwd.path().join(to), &output.stdout).unwrap();
                }
            }
        }
    }
    assert!(
        ran > 20,
        "only {ran} critic commands found: is the parser broken?"
    );
    assert!(
        failures.is_empty(),
        "commands that do not parse:\n{}",
        failures.join("\n\n")
    );
}

/// `critic --print-config`'s TOML as `key` (dotted for tables: `algo.value_steps`) -> value,
/// arrays on one line (`[64, 64]`).
fn printed_keys(args: &[&str]) -> BTreeMap<String, String> {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("empty.toml"), "").unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_critic"))
        .args(["--config", "empty.toml"])
        .args(args)
        .arg("--print-config")
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let text = String::from_utf8(output.stdout).unwrap();
    let mut keys = BTreeMap::new();
    let mut table = String::new();
    let mut lines = text.lines();
    while let Some(line) = lines.next() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            table = format!("{name}.");
            continue;
        }
        let (key, value) = line
            .split_once(" = ")
            .unwrap_or_else(|| panic!("not `key = value`: {line}"));
        let mut value = value.to_string();
        while value.starts_with('[') && !value.ends_with(']') {
            value.push_str(lines.next().expect("an array ends").trim());
        }
        keys.insert(format!("{table}{key}"), normalize_value(&value));
    }
    keys
}

/// A TOML value in one spelling: numbers by their value (`3e-4` is `0.0003`), arrays as
/// `[a, b]`.
fn normalize_value(value: &str) -> String {
    let value = value.trim();
    if let Some(inner) = value.strip_prefix('[').and_then(|v| v.strip_suffix(']')) {
        let items: Vec<String> = inner
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(normalize_value)
            .collect();
        return format!("[{}]", items.join(", "));
    }
    match value.replace('_', "").parse::<f64>() {
        Ok(x) if !value.starts_with('"') => format!("{x:e}"),
        _ => value.to_string(),
    }
}

/// The rows of docs/config.md's key tables (those whose header starts `| key | default |`):
/// key (the first cell, in backticks) -> default (the second cell, in backticks).
fn documented_keys(text: &str) -> BTreeMap<String, String> {
    let mut keys = BTreeMap::new();
    let mut in_key_table = false;
    for line in text.lines() {
        let line = line.trim();
        if !line.starts_with('|') {
            in_key_table = false;
            continue;
        }
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        if cells.len() >= 2 && cells[0] == "key" && cells[1] == "default" {
            in_key_table = true;
            continue;
        }
        if !in_key_table || cells[0].starts_with("---") {
            continue;
        }
        let key = cells[0].strip_prefix('`').and_then(|c| c.strip_suffix('`'));
        let key =
            key.unwrap_or_else(|| panic!("docs/config.md: a key row without a `key`: {line}"));
        let default = cells[1].trim_matches('`');
        let previous = keys.insert(key.to_string(), normalize_value(default));
        assert!(
            previous.is_none(),
            "docs/config.md has two rows for `{key}`"
        );
    }
    keys
}

#[test]
fn config_md_lists_every_key_with_its_default() {
    let root = repo_root();
    let text = std::fs::read_to_string(root.join("docs/config.md")).unwrap();
    let documented = documented_keys(&text);
    let vpg = printed_keys(&[]);
    let ppo = printed_keys(&["--algo", "ppo"]);
    // Every key outside `[algo]` has the same default for both algorithms.
    for (key, value) in &ppo {
        if !key.starts_with("algo.") {
            assert_eq!(
                vpg.get(key),
                Some(value),
                "`{key}`'s default differs between vpg and ppo"
            );
        }
    }
    // `algo.name` is documented with VPG's default; PPO's own keys with their defaults.
    let mut expected = vpg.clone();
    expected.extend(
        ppo.into_iter()
            .filter(|(k, _)| k.starts_with("algo.") && k != "algo.name"),
    );
    let missing: Vec<_> = expected
        .keys()
        .filter(|k| !documented.contains_key(*k))
        .collect();
    let extra: Vec<_> = documented
        .keys()
        .filter(|k| !expected.contains_key(*k))
        .collect();
    assert!(
        missing.is_empty(),
        "docs/config.md lacks the keys {missing:?}"
    );
    assert!(
        extra.is_empty(),
        "docs/config.md documents keys critic does not have: {extra:?}"
    );
    for (key, value) in &expected {
        assert_eq!(
            &documented[key], value,
            "docs/config.md gives `{key}` another default than `critic --print-config` prints"
        );
    }
}

/// The README is the ten-minute read; depth goes to docs/.
#[test]
fn readme_stays_short() {
    let text = std::fs::read_to_string(repo_root().join("README.md")).unwrap();
    let lines = text.lines().count();
    assert!(
        lines <= 250,
        "README.md has {lines} lines; move detail into docs/ (at most 250)"
    );
}

#[test]
fn github_anchors_follow_githubs_rules() {
    let anchors = heading_anchors(
        "# critic\n## Set up\n## `critic bench`\n## Resume, crashes and Ctrl-C\n## Set up\n```sh\n# not a heading\n```\n",
    );
    let expected: BTreeSet<String> = [
        "critic",
        "set-up",
        "critic-bench",
        "resume-crashes-and-ctrl-c",
        "set-up-1",
    ]
    .into_iter()
    .map(String::from)
    .collect();
    assert_eq!(anchors, expected);
}

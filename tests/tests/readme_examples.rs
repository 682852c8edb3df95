//! README's walkthroughs, run as written against the real binaries (issue 30): a stale
//! example fails the build.
//!
//! A walkthrough is the sequence of ```sh blocks that README marks with
//! `<!-- example: NAME -->` on the line before the fence; they run in order, as one bash script
//! (`set -euo pipefail`) in a fresh folder — or, when its first mark says
//! `<!-- example: NAME after OTHER -->`, in the folder OTHER left (its servers stopped), so
//! that a section can go on with the data of an earlier one. A ```text block marked
//! `<!-- output: NAME -->` is
//! the standard output of the walkthrough's block just before it, compared line by line
//! (trailing spaces aside). `README_UPDATE=1 cargo test --test readme_examples` writes the
//! outputs of the run into README instead, so that the examples shown are the run's own.
//!
//! What the harness changes, and nothing else:
//! - a line running `cargo build` is left out, and `target/release` means the folder of the
//!   binaries under test (cargo has built them);
//! - the ports README uses (50051, 50052, 50053, 9100) become free ones, `shm://foundobj` a name of
//!   this test process, so that runs do not collide;
//! - a command ending in `&` (a server) is waited for until it has printed one `listening`
//!   line per `--listen`, and every such process is stopped at the end;
//! - `grpcurl` is `tools/grpcurl.py` (reflection only, grpcio in the cache that
//!   `scripts/setup-grpc-client.sh` fills; `make setup` runs it).

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// One fenced block of README.
#[derive(Debug, Clone)]
struct Block {
    /// The fence's info string (`sh`, `text`).
    lang: String,
    /// `example: NAME` / `output: NAME` from the comment line before the fence.
    mark: Option<(String, String)>,
    /// The block's lines.
    lines: Vec<String>,
    /// Line index (0-based) of the first content line in README.
    start: usize,
}

fn readme_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md")
}

fn blocks(text: &str) -> Vec<Block> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let trimmed = lines[i].trim_start();
        if let Some(lang) = trimmed.strip_prefix("```")
            && !lang.is_empty()
        {
            let mark = i
                .checked_sub(1)
                .and_then(|p| lines[p].trim().strip_prefix("<!--"))
                .and_then(|c| c.strip_suffix("-->"))
                .and_then(|c| c.trim().split_once(':'))
                .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()));
            let start = i + 1;
            let mut end = start;
            while end < lines.len() && lines[end].trim() != "```" {
                end += 1;
            }
            out.push(Block {
                lang: lang.trim().to_string(),
                mark,
                lines: lines[start..end].iter().map(|l| l.to_string()).collect(),
                start,
            });
            i = end + 1;
        } else {
            i += 1;
        }
    }
    out
}

/// A walkthrough: its sh blocks in order, the expected outputs by block position, and the
/// walkthrough whose folder it continues in.
type Walkthrough = (Vec<Block>, BTreeMap<usize, Block>, Option<String>);

fn walkthroughs(blocks: &[Block]) -> BTreeMap<String, Walkthrough> {
    let mut out: BTreeMap<String, Walkthrough> = BTreeMap::new();
    for b in blocks {
        match &b.mark {
            Some((kind, value)) if kind == "example" => {
                assert_eq!(
                    b.lang, "sh",
                    "README line {}: an example must be sh",
                    b.start
                );
                let (name, after) = match value.split_once(" after ") {
                    Some((n, a)) => (n.trim().to_string(), Some(a.trim().to_string())),
                    None => (value.clone(), None),
                };
                let w = out.entry(name).or_default();
                if after.is_some() {
                    assert!(
                        w.0.is_empty(),
                        "README line {}: `after` goes on the first block",
                        b.start
                    );
                    w.2 = after;
                }
                w.0.push(b.clone());
            }
            Some((kind, name)) if kind == "output" => {
                let w = out.get_mut(name).unwrap_or_else(|| {
                    panic!("README line {}: output of unknown example {name}", b.start)
                });
                assert!(!w.0.is_empty(), "output before any block of {name}");
                let at = w.0.len() - 1;
                w.1.insert(at, b.clone());
            }
            _ => {}
        }
    }
    out
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The shell commands of `lines` as the harness runs them (see the module documentation).
fn rewrite(lines: &[String], subst: &[(String, String)], bin: &Path) -> String {
    // Join continuation lines first, so that a command is one line.
    let mut commands: Vec<String> = Vec::new();
    let mut pending = String::new();
    for line in lines {
        if let Some(head) = line.strip_suffix('\\') {
            pending.push_str(head);
            continue;
        }
        pending.push_str(line);
        commands.push(std::mem::take(&mut pending));
    }
    let mut script = String::new();
    for mut command in commands {
        for (from, to) in subst {
            command = command.replace(from, to);
        }
        command = command.replace("target/release", &bin.display().to_string());
        let trimmed = command.trim();
        if trimmed.contains("cargo build") {
            continue;
        }
        if let Some(server) = trimmed.strip_suffix('&') {
            let listens = server.matches("--listen").count();
            script.push_str(&format!("readme_background {listens} {server}\n"));
        } else {
            script.push_str(&command);
            script.push('\n');
        }
    }
    script
}

const PRELUDE: &str = r#"set -euo pipefail
readme_pids=()
readme_stop() { for p in "${readme_pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap readme_stop EXIT
# readme_background N CMD...: starts a server and waits for its N `listening` lines.
readme_background() {
  local n=$1; shift
  local log; log=$(mktemp -p "$PWD" bg.XXXX)
  "$@" >"$log" 2>"$log.err" &
  local pid=$!
  readme_pids+=("$pid")
  for _ in $(seq 1 1200); do
    if [ "$(grep -c '^listening' "$log" || true)" -ge "$n" ]; then return 0; fi
    if ! kill -0 "$pid" 2>/dev/null; then
      echo "background command exited: $*" >&2; cat "$log.err" >&2; return 1
    fi
    sleep 0.1
  done
  echo "background command did not listen within 120 s: $*" >&2; cat "$log.err" >&2; return 1
}
"#;

/// Runs one walkthrough in `dir`; the standard output of each of its blocks.
fn run(name: &str, walk: &Walkthrough, dir: &Path) -> Vec<String> {
    let exe = common::bin("foundobj");
    let bin = exe.parent().unwrap();
    let subst = vec![
        ("50051".to_string(), free_port().to_string()),
        ("50052".to_string(), free_port().to_string()),
        ("50053".to_string(), free_port().to_string()),
        ("9100".to_string(), free_port().to_string()),
        (
            "shm://foundobj".to_string(),
            format!("shm://foundobj-readme-{}-{name}", std::process::id()),
        ),
    ];
    // grpcurl: the reflection client of tools/, with the cached grpcio.
    let cache = std::env::var("FOUNDOBJ_CACHE")
        .map(PathBuf::from)
        .unwrap_or_else(|_| {
            std::env::var("XDG_CACHE_HOME")
                .map(PathBuf::from)
                .unwrap_or_else(|_| PathBuf::from(std::env::var("HOME").unwrap()).join(".cache"))
                .join("foundobj")
        });
    let python = cache.join("grpc-client-1.86.0/venv/bin/python");
    assert!(
        python.is_file(),
        "{} is missing: run scripts/setup-grpc-client.sh (make setup does)",
        python.display()
    );
    let tools = dir.join(".tools");
    std::fs::create_dir_all(&tools).unwrap();
    let grpcurl = tools.join("grpcurl");
    let script_py = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/grpcurl.py");
    std::fs::write(
        &grpcurl,
        format!(
            "#!/bin/sh\nexec '{}' '{}' \"$@\"\n",
            python.display(),
            script_py.canonicalize().unwrap().display()
        ),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&grpcurl, std::fs::Permissions::from_mode(0o755)).unwrap();

    let marker = |i: usize| format!("@@readme-block-{i}@@");
    let mut script = String::from(PRELUDE);
    for (i, block) in walk.0.iter().enumerate() {
        script.push_str(&format!("echo '{}'\n", marker(i)));
        script.push_str(&rewrite(&block.lines, &subst, bin));
    }
    let path = std::env::var("PATH").unwrap_or_default();
    let out = Command::new("bash")
        .arg("-c")
        .arg(&script)
        .current_dir(dir)
        .env(
            "PATH",
            format!("{}:{}:{path}", tools.display(), bin.display()),
        )
        .env("RUST_LOG", "warn")
        .env_remove("FOUNDOBJ_TOKEN")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "README example {name} failed ({}):\n--- script\n{script}\n--- stdout\n{stdout}\n--- stderr\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let mut outputs = vec![String::new(); walk.0.len()];
    let mut current = None;
    for line in stdout.lines() {
        if let Some(i) = (0..walk.0.len()).find(|&i| line == marker(i)) {
            current = Some(i);
        } else if let Some(i) = current {
            outputs[i].push_str(line.trim_end());
            outputs[i].push('\n');
        }
    }
    outputs
}

fn normalise(lines: &[String]) -> String {
    lines
        .iter()
        .map(|l| format!("{}\n", l.trim_end()))
        .collect()
}

#[test]
fn every_readme_walkthrough_runs_as_written() {
    let path = readme_path();
    let text = std::fs::read_to_string(&path).unwrap();
    let all = blocks(&text);
    let walks = walkthroughs(&all);
    for expected in ["evaluation", "reward-server", "tls", "load"] {
        assert!(
            walks.contains_key(expected),
            "README lost the {expected} walkthrough"
        );
    }
    let update = std::env::var("README_UPDATE").is_ok_and(|v| v == "1");
    let mut replacements: Vec<(usize, usize, String)> = Vec::new();
    let mut failures = Vec::new();
    let mut folders: BTreeMap<String, tempfile::TempDir> = BTreeMap::new();
    // Independent walkthroughs first, then those that go on in another's folder.
    let mut order: Vec<(&String, &Walkthrough)> = walks.iter().collect();
    order.sort_by_key(|(_, w)| w.2.is_some());
    for (name, walk) in order {
        let dir = match &walk.2 {
            Some(after) => folders
                .get(after)
                .unwrap_or_else(|| panic!("example {name} goes on after unknown example {after}"))
                .path()
                .to_path_buf(),
            None => {
                let d = tempfile::tempdir().unwrap();
                let p = d.path().to_path_buf();
                folders.insert(name.clone(), d);
                p
            }
        };
        let outputs = run(name, walk, &dir);
        for (&at, expected) in &walk.1 {
            let got = &outputs[at];
            if update {
                replacements.push((expected.start, expected.lines.len(), got.clone()));
            } else if normalise(&expected.lines) != *got {
                failures.push(format!(
                    "README line {}: the output of example {name} changed:\n--- README\n{}--- run\n{got}",
                    expected.start + 1,
                    normalise(&expected.lines)
                ));
            }
        }
    }
    if update {
        let mut lines: Vec<String> = text.lines().map(String::from).collect();
        replacements.sort_by_key(|r| std::cmp::Reverse(r.0));
        for (start, len, got) in replacements {
            lines.splice(start..start + len, got.lines().map(String::from));
        }
        std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_harness_reads_marks_and_rewrites_as_documented() {
    let text = "x\n<!-- example: w -->\n```sh\n. scripts/env.sh && cargo build -p x\nserver --listen 127.0.0.1:50051 \\\n    --listen shm://foundobj &\nclient 50051\n```\n<!-- output: w -->\n```text\nok\n```\n";
    let all = blocks(text);
    let walks = walkthroughs(&all);
    let (sh, outputs, after) = &walks["w"];
    assert_eq!(after, &None);
    assert_eq!(sh.len(), 1);
    assert_eq!(outputs[&0].lines, ["ok"]);
    let subst = vec![("50051".to_string(), "7".to_string())];
    let script = rewrite(&sh[0].lines, &subst, Path::new("/b"));
    assert_eq!(
        script,
        "readme_background 2 server --listen 127.0.0.1:7     --listen shm://foundobj \nclient 7\n"
    );
}

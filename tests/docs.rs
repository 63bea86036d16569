//! Every `sh` block in README.md and docs/*.md runs as written: the blocks of one file
//! in order, in one shell, in a fresh directory holding the repository's datasets/
//! and tests/, with this build's `mpeds` first on the PATH. Blocks that must not run
//! here (servers, `make`, downloads, hour-long runs) are marked `sh no-run`.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The `sh` blocks of a markdown file: (line of the opening fence, text).
fn sh_blocks(text: &str) -> Vec<(usize, String)> {
    let mut blocks = Vec::new();
    let mut lines = text.lines().enumerate();
    while let Some((i, line)) = lines.next() {
        let Some(info) = line.trim_start().strip_prefix("```") else {
            continue;
        };
        let mut body = String::new();
        for (_, l) in lines.by_ref() {
            if l.trim_start().starts_with("```") {
                break;
            }
            body.push_str(l);
            body.push('\n');
        }
        if info.trim() == "sh" {
            blocks.push((i + 1, body));
        }
    }
    blocks
}

fn docs() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![root.join("README.md")];
    let mut guides: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    guides.sort();
    files.extend(guides);
    files
}

#[test]
fn marked_blocks_are_found() {
    let text = "a\n```sh\nmpeds demo\n```\n```sh no-run\nmake quick\n```\n```text\nout\n```\n";
    assert_eq!(sh_blocks(text), vec![(2, "mpeds demo\n".to_string())]);
}

#[test]
fn every_sh_block_in_the_docs_runs_as_written() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let bin = Path::new(env!("CARGO_BIN_EXE_mpeds")).parent().unwrap();
    let path = std::env::join_paths(std::iter::once(bin.to_path_buf()).chain(
        std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default()),
    ))
    .unwrap();
    let mut ran = 0;
    for file in docs() {
        let text = std::fs::read_to_string(&file).unwrap();
        let blocks = sh_blocks(&text);
        if blocks.is_empty() {
            continue;
        }
        let dir = tempfile::tempdir().unwrap();
        for shared in ["datasets", "tests"] {
            std::os::unix::fs::symlink(root.join(shared), dir.path().join(shared)).unwrap();
        }
        let name = file.strip_prefix(root).unwrap().display().to_string();
        let mut script = String::new();
        for (line, body) in &blocks {
            script.push_str(&format!("echo '>>> {name}:{line}' >&2\n{body}"));
        }
        let out = Command::new("bash")
            .args(["-euo", "pipefail", "-c", &script])
            .current_dir(dir.path())
            .env("PATH", &path)
            .env_remove("MPEDS_STEP_LOG")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        let at = err
            .lines()
            .filter(|l| l.starts_with(">>> "))
            .last()
            .unwrap_or("");
        assert!(
            out.status.success(),
            "the block at {} failed:\n{err}",
            at.trim_start_matches(">>> ")
        );
        ran += blocks.len();
    }
    assert!(ran > 0, "no sh blocks found");
}

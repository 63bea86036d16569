//! `mpeds card` end to end: a tiny mixed, labelled dataset gets a Hugging Face
//! dataset card whose front matter parses and names its tables, whose numbers are
//! `mpeds inspect`'s, and whose bytes do not change from one run to the next.

mod common;
use common::*;

use std::path::{Path, PathBuf};

fn run(args: &[&str], dirs: &[&Path]) {
    let out = mpeds().args(args).args(dirs).output().unwrap();
    assert!(
        out.status.success(),
        "mpeds {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn generate(tmp: &Path, name: &str, policy: &str, seed: &str) -> PathBuf {
    let out = tmp.join(name);
    run(
        &[
            "generate",
            "--env",
            "spread",
            "--policy",
            policy,
            "--episodes",
            "30",
            "--seed",
            seed,
            "--source",
            name,
            "-o",
        ],
        &[&out],
    );
    out
}

/// Two sources mixed 1:1 (48 episodes), then labelled.
fn labelled_dataset(tmp: &Path) -> PathBuf {
    let expert = generate(tmp, "expert", "heuristic", "1");
    let trivial = generate(tmp, "trivial", "random", "2");
    let mix = tmp.join("mix");
    let e = format!("expert={}", expert.display());
    let t = format!("trivial={}", trivial.display());
    run(
        &[
            "mix",
            "--ratios",
            "expert=1,trivial=1",
            "--total",
            "48",
            "--seed",
            "0",
            &e,
            &t,
            "-o",
        ],
        &[&mix],
    );
    run(
        &["label", "--pairs-per-episode", "2", "--seed", "0"],
        &[&mix],
    );
    mix
}

/// The YAML subset a card's front matter uses: block mappings and sequences (a
/// sequence may sit at its key's indentation), plain or double-quoted scalars.
#[derive(Debug, Clone, PartialEq)]
enum Yaml {
    Str(String),
    Seq(Vec<Yaml>),
    Map(Vec<(String, Yaml)>),
}

impl Yaml {
    fn get(&self, key: &str) -> Option<&Yaml> {
        match self {
            Yaml::Map(m) => m.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }
    fn str(&self) -> &str {
        match self {
            Yaml::Str(s) => s,
            other => panic!("expected a scalar, found {other:?}"),
        }
    }
    fn seq(&self) -> &[Yaml] {
        match self {
            Yaml::Seq(s) => s,
            other => panic!("expected a sequence, found {other:?}"),
        }
    }
}

fn indent(l: &str) -> usize {
    l.len() - l.trim_start_matches(' ').len()
}

fn scalar(s: &str) -> Yaml {
    let s = s.trim();
    if s.starts_with('"') {
        Yaml::Str(serde_json::from_str(s).unwrap_or_else(|e| panic!("bad string {s}: {e}")))
    } else {
        assert!(
            !s.starts_with(['\'', '{', '[', '&', '*', '!', '|', '>']),
            "unsupported scalar {s}"
        );
        Yaml::Str(s.to_string())
    }
}

fn block(lines: &mut Vec<String>, i: &mut usize, at: usize) -> Yaml {
    let is_item = |l: &str| l[indent(l)..].starts_with("- ");
    if is_item(&lines[*i]) {
        let mut items = Vec::new();
        while *i < lines.len() && indent(&lines[*i]) == at && is_item(&lines[*i]) {
            let rest = lines[*i][at + 2..].to_string();
            if rest.contains(": ") || rest.ends_with(':') {
                // "- key: value" opens a mapping two columns in.
                lines[*i] = format!("{}{rest}", " ".repeat(at + 2));
                items.push(block(lines, i, at + 2));
            } else {
                items.push(scalar(&rest));
                *i += 1;
            }
        }
        return Yaml::Seq(items);
    }
    let mut map = Vec::new();
    while *i < lines.len() && indent(&lines[*i]) == at && !is_item(&lines[*i]) {
        let line = lines[*i][at..].to_string();
        let (key, value) = match line.split_once(": ") {
            Some((k, v)) => (k.to_string(), Some(v.to_string())),
            None => (
                line.strip_suffix(':')
                    .unwrap_or_else(|| panic!("not a mapping entry: {line}"))
                    .to_string(),
                None,
            ),
        };
        assert!(!map.iter().any(|(k, _)| *k == key), "duplicate key {key}");
        *i += 1;
        let v = match value {
            Some(v) => scalar(&v),
            None => {
                let next = &lines[*i];
                let child = indent(next);
                assert!(
                    child > at || (child == at && is_item(next)),
                    "empty value for {key}"
                );
                block(lines, i, child)
            }
        };
        map.push((key, v));
    }
    Yaml::Map(map)
}

fn parse_yaml(text: &str) -> Yaml {
    let mut lines: Vec<String> = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .map(String::from)
        .collect();
    assert!(lines.iter().all(|l| !l.contains('\t')), "tabs in YAML");
    let mut i = 0;
    let doc = block(&mut lines, &mut i, 0);
    assert_eq!(i, lines.len(), "unparsed front matter from: {}", lines[i]);
    doc
}

/// README.md's front matter and body.
fn split_card(text: &str) -> (&str, &str) {
    let rest = text.strip_prefix("---\n").expect("front matter first");
    let end = rest.find("\n---\n").expect("front matter closed");
    (&rest[..end + 1], &rest[end + 5..])
}

#[test]
fn card_front_matter_numbers_and_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = labelled_dataset(tmp.path());
    run(&["card", "--license", "mit"], &[&ds]);
    let readme = std::fs::read_to_string(ds.join("README.md")).unwrap();
    let svg = std::fs::read(ds.join("returns.svg")).unwrap();

    // Front matter: license, tags, one config per table, each naming a file here.
    let (yaml, body) = split_card(&readme);
    let fm = parse_yaml(yaml);
    assert_eq!(fm.get("license").unwrap().str(), "mit");
    let tags: Vec<&str> = fm
        .get("tags")
        .unwrap()
        .seq()
        .iter()
        .map(Yaml::str)
        .collect();
    for t in ["rlhf", "jaxmarl", "mpe", "spread", "MPE_simple_spread_v3"] {
        assert!(tags.contains(&t), "tag {t} missing from {tags:?}");
    }
    let configs = fm.get("configs").unwrap().seq();
    let names: Vec<&str> = configs
        .iter()
        .map(|c| c.get("config_name").unwrap().str())
        .collect();
    assert_eq!(names, ["steps", "episodes", "pairs"]);
    assert_eq!(configs[0].get("default").unwrap().str(), "true");
    for c in configs {
        let files = c.get("data_files").unwrap().seq();
        assert_eq!(files.len(), 1);
        assert_eq!(files[0].get("split").unwrap().str(), "train");
        let path = files[0].get("path").unwrap().str();
        assert!(ds.join(path).is_file(), "config names {path}, not a file");
        assert_eq!(
            path,
            format!("{}.parquet", c.get("config_name").unwrap().str())
        );
    }
    assert!(body.starts_with("<!-- mpeds card -->\n"), "{body}");

    // Per-source numbers: inspect's, to the card's precision.
    let out = mpeds()
        .args(["inspect", "--json"])
        .arg(&ds)
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let sources = v["sources"].as_array().unwrap();
    assert_eq!(sources.len(), 3, "expert, trivial and the total");
    for s in sources {
        let name = match s["source"].as_str().unwrap() {
            "(all)" => "**all**".to_string(),
            n => format!("`{n}`"),
        };
        let row = body
            .lines()
            .find(|l| l.starts_with(&format!("| {name} |")))
            .unwrap_or_else(|| panic!("no row for {name}"));
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        let f = |k: &str| format!("{:.3}", s[k].as_f64().unwrap());
        assert_eq!(cells[2], s["episodes"].to_string(), "{row}");
        assert_eq!(cells[3], s["steps"].to_string(), "{row}");
        assert_eq!(cells[4], format!("{} ± {}", f("mean"), f("std")), "{row}");
        assert_eq!(cells[5], f("min"), "{row}");
        assert_eq!(cells[6], f("max"), "{row}");
        let saco: f64 = cells[7].parse().unwrap();
        assert!(saco > 0.0 && saco <= 1.0, "{row}");
    }
    assert!(body.contains("![Episode return per source"));
    // The lineage, in order: the mix (with its inputs), then the labels.
    let mix_at = body
        .find("mpeds mix --ratios expert=1,trivial=1 --total 48")
        .unwrap();
    let label_at = body
        .find("mpeds label --pairs-per-episode 2 --seed 0")
        .unwrap();
    assert!(mix_at < label_at);
    assert!(body.contains("Inputs: `expert` = "));
    let svg_text = String::from_utf8(svg.clone()).unwrap();
    assert!(svg_text.starts_with("<svg") && svg_text.contains("<!-- mpeds card -->"));
    assert!(svg_text.contains("expert (24 episodes)"));

    // The same dataset gives the same bytes.
    run(&["card", "--license", "mit"], &[&ds]);
    assert_eq!(
        std::fs::read_to_string(ds.join("README.md")).unwrap(),
        readme
    );
    assert_eq!(std::fs::read(ds.join("returns.svg")).unwrap(), svg);
    mpeds().arg("verify").arg(&ds).assert().success();
    for e in std::fs::read_dir(&ds).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().to_string();
        assert!(!name.contains(".tmp-"), "temporary file left: {name}");
    }
}

#[test]
fn card_keeps_a_foreign_readme_and_refuses_non_datasets() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), "expert", "heuristic", "3");
    let readme = ds.join("README.md");
    std::fs::write(&readme, "# my own notes\n").unwrap();
    fails(mpeds().arg("card").arg(&ds), &["README.md"]);
    assert_eq!(
        std::fs::read_to_string(&readme).unwrap(),
        "# my own notes\n"
    );
    assert!(!ds.join("returns.svg").exists());
    run(&["card", "--force"], &[&ds]);
    let text = std::fs::read_to_string(&readme).unwrap();
    assert!(text.contains("license: other"), "the default license");
    assert!(text.contains("mpeds generate --env spread --policy heuristic --episodes 30"));
    // Unlabelled: no pairs config.
    assert!(!text.contains("config_name: pairs"));
    // Now it is ours: no --force needed.
    run(&["card"], &[&ds]);

    fails(
        mpeds().arg("card").arg(tmp.path().join("nothing")),
        &["nothing"],
    );
    fails(mpeds().arg("card").arg(tmp.path()), &["manifest.json"]);
    fails(
        mpeds().args(["card", "--license", "no licence"]).arg(&ds),
        &["license"],
    );
}

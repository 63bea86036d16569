//! `mpeds report`: eval results become the paper's tables (ours beside the paper's)
//! and SVG plots; a broken result file is a one-line error naming it.

mod common;
use common::*;

fn write(path: &std::path::Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

#[test]
fn report_fills_the_paper_tables_and_plots() {
    let tmp = tempfile::tempdir().unwrap();
    let res = tmp.path();
    // spread: every Diversified cell; one Pure-Expert cell; a reward model
    for (ratio, bc, vdn) in [
        ("1.0", -20.2, -22.0),
        ("0.8", -16.0, -21.0),
        ("0.6", -12.5, -20.0),
        ("0.4", -11.3, -19.5),
    ] {
        let dir = res.join("spread/diversified").join(ratio);
        write(
            &dir.join("bc.json"),
            &format!(r#"{{"return_mean": {bc}, "return_std": 3.0}}"#),
        );
        write(
            &dir.join("bc-sample.json"),
            &format!(r#"{{"return_mean": {}}}"#, bc - 1.0),
        );
        write(
            &dir.join("vdn.json"),
            &format!(r#"{{"return_mean": {vdn}}}"#),
        );
    }
    write(
        &res.join("spread/pure-expert/0.6/bc.json"),
        r#"{"return_mean": -10.44}"#,
    );
    write(
        &res.join("spread/diversified/rm.json"),
        r#"{"metrics": {"val_pair_accuracy": 0.91, "val_true_order_accuracy": 0.95, "val_pearson": 0.9, "val_spearman": 0.948}}"#,
    );
    mpeds()
        .arg("report")
        .arg(res)
        .args(["--note", "profile test"])
        .assert()
        .success();
    let md = std::fs::read_to_string(res.join("tables.md")).unwrap();
    assert!(md.contains("profile test"));
    assert!(md.contains("Table 2: IL agents"));
    assert!(md.contains("Table 7: VDN agents"));
    // ours (paper's), and the 1.0 → 0.4 change
    assert!(
        md.contains("| Diversified | -20.2 (-19.5) | -16.0 (-15.5) | -12.5 (-11.9) | -11.3 (-11.0) | +8.9 |"),
        "{md}"
    );
    assert!(
        md.contains("| Pure-Expert | – (-10.9) | – (-10.9) | -10.4 (-10.8) | – (-10.9) | – |"),
        "{md}"
    );
    assert!(md.contains("| Diversified | -22.0 (-23.7) |"), "{md}");
    assert!(
        md.contains("| Diversified | 0.910 | 0.950 | 0.900 | 0.948 |"),
        "{md}"
    );
    // the paper's tag numbers are there even with no results of ours
    assert!(md.contains("– (26.6)"), "{md}");
    for env in ["spread", "reference", "tag"] {
        for kind in ["bc", "vdn"] {
            let svg = std::fs::read_to_string(res.join(format!("{env}-{kind}.svg"))).unwrap();
            assert!(
                svg.contains("<svg") && svg.contains("filter ratio"),
                "{env}-{kind}"
            );
            assert!(md.contains(&format!("({env}-{kind}.svg)")));
        }
    }
}

#[test]
fn a_broken_result_file_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("tag/mix-expert/0.8/vdn.json");
    write(&bad, "{ not json");
    let o = mpeds().arg("report").arg(tmp.path()).output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("tag/mix-expert/0.8/vdn.json"), "{err}");
    assert!(!err.contains("panicked"));
    assert!(!tmp.path().join("tables.md").exists());
    let o = mpeds()
        .arg("report")
        .arg(tmp.path().join("none"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no results directory"));
}

fn eval_json(path: &std::path::Path, return_mean: f64) {
    write(
        path,
        &format!(r#"{{"return_mean": {return_mean}, "return_std": 3.0, "episodes": 100}}"#),
    );
}

/// spread/diversified with three BC seeds at every ratio, three VDN seeds at 1.0 and
/// one at 0.4, three reward models, and spread's anchors.
fn three_seed_fixture(res: &std::path::Path) {
    let div = res.join("spread/diversified");
    for (ratio, values) in [
        ("1.0", [-20.0, -21.0, -22.0]),
        ("0.8", [-15.0, -16.0, -17.0]),
        ("0.6", [-11.0, -11.5, -12.0]),
        ("0.4", [-10.0, -10.2, -10.4]),
    ] {
        for (k, v) in values.iter().enumerate() {
            eval_json(&div.join(format!("{ratio}/seed-{k}/bc.json")), *v);
        }
    }
    for (k, v) in [-30.0, -31.0, -32.0].iter().enumerate() {
        eval_json(&div.join(format!("1.0/seed-{k}/vdn.json")), *v);
    }
    eval_json(&div.join("0.4/seed-0/vdn.json"), -20.0);
    for (k, s) in [0.94, 0.95, 0.96].iter().enumerate() {
        write(
            &div.join(format!("seed-{k}/rm.json")),
            &format!(
                r#"{{"metrics": {{"val_pair_accuracy": 0.9, "val_true_order_accuracy": 0.95, "val_pearson": 0.9, "val_spearman": {s}}}}}"#
            ),
        );
    }
    eval_json(&res.join("spread/anchors/random.json"), -40.0);
    eval_json(&res.join("spread/anchors/expert.json"), -10.0);
}

#[test]
fn seeds_become_means_with_student_t_intervals() {
    let tmp = tempfile::tempdir().unwrap();
    let res = tmp.path();
    three_seed_fixture(res);
    mpeds().arg("report").arg(res).assert().success();
    let md = std::fs::read_to_string(res.join("tables.md")).unwrap();
    assert!(
        md.contains("95 % Student-t interval over seeds (1–3 seeds;"),
        "{md}"
    );
    // 4.303 · 1/√3 = 2.484; 4.303 · 0.5/√3 = 1.242; 4.303 · 0.2/√3 = 0.497; the Δ per
    // seed is 10, 10.8, 11.6: ± 4.303 · 0.8/√3 = 1.987
    assert!(
        md.contains(
            "| Diversified | -21.0 ± 2.5 (-19.5) | -16.0 ± 2.5 (-15.5) | -11.5 ± 1.2 (-11.9) | -10.2 ± 0.5 (-11.0) | +10.8 ± 2.0 |"
        ),
        "{md}"
    );
    // VDN: seed 0 alone is at both 1.0 and 0.4, so the Δ has one pair and no interval
    assert!(
        md.contains(
            "| Diversified | -31.0 ± 2.5 (-23.7) | – (-23.4) | – (-21.2) | -20.0 (-21.0) | +10.0 |"
        ),
        "{md}"
    );
    assert!(
        md.contains(
            "| Diversified | 0.900 ± 0.000 | 0.950 ± 0.000 | 0.900 ± 0.000 | 0.950 ± 0.025 | 3 |"
        ),
        "{md}"
    );

    let csv = std::fs::read_to_string(res.join("cells.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines,
        [
            "env,mix,ratio,agent,mean,ci_low,ci_high,seeds,paper",
            "spread,diversified,1.0,bc,-21,-23.48413771175033,-18.51586228824967,3,-19.5",
            "spread,diversified,1.0,vdn,-31,-33.48413771175033,-28.51586228824967,3,-23.7",
            "spread,diversified,0.8,bc,-16,-18.48413771175033,-13.515862288249672,3,-15.5",
            "spread,diversified,0.6,bc,-11.5,-12.742068855875164,-10.257931144124836,3,-11.9",
            // the mean of -10, -10.2, -10.4 in f64, printed as it reads back
            "spread,diversified,0.4,bc,-10.200000000000001,-10.696827542350068,-9.703172457649934,3,-11",
            "spread,diversified,0.4,vdn,-20,,,1,-21",
        ],
        "{csv}"
    );
    // the interval is 4.303 · s/√3 either side
    let half: f64 = -18.51586228824967 - -21.0;
    assert!((half - 4.303 / 3f64.sqrt()).abs() < 1e-3);

    // Against the paper: 6 cells with results, 5 with intervals
    assert!(
        md.contains("have results of ours, 5 of them with two or more seeds"),
        "{md}"
    );
    assert!(md.contains("matches or beats the paper's (both to one decimal): 3 of 6"));
    assert!(md.contains("lower bound is above the paper's (clearly better): 1 of 5"));
    assert!(md.contains("upper bound is below the paper's (clearly worse): 1 of 5"));
    for miss in [
        "- spread / diversified / 1.0 / bc: -21.0 ± 2.5 vs -19.5",
        "- spread / diversified / 1.0 / vdn: -31.0 ± 2.5 vs -23.7",
        "- spread / diversified / 0.8 / bc: -16.0 ± 2.5 vs -15.5",
    ] {
        assert!(md.contains(miss), "{miss}\n{md}");
    }
    assert_eq!(md.matches("\n- spread / ").count(), 3, "{md}");

    // the aggregate, normalised by spread's anchors
    assert!(md.contains("## Aggregate (rliable)"), "{md}");
    assert!(md.contains("| Simple Spread | 6 | -40.0 | -10.0 |"), "{md}");
    let agg = std::fs::read_to_string(res.join("aggregate.csv")).unwrap();
    assert!(
        agg.starts_with("what,env,value,ci_low,ci_high,cells\n"),
        "{agg}"
    );
    assert!(agg.contains("\niqm_ours,all,"), "{agg}");
    assert!(agg.contains("\niqm_paper,all,"), "{agg}");
    assert!(agg.contains("\nbc_delta,all,"), "{agg}");
}

#[test]
fn a_report_is_the_same_bytes_every_time() {
    let tmp = tempfile::tempdir().unwrap();
    let res = tmp.path();
    three_seed_fixture(res);
    let files = [
        "tables.md",
        "cells.csv",
        "aggregate.csv",
        "spread-bc.svg",
        "spread-vdn.svg",
        "tag-bc.svg",
    ];
    let read = || -> Vec<Vec<u8>> {
        mpeds().arg("report").arg(res).assert().success();
        files
            .iter()
            .map(|f| std::fs::read(res.join(f)).unwrap())
            .collect()
    };
    let first = read();
    assert_eq!(first, read(), "the bootstrap is seeded");
}

/// The numbers of `attr="…"` in every `<tag …>` of `svg`.
fn attrs(svg: &str, tag: &str, attr: &str) -> Vec<String> {
    svg.split(&format!("<{tag} "))
        .skip(1)
        .filter_map(|t| {
            let start = t
                .find(&format!(" {attr}=\""))
                .map(|i| i + attr.len() + 3)
                .or_else(|| {
                    t.starts_with(&format!("{attr}=\""))
                        .then_some(attr.len() + 2)
                })?;
            Some(t[start..start + t[start..].find('"')?].to_string())
        })
        .collect()
}

#[test]
fn plots_have_bands_and_the_legend_beside_the_data() {
    let tmp = tempfile::tempdir().unwrap();
    let res = tmp.path();
    three_seed_fixture(res);
    mpeds().arg("report").arg(res).assert().success();
    let svg = std::fs::read_to_string(res.join("spread-bc.svg")).unwrap();
    // the band: one translucent polygon over the four ratios (8 corners)
    let bands = attrs(&svg, "polygon", "points");
    assert_eq!(bands.len(), 1, "{svg}");
    assert_eq!(bands[0].split_whitespace().count(), 8);
    // the legend box: the one unfilled black rectangle
    let legend: Vec<&str> = svg
        .split("<rect ")
        .skip(1)
        .filter(|t| t.contains(r##"fill="none" stroke="#000000""##))
        .collect();
    assert_eq!(legend.len(), 1, "{svg}");
    let legend_x: i32 = legend[0]
        .split("x=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .and_then(|s| s.parse().ok())
        .unwrap();
    // every marker and band corner lies left of it: nothing under the legend
    let mut xs: Vec<i32> = attrs(&svg, "circle", "cx")
        .iter()
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(xs.len(), 4, "a marker per ratio: {svg}");
    for p in bands[0].split_whitespace() {
        xs.push(p.split(',').next().unwrap().parse().unwrap());
    }
    let right = xs.iter().max().unwrap();
    assert!(
        legend_x > *right,
        "legend at {legend_x}, data up to {right}"
    );
    // ours and the paper's of a mix share its colour; the band is that colour too
    let band_fill = &attrs(&svg, "polygon", "fill")[0];
    let strokes = attrs(&svg, "polyline", "stroke");
    assert!(
        strokes.iter().filter(|s| *s == band_fill).count() >= 3,
        "solid line, dashes and legend samples in {band_fill}: {strokes:?}"
    );
    for kind in [
        "Diversified (mpeds)",
        "Diversified (paper)",
        "95 % CI over seeds",
    ] {
        assert!(svg.contains(kind), "{kind}");
    }
    // one seed: a line without a band
    let vdn = std::fs::read_to_string(res.join("spread-vdn.svg")).unwrap();
    assert!(
        !vdn.contains("<polygon"),
        "one interval alone is a bar, not a band"
    );
}

#[test]
fn a_bad_seed_directory_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    three_seed_fixture(tmp.path());
    std::fs::create_dir_all(tmp.path().join("reference/mix-expert/0.6/seed-x")).unwrap();
    let o = mpeds().arg("report").arg(tmp.path()).output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("reference/mix-expert/0.6/seed-x"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!tmp.path().join("tables.md").exists());

    let tmp = tempfile::tempdir().unwrap();
    three_seed_fixture(tmp.path());
    write(
        &tmp.path().join("spread/diversified/0.8/seed-1/bc.json"),
        "[1,",
    );
    write(
        &tmp.path().join("spread/anchors/expert.json"),
        r#"{"x": 1}"#,
    );
    let o = mpeds().arg("report").arg(tmp.path()).output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("0.8/seed-1/bc.json") && !err.contains("panicked"),
        "{err}"
    );
    std::fs::remove_file(tmp.path().join("spread/diversified/0.8/seed-1/bc.json")).unwrap();
    let o = mpeds().arg("report").arg(tmp.path()).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("anchors/expert.json") && err.contains("return_mean"),
        "{err}"
    );
}

#[test]
fn without_anchors_the_aggregate_is_skipped() {
    let tmp = tempfile::tempdir().unwrap();
    three_seed_fixture(tmp.path());
    std::fs::remove_file(tmp.path().join("spread/anchors/random.json")).unwrap();
    mpeds().arg("report").arg(tmp.path()).assert().success();
    let md = std::fs::read_to_string(tmp.path().join("tables.md")).unwrap();
    assert!(
        md.contains("Skipped: no anchors file `spread/anchors/random.json`"),
        "{md}"
    );
    let agg = std::fs::read_to_string(tmp.path().join("aggregate.csv")).unwrap();
    assert_eq!(agg, "what,env,value,ci_low,ci_high,cells\n");
}

/// A tag env's Diversified cells: BC with three seeds at every ratio and VDN with three
/// seeds at 1.0, all `value + k` for seed k, and its anchors (random 0, expert 40).
fn tag_fixture(res: &std::path::Path, env: &str, value: f64) {
    let div = res.join(env).join("diversified");
    for ratio in ["1.0", "0.8", "0.6", "0.4"] {
        for k in 0..3 {
            let v = value + k as f64;
            eval_json(&div.join(format!("{ratio}/seed-{k}/bc.json")), v);
            if ratio == "1.0" {
                eval_json(&div.join(format!("{ratio}/seed-{k}/vdn.json")), v);
            }
        }
    }
    eval_json(&res.join(env).join("anchors/random.json"), 0.0);
    eval_json(&res.join(env).join("anchors/expert.json"), 40.0);
}

const OUTPUTS: [&str; 3] = ["tables.md", "cells.csv", "aggregate.csv"];

#[test]
fn tag_paper_counts_against_the_paper_and_tag_is_a_second_set() {
    let tmp = tempfile::tempdir().unwrap();
    let res = tmp.path();
    three_seed_fixture(res);
    // above every paper number of tag's Diversified row (at most 37.5), and below all
    tag_fixture(res, "tag-paper", 40.0);
    tag_fixture(res, "tag", 20.0);
    mpeds().arg("report").arg(res).assert().success();
    let md = std::fs::read_to_string(res.join("tables.md")).unwrap();

    // spread's 6 cells (3 match, 1 clearly better, 1 clearly worse of 5 with intervals)
    // and tag-paper's 5, all clearly better
    assert!(
        md.contains(
            "tag is tag-paper, against the paper's prey): 11 have results of ours, 10 of them"
        ),
        "{md}"
    );
    assert!(md.contains("matches or beats the paper's (both to one decimal): 8 of 11"));
    assert!(md.contains("lower bound is above the paper's (clearly better): 6 of 10"));
    assert!(md.contains("upper bound is below the paper's (clearly worse): 1 of 10"));
    assert!(!md.contains("\n- tag"), "{md}");
    assert!(
        md.contains(
            "Simple Tag (scripted evader), `tag`, is a second set, not counted against the paper \
             (neither above nor in the aggregate's all-envs rows): our mean matches or beats the \
             paper's in 0 of its 5 cells with results; the interval is above the paper's in 0 \
             and below it in 5 of 5."
        ),
        "{md}"
    );

    // both tags' tables, tag-paper first, against the paper's Tables 4 and 7
    let paper_prey = md.find("## Simple Tag (the paper's prey)\n").expect(&md);
    let evader = md.find("## Simple Tag (scripted evader)\n").expect(&md);
    assert!(paper_prey < evader && evader < md.find("## Against the paper").unwrap());
    assert_eq!(md.matches("**Table 4: IL agents (BC, greedy)**").count(), 2);
    assert!(
        md.contains("| Diversified | 41.0 ± 2.5 (26.6) | 41.0 ± 2.5 (30.4) |"),
        "{md}"
    );
    assert!(
        md.contains("| Diversified | 21.0 ± 2.5 (26.6) | 21.0 ± 2.5 (30.4) |"),
        "{md}"
    );
    for env in ["tag-paper", "tag"] {
        for kind in ["bc", "vdn"] {
            let svg = std::fs::read_to_string(res.join(format!("{env}-{kind}.svg"))).unwrap();
            assert!(svg.contains(&format!("{env}: ")), "{env}-{kind}");
            assert!(md.contains(&format!("({env}-{kind}.svg)")));
        }
    }

    // every cell in cells.csv, both tags with the paper's tag number
    let csv = std::fs::read_to_string(res.join("cells.csv")).unwrap();
    for env in ["tag-paper", "tag"] {
        assert_eq!(csv.matches(&format!("\n{env},")).count(), 5, "{csv}");
        let v = if env == "tag" { 21 } else { 41 };
        assert!(
            csv.contains(&format!("\n{env},diversified,1.0,vdn,{v},")),
            "{csv}"
        );
        assert!(csv.contains(",3,30.1\n"), "{csv}");
    }
    let tag_paper_first = csv.find("\ntag-paper,").unwrap() < csv.find("\ntag,").unwrap();
    assert!(tag_paper_first, "{csv}");

    // the aggregate over spread and tag-paper; an IQM of its own for every env
    let agg = std::fs::read_to_string(res.join("aggregate.csv")).unwrap();
    for line in ["iqm_ours,all,", "prob_improvement,all,"] {
        let row = agg.lines().find(|l| l.starts_with(line)).expect(&agg);
        assert!(row.ends_with(",11"), "{row}");
    }
    assert!(
        agg.lines()
            .any(|l| l.starts_with("bc_delta,all,") && l.ends_with(",2")),
        "{agg}"
    );
    for env in ["spread", "tag-paper", "tag"] {
        assert!(agg.contains(&format!("\niqm_ours,{env},")), "{env}: {agg}");
    }
    assert!(md.contains("| all envs | 11 |"), "{md}");
    assert!(
        md.contains("| Simple Tag (scripted evader) | 5 | 0.0 | 40.0 |"),
        "{md}"
    );

    // tag's results change nothing that counts against the paper
    let counted = |res: &std::path::Path| -> Vec<String> {
        let agg = std::fs::read_to_string(res.join("aggregate.csv")).unwrap();
        agg.lines()
            .filter(|l| !l.contains(",tag,"))
            .map(String::from)
            .collect()
    };
    let with_tag = counted(res);
    std::fs::remove_dir_all(res.join("tag")).unwrap();
    mpeds().arg("report").arg(res).assert().success();
    assert_eq!(counted(res), with_tag);
    let md = std::fs::read_to_string(res.join("tables.md")).unwrap();
    assert!(md.contains("matches or beats the paper's (both to one decimal): 8 of 11"));
    assert!(md.contains("upper bound is below the paper's (clearly worse): 1 of 10"));
    assert!(!md.contains("second set"), "{md}");
    assert!(
        !md.contains("## Simple Tag (scripted evader)"),
        "no results, no tables: {md}"
    );
}

#[test]
fn without_tag_paper_tag_counts_as_before() {
    let tmp = tempfile::tempdir().unwrap();
    let res = tmp.path();
    three_seed_fixture(res);
    tag_fixture(res, "tag", 20.0);
    mpeds().arg("report").arg(res).assert().success();
    let md = std::fs::read_to_string(res.join("tables.md")).unwrap();
    assert!(
        md.contains("tag included): 11 have results of ours, 10 of them"),
        "{md}"
    );
    assert!(md.contains("matches or beats the paper's (both to one decimal): 3 of 11"));
    assert!(md.contains("upper bound is below the paper's (clearly worse): 6 of 10"));
    assert!(
        md.contains("\n- tag / diversified / 1.0 / vdn: 21.0 ± 2.5 vs 30.1\n"),
        "{md}"
    );
    assert!(md.contains("\n## Simple Tag\n") && md.contains("| Simple Tag | 5 | 0.0 | 40.0 |"));
    assert!(!md.contains("second set"), "{md}");
    let agg = std::fs::read_to_string(res.join("aggregate.csv")).unwrap();
    let all = agg
        .lines()
        .find(|l| l.starts_with("iqm_ours,all,"))
        .unwrap();
    assert!(all.ends_with(",11"), "{all}");
    for f in OUTPUTS {
        let text = std::fs::read_to_string(res.join(f)).unwrap();
        assert!(!text.contains("tag-paper"), "{f}: {text}");
    }
    assert!(!res.join("tag-paper-bc.svg").exists());

    // tag-paper's anchors alone are no results: the same bytes
    let read = || -> Vec<Vec<u8>> {
        mpeds().arg("report").arg(res).assert().success();
        OUTPUTS
            .iter()
            .chain(&["tag-bc.svg", "tag-vdn.svg"])
            .map(|f| std::fs::read(res.join(f)).unwrap())
            .collect()
    };
    let before = read();
    eval_json(&res.join("tag-paper/anchors/random.json"), 0.0);
    eval_json(&res.join("tag-paper/anchors/expert.json"), 40.0);
    assert_eq!(read(), before);
    assert!(!res.join("tag-paper-bc.svg").exists());
}

#[test]
fn the_csv_columns_are_documented() {
    let doc = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/report.md"),
    )
    .unwrap();
    for header in [mpeds::report::CELLS_HEADER, mpeds::report::AGGREGATE_HEADER] {
        assert!(doc.contains(header), "docs/report.md lacks {header}");
        for col in header.split(',') {
            assert!(
                doc.contains(&format!("| `{col}` |")),
                "docs/report.md: {col}"
            );
        }
    }
}

//! `mpeds report`: eval results become the paper's tables (ours beside the paper's)
//! and SVG plots; a broken result file is a one-line error naming it.

use assert_cmd::Command;

fn mpeds() -> Command {
    Command::cargo_bin("mpeds").unwrap()
}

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

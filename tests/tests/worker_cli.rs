//! The worker binary's local commands: `random-genome`, `eval` and `fit`.

use std::fs;
use std::path::Path;

use precog_e2e::{scratch, worker_ok, worker_output};
use serde_json::Value;

fn json(path: &Path) -> Value {
    serde_json::from_str(&fs::read_to_string(path).unwrap()).unwrap()
}

/// `evaluation.json` without its two wall-clock fields.
fn deterministic_part(path: &Path) -> Value {
    let mut v = json(path);
    let o = v.as_object_mut().unwrap();
    o.remove("sim_seconds");
    o.remove("regression_seconds");
    v
}

#[test]
fn random_genome_then_eval_writes_a_consistent_evaluation() {
    let dir = scratch("eval");
    for preset in ["paper", "original"] {
        let genome = worker_ok(&["random-genome", "--seed", "5", "--preset", preset]);
        assert_eq!(
            genome,
            worker_ok(&["random-genome", "--seed", "5", "--preset", preset])
        );
        let g: Value = serde_json::from_str(&genome).unwrap();
        let rows = g["weights"].as_array().unwrap();
        let shape = if preset == "paper" { (5, 8) } else { (8, 5) };
        assert_eq!((rows.len(), rows[0].as_array().unwrap().len()), shape);
        let file = dir.join(format!("{preset}.json"));
        fs::write(&file, &genome).unwrap();
        let file = file.to_str().unwrap();
        let (a, b) = (
            dir.join(format!("{preset}-a")),
            dir.join(format!("{preset}-b")),
        );
        for out in [&a, &b] {
            worker_ok(&[
                "eval",
                "--genome",
                file,
                "--steps",
                "500",
                "--horizon",
                "700",
                "--out",
                out.to_str().unwrap(),
            ]);
        }
        assert_eq!(
            deterministic_part(&a.join("evaluation.json")),
            deterministic_part(&b.join("evaluation.json"))
        );
        assert_eq!(
            fs::read(a.join("trajectory.csv")).unwrap(),
            fs::read(b.join("trajectory.csv")).unwrap()
        );
        let e = json(&a.join("evaluation.json"));
        assert_eq!(e["preset"], preset);
        assert_eq!(e["config"]["episode"]["steps"], 500);
        let trajectory = fs::read_to_string(a.join("trajectory.csv")).unwrap();
        let lines: Vec<&str> = trajectory.lines().collect();
        assert_eq!(lines[0], "step,x,y,z");
        assert_eq!(lines.len(), 701);
        // Efficacy is x at the last training step.
        let x499: f64 = lines[500].split(',').nth(1).unwrap().parse().unwrap();
        assert_eq!(e["efficacy"].as_f64().unwrap(), x499);
        let p = e["predictability"].as_f64().unwrap();
        assert!(p <= 1.0 && p.is_finite(), "{p}");
        assert!(e["holdout_predictability"].as_f64().is_some());
        let predicted = fs::read_to_string(a.join("predicted.csv")).unwrap();
        assert_eq!(predicted.lines().count(), 701);
        assert!(e["eq_x"]["infix"].as_str().unwrap().contains('t') || e["eq_x"]["complexity"] == 1);
    }
    let out = dir.join("no-regression");
    worker_ok(&[
        "eval",
        "--genome",
        dir.join("paper.json").to_str().unwrap(),
        "--steps",
        "300",
        "--no-regression",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(json(&out.join("evaluation.json"))["predictability"].is_null());
    assert!(!out.join("predicted.csv").exists());
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn bad_genome_files_name_the_entry_and_write_nothing() {
    let dir = scratch("bad-genome");
    let mut weights = vec![vec![0.0; 8]; 5];
    weights[2][3] = 1.5;
    for (text, needle) in [
        (
            serde_json::json!({"preset": "paper", "weights": weights}).to_string(),
            "weights[2][3] = 1.5",
        ),
        (
            serde_json::json!({"preset": "paper", "weights": vec![vec![0.0; 8]; 4]}).to_string(),
            "5 rows",
        ),
        (
            serde_json::json!({"preset": "hexapod", "weights": [[0.0]]}).to_string(),
            "hexapod",
        ),
        (
            "{\"preset\": \"paper\", \"weights\": [[0.1,".to_owned(),
            "genome file",
        ),
    ] {
        let file = dir.join("g.json");
        fs::write(&file, text).unwrap();
        let out = dir.join("out");
        let o = worker_output(&[
            "eval",
            "--genome",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{stderr}");
        assert!(
            !stderr.contains('\u{1b}'),
            "escape codes in redirected output: {stderr:?}"
        );
        assert!(stderr.contains(needle), "{stderr}");
        assert!(!out.exists());
    }
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn fit_recovers_a_known_path_and_reports_the_holdout() {
    let dir = scratch("fit");
    let mut csv = String::from("time,px,py\n");
    for t in 0..3000 {
        let t = f64::from(t);
        csv.push_str(&format!(
            "{t},{},{}\n",
            0.002 * t + 0.5,
            0.3 * (t * 0.001).sin()
        ));
    }
    let file = dir.join("path.csv");
    fs::write(&file, csv).unwrap();
    let out = dir.join("out");
    worker_ok(&[
        "fit",
        "--trajectory",
        file.to_str().unwrap(),
        "--fit-steps",
        "2000",
        "--step-column",
        "time",
        "--x-column",
        "px",
        "--y-column",
        "py",
        "--out",
        out.to_str().unwrap(),
    ]);
    let f = json(&out.join("fit.json"));
    assert!(f["predictability"].as_f64().unwrap() > 0.999, "{f}");
    assert!(f["holdout_predictability"].as_f64().unwrap() > 0.99, "{f}");
    assert_eq!(
        fs::read_to_string(out.join("predicted.csv"))
            .unwrap()
            .lines()
            .count(),
        3001
    );

    let missing = dir.join("missing-out");
    let o = worker_output(&[
        "fit",
        "--trajectory",
        file.to_str().unwrap(),
        "--out",
        missing.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing column `step`"));
    assert!(!missing.exists());
    let _ = fs::remove_dir_all(&dir);
}

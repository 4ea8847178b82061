//! Every file a trial writes reads back to the rows it was written from, non-finite floats
//! included (the manifest and checkpoints are the coordinator's, round-tripped beside them).

use results::read;
use results::rows::{EVALUATIONS_HEADER, GENERATIONS_HEADER, TIMINGS_HEADER};
use results::{
    EvaluationRow, FitSummary, GenerationRecord, GenerationView, GenomeLine, HallOfFame,
    KneeRecord, RobotPaths, RunInfo, Session, SurvivorRow, TimingRow, TrialFiles, names,
    write_atomic,
};
use sim_core::{Genome, Preset, Seed, Trajectory};

fn fit(p: f64) -> FitSummary {
    FitSummary {
        predictability: p,
        r2_x: p,
        r2_y: 0.75,
        eq_x: "0.5*sin(0.01*t + (-1.0)) + t".into(),
        eq_y: "t, \"quoted\"".into(),
        complexity_x: 9,
        length_x: 11,
        complexity_y: 1,
        length_y: 2,
        holdout_predictability: Some(-2.5e-7),
    }
}

fn record() -> GenerationRecord {
    let fits = [
        Some(fit(0.9)),
        Some(fit(f64::NEG_INFINITY)),
        None,
        Some(fit(1e-300)),
        Some(FitSummary::diverged(true)),
    ];
    let evaluations: Vec<EvaluationRow> = fits
        .into_iter()
        .enumerate()
        .map(|(i, fit)| EvaluationRow {
            id: i as u64,
            parent_id: (i > 0).then(|| i as u64 - 1),
            generation: 0,
            age: i as u32,
            efficacy: [0.1, -3.0, 1e16, 1e-5, f64::NEG_INFINITY][i],
            fit,
            diverged: i == 4,
        })
        .collect();
    let survivors: Vec<SurvivorRow> = evaluations
        .iter()
        .map(|e| SurvivorRow {
            generation: 0,
            id: e.id,
            efficacy: e.efficacy,
            predictability: e.predictability(),
            age: e.age,
        })
        .collect();
    let genomes: Vec<(u64, Genome)> = (0..5)
        .map(|i| (i, Genome::from_seed(Preset::Paper, Seed::root(i))))
        .collect();
    let mut hall_of_fame = HallOfFame::default();
    let born: Vec<(EvaluationRow, Genome)> = evaluations
        .iter()
        .cloned()
        .zip(genomes.iter().map(|(_, g)| g.clone()))
        .collect();
    let ids: Vec<u64> = survivors.iter().map(|s| s.id).collect();
    hall_of_fame.update(
        GenerationView {
            generation: 0,
            newborns: &born,
            non_dominated: &ids,
            survivors: &ids[1..],
        },
        Some(&|r: &EvaluationRow| r.predictability()),
    );
    GenerationRecord {
        logbook: results::logbook_row(results::Method::Precog, 0, 5, &survivors),
        hall_of_fame,
        genomes,
        timings: (0..5)
            .map(|i| TimingRow {
                id: i,
                worker: format!("remote 10.0.0.{i}:5000, pod"),
                sim_seconds: 0.1 * i as f64,
                regression_seconds: 0.0,
            })
            .collect(),
        survivors,
        evaluations,
    }
}

#[test]
fn every_file_reads_back_to_what_was_written() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("precog").join(names::trial_dir_name(0));
    let mut files = TrialFiles::create(&dir).unwrap();
    let rec = record();
    files.append(&rec).unwrap();
    check_appended(&dir, &rec);
    check_final(&dir, &mut files, &rec);
    check_run_info(tmp.path());
}

/// The appended files of a generation read back to its record.
fn check_appended(dir: &std::path::Path, rec: &GenerationRecord) {
    let evaluations = read::evaluations(&dir.join(names::EVALUATIONS)).unwrap();
    assert_eq!(evaluations, rec.evaluations);
    assert!(evaluations[4].diverged && evaluations[4].efficacy == f64::NEG_INFINITY);
    assert_eq!(evaluations[4].predictability(), Some(f64::NEG_INFINITY));
    assert_eq!(
        read::logbook(&dir.join(names::LOGBOOK)).unwrap(),
        vec![rec.logbook.clone()]
    );
    let hall = read::hall_of_fame(&dir.join(names::HALL_OF_FAME)).unwrap();
    assert_eq!(hall, rec.hall_of_fame);
    assert_eq!(hall.efficacy.as_ref().unwrap().row.id, 2);
    assert_eq!(hall.predictability.as_ref().unwrap().row.id, 0);
    assert_eq!(
        hall.predictability.as_ref().unwrap().lost_in_generation,
        Some(0)
    );
    assert_eq!(
        evaluations[1].predictability(),
        Some(f64::NEG_INFINITY),
        "a failed fit stays -inf"
    );
    assert_eq!(
        read::survivors(&dir.join(names::GENERATIONS)).unwrap(),
        rec.survivors
    );
    assert_eq!(
        read::timings(&dir.join(names::TIMINGS)).unwrap(),
        rec.timings
    );
    let genomes = read::genomes(&dir.join(names::GENOMES)).unwrap();
    let expected: Vec<GenomeLine> = rec
        .genomes
        .iter()
        .map(|(id, genome)| GenomeLine {
            id: *id,
            genome: genome.clone(),
        })
        .collect();
    assert_eq!(genomes, expected);

    for (file, header) in [
        (names::EVALUATIONS, EVALUATIONS_HEADER),
        (names::GENERATIONS, GENERATIONS_HEADER),
        (names::TIMINGS, TIMINGS_HEADER),
    ] {
        let text = std::fs::read_to_string(dir.join(file)).unwrap();
        assert_eq!(text.lines().next(), Some(header), "{file}");
    }
}

/// The final files (front, knee, paths) read back to what was written.
fn check_final(dir: &std::path::Path, files: &mut TrialFiles, rec: &GenerationRecord) {
    let knee = KneeRecord {
        id: 1,
        efficacy: -3.0,
        predictability: Some(f64::NEG_INFINITY),
        r2_x: Some(f64::NEG_INFINITY),
        r2_y: Some(0.75),
        eq_x: Some("0.0".into()),
        eq_y: Some("t".into()),
        age: 1,
        found_knee: false,
        newborn: true,
    };
    let steps = 5;
    let trajectory = Trajectory {
        x: (0..steps).map(|i| i as f64 * 0.1).collect(),
        y: vec![-0.0, 1e-7, 2.5, -3.25, 1e22],
        z: vec![0.5; steps],
        touch: vec![[1; 4]; steps],
        steps,
    };
    let paths = [
        RobotPaths {
            id: 1,
            trajectory: trajectory.clone(),
            predicted: Some((vec![0.0, 0.1, 0.2, 0.3, 0.4], vec![f64::NAN; 5])),
        },
        RobotPaths {
            id: 2,
            trajectory: trajectory.clone(),
            predicted: None,
        },
    ];
    let front = &rec.evaluations[1..3];
    files.write_final(front, &knee, &paths).unwrap();
    assert_eq!(read::evaluations(&dir.join(names::FRONT)).unwrap(), front);
    assert_eq!(read::knee(&dir.join(names::KNEE)).unwrap(), knee);
    let sim = read::track(&names::trajectory(dir, 1)).unwrap();
    assert_eq!(sim.x, trajectory.x);
    assert_eq!(sim.y, trajectory.y);
    assert_eq!(sim.step, vec![0.0, 1.0, 2.0, 3.0, 4.0]);
    let pred = read::track(&names::predicted(dir, 1)).unwrap();
    assert_eq!(pred.x, vec![0.0, 0.1, 0.2, 0.3, 0.4]);
    assert!(pred.y.iter().all(|v| v.is_nan()));
    assert!(!names::predicted(dir, 2).exists());
}

/// `run.json` reads back to its sessions, non-finite seconds included.
fn check_run_info(root: &std::path::Path) {
    let info = RunInfo {
        sessions: vec![
            Session {
                program: "precog-coordinator 0.1.0".into(),
                resumed: false,
                local_workers: 2,
                started: "2026-12-15T04:00:00Z".into(),
                ended: Some("2026-12-15T04:01:00Z".into()),
                seconds: Some(60.5),
                evaluations: Some(40),
                status: "finished".into(),
                service: None,
                provenance: Some(results::Provenance {
                    build: results::Build {
                        program: Some("precog-coordinator 0.1.0".into()),
                        commit: Some("0123abcd".into()),
                        dirty: Some(true),
                        ..results::Build::default()
                    },
                    host: results::Host {
                        command_line: vec!["coordinator".into(), "--trials".into(), "2".into()],
                        cores: Some(2),
                        ..results::Host::default()
                    },
                }),
            },
            Session {
                seconds: Some(f64::INFINITY),
                status: "running".into(),
                ..Session::default()
            },
        ],
    };
    let path = root.join(names::RUN_INFO);
    write_atomic(
        &path,
        serde_json::to_string_pretty(&info).unwrap().as_bytes(),
    )
    .unwrap();
    assert_eq!(read::run_info(&path).unwrap(), info);
}

#[test]
fn a_bad_cell_names_its_line_column_and_value() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join(names::GENERATIONS);
    std::fs::write(
        &path,
        format!("{GENERATIONS_HEADER}\n0,1,0.5,,0\n0,2,far,,0\n"),
    )
    .unwrap();
    let err = read::survivors(&path).unwrap_err().to_string();
    assert!(
        err.contains("line 3") && err.contains("efficacy") && err.contains("\"far\""),
        "{err}"
    );
    std::fs::write(&path, "generation,id,age\n0,1,0\n").unwrap();
    let err = read::survivors(&path).unwrap_err().to_string();
    assert!(err.contains("no column efficacy"), "{err}");
}

#[test]
fn a_cut_off_last_line_is_dropped() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join(names::TIMINGS);
    std::fs::write(
        &path,
        format!("{TIMINGS_HEADER}\n0,local-0,0.5,0.0\n1,local-1,0."),
    )
    .unwrap();
    assert!(read::is_torn(&path));
    assert_eq!(read::timings(&path).unwrap().len(), 1);
}

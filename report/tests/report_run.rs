//! The report built from results directories: a synthetic run written in the exact format of the
//! brief (every file a real run writes that the report reads), partial runs, and bad input.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use report::{self, ReportError, stats};
use tempfile::TempDir;

/// A small deterministic generator (splitmix64), so the synthetic run is the same every time.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// How much of a synthetic run to write.
#[derive(Clone)]
struct Shape {
    methods: Vec<&'static str>,
    trials: u32,
    generations: u32,
    population: u64,
    steps: usize,
    /// Stop after this generation: no front, knee or final trajectories.
    stop_at: Option<u32>,
}

impl Default for Shape {
    fn default() -> Self {
        Shape {
            methods: vec!["precog", "afpo"],
            trials: 4,
            generations: 20,
            population: 6,
            steps: 300,
            stop_at: None,
        }
    }
}

/// (x, y) per step.
type Points = Vec<(f64, f64)>;

struct Robot {
    id: u64,
    parent: Option<u64>,
    generation: u32,
    age: u32,
    a: f64,
    b: f64,
    c: f64,
    d: f64,
    efficacy: f64,
    predictability: f64,
}

impl Robot {
    fn eq_x(&self) -> String {
        format!("{}*t + {}*sin({}*t)", self.a, self.b, self.c)
    }
    fn eq_y(&self) -> String {
        format!("{}*t^2 - {}", self.d, self.b)
    }
    /// Simulated (x, y) and the equations' prediction, t = step.
    fn paths(&self, steps: usize) -> (Points, Points) {
        let mut sim = Vec::new();
        let mut pred = Vec::new();
        for t in 0..steps {
            let tf = t as f64;
            let px = self.a * tf + self.b * (self.c * tf).sin();
            let py = self.d * tf * tf - self.b;
            let wobble = (1.0 - self.predictability) * 3.0;
            sim.push((
                px + wobble * (tf * 0.05).sin(),
                py + wobble * (tf * 0.07).cos(),
            ));
            pred.push((px, py));
        }
        (sim, pred)
    }
}

fn robot(
    rng: &mut Rng,
    id: u64,
    parent: Option<u64>,
    generation: u32,
    precog: bool,
    steps: usize,
) -> Robot {
    let a = 0.02 + 0.06 * rng.next();
    let b = 0.1 + rng.next();
    let c = 0.01 + 0.05 * rng.next();
    let d = 1e-6 * rng.next();
    let predictability = if precog {
        0.9 + 0.1 * rng.next()
    } else {
        0.4 + 0.4 * rng.next()
    };
    let mut r = Robot {
        id,
        parent,
        generation,
        age: 0,
        a,
        b,
        c,
        d,
        efficacy: 0.0,
        predictability,
    };
    r.efficacy = r.paths(steps).0.last().unwrap().0;
    r
}

fn write(path: &Path, text: &str) {
    fs::create_dir_all(path.parent().unwrap()).unwrap();
    fs::write(path, text).unwrap();
}

const EVAL_HEADER: &str = "id,parent_id,generation,age,efficacy,predictability,r2_x,r2_y,eq_x,eq_y,complexity_x,length_x,complexity_y,length_y\n";

fn eval_row(r: &Robot, fitted: bool) -> String {
    if fitted {
        format!(
            "{},{},{},{},{},{},{},{},{},{},5,10,5,7\n",
            r.id,
            r.parent.map(|p| p.to_string()).unwrap_or_default(),
            r.generation,
            r.age,
            r.efficacy,
            r.predictability,
            r.predictability,
            r.predictability,
            r.eq_x(),
            r.eq_y()
        )
    } else {
        format!(
            "{},{},{},{},{},,,,,,,,,\n",
            r.id,
            r.parent.map(|p| p.to_string()).unwrap_or_default(),
            r.generation,
            r.age,
            r.efficacy
        )
    }
}

fn write_paths(dir: &Path, r: &Robot, steps: usize, predicted: bool) {
    let (sim, pred) = r.paths(steps);
    let mut s = String::from("step,x,y,z\n");
    for (t, (x, y)) in sim.iter().enumerate() {
        let _ = writeln!(s, "{t},{x},{y},0.5");
    }
    write(&dir.join("trajectories").join(format!("{}.csv", r.id)), &s);
    if predicted {
        let mut p = String::from("step,x,y\n");
        for (t, (x, y)) in pred.iter().enumerate() {
            let _ = writeln!(p, "{t},{x},{y}");
        }
        write(&dir.join("predicted").join(format!("{}.csv", r.id)), &p);
    }
}

/// Writes a synthetic run in the results format of the brief and returns its directory.
fn synthetic_run(root: &Path, shape: &Shape) -> PathBuf {
    let dir = root.to_path_buf();
    fs::create_dir_all(&dir).unwrap();
    write(
        &dir.join("manifest.json"),
        &format!(
            "{{\"program\": \"precog synthetic test\", \"format\": 1, \"experiment\": \
             {{\"trials\": {}, \"generations\": {}, \"population\": {}, \"method\": \"{}\", \
             \"seed\": 7}}}}\n",
            shape.trials,
            shape.generations,
            shape.population,
            if shape.methods.len() == 2 {
                "both"
            } else {
                shape.methods[0]
            }
        ),
    );
    for (mi, &method) in shape.methods.iter().enumerate() {
        let precog = method == "precog";
        for trial in 0..shape.trials {
            let mut rng = Rng(1000 * mi as u64 + u64::from(trial));
            let tdir = dir.join(method).join(format!("trial-{trial:02}"));
            let (all, parents) = write_generations(&tdir, &mut rng, shape, precog);
            if shape.stop_at.is_none() {
                write_final(&tdir, &all, &parents, shape, precog);
            }
        }
    }
    dir
}

/// A synthetic trial's evolution: its generations, evaluations and timings files; every robot
/// and the final parents (indices into them).
fn write_generations(
    tdir: &Path,
    rng: &mut Rng,
    shape: &Shape,
    precog: bool,
) -> (Vec<Robot>, Vec<usize>) {
    let mut all: Vec<Robot> = Vec::new();
    let mut next_id = 0u64;
    let mut parents: Vec<usize> = Vec::new();
    for _ in 0..shape.population {
        all.push(robot(rng, next_id, None, 0, precog, shape.steps));
        parents.push(all.len() - 1);
        next_id += 1;
    }
    let mut gens = String::from("generation,id,efficacy,predictability,age\n");
    let mut timings = String::from("id,worker,sim_seconds,regression_seconds\n");
    let last = shape.stop_at.unwrap_or(shape.generations);
    for g in 0..=last {
        if g > 0 {
            let mut pool = parents.clone();
            for &p in &parents {
                let mut child = robot(rng, next_id, Some(all[p].id), g, precog, shape.steps);
                child.age = all[p].age + 1;
                // Children improve slowly on their parents.
                child.efficacy = all[p].efficacy.max(child.efficacy * 0.9) + 0.05 * rng.next();
                next_id += 1;
                all.push(child);
                pool.push(all.len() - 1);
            }
            pool.sort_by(|&x, &y| {
                let s = |i: usize| all[i].efficacy + 10.0 * all[i].predictability;
                s(y).total_cmp(&s(x))
            });
            pool.truncate(shape.population as usize);
            pool.sort();
            parents = pool;
        }
        for &p in &parents {
            let r = &all[p];
            if precog {
                let _ = writeln!(
                    gens,
                    "{g},{},{},{},{}",
                    r.id, r.efficacy, r.predictability, r.age
                );
            } else {
                let _ = writeln!(gens, "{g},{},{},,{}", r.id, r.efficacy, r.age);
            }
        }
    }
    let mut evals = String::from(EVAL_HEADER);
    for r in &all {
        evals.push_str(&eval_row(r, precog));
        let reg = if precog {
            format!("{}", 0.1 + 0.01 * rng.next())
        } else {
            "0".into()
        };
        let _ = writeln!(timings, "{},local-0,{},{reg}", r.id, 0.5 + 0.1 * rng.next());
    }
    write(&tdir.join("evaluations.csv"), &evals);
    write(&tdir.join("generations.csv"), &gens);
    write(&tdir.join("timings.csv"), &timings);
    write(&tdir.join("genomes.jsonl"), "");
    (all, parents)
}

/// A finished synthetic trial's front (non-dominated parents, with their paths) and knee.
fn write_final(tdir: &Path, all: &[Robot], parents: &[usize], shape: &Shape, precog: bool) {
    // The final front: non-dominated parents (efficacy, predictability) for PRECOG,
    // (efficacy, -age) for AFPO.
    let key = |i: usize| -> (f64, f64) {
        let r = &all[i];
        if precog {
            (r.efficacy, r.predictability)
        } else {
            (r.efficacy, -f64::from(r.age))
        }
    };
    let mut front: Vec<usize> = parents
        .iter()
        .copied()
        .filter(|&i| {
            let (a, b) = key(i);
            !parents.iter().any(|&j| {
                let (c, d) = key(j);
                c >= a && d >= b && (c > a || d > b)
            })
        })
        .collect();
    front.sort_by(|&x, &y| all[x].efficacy.total_cmp(&all[y].efficacy));
    let mut fcsv = String::from(EVAL_HEADER);
    for &i in &front {
        fcsv.push_str(&eval_row(&all[i], precog));
        write_paths(tdir, &all[i], shape.steps, precog);
    }
    write(&tdir.join("front.csv"), &fcsv);
    let knee = &all[front[front.len() / 2]];
    write_paths(tdir, knee, shape.steps, true);
    write(
        &tdir.join("knee.json"),
        &serde_json::json!({
            "id": knee.id, "efficacy": knee.efficacy, "predictability": knee.predictability,
            "r2_x": knee.predictability, "r2_y": knee.predictability,
            "eq_x": knee.eq_x(), "eq_y": knee.eq_y(), "age": knee.age, "found_knee": true
        })
        .to_string(),
    );
}

/// A fresh directory for one test, removed when the returned guard drops (also on a panic).
fn temp_dir(name: &str) -> TempDir {
    tempfile::Builder::new()
        .prefix(&format!("precog-report-{name}-"))
        .tempdir()
        .unwrap()
}

/// Every `href` and `src` of the page, and whether each resolves to a file (relative links only).
fn check_links(index: &Path) -> Vec<String> {
    let html = fs::read_to_string(index).unwrap();
    let base = index.parent().unwrap();
    let mut links = Vec::new();
    for attr in ["href=\"", "src=\""] {
        let mut rest = html.as_str();
        while let Some(i) = rest.find(attr) {
            rest = &rest[i + attr.len()..];
            let end = rest.find('"').unwrap();
            let link = rest[..end].replace("&amp;", "&");
            rest = &rest[end..];
            if let Some(anchor) = link.strip_prefix('#') {
                assert!(
                    html.contains(&format!("id=\"{anchor}\"")),
                    "dangling anchor {link}"
                );
                continue;
            }
            assert!(
                !link.contains("://") && !link.starts_with('/'),
                "not a relative link: {link}"
            );
            assert!(
                base.join(&link).is_file(),
                "broken link {link} in {}",
                index.display()
            );
            links.push(link);
        }
    }
    links
}

/// A PNG of the report: decodes, is one or two columns (990 px each) wide at 300 dpi, and is not
/// blank.
fn check_png(path: &Path) {
    let bytes = fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    // One column, or both columns of a page (Figures 5 and 6).
    assert!(
        [report::plot::COLUMN_PX, 2 * report::plot::COLUMN_PX].contains(&info.width),
        "{}: {} px wide",
        path.display(),
        info.width
    );
    assert!(info.height > 300, "{}: {}", path.display(), info.height);
    assert_eq!(reader.info().pixel_dims.unwrap().xppu, 11811, "300 dpi");
    let px = buf.chunks(4).count();
    let ink = buf.chunks(4).filter(|p| p[0] < 200 || p[1] < 200).count();
    assert!(
        ink * 100 > px,
        "{} is blank: {ink} of {px} pixels drawn",
        path.display()
    );
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(path).unwrap()).unwrap()
}

fn knee_values(dir: &Path, method: &str, trials: u32, key: &str) -> Vec<f64> {
    (0..trials)
        .map(|t| {
            read_json(
                &dir.join(method)
                    .join(format!("trial-{t:02}"))
                    .join("knee.json"),
            )[key]
                .as_f64()
                .unwrap()
        })
        .collect()
}

#[test]
fn full_synthetic_run_has_every_figure_and_resolving_links() {
    let shape = Shape::default();
    let tmp = temp_dir("full");
    let dir = synthetic_run(tmp.path(), &shape);
    let rep = report::build(&dir).unwrap();
    let out = dir.join("report");
    check_figures_and_links(&rep, &out);
    check_tables(&out, &shape);
    check_summary(&rep, &dir, &out);
    check_figure_numbers(&out);

    // Building again replaces the report.
    let again = report::build(&dir).unwrap();
    assert_eq!(again.summary, rep.summary);
    assert!(!dir.join("report.partial").exists());
}

/// Every figure of the full report: its SVG, PNG, PDF and CSV, each shown and linked from the
/// page; no replays (the synthetic run has no genomes).
fn check_figures_and_links(rep: &report::ReportSummary, out: &Path) {
    let expected: Vec<String> = report::figure::stems(&results::Method::ALL)
        .iter()
        .map(|stem| format!("{stem}.svg"))
        .collect();
    for f in &expected {
        let p = out.join(f);
        assert!(p.is_file(), "missing figure {f}");
        check_png(&out.join(f.replace(".svg", ".png")));
        let pdf = fs::read(out.join(f.replace(".svg", ".pdf"))).unwrap();
        assert!(pdf.starts_with(b"%PDF-") && pdf.len() > 1000, "{f}: PDF");
        let svg = fs::read_to_string(&p).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("</svg>"),
            "{f} is not an SVG"
        );
        let csv = out.join(f.replace(".svg", ".csv"));
        assert!(csv.is_file(), "missing data {}", csv.display());
        assert!(
            fs::read_to_string(&csv).unwrap().lines().count() > 1,
            "{} empty",
            csv.display()
        );
    }
    assert_eq!(rep.figures.len(), expected.len(), "{:?}", rep.figures);
    let links = check_links(&rep.index);
    for f in &expected {
        assert!(links.iter().any(|l| l == f), "page does not show {f}");
    }
    assert!(links.iter().any(|l| l == "summary.json"));
    assert!(
        links
            .iter()
            .any(|l| l.starts_with("../precog/trial-00/trajectories/"))
    );
    // The synthetic run has no genomes, no physics and no fit settings in its manifest: the
    // report says it cannot replay or fit AFPO's best robot, instead of linking.
    assert_eq!(rep.missing.len(), 2, "{:?}", rep.missing);
    assert!(
        rep.missing
            .iter()
            .any(|m| m.contains("no replays") && m.contains("manifest.json")),
        "{:?}",
        rep.missing
    );
    assert!(
        rep.missing
            .iter()
            .any(|m| m.contains("could not be fitted by the report")),
        "{:?}",
        rep.missing
    );
    assert!(rep.replays.is_empty());
    assert!(out.join("robot.png").is_file());
}

/// The run-level tables: `evaluations.csv` and its schema, the recomputed hypervolumes and hall
/// of fame.
fn check_tables(out: &Path, shape: &Shape) {
    // The run-level table: one row per robot of every trial, ids as integers, and its schema.
    let table = fs::read_to_string(out.join("evaluations.csv")).unwrap();
    let header = table.lines().next().unwrap();
    assert!(header.starts_with("method,trial,id,parent_id,"), "{header}");
    let robots =
        2 * shape.trials as usize * (shape.population as usize) * (shape.generations as usize + 1);
    assert!(
        table.lines().count() > robots / 2,
        "{} rows",
        table.lines().count()
    );
    let parent = header.split(',').position(|c| c == "parent_id").unwrap();
    for line in table.lines().skip(1).take(50) {
        let cell = line.split(',').nth(parent).unwrap();
        assert!(
            cell.parse::<i64>().is_ok(),
            "parent_id {cell:?} is not an integer"
        );
    }
    let schema = read_json(&out.join("evaluations.json"));
    assert_eq!(schema["format"], report::tidy::FORMAT);
    check_afpo_knees_in_the_table(out, &table, shape);
    // The synthetic run has no logbook.csv or hall-of-fame.json: both are recomputed.
    let hv = fs::read_to_string(out.join("hypervolume-over-generations.csv")).unwrap();
    assert_eq!(
        hv.lines().count(),
        1 + 2 * (shape.generations as usize + 1),
        "{hv}"
    );
    let hall = fs::read_to_string(out.join("hall-of-fame.csv")).unwrap();
    assert!(
        hall.lines().skip(1).all(|l| l.contains(",recomputed,")),
        "{hall}"
    );
    assert_eq!(hall.lines().count(), 1 + 3 * shape.trials as usize);
}

/// Issue 29, point 2: AFPO's knees, fitted after evolution, carry their fit in the tidy table
/// (predictability and R^2 filled, `fitted_after_evolution` true), as `knee.json` has it.
fn check_afpo_knees_in_the_table(out: &Path, table: &str, shape: &Shape) {
    let header: Vec<&str> = table.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|c| *c == name).unwrap();
    let (method, trial, id) = (col("method"), col("trial"), col("id"));
    let (p, late) = (col("predictability"), col("fitted_after_evolution"));
    let run = out.parent().unwrap();
    for t in 0..shape.trials {
        let knee = read_json(&run.join(format!("afpo/trial-{t:02}/knee.json")));
        let kid = knee["id"].as_u64().unwrap().to_string();
        let rows: Vec<Vec<&str>> = table
            .lines()
            .map(|l| l.split(',').collect::<Vec<_>>())
            .filter(|r| r[method] == "afpo" && r[trial] == t.to_string() && r[id] == kid)
            .collect();
        assert!(
            !rows.is_empty(),
            "afpo trial {t} knee {kid} not in the table"
        );
        for r in rows {
            let got: f64 = r[p].parse().expect("AFPO's knee predictability is filled");
            let want = knee["predictability"].as_f64().unwrap();
            assert!((got - want).abs() <= 1e-12 * want.abs(), "{got} vs {want}");
            assert_eq!(r[late], "true", "afpo trial {t} knee {kid}");
        }
    }
}

/// `summary.json` and the page's numbers, recomputed from the knee files.
fn check_summary(rep: &report::ReportSummary, dir: &Path, out: &Path) {
    // summary.json: the schema, and numbers recomputed here from the knee files.
    let s = read_json(&out.join("summary.json"));
    let keys = |v: &serde_json::Value| -> BTreeSet<String> {
        v.as_object().unwrap().keys().cloned().collect()
    };
    assert_eq!(
        keys(&s),
        ["demonstration", "methods", "physics", "tests"]
            .map(String::from)
            .into()
    );
    // 4 trials a side: a demonstration, not a reproduction, and the page and verdict say so.
    assert_eq!(s["demonstration"], true);
    assert!(
        rep.verdict
            .starts_with("A demonstration, not a reproduction")
    );
    assert_eq!(
        keys(&s["methods"]),
        ["afpo", "precog"].map(String::from).into()
    );
    assert_eq!(
        keys(&s["tests"]),
        ["efficacy", "efficacy_equivalence", "predictability"]
            .map(String::from)
            .into()
    );
    for m in ["precog", "afpo"] {
        let ms = &s["methods"][m];
        assert_eq!(
            keys(ms),
            [
                "fallback_knees",
                "finished_trials",
                "knees",
                "mean",
                "newborn_knees",
                "std",
                "trials"
            ]
            .map(String::from)
            .into()
        );
        assert_eq!(ms["trials"], 4);
        assert_eq!(ms["finished_trials"], 4);
        assert_eq!(ms["fallback_knees"], 0);
        // These knee files predate the `newborn` field: none counts as newborn.
        assert_eq!(ms["newborn_knees"], 0);
        let knees = ms["knees"].as_array().unwrap();
        assert_eq!(knees.len(), 4);
        assert_eq!(
            keys(&knees[0]),
            ["efficacy", "found_knee", "id", "predictability", "trial"]
                .map(String::from)
                .into()
        );
        let eff = knee_values(dir, m, 4, "efficacy");
        let mean = eff.iter().sum::<f64>() / 4.0;
        assert!((ms["mean"]["efficacy"].as_f64().unwrap() - mean).abs() < 1e-12);
        let var = eff.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / 3.0;
        assert!((ms["std"]["efficacy"].as_f64().unwrap() - var.sqrt()).abs() < 1e-12);
    }
    let (pp, ap) = (
        knee_values(dir, "precog", 4, "predictability"),
        knee_values(dir, "afpo", 4, "predictability"),
    );
    // Synthetic PRECOG knees are all more predictable than AFPO's: U = 16 of 16, exact p = 1/70.
    assert_eq!(s["tests"]["predictability"]["u"].as_f64().unwrap(), 16.0);
    assert!((s["tests"]["predictability"]["p"].as_f64().unwrap() - 1.0 / 70.0).abs() < 1e-12);
    let direct = stats::mann_whitney_u(&pp, &ap, stats::Alternative::Greater).unwrap();
    assert_eq!(direct.u, 16.0);
    assert!(
        rep.verdict.contains("significantly more predictable"),
        "{}",
        rep.verdict
    );
    let html = fs::read_to_string(&rep.index).unwrap();
    assert!(
        html.contains("17.21")
            && html.contains("14.55")
            && html.contains("0.797")
            && html.contains("0.972")
    );
    assert!(html.contains(&rep.verdict));
}

/// The numbers behind Figures 3, 8 and 9.
fn check_figure_numbers(out: &Path) {
    // Figure 9's numbers: x(t) = a*t + b*sin(c*t) has 10 nodes, y(t) = d*t^2 - b has 7.
    let lengths = fs::read_to_string(out.join("equation-lengths.csv")).unwrap();
    let first = lengths.lines().nth(1).unwrap();
    let cols: Vec<&str> = first.split(',').collect();
    assert_eq!(cols[0], "0");
    assert_eq!(cols[2], "8.5", "{first}");
    assert_eq!((cols[4], cols[5]), ("10", "7"));
    // Figure 8's: per front robot one sin, one pow, one + and one -, three * in x and one in y.
    let ops = fs::read_to_string(out.join("operators.csv")).unwrap();
    for line in ops.lines().skip(1).filter(|l| l.starts_with("0,")) {
        let c: Vec<&str> = line.split(',').collect();
        let front: usize = c[1].parse().unwrap();
        let count: usize = c[4].parse().unwrap();
        let per = match c[3] {
            "+" | "-" | "sin" | "pow" => 1,
            "*" => 4,
            _ => 0,
        };
        assert_eq!(count, per * front, "{line}");
    }
    // Figure 3 covers generations 0..=20 for both methods, 4 trials each.
    let eff = fs::read_to_string(out.join("efficacy-over-generations.csv")).unwrap();
    assert_eq!(eff.lines().count(), 1 + 2 * 21);
    assert!(
        eff.lines()
            .skip(1)
            .all(|l| l.split(',').nth(2) == Some("4"))
    );
}

#[test]
fn stopped_single_trial_run_says_what_is_missing() {
    let shape = Shape {
        methods: vec!["precog"],
        trials: 1,
        stop_at: Some(7),
        ..Shape::default()
    };
    let tmp = temp_dir("stopped");
    let dir = synthetic_run(tmp.path(), &shape);
    write(
        &dir.join("run.json"),
        "{\"sessions\": [{\"status\": \"interrupted\", \"seconds\": 12.5}]}\n",
    );
    let rep = report::build(&dir).unwrap();
    check_links(&rep.index);
    let text = rep.missing.join("\n");
    assert!(
        text.contains("precog trial 0: no front.csv, knee.json (the trial did not finish)"),
        "{text}"
    );
    assert!(
        text.contains("last session did not finish (run.json status: interrupted)"),
        "{text}"
    );
    assert!(
        text.contains("generations.csv ends at generation 7 of 20"),
        "{text}"
    );
    assert!(rep.verdict.starts_with("Cannot tell"), "{}", rep.verdict);
    let s = read_json(&dir.join("report/summary.json"));
    assert!(s["tests"]["efficacy"].is_null() && s["tests"]["predictability"].is_null());
    assert_eq!(s["methods"]["precog"]["knees"].as_array().unwrap().len(), 0);
    // What can be drawn from an unfinished trial is drawn.
    for f in [
        "fronts-precog.svg",
        "efficacy-over-generations.svg",
        "operators.svg",
        "timings.svg",
    ] {
        assert!(dir.join("report").join(f).is_file(), "{f}");
    }
    assert!(!dir.join("report/knees.svg").exists());
    let html = fs::read_to_string(&rep.index).unwrap();
    assert!(html.contains("What this report lacks"));
    assert!(html.contains("this run evolved PRECOG only"), "{text}");
    assert!(!html.contains("no afpo"), "{text}");
    assert!(html.contains("no front.csv, knee.json (the trial did not finish)"));
    // The sections that cannot be drawn say so where the figure would be.
    assert!(html.contains("<p class=\"missing\">Not drawn: "), "{html}");
}

#[test]
fn afpo_only_run_builds() {
    let shape = Shape {
        methods: vec!["afpo"],
        trials: 2,
        ..Shape::default()
    };
    let tmp = temp_dir("afpo");
    let dir = synthetic_run(tmp.path(), &shape);
    let rep = report::build(&dir).unwrap();
    check_links(&rep.index);
    assert!(
        rep.missing
            .iter()
            .any(|m| m.contains("AFPO fits no equations")),
        "{:?}",
        rep.missing
    );
    assert!(dir.join("report/knees.svg").is_file());
    assert!(dir.join("report/fronts-afpo.svg").is_file());
    assert!(!dir.join("report/operators.svg").exists());
    assert_eq!(rep.summary.methods["afpo"].knees.len(), 2);
}

#[test]
fn a_bad_cell_drops_the_trial_with_a_note_naming_it() {
    let shape = Shape {
        trials: 2,
        generations: 10,
        ..Shape::default()
    };
    let tmp = temp_dir("bad");
    let dir = synthetic_run(tmp.path(), &shape);
    let f = dir.join("afpo/trial-01/evaluations.csv");
    let text = fs::read_to_string(&f).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[3].split(',').map(String::from).collect();
    cells[4] = "far".into();
    lines[3] = cells.join(",");
    fs::write(&f, lines.join("\n") + "\n").unwrap();
    let rep = report::build(&dir).unwrap();
    let note = rep
        .missing
        .iter()
        .find(|m| m.contains("afpo trial 1 is unreadable"))
        .unwrap_or_else(|| panic!("{:?}", rep.missing));
    assert!(
        note.contains("line 4") && note.contains("efficacy") && note.contains("\"far\""),
        "{note}"
    );
    assert_eq!(rep.summary.methods["afpo"].knees.len(), 1);
    check_links(&rep.index);
}

#[test]
fn not_a_run_is_an_error() {
    let tmp = temp_dir("empty");
    let empty = tmp.path();
    assert!(matches!(
        report::build(empty),
        Err(ReportError::NotARun { .. })
    ));
    let nowhere = empty.join("nowhere");
    let err = report::build(&nowhere).unwrap_err();
    assert!(err.to_string().contains("nowhere"), "{err}");
}

#[test]
fn a_failed_knee_fit_ranks_lowest_and_leaves_the_mean_undefined() {
    let tmp = temp_dir("failed-fit");
    let dir = synthetic_run(tmp.path(), &Shape::default());
    // A failed fit scores -infinity, which knee.json holds as the string "-inf" (format 2).
    let file = dir.join("afpo/trial-00/knee.json");
    let mut knee = read_json(&file);
    knee["predictability"] = serde_json::Value::from("-inf");
    fs::write(&file, knee.to_string()).unwrap();
    let rep = report::build(&dir).unwrap();
    let afpo = &rep.summary.methods["afpo"];
    assert_eq!(afpo.knees[0].predictability, None);
    assert_eq!(afpo.mean.predictability, None);
    assert!(afpo.mean.efficacy.is_some());
    assert!(
        rep.missing.iter().any(|m| m.contains("-infinity")),
        "{:?}",
        rep.missing
    );
    let mut ap = vec![f64::NEG_INFINITY];
    for t in 1..4 {
        let k = read_json(&dir.join(format!("afpo/trial-{t:02}/knee.json")));
        ap.push(k["predictability"].as_f64().unwrap());
    }
    let pp = knee_values(&dir, "precog", 4, "predictability");
    let direct = stats::mann_whitney_u(&pp, &ap, stats::Alternative::Greater).unwrap();
    let test = rep.summary.tests.predictability.unwrap();
    assert_eq!((test.u, test.p), (direct.u, direct.p));
    check_links(&rep.index);
}

#[test]
fn a_torn_last_line_is_dropped_with_a_note_and_the_trial_kept() {
    let shape = Shape {
        trials: 2,
        generations: 10,
        ..Shape::default()
    };
    let tmp = temp_dir("torn");
    let dir = synthetic_run(tmp.path(), &shape);
    let tdir = dir.join("precog/trial-01");
    for (name, partial) in [
        ("evaluations.csv", "999,3,10,1,0.2"),
        ("generations.csv", "10,999,0."),
    ] {
        let mut text = fs::read_to_string(tdir.join(name)).unwrap();
        text.push_str(partial);
        fs::write(tdir.join(name), text).unwrap();
    }
    let rep = report::build(&dir).unwrap();
    for name in ["evaluations.csv", "generations.csv"] {
        assert!(
            rep.missing.iter().any(|m| m
                == &format!(
                    "precog trial 1: the last line of {name} is incomplete (the run stopped \
                     while writing it) and is ignored"
                )),
            "{name}: {:?}",
            rep.missing
        );
    }
    assert!(
        !rep.missing.iter().any(|m| m.contains("unreadable")),
        "{:?}",
        rep.missing
    );
    assert_eq!(rep.summary.methods["precog"].knees.len(), 2);
    check_links(&rep.index);
}

#[test]
fn the_manifest_is_read_typed_and_tolerantly() {
    let tmp = temp_dir("manifest");
    let dir = synthetic_run(tmp.path(), &Shape::default());
    // A newer manifest: horizon null, holdout objective, and keys the report does not know.
    write(
        &dir.join("manifest.json"),
        "{\"format\": 2, \"future\": [1], \"experiment\": {\"trials\": 3, \"generations\": 20, \
         \"horizon\": null, \"objective\": \"holdout\", \"steps\": 2000, \"new_key\": true}}\n",
    );
    let rep = report::build(&dir).unwrap();
    let text = rep.missing.join("\n");
    assert!(text.contains("objective = holdout"), "{text}");
    let html = fs::read_to_string(&rep.index).unwrap();
    assert!(html.contains("<tr><td>horizon</td><td>none</td>"), "{html}");
    assert!(html.contains("<tr><td>steps</td><td>2000</td>"), "{html}");
    assert!(html.contains("<tr><td>preset</td><td>-</td>"), "{html}");
    // A key of a newer format is shown too, after the known ones.
    assert!(
        html.contains("<tr><td>new_key</td><td>true</td><td>-</td></tr>"),
        "{html}"
    );
    // A manifest of the wrong shape is a note; the trials are still reported.
    write(
        &dir.join("manifest.json"),
        "{\"experiment\": [\"three\"]}\n",
    );
    let rep = report::build(&dir).unwrap();
    let text = rep.missing.join("\n");
    assert!(text.contains("manifest.json: unexpected content"), "{text}");
    assert!(rep.summary.methods.contains_key("precog"), "{text}");
}

/// Writes `genomes` as `front-genomes.jsonl` of a trial, one `genomes.jsonl` line each.
fn write_front_genomes(tdir: &Path, genomes: &[(u64, sim_core::Genome)]) {
    let text: String = genomes
        .iter()
        .map(|(id, g)| {
            let line = results::GenomeLine {
                id: *id,
                genome: g.clone(),
            };
            serde_json::to_string(&line).unwrap() + "\n"
        })
        .collect();
    write(&tdir.join(results::names::FRONT_GENOMES), &text);
}

/// The ids in a trial's file (front.csv, evaluations.csv).
fn ids(file: &Path) -> Vec<u64> {
    fs::read_to_string(file)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn replays_simulate_the_kept_genomes_and_say_what_they_cannot() {
    let shape = Shape {
        trials: 2,
        generations: 3,
        population: 4,
        steps: 120,
        ..Shape::default()
    };
    let tmp = temp_dir("replays");
    let dir = synthetic_run(tmp.path(), &shape);
    let episode = sim_core::episode::EpisodeConfig {
        steps: shape.steps,
        ..Default::default()
    };
    let mut manifest = read_json(&dir.join("manifest.json"));
    manifest["evaluation_without_regression"] = serde_json::json!({ "episode": episode });
    write(&dir.join("manifest.json"), &manifest.to_string());
    // PRECOG keeps its front's genomes in both trials; AFPO trial 0 has an empty genomes.jsonl
    // (its robots' genomes are not there) and trial 1 none at all (a run of an older program).
    for trial in 0..2 {
        let tdir = dir.join("precog").join(format!("trial-{trial:02}"));
        let genomes: Vec<(u64, sim_core::Genome)> = ids(&tdir.join("front.csv"))
            .into_iter()
            .map(|id| {
                let seed = sim_core::Seed::root(id + 100 * trial);
                (
                    id,
                    sim_core::Genome::from_seed(sim_core::Preset::Paper, seed),
                )
            })
            .collect();
        write_front_genomes(&tdir, &genomes);
    }
    fs::remove_file(dir.join("afpo/trial-01/genomes.jsonl")).unwrap();

    let rep = report::build(&dir).unwrap();
    let out = dir.join("report");
    // Every PRECOG knee, and every front robot of the sample trial (trial 0).
    let front0 = ids(&dir.join("precog/trial-00/front.csv"));
    let knee1 = read_json(&dir.join("precog/trial-01/knee.json"))["id"]
        .as_u64()
        .unwrap();
    let mut want: Vec<String> = front0
        .iter()
        .map(|id| format!("replays/precog-trial-00-robot-{id}.html"))
        .collect();
    want.push(format!("replays/precog-trial-01-robot-{knee1}.html"));
    want.sort();
    let mut got = rep.replays.clone();
    got.sort();
    assert_eq!(got, want);
    let every = report::replays::every(shape.steps);
    assert_eq!(every, 1, "120 steps fit in one page's frames");
    for page in &rep.replays {
        let html = fs::read_to_string(out.join(page)).unwrap();
        for remote in ["http://", "https://", "src=", "@import"] {
            assert!(!html.contains(remote), "{page} refers to {remote}");
        }
        let start = html.find("id=\"replay-data\">").unwrap() + 17;
        let end = start + html[start..].find("</script>").unwrap();
        let data: serde_json::Value = serde_json::from_str(&html[start..end]).unwrap();
        assert_eq!(data["frames"]["step"].as_array().unwrap().len(), 120);
        // PRECOG's robots are all fitted: the predicted path is the one of their equations.
        let predicted = &data["predicted"];
        assert_eq!(predicted["x"].as_array().unwrap().len(), 120, "{page}");
    }
    let knee_page = format!("replays/precog-trial-01-robot-{knee1}.html");
    let knee = read_json(&dir.join("precog/trial-01/knee.json"));
    let html = fs::read_to_string(out.join(&knee_page)).unwrap();
    assert!(html.contains(knee["eq_x"].as_str().unwrap()));
    // The page links every replay from the knee table and the replay section.
    let links = check_links(&rep.index);
    for page in &rep.replays {
        assert!(links.iter().any(|l| l == page), "{page} not linked");
    }
    // What it could not do, it says, naming the trial or robot.
    let said = |text: &str| rep.missing.iter().any(|m| m.contains(text));
    assert!(
        said("afpo trial 1: no replays, no front-genomes.jsonl or genomes.jsonl"),
        "{:?}",
        rep.missing
    );
    assert!(
        said("afpo trial 0 robot") && said("its genome is not in the trial's files"),
        "{:?}",
        rep.missing
    );
    // The synthetic run's efficacies are not these genomes': every replay is flagged.
    for id in &front0 {
        assert!(
            said(&format!("precog trial 0 robot {id}: the replay walks")),
            "{id}: {:?}",
            rep.missing
        );
    }
}

/// Makes robots `genomes` of trial directory `tdir` real: their efficacy in `evaluations.csv`,
/// `front.csv` and `knee.json`, and their `trajectories/<id>.csv`, become those of their
/// genome's episode under `episode` on this build's physics.
fn make_true(
    tdir: &Path,
    genomes: &[(u64, sim_core::Genome)],
    episode: &sim_core::episode::EpisodeConfig,
) {
    let mut efficacy = std::collections::BTreeMap::new();
    for (id, g) in genomes {
        let rec = sim_core::pose::record(g, episode, 1).unwrap();
        let mut s = String::from("step,x,y,z\n");
        for p in &rec.poses {
            let [x, y, z] = p.positions[0];
            let _ = writeln!(s, "{},{x},{y},{z}", p.step);
        }
        write(&tdir.join("trajectories").join(format!("{id}.csv")), &s);
        efficacy.insert(*id, rec.trajectory.efficacy());
    }
    for file in ["evaluations.csv", "front.csv"] {
        let text = fs::read_to_string(tdir.join(file)).unwrap();
        let mut out = String::new();
        for (i, line) in text.lines().enumerate() {
            let mut cells: Vec<String> = line.split(',').map(str::to_string).collect();
            if let Some(e) = cells[0].parse().ok().and_then(|id: u64| efficacy.get(&id)) {
                assert!(i > 0);
                cells[4] = e.to_string();
            }
            out.push_str(&cells.join(","));
            out.push('\n');
        }
        write(&tdir.join(file), &out);
    }
    let mut knee = read_json(&tdir.join("knee.json"));
    if let Some(e) = knee["id"].as_u64().and_then(|id| efficacy.get(&id)) {
        knee["efficacy"] = serde_json::json!(e);
        write(&tdir.join("knee.json"), &knee.to_string());
    }
}

/// Every replay page of `dir`'s report, by name, with its bytes.
fn pages(dir: &Path) -> std::collections::BTreeMap<String, String> {
    fs::read_dir(dir.join("report/replays"))
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, fs::read_to_string(&p).unwrap())
        })
        .collect()
}

/// A synthetic run whose PRECOG front robots are real (their genomes' episodes on this build's
/// physics are the run's) and whose AFPO front robots have genomes that are not theirs; the
/// manifest records the episode, the fit settings and no physics. Returns the directory and the
/// PRECOG pages' names.
fn run_with_real_robots(tmp: &Path) -> (PathBuf, BTreeSet<String>) {
    let shape = Shape {
        trials: 2,
        generations: 3,
        population: 4,
        steps: 120,
        ..Shape::default()
    };
    let dir = synthetic_run(tmp, &shape);
    let episode = sim_core::episode::EpisodeConfig {
        steps: shape.steps,
        ..Default::default()
    };
    let mut manifest = read_json(&dir.join("manifest.json"));
    manifest["evaluation_without_regression"] = serde_json::json!({ "episode": episode });
    manifest["evaluation_with_regression"] =
        serde_json::json!({ "episode": episode, "regression": { "budget": "skeleton" } });
    write(&dir.join("manifest.json"), &manifest.to_string());
    let mut precog = BTreeSet::new();
    for method in ["precog", "afpo"] {
        for trial in 0..2u64 {
            let tdir = dir.join(method).join(format!("trial-{trial:02}"));
            let genomes: Vec<(u64, sim_core::Genome)> = ids(&tdir.join("front.csv"))
                .into_iter()
                .map(|id| {
                    let seed = sim_core::Seed::root(id + 100 * trial);
                    let g = sim_core::Genome::from_seed(sim_core::Preset::Paper, seed);
                    (id, g)
                })
                .collect();
            write_front_genomes(&tdir, &genomes);
            if method == "afpo" && trial == 0 {
                // The knee is the front's least efficacious robot, so the highest-efficacy
                // robot is another one, which the report fits itself (Figure 6).
                let front = fs::read_to_string(tdir.join("front.csv")).unwrap();
                let first: Vec<&str> = front.lines().nth(1).unwrap().split(',').collect();
                let mut knee = read_json(&tdir.join("knee.json"));
                knee["id"] = serde_json::json!(first[0].parse::<u64>().unwrap());
                knee["efficacy"] = serde_json::json!(first[4].parse::<f64>().unwrap());
                write(&tdir.join("knee.json"), &knee.to_string());
            }
            if method == "precog" {
                make_true(&tdir, &genomes, &episode);
                // Replayed: the sample trial's (0) whole front, the other trial's knee.
                let knee = read_json(&tdir.join("knee.json"))["id"].as_u64().unwrap();
                for (id, _) in genomes.iter().filter(|(id, _)| trial == 0 || *id == knee) {
                    precog.insert(format!("precog-trial-{trial:02}-robot-{id}.html"));
                }
            }
        }
    }
    (dir, precog)
}

/// Sets the physics the run's manifest records (`None`: no record, as in runs made before it).
fn set_run_physics(dir: &Path, physics: Option<&str>) {
    let mut manifest = read_json(&dir.join("manifest.json"));
    manifest["provenance"] = match physics {
        Some(p) => serde_json::json!({ "build": { "physics": p } }),
        None => serde_json::json!({ "build": {} }),
    };
    write(&dir.join("manifest.json"), &manifest.to_string());
}

/// The physics a replay page records.
fn page_physics(html: &str) -> Option<String> {
    report::replays::page_data(html).unwrap()["physics"]
        .as_str()
        .map(str::to_string)
}

#[test]
fn a_report_on_other_physics_keeps_the_runs_own_replays_and_says_what_it_simulated() {
    let tmp = temp_dir("physics");
    let (dir, precog) = run_with_real_robots(tmp.path());
    let here = sim_core::PHYSICS;
    // The run is made on this build's physics: every page is simulated, and records it.
    set_run_physics(&dir, Some(here));
    let rep = report::build(&dir).unwrap();
    let first = pages(&dir);
    assert!(precog.iter().all(|p| first.contains_key(p)), "{first:?}");
    assert!(
        first
            .values()
            .all(|h| page_physics(h).as_deref() == Some(here))
    );
    let s = read_json(&dir.join("report/summary.json"));
    assert_eq!(s["physics"]["run"], here);
    assert_eq!(s["physics"]["replays_kept"], 0);
    assert_eq!(s["physics"]["replays_other_physics"], 0);
    assert!(!rep.missing.iter().any(|m| m.contains("other physics")));

    // This build's physics changes under the run (pretended: the run and its pages say they
    // were made on an older series). The PRECOG pages are the run's own episodes and are kept
    // byte for byte; AFPO's (whose recorded efficacies are not their genomes') are simulated
    // again, say so, and draw the run's own torso path.
    let old = "rapier3d 0.36.1 + patches 0001-0002";
    set_run_physics(&dir, Some(old));
    for (name, html) in &first {
        let moved = html.replace(
            &format!("\"physics\":\"{here}\""),
            &format!("\"physics\":\"{old}\""),
        );
        assert_ne!(&moved, html, "{name} records its physics");
        write(&dir.join("report/replays").join(name), &moved);
    }
    let before = pages(&dir);
    let rep = report::build(&dir).unwrap();
    let after = pages(&dir);
    check_other_physics(&dir, &rep, &precog, &before, &after, old);

    // A run and pages from before the record (the paper run's case): kept the same way.
    set_run_physics(&dir, None);
    for (name, html) in &after {
        let legacy = html.replace(&format!("\"physics\":\"{old}\","), "");
        write(&dir.join("report/replays").join(name), &legacy);
    }
    let before = pages(&dir);
    report::build(&dir).unwrap();
    let again = pages(&dir);
    for p in &precog {
        assert_eq!(again[p], before[p], "{p} is kept");
        assert_eq!(page_physics(&again[p]), None);
    }
    let s = read_json(&dir.join("report/summary.json"));
    assert_eq!(s["physics"]["run"], serde_json::Value::Null);
    assert_eq!(s["physics"]["replays_kept"], precog.len());
}

/// After a rebuild on other physics than the run's: the PRECOG pages kept, the AFPO pages
/// simulated again with the notice and the run's own path, and the refit of AFPO's best robot
/// left out, in the page, Figure 6's CSV and summary.json.
fn check_other_physics(
    dir: &Path,
    rep: &report::ReportSummary,
    precog: &BTreeSet<String>,
    before: &std::collections::BTreeMap<String, String>,
    after: &std::collections::BTreeMap<String, String>,
    old: &str,
) {
    let afpo: Vec<&String> = after.keys().filter(|n| !precog.contains(*n)).collect();
    assert!(!afpo.is_empty());
    for p in precog {
        assert_eq!(after[p], before[p], "{p} is kept byte for byte");
    }
    for name in &afpo {
        let data = report::replays::page_data(&after[*name]).unwrap();
        assert_eq!(data["physics"], sim_core::PHYSICS, "{name}");
        let title = data["title"].as_str().unwrap();
        assert!(title.contains("not the run's physics"), "{title}");
        let run_path = &data["run_path"];
        assert!(
            run_path["source"]
                .as_str()
                .is_some_and(|s| s.starts_with("afpo/trial-") && s.contains("trajectories/")),
            "{name}: {run_path}"
        );
        assert_eq!(
            run_path["x"].as_array().unwrap().len(),
            data["frames"]["step"].as_array().unwrap().len()
        );
    }
    let s = read_json(&dir.join("report/summary.json"));
    assert_eq!(s["physics"]["run"], old);
    assert_eq!(s["physics"]["report"], sim_core::PHYSICS);
    assert_eq!(s["physics"]["replays_kept"], precog.len());
    assert_eq!(s["physics"]["replays_other_physics"], afpo.len());
    let said = |t: &str| rep.missing.iter().any(|m| m.contains(t));
    assert!(
        said("simulated again on other physics"),
        "{:?}",
        rep.missing
    );
    assert!(said("its highest-efficacy robot"), "{:?}", rep.missing);
    assert!(said("so its episode is not the run's"), "{:?}", rep.missing);
    let left_out = s["physics"]["refits_left_out"].as_array().unwrap();
    assert_eq!(left_out.len(), 1, "{left_out:?}");
    let csv = fs::read_to_string(dir.join("report/sample-robots-afpo.csv")).unwrap();
    assert!(
        csv.contains("not fitted: simulated again, not the run's episode"),
        "{csv}"
    );
    let index = fs::read_to_string(dir.join("report/index.html")).unwrap();
    assert!(index.contains("kept unchanged from the run's previous report"));
    assert!(index.contains("Not the run's physics:"));
}

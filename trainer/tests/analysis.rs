//! The Pareto analysis (paper §3.5): t-SNE and k-means recover clusters of policy-like vectors,
//! deterministically; tiny and malformed inputs; front order and simplices for 2 and 3 objectives;
//! and `pgmorl analyze` on a trained run.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::process::{Command, Output};

use pgmorl_trainer::analysis::{
    self, Analysis, ChosenBy, PolicyOrigin, SplitBy, TsneConfig, choose_k, front_order, kmeans, silhouette, simplices,
    tsne,
};
use pgmorl_trainer::{Rng, TrainerError};

/// `per` points around each of `centres` random centres in `dim` dimensions: centres ~ N(0, 10²)
/// per coordinate, points ~ N(centre, 1).
fn blobs(centres: usize, per: usize, dim: usize, seed: u64) -> (Vec<Vec<f64>>, Vec<usize>) {
    let mut rng = Rng::new(seed);
    let mut points = Vec::new();
    let mut truth = Vec::new();
    for c in 0..centres {
        let centre: Vec<f64> = (0..dim).map(|_| 10.0 * rng.normal()).collect();
        for _ in 0..per {
            points.push(centre.iter().map(|x| x + rng.normal()).collect());
            truth.push(c);
        }
    }
    (points, truth)
}

/// Whether two labellings agree up to a renaming of the labels.
fn same_partition(a: &[usize], b: &[usize]) -> bool {
    let (mut ab, mut ba) = (BTreeMap::new(), BTreeMap::new());
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| *ab.entry(x).or_insert(y) == y && *ba.entry(y).or_insert(x) == x)
}

#[test]
fn tsne_and_kmeans_recover_separated_clusters_deterministically() {
    let (points, truth) = blobs(3, 15, 200, 7);
    let e = tsne(&points, &TsneConfig::default()).unwrap();
    assert!(e.optimised && e.perplexity_clamped && e.perplexity == 44.0 / 3.0, "{e:?}");
    assert!(e.kl_divergence.is_finite() && e.kl_divergence >= 0.0);
    let c = kmeans(&e.points, 3, 0);
    assert!(same_partition(&c.labels, &truth), "{:?}", c.labels);
    assert_eq!(c.centroids.len(), 3);
    // The silhouette picks the three blobs.
    let (k, chosen, tried) = choose_k(&e.points, 8, 0);
    assert_eq!(k, 3, "{tried:?}");
    assert!(same_partition(&chosen.labels, &truth));
    assert_eq!(tried.iter().map(|t| t.0).collect::<Vec<_>>(), (2..=8).collect::<Vec<_>>());
    assert!(tried.iter().all(|(_, s)| (-1.0..=1.0).contains(s)));
    // Bit for bit with the same seed.
    let again = tsne(&points, &TsneConfig::default()).unwrap();
    let bits = |e: &analysis::Embedding| e.points.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&e), bits(&again));
    assert_eq!(e.kl_divergence.to_bits(), again.kl_divergence.to_bits());
    assert_eq!(kmeans(&again.points, 3, 0), c);
    // Another seed: another embedding, the same clusters.
    let other = tsne(&points, &TsneConfig { seed: 5, ..TsneConfig::default() }).unwrap();
    assert_ne!(bits(&e), bits(&other));
    assert!(same_partition(&kmeans(&other.points, 3, 9).labels, &truth));
}

#[test]
fn silhouette_rewards_separation_and_is_zero_for_singletons() {
    let pts = [[0.0, 0.0], [0.0, 1.0], [10.0, 0.0], [10.0, 1.0]];
    let good = silhouette(&pts, &[0, 0, 1, 1]);
    let bad = silhouette(&pts, &[0, 1, 0, 1]);
    assert!(good > 0.85 && bad < 0.0, "{good} {bad}");
    assert_eq!(silhouette(&pts, &[0, 0, 0, 0]), 0.0);
    // Singletons count as 0: the pair's two points score (10 − 1)/10 each, over four points.
    let s = silhouette(&pts, &[0, 0, 1, 2]);
    assert!((s - 0.5 * (10.0f64 - 1.0) / 10.0).abs() < 0.05, "{s}");
    // No structure (every silhouette ≤ 0.25), too few points or k_max < 2: one family.
    let same = vec![[1.0, 2.0]; 6];
    let (k, c, tried) = choose_k(&same, 8, 0);
    assert_eq!((k, c.labels, tried.len()), (1, vec![0; 6], 4));
    assert!(tried.iter().all(|(_, s)| *s == 0.0));
    assert_eq!(choose_k(&pts[..2], 8, 0).0, 1);
    assert_eq!(choose_k(&pts, 1, 0), (1, kmeans(&pts, 1, 0), vec![]));
    // Two clear pairs: k = 2, the only k tried for four points up to n − 1 = 3 besides 3.
    let (k, c, tried) = choose_k(&pts, 8, 0);
    assert_eq!((k, c.labels, tried.iter().map(|t| t.0).collect::<Vec<_>>()), (2, vec![0, 0, 1, 1], vec![2, 3]));
}

#[test]
fn tiny_and_duplicate_inputs_give_finite_results() {
    let finite =
        |e: &analysis::Embedding| e.points.iter().flatten().all(|v| v.is_finite()) && e.kl_divergence.is_finite();
    for n in 1..=5 {
        let points: Vec<Vec<f64>> = (0..n).map(|i| vec![i as f64, 2.0 * i as f64, 1.0]).collect();
        let e = tsne(&points, &TsneConfig::default()).unwrap();
        assert!(finite(&e) && e.points.len() == n, "{n}: {e:?}");
        assert_eq!(e.optimised, n > 3);
        let (k, c, _) = choose_k(&e.points, 8, 0);
        assert!(k >= 1 && k < n.max(2) && c.labels.len() == n);
    }
    // Two and three points on a line at their distances.
    let e = tsne(&[vec![0.0, 0.0], vec![3.0, 4.0]], &TsneConfig::default()).unwrap();
    assert_eq!(e.points, vec![[-2.5, 0.0], [2.5, 0.0]]);
    let e = tsne(&[vec![0.0], vec![10.0], vec![4.0]], &TsneConfig::default()).unwrap();
    let x: Vec<f64> = e.points.iter().map(|p| p[0]).collect();
    assert!((x[1] - x[0] - 10.0).abs() < 1e-12 && (x[2] - x[0] - 4.0).abs() < 1e-12, "{x:?}");
    // Duplicates, all or some.
    for points in [vec![vec![1.0; 7]; 3], vec![vec![1.0; 7]; 6], {
        let mut p = vec![vec![0.0; 7]; 4];
        p.extend(vec![vec![5.0; 7]; 4]);
        p
    }] {
        let e = tsne(&points, &TsneConfig::default()).unwrap();
        assert!(finite(&e), "{e:?}");
        for k in 1..=points.len() {
            let c = kmeans(&e.points, k, 3);
            assert!(c.inertia.is_finite() && c.labels.iter().all(|&l| l < k));
            assert_eq!(c.labels.iter().collect::<BTreeSet<_>>().len(), k, "every cluster has a point");
        }
        assert!(silhouette(&e.points, &kmeans(&e.points, 2, 0).labels).is_finite());
    }
    assert_eq!(kmeans(&[], 3, 0).labels, Vec::<usize>::new());
}

#[test]
fn malformed_input_is_a_typed_error() {
    let analysis_error = |r: Result<analysis::Embedding, TrainerError>| matches!(r, Err(TrainerError::Analysis { .. }));
    let c = TsneConfig::default();
    assert!(analysis_error(tsne(&[], &c)));
    assert!(analysis_error(tsne(&[vec![1.0, 2.0], vec![1.0]], &c)));
    assert!(analysis_error(tsne(&[vec![1.0, f64::NAN], vec![1.0, 2.0]], &c)));
    assert!(analysis_error(tsne(&[vec![1.0, f64::INFINITY], vec![1.0, 2.0]], &c)));
    assert!(analysis_error(tsne(&[vec![1e300], vec![-1e300]], &c)));
    for bad in [
        TsneConfig { perplexity: 0.5, ..c.clone() },
        TsneConfig { perplexity: f64::NAN, ..c.clone() },
        TsneConfig { iterations: 0, ..c.clone() },
        TsneConfig { learning_rate: -1.0, ..c.clone() },
        TsneConfig { early_exaggeration: 0.0, ..c.clone() },
    ] {
        assert!(matches!(tsne(&[vec![0.0]], &bad), Err(TrainerError::Config(_))), "{bad:?}");
    }
}

#[test]
fn front_order_and_segments_for_two_objectives() {
    let objs = vec![vec![3.0, 1.0], vec![1.0, 3.0], vec![2.0, 2.0], vec![2.0, 1.0]];
    let order = front_order(&objs);
    assert_eq!(order, vec![1, 3, 2, 0]);
    let ordered: Vec<Vec<f64>> = order.iter().map(|&i| objs[i].clone()).collect();
    assert_eq!(simplices(&ordered, &[1.0, 1.0]), vec![vec![0, 1], vec![1, 2], vec![2, 3]]);
    assert!(simplices(&ordered[..1], &[1.0, 1.0]).is_empty());
    assert!(simplices(&[], &[1.0, 1.0]).is_empty());
}

/// Twice the signed area of a projected triangle.
fn area(objs: &[Vec<f64>], t: &[u16], scale: &[f64]) -> f64 {
    let p = |i: u16| {
        let o = &objs[usize::from(i)];
        let (a, b, c) = (o[0] / scale[0], o[1] / scale[1], o[2] / scale[2]);
        [(a - b) / 2f64.sqrt(), (a + b - 2.0 * c) / 6f64.sqrt()]
    };
    let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

#[test]
fn three_objective_families_are_triangulated() {
    // Points on the simplex x + y + z = 1 (mutually non-dominated), scaled unevenly.
    let mut rng = Rng::new(3);
    let objs: Vec<Vec<f64>> = (0..30)
        .map(|_| {
            let (a, b) = (rng.uniform(), rng.uniform());
            let (a, b) = if a + b > 1.0 { (1.0 - a, 1.0 - b) } else { (a, b) };
            vec![100.0 * a, 5.0 * b, 1.0 - a - b]
        })
        .collect();
    let order = front_order(&objs);
    let ordered: Vec<Vec<f64>> = order.iter().map(|&i| objs[i].clone()).collect();
    assert!(ordered.windows(2).all(|w| w[0][0] <= w[1][0]));
    let scale = [100.0, 5.0, 1.0];
    let tris = simplices(&ordered, &scale);
    assert!(tris.len() >= 30 - 2, "{}", tris.len());
    let mut covered = BTreeSet::new();
    for t in &tris {
        assert_eq!(t.len(), 3);
        assert!(t[0] < t[1] && t[1] < t[2], "{t:?}");
        assert!(area(&ordered, t, &scale).abs() > 1e-12, "degenerate {t:?}");
        covered.extend(t.iter().copied());
    }
    assert_eq!(covered, (0..30).collect());
    // The same again: deterministic.
    assert_eq!(simplices(&ordered, &scale), tris);
    // Collinear on the front, or two anchors: segments.
    let line: Vec<Vec<f64>> = (0..5).map(|i| vec![f64::from(i), 4.0 - f64::from(i), 1.0]).collect();
    assert_eq!(simplices(&line, &[1.0; 3]), vec![vec![0, 1], vec![1, 2], vec![2, 3], vec![3, 4]]);
    assert_eq!(simplices(&line[..2], &[1.0; 3]), vec![vec![0, 1]]);
    // A triangle; zero or non-finite scales count as 1.
    let three = vec![vec![1.0, 0.0, 0.0], vec![0.0, 1.0, 0.0], vec![0.0, 0.0, 1.0]];
    assert_eq!(simplices(&three, &[0.0, f64::NAN, 1.0]), vec![vec![0, 1, 2]]);
}

#[test]
fn analyse_partitions_the_archive_into_families() {
    let (points, truth) = blobs(3, 10, 50, 11);
    // Each blob a piece of a 2-objective front, blob c covering first objectives c·10 … c·10 + 9.
    let members: Vec<(u64, Vec<f64>)> =
        (0..30).map(|i| (100 + i as u64, vec![f64::from(i as u8), 30.0 - f64::from(i as u8)])).collect();
    let names = vec!["speed".to_owned(), "energy".to_owned()];
    let config = analysis::AnalysisConfig { tsne: TsneConfig::default(), ..Default::default() };
    let a = analysis::analyse("test", &names, &members, &points, &[], &config).unwrap();
    a.check().unwrap();
    assert_eq!(a.kmeans.k, 3);
    assert_eq!(a.kmeans.chosen_by, ChosenBy::Silhouette);
    let families: Vec<usize> = a.policies.iter().map(|p| p.family).collect();
    assert!(same_partition(&families, &truth));
    // Along the front, each family in order, cut into consecutive segments.
    for (f, family) in a.families.iter().enumerate() {
        assert_eq!(family.anchors, (0..10).map(|i| 100 + 10 * f as u64 + i).collect::<Vec<_>>());
        assert_eq!(family.simplices.len(), 9);
    }
    // JSON round trip; the schema's names.
    let json = serde_json::to_string(&a).unwrap();
    assert_eq!(serde_json::from_str::<Analysis>(&json).unwrap(), a);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["format"], "pgmorl-analysis/1");
    assert_eq!(v["kmeans"]["chosen_by"], "silhouette");
    assert_eq!(v["kmeans"]["silhouettes"][0][0], 2);
    assert_eq!(v["families"][0]["simplices"][0], serde_json::json!([0, 1]));
    // A given k.
    let given = analysis::AnalysisConfig { k: Some(2), ..config.clone() };
    let b = analysis::analyse("test", &names, &members, &points, &[], &given).unwrap();
    b.check().unwrap();
    assert_eq!((b.kmeans.k, b.kmeans.chosen_by, b.kmeans.silhouettes.len()), (2, ChosenBy::Given, 1));
    // k beyond the archive, an empty archive, ragged objectives.
    let too_many = analysis::AnalysisConfig { k: Some(31), ..config.clone() };
    assert!(analysis::analyse("test", &names, &members, &points, &[], &too_many).is_err());
    assert!(analysis::analyse("test", &names, &[], &[], &[], &config).is_err());
    let mut ragged = members.clone();
    ragged[3].1.push(1.0);
    assert!(analysis::analyse("test", &names, &ragged, &points, &[], &config).is_err());
    // Lineages of the wrong length.
    assert!(analysis::analyse("test", &names, &members, &points, &[PolicyOrigin::default()], &config).is_err());
}

#[test]
fn no_family_mixes_lineages() {
    // Three well-separated blobs, but blob 0 holds two lineages and lineage 2 reaches into blob 2:
    // clusters are split so that every family has one lineage, and nothing else changes.
    let (points, _) = blobs(3, 10, 50, 11);
    let members: Vec<(u64, Vec<f64>)> =
        (0..30).map(|i| (100 + i as u64, vec![f64::from(i as u8), 30.0 - f64::from(i as u8)])).collect();
    let lineage = |i: usize| {
        Some(if i < 5 {
            0
        } else if !(10..25).contains(&i) {
            2
        } else {
            1
        })
    };
    // Tasks: policies 0–2 and 3–4 of lineage 0 come from two tasks of generation 1.
    let task = |i: usize| Some((1, usize::from((3..5).contains(&i))));
    let origins: Vec<PolicyOrigin> = (0..30).map(|i| PolicyOrigin { lineage: lineage(i), task: task(i) }).collect();
    let names = vec!["speed".to_owned(), "energy".to_owned()];
    let config = analysis::AnalysisConfig::default();
    let a = analysis::analyse("test", &names, &members, &points, &origins, &config).unwrap();
    a.check().unwrap();
    assert_eq!((a.kmeans.k, a.kmeans.split_by, a.kmeans.split_families), (3, SplitBy::Lineage, 2));
    assert_eq!(a.families.len(), 5);
    for p in &a.policies {
        assert_eq!(p.lineage, lineage((p.policy - 100) as usize));
    }
    let keys = |a: &Analysis, f: usize| -> BTreeSet<_> {
        a.policies.iter().filter(|p| p.family == f).map(|p| (p.lineage, p.task)).collect()
    };
    for (f, family) in a.families.iter().enumerate() {
        let ls: BTreeSet<_> = keys(&a, f).into_iter().map(|k| k.0).collect();
        assert_eq!(ls.len(), 1, "family {f} mixes lineages {ls:?}");
        assert_eq!(family.simplices.len(), family.anchors.len() - 1);
    }
    // By task: one more family (lineage 0's two tasks), each family one task.
    let by_task = analysis::AnalysisConfig { split: SplitBy::Task, ..config.clone() };
    let t = analysis::analyse("test", &names, &members, &points, &origins, &by_task).unwrap();
    t.check().unwrap();
    assert_eq!((t.families.len(), t.kmeans.split_families), (6, 3));
    for f in 0..t.families.len() {
        assert_eq!(keys(&t, f).len(), 1, "family {f}: {:?}", keys(&t, f));
    }
    // Unknown origins stay together; SplitBy::None keeps the clusters whole.
    let unknown =
        analysis::analyse("test", &names, &members, &points, &[PolicyOrigin::default(); 30], &config).unwrap();
    assert_eq!((unknown.families.len(), unknown.kmeans.split_families), (3, 0));
    let mixed = analysis::AnalysisConfig { split: SplitBy::None, ..config };
    let m = analysis::analyse("test", &names, &members, &points, &origins, &mixed).unwrap();
    assert_eq!((m.families.len(), m.kmeans.split_families), (3, 0));
}

// --- the command ---------------------------------------------------------------------------

fn pgmorl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pgmorl")).args(args).env_remove("LD_LIBRARY_PATH").output().unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pgmorl-analysis-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn analyze_a_trained_run() {
    let dir = scratch("run");
    let run = dir.join("run");
    let run_s = run.to_str().unwrap();
    let o = pgmorl(&["train", "--env", "point-mass", "--seed", "1", "--out", run_s]);
    assert!(o.status.success(), "{}", text(&o));
    let o = pgmorl(&["analyze", run_s, "--iterations", "300"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("analysis.json"), "{}", text(&o));
    let a: Analysis = serde_json::from_str(&std::fs::read_to_string(run.join("analysis.json")).unwrap()).unwrap();
    a.check().unwrap();
    assert_eq!(a.env, "point-mass");
    assert_eq!(a.tsne.iterations, 300);
    let csv = std::fs::read_to_string(run.join("objectives.csv")).unwrap();
    let ids: Vec<u64> = csv.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    assert_eq!(a.policies.iter().map(|p| p.policy).collect::<Vec<_>>(), ids);
    let mut anchors: Vec<u64> = a.families.iter().flat_map(|f| f.anchors.clone()).collect();
    anchors.sort_unstable();
    let mut sorted = ids.clone();
    sorted.sort_unstable();
    assert_eq!(anchors, sorted, "the families partition the archive");
    assert_eq!(
        a.objective_names,
        csv.lines().next().unwrap().split(',').skip(2).take(a.objective_names.len()).collect::<Vec<_>>()
    );
    // The same command again: the same file.
    let first = std::fs::read(run.join("analysis.json")).unwrap();
    let o = pgmorl(&["analyze", run_s, "--iterations", "300"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(std::fs::read(run.join("analysis.json")).unwrap(), first);
    // The run recorded every archived policy's lineage, and no family mixes two.
    assert!(a.policies.iter().all(|p| p.lineage.is_some()), "{:?}", a.policies);
    for f in 0..a.families.len() {
        let ls: BTreeSet<_> = a.policies.iter().filter(|p| p.family == f).map(|p| p.lineage).collect();
        assert_eq!(ls.len(), 1, "family {f}: lineages {ls:?}");
    }
    // A given k: one cluster, one family per lineage; with --split none one family.
    let lineages: BTreeSet<_> = a.policies.iter().map(|p| p.lineage).collect();
    let o = pgmorl(&["analyze", run_s, "--k", "1", "--iterations", "300"]);
    assert!(o.status.success(), "{}", text(&o));
    let a: Analysis = serde_json::from_str(&std::fs::read_to_string(run.join("analysis.json")).unwrap()).unwrap();
    assert_eq!((a.kmeans.k, a.kmeans.chosen_by, a.families.len()), (1, ChosenBy::Given, lineages.len()));
    assert_eq!(a.kmeans.split_families, lineages.len() - 1);
    let o = pgmorl(&["analyze", run_s, "--k", "1", "--iterations", "300", "--split", "none"]);
    assert!(o.status.success(), "{}", text(&o));
    let a: Analysis = serde_json::from_str(&std::fs::read_to_string(run.join("analysis.json")).unwrap()).unwrap();
    assert_eq!((a.kmeans.k, a.families.len(), a.kmeans.split_families), (1, 1, 0));
    // By task: every family holds the checkpoints of one task, all recorded.
    let o = pgmorl(&["analyze", run_s, "--iterations", "300", "--split", "task"]);
    assert!(o.status.success(), "{}", text(&o));
    let a: Analysis = serde_json::from_str(&std::fs::read_to_string(run.join("analysis.json")).unwrap()).unwrap();
    assert!(a.policies.iter().all(|p| p.task.is_some()));
    for f in 0..a.families.len() {
        let ts: BTreeSet<_> = a.policies.iter().filter(|p| p.family == f).map(|p| p.task).collect();
        assert_eq!(ts.len(), 1, "family {f}: tasks {ts:?}");
    }

    // Bad arguments: one line, exit status 2.
    let too_many = (ids.len() + 1).to_string();
    let not_a_run = dir.to_str().unwrap();
    let missing = dir.join("missing");
    for args in [
        vec!["analyze", not_a_run],
        vec!["analyze", missing.to_str().unwrap()],
        vec!["analyze", run_s, "--k", &too_many],
        vec!["analyze", run_s, "--k", "0"],
        vec!["analyze", run_s, "--perplexity", "-3"],
        vec!["analyze", run_s, "--perplexity", "nan"],
        vec!["analyze", run_s, "--iterations", "0"],
        vec!["analyze", run_s, "--iterations", "many"],
        vec!["analyze", run_s, "--k-max", "0"],
        vec!["analyze", run_s, "--split", "family"],
    ] {
        let o = pgmorl(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    }
    // An empty archive.
    let csv_path = run.join("objectives.csv");
    std::fs::write(&csv_path, csv.lines().next().unwrap().to_owned() + "\n").unwrap();
    let o = pgmorl(&["analyze", run_s]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("empty"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn analyze_a_three_objective_run() {
    let dir = scratch("run3");
    let run_s = dir.to_str().unwrap();
    let o = pgmorl(&["train", "--env", "point-mass-3obj", "--seed", "1", "--out", run_s]);
    assert!(o.status.success(), "{}", text(&o));
    let o = pgmorl(&["analyze", run_s, "--k", "2", "--seed", "3", "--split", "none"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("triangles"), "{}", text(&o));
    let a: Analysis = serde_json::from_str(&std::fs::read_to_string(dir.join("analysis.json")).unwrap()).unwrap();
    a.check().unwrap();
    assert_eq!((a.objective_names.len(), a.families.len(), a.tsne.seed), (3, 2, 3));
    for f in &a.families {
        let covered: BTreeSet<u16> = f.simplices.iter().flatten().copied().collect();
        if f.simplices.first().is_some_and(|s| s.len() == 3) {
            assert_eq!(covered.len(), f.anchors.len(), "the triangles cover the family");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

//! The promises of the preference rule (FORMAT.md §9.2), as properties over random files: the chosen
//! point is never dominated by another point of the file, it is the best compromise (Tchebycheff) for
//! the preference across gaps between families, the ray through an anchor that nothing dominates
//! returns that anchor exactly, and no selection is ever NaN. Plus the defect that prompted the rule:
//! the trained Hopper file whose dominated family won most preferences.

use pgmorl_format::synthetic::SplitMix64;
use pgmorl_format::*;
use pgmorl_runtime::{Error, Runtime, Selection};
use proptest::prelude::*;

fn tiny() -> Architecture {
    Architecture::tanh_mlp(2, &[4], 1).unwrap()
}

fn anchor(objectives: Vec<f32>) -> AnchorData {
    let arch = tiny();
    let m = objectives.len();
    AnchorData {
        objectives,
        weight: vec![1.0 / m as f32; m],
        obs_mean: vec![0.0; 2],
        obs_inv_std: vec![1.0; 2],
        params: vec![0.1; arch.param_count()],
    }
}

fn file_bytes(m: usize, reference: Vec<f32>, scale: Vec<f32>, families: &[FamilyData]) -> AlignedBytes {
    let names = ["a", "b", "c", "d", "e", "f", "g", "h"];
    let mut spec = FileSpec::new("test", &names[..m], tiny());
    spec.reference_point = Some(reference);
    spec.objective_scale = Some(scale);
    AlignedBytes::new(&encode(&spec, families).unwrap())
}

/// A random file: 1–3 families of 1–5 anchors with objectives in [0, 10] (dominated anchors and
/// families, anchors at the reference point and duplicate directions included), simplices chained
/// (m = 2) or random triangles and segments (m = 3), or none (lone anchors).
fn random_file(m: usize, seed: u64) -> AlignedBytes {
    let mut rng = SplitMix64::new(seed);
    let mut pick = |n: u64| (rng.next_u64() % n) as usize;
    let mut families = Vec::new();
    for _ in 0..1 + pick(3) {
        let n = 1 + pick(5);
        let mut fam = FamilyData::default();
        for _ in 0..n {
            let objectives: Vec<f32> = (0..m)
                .map(|_| match pick(8) {
                    0 => 0.0,                       // on the reference point's plane
                    1 => 5.0,                       // shared values: ties and weak domination
                    _ => pick(1001) as f32 / 100.0, // a grid of 0.01
                })
                .collect();
            fam.anchors.push(anchor(objectives));
        }
        if n > 1 && pick(5) > 0 {
            if m == 2 {
                fam.simplices = (1..n as u16).map(|k| vec![k - 1, k]).collect();
            } else {
                for _ in 0..1 + pick(3) {
                    let mut v: Vec<u16> = Vec::new();
                    for _ in 0..(if n >= 3 && pick(3) > 0 { 3 } else { 2 }) {
                        let k = pick(n as u64) as u16;
                        if !v.contains(&k) {
                            v.push(k);
                        }
                    }
                    if v.len() >= 2 {
                        fam.simplices.push(v);
                    }
                }
            }
        }
        families.push(fam);
    }
    let scale = (0..m).map(|_| [0.5f32, 1.0, 7.0][pick(3)]).collect();
    file_bytes(m, vec![0.0; m], scale, &families)
}

/// Points of the front in scaled space (f64): every vertex and a barycentric grid of step 1/16 on
/// every simplex; lone anchors as they are.
fn front(file: &FamilyFile<'_>) -> Vec<Vec<f64>> {
    let m = file.num_objectives();
    let z = |a: usize| -> Vec<f64> {
        let f = file.anchor(a).unwrap().objectives;
        (0..m).map(|j| ((f[j] - file.reference_point()[j]) / file.objective_scale()[j]) as f64).collect()
    };
    let mut out = Vec::new();
    for fam in file.families() {
        // Every anchor is a point of the front: those of simplices as vertices, the others alone.
        for k in 0..fam.num_anchors() {
            out.push(z(fam.first_anchor() + k));
        }
        for s in 0..fam.num_simplices() {
            let v: Vec<Vec<f64>> =
                fam.simplex(s).unwrap().vertices().iter().map(|&k| z(fam.first_anchor() + k as usize)).collect();
            const R: usize = 16;
            let mut push = |l: &[f64]| {
                out.push((0..m).map(|j| l.iter().zip(&v).map(|(l, p)| l * p[j]).sum()).collect());
            };
            if v.len() == 2 {
                for i in 0..=R {
                    let t = i as f64 / R as f64;
                    push(&[1.0 - t, t]);
                }
            } else {
                for i in 0..=R {
                    for j in 0..=R - i {
                        let (a, b) = (i as f64 / R as f64, j as f64 / R as f64);
                        push(&[1.0 - a - b, a, b]);
                    }
                }
            }
        }
    }
    out
}

fn scaled(file: &FamilyFile<'_>, f: &[f32]) -> Vec<f64> {
    (0..f.len()).map(|j| ((f[j] - file.reference_point()[j]) / file.objective_scale()[j]) as f64).collect()
}

/// The Tchebycheff value min_{j: u_j > 0} z_j / u_j for preference `w`.
fn tchebycheff(w: &[f32], z: &[f64]) -> f64 {
    let norm = w.iter().map(|&v| (v as f64).powi(2)).sum::<f64>().sqrt();
    z.iter().zip(w).filter(|(_, w)| **w > 0.0).map(|(z, &w)| z / (w as f64 / norm)).fold(f64::INFINITY, f64::min)
}

fn dominates_by(q: &[f64], p: &[f64], margin: f64) -> bool {
    q.iter().zip(p).all(|(q, p)| *q >= p - 1e-9) && q.iter().zip(p).any(|(q, p)| *q > p + margin)
}

fn finite(sel: &Selection) -> bool {
    sel.coords.iter().chain(&sel.objectives).all(|v| v.is_finite()) && sel.distance.is_finite()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Never dominated, and the best compromise: no point of the front dominates the chosen one
    /// (by more than 1e-4 of the front's extent), and none has a larger Tchebycheff value.
    #[test]
    fn the_chosen_point_is_never_dominated_and_is_the_best_compromise(
        seed in any::<u64>(), m in 2usize..=3, w in proptest::collection::vec(0u8..=10, 3),
    ) {
        let bytes = random_file(m, seed);
        let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
        let w: Vec<f32> = w[..m].iter().map(|&v| v as f32 / 10.0).collect();
        prop_assume!(w.iter().any(|&v| v > 0.0));
        let mut rt = Runtime::<8>::streamed(file).unwrap();
        let sel = rt.set_preference(&w).unwrap().clone();
        prop_assert!(finite(&sel), "{sel:?}");
        prop_assert!(sel.coords.iter().all(|&c| (0.0..=1.0).contains(&c)));
        prop_assert!((sel.coords.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        let p = scaled(&file, &sel.objectives);
        let points = front(&file);
        let extent = points.iter().flatten().fold(1.0f64, |a, &v| a.max(v));
        for q in &points {
            prop_assert!(!dominates_by(q, &p, 1e-4 * extent), "w {w:?}: {q:?} dominates the chosen {p:?} ({sel:?})");
        }
        let best = points.iter().map(|q| tchebycheff(&w, q)).fold(f64::NEG_INFINITY, f64::max);
        let got = tchebycheff(&w, &p);
        prop_assert!(got >= best - 1e-4 * best.max(1.0), "w {w:?}: value {got} below {best} of a point of the front");
    }

    /// On a front where nothing dominates any anchor (anchors on the unit sphere, families on the
    /// same sphere, chords inside it), the ray through an anchor returns that anchor with λ = 1.
    #[test]
    fn the_ray_through_an_anchor_nothing_dominates_returns_it(seed in any::<u64>(), m in 2usize..=3) {
        let mut rng = SplitMix64::new(seed);
        let mut families = Vec::new();
        let mut directions: Vec<Vec<f32>> = Vec::new();
        for f in 0..1 + (rng.next_u64() % 3) as usize {
            let n = 1 + (rng.next_u64() % 4) as usize;
            let mut fam = FamilyData::default();
            for k in 0..n {
                // Jittered angles on a grid, so anchors are at least ~0.02 rad apart.
                let cell = (f * 4 + k) as f32;
                let a = (0.05 + cell / 12.0 * 1.45 + rng.uniform(0.0, 0.08)).min(1.55);
                let b = rng.uniform(0.05, 1.5);
                let dir = if m == 2 { vec![a.cos(), a.sin()] } else { vec![b.sin() * a.cos(), b.sin() * a.sin(), b.cos()] };
                if directions.iter().any(|d| d.iter().zip(&dir).map(|(x, y)| (x - y).powi(2)).sum::<f32>() < 1e-4) {
                    continue;
                }
                directions.push(dir.clone());
                fam.anchors.push(anchor(dir));
            }
            let n = fam.anchors.len() as u16;
            if n == 0 {
                continue;
            }
            fam.simplices = if m == 2 || n < 3 {
                (1..n).map(|k| vec![k - 1, k]).collect()
            } else {
                (2..n).map(|k| vec![k - 2, k - 1, k]).collect()
            };
            families.push(fam);
        }
        let bytes = file_bytes(m, vec![0.0; m], vec![1.0; m], &families);
        let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
        let mut rt = Runtime::<8>::streamed(file).unwrap();
        for a in 0..file.num_anchors() {
            let objectives = file.anchor(a).unwrap().objectives;
            let sel = rt.set_preference(objectives).unwrap();
            let at = sel.anchors.iter().zip(&sel.coords).find(|(_, c)| **c == 1.0).map(|(&k, _)| k as usize);
            prop_assert_eq!(at, Some(a), "the ray through anchor {} returned {:?}", a, sel);
            prop_assert_eq!(sel.objectives.as_slice(), objectives);
        }
    }

    /// Scaled objectives that overflow f32 are never compared: a selection is finite, or the typed
    /// error says that no point of the front has finite scaled objectives.
    #[test]
    fn no_selection_is_ever_nan(seed in any::<u64>(), w in proptest::collection::vec(0u8..=10, 2)) {
        let mut rng = SplitMix64::new(seed);
        let mut values = || [f32::MAX, 3e38, -3e38, 1e30, 1.0, 0.0][(rng.next_u64() % 6) as usize];
        let fam = FamilyData {
            anchors: (0..3).map(|_| anchor(vec![values().max(-3e38), values().max(-3e38)])).collect(),
            simplices: vec![vec![0, 1], vec![1, 2]],
        };
        let scale = vec![[1e-30f32, 1.0, 3e38][(seed % 3) as usize], 1.0];
        let bytes = file_bytes(2, vec![-3e38, -3e38], scale, &[fam]);
        let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
        let w: Vec<f32> = w.iter().map(|&v| v as f32 / 10.0).collect();
        prop_assume!(w.iter().any(|&v| v > 0.0));
        match Runtime::<8>::streamed(file) {
            Err(e) => prop_assert_eq!(e, Error::NoFinitePoint),
            Ok(mut rt) => {
                match rt.set_preference(&w) {
                    Ok(sel) => prop_assert!(finite(sel), "{sel:?}"),
                    Err(e) => prop_assert_eq!(e, Error::NoFinitePoint),
                }
                match rt.set_target(&[1.0, 2.0]) {
                    Ok(sel) => prop_assert!(finite(sel), "{sel:?}"),
                    Err(e) => prop_assert!(matches!(e, Error::NoFinitePoint | Error::BadPreference { .. }), "{e:?}"),
                }
            }
        }
    }
}

/// The trained Hopper file that the rule was changed for (`firmware-example/families/hopper.pgmf` as
/// it was): family 1 is dominated by family 0, its anchor 0 is the reference point, and its segment
/// is collinear with the ray through its anchor 1. The old rule gave family 1 for 17 of 22
/// preferences; no preference may pick it now.
#[test]
fn a_dominated_family_is_never_chosen() {
    let families = [
        FamilyData {
            anchors: vec![anchor(vec![1720.5262, 1650.2416]), anchor(vec![2098.6252, 1847.3949])],
            simplices: vec![vec![0, 1]],
        },
        FamilyData {
            anchors: vec![anchor(vec![1256.0105, 1374.1055]), anchor(vec![1498.6824, 1521.992])],
            simplices: vec![vec![0, 1]],
        },
    ];
    let bytes = file_bytes(2, vec![1256.0105, 1374.1055], vec![842.61475, 473.28943], &families);
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    let mut rt = Runtime::<8>::streamed(file).unwrap();
    for i in 0..=21 {
        let w = [i as f32 / 21.0, 1.0 - i as f32 / 21.0];
        let sel = rt.set_preference(&w).unwrap();
        assert_eq!(sel.family, 0, "{w:?}: {sel:?}");
    }
    // Family 0's anchor 1 dominates its anchor 0: every preference gets anchor 1 exactly.
    for w in [[0.6, 0.4], [0.8, 0.2], [0.2, 0.8], [0.4, 0.6], [1.0, 0.0], [0.0, 1.0]] {
        let sel = rt.set_preference(&w).unwrap();
        assert_eq!((sel.anchors.as_slice(), sel.coords.as_slice()), (&[0u16, 1][..], &[0.0f32, 1.0][..]), "{w:?}");
    }
    // Family 1 alone: the ray through its anchor 1, collinear with its segment, returns anchor 1.
    let bytes = file_bytes(2, vec![1256.0105, 1374.1055], vec![842.61475, 473.28943], &families[1..]);
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    let mut rt = Runtime::<8>::streamed(file).unwrap();
    let z = scaled(&file, file.anchor(1).unwrap().objectives);
    let sel = rt.set_preference(&[z[0] as f32, z[1] as f32]).unwrap();
    assert_eq!((sel.anchors.as_slice(), sel.coords.as_slice()), (&[0u16, 1][..], &[0.0f32, 1.0][..]), "{sel:?}");
}

/// Across a gap between two families the better compromise wins, not the nearer segment: a ray
/// between a family that lies far out along one axis and one near the knee.
#[test]
fn across_a_gap_the_better_compromise_wins() {
    let families = [
        // Far along objective 0, little of objective 1.
        FamilyData { anchors: vec![anchor(vec![10.0, 1.0]), anchor(vec![9.0, 2.0])], simplices: vec![vec![0, 1]] },
        // A knee: both objectives good.
        FamilyData { anchors: vec![anchor(vec![6.0, 6.0]), anchor(vec![5.0, 7.0])], simplices: vec![vec![0, 1]] },
    ];
    let bytes = file_bytes(2, vec![0.0, 0.0], vec![1.0, 1.0], &families);
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    let mut rt = Runtime::<8>::streamed(file).unwrap();
    // The ray at (2, 1) passes between the families (the point (8, 4) is not on the front); the
    // knee's (6, 6) has min(z_j/ω_j) = 6 against 4.5 for family 0's best, (9, 2).
    let sel = rt.set_preference(&[2.0, 1.0]).unwrap();
    assert_eq!(sel.family, 1, "{sel:?}");
    assert_eq!(sel.objectives.as_slice(), &[6.0, 6.0]);
    assert!(sel.distance > 0.1, "the ray does not meet the front: {sel:?}");
    // Far enough toward objective 0, family 0 is the better compromise.
    assert_eq!(rt.set_preference(&[1.0, 0.1]).unwrap().family, 0);
}

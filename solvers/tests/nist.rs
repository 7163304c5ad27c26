//! Levenberg–Marquardt against the NIST StRD nonlinear regression problems Misra1a, Thurber,
//! MGH09 and BoxBOD (data, starts and certified values from `reference/nist-strd.md`), with
//! the models built as graphs so the Jacobian comes from the graph.

use anguilla_graph::{Array, Graph, GraphError, VarId};
use anguilla_ops::{add, div, exp, mul, neg, powi, shift, sub};
use anguilla_solvers::{GraphResiduals, LmOptions, LmReport, Status, levenberg_marquardt, multi_start};

struct Nist {
    name: &'static str,
    x: Vec<f64>,
    y: Vec<f64>,
    start1: Vec<f64>,
    start2: Vec<f64>,
    certified: Vec<f64>,
    std_dev: Vec<f64>,
    rss: f64,
    build: fn(&mut Graph, VarId, &[VarId]) -> Result<VarId, GraphError>,
}

fn exponential(g: &mut Graph, x: VarId, b: &[VarId]) -> Result<VarId, GraphError> {
    // b1 (1 − exp(−b2 x))
    let bx = mul(g, b[1], x)?;
    let nbx = neg(g, bx)?;
    let e = exp(g, nbx)?;
    let one_minus = neg(g, e)?;
    let one_minus = shift(g, one_minus, 1.0)?;
    mul(g, b[0], one_minus)
}

fn thurber(g: &mut Graph, x: VarId, b: &[VarId]) -> Result<VarId, GraphError> {
    let x2 = powi(g, x, 2)?;
    let x3 = powi(g, x, 3)?;
    let t1 = mul(g, b[1], x)?;
    let t2 = mul(g, b[2], x2)?;
    let t3 = mul(g, b[3], x3)?;
    let num = add(g, t1, t2)?;
    let num = add(g, num, t3)?;
    let num = add(g, num, b[0])?;
    let s1 = mul(g, b[4], x)?;
    let s2 = mul(g, b[5], x2)?;
    let s3 = mul(g, b[6], x3)?;
    let den = add(g, s1, s2)?;
    let den = add(g, den, s3)?;
    let den = shift(g, den, 1.0)?;
    div(g, num, den)
}

fn mgh09(g: &mut Graph, x: VarId, b: &[VarId]) -> Result<VarId, GraphError> {
    // b1 (x² + x b2) / (x² + x b3 + b4)
    let x2 = powi(g, x, 2)?;
    let xb2 = mul(g, x, b[1])?;
    let num = add(g, x2, xb2)?;
    let num = mul(g, b[0], num)?;
    let xb3 = mul(g, x, b[2])?;
    let den = add(g, x2, xb3)?;
    let den = add(g, den, b[3])?;
    div(g, num, den)
}

fn problems() -> Vec<Nist> {
    vec![
        Nist {
            name: "Misra1a",
            x: vec![77.6, 114.9, 141.1, 190.8, 239.9, 289.0, 332.8, 378.4, 434.8, 477.3, 536.8, 593.1, 689.1, 760.0],
            y: vec![10.07, 14.73, 17.94, 23.93, 29.61, 35.18, 40.02, 44.82, 50.76, 55.05, 61.01, 66.40, 75.47, 81.78],
            start1: vec![500.0, 1e-4],
            start2: vec![250.0, 5e-4],
            certified: vec![2.3894212918E+02, 5.5015643181E-04],
            std_dev: vec![2.7070075241E+00, 7.2668688436E-06],
            rss: 1.2455138894E-01,
            build: exponential,
        },
        Nist {
            name: "Thurber",
            x: vec![
                -3.067, -2.981, -2.921, -2.912, -2.840, -2.797, -2.702, -2.699, -2.633, -2.481, -2.363, -2.322, -1.501,
                -1.460, -1.274, -1.212, -1.100, -1.046, -0.915, -0.714, -0.566, -0.545, -0.400, -0.309, -0.109, -0.103,
                0.010, 0.119, 0.377, 0.790, 0.963, 1.006, 1.115, 1.572, 1.841, 2.047, 2.200,
            ],
            y: vec![
                80.574, 84.248, 87.264, 87.195, 89.076, 89.608, 89.868, 90.101, 92.405, 95.854, 100.696, 101.060,
                401.672, 390.724, 567.534, 635.316, 733.054, 759.087, 894.206, 990.785, 1090.109, 1080.914, 1122.643,
                1178.351, 1260.531, 1273.514, 1288.339, 1327.543, 1353.863, 1414.509, 1425.208, 1421.384, 1442.962,
                1464.350, 1468.705, 1447.894, 1457.628,
            ],
            start1: vec![1000.0, 1000.0, 400.0, 40.0, 0.7, 0.3, 0.03],
            start2: vec![1300.0, 1500.0, 500.0, 75.0, 1.0, 0.4, 0.05],
            certified: vec![
                1.2881396800E+03,
                1.4910792535E+03,
                5.8323836877E+02,
                7.5416644291E+01,
                9.6629502864E-01,
                3.9797285797E-01,
                4.9727297349E-02,
            ],
            std_dev: vec![
                4.6647963344E+00,
                3.9571156086E+01,
                2.8698696102E+01,
                5.5675370270E+00,
                3.1333340687E-02,
                1.4984928198E-02,
                6.5842344623E-03,
            ],
            rss: 5.6427082397E+03,
            build: thurber,
        },
        Nist {
            name: "MGH09",
            x: vec![4.0, 2.0, 1.0, 0.5, 0.25, 0.167, 0.125, 0.1, 0.0833, 0.0714, 0.0625],
            y: vec![0.1957, 0.1947, 0.1735, 0.1600, 0.0844, 0.0627, 0.0456, 0.0342, 0.0323, 0.0235, 0.0246],
            start1: vec![25.0, 39.0, 41.5, 39.0],
            start2: vec![0.25, 0.39, 0.415, 0.39],
            certified: vec![1.9280693458E-01, 1.9128232873E-01, 1.2305650693E-01, 1.3606233068E-01],
            std_dev: vec![1.1435312227E-02, 1.9633220911E-01, 8.0842031232E-02, 9.0025542308E-02],
            rss: 3.0750560385E-04,
            build: mgh09,
        },
        Nist {
            name: "BoxBOD",
            x: vec![1.0, 2.0, 3.0, 5.0, 7.0, 10.0],
            y: vec![109.0, 149.0, 149.0, 191.0, 213.0, 224.0],
            start1: vec![1.0, 1.0],
            start2: vec![100.0, 0.75],
            certified: vec![2.1380940889E+02, 5.4723748542E-01],
            std_dev: vec![1.2354515176E+01, 1.0455993237E-01],
            rss: 1.1680088766E+03,
            build: exponential,
        },
    ]
}

fn residuals(p: &Nist) -> GraphResiduals {
    let mut g = Graph::new();
    let x = g.constant(Array::vector(p.x.clone()));
    let y = g.constant(Array::vector(p.y.clone()));
    let b: Vec<VarId> =
        (0..p.certified.len()).map(|i| g.input_with(&format!("b{}", i + 1), Array::scalar(0.0))).collect();
    let model = (p.build)(&mut g, x, &b).unwrap();
    let r = sub(&mut g, model, y).unwrap();
    GraphResiduals::new(&g, r, &b).unwrap()
}

fn fit(p: &Nist, start: &[f64]) -> LmReport {
    let n = start.len();
    let mut model = residuals(p);
    let inf = vec![f64::INFINITY; n];
    let ninf = vec![f64::NEG_INFINITY; n];
    levenberg_marquardt(&mut model, start, &ninf, &inf, &LmOptions::default(), &mut ()).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Parameters and RSS to 6 significant digits, standard deviations to 3.
fn check_certified(p: &Nist, r: &LmReport, which: &str) {
    assert_eq!(r.status, Status::Converged, "{} from {which}: {:?} {}", p.name, r.stop, r.message);
    for (j, (&b, &c)) in r.x.iter().zip(&p.certified).enumerate() {
        assert!(rel(b, c) < 5e-7, "{} from {which}: b{} = {b:e}, certified {c:e}", p.name, j + 1);
    }
    assert!(rel(r.rss, p.rss) < 5e-7, "{} from {which}: RSS {:e}, certified {:e}", p.name, r.rss, p.rss);
    let se = r.statistics.as_ref().and_then(|s| s.std_errors.clone()).expect("standard errors");
    for (j, (&s, &c)) in se.iter().zip(&p.std_dev).enumerate() {
        assert!(rel(s, c) < 5e-4, "{} from {which}: sd(b{}) = {s:e}, certified {c:e}", p.name, j + 1);
    }
}

#[test]
fn nist_from_start_2() {
    for p in problems() {
        let r = fit(&p, &p.start2);
        eprintln!(
            "{} start 2: {} iterations, {} residual and {} Jacobian evaluations",
            p.name, r.iterations, r.n_fev, r.n_jev
        );
        check_certified(&p, &r, "start 2");
    }
}

#[test]
fn nist_from_start_1() {
    // Start 1 is the far start. MGH09 from there (25, 39, 41.5, 39) is the case NIST warns
    // about (a local minimum at infinity); the scaled LM reaches the certified fit anyway.
    // BoxBOD from Start 1 does not: see `boxbod_start_1_ends_on_the_plateau`.
    for p in problems().into_iter().filter(|p| p.name != "BoxBOD") {
        let r = fit(&p, &p.start1);
        eprintln!(
            "{} start 1: {} iterations, {} residual and {} Jacobian evaluations",
            p.name, r.iterations, r.n_fev, r.n_jev
        );
        check_certified(&p, &r, "start 1");
    }
}

#[test]
fn boxbod_start_1_ends_on_the_plateau_and_multistart_recovers() {
    // From (b1, b2) = (1, 1) the first Gauss–Newton step, a good one (RSS 1.9e5 → 5.3e4),
    // takes b2 to about 115, where exp(−b2·x) ≈ 1e−50 at every data point (x ≥ 1): the model
    // is then the constant b1 and ∂r/∂b2 vanishes. LM converges on that plateau to
    // b1 = mean(y) = 172.5 with RSS = Σ(y − ȳ)² = 9771.5, a stationary point at b2 → ∞. The
    // statistics show it: the b2 column of the Jacobian is ~0 and its standard error huge.
    let p = problems().into_iter().find(|p| p.name == "BoxBOD").unwrap();
    let r = fit(&p, &p.start1);
    assert_eq!(r.status, Status::Converged);
    assert!((r.x[0] - 172.5).abs() < 1e-6 && (r.rss - 9771.5).abs() < 1e-6, "{:?} {}", r.x, r.rss);
    let st = r.statistics.as_ref().unwrap();
    assert!(st.column_norms[1] < 1e-30 * st.column_norms[0], "{:?}", st.column_norms);
    assert!(st.std_errors.as_ref().is_none_or(|se| se[1] > 1e20), "{:?}", st.std_errors);
    // Starts spread over a box around Start 1 find the certified minimum.
    let mut model = residuals(&p);
    let starts = anguilla_solvers::spread_starts(&p.start1, &[0.0; 2], &[1.0, 0.1], &[300.0, 2.0], 8);
    let (runs, best) =
        multi_start(&mut model, &starts, &[f64::NEG_INFINITY; 2], &[f64::INFINITY; 2], &LmOptions::default()).unwrap();
    check_certified(&p, &runs[best.unwrap()].report, "multi-start around start 1");
}

#[test]
fn mgh09_multistart_recovers_the_certified_fit() {
    let p = problems().into_iter().find(|p| p.name == "MGH09").unwrap();
    let mut model = residuals(&p);
    let n = 4;
    let starts = anguilla_solvers::spread_starts(&p.start1, &[1.0; 4], &[0.0; 4], &p.start1, 8);
    let (runs, best) =
        multi_start(&mut model, &starts, &vec![f64::NEG_INFINITY; n], &vec![f64::INFINITY; n], &LmOptions::default())
            .unwrap();
    let best = &runs[best.expect("some run converged")].report;
    check_certified(&p, best, "multi-start");
}

#[test]
fn identifiability_of_misra1a_is_fine_and_of_a_redundant_model_is_not() {
    let p = problems().into_iter().next().unwrap();
    let r = fit(&p, &p.start2);
    let id = &r.statistics.as_ref().unwrap().identifiability;
    assert_eq!(id.singular_values.len(), 2);
    assert!(id.poorly_determined.is_empty(), "{id:?}");
    // y = b1·b2·(1 − exp(−b3 x)): only the product b1·b2 is determined.
    let mut g = Graph::new();
    let x = g.constant(Array::vector(p.x.clone()));
    let y = g.constant(Array::vector(p.y.clone()));
    let b: Vec<VarId> = (0..3).map(|i| g.input_with(&format!("b{i}"), Array::scalar(0.0))).collect();
    let prod = mul(&mut g, b[0], b[1]).unwrap();
    let model = exponential(&mut g, x, &[prod, b[2]]).unwrap();
    let res = sub(&mut g, model, y).unwrap();
    let mut m = GraphResiduals::new(&g, res, &b).unwrap();
    let inf = vec![f64::INFINITY; 3];
    let r =
        levenberg_marquardt(&mut m, &[20.0, 12.0, 5e-4], &[f64::NEG_INFINITY; 3], &inf, &LmOptions::default(), &mut ())
            .unwrap();
    let st = r.statistics.unwrap();
    assert!(st.covariance.is_none(), "a rank-deficient fit reports no covariance");
    assert_eq!(st.identifiability.poorly_determined, vec![2]);
    let d = &st.identifiability.directions[2];
    // In normalized parameters the undetermined direction is b0 against b1, equal weights.
    assert!(d[2].abs() < 1e-6 && (d[0].abs() - d[1].abs()).abs() < 1e-6, "{d:?}");
}

#[test]
fn bounds_hold_and_active_parameters_are_fixed_in_the_statistics() {
    let p = problems().into_iter().find(|p| p.name == "BoxBOD").unwrap();
    let mut model = residuals(&p);
    // Cap b1 below its certified value: the fit ends on the bound.
    let r =
        levenberg_marquardt(&mut model, &[100.0, 0.75], &[0.0, 0.0], &[200.0, 10.0], &LmOptions::default(), &mut ())
            .unwrap();
    assert_eq!(r.status, Status::Converged, "{:?} {}", r.stop, r.message);
    assert_eq!(r.x[0], 200.0);
    let st = r.statistics.unwrap();
    assert_eq!(st.at_bound, vec![true, false]);
    let se = st.std_errors.unwrap();
    assert_eq!(se[0], 0.0);
    assert!(se[1] > 0.0);
}

//! End-to-end tests of `anguilla expr`: values, gradients and Hessians derived by hand for every
//! precedence and associativity rule of CLI.md and every function, and the failure cases (exit
//! 1, exactly one line on stderr with the column, never a panic).

use serde_json::Value;
use std::f64::consts::{FRAC_PI_4, LN_2, PI};
use std::process::{Command, Output};

fn anguilla(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_anguilla")).args(args).output().expect("the binary runs")
}

fn expr_args<'a>(expr: &'a str, at: &'a str, hessian: bool) -> Vec<&'a str> {
    let mut args = vec!["expr", expr];
    if !at.is_empty() {
        args.extend(["--at", at]);
    }
    if hessian {
        args.push("--hessian");
    }
    args
}

/// Runs `anguilla expr EXPR [--at AT] --hessian`, expecting success, and returns the JSON.
fn eval(expr: &str, at: &str) -> Value {
    let out = anguilla(&expr_args(expr, at, true));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{expr} at {at}: {stderr}");
    assert!(stderr.is_empty(), "{expr}: {stderr}");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{expr}: {e}"))
}

fn close(found: f64, expected: f64, tol: f64) -> bool {
    (found - expected).abs() <= tol * expected.abs().max(1.0)
}

/// Checks value, gradient and Hessian (rows and columns in the order of `at`) to `tol`
/// relative.
fn check_tol(expr: &str, at: &str, value: f64, gradient: &[f64], hessian: &[&[f64]], tol: f64) {
    let names: Vec<&str> = at.split(',').filter(|e| !e.is_empty()).map(|e| e.split('=').next().unwrap()).collect();
    assert_eq!(names.len(), gradient.len(), "{expr}: test data");
    assert_eq!(names.len(), hessian.len(), "{expr}: test data");
    let out = eval(expr, at);
    let num = |v: &Value| v.as_f64().unwrap_or_else(|| panic!("{expr}: {v} is not a number"));
    assert!(close(num(&out["value"]), value, tol), "{expr}: value {} != {value}", out["value"]);
    let grad = out["gradient"].as_object().unwrap();
    assert_eq!(grad.len(), names.len(), "{expr}: {out}");
    let hess = out["hessian"].as_object().unwrap();
    assert_eq!(hess.len(), names.len(), "{expr}: {out}");
    for (i, name) in names.iter().enumerate() {
        let g = num(&grad[*name]);
        assert!(close(g, gradient[i], tol), "{expr}: d/d{name} = {g}, expected {}", gradient[i]);
        let row = hess[*name].as_object().unwrap();
        assert_eq!(row.len(), names.len(), "{expr}: {out}");
        for (j, other) in names.iter().enumerate() {
            let h = num(&row[*other]);
            assert!(close(h, hessian[i][j], tol), "{expr}: d2/d{name}d{other} = {h}, expected {}", hessian[i][j]);
        }
    }
}

fn check(expr: &str, at: &str, value: f64, gradient: &[f64], hessian: &[&[f64]]) {
    check_tol(expr, at, value, gradient, hessian, 1e-12);
}

#[test]
fn additive_and_multiplicative_precedence() {
    // x + y·z: * before +. f = 2 + 12 = 14; ∇ = (1, z, y); only ∂²/∂y∂z = 1.
    check("x + y*z", "x=2,y=3,z=4", 14.0, &[1.0, 4.0, 3.0], &[&[0.0, 0.0, 0.0], &[0.0, 0.0, 1.0], &[0.0, 1.0, 0.0]]);
    // (x + y)·z: parentheses first. f = 5·4; ∇ = (z, z, x + y); ∂²/∂x∂z = ∂²/∂y∂z = 1.
    check("(x + y)*z", "x=2,y=3,z=4", 20.0, &[4.0, 4.0, 5.0], &[&[0.0, 0.0, 1.0], &[0.0, 0.0, 1.0], &[1.0, 1.0, 0.0]]);
    // a − b − c is (a − b) − c = 5, not a − (b − c) = 9; ∇ = (1, −1, −1); H = 0.
    check("a-b-c", "a=10,b=3,c=2", 5.0, &[1.0, -1.0, -1.0], &[&[0.0; 3], &[0.0; 3], &[0.0; 3]]);
    // a / b / c is (a / b) / c = a/(bc) = 2, not 8. ∇ = (1/(bc), −a/(b²c), −a/(bc²)) = (1/6, −2/3, −1);
    // H: aa 0, ab −1/(b²c) = −1/18, ac −1/(bc²) = −1/12, bb 2a/(b³c) = 4/9, bc a/(b²c²) = 1/3,
    // cc 2a/(bc³) = 1.
    check(
        "a/b/c",
        "a=12,b=3,c=2",
        2.0,
        &[1.0 / 6.0, -2.0 / 3.0, -1.0],
        &[&[0.0, -1.0 / 18.0, -1.0 / 12.0], &[-1.0 / 18.0, 4.0 / 9.0, 1.0 / 3.0], &[-1.0 / 12.0, 1.0 / 3.0, 1.0]],
    );
    // a − b·c = 10 − 6 = 4; ∇ = (1, −c, −b); ∂²/∂b∂c = −1.
    check("a-b*c", "a=10,b=3,c=2", 4.0, &[1.0, -2.0, -3.0], &[&[0.0; 3], &[0.0, 0.0, -1.0], &[0.0, -1.0, 0.0]]);
    // x·x·x = ((x·x)·x) = x³ at 2: 8, 3x² = 12, 6x = 12.
    check("x*x*x", "x=2", 8.0, &[12.0], &[&[12.0]]);
    // x / 2 / 4 = x/8 (left associative, constant divisors become scales).
    check("x / 2 / 4", "x=4", 0.5, &[0.125], &[&[0.0]]);
}

#[test]
fn unary_minus_and_powers() {
    // −x² is −(x²): −9, −2x = −6, −2.
    check("-x^2", "x=3", -9.0, &[-6.0], &[&[-2.0]]);
    // −(x)² is also −(x²).
    check("-(x)^2", "x=3", -9.0, &[-6.0], &[&[-2.0]]);
    // (−x)² = x²: 9, 2x = 6, 2.
    check("(-x)^2", "x=3", 9.0, &[6.0], &[&[2.0]]);
    // 2^3^2 = 2^(3^2) = 2^9 = 512 (right associative), no variables.
    check("2^3^2", "", 512.0, &[], &[]);
    // (2^3)^2 = 64.
    check("(2^3)^2", "", 64.0, &[], &[]);
    // −2^2 = −(2²) = −4; (−2)^3 = −8 (an integer power of a negative base).
    check("-2^2", "", -4.0, &[], &[]);
    check("(-2)^3", "", -8.0, &[], &[]);
    // x³ at a negative base: −8, 3x² = 12, 6x = −12.
    check("x^3", "x=-2", -8.0, &[12.0], &[&[-12.0]]);
    // 2^x^2 = 2^(x²) at 1: 2; d/dx = 2^(x²)·ln2·2x = 4 ln2;
    // d²/dx² = 2^(x²)(2x ln2)² + 2^(x²)·2 ln2 = 8 ln²2 + 4 ln2.
    check("2^x^2", "x=1", 2.0, &[4.0 * LN_2], &[&[8.0 * LN_2 * LN_2 + 4.0 * LN_2]]);
    // (2^x)^2 = 4^x at 1: 4; 4^x ln4 = 8 ln2; 4^x ln²4 = 16 ln²2.
    check("(2^x)^2", "x=1", 4.0, &[8.0 * LN_2], &[&[16.0 * LN_2 * LN_2]]);
    // x^−1 (a unary minus opens the exponent) at 2: 1/2, −1/x² = −1/4, 2/x³ = 1/4.
    check("x^-1", "x=2", 0.5, &[-0.25], &[&[0.25]]);
    // x^2^−1 = x^(2^(−1)) = x^0.5 at 4: 2, 0.5·x^−0.5 = 1/4, −0.25·x^−1.5 = −1/32.
    check("x^2^-1", "x=4", 2.0, &[0.25], &[&[-1.0 / 32.0]]);
    // x^0.5 (a fixed real power) at 4: the same numbers.
    check("x^0.5", "x=4", 2.0, &[0.25], &[&[-1.0 / 32.0]]);
    // −x·y is (−x)·y = −6; ∇ = (−y, −x) = (−3, −2); ∂²/∂x∂y = −1.
    check("-x*y", "x=2,y=3", -6.0, &[-3.0, -2.0], &[&[0.0, -1.0], &[-1.0, 0.0]]);
    // 2·−x = −2x: −6, −2, 0.
    check("2*-x", "x=3", -6.0, &[-2.0], &[&[0.0]]);
    // x − −y = x + y.
    check("x--y", "x=1,y=2", 3.0, &[1.0, 1.0], &[&[0.0, 0.0], &[0.0, 0.0]]);
    // x − −2^2 = x − (−(2²)) = x + 4.
    check("x - -2^2", "x=1", 5.0, &[1.0], &[&[0.0]]);
    // x^y, a variable exponent, at (2, 3): 8; ∇ = (y x^(y−1), x^y ln x) = (12, 8 ln2);
    // H: xx y(y−1)x^(y−2) = 12, xy x^(y−1)(1 + y ln x) = 4(1 + 3 ln2), yy x^y ln²x = 8 ln²2.
    let xy = 4.0 * (1.0 + 3.0 * LN_2);
    check("x^y", "x=2,y=3", 8.0, &[12.0, 8.0 * LN_2], &[&[12.0, xy], &[xy, 8.0 * LN_2 * LN_2]]);
}

#[test]
fn numbers_and_parentheses() {
    // 1e-3·x + 2.5E2 + 2.5 + 2 at x = 1000: 1 + 250 + 2.5 + 2; d/dx = 1e-3.
    check("1e-3*x + 2.5E2 + 2.5 + 2", "x=1000", 255.5, &[1e-3], &[&[0.0]]);
    // ((x)) = x.
    check("((x))", "x=1.5", 1.5, &[1.0], &[&[0.0]]);
    // Whitespace is free: 2·x + 1 at 3.
    check("  2 *\tx+1 ", "x=3", 7.0, &[2.0], &[&[0.0]]);
}

#[test]
fn functions_of_one_argument() {
    let (s, c) = (0.5f64.sin(), 0.5f64.cos());
    // sin x · cos y at (0.5, 0.25): ∇ = (cos x cos y, −sin x sin y);
    // H: xx −sin x cos y, xy −cos x sin y, yy −sin x cos y.
    let (sy, cy) = (0.25f64.sin(), 0.25f64.cos());
    check("sin(x)*cos(y)", "x=0.5,y=0.25", s * cy, &[c * cy, -s * sy], &[&[-s * cy, -c * sy], &[-c * sy, -s * cy]]);
    // exp(x·y) at (0.5, 2) = e; ∇ = (y e, x e) = (2e, e/2); H: xx y²e = 4e, xy e(1 + xy) = 2e,
    // yy x²e = e/4.
    let e = 1f64.exp();
    check("exp(x*y)", "x=0.5,y=2", e, &[2.0 * e, 0.5 * e], &[&[4.0 * e, 2.0 * e], &[2.0 * e, 0.25 * e]]);
    // log(x² + 1) at 2: ln 5; 2x/(x² + 1) = 4/5; (2 − 2x²)/(x² + 1)² = −6/25.
    check("log(x^2 + 1)", "x=2", 5f64.ln(), &[0.8], &[&[-6.0 / 25.0]]);
    // sqrt(x·y) at (4, 9) = 6; ∇ = (y, x)/(2√(xy)) = (3/4, 1/3); H: xx −y²/(4(xy)^1.5) = −3/32,
    // xy 1/(4√(xy)) = 1/24, yy −x²/(4(xy)^1.5) = −1/54.
    check("sqrt(x*y)", "x=4,y=9", 6.0, &[0.75, 1.0 / 3.0], &[&[-3.0 / 32.0, 1.0 / 24.0], &[1.0 / 24.0, -1.0 / 54.0]]);
    // tan x at 0.5: t; 1 + t²; 2t(1 + t²).
    let t = 0.5f64.tan();
    check("tan(x)", "x=0.5", t, &[1.0 + t * t], &[&[2.0 * t * (1.0 + t * t)]]);
    // tanh x at 0.5: h; 1 − h²; −2h(1 − h²).
    let h = 0.5f64.tanh();
    check("tanh(x)", "x=0.5", h, &[1.0 - h * h], &[&[-2.0 * h * (1.0 - h * h)]]);
    // atan x at 2: atan 2; 1/(1 + x²) = 1/5; −2x/(1 + x²)² = −4/25.
    check("atan(x)", "x=2", 2f64.atan(), &[0.2], &[&[-4.0 / 25.0]]);
    // |x| at −3: 3, sign −1, 0; |x − y| at (1, 4): 3, (−1, 1), 0.
    check("abs(x)", "x=-3", 3.0, &[-1.0], &[&[0.0]]);
    check("abs(x - y)", "x=1,y=4", 3.0, &[-1.0, 1.0], &[&[0.0, 0.0], &[0.0, 0.0]]);
    // Nested: exp(sin x) at 0.5: e^s; cos x e^s; (cos² x − sin x) e^s.
    let es = s.exp();
    check("exp(sin(x))", "x=0.5", es, &[c * es], &[&[(c * c - s) * es]]);
    // log(sqrt(x)) = ½ ln x at 4: ln 2; 1/(2x) = 1/8; −1/(2x²) = −1/32.
    check("log(sqrt(x))", "x=4", LN_2, &[0.125], &[&[-1.0 / 32.0]]);
    // cos²x + sin²x = 1 whatever x: gradient and Hessian vanish (to rounding).
    check_tol("cos(x)^2 + sin(x)^2", "x=0.7", 1.0, &[0.0], &[&[0.0]], 1e-15);
}

#[test]
fn functions_of_several_arguments() {
    // atan2(y, x) at (y, x) = (1, 2): atan(1/2); with r² = 5, ∂/∂y = x/r² = 2/5,
    // ∂/∂x = −y/r² = −1/5; H: yy −2xy/r⁴ = −4/25, yx (y² − x²)/r⁴ = −3/25, xx 2xy/r⁴ = 4/25.
    check(
        "atan2(y, x)",
        "y=1,x=2",
        0.5f64.atan(),
        &[0.4, -0.2],
        &[&[-4.0 / 25.0, -3.0 / 25.0], &[-3.0 / 25.0, 4.0 / 25.0]],
    );
    // atan2 keeps the quadrant: (y, x) = (1, −1) is at 3π/4; ∂/∂y = x/r² = −1/2,
    // ∂/∂x = −y/r² = −1/2; H: yy −2xy/r⁴ = 1/2, yx (y² − x²)/r⁴ = 0, xx 2xy/r⁴ = −1/2.
    check("atan2(y, x)", "y=1,x=-1", 3.0 * PI / 4.0, &[-0.5, -0.5], &[&[0.5, 0.0], &[0.0, -0.5]]);
    check("atan2(1, 1)", "", FRAC_PI_4, &[], &[]);
    // pow(x, y) is x^y: see unary_minus_and_powers.
    let xy = 4.0 * (1.0 + 3.0 * LN_2);
    check("pow(x, y)", "x=2,y=3", 8.0, &[12.0, 8.0 * LN_2], &[&[12.0, xy], &[xy, 8.0 * LN_2 * LN_2]]);
    // pow(x, 2) with a number exponent is an integer power, valid at x = −3: 9, 2x = −6, 2.
    check("pow(x, 2)", "x=-3", 9.0, &[-6.0], &[&[2.0]]);
    // smooth_max(x, y, 2) = ½ ln(e^(2x) + e^(2y)) at (1, 2) = 1 + ½ ln(1 + e²). With
    // σ = e^(2y)/(e^(2x) + e^(2y)) = 1/(1 + e^−2): ∇ = (1 − σ, σ); H = kσ(1 − σ)·[[1, −1], [−1, 1]].
    let sigma = 1.0 / (1.0 + (-2f64).exp());
    let w = 2.0 * sigma * (1.0 - sigma);
    check(
        "smooth_max(x, y, 2)",
        "x=1,y=2",
        1.0 + 0.5 * (1.0 + 2f64.exp()).ln(),
        &[1.0 - sigma, sigma],
        &[&[w, -w], &[-w, w]],
    );
    // smooth_min(x, y, 2) = −½ ln(e^(−2x) + e^(−2y)) at (1, 2) = 1 − ½ ln(1 + e^−2). The weight
    // of x is e^(−2x)/(e^(−2x) + e^(−2y)) = σ: ∇ = (σ, 1 − σ); H = kσ(1 − σ)·[[−1, 1], [1, −1]].
    check(
        "smooth_min(x, y, 2)",
        "x=1,y=2",
        1.0 - 0.5 * (1.0 + (-2f64).exp()).ln(),
        &[sigma, 1.0 - sigma],
        &[&[-w, w], &[w, -w]],
    );
}

#[test]
fn smooth_max_with_a_variable_sharpness() {
    // f = L/k with L = ln(e^(kx) + e^(ky)); at (x, y, k) = (1, 2, 2): ∂f/∂x = 1 − σ, ∂f/∂y = σ,
    // ∂f/∂k = −L/k² + (x(1 − σ) + yσ)/k, σ as above.
    let sigma = 1.0 / (1.0 + (-2f64).exp());
    let l = (2f64.exp() + 4f64.exp()).ln();
    let out = anguilla(&expr_args("smooth_max(x, y, k)", "x=1,y=2,k=2", false));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v.get("hessian").is_none());
    assert!(close(v["value"].as_f64().unwrap(), l / 2.0, 1e-12));
    let g = &v["gradient"];
    assert!(close(g["x"].as_f64().unwrap(), 1.0 - sigma, 1e-12), "{v}");
    assert!(close(g["y"].as_f64().unwrap(), sigma, 1e-12), "{v}");
    let dk = -l / 4.0 + (1.0 - sigma + 2.0 * sigma) / 2.0;
    assert!(close(g["k"].as_f64().unwrap(), dk, 1e-12), "{v}");
}

#[test]
fn output_is_exact_json_in_the_order_of_at() {
    let out = anguilla(&["expr", "-x^2", "--at", "x=3", "--hessian"]);
    assert_eq!(
        String::from_utf8(out.stdout).unwrap(),
        "{\"value\":-9.0,\"gradient\":{\"x\":-6.0},\"hessian\":{\"x\":{\"x\":-2.0}}}\n"
    );
    // Keys follow --at (repeated --at flags append); a variable not in the expression has
    // gradient 0. f = x + 2y at y = 1, x = 2.
    let out = anguilla(&["expr", "x + 2*y", "--at", "y=1", "--at", "x=2, w=5"]);
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8(out.stdout).unwrap(),
        "{\"value\":4.0,\"gradient\":{\"y\":2.0,\"x\":1.0,\"w\":0.0}}\n"
    );
    // Full round-trip precision: 1/3.
    let out = anguilla(&["expr", "x/3", "--at", "x=1"]);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["value"].as_f64().unwrap(), 1.0 / 3.0);
    // No variables, with --hessian: empty objects.
    let out = anguilla(&["expr", "2^3^2", "--hessian"]);
    assert_eq!(String::from_utf8(out.stdout).unwrap(), "{\"value\":512.0,\"gradient\":{},\"hessian\":{}}\n");
}

/// Runs a failing command and returns its single stderr line.
fn failure(args: &[&str]) -> String {
    let out = anguilla(args);
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
    assert!(out.stdout.is_empty(), "{args:?}: stdout {}", String::from_utf8_lossy(&out.stdout));
    assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
    assert!(stderr.ends_with('\n') && stderr.starts_with("error: "), "{args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    stderr
}

/// Checks an `expr` failure: exit 1, one line, naming `column` and containing `message`.
fn expr_failure(expr: &str, at: &str, hessian: bool, column: usize, message: &str) {
    let line = failure(&expr_args(expr, at, hessian));
    assert!(line.starts_with(&format!("error: column {column}: ")), "{expr}: {line}");
    assert!(line.contains(message), "{expr}: {line}");
}

#[test]
fn malformed_expressions_fail_with_the_column() {
    expr_failure("", "", false, 1, "empty expression");
    expr_failure("x +", "x=1", false, 4, "expected an operand, found the end of the expression");
    expr_failure("x + * y", "x=1,y=1", false, 5, "expected an operand, found '*'");
    expr_failure("(x + 1", "x=1", false, 7, "expected ')' to close the '(' at column 1");
    expr_failure("x + 1)", "x=1", false, 6, "unmatched ')'");
    expr_failure("x y", "x=1,y=1", false, 3, "unexpected 'y' after a complete expression");
    expr_failure("foo(x)", "x=1", false, 1, "unknown function 'foo'");
    expr_failure("atan2(x)", "x=1", false, 1, "atan2(y, x) takes 2 arguments, got 1");
    expr_failure("1 + smooth_max(x, 1)", "x=1", false, 5, "smooth_max(a, b, k) takes 3 arguments, got 2");
    expr_failure("sin x", "x=1", false, 1, "'sin' is a function");
    expr_failure("2 ** x", "x=1", false, 4, "expected an operand, found '*'");
    expr_failure("x $ 2", "x=1", false, 3, "unexpected character '$'");
    expr_failure("1.e3", "", false, 3, "expected a digit after the decimal point");
}

#[test]
fn unknown_variables_fail_with_the_column() {
    expr_failure("x + w", "x=1", false, 5, "unknown variable 'w' (give its value with --at NAME=VALUE)");
    expr_failure("x", "", false, 1, "unknown variable 'x'");
}

#[test]
fn domain_errors_fail_with_the_column_of_the_operation() {
    expr_failure("log(-1)", "", false, 1, "log: x[0] = -1 is outside the domain");
    expr_failure("x + log(x - 5)", "x=1", false, 5, "log: x[0] = -4 is outside the domain");
    expr_failure("1/0", "", false, 2, "div: division by zero");
    expr_failure("x/(y - y)", "x=1,y=2", false, 2, "div: division by zero");
    expr_failure("sqrt(-4)", "", false, 1, "sqrt: x[0] = -4 is outside the domain");
    expr_failure("2*sqrt(x)", "x=-4", false, 3, "sqrt");
    expr_failure("pow(x, y)", "x=-2,y=0.5", false, 1, "pow: base[0] = -2 must be positive");
    // A computed exponent is a variable power, which needs a positive base. (The constant part
    // of its derivative, log(−2), is folded at compile time and so fails first.)
    expr_failure("(-2)^x", "x=2", false, 5, "pow");
    expr_failure("exp(1000)", "", false, 1, "exp: not finite");
    // |x| has no derivative at 0, and √x none at 0.
    expr_failure("abs(x)", "x=0", false, 1, "derivative of abs");
    expr_failure("y + abs(x)", "x=0,y=1", false, 5, "derivative of abs");
    expr_failure("sqrt(x)", "x=0", false, 1, "derivative of sqrt");
    // x^1.5 has a gradient at 0 but no second derivative.
    expr_failure("x^1.5", "x=0", true, 2, "second derivative of powf");
    let out = anguilla(&expr_args("x^1.5", "x=0", false));
    assert_eq!(String::from_utf8(out.stdout).unwrap(), "{\"value\":0.0,\"gradient\":{\"x\":0.0}}\n");
}

#[test]
fn malformed_at_fails() {
    for (at, message) in [
        ("x=abc", "--at: x: 'abc' is not a number"),
        ("x", "--at: 'x' is not NAME=VALUE"),
        ("=1", "--at: '' is not a variable name"),
        ("1x=2", "--at: '1x' is not a variable name"),
        ("sin=1", "--at: 'sin' is not a variable name"),
        ("x=1,,y=2", "--at: empty entry"),
        ("x=1,x=2", "--at: x is given more than once"),
        ("x=inf", "--at: x: inf is not a finite number"),
        ("x=NaN", "--at: x: NaN is not a finite number"),
    ] {
        let line = failure(&["expr", "x", "--at", at]);
        assert!(line.contains(message), "{at}: {line}");
    }
}

#[test]
fn usage_errors_exit_2() {
    let out = anguilla(&["expr"]);
    assert_eq!(out.status.code(), Some(2));
    let out = anguilla(&["expr", "x", "--unknown-flag"]);
    assert_eq!(out.status.code(), Some(2));
}

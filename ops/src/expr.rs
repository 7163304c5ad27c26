//! Arithmetic expressions as text (the grammar of `anguilla expr` in CLI.md), parsed into the
//! graph nodes a model author would build with the ops builders.
//!
//! Grammar, lowest precedence first:
//!
//! ```text
//! expr     := term (('+' | '-') term)*          left associative
//! term     := unary (('*' | '/') unary)*        left associative
//! unary    := '-' unary | power
//! power    := primary ('^' unary)?              right associative; binds tighter than unary '-'
//! primary  := number | name | name '(' expr (',' expr)* ')' | '(' expr ')'
//! number   := digits ('.' digits)? (('e' | 'E') ('+' | '-')? digits)?
//! name     := [a-zA-Z_][a-zA-Z0-9_]*
//! ```
//!
//! So `-x^2` is `-(x^2)`, `2^3^2` is `2^9`, `a-b-c` is `(a-b)-c`, and `2^-1` (a unary minus
//! opening an exponent, as in Python) is `2^(-1)`. An exponent that is a number literal —
//! optionally negated or parenthesized, as in `x^2`, `x^-2`, `(-2)^3`, `pow(x, 2)` — is a fixed
//! power (`powf`, which makes integers `powi` and so accepts negative bases); any other exponent
//! is `pow` with a variable exponent, which needs a positive base. A unary minus directly on a
//! number literal gives a negative constant rather than a negation node.
//!
//! Functions: `sin cos tan exp log sqrt abs tanh atan` (one argument), `atan2(y, x)`,
//! `pow(x, y)`, `smooth_max(a, b, k)` and `smooth_min(a, b, k)` (`k` the smoothing parameter).
//! Function names are reserved and cannot name variables.

use crate::elementwise::{
    abs, add, atan, atan2, cos, div, exp, log, mul, neg, pow, powf, sin, smooth_max, smooth_min, sqrt, sub, tan, tanh,
};
use anguilla_graph::{Graph, GraphError, OpContext, OpId, VarId};
use std::collections::{HashMap, HashSet};

type Unary = fn(&mut Graph, VarId) -> Result<VarId, GraphError>;
type Binary = fn(&mut Graph, VarId, VarId) -> Result<VarId, GraphError>;
type Ternary = fn(&mut Graph, VarId, VarId, VarId) -> Result<VarId, GraphError>;

/// How a function builds its nodes; the variant fixes the number of arguments.
#[derive(Copy, Clone)]
enum Builder {
    Unary(Unary),
    Binary(Binary),
    Ternary(Ternary),
    /// `pow(x, y)`: a fixed power when `y` is a literal, like `x^y`.
    Pow,
}

impl Builder {
    fn arity(self) -> usize {
        match self {
            Builder::Unary(_) => 1,
            Builder::Binary(_) | Builder::Pow => 2,
            Builder::Ternary(_) => 3,
        }
    }
}

/// The functions of the grammar: name, signature text, builder.
const FUNCTIONS: &[(&str, &str, Builder)] = &[
    ("sin", "sin(x)", Builder::Unary(sin)),
    ("cos", "cos(x)", Builder::Unary(cos)),
    ("tan", "tan(x)", Builder::Unary(tan)),
    ("exp", "exp(x)", Builder::Unary(exp)),
    ("log", "log(x)", Builder::Unary(log)),
    ("sqrt", "sqrt(x)", Builder::Unary(sqrt)),
    ("abs", "abs(x)", Builder::Unary(abs)),
    ("tanh", "tanh(x)", Builder::Unary(tanh)),
    ("atan", "atan(x)", Builder::Unary(atan)),
    ("atan2", "atan2(y, x)", Builder::Binary(atan2)),
    ("pow", "pow(x, y)", Builder::Pow),
    ("smooth_max", "smooth_max(a, b, k)", Builder::Ternary(smooth_max)),
    ("smooth_min", "smooth_min(a, b, k)", Builder::Ternary(smooth_min)),
];

/// How deeply parentheses, unary minus, exponents and calls may nest (the parser recurses).
const MAX_DEPTH: usize = 256;

/// An expression parsed into a graph.
#[derive(Clone, Debug, PartialEq)]
pub struct ParsedExpression {
    /// The variable holding the expression's value.
    pub value: VarId,
    /// For every operation the parser added (including those `lookup` added), the 1-based
    /// column (in characters) of the source token it came from: the operator, the function
    /// name, the number or the variable name.
    pub columns: HashMap<OpId, usize>,
    /// Variable names in order of first use, each once.
    pub names: Vec<String>,
}

impl ParsedExpression {
    /// The source column an operation's failure should be reported at.
    ///
    /// `context` is the operation an error names (`EvalError::context`). A node built by a
    /// derivative rule is reported at the column of the primal operation it differentiates
    /// (its `origin`). The few nodes the derivative transforms add outside any rule (sums of
    /// cotangent contributions) are reported at the nearest operation upstream that has a
    /// column. `None` when the operation is not part of `g` or nothing upstream came from the
    /// expression.
    pub fn column_of(&self, g: &Graph, context: &OpContext) -> Option<usize> {
        let op = context.origin.as_ref().map_or(context.op_id, |o| o.op_id);
        if op >= g.next_op_id() {
            return None;
        }
        let root = g.root_origin(op);
        if let Some(&c) = self.columns.get(&root) {
            return Some(c);
        }
        let mut stack = vec![root];
        let mut seen = HashSet::from([root]);
        while let Some(at) = stack.pop() {
            for &v in g.op_inputs(at) {
                let Some((p, _)) = g.producer(v) else { continue };
                if let Some(&c) = self.columns.get(&g.root_origin(p)) {
                    return Some(c);
                }
                if seen.insert(p) {
                    stack.push(p);
                }
            }
        }
        None
    }
}

/// A malformed expression, or a name or operation the graph refused, at a source column.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("column {column}: {message}")]
pub struct ExprError {
    /// 1-based column, in characters (one past the last character for the end of the text).
    pub column: usize,
    /// What was expected and what was found.
    pub message: String,
}

/// Whether `text` can name a variable: `[a-zA-Z_][a-zA-Z0-9_]*` and not a function name.
pub fn is_variable_name(text: &str) -> bool {
    let mut chars = text.chars();
    let Some(first) = chars.next() else { return false };
    (first.is_ascii_alphabetic() || first == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
        && !FUNCTIONS.iter().any(|f| f.0 == text)
}

/// Parses `text` and adds its nodes to `g`, returning the value variable, the source column of
/// every operation added, and the variable names used.
///
/// `lookup` is called once per distinct variable name, at its first use, and returns the
/// variable it stands for (typically an input leaf, which it may create) or `None` when the
/// name is unknown. The value has the broadcast shape of the variables involved (a scalar for
/// scalar variables).
///
/// # Errors
/// An [`ExprError`] with the column of the offending token: empty input, a character outside
/// the grammar, a malformed number, unbalanced parentheses, a missing operand or operator,
/// trailing text, an unknown function or variable, a function called with the wrong number of
/// arguments or used without parentheses, nesting deeper than 256 levels, and shape errors
/// from the builders (for array variables whose shapes do not broadcast).
///
/// # Examples
/// ```
/// use anguilla_graph::{Array, Graph, Program};
/// use anguilla_ops::parse_expression;
///
/// let mut g = Graph::new();
/// let parsed = parse_expression(&mut g, "-x^2 + 2*y", &mut |g, name| match name {
///     "x" => Some(g.input_with("x", Array::scalar(3.0))),
///     "y" => Some(g.input_with("y", Array::scalar(0.5))),
///     _ => None,
/// })
/// .unwrap();
/// assert_eq!(parsed.names, ["x", "y"]);
/// let mut program = Program::compile(&g, &[parsed.value]).unwrap();
/// program.run().unwrap();
/// assert_eq!(program.get(parsed.value).unwrap(), [-8.0]);
///
/// let err = parse_expression(&mut g, "1 + * 2", &mut |_, _| None).unwrap_err();
/// assert_eq!(err.to_string(), "column 5: expected an operand, found '*'");
/// ```
pub fn parse_expression(
    g: &mut Graph,
    text: &str,
    lookup: &mut dyn FnMut(&mut Graph, &str) -> Option<VarId>,
) -> Result<ParsedExpression, ExprError> {
    let tokens = lex(text)?;
    if tokens.len() == 1 {
        return Err(ExprError { column: 1, message: "empty expression".into() });
    }
    let mut parser = Parser {
        g,
        lookup,
        tokens,
        pos: 0,
        depth: 0,
        columns: HashMap::new(),
        names: Vec::new(),
        vars: HashMap::new(),
    };
    let top = parser.expr()?;
    let next = parser.peek();
    match next.kind {
        Kind::End => {}
        Kind::RParen => return Err(parser.error_at(next, "unmatched ')'".into())),
        _ => {
            let message = format!("unexpected {} after a complete expression", next.describe());
            return Err(parser.error_at(next, message));
        }
    }
    let value = parser.var(top)?;
    Ok(ParsedExpression { value, columns: parser.columns, names: parser.names })
}

#[derive(Clone, Debug, PartialEq)]
enum Kind {
    Number(f64),
    Name,
    Plus,
    Minus,
    Star,
    Slash,
    Caret,
    LParen,
    RParen,
    Comma,
    End,
}

#[derive(Clone, Debug)]
struct Token {
    kind: Kind,
    /// 1-based character column of the first character.
    column: usize,
    text: String,
}

impl Token {
    fn describe(&self) -> String {
        match self.kind {
            Kind::End => "the end of the expression".into(),
            Kind::Number(_) => format!("the number {}", self.text),
            _ => format!("'{}'", self.text),
        }
    }
}

fn lex(text: &str) -> Result<Vec<Token>, ExprError> {
    let chars: Vec<char> = text.chars().collect();
    let is_digit = |k: usize| chars.get(k).is_some_and(char::is_ascii_digit);
    let mut tokens = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let column = i + 1;
        let single = |kind: Kind| Token { kind, column, text: c.to_string() };
        match c {
            ' ' | '\t' | '\n' | '\r' => {
                i += 1;
                continue;
            }
            '+' => tokens.push(single(Kind::Plus)),
            '-' => tokens.push(single(Kind::Minus)),
            '*' => tokens.push(single(Kind::Star)),
            '/' => tokens.push(single(Kind::Slash)),
            '^' => tokens.push(single(Kind::Caret)),
            '(' => tokens.push(single(Kind::LParen)),
            ')' => tokens.push(single(Kind::RParen)),
            ',' => tokens.push(single(Kind::Comma)),
            '0'..='9' => {
                let mut j = i;
                while is_digit(j) {
                    j += 1;
                }
                if chars.get(j) == Some(&'.') {
                    if !is_digit(j + 1) {
                        return Err(ExprError {
                            column: j + 2,
                            message: "expected a digit after the decimal point".into(),
                        });
                    }
                    j += 1;
                    while is_digit(j) {
                        j += 1;
                    }
                }
                if matches!(chars.get(j), Some('e' | 'E')) {
                    let mut k = j + 1;
                    if matches!(chars.get(k), Some('+' | '-')) {
                        k += 1;
                    }
                    if !is_digit(k) {
                        return Err(ExprError {
                            column: j + 1,
                            message: format!("expected the digits of an exponent after '{}'", chars[j]),
                        });
                    }
                    j = k;
                    while is_digit(j) {
                        j += 1;
                    }
                }
                let text: String = chars[i..j].iter().collect();
                // The lexer accepted only digits, one '.', and one exponent, which `f64`
                // parsing always accepts (rounding correctly).
                let value: f64 = text
                    .parse()
                    .map_err(|_| ExprError { column, message: format!("the number {text} cannot be read") })?;
                if !value.is_finite() {
                    return Err(ExprError { column, message: format!("the number {text} is too large for an f64") });
                }
                tokens.push(Token { kind: Kind::Number(value), column, text });
                i = j;
                continue;
            }
            c if c.is_ascii_alphabetic() || c == '_' => {
                let mut j = i;
                while chars.get(j).is_some_and(|&c| c.is_ascii_alphanumeric() || c == '_') {
                    j += 1;
                }
                tokens.push(Token { kind: Kind::Name, column, text: chars[i..j].iter().collect() });
                i = j;
                continue;
            }
            '.' if is_digit(i + 1) => {
                return Err(ExprError {
                    column,
                    message: "a number must start with a digit (write 0.5, not .5)".into(),
                });
            }
            _ => return Err(ExprError { column, message: format!("unexpected character '{c}'") }),
        }
        i += 1;
    }
    tokens.push(Token { kind: Kind::End, column: chars.len() + 1, text: String::new() });
    Ok(tokens)
}

/// A parsed subexpression: a number literal not yet added to the graph (so a unary minus or
/// an exponent can use its value), or a variable.
#[derive(Copy, Clone, Debug)]
enum Operand {
    Literal { value: f64, column: usize },
    Var(VarId),
}

struct Parser<'a> {
    g: &'a mut Graph,
    lookup: &'a mut dyn FnMut(&mut Graph, &str) -> Option<VarId>,
    tokens: Vec<Token>,
    pos: usize,
    depth: usize,
    columns: HashMap<OpId, usize>,
    names: Vec<String>,
    vars: HashMap<String, VarId>,
}

impl Parser<'_> {
    fn peek(&self) -> Token {
        self.tokens[self.pos].clone()
    }

    fn advance(&mut self) -> Token {
        let t = self.tokens[self.pos].clone();
        if t.kind != Kind::End {
            self.pos += 1;
        }
        t
    }

    fn error_at(&self, token: Token, message: String) -> ExprError {
        ExprError { column: token.column, message }
    }

    /// Runs a builder and records the column of every operation it added.
    fn build(
        &mut self,
        column: usize,
        f: impl FnOnce(&mut Graph) -> Result<VarId, GraphError>,
    ) -> Result<VarId, ExprError> {
        let before = self.g.n_ops();
        let v = f(self.g).map_err(|e| ExprError { column, message: e.to_string() })?;
        self.record(before, column);
        Ok(v)
    }

    fn record(&mut self, before: usize, column: usize) {
        let added = self.g.n_ops() - before;
        for op in self.g.op_ids().rev().take(added) {
            self.columns.entry(op).or_insert(column);
        }
    }

    fn var(&mut self, operand: Operand) -> Result<VarId, ExprError> {
        match operand {
            Operand::Var(v) => Ok(v),
            Operand::Literal { value, column } => self.build(column, |g| Ok(g.scalar(value))),
        }
    }

    fn nest(&mut self, at: &Token) -> Result<(), ExprError> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err(self.error_at(at.clone(), format!("expression nested more than {MAX_DEPTH} levels deep")));
        }
        Ok(())
    }

    fn expr(&mut self) -> Result<Operand, ExprError> {
        let mut lhs = self.term()?;
        loop {
            let op = self.peek();
            let builder: fn(&mut Graph, VarId, VarId) -> Result<VarId, GraphError> = match op.kind {
                Kind::Plus => add,
                Kind::Minus => sub,
                _ => return Ok(lhs),
            };
            self.advance();
            let rhs = self.term()?;
            let (a, b) = (self.var(lhs)?, self.var(rhs)?);
            lhs = Operand::Var(self.build(op.column, |g| builder(g, a, b))?);
        }
    }

    fn term(&mut self) -> Result<Operand, ExprError> {
        let mut lhs = self.unary()?;
        loop {
            let op = self.peek();
            let builder: fn(&mut Graph, VarId, VarId) -> Result<VarId, GraphError> = match op.kind {
                Kind::Star => mul,
                Kind::Slash => div,
                _ => return Ok(lhs),
            };
            self.advance();
            let rhs = self.unary()?;
            let (a, b) = (self.var(lhs)?, self.var(rhs)?);
            lhs = Operand::Var(self.build(op.column, |g| builder(g, a, b))?);
        }
    }

    fn unary(&mut self) -> Result<Operand, ExprError> {
        let minus = self.peek();
        if minus.kind != Kind::Minus {
            return self.power();
        }
        self.advance();
        self.nest(&minus)?;
        let operand = self.unary()?;
        self.depth -= 1;
        Ok(match operand {
            Operand::Literal { value, .. } => Operand::Literal { value: -value, column: minus.column },
            Operand::Var(v) => Operand::Var(self.build(minus.column, |g| neg(g, v))?),
        })
    }

    fn power(&mut self) -> Result<Operand, ExprError> {
        let base = self.primary()?;
        let caret = self.peek();
        if caret.kind != Kind::Caret {
            return Ok(base);
        }
        self.advance();
        self.nest(&caret)?;
        let exponent = self.unary()?;
        self.depth -= 1;
        let base = self.var(base)?;
        self.power_of(caret.column, base, exponent).map(Operand::Var)
    }

    /// `base ^ exponent`: a fixed power for a literal exponent, `pow` otherwise.
    fn power_of(&mut self, column: usize, base: VarId, exponent: Operand) -> Result<VarId, ExprError> {
        match exponent {
            Operand::Literal { value, .. } => self.build(column, |g| powf(g, base, value)),
            Operand::Var(e) => self.build(column, |g| pow(g, base, e)),
        }
    }

    fn primary(&mut self) -> Result<Operand, ExprError> {
        let t = self.advance();
        match t.kind {
            Kind::Number(value) => Ok(Operand::Literal { value, column: t.column }),
            Kind::Name if self.peek().kind == Kind::LParen => self.call(t),
            Kind::Name => self.variable(t).map(Operand::Var),
            Kind::LParen => {
                self.nest(&t)?;
                let inner = self.expr()?;
                self.depth -= 1;
                let close = self.peek();
                if close.kind != Kind::RParen {
                    let message =
                        format!("expected ')' to close the '(' at column {}, found {}", t.column, close.describe());
                    return Err(self.error_at(close, message));
                }
                self.advance();
                Ok(inner)
            }
            _ => {
                let message = format!("expected an operand, found {}", t.describe());
                Err(self.error_at(t, message))
            }
        }
    }

    fn variable(&mut self, t: Token) -> Result<VarId, ExprError> {
        if let Some(f) = FUNCTIONS.iter().find(|f| f.0 == t.text) {
            let message = format!("'{}' is a function: call it as {}", t.text, f.1);
            return Err(self.error_at(t, message));
        }
        if let Some(&v) = self.vars.get(&t.text) {
            return Ok(v);
        }
        let before = self.g.n_ops();
        let Some(v) = (self.lookup)(self.g, &t.text) else {
            let message = format!("unknown variable '{}'", t.text);
            return Err(self.error_at(t, message));
        };
        if !self.g.contains(v) {
            let message = format!("variable '{}' does not belong to this graph", t.text);
            return Err(self.error_at(t, message));
        }
        self.record(before, t.column);
        self.vars.insert(t.text.clone(), v);
        self.names.push(t.text);
        Ok(v)
    }

    fn call(&mut self, name: Token) -> Result<Operand, ExprError> {
        let Some(&(_, signature, builder)) = FUNCTIONS.iter().find(|f| f.0 == name.text) else {
            let known: Vec<&str> = FUNCTIONS.iter().map(|f| f.0).collect();
            let message = format!("unknown function '{}' (known: {})", name.text, known.join(", "));
            return Err(self.error_at(name, message));
        };
        let open = self.advance();
        self.nest(&open)?;
        let mut args = Vec::new();
        if self.peek().kind == Kind::RParen {
            self.advance();
        } else {
            loop {
                args.push(self.expr()?);
                let sep = self.advance();
                match sep.kind {
                    Kind::Comma => {}
                    Kind::RParen => break,
                    _ => {
                        let message = format!(
                            "expected ',' or ')' after argument {} of {}, found {}",
                            args.len(),
                            name.text,
                            sep.describe()
                        );
                        return Err(self.error_at(sep, message));
                    }
                }
            }
        }
        self.depth -= 1;
        let arity = builder.arity();
        if args.len() != arity {
            let plural = if arity == 1 { "argument" } else { "arguments" };
            let message = format!("{signature} takes {arity} {plural}, got {}", args.len());
            return Err(self.error_at(name, message));
        }
        let column = name.column;
        let v = match builder {
            Builder::Unary(f) => {
                let x = self.var(args[0])?;
                self.build(column, |g| f(g, x))?
            }
            Builder::Binary(f) => {
                let (a, b) = (self.var(args[0])?, self.var(args[1])?);
                self.build(column, |g| f(g, a, b))?
            }
            Builder::Ternary(f) => {
                let (a, b, c) = (self.var(args[0])?, self.var(args[1])?, self.var(args[2])?);
                self.build(column, |g| f(g, a, b, c))?
            }
            Builder::Pow => {
                let base = self.var(args[0])?;
                self.power_of(column, base, args[1])?
            }
        };
        Ok(Operand::Var(v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use anguilla_graph::{Array, EvalError, Program, derivative};

    /// Parses with scalar inputs `x = 3`, `y = 0.5`, `z = -2`; other names are unknown.
    fn parse(g: &mut Graph, text: &str) -> Result<ParsedExpression, ExprError> {
        parse_expression(g, text, &mut |g, name| {
            let value = match name {
                "x" => 3.0,
                "y" => 0.5,
                "z" => -2.0,
                _ => return None,
            };
            Some(g.input_with(name, Array::scalar(value)))
        })
    }

    fn value(text: &str) -> f64 {
        let mut g = Graph::new();
        let p = parse(&mut g, text).unwrap_or_else(|e| panic!("{text}: {e}"));
        let mut program = Program::compile(&g, &[p.value]).unwrap();
        program.run().unwrap_or_else(|e| panic!("{text}: {e}"));
        program.get(p.value).unwrap()[0]
    }

    fn error(text: &str) -> ExprError {
        let mut g = Graph::new();
        parse(&mut g, text).expect_err(text)
    }

    fn op_name(g: &Graph, v: VarId) -> &'static str {
        g.op(g.producer(v).expect("computed").0).name()
    }

    #[test]
    fn precedence_and_associativity_follow_cli_md() {
        assert_eq!(value("-x^2"), -9.0);
        assert_eq!(value("2^3^2"), 512.0);
        assert_eq!(value("(2^3)^2"), 64.0);
        assert_eq!(value("-2^2"), -4.0);
        assert_eq!(value("(-2)^3"), -8.0);
        assert_eq!(value("z^3"), -8.0);
        assert_eq!(value("x^-1"), 1.0 / 3.0);
        assert_eq!(value("x-y-z"), 4.5);
        assert_eq!(value("x/y/z"), -3.0);
        assert_eq!(value("x-y*z"), 4.0);
        assert_eq!(value("x+y*z^2"), 5.0);
        assert_eq!(value("-x*y"), -1.5);
        assert_eq!(value("2*-x"), -6.0);
        assert_eq!(value("x--y"), 3.5);
        assert_eq!(value("1e-3 + 2.5E2 + 2.5 + 2"), 254.501);
        assert_eq!(value("pow(z, 2)"), 4.0);
        assert_eq!(value("atan2(1, 1)"), std::f64::consts::FRAC_PI_4);
    }

    #[test]
    fn literal_exponents_become_fixed_powers() {
        let mut g = Graph::new();
        let p = parse(&mut g, "x^2").unwrap();
        assert_eq!(op_name(&g, p.value), "powi");
        let p = parse(&mut g, "x^-2.0").unwrap();
        assert_eq!(op_name(&g, p.value), "powi");
        let p = parse(&mut g, "x^0.5").unwrap();
        assert_eq!(op_name(&g, p.value), "powf");
        let p = parse(&mut g, "x^y").unwrap();
        assert_eq!(op_name(&g, p.value), "pow");
        let p = parse(&mut g, "-x^2").unwrap();
        assert_eq!(op_name(&g, p.value), "scale");
        let p = parse(&mut g, "-2").unwrap();
        assert_eq!(op_name(&g, p.value), "constant");
        assert_eq!(g.constant_value(p.value).unwrap().item(), -2.0);
    }

    #[test]
    fn columns_point_at_the_source_tokens() {
        let mut g = Graph::new();
        let p = parse(&mut g, "sin(x) + y*2").unwrap();
        let col = |v: VarId| p.columns[&g.producer(v).unwrap().0];
        assert_eq!(col(p.value), 8);
        let (add_op, _) = g.producer(p.value).unwrap();
        let ins = g.op_inputs(add_op).to_vec();
        assert_eq!(col(ins[0]), 1);
        assert_eq!(col(ins[1]), 11);
        assert_eq!(p.names, ["x", "y"]);
        assert_eq!(p.columns.len(), g.n_ops());
    }

    #[test]
    fn lookup_runs_once_per_name_in_order_of_first_use() {
        let mut g = Graph::new();
        let mut calls = Vec::new();
        let p = parse_expression(&mut g, "b*a + b - c/a", &mut |g, name| {
            calls.push(name.to_string());
            Some(g.input_with(name, Array::scalar(1.0)))
        })
        .unwrap();
        assert_eq!(calls, ["b", "a", "c"]);
        assert_eq!(p.names, ["b", "a", "c"]);
    }

    #[test]
    fn malformed_expressions_name_the_column() {
        let cases: &[(&str, usize, &str)] = &[
            ("", 1, "empty expression"),
            ("   ", 1, "empty expression"),
            ("x +", 4, "expected an operand, found the end of the expression"),
            ("x + * y", 5, "expected an operand, found '*'"),
            ("(x + 1", 7, "expected ')' to close the '(' at column 1, found the end of the expression"),
            ("x + 1)", 6, "unmatched ')'"),
            ("x y", 3, "unexpected 'y' after a complete expression"),
            ("2x", 2, "unexpected 'x' after a complete expression"),
            ("foo(x)", 1, "unknown function 'foo'"),
            ("atan2(x)", 1, "atan2(y, x) takes 2 arguments, got 1"),
            ("sin(x, y)", 1, "sin(x) takes 1 argument, got 2"),
            ("sin()", 1, "sin(x) takes 1 argument, got 0"),
            ("smooth_max(x, y)", 1, "smooth_max(a, b, k) takes 3 arguments, got 2"),
            ("sin + 1", 1, "'sin' is a function: call it as sin(x)"),
            ("x + w", 5, "unknown variable 'w'"),
            ("2.", 3, "expected a digit after the decimal point"),
            ("1e+", 2, "expected the digits of an exponent after 'e'"),
            (".5", 1, "a number must start with a digit"),
            ("x # y", 3, "unexpected character '#'"),
            ("1e999", 1, "too large"),
            ("atan2(x y)", 9, "expected ',' or ')' after argument 1 of atan2, found 'y'"),
            ("+x", 1, "expected an operand, found '+'"),
            ("x^", 3, "expected an operand, found the end"),
            ("é", 1, "unexpected character 'é'"),
        ];
        for &(text, column, message) in cases {
            let e = error(text);
            assert_eq!(e.column, column, "{text:?}: {e}");
            assert!(e.message.contains(message), "{text:?}: {e}");
        }
        let deep = format!("{}x{}", "(".repeat(300), ")".repeat(300));
        assert!(error(&deep).message.contains("nested more than 256 levels"));
        assert!(error(&"-".repeat(300)).message.contains("nested more than 256 levels"));
    }

    #[test]
    fn function_names_are_not_variable_names() {
        assert!(is_variable_name("x_1"));
        assert!(is_variable_name("_a"));
        assert!(!is_variable_name("sin"));
        assert!(!is_variable_name("1x"));
        assert!(!is_variable_name(""));
        assert!(!is_variable_name("a-b"));
    }

    /// Runs `outputs` and returns the error's column.
    fn failing_column(g: &Graph, p: &ParsedExpression, outputs: &[VarId]) -> usize {
        let e: EvalError = match Program::compile(g, outputs) {
            Ok(mut program) => program.run().expect_err("the run fails"),
            Err(GraphError::Eval(e)) => e,
            Err(e) => panic!("{e}"),
        };
        p.column_of(g, e.context.as_ref().expect("context")).expect("column")
    }

    #[test]
    fn failures_map_to_columns_through_derivative_origins() {
        let mut g = Graph::new();
        let p = parse(&mut g, "x + log(z)").unwrap();
        assert_eq!(failing_column(&g, &p, &[p.value]), 5);
        let p = parse(&mut g, "y * (1/0)").unwrap();
        assert_eq!(failing_column(&g, &p, &[p.value]), 7);

        let mut g = Graph::new();
        let p =
            parse_expression(&mut g, "2 * abs(x)", &mut |g, _| Some(g.input_with("x", Array::scalar(0.0)))).unwrap();
        let x = g.find("x").unwrap();
        let d = derivative(&mut g, p.value, &[x]).unwrap();
        assert_eq!(failing_column(&g, &p, &[p.value, d[0]]), 5);
    }

    #[test]
    fn array_variables_broadcast_and_shape_errors_have_columns() {
        let mut g = Graph::new();
        let p = parse_expression(&mut g, "a * 2 + b", &mut |g, name| match name {
            "a" => Some(g.input_with("a", Array::vector(vec![1.0, 2.0]))),
            "b" => Some(g.input_with("b", Array::scalar(1.0))),
            _ => None,
        })
        .unwrap();
        let mut program = Program::compile(&g, &[p.value]).unwrap();
        program.run().unwrap();
        assert_eq!(program.get(p.value).unwrap(), [3.0, 5.0]);

        let e = parse_expression(&mut g, "a + c", &mut |g, name| match name {
            "a" => Some(g.input("a", [2])),
            "c" => Some(g.input("c", [3])),
            _ => None,
        })
        .unwrap_err();
        assert_eq!(e.column, 3);
        assert!(e.message.contains("do not broadcast"), "{e}");
    }
}

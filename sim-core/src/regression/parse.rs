//! Reads an infix equation (as printed by [`Expr`]'s `Display`, or as sympy / PySR write them) back
//! into a tree: `+ - * /`, `^` or `**` for pow, `sin cos tan exp log` (and `pow(a, b)`), the
//! variable `t`, decimal constants and unary minus.

use super::expr::{Binary, Expr, Unary};
use thiserror::Error;

/// Why an equation string could not be read.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParseError {
    /// A character or word that is not part of the grammar.
    #[error("unexpected `{token}` at byte {at} in equation `{input}`")]
    Unexpected {
        token: String,
        at: usize,
        input: String,
    },
    /// The input ended in the middle of an expression.
    #[error("equation `{input}` ends unexpectedly")]
    UnexpectedEnd { input: String },
    /// Nested deeper than [`MAX_DEPTH`] (parentheses, chained operators or the tree itself):
    /// refused before the recursion could overflow the stack.
    #[error(
        "equation `{excerpt}` is nested {depth} levels deep, more than the {limit} the parser reads"
    )]
    TooDeep {
        /// The depth found: the parentheses' nesting, or where reading stopped for a chain of
        /// operators.
        depth: usize,
        /// [`MAX_DEPTH`].
        limit: usize,
        /// The start of the input.
        excerpt: String,
    },
}

/// The deepest nesting the parser reads: parentheses, unary minus or pow chains, and the depth of
/// the tree it builds. The fitters' equations are at most 7 deep (the paper's limit); a far deeper
/// input (say 20,000 parentheses) would overflow the stack of the recursive reader, the tree's
/// evaluation or its drop.
pub const MAX_DEPTH: usize = 200;

fn too_deep(input: &str, depth: usize) -> ParseError {
    const SHOWN: usize = 60;
    let excerpt = match input.char_indices().nth(SHOWN) {
        Some((i, _)) => format!("{}...", &input[..i]),
        None => input.to_owned(),
    };
    ParseError::TooDeep {
        depth,
        limit: MAX_DEPTH,
        excerpt,
    }
}

/// The deepest nesting of parentheses among the tokens.
fn paren_depth(toks: &[(Tok, usize)]) -> usize {
    let (mut depth, mut max) = (0usize, 0usize);
    for (tok, _) in toks {
        match tok {
            Tok::LParen => {
                depth += 1;
                max = max.max(depth);
            }
            Tok::RParen => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    max
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Ident(String),
    Op(char),
    Pow,
    LParen,
    RParen,
    Comma,
}

fn lex(input: &str) -> Result<Vec<(Tok, usize)>, ParseError> {
    let bytes = input.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    let unexpected = |at: usize, token: &str| ParseError::Unexpected {
        token: token.to_owned(),
        at,
        input: input.to_owned(),
    };
    while i < bytes.len() {
        let c = bytes[i] as char;
        if c.is_ascii_whitespace() {
            i += 1;
        } else if c.is_ascii_digit() || c == '.' {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_digit() || bytes[i] == b'.') {
                i += 1;
            }
            if i < bytes.len() && (bytes[i] == b'e' || bytes[i] == b'E') {
                let mut j = i + 1;
                if j < bytes.len() && (bytes[j] == b'+' || bytes[j] == b'-') {
                    j += 1;
                }
                if j < bytes.len() && bytes[j].is_ascii_digit() {
                    while j < bytes.len() && bytes[j].is_ascii_digit() {
                        j += 1;
                    }
                    i = j;
                }
            }
            let text = &input[start..i];
            let v: f64 = text.parse().map_err(|_| unexpected(start, text))?;
            out.push((Tok::Num(v), start));
        } else if c.is_ascii_alphabetic() || c == '_' {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                i += 1;
            }
            out.push((Tok::Ident(input[start..i].to_owned()), start));
        } else if c == '*' && i + 1 < bytes.len() && bytes[i + 1] == b'*' {
            out.push((Tok::Pow, i));
            i += 2;
        } else {
            let tok = match c {
                '+' | '-' | '*' | '/' => Tok::Op(c),
                '^' => Tok::Pow,
                '(' => Tok::LParen,
                ')' => Tok::RParen,
                ',' => Tok::Comma,
                _ => return Err(unexpected(i, &c.to_string())),
            };
            out.push((tok, i));
            i += 1;
        }
    }
    Ok(out)
}

struct Parser<'a> {
    input: &'a str,
    toks: Vec<(Tok, usize)>,
    pos: usize,
    /// Current recursion depth of `unary` (each unary minus, pow exponent and parenthesis).
    level: usize,
}

/// A parsed subtree and its depth (a leaf is 1), kept alongside so that no recursive walk of a
/// possibly deep tree is needed to check it.
type Node = (Expr, usize);

impl Parser<'_> {
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.pos).map(|(t, _)| t)
    }

    fn error(&self) -> ParseError {
        match self.toks.get(self.pos) {
            Some((tok, at)) => ParseError::Unexpected {
                token: match tok {
                    Tok::Num(v) => v.to_string(),
                    Tok::Ident(s) => s.clone(),
                    Tok::Op(c) => c.to_string(),
                    Tok::Pow => "**".to_owned(),
                    Tok::LParen => "(".to_owned(),
                    Tok::RParen => ")".to_owned(),
                    Tok::Comma => ",".to_owned(),
                },
                at: *at,
                input: self.input.to_owned(),
            },
            None => ParseError::UnexpectedEnd {
                input: self.input.to_owned(),
            },
        }
    }

    fn expect(&mut self, tok: &Tok) -> Result<(), ParseError> {
        if self.peek() == Some(tok) {
            self.pos += 1;
            Ok(())
        } else {
            Err(self.error())
        }
    }

    // sum := product (('+' | '-') product)*
    fn sum(&mut self) -> Result<Node, ParseError> {
        let mut lhs = self.product()?;
        while let Some(Tok::Op(c @ ('+' | '-'))) = self.peek() {
            let op = if *c == '+' { Binary::Add } else { Binary::Sub };
            self.pos += 1;
            let rhs = self.product()?;
            lhs = self.binary(op, lhs, rhs)?;
        }
        Ok(lhs)
    }

    /// `op(a, b)`, refused when it would be deeper than [`MAX_DEPTH`].
    fn binary(&self, op: Binary, (a, da): Node, (b, db): Node) -> Result<Node, ParseError> {
        self.deeper(Expr::bin(op, a, b), 1 + da.max(db))
    }

    fn deeper(&self, e: Expr, depth: usize) -> Result<Node, ParseError> {
        if depth > MAX_DEPTH {
            return Err(too_deep(self.input, depth));
        }
        Ok((e, depth))
    }

    // product := unary (('*' | '/') unary)*
    fn product(&mut self) -> Result<Node, ParseError> {
        let mut lhs = self.unary()?;
        while let Some(Tok::Op(c @ ('*' | '/'))) = self.peek() {
            let op = if *c == '*' { Binary::Mul } else { Binary::Div };
            self.pos += 1;
            let rhs = self.unary()?;
            lhs = self.binary(op, lhs, rhs)?;
        }
        Ok(lhs)
    }

    // unary := ('-' | '+') unary | power ; a minus before a number is part of the constant.
    fn unary(&mut self) -> Result<Node, ParseError> {
        self.level += 1;
        if self.level > MAX_DEPTH {
            return Err(too_deep(self.input, self.level));
        }
        let out = self.unary_inner();
        self.level -= 1;
        out
    }

    fn unary_inner(&mut self) -> Result<Node, ParseError> {
        match self.peek() {
            Some(Tok::Op('-')) => {
                self.pos += 1;
                if let Some(Tok::Num(v)) = self.peek().cloned() {
                    // "-2**t" is -(2**t) in Python: only fold when no pow follows.
                    if !matches!(self.toks.get(self.pos + 1).map(|(t, _)| t), Some(Tok::Pow)) {
                        self.pos += 1;
                        return Ok((Expr::c(-v), 1));
                    }
                }
                match self.unary()? {
                    (Expr::Const(v), d) => Ok((Expr::c(-v), d)),
                    (other, d) => self.deeper(Expr::times(Expr::c(-1.0), other), d + 1),
                }
            }
            Some(Tok::Op('+')) => {
                self.pos += 1;
                self.unary()
            }
            _ => self.power(),
        }
    }

    // power := atom (('**' | '^') unary)?   (right-associative, binds tighter than unary minus
    // on its left, as in Python)
    fn power(&mut self) -> Result<Node, ParseError> {
        let base = self.atom()?;
        if self.peek() == Some(&Tok::Pow) {
            self.pos += 1;
            let exp = self.unary()?;
            return self.binary(Binary::Pow, base, exp);
        }
        Ok(base)
    }

    fn atom(&mut self) -> Result<Node, ParseError> {
        match self.peek().cloned() {
            Some(Tok::Num(v)) => {
                self.pos += 1;
                Ok((Expr::c(v), 1))
            }
            Some(Tok::LParen) => {
                self.pos += 1;
                let e = self.sum()?;
                self.expect(&Tok::RParen)?;
                Ok(e)
            }
            Some(Tok::Ident(name)) => {
                let unary = match name.as_str() {
                    "t" => {
                        self.pos += 1;
                        return Ok((Expr::T, 1));
                    }
                    "pow" => None,
                    other => match Unary::ALL.iter().find(|u| u.name() == other) {
                        Some(u) => Some(*u),
                        None => return Err(self.error()),
                    },
                };
                self.pos += 1;
                self.expect(&Tok::LParen)?;
                let (a, da) = self.sum()?;
                let e = match unary {
                    Some(u) => self.deeper(Expr::un(u, a), da + 1)?,
                    None => {
                        self.expect(&Tok::Comma)?;
                        let b = self.sum()?;
                        self.binary(Binary::Pow, (a, da), b)?
                    }
                };
                self.expect(&Tok::RParen)?;
                Ok(e)
            }
            _ => Err(self.error()),
        }
    }
}

/// Parse an infix equation in the variable `t`; input nested deeper than [`MAX_DEPTH`] is
/// refused with [`ParseError::TooDeep`].
pub fn parse(input: &str) -> Result<Expr, ParseError> {
    let toks = lex(input)?;
    let parens = paren_depth(&toks);
    if parens > MAX_DEPTH {
        return Err(too_deep(input, parens));
    }
    let mut p = Parser {
        input,
        toks,
        pos: 0,
        level: 0,
    };
    let (e, _) = p.sum()?;
    if p.pos != p.toks.len() {
        return Err(p.error());
    }
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn every_operator() -> Expr {
        // ((t + 1.5) - t*2) / (t**0.5 + 3) + sin(t) * cos(t) - tan(exp(log(t + 1) * (-0.25)))
        Expr::bin(
            Binary::Sub,
            Expr::plus(
                Expr::bin(
                    Binary::Div,
                    Expr::bin(
                        Binary::Sub,
                        Expr::plus(Expr::T, Expr::c(1.5)),
                        Expr::times(Expr::T, Expr::c(2.0)),
                    ),
                    Expr::plus(Expr::bin(Binary::Pow, Expr::T, Expr::c(0.5)), Expr::c(3.0)),
                ),
                Expr::times(Expr::un(Unary::Sin, Expr::T), Expr::un(Unary::Cos, Expr::T)),
            ),
            Expr::un(
                Unary::Tan,
                Expr::un(
                    Unary::Exp,
                    Expr::times(
                        Expr::un(Unary::Log, Expr::plus(Expr::T, Expr::c(1.0))),
                        Expr::c(-0.25),
                    ),
                ),
            ),
        )
    }

    #[test]
    fn round_trip_covers_every_operator() {
        let e = every_operator();
        let s = e.to_string();
        let back = parse(&s).unwrap();
        assert_eq!(back, e, "{s}");
        for name in ["+", "-", "*", "/", "pow", "sin", "cos", "tan", "exp", "log"] {
            assert!(e.operators().contains(&name), "{name} not covered");
        }
        for t in [0.0, 1.0, 17.0, 9999.0] {
            let (a, b) = (e.eval(t), back.eval(t));
            assert!(a == b || (a.is_nan() && b.is_nan()), "{t}: {a} vs {b}");
        }
    }

    #[test]
    fn round_trip_keeps_structure_of_awkward_trees() {
        let trees = [
            Expr::bin(
                Binary::Sub,
                Expr::T,
                Expr::bin(Binary::Sub, Expr::T, Expr::c(1.0)),
            ),
            Expr::bin(Binary::Div, Expr::T, Expr::times(Expr::T, Expr::c(2.0))),
            Expr::bin(
                Binary::Pow,
                Expr::bin(Binary::Pow, Expr::T, Expr::c(2.0)),
                Expr::c(-3.0),
            ),
            Expr::bin(Binary::Pow, Expr::c(-2.0), Expr::T),
            Expr::times(
                Expr::c(-1e-12),
                Expr::bin(Binary::Pow, Expr::T, Expr::c(3.0)),
            ),
        ];
        for e in trees {
            let s = e.to_string();
            assert_eq!(parse(&s).unwrap(), e, "{s}");
        }
    }

    #[test]
    fn reads_pysr_and_sympy_styles() {
        let e = parse("-2.0*t^2 + pow(t, 0.5) - -1e-3").unwrap();
        assert_eq!(e.eval(4.0), -2.0 * 16.0 + 2.0 + 1e-3);
        assert_eq!(parse("-t**2").unwrap().eval(3.0), -9.0);
        assert_eq!(parse("-2**2").unwrap().eval(0.0), -4.0);
        assert_eq!(parse("2*-3").unwrap().eval(0.0), -6.0);
    }

    #[test]
    fn rejects_bad_input_with_position() {
        assert!(matches!(
            parse("t + x"),
            Err(ParseError::Unexpected { at: 4, .. })
        ));
        assert!(matches!(
            parse("sin(t"),
            Err(ParseError::UnexpectedEnd { .. })
        ));
        assert!(matches!(parse("t t"), Err(ParseError::Unexpected { .. })));
        assert!(matches!(
            parse("foo(t)"),
            Err(ParseError::Unexpected { .. })
        ));
    }

    #[test]
    fn refuses_input_nested_too_deep_naming_the_depth() {
        let parens = format!("{}t{}", "(".repeat(20_000), ")".repeat(20_000));
        let err = parse(&parens).unwrap_err();
        assert!(
            matches!(
                err,
                ParseError::TooDeep {
                    depth: 20_000,
                    limit: MAX_DEPTH,
                    ..
                }
            ),
            "{err:?}"
        );
        let message = err.to_string();
        assert!(message.contains("20000 levels deep"), "{message}");
        assert!(message.len() < 200, "{message}");
        let calls = format!("{}t{}", "sin(".repeat(20_000), ")".repeat(20_000));
        let minus = format!("{}t", "-".repeat(20_000));
        let pow = format!("t{}", "**t".repeat(20_000));
        let sum = format!("t{}", " + t".repeat(20_000));
        let product = format!("t{}", "*t".repeat(20_000));
        for input in [calls, minus, pow, sum, product] {
            assert!(
                matches!(parse(&input), Err(ParseError::TooDeep { .. })),
                "{}",
                &input[..20]
            );
        }
    }

    #[test]
    fn deep_legitimate_equations_still_parse() {
        // Depth 7, the paper's limit, as the fitter prints it.
        let fitted = "0.116*sin(0.00249*t - 0.829) - 5216.99/(t + 1199.43) + \
                      t*(t*(-4.1e-12*t + 3.2e-8) - 0.000489) + 1.647*exp(-0.002*(t + 10.0)**0.5)";
        let e = parse(fitted).unwrap();
        assert!(e.depth() >= 7, "{}", e.depth());
        assert_eq!(parse(&e.to_string()).unwrap(), e);
        // A tree exactly at the limit reads back; one level more is refused.
        let chain = |n: usize| (1..n).fold(Expr::T, |e, _| Expr::un(Unary::Sin, e));
        let at_limit = chain(MAX_DEPTH);
        assert_eq!(at_limit.depth() as usize, MAX_DEPTH);
        assert_eq!(parse(&at_limit.to_string()).unwrap(), at_limit);
        let sum = (1..MAX_DEPTH).fold(Expr::T, |e, _| Expr::plus(e, Expr::T));
        assert_eq!(parse(&sum.to_string()).unwrap(), sum);
        assert!(matches!(
            parse(&chain(MAX_DEPTH + 1).to_string()),
            Err(ParseError::TooDeep { .. })
        ));
    }
}

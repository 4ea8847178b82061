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
}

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
    fn sum(&mut self) -> Result<Expr, ParseError> {
        let mut lhs = self.product()?;
        while let Some(Tok::Op(c @ ('+' | '-'))) = self.peek() {
            let op = if *c == '+' { Binary::Add } else { Binary::Sub };
            self.pos += 1;
            let rhs = self.product()?;
            lhs = Expr::bin(op, lhs, rhs);
        }
        Ok(lhs)
    }

    // product := unary (('*' | '/') unary)*
    fn product(&mut self) -> Result<Expr, ParseError> {
        let mut lhs = self.unary()?;
        while let Some(Tok::Op(c @ ('*' | '/'))) = self.peek() {
            let op = if *c == '*' { Binary::Mul } else { Binary::Div };
            self.pos += 1;
            let rhs = self.unary()?;
            lhs = Expr::bin(op, lhs, rhs);
        }
        Ok(lhs)
    }

    // unary := ('-' | '+') unary | power ; a minus before a number is part of the constant.
    fn unary(&mut self) -> Result<Expr, ParseError> {
        match self.peek() {
            Some(Tok::Op('-')) => {
                self.pos += 1;
                if let Some(Tok::Num(v)) = self.peek().cloned() {
                    // "-2**t" is -(2**t) in Python: only fold when no pow follows.
                    if !matches!(self.toks.get(self.pos + 1).map(|(t, _)| t), Some(Tok::Pow)) {
                        self.pos += 1;
                        return Ok(Expr::c(-v));
                    }
                }
                let inner = self.unary()?;
                Ok(match inner {
                    Expr::Const(v) => Expr::c(-v),
                    other => Expr::times(Expr::c(-1.0), other),
                })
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
    fn power(&mut self) -> Result<Expr, ParseError> {
        let base = self.atom()?;
        if self.peek() == Some(&Tok::Pow) {
            self.pos += 1;
            let exp = self.unary()?;
            return Ok(Expr::bin(Binary::Pow, base, exp));
        }
        Ok(base)
    }

    fn atom(&mut self) -> Result<Expr, ParseError> {
        match self.peek().cloned() {
            Some(Tok::Num(v)) => {
                self.pos += 1;
                Ok(Expr::c(v))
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
                        return Ok(Expr::T);
                    }
                    "pow" => None,
                    other => match Unary::ALL.iter().find(|u| u.name() == other) {
                        Some(u) => Some(*u),
                        None => return Err(self.error()),
                    },
                };
                self.pos += 1;
                self.expect(&Tok::LParen)?;
                let a = self.sum()?;
                let e = match unary {
                    Some(u) => Expr::un(u, a),
                    None => {
                        self.expect(&Tok::Comma)?;
                        let b = self.sum()?;
                        Expr::bin(Binary::Pow, a, b)
                    }
                };
                self.expect(&Tok::RParen)?;
                Ok(e)
            }
            _ => Err(self.error()),
        }
    }
}

/// Parse an infix equation in the variable `t`.
pub fn parse(input: &str) -> Result<Expr, ParseError> {
    let toks = lex(input)?;
    let mut p = Parser {
        input,
        toks,
        pos: 0,
    };
    let e = p.sum()?;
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
}

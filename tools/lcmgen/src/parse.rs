//! Lexer and recursive-descent parser for the `.lcm` language, and the checks lcm-gen makes on what it reads.
//!
//! Accepted: `package`, `struct`, `const` (one or more comma-separated names, integer literals in decimal,
//! hex `0x..` or octal `0..`, floating literals), the nine primitive types, struct references (same package
//! or `pkg.name_t`), fixed, variable and multi-dimensional arrays, several members per declaration, and `//`
//! and `/* */` comments (a comment just above a struct, member or const becomes its documentation).
//! Not accepted: `enum` (deprecated in LCM), inline structs.

use crate::Error;
use crate::model::{
    Const, ConstValue, Dim, Member, MemberType, Pos, Primitive, SourceFile, Struct, TypeName,
};

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    /// `{ } [ ] ; , =`
    Punct(char),
    /// Anything else between separators: names, dotted names, numbers.
    Word(String),
    Comment(String),
}

struct Lexer<'a> {
    chars: std::iter::Peekable<std::str::CharIndices<'a>>,
    line: usize,
    col: usize,
}

const PUNCT: &[char] = &['{', '}', '[', ']', ';', ',', '='];

impl<'a> Lexer<'a> {
    fn new(text: &'a str) -> Self {
        Lexer {
            chars: text.char_indices().peekable(),
            line: 1,
            col: 1,
        }
    }

    fn bump(&mut self) -> Option<char> {
        let (_, c) = self.chars.next()?;
        if c == '\n' {
            self.line += 1;
            self.col = 1;
        } else {
            self.col += 1;
        }
        Some(c)
    }

    fn peek(&mut self) -> Option<char> {
        self.chars.peek().map(|&(_, c)| c)
    }

    fn peek2(&self) -> Option<char> {
        let mut it = self.chars.clone();
        it.next();
        it.next().map(|(_, c)| c)
    }

    /// All tokens with their start positions, or the position of an unterminated comment.
    fn tokens(mut self) -> Result<Vec<(Tok, Pos)>, Pos> {
        let mut out = Vec::new();
        while let Some(c) = self.peek() {
            let pos = Pos {
                line: self.line,
                col: self.col,
            };
            if c.is_whitespace() {
                self.bump();
            } else if c == '/' && self.peek2() == Some('/') {
                let mut text = String::new();
                while let Some(c) = self.peek() {
                    if c == '\n' {
                        break;
                    }
                    text.push(c);
                    self.bump();
                }
                let body = text.trim_start_matches('/').trim().to_owned();
                out.push((Tok::Comment(body), pos));
            } else if c == '/' && self.peek2() == Some('*') {
                self.bump();
                self.bump();
                let mut text = String::new();
                loop {
                    match self.bump() {
                        None => return Err(pos),
                        Some('*') if self.peek() == Some('/') => {
                            self.bump();
                            break;
                        }
                        Some(c) => text.push(c),
                    }
                }
                out.push((Tok::Comment(clean_block_comment(&text)), pos));
            } else if PUNCT.contains(&c) {
                self.bump();
                out.push((Tok::Punct(c), pos));
            } else {
                let mut word = String::new();
                while let Some(c) = self.peek() {
                    if c.is_whitespace()
                        || PUNCT.contains(&c)
                        || (c == '/' && matches!(self.peek2(), Some('/' | '*')))
                    {
                        break;
                    }
                    word.push(c);
                    self.bump();
                }
                out.push((Tok::Word(word), pos));
            }
        }
        Ok(out)
    }
}

/// Strips the leading `*` decoration of each line of a `/* */` comment and surrounding blank lines.
fn clean_block_comment(text: &str) -> String {
    let lines: Vec<&str> = text
        .lines()
        .map(|l| {
            let l = l.trim();
            let l = l.trim_start_matches('*');
            l.strip_prefix(' ').unwrap_or(l).trim_end()
        })
        .collect();
    lines.join("\n").trim().to_owned()
}

/// Parses one file. `file` is its index in the schema being built; struct references stay unresolved
/// (checked once every file is read, by [`crate::load`]).
pub fn parse_file(source: &SourceFile, file: usize) -> Result<Vec<Struct>, Error> {
    let tokens = Lexer::new(&source.text).tokens().map_err(|pos| Error::Syntax {
        path: source.path.clone(),
        line: pos.line,
        col: pos.col,
        message: "unterminated /* comment".into(),
    })?;
    let mut parser = Parser {
        path: &source.path,
        tokens,
        next: 0,
        doc: None,
        package: String::new(),
        file,
    };
    parser.file()
}

struct Parser<'a> {
    path: &'a str,
    tokens: Vec<(Tok, Pos)>,
    next: usize,
    /// The comments read since the last declaration, joined: documentation for the next one.
    doc: Option<String>,
    package: String,
    file: usize,
}

fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

fn is_type_name(s: &str) -> bool {
    !s.starts_with('.') && !s.ends_with('.') && s.split('.').all(is_identifier)
}

/// An integer literal as C's `strtoll(s, _, 0)` reads it in full: decimal, `0x` hex or leading-`0` octal,
/// with an optional sign.
fn parse_c_integer(s: &str) -> Option<i64> {
    let (negative, digits) = match s.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, s.strip_prefix('+').unwrap_or(s)),
    };
    let (radix, body) = if let Some(hex) = digits.strip_prefix("0x").or_else(|| digits.strip_prefix("0X")) {
        (16, hex)
    } else if digits.len() > 1 && digits.starts_with('0') {
        (8, &digits[1..])
    } else {
        (10, digits)
    };
    if body.is_empty() || !body.chars().all(|c| c.is_digit(radix)) {
        return None;
    }
    let magnitude = i128::from_str_radix(body, radix).ok()?;
    let value = if negative { -magnitude } else { magnitude };
    i64::try_from(value).ok()
}

impl Parser<'_> {
    fn error_at(&self, pos: Pos, message: impl Into<String>) -> Error {
        Error::Syntax {
            path: self.path.to_owned(),
            line: pos.line,
            col: pos.col,
            message: message.into(),
        }
    }

    fn end_pos(&self) -> Pos {
        self.tokens.last().map_or(Pos { line: 1, col: 1 }, |(_, p)| *p)
    }

    /// Skips comments, collecting them as documentation for what follows.
    fn skip_comments(&mut self) {
        while let Some((Tok::Comment(text), _)) = self.tokens.get(self.next) {
            self.doc = Some(match self.doc.take() {
                Some(before) => format!("{before}\n{text}"),
                None => text.clone(),
            });
            self.next += 1;
        }
    }

    fn peek(&mut self) -> Option<(Tok, Pos)> {
        self.skip_comments();
        self.tokens.get(self.next).cloned()
    }

    fn take(&mut self, what: &str) -> Result<(Tok, Pos), Error> {
        match self.peek() {
            Some(t) => {
                self.next += 1;
                Ok(t)
            }
            None => Err(self.error_at(self.end_pos(), format!("unexpected end of file, expected {what}"))),
        }
    }

    fn word(&mut self, what: &str) -> Result<(String, Pos), Error> {
        match self.take(what)? {
            (Tok::Word(w), pos) => Ok((w, pos)),
            (Tok::Punct(c), pos) => Err(self.error_at(pos, format!("expected {what}, found '{c}'"))),
            (Tok::Comment(_), pos) => Err(self.error_at(pos, format!("expected {what}"))),
        }
    }

    fn identifier(&mut self, what: &str) -> Result<(String, Pos), Error> {
        let (w, pos) = self.word(what)?;
        if !is_identifier(&w) {
            return Err(self.error_at(
                pos,
                format!("expected {what} (letters, digits and '_', not starting with a digit), found '{w}'"),
            ));
        }
        Ok((w, pos))
    }

    fn punct(&mut self, c: char) -> Result<Pos, Error> {
        match self.take(&format!("'{c}'"))? {
            (Tok::Punct(p), pos) if p == c => Ok(pos),
            (Tok::Punct(p), pos) => Err(self.error_at(pos, format!("expected '{c}', found '{p}'"))),
            (Tok::Word(w), pos) => Err(self.error_at(pos, format!("expected '{c}', found '{w}'"))),
            (Tok::Comment(_), pos) => Err(self.error_at(pos, format!("expected '{c}'"))),
        }
    }

    fn try_punct(&mut self, c: char) -> bool {
        if matches!(self.peek(), Some((Tok::Punct(p), _)) if p == c) {
            self.next += 1;
            true
        } else {
            false
        }
    }

    fn file(&mut self) -> Result<Vec<Struct>, Error> {
        let mut structs: Vec<Struct> = Vec::new();
        loop {
            self.doc = None;
            let Some((tok, pos)) = self.peek() else {
                return Ok(structs);
            };
            self.next += 1;
            match tok {
                Tok::Word(w) if w == "package" => {
                    let (name, name_pos) = self.word("package name")?;
                    if !is_type_name(&name) {
                        return Err(self.error_at(name_pos, format!("bad package name '{name}'")));
                    }
                    self.package = name;
                    self.punct(';')?;
                }
                Tok::Word(w) if w == "struct" => {
                    let doc = self.doc.take();
                    let s = self.structure(doc)?;
                    if structs.iter().any(|t| t.name == s.name) {
                        return Err(self.error_at(pos, format!("duplicate type {}", s.name)));
                    }
                    structs.push(s);
                }
                Tok::Word(w) if w == "enum" => {
                    return Err(self.error_at(
                        pos,
                        "enum is not supported (deprecated in LCM); use const members",
                    ));
                }
                Tok::Word(w) => {
                    return Err(self.error_at(pos, format!("expected 'package' or 'struct', found '{w}'")));
                }
                Tok::Punct(c) => {
                    return Err(self.error_at(pos, format!("expected 'package' or 'struct', found '{c}'")));
                }
                // `peek` has already folded comments into `self.doc`.
                Tok::Comment(_) => {}
            }
        }
    }

    fn structure(&mut self, doc: Option<String>) -> Result<Struct, Error> {
        let (name, pos) = self.identifier("struct name")?;
        let mut s = Struct {
            name: TypeName {
                package: self.package.clone(),
                name,
            },
            members: Vec::new(),
            consts: Vec::new(),
            doc,
            file: self.file,
            pos,
        };
        self.punct('{')?;
        loop {
            self.doc = None;
            if self.try_punct('}') {
                return Ok(s);
            }
            let doc = self.doc.take();
            let (first, pos) = self.word("a member type, 'const' or '}'")?;
            match first.as_str() {
                "const" => self.constants(&mut s, doc)?,
                "struct" | "enum" => {
                    return Err(self.error_at(pos, format!("nested {first} declarations are not supported")));
                }
                _ => self.members(&mut s, first, pos, doc)?,
            }
        }
    }

    fn check_new_name(&self, s: &Struct, name: &str, pos: Pos) -> Result<(), Error> {
        if s.member(name).is_some() || s.consts.iter().any(|c| c.name == name) {
            return Err(self.error_at(pos, format!("duplicate member name '{name}' in {}", s.name)));
        }
        Ok(())
    }

    fn constants(&mut self, s: &mut Struct, doc: Option<String>) -> Result<(), Error> {
        let (ty_name, ty_pos) = self.word("const type")?;
        let ty = Primitive::from_lcm_name(&ty_name)
            .filter(|p| p.is_const_type())
            .ok_or_else(|| {
                self.error_at(
                    ty_pos,
                    format!("invalid const type '{ty_name}': expected an integer type, float or double"),
                )
            })?;
        let mut doc = doc;
        loop {
            let (name, pos) = self.identifier("const name")?;
            self.check_new_name(s, &name, pos)?;
            self.punct('=')?;
            let (text, value_pos) = self.word("const value")?;
            let value = self.const_value(ty, &text, value_pos)?;
            let doc = doc.take().or_else(|| self.doc.take());
            s.consts.push(Const {
                name,
                ty,
                value,
                text,
                doc,
            });
            if !self.try_punct(',') {
                break;
            }
        }
        self.punct(';')?;
        Ok(())
    }

    fn const_value(&self, ty: Primitive, text: &str, pos: Pos) -> Result<ConstValue, Error> {
        let out_of_range = || self.error_at(pos, format!("value {text} out of range for {ty}"));
        match ty {
            Primitive::Float | Primitive::Double => {
                let v: f64 = text.parse().ok().filter(|v: &f64| v.is_finite()).ok_or_else(|| {
                    self.error_at(
                        pos,
                        format!("expected a finite floating point value for {ty}, found '{text}'"),
                    )
                })?;
                if ty == Primitive::Float && v.abs() > f64::from(f32::MAX) {
                    return Err(out_of_range());
                }
                Ok(ConstValue::Float(v))
            }
            _ => {
                let v = parse_c_integer(text).ok_or_else(|| {
                    self.error_at(pos, format!("expected an integer value for {ty}, found '{text}'"))
                })?;
                let (min, max) = match ty {
                    Primitive::Int8 => (i64::from(i8::MIN), i64::from(i8::MAX)),
                    Primitive::Int16 => (i64::from(i16::MIN), i64::from(i16::MAX)),
                    Primitive::Int32 => (i64::from(i32::MIN), i64::from(i32::MAX)),
                    _ => (i64::MIN, i64::MAX),
                };
                if v < min || v > max {
                    return Err(out_of_range());
                }
                Ok(ConstValue::Int(v))
            }
        }
    }

    fn members(
        &mut self,
        s: &mut Struct,
        ty_name: String,
        ty_pos: Pos,
        doc: Option<String>,
    ) -> Result<(), Error> {
        let ty = match Primitive::from_lcm_name(&ty_name) {
            Some(p) => MemberType::Primitive(p),
            None if is_type_name(&ty_name) => MemberType::Struct(TypeName::resolve(&ty_name, &self.package)),
            None => return Err(self.error_at(ty_pos, format!("invalid type name '{ty_name}'"))),
        };
        let mut doc = doc;
        loop {
            let (name, pos) = self.identifier("member name")?;
            self.check_new_name(s, &name, pos)?;
            let mut dims = Vec::new();
            while self.try_punct('[') {
                dims.push(self.dimension(s)?);
                self.punct(']')?;
            }
            let doc = doc.take().or_else(|| self.doc.take());
            s.members.push(Member {
                name,
                pos,
                ty: ty.clone(),
                dims,
                doc,
            });
            if !self.try_punct(',') {
                break;
            }
        }
        self.punct(';')?;
        Ok(())
    }

    fn dimension(&mut self, s: &Struct) -> Result<Dim, Error> {
        let (text, pos) = self.word("array size")?;
        if text.starts_with(|c: char| c.is_ascii_digit()) {
            let size = parse_c_integer(&text)
                .ok_or_else(|| self.error_at(pos, format!("bad array size '{text}'")))?;
            return match usize::try_from(size) {
                Ok(size) if size > 0 => Ok(Dim::Const { size, text }),
                _ => Err(self.error_at(pos, "constant array size must be > 0")),
            };
        }
        if !is_identifier(&text) {
            return Err(self.error_at(
                pos,
                format!("bad array size '{text}': expected a number or a member name"),
            ));
        }
        if let Some(c) = s.consts.iter().find(|c| c.name == text) {
            return match c.value {
                ConstValue::Int(v) if c.ty.is_integer() && v > 0 => {
                    let size = usize::try_from(v).map_err(|_| self.error_at(pos, "array size too large"))?;
                    Ok(Dim::Const {
                        size,
                        text: c.text.clone(),
                    })
                }
                _ => Err(self.error_at(
                    pos,
                    format!("array size const '{text}' must be a positive integer"),
                )),
            };
        }
        match s.member(&text) {
            Some(m) if !m.dims.is_empty() => {
                Err(self.error_at(pos, format!("array size '{text}' must not be an array")))
            }
            Some(Member {
                ty: MemberType::Primitive(p),
                ..
            }) if p.is_integer() => Ok(Dim::Var { member: text }),
            Some(_) => Err(self.error_at(pos, format!("array size '{text}' must be an integer member"))),
            None => Err(self.error_at(
                pos,
                format!("unknown array size '{text}': a size member must be declared before the array"),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests fail loudly on purpose

    use super::*;

    fn parse(text: &str) -> Result<Vec<Struct>, Error> {
        parse_file(
            &SourceFile {
                path: "t.lcm".into(),
                text: text.into(),
            },
            0,
        )
    }

    #[test]
    fn c_integers_read_like_strtoll() {
        assert_eq!(parse_c_integer("10"), Some(10));
        assert_eq!(parse_c_integer("0x1F"), Some(31));
        assert_eq!(parse_c_integer("010"), Some(8));
        assert_eq!(parse_c_integer("-5"), Some(-5));
        assert_eq!(parse_c_integer("0"), Some(0));
        assert_eq!(parse_c_integer("09"), None);
        assert_eq!(parse_c_integer("1.5"), None);
    }

    #[test]
    fn members_consts_and_docs() {
        let s = parse(
            "package p;\n/** The thing. */\nstruct a_t {\n  // count\n  int32_t n;\n  const int8_t A = 1, B = -2;\n  double x[n][3], y;\n  q.b_t z;\n}\n",
        )
        .unwrap();
        let a = &s[0];
        assert_eq!(a.name.to_string(), "p.a_t");
        assert_eq!(a.doc.as_deref(), Some("The thing."));
        assert_eq!(a.members[0].doc.as_deref(), Some("count"));
        assert_eq!(a.consts.len(), 2);
        assert_eq!(a.consts[1].value, ConstValue::Int(-2));
        assert_eq!(
            a.members[1].dims,
            vec![
                Dim::Var { member: "n".into() },
                Dim::Const {
                    size: 3,
                    text: "3".into()
                }
            ]
        );
        assert_eq!(a.members[2].dims, vec![]);
        assert_eq!(
            a.members[3].ty,
            MemberType::Struct(TypeName {
                package: "q".into(),
                name: "b_t".into()
            })
        );
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let e = parse("package p;\nstruct a_t {\n  int32_t x[m];\n}\n").unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.lcm:3:13: unknown array size 'm': a size member must be declared before the array"
        );
        let e = parse("struct a_t {\n  const int8_t A = 300;\n}").unwrap_err();
        assert!(
            e.to_string().starts_with("t.lcm:2:20: value 300 out of range"),
            "{e}"
        );
        let e = parse("struct a_t {\n  double x;\n  int32_t x;\n}").unwrap_err();
        assert!(e.to_string().contains("duplicate member name 'x'"), "{e}");
        let e = parse("struct a_t {\n  double x[0];\n}").unwrap_err();
        assert!(e.to_string().contains("must be > 0"), "{e}");
        let e = parse("struct a_t {\n  double x;\n").unwrap_err();
        assert!(e.to_string().contains("unexpected end of file"), "{e}");
        let e = parse("struct a_t { /* open").unwrap_err();
        assert_eq!(e.to_string(), "t.lcm:1:14: unterminated /* comment");
        let e = parse("enum e_t { A, B }").unwrap_err();
        assert!(e.to_string().contains("enum is not supported"), "{e}");
    }
}

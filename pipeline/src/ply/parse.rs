//! The strict PLY reader: the header, every scalar type, ASCII and both byte orders.

use super::ParticleFrame;

/// Why a PLY file could not be read.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlyError {
    /// The first line is not `ply`.
    #[error("not a PLY file (the first line must be `ply`)")]
    NotPly,
    /// A header line that does not parse.
    #[error("header line {line}: {msg}")]
    Header {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        msg: String,
    },
    /// The header never ends.
    #[error("the header has no `end_header` line")]
    NoEndHeader,
    /// No `format` line before the data.
    #[error("the header has no `format` line")]
    NoFormat,
    /// No `vertex` element.
    #[error("no `vertex` element")]
    NoVertex,
    /// A required vertex property is missing.
    #[error("the vertex element has no `{0}` property")]
    MissingProperty(&'static str),
    /// Only some of `vx vy vz`.
    #[error("the vertex element has {0} but not all of vx, vy, vz")]
    PartialVelocity(String),
    /// A vertex property is a list where a number is needed.
    #[error("vertex property `{0}` is a list, expected a number")]
    ListProperty(String),
    /// The data ends early.
    #[error(
        "truncated: element `{element}` declares {count} records, the data ends in record {index}"
    )]
    Truncated {
        /// The element.
        element: String,
        /// Records declared.
        count: usize,
        /// 0-based record where the data ended.
        index: usize,
    },
    /// An ASCII token that is not a number of its property's type.
    #[error("data line {line}: `{token}` is not a valid {ty}")]
    BadValue {
        /// 1-based line number in the file.
        line: usize,
        /// The token.
        token: String,
        /// The property's type.
        ty: &'static str,
    },
    /// A negative or absurd list length.
    #[error("element `{element}` record {index}: bad list length {len}")]
    BadListLength {
        /// The element.
        element: String,
        /// 0-based record.
        index: usize,
        /// The length read.
        len: f64,
    },
    /// Binary bytes after the last element.
    #[error("{0} bytes after the last element: the header does not describe the data")]
    TrailingBytes(usize),
    /// An `id` that is not an integer.
    #[error("vertex {index}: id {value} is not an integer")]
    BadId {
        /// 0-based vertex.
        index: usize,
        /// The value read.
        value: f64,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Format {
    Ascii,
    BinaryLe,
    BinaryBe,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ty {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Ty {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Ty::I8,
            "uchar" | "uint8" => Ty::U8,
            "short" | "int16" => Ty::I16,
            "ushort" | "uint16" => Ty::U16,
            "int" | "int32" => Ty::I32,
            "uint" | "uint32" => Ty::U32,
            "float" | "float32" => Ty::F32,
            "double" | "float64" => Ty::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Ty::I8 | Ty::U8 => 1,
            Ty::I16 | Ty::U16 => 2,
            Ty::I32 | Ty::U32 | Ty::F32 => 4,
            Ty::F64 => 8,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Ty::I8 => "char",
            Ty::U8 => "uchar",
            Ty::I16 => "short",
            Ty::U16 => "ushort",
            Ty::I32 => "int",
            Ty::U32 => "uint",
            Ty::F32 => "float",
            Ty::F64 => "double",
        }
    }
    fn is_float(self) -> bool {
        matches!(self, Ty::F32 | Ty::F64)
    }
    /// The value of `b` (exactly `size()` bytes).
    fn decode(self, b: &[u8], be: bool) -> f64 {
        macro_rules! num {
            ($t:ty) => {{
                let a = b.try_into().expect("size checked");
                (if be {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }) as f64
            }};
        }
        match self {
            Ty::I8 => b[0] as i8 as f64,
            Ty::U8 => b[0] as f64,
            Ty::I16 => num!(i16),
            Ty::U16 => num!(u16),
            Ty::I32 => num!(i32),
            Ty::U32 => num!(u32),
            Ty::F32 => num!(f32),
            Ty::F64 => num!(f64),
        }
    }
    /// An ASCII token of this type (integers must be integers in range).
    fn parse_token(self, t: &str) -> Option<f64> {
        if self.is_float() {
            let v: f64 = t.parse().ok()?;
            return Some(if self == Ty::F32 { v as f32 as f64 } else { v });
        }
        let v: i64 = t.parse().ok()?;
        let (lo, hi) = match self {
            Ty::I8 => (i8::MIN as i64, i8::MAX as i64),
            Ty::U8 => (0, u8::MAX as i64),
            Ty::I16 => (i16::MIN as i64, i16::MAX as i64),
            Ty::U16 => (0, u16::MAX as i64),
            Ty::I32 => (i32::MIN as i64, i32::MAX as i64),
            _ => (0, u32::MAX as i64),
        };
        (lo..=hi).contains(&v).then_some(v as f64)
    }
}

#[derive(Clone, Debug)]
enum Prop {
    Scalar(String, Ty),
    List(String, Ty, Ty),
}

impl Prop {
    fn name(&self) -> &str {
        match self {
            Prop::Scalar(n, _) | Prop::List(n, _, _) => n,
        }
    }
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Prop>,
}

struct Header {
    format: Format,
    elements: Vec<Element>,
    data_start: usize,
}

pub(super) fn header_err(line: usize, msg: impl Into<String>) -> PlyError {
    PlyError::Header {
        line,
        msg: msg.into(),
    }
}

fn parse_header(bytes: &[u8]) -> Result<Header, PlyError> {
    let mut pos = 0usize;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut line_no = 0usize;
    loop {
        let Some(nl) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            return Err(if line_no == 0 {
                PlyError::NotPly
            } else {
                PlyError::NoEndHeader
            });
        };
        let raw = &bytes[pos..pos + nl];
        pos += nl + 1;
        line_no += 1;
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        let Ok(text) = std::str::from_utf8(raw) else {
            return Err(if line_no == 1 {
                PlyError::NotPly
            } else {
                header_err(line_no, "not text")
            });
        };
        let mut words = text.split_ascii_whitespace();
        let first = words.next();
        if line_no == 1 {
            if text.trim() != "ply" {
                return Err(PlyError::NotPly);
            }
            continue;
        }
        let rest: Vec<&str> = words.collect();
        match first {
            None => return Err(header_err(line_no, "empty line")),
            Some("comment" | "obj_info") => {}
            Some("format") => {
                if format.is_some() {
                    return Err(header_err(line_no, "a second `format` line"));
                }
                let f = match rest.first().copied() {
                    Some("ascii") => Format::Ascii,
                    Some("binary_little_endian") => Format::BinaryLe,
                    Some("binary_big_endian") => Format::BinaryBe,
                    other => {
                        return Err(header_err(
                            line_no,
                            format!(
                            "unknown format `{}` (ascii, binary_little_endian, binary_big_endian)",
                            other.unwrap_or("")
                        ),
                        ))
                    }
                };
                if rest.get(1).copied() != Some("1.0") || rest.len() != 2 {
                    return Err(header_err(line_no, "expected `format <type> 1.0`"));
                }
                format = Some(f);
            }
            Some("element") => {
                let [name, count] = rest[..] else {
                    return Err(header_err(line_no, "expected `element <name> <count>`"));
                };
                let count: usize = count.parse().map_err(|_| {
                    header_err(line_no, format!("element count `{count}` is not a count"))
                })?;
                if elements.iter().any(|e| e.name == name) {
                    return Err(header_err(line_no, format!("a second element `{name}`")));
                }
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            Some("property") => {
                let Some(el) = elements.last_mut() else {
                    return Err(header_err(line_no, "a property before any element"));
                };
                let ty = |s: &str| {
                    Ty::parse(s)
                        .ok_or_else(|| header_err(line_no, format!("unknown property type `{s}`")))
                };
                let prop = match rest[..] {
                    ["list", ct, it, name] => {
                        let (ct, it) = (ty(ct)?, ty(it)?);
                        if ct.is_float() {
                            return Err(header_err(line_no, "a list count must be an integer type"));
                        }
                        Prop::List(name.to_string(), ct, it)
                    }
                    [t, name] if t != "list" => Prop::Scalar(name.to_string(), ty(t)?),
                    _ => {
                        return Err(header_err(
                            line_no,
                            "expected `property <type> <name>` or `property list <count type> <type> <name>`",
                        ))
                    }
                };
                if el.props.iter().any(|p| p.name() == prop.name()) {
                    return Err(header_err(
                        line_no,
                        format!("a second property `{}`", prop.name()),
                    ));
                }
                el.props.push(prop);
            }
            Some("end_header") => {
                let format = format.ok_or(PlyError::NoFormat)?;
                return Ok(Header {
                    format,
                    elements,
                    data_start: pos,
                });
            }
            Some(w) => return Err(header_err(line_no, format!("unknown keyword `{w}`"))),
        }
    }
}

/// Where the vertex properties we keep are.
struct VertexLayout {
    xyz: [usize; 3],
    vel: Option<[usize; 3]>,
    id: Option<usize>,
}

fn vertex_layout(el: &Element) -> Result<VertexLayout, PlyError> {
    let find = |n: &str| -> Result<Option<usize>, PlyError> {
        match el.props.iter().position(|p| p.name() == n) {
            Some(i) => match &el.props[i] {
                Prop::Scalar(..) => Ok(Some(i)),
                Prop::List(..) => Err(PlyError::ListProperty(n.to_string())),
            },
            None => Ok(None),
        }
    };
    let mut xyz = [0; 3];
    for (k, n) in ["x", "y", "z"].into_iter().enumerate() {
        xyz[k] = find(n)?.ok_or(PlyError::MissingProperty(n))?;
    }
    let v = [find("vx")?, find("vy")?, find("vz")?];
    let vel = match v {
        [Some(a), Some(b), Some(c)] => Some([a, b, c]),
        [None, None, None] => None,
        _ => {
            let have: Vec<&str> = ["vx", "vy", "vz"]
                .iter()
                .zip(v)
                .filter(|(_, i)| i.is_some())
                .map(|(n, _)| *n)
                .collect();
            return Err(PlyError::PartialVelocity(have.join(" ")));
        }
    };
    Ok(VertexLayout {
        xyz,
        vel,
        id: find("id")?,
    })
}

/// A source of property values: binary bytes or ASCII tokens.
trait Values {
    /// The next value of type `ty`, or None at the end of the data.
    fn next(&mut self, ty: Ty) -> Result<Option<f64>, PlyError>;
    /// A lower bound on the records of `min_size` bytes still possible (for allocation).
    fn room(&self, min_size: usize) -> usize;
}

struct Binary<'a> {
    b: &'a [u8],
    pos: usize,
    be: bool,
}

impl Values for Binary<'_> {
    #[inline]
    fn next(&mut self, ty: Ty) -> Result<Option<f64>, PlyError> {
        let n = ty.size();
        let Some(s) = self.b.get(self.pos..self.pos + n) else {
            return Ok(None);
        };
        self.pos += n;
        Ok(Some(ty.decode(s, self.be)))
    }
    fn room(&self, min_size: usize) -> usize {
        (self.b.len() - self.pos) / min_size.max(1)
    }
}

struct Ascii<'a> {
    text: &'a str,
    pos: usize,
    line: usize,
}

impl Values for Ascii<'_> {
    fn next(&mut self, ty: Ty) -> Result<Option<f64>, PlyError> {
        let bytes = self.text.as_bytes();
        while self.pos < bytes.len() && bytes[self.pos].is_ascii_whitespace() {
            if bytes[self.pos] == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
        if self.pos == bytes.len() {
            return Ok(None);
        }
        let start = self.pos;
        while self.pos < bytes.len() && !bytes[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        let tok = &self.text[start..self.pos];
        ty.parse_token(tok)
            .map(Some)
            .ok_or_else(|| PlyError::BadValue {
                line: self.line,
                token: tok.chars().take(40).collect(),
                ty: ty.name(),
            })
    }
    fn room(&self, min_size: usize) -> usize {
        // Each value takes at least 2 characters (a digit and a separator).
        (self.text.len() - self.pos) / (2 * min_size.max(1))
    }
}

fn read_elements<V: Values>(h: &Header, src: &mut V) -> Result<ParticleFrame, PlyError> {
    let vi = h
        .elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or(PlyError::NoVertex)?;
    let layout = vertex_layout(&h.elements[vi])?;
    let mut frame = ParticleFrame::default();
    let mut row: Vec<f64> = Vec::new();
    for (ei, el) in h.elements.iter().enumerate() {
        let is_vertex = ei == vi;
        let min_size: usize = el
            .props
            .iter()
            .map(|p| match p {
                Prop::Scalar(_, t) => t.size(),
                Prop::List(_, c, _) => c.size(),
            })
            .sum();
        let truncated = |index| PlyError::Truncated {
            element: el.name.clone(),
            count: el.count,
            index,
        };
        if is_vertex {
            // Never trust a count the data cannot hold: allocate what could be there.
            let cap = el.count.min(src.room(min_size));
            frame.positions.reserve_exact(cap);
            if layout.vel.is_some() {
                frame.velocities = Some(Vec::with_capacity(cap));
            }
            if layout.id.is_some() {
                frame.ids = Some(Vec::with_capacity(cap));
            }
        } else if el.props.is_empty() && el.count > 0 {
            continue; // an element without properties has no data
        }
        row.resize(el.props.len(), 0.0);
        for index in 0..el.count {
            for (k, p) in el.props.iter().enumerate() {
                match *p {
                    Prop::Scalar(_, t) => {
                        row[k] = src.next(t)?.ok_or_else(|| truncated(index))?;
                    }
                    Prop::List(_, ct, it) => {
                        let len = src.next(ct)?.ok_or_else(|| truncated(index))?;
                        if !(len >= 0.0 && len <= u32::MAX as f64) {
                            return Err(PlyError::BadListLength {
                                element: el.name.clone(),
                                index,
                                len,
                            });
                        }
                        for _ in 0..len as usize {
                            src.next(it)?.ok_or_else(|| truncated(index))?;
                        }
                    }
                }
            }
            if is_vertex {
                let v3 = |i: [usize; 3]| [row[i[0]] as f32, row[i[1]] as f32, row[i[2]] as f32];
                frame.positions.push(v3(layout.xyz));
                if let (Some(i), Some(v)) = (layout.vel, frame.velocities.as_mut()) {
                    v.push(v3(i));
                }
                if let (Some(i), Some(ids)) = (layout.id, frame.ids.as_mut()) {
                    let value = row[i];
                    if !(value.is_finite() && value.fract() == 0.0 && value.abs() < 9.0e15) {
                        return Err(PlyError::BadId { index, value });
                    }
                    ids.push(value as i64);
                }
            }
        }
    }
    Ok(frame)
}

/// Parses a whole PLY file held in memory.
pub fn parse_ply(bytes: &[u8]) -> Result<ParticleFrame, PlyError> {
    let h = parse_header(bytes)?;
    let data = &bytes[h.data_start..];
    match h.format {
        Format::Ascii => {
            let text = std::str::from_utf8(data).map_err(|e| PlyError::BadValue {
                line: 0,
                token: format!("non-UTF-8 byte at data offset {}", e.valid_up_to()),
                ty: "ascii value",
            })?;
            let header_lines = bytes[..h.data_start]
                .iter()
                .filter(|&&b| b == b'\n')
                .count();
            let mut src = Ascii {
                text,
                pos: 0,
                line: header_lines + 1,
            };
            let f = read_elements(&h, &mut src)?;
            // Trailing text other than whitespace is a count that does not match the data.
            if let Some(tok) = text[src.pos..].split_ascii_whitespace().next() {
                return Err(PlyError::BadValue {
                    line: src.line,
                    token: format!("{tok} (data after the last element)"),
                    ty: "end of file",
                });
            }
            Ok(f)
        }
        Format::BinaryLe | Format::BinaryBe => {
            let mut src = Binary {
                b: data,
                pos: 0,
                be: h.format == Format::BinaryBe,
            };
            let f = read_elements(&h, &mut src)?;
            if src.pos != data.len() {
                return Err(PlyError::TrailingBytes(data.len() - src.pos));
            }
            Ok(f)
        }
    }
}

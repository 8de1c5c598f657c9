//! A small PLY reader for the vertex element of `fluid_NNNN.ply` and `diffuse_NNNN.ply`
//! (and other solvers' files): ASCII, binary little or big endian; any scalar type; list
//! properties and elements before `vertex` are skipped. Errors name the file.

use crate::RenderError;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn read(self, b: &[u8], le: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if le {
                    <$t>::from_le_bytes(a)
                } else {
                    <$t>::from_be_bytes(a)
                }) as f64
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => get!(i16, 2),
            Scalar::U16 => get!(u16, 2),
            Scalar::I32 => get!(i32, 4),
            Scalar::U32 => get!(u32, 4),
            Scalar::F32 => get!(f32, 4),
            Scalar::F64 => get!(f64, 8),
        }
    }
}

#[derive(Clone, Debug)]
struct Property {
    name: String,
    ty: Scalar,
    list_count: Option<Scalar>,
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

/// The vertices of a PLY file: the requested properties per vertex, in request order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Vertices {
    /// Number of vertices.
    pub count: usize,
    /// `values[v * names.len() + k]`: property `k` of vertex `v` (NaN when the file has no
    /// such property).
    pub values: Vec<f64>,
    /// Which requested properties the file has.
    pub present: Vec<bool>,
}

/// Reads the properties `names` of every vertex of the PLY file `path`.
pub fn read_vertices(path: &Path, names: &[&str]) -> Result<Vertices, RenderError> {
    let data = std::fs::read(path).map_err(|source| RenderError::Io {
        path: path.display().to_string(),
        source,
    })?;
    parse_vertices(&data, names).map_err(|msg| RenderError::Input {
        path: path.display().to_string(),
        msg,
    })
}

/// [`read_vertices`] over bytes.
pub fn parse_vertices(data: &[u8], names: &[&str]) -> Result<Vertices, String> {
    let end = find(data, b"end_header").ok_or("not a PLY file (no end_header)")?;
    let mut body = end + b"end_header".len();
    if data.get(body) == Some(&b'\r') {
        body += 1;
    }
    if data.get(body) == Some(&b'\n') {
        body += 1;
    }
    let header = std::str::from_utf8(&data[..end]).map_err(|_| "header is not text")?;
    let mut lines = header.lines().map(str::trim);
    if lines.next() != Some("ply") {
        return Err("not a PLY file (no `ply` magic)".into());
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for l in lines {
        let w: Vec<&str> = l.split_whitespace().collect();
        match w.as_slice() {
            ["format", f, _] => format = Some(f.to_string()),
            ["element", n, c] => elements.push(Element {
                name: n.to_string(),
                count: c.parse().map_err(|_| format!("bad element count `{c}`"))?,
                props: Vec::new(),
            }),
            ["property", "list", c, t, n] => {
                let e = elements.last_mut().ok_or("property before any element")?;
                e.props.push(Property {
                    name: n.to_string(),
                    ty: Scalar::parse(t).ok_or_else(|| format!("unknown type `{t}`"))?,
                    list_count: Some(
                        Scalar::parse(c).ok_or_else(|| format!("unknown type `{c}`"))?,
                    ),
                });
            }
            ["property", t, n] => {
                let e = elements.last_mut().ok_or("property before any element")?;
                e.props.push(Property {
                    name: n.to_string(),
                    ty: Scalar::parse(t).ok_or_else(|| format!("unknown type `{t}`"))?,
                    list_count: None,
                });
            }
            _ => {}
        }
    }
    let format = format.ok_or("no format line")?;
    let le = match format.as_str() {
        "ascii" => return ascii(&data[body..], &elements, names),
        "binary_little_endian" => true,
        "binary_big_endian" => false,
        f => return Err(format!("unknown format `{f}`")),
    };
    let mut at = body;
    for e in &elements {
        let fixed = e.props.iter().all(|p| p.list_count.is_none());
        if e.name == "vertex" {
            if !fixed {
                return Err("list properties in `vertex` are not supported".into());
            }
            let stride: usize = e.props.iter().map(|p| p.ty.size()).sum();
            let need = stride
                .checked_mul(e.count)
                .ok_or("vertex count overflows")?;
            if data.len() < at + need {
                return Err(format!(
                    "truncated: {} vertices need {need} bytes, {} there",
                    e.count,
                    data.len() - at
                ));
            }
            let mut offs = Vec::new();
            let mut o = 0;
            for p in &e.props {
                offs.push(o);
                o += p.ty.size();
            }
            let idx: Vec<Option<usize>> = names
                .iter()
                .map(|n| e.props.iter().position(|p| p.name == *n))
                .collect();
            let mut values = Vec::with_capacity(e.count * names.len());
            for v in 0..e.count {
                let rec = &data[at + v * stride..at + (v + 1) * stride];
                for i in &idx {
                    values.push(match i {
                        Some(i) => e.props[*i].ty.read(&rec[offs[*i]..], le),
                        None => f64::NAN,
                    });
                }
            }
            return Ok(Vertices {
                count: e.count,
                values,
                present: idx.iter().map(Option::is_some).collect(),
            });
        }
        // Skip an element before `vertex`.
        for _ in 0..e.count {
            for p in &e.props {
                let n = match p.list_count {
                    Some(c) => {
                        let b = data.get(at..at + c.size()).ok_or("truncated list")?;
                        at += c.size();
                        c.read(b, le) as usize
                    }
                    None => 1,
                };
                at += n * p.ty.size();
            }
        }
        if at > data.len() {
            return Err("truncated".into());
        }
    }
    Err("no `vertex` element".into())
}

fn ascii(body: &[u8], elements: &[Element], names: &[&str]) -> Result<Vertices, String> {
    let text = std::str::from_utf8(body).map_err(|_| "ASCII body is not text")?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    for e in elements {
        if e.name != "vertex" {
            for _ in 0..e.count {
                lines.next().ok_or("truncated")?;
            }
            continue;
        }
        if e.props.iter().any(|p| p.list_count.is_some()) {
            return Err("list properties in `vertex` are not supported".into());
        }
        let idx: Vec<Option<usize>> = names
            .iter()
            .map(|n| e.props.iter().position(|p| p.name == *n))
            .collect();
        let mut values = Vec::with_capacity(e.count * names.len());
        for v in 0..e.count {
            let l = lines
                .next()
                .ok_or_else(|| format!("truncated at vertex {v}"))?;
            let f: Vec<f64> = l
                .split_whitespace()
                .map(|t| {
                    t.parse::<f64>()
                        .map_err(|_| format!("vertex {v}: bad number `{t}`"))
                })
                .collect::<Result<_, _>>()?;
            if f.len() < e.props.len() {
                return Err(format!(
                    "vertex {v}: {} values, {} properties",
                    f.len(),
                    e.props.len()
                ));
            }
            for i in &idx {
                values.push(i.map_or(f64::NAN, |i| f[i]));
            }
        }
        return Ok(Vertices {
            count: e.count,
            values,
            present: idx.iter().map(Option::is_some).collect(),
        });
    }
    Err("no `vertex` element".into())
}

fn find(h: &[u8], n: &[u8]) -> Option<usize> {
    h.windows(n.len()).take(1 << 16).position(|w| w == n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_binary_and_ascii_alike_and_rejects_truncation() {
        let mut bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty uchar class\nend_header\n".to_vec();
        for (p, c) in [([1.0f32, 2.0, 3.0], 1u8), ([4.0, 5.0, 6.0], 2)] {
            for v in p {
                bin.extend_from_slice(&v.to_le_bytes());
            }
            bin.push(c);
        }
        let asc = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty uchar class\nend_header\n1 2 3 1\n4 5 6 2\n";
        let names = ["x", "y", "z", "class", "vx"];
        let a = parse_vertices(&bin, &names).unwrap();
        let b = parse_vertices(asc, &names).unwrap();
        assert_eq!(a.count, 2);
        assert_eq!(a.present, vec![true, true, true, true, false]);
        assert_eq!(a.values[..4], b.values[..4]);
        assert_eq!(a.values[5..9], [4.0, 5.0, 6.0, 2.0]);
        assert!(parse_vertices(&bin[..bin.len() - 3], &names).is_err());
        assert!(parse_vertices(b"garbage", &names).is_err());
    }
}

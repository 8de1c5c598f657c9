//! A strict `.npy` reader: the header is parsed and checked against the file's size
//! before anything is allocated, so a header that claims more data than the file holds
//! (shape 100000×100000 over 64 bytes) is a one-line error, never a 40 GB allocation.
//!
//! Accepted: format versions 1.0, 2.0 and 3.0; `descr` `<f4`, `>f4`, `<f8`, `>f8` (also
//! `=`/`|` for the machine's order); C or Fortran order; any number of dimensions. The
//! data must be exactly `product(shape)·itemsize` bytes after the header. Every error
//! names the file and what is wrong, on one line.

use crate::io::NpyArray;
use ndarray::{ArrayD, IxDyn, ShapeBuilder};
use std::io::Read;
use std::path::Path;

/// The largest header this reader takes (numpy's own limit for version 1.0 is 64 KiB).
pub const MAX_HEADER_BYTES: usize = 1 << 20;

/// Why a `.npy` file was refused.
#[derive(Debug, thiserror::Error)]
pub enum NpyError {
    /// The file could not be opened.
    #[error("cannot open: {0}")]
    Open(std::io::Error),
    /// The file could not be read.
    #[error("cannot read: {0}")]
    Io(#[from] std::io::Error),
    /// Not a `.npy` file, or a header this reader cannot parse.
    #[error("malformed .npy header: {0}")]
    Header(String),
    /// An element type other than float32 or float64.
    #[error("dtype `{0}` is not float32 or float64 (<f4, >f4, <f8, >f8)")]
    Dtype(String),
    /// The header's shape does not match the bytes the file holds.
    #[error("the header's shape {shape:?} ({dtype}) needs {need} bytes of data, but the file holds {have}")]
    Size {
        /// The shape the header claims.
        shape: Vec<usize>,
        /// float32 or float64.
        dtype: &'static str,
        /// Bytes the shape needs (None: more than 2^64).
        need: SizeNeed,
        /// Bytes after the header.
        have: u64,
    },
}

/// Bytes a shape needs, or "more than 2^64".
#[derive(Debug)]
pub struct SizeNeed(pub Option<u64>);

impl std::fmt::Display for SizeNeed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            Some(n) => write!(f, "{n}"),
            None => write!(f, "more than 2^64"),
        }
    }
}

/// What the header says.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyHeader {
    /// 4 (float32) or 8 (float64).
    pub item_size: usize,
    /// Big-endian data.
    pub big_endian: bool,
    /// Fortran (column-major) order.
    pub fortran_order: bool,
    /// The shape.
    pub shape: Vec<usize>,
}

fn bad(msg: impl Into<String>) -> NpyError {
    NpyError::Header(msg.into())
}

/// Parses the magic, the version and the header dict from the start of `bytes`
/// (at least the whole header); returns the header and the data's offset.
pub fn parse_header(bytes: &[u8]) -> Result<(NpyHeader, usize), NpyError> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("not a .npy file (no \\x93NUMPY magic)"));
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(bad("file ends inside the header length"));
            }
            let n = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
            (n as usize, 12)
        }
        v => return Err(bad(format!("unknown format version {v}.{}", bytes[7]))),
    };
    if len > MAX_HEADER_BYTES {
        return Err(bad(format!(
            "header of {len} bytes (at most {MAX_HEADER_BYTES})"
        )));
    }
    let text = bytes
        .get(start..start + len)
        .ok_or_else(|| bad(format!("file ends inside the {len}-byte header")))?;
    let text = std::str::from_utf8(text).map_err(|_| bad("header is not text"))?;
    Ok((parse_dict(text)?, start + len))
}

/// A Python literal as the header uses it.
#[derive(Debug, PartialEq)]
enum Lit {
    Str(String),
    Bool(bool),
    Int(usize),
    Tuple(Vec<Lit>),
}

struct P<'a> {
    s: &'a [u8],
    i: usize,
}

impl P<'_> {
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }
    fn eat(&mut self, c: u8) -> bool {
        self.ws();
        if self.s.get(self.i) == Some(&c) {
            self.i += 1;
            true
        } else {
            false
        }
    }
    fn expect(&mut self, c: u8) -> Result<(), NpyError> {
        if self.eat(c) {
            Ok(())
        } else {
            Err(self.err(&format!("`{}`", c as char)))
        }
    }
    fn err(&self, what: &str) -> NpyError {
        let found = match self.s.get(self.i) {
            Some(&c) if c.is_ascii_graphic() => format!("`{}`", c as char),
            Some(&c) => format!("byte 0x{c:02x}"),
            None => "the end".into(),
        };
        bad(format!(
            "expected {what} at character {} of the header dict, found {found}",
            self.i
        ))
    }
    fn lit(&mut self, depth: u32) -> Result<Lit, NpyError> {
        self.ws();
        match self.s.get(self.i) {
            Some(&q @ (b'\'' | b'"')) => {
                self.i += 1;
                let from = self.i;
                while self.i < self.s.len() && self.s[self.i] != q {
                    self.i += 1;
                }
                if self.i == self.s.len() {
                    return Err(bad("unterminated string in the header dict"));
                }
                let v = String::from_utf8_lossy(&self.s[from..self.i]).into_owned();
                self.i += 1;
                Ok(Lit::Str(v))
            }
            Some(b'(') if depth < 2 => {
                self.i += 1;
                let mut v = Vec::new();
                loop {
                    if self.eat(b')') {
                        return Ok(Lit::Tuple(v));
                    }
                    v.push(self.lit(depth + 1)?);
                    if !self.eat(b',') {
                        self.expect(b')')?;
                        return Ok(Lit::Tuple(v));
                    }
                }
            }
            Some(c) if c.is_ascii_digit() => {
                let from = self.i;
                while self.i < self.s.len() && self.s[self.i].is_ascii_digit() {
                    self.i += 1;
                }
                // Python 2 headers may write `10L`.
                if self.s.get(self.i) == Some(&b'L') {
                    self.i += 1;
                }
                let t = std::str::from_utf8(&self.s[from..self.i]).unwrap_or("");
                t.trim_end_matches('L')
                    .parse()
                    .map(Lit::Int)
                    .map_err(|_| bad(format!("dimension {t} is too large")))
            }
            _ if self.s[self.i..].starts_with(b"True") => {
                self.i += 4;
                Ok(Lit::Bool(true))
            }
            _ if self.s[self.i..].starts_with(b"False") => {
                self.i += 5;
                Ok(Lit::Bool(false))
            }
            _ => Err(self.err("a string, a number, True, False or a tuple")),
        }
    }
}

fn parse_dict(text: &str) -> Result<NpyHeader, NpyError> {
    let mut p = P {
        s: text.as_bytes(),
        i: 0,
    };
    p.expect(b'{')?;
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    loop {
        if p.eat(b'}') {
            break;
        }
        let key = match p.lit(0)? {
            Lit::Str(k) => k,
            _ => return Err(bad("a key of the header dict is not a string")),
        };
        p.expect(b':')?;
        let v = p.lit(0)?;
        match (key.as_str(), v) {
            ("descr", Lit::Str(s)) => descr = Some(s),
            ("fortran_order", Lit::Bool(b)) => fortran = Some(b),
            ("shape", Lit::Tuple(t)) => {
                let dims = t
                    .into_iter()
                    .map(|d| match d {
                        Lit::Int(n) => Ok(n),
                        _ => Err(bad("shape holds something other than integers")),
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                shape = Some(dims);
            }
            ("descr" | "fortran_order" | "shape", v) => {
                return Err(bad(format!("`{key}` has the wrong type ({v:?})")))
            }
            (other, _) => return Err(bad(format!("unknown key `{other}`"))),
        }
        if !p.eat(b',') {
            p.expect(b'}')?;
            break;
        }
    }
    p.ws();
    if p.i != p.s.len() {
        return Err(p.err("the end of the header after `}`"));
    }
    let descr = descr.ok_or_else(|| bad("no `descr` key"))?;
    let fortran_order = fortran.ok_or_else(|| bad("no `fortran_order` key"))?;
    let shape = shape.ok_or_else(|| bad("no `shape` key"))?;
    let (big_endian, item_size) = match descr.as_str() {
        "<f4" => (false, 4),
        ">f4" => (true, 4),
        "=f4" | "|f4" | "f4" => (cfg!(target_endian = "big"), 4),
        "<f8" => (false, 8),
        ">f8" => (true, 8),
        "=f8" | "|f8" | "f8" => (cfg!(target_endian = "big"), 8),
        _ => return Err(NpyError::Dtype(descr.chars().take(40).collect())),
    };
    Ok(NpyHeader {
        item_size,
        big_endian,
        fortran_order,
        shape,
    })
}

/// Reads a float32 or float64 `.npy` file: the header first, checked against the file
/// size; then exactly the data it announces.
pub fn read(path: &Path) -> Result<NpyArray, NpyError> {
    let mut f = std::fs::File::open(path).map_err(NpyError::Open)?;
    let size = f.metadata()?.len();
    // The header: the magic, the length, then at most MAX_HEADER_BYTES.
    let mut head = Vec::new();
    (&mut f)
        .take((12 + MAX_HEADER_BYTES) as u64)
        .read_to_end(&mut head)?;
    let (h, offset) = parse_header(&head)?;
    let have = size.saturating_sub(offset as u64);
    let need = h
        .shape
        .iter()
        .try_fold(h.item_size as u64, |a, &d| a.checked_mul(d as u64));
    let dtype = if h.item_size == 4 {
        "float32"
    } else {
        "float64"
    };
    if need != Some(have) {
        return Err(NpyError::Size {
            shape: h.shape,
            dtype,
            need: SizeNeed(need),
            have,
        });
    }
    // `need` equals the file's remaining size: this allocation is what the input holds.
    let mut data = head.split_off(offset.min(head.len()));
    data.reserve_exact((have as usize).saturating_sub(data.len()));
    f.read_to_end(&mut data)?;
    if data.len() as u64 != have {
        return Err(bad("the file changed while it was read"));
    }
    let shape = IxDyn(&h.shape).set_f(h.fortran_order);
    let wrong = |e: ndarray::ShapeError| bad(format!("shape {:?}: {e}", h.shape));
    let be = h.big_endian;
    Ok(if h.item_size == 4 {
        let v: Vec<f32> = data
            .chunks_exact(4)
            .map(|c| {
                let b = [c[0], c[1], c[2], c[3]];
                if be {
                    f32::from_be_bytes(b)
                } else {
                    f32::from_le_bytes(b)
                }
            })
            .collect();
        drop(data);
        let a = ArrayD::from_shape_vec(shape, v).map_err(wrong)?;
        NpyArray::F32(a.as_standard_layout().into_owned())
    } else {
        let v: Vec<f64> = data
            .chunks_exact(8)
            .map(|c| {
                let b = [c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]];
                if be {
                    f64::from_be_bytes(b)
                } else {
                    f64::from_le_bytes(b)
                }
            })
            .collect();
        drop(data);
        let a = ArrayD::from_shape_vec(shape, v).map_err(wrong)?;
        NpyArray::F64(a.as_standard_layout().into_owned())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(header: &str, data: &[u8]) -> Vec<u8> {
        let mut h = header.to_string();
        while !(10 + h.len() + 1).is_multiple_of(64) {
            h.push(' ');
        }
        h.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(h.len() as u16).to_le_bytes());
        b.extend_from_slice(h.as_bytes());
        b.extend_from_slice(data);
        b
    }

    fn read_bytes(b: &[u8]) -> Result<NpyArray, NpyError> {
        let t = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(t.path(), b).unwrap();
        read(t.path())
    }

    #[test]
    fn reads_both_orders_and_both_byte_orders() {
        let v: Vec<u8> = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0]
            .iter()
            .flat_map(|x| x.to_be_bytes())
            .collect();
        let b = file(
            "{'descr': '>f4', 'fortran_order': True, 'shape': (2, 3), }",
            &v,
        );
        let NpyArray::F32(a) = read_bytes(&b).unwrap() else {
            panic!("float32 expected")
        };
        assert_eq!(a.shape(), &[2, 3]);
        // Column-major: the first column is 1, 2.
        assert_eq!(
            a.iter().copied().collect::<Vec<_>>(),
            [1.0, 3.0, 5.0, 2.0, 4.0, 6.0]
        );
        let v: Vec<u8> = [7.0f64].iter().flat_map(|x| x.to_le_bytes()).collect();
        let b = file("{'descr':'<f8','fortran_order':False,'shape':(1,)}", &v);
        assert_eq!(read_bytes(&b).unwrap().to_f32(), [7.0]);
        let b = file(
            "{'descr': '<f4', 'fortran_order': False, 'shape': ()}",
            &v[..4],
        );
        assert_eq!(read_bytes(&b).unwrap().shape(), &[] as &[usize]);
    }

    #[test]
    fn a_header_claiming_more_than_the_file_holds_is_refused_before_allocating() {
        let b = file(
            "{'descr': '<f4', 'fortran_order': False, 'shape': (100000, 100000), }",
            &[0; 64],
        );
        let e = read_bytes(&b).unwrap_err().to_string();
        assert!(
            e.contains("40000000000 bytes") && e.contains("holds 64"),
            "{e}"
        );
        let b = file(
            "{'descr': '<f8', 'fortran_order': False, 'shape': (4294967296, 4294967296, 8), }",
            &[],
        );
        let e = read_bytes(&b).unwrap_err().to_string();
        assert!(e.contains("more than 2^64"), "{e}");
        // Trailing bytes are refused too.
        let b = file(
            "{'descr': '<f4', 'fortran_order': False, 'shape': (1,)}",
            &[0; 8],
        );
        assert!(matches!(read_bytes(&b), Err(NpyError::Size { .. })));
    }

    #[test]
    fn malformed_headers_are_one_line_errors() {
        for h in [
            "{'descr': '<f4', 'fortran_order': False, 'shape': (4, 4), 'x':",
            "{'descr': '<f4', 'fortran_order': False}",
            "{'descr': '<f4', 'fortran_order': 1, 'shape': (4,)}",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (4, -1)}",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999999,)}",
            "['descr']",
            "{'descr': '<f4', 'fortran_order': False, 'shape': ((((1,),),),)}",
            "{'descr': '<i4', 'fortran_order': False, 'shape': (1,)}",
        ] {
            let e = read_bytes(&file(h, &[0; 4])).unwrap_err().to_string();
            assert_eq!(e.lines().count(), 1, "{h}: {e}");
        }
        for b in [
            &b"\x93NUMPY"[..],
            b"PK\x03\x04 not npy",
            b"\x93NUMPY\x09\x00\x10\x00",
        ] {
            let e = read_bytes(b).unwrap_err().to_string();
            assert!(e.starts_with("malformed .npy header"), "{e}");
        }
    }
}

//! Rows of numbers (one sample each, its time in seconds in column 0) to MCAP message records
//! (mcap.dev/spec: opcode 0x05) whose data is one compact JSON object per row, as the flight
//! log's JSON-schema channels carry them. Non-finite numbers become `null` (valid JSON, as
//! orjson writes them on the other topics); a row's log and publish time is its sample time in
//! ns (0 for a time that is not finite or not in (0, 1e9) s, as racer/flight/log.py's `_ns`).

/// How one JSON field is read from a row.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Kind {
    /// One number, `null` when not finite.
    Number,
    /// An array of `len` numbers.
    Array(usize),
    /// `true` when the number is not 0 (NaN is false).
    Bool,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    pub key: String,
    pub column: usize,
    pub kind: Kind,
}

impl Field {
    fn width(&self) -> usize {
        match self.kind {
            Kind::Array(n) => n,
            _ => 1,
        }
    }
}

#[derive(Debug, PartialEq, Eq)]
pub enum LayoutError {
    /// A field reads past the row.
    PastRow { key: String, width: usize },
    /// A key that JSON would need escaped.
    BadKey(String),
}

impl std::fmt::Display for LayoutError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LayoutError::PastRow { key, width } => write!(f, "field {key} reads past a row of {width} columns"),
            LayoutError::BadKey(k) => write!(f, "field key {k:?} must be plain ASCII letters, digits and _"),
        }
    }
}

/// A checked layout for rows of `width` numbers.
#[derive(Debug, Clone)]
pub struct Layout {
    fields: Vec<Field>,
    width: usize,
}

impl Layout {
    pub fn new(fields: Vec<Field>, width: usize) -> Result<Self, LayoutError> {
        for f in &fields {
            if f.key.is_empty() || !f.key.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_') {
                return Err(LayoutError::BadKey(f.key.clone()));
            }
            if f.column + f.width() > width {
                return Err(LayoutError::PastRow { key: f.key.clone(), width });
            }
        }
        Ok(Layout { fields, width })
    }

    pub fn width(&self) -> usize {
        self.width
    }
}

/// Log time in ns of a sample time in s.
pub fn log_time_ns(t_s: f64) -> u64 {
    if t_s.is_finite() && t_s > 0.0 && t_s < 1e9 {
        (t_s * 1e9 + 0.5) as u64
    } else {
        0
    }
}

fn number(out: &mut String, buf: &mut ryu::Buffer, x: f64) {
    if x.is_finite() {
        // the shortest text that reads back to the same f64 (ryu: a tenth of core::fmt's time)
        out.push_str(buf.format_finite(x));
    } else {
        out.push_str("null");
    }
}

/// The JSON object of one row, appended to `out`.
pub fn row_json(layout: &Layout, row: &[f64], out: &mut String) {
    let mut buf = ryu::Buffer::new();
    out.push('{');
    for (i, f) in layout.fields.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        out.push('"');
        out.push_str(&f.key);
        out.push_str("\":");
        match f.kind {
            Kind::Number => number(out, &mut buf, row[f.column]),
            Kind::Bool => out.push_str(if row[f.column] != 0.0 && !row[f.column].is_nan() { "true" } else { "false" }),
            Kind::Array(n) => {
                out.push('[');
                for (j, &x) in row[f.column..f.column + n].iter().enumerate() {
                    if j > 0 {
                        out.push(',');
                    }
                    number(out, &mut buf, x);
                }
                out.push(']');
            }
        }
    }
    out.push('}');
}

/// MCAP message records of every row (`rows` is row-major, `layout.width()` numbers a row,
/// a partial row at the end ignored) on `channel_id`, sequence numbers from `first_sequence`,
/// appended to `out`; returns for each record its log time and its offset in `out`.
pub fn message_records(layout: &Layout, rows: &[f64], channel_id: u16, first_sequence: u32, out: &mut Vec<u8>) -> Vec<(u64, u64)> {
    let mut index = Vec::with_capacity(rows.len() / layout.width.max(1));
    let mut json = String::with_capacity(256);
    for (k, row) in rows.chunks_exact(layout.width.max(1)).enumerate() {
        json.clear();
        row_json(layout, row, &mut json);
        let t = log_time_ns(row[0]);
        index.push((t, out.len() as u64));
        out.push(0x05);
        out.extend_from_slice(&((2 + 4 + 8 + 8 + json.len()) as u64).to_le_bytes());
        out.extend_from_slice(&channel_id.to_le_bytes());
        out.extend_from_slice(&first_sequence.wrapping_add(k as u32).to_le_bytes());
        out.extend_from_slice(&t.to_le_bytes());
        out.extend_from_slice(&t.to_le_bytes());
        out.extend_from_slice(json.as_bytes());
    }
    index
}

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Standard base64 (RFC 4648, with padding) of `data`: how JSON carries an image's bytes.
pub fn base64(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len().div_ceil(3) * 4);
    let mut chunks = data.chunks_exact(3);
    for c in &mut chunks {
        let n = (u32::from(c[0]) << 16) | (u32::from(c[1]) << 8) | u32::from(c[2]);
        out.extend_from_slice(&[B64[(n >> 18) as usize & 63], B64[(n >> 12) as usize & 63], B64[(n >> 6) as usize & 63], B64[n as usize & 63]]);
    }
    match *chunks.remainder() {
        [a] => {
            let n = u32::from(a) << 16;
            out.extend_from_slice(&[B64[(n >> 18) as usize & 63], B64[(n >> 12) as usize & 63], b'=', b'=']);
        }
        [a, b] => {
            let n = (u32::from(a) << 16) | (u32::from(b) << 8);
            out.extend_from_slice(&[B64[(n >> 18) as usize & 63], B64[(n >> 12) as usize & 63], B64[(n >> 6) as usize & 63], b'=']);
        }
        _ => {}
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn imu() -> Layout {
        Layout::new(
            vec![
                Field { key: "t_s".into(), column: 0, kind: Kind::Number },
                Field { key: "accel".into(), column: 1, kind: Kind::Array(3) },
                Field { key: "ok".into(), column: 4, kind: Kind::Bool },
            ],
            5,
        )
        .unwrap()
    }

    #[test]
    fn a_row_is_compact_json_with_null_for_non_finite_numbers() {
        let mut s = String::new();
        row_json(&imu(), &[0.25, 1.0, f64::NAN, -1e-20, 1.0], &mut s);
        assert_eq!(s, r#"{"t_s":0.25,"accel":[1.0,null,-1e-20],"ok":true}"#);
        s.clear();
        row_json(&imu(), &[f64::INFINITY, 0.1, 2.5e300, 3.0, f64::NAN], &mut s);
        assert_eq!(s, r#"{"t_s":null,"accel":[0.1,2.5e300,3.0],"ok":false}"#);
    }

    #[test]
    fn records_carry_length_channel_sequence_and_time() {
        let mut out = vec![9u8; 3];
        let idx = message_records(&imu(), &[0.5, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0], 7, 41, &mut out);
        assert_eq!(idx[0], (500_000_000, 3));
        assert_eq!(idx[1].0, 0); // a negative time logs at 0
        let r = &out[3..idx[1].1 as usize];
        assert_eq!(r[0], 0x05);
        let len = u64::from_le_bytes(r[1..9].try_into().unwrap()) as usize;
        assert_eq!(len + 9, r.len());
        assert_eq!(u16::from_le_bytes(r[9..11].try_into().unwrap()), 7);
        assert_eq!(u32::from_le_bytes(r[11..15].try_into().unwrap()), 41);
        assert_eq!(u64::from_le_bytes(r[15..23].try_into().unwrap()), 500_000_000);
        assert_eq!(&r[31..], br#"{"t_s":0.5,"accel":[0.0,0.0,0.0],"ok":false}"#);
    }

    #[test]
    fn base64_is_rfc_4648_with_padding() {
        for (raw, enc) in [("", ""), ("f", "Zg=="), ("fo", "Zm8="), ("foo", "Zm9v"), ("foob", "Zm9vYg=="), ("fooba", "Zm9vYmE="), ("foobar", "Zm9vYmFy")] {
            assert_eq!(base64(raw.as_bytes()), enc.as_bytes());
        }
        assert_eq!(base64(&[0xff, 0xfe, 0x00]), b"//4A");
    }

    #[test]
    fn layouts_that_read_past_the_row_or_need_escaping_are_refused() {
        let past = Layout::new(vec![Field { key: "a".into(), column: 2, kind: Kind::Array(3) }], 4);
        assert!(matches!(past, Err(LayoutError::PastRow { .. })));
        assert!(matches!(Layout::new(vec![Field { key: "a\"b".into(), column: 0, kind: Kind::Number }], 1), Err(LayoutError::BadKey(_))));
    }
}

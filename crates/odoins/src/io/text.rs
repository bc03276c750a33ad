//! Delimited text, line by line, with every length bounded: the reader never holds
//! more than [`MAX_LINE_BYTES`] of a line, whatever the input (`/dev/zero`, a file
//! without a newline), and a number field longer than [`MAX_FIELD_BYTES`] is refused.

use std::io::Read;

use super::{Delimiter, IoError};

/// The longest line accepted (bytes, without its line end).
pub const MAX_LINE_BYTES: usize = 16 * 1024;
/// The longest number field accepted (bytes, after trimming blanks and quotes).
pub const MAX_FIELD_BYTES: usize = 64;
/// Text from the input quoted in a message is cut to this many characters.
pub const QUOTE_CHARS: usize = 40;

/// `text` cut to [`QUOTE_CHARS`] characters (with "…" when cut), for messages.
pub fn shorten(text: &str) -> String {
    let mut it = text.chars();
    let head: String = it.by_ref().take(QUOTE_CHARS).collect();
    if it.next().is_some() {
        format!("{head}…")
    } else {
        head
    }
}

/// `t` as a number by the grammar of `str::parse::<f64>`, correctly rounded (so the
/// same `f64`): fast-float2 first, straight from the bytes; what it refuses goes to
/// `str::parse`, which decides (the unit test holds the two to the same answers).
fn parse_f64(t: &[u8]) -> Option<f64> {
    match fast_float2::parse::<f64, _>(t) {
        Ok(v) => Some(v),
        Err(_) => std::str::from_utf8(t).ok()?.parse().ok(),
    }
}

/// Lines of one input, their numbers (1-based), and the fields of each. Lines are
/// split where they lie in the read block (no copy per line); a line that crosses
/// the block's end is moved to its front before the next read.
pub(super) struct Lines<R> {
    reader: R,
    path: String,
    delimiter: Delimiter,
    line: u64,
    /// Bytes read: `block[pos..end]` not yet taken; always longer than a line may be.
    block: Vec<u8>,
    pos: usize,
    end: usize,
    eof: bool,
    /// The current line in `block`.
    cur: (usize, usize),
    /// Field ranges of the current line, relative to its start.
    pub(super) fields: Vec<(usize, usize)>,
}

/// Bytes asked of the reader at a time (at most; the block holds one line more).
const BLOCK_BYTES: usize = 128 * 1024;

impl<R: Read> Lines<R> {
    pub(super) fn new(reader: R, path: &str, delimiter: Delimiter) -> Self {
        Self {
            reader,
            path: path.to_owned(),
            delimiter,
            line: 0,
            block: vec![0; BLOCK_BYTES + MAX_LINE_BYTES + 2],
            pos: 0,
            end: 0,
            eof: false,
            cur: (0, 0),
            fields: Vec::with_capacity(16),
        }
    }

    /// The number of the current line.
    pub(super) fn line(&self) -> u64 {
        self.line
    }

    fn csv_error(&self, message: String) -> IoError {
        IoError::Csv {
            path: self.path.clone(),
            line: self.line,
            message,
        }
    }

    fn too_long(&mut self) -> IoError {
        self.line += 1;
        self.csv_error(format!(
            "line longer than {MAX_LINE_BYTES} bytes (not a text file, or no line ends?)"
        ))
    }

    /// The next raw line (without its `\n`), `None` at the end of the input.
    fn raw_line(&mut self) -> Result<Option<(usize, usize)>, IoError> {
        let mut from = self.pos;
        loop {
            if let Some(i) = memchr::memchr(b'\n', &self.block[from..self.end]) {
                let (s, e) = (self.pos, from + i);
                if e - s > MAX_LINE_BYTES {
                    return Err(self.too_long());
                }
                self.pos = e + 1;
                return Ok(Some((s, e)));
            }
            if self.end - self.pos > MAX_LINE_BYTES {
                return Err(self.too_long());
            }
            if self.eof {
                if self.pos == self.end {
                    return Ok(None);
                }
                let s = self.pos;
                self.pos = self.end;
                return Ok(Some((s, self.end)));
            }
            if self.pos > 0 {
                self.block.copy_within(self.pos..self.end, 0);
                self.end -= self.pos;
                self.pos = 0;
            }
            from = self.end;
            // The unfinished line is at most MAX_LINE_BYTES, so there is room to read.
            let room = (self.block.len() - self.end).min(BLOCK_BYTES);
            let n = loop {
                match self.reader.read(&mut self.block[self.end..self.end + room]) {
                    Ok(n) => break n,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => return Err(IoError::file(&self.path, e)),
                }
            };
            if n == 0 {
                self.eof = true;
            }
            self.end += n;
        }
    }

    fn current(&self) -> &[u8] {
        &self.block[self.cur.0..self.cur.1]
    }

    /// Reads the next line that is not blank and splits it; `false` at the end of the
    /// input. A byte-order mark on line 1 is skipped; UTF-16 is named.
    pub(super) fn next_line(&mut self) -> Result<bool, IoError> {
        if !self.next_unsplit()? {
            return Ok(false);
        }
        self.split()?;
        Ok(true)
    }

    /// [`Self::next_line`] without the split: [`Self::fast_row`] reads most data lines
    /// without one, and [`Self::split`] splits the others.
    pub(super) fn next_unsplit(&mut self) -> Result<bool, IoError> {
        loop {
            let Some((s, mut e)) = self.raw_line()? else {
                return Ok(false);
            };
            self.line += 1;
            if e > s && self.block[e - 1] == b'\r' {
                e -= 1;
            }
            self.cur = (s, e);
            if self.line == 1 {
                match self.current().get(..2) {
                    Some([0xFF, 0xFE]) | Some([0xFE, 0xFF]) => {
                        return Err(self.csv_error(
                            "the file is UTF-16 text (byte-order mark); save it as UTF-8 or ASCII"
                                .to_owned(),
                        ));
                    }
                    _ => {}
                }
                if self.current().starts_with(b"\xEF\xBB\xBF") {
                    self.cur.0 += 3;
                }
            }
            if self.current().iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            if memchr::memchr(0, self.current()).is_some() {
                return Err(self.csv_error(
                    "a NUL byte: a binary file, or UTF-16 text without a byte-order mark?"
                        .to_owned(),
                ));
            }
            return Ok(true);
        }
    }

    /// The numbers of the current line in one pass, without splitting it, when every
    /// field is plain: `slots[j]` is where field `j`'s number goes (`None`: the field
    /// is skipped), and there are exactly `slots.len()` fields. `false` (and `out`
    /// partly written) when a field is not a plain number right between delimiters
    /// (blanks, quotes, too long, not finite, not a number) or the count differs:
    /// then the caller splits the line and reads it field by field, which accepts or
    /// names the error as always. A plain field is parsed by the same parser as
    /// [`Self::number`] on the same bytes (`fast_float2::parse` is `parse_partial`
    /// consuming all), so the value is the same `f64`.
    pub(super) fn fast_row(&self, slots: &[Option<usize>], out: &mut [f64]) -> bool {
        if self.delimiter == Delimiter::Whitespace {
            return false;
        }
        let d = self.delimiter.byte();
        let b = self.current();
        let mut i = 0;
        for (j, slot) in slots.iter().enumerate() {
            if j > 0 {
                if b.get(i) != Some(&d) {
                    return false;
                }
                i += 1;
            }
            let rest = &b[i..];
            match slot {
                Some(k) => {
                    if rest
                        .first()
                        .is_none_or(|c| c.is_ascii_whitespace() || *c == b'"')
                    {
                        return false;
                    }
                    let Ok((v, n)) = fast_float2::parse_partial::<f64, _>(rest) else {
                        return false;
                    };
                    if n > MAX_FIELD_BYTES || !v.is_finite() {
                        return false;
                    }
                    out[*k] = v;
                    i += n;
                }
                None => match memchr::memchr2(d, b'"', rest) {
                    Some(n) if rest[n] == b'"' => return false,
                    Some(n) => i += n,
                    None => i = b.len(),
                },
            }
        }
        i == b.len()
    }

    /// Splits the current line into [`Self::fields`].
    pub(super) fn split(&mut self) -> Result<(), IoError> {
        self.fields.clear();
        let b = &self.block[self.cur.0..self.cur.1];
        let n = b.len();
        if self.delimiter == Delimiter::Whitespace {
            let mut i = 0;
            while i < n {
                while i < n && b[i].is_ascii_whitespace() {
                    i += 1;
                }
                let s = i;
                while i < n && !b[i].is_ascii_whitespace() {
                    i += 1;
                }
                if s < i {
                    self.fields.push((s, i));
                }
            }
            return Ok(());
        }
        let d = self.delimiter.byte();
        let mut i = 0;
        loop {
            let s = i;
            let mut quoted = false;
            // The next delimiter or quote; a quote skips to its closing one.
            while let Some(j) = memchr::memchr2(d, b'"', &b[i..]) {
                i += j;
                if b[i] == d {
                    break;
                }
                i += 1;
                match memchr::memchr(b'"', &b[i..]) {
                    Some(k) => i += k + 1,
                    None => {
                        quoted = true;
                        i = n;
                    }
                }
            }
            if i < n && b[i] != d {
                i = n;
            }
            if quoted {
                return Err(self.csv_error(
                    "a quoted field is not closed on its line (fields may not span lines)"
                        .to_owned(),
                ));
            }
            self.fields.push((s, i));
            if i >= n {
                return Ok(());
            }
            i += 1;
        }
    }

    /// Field `i` of the current line as text: blanks around it and one pair of
    /// enclosing quotes removed (`""` inside stays).
    pub(super) fn text(&self, i: usize) -> &[u8] {
        let (s, e) = self.fields[i];
        let f = self.current()[s..e].trim_ascii();
        match f {
            [b'"', inner @ .., b'"'] => inner.trim_ascii(),
            _ => f,
        }
    }

    /// The header names (UTF-8).
    pub(super) fn names(&self) -> Result<Vec<String>, IoError> {
        (0..self.fields.len())
            .map(|i| {
                std::str::from_utf8(self.text(i))
                    .map(str::to_owned)
                    .map_err(|_| self.csv_error("the header is not UTF-8 text".to_owned()))
            })
            .collect()
    }

    /// Field `i` as a finite number; `field` names the column in messages.
    pub(super) fn number(&self, i: usize, field: &str) -> Result<f64, IoError> {
        let t = self.text(i);
        let bad = || IoError::NotANumber {
            path: self.path.clone(),
            line: self.line,
            field: field.to_owned(),
            text: shorten(&String::from_utf8_lossy(t)),
        };
        if t.len() > MAX_FIELD_BYTES {
            return Err(bad());
        }
        let v = parse_f64(t).ok_or_else(bad)?;
        if !v.is_finite() {
            return Err(IoError::NotFinite {
                path: self.path.clone(),
                line: self.line,
                field: field.to_owned(),
                value: v,
            });
        }
        Ok(v)
    }

    /// At least `want` fields (a headerless file whose further columns are ignored).
    pub(super) fn expect_at_least(&self, want: usize) -> Result<(), IoError> {
        if self.fields.len() >= want {
            Ok(())
        } else {
            Err(self.csv_error(format!(
                "found {} fields, need at least {want}",
                self.fields.len()
            )))
        }
    }

    /// The fields expected on every data line.
    pub(super) fn expect_fields(&self, want: usize) -> Result<(), IoError> {
        if self.fields.len() == want {
            Ok(())
        } else {
            Err(self.csv_error(format!(
                "found {} fields, the header has {want}",
                self.fields.len()
            )))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines(text: &[u8], d: Delimiter) -> Lines<&[u8]> {
        Lines::new(text, "f", d)
    }

    #[test]
    fn quotes_blanks_crlf_and_bom_are_read() {
        let mut l = lines(
            b"\xEF\xBB\xBFa,\"b\"\r\n\n 1.5 ,\"+2e1\"\r\n",
            Delimiter::Comma,
        );
        assert!(l.next_line().expect("header"));
        assert_eq!(l.names().expect("utf-8"), ["a", "b"]);
        assert!(l.next_line().expect("row"));
        assert_eq!(l.line(), 3);
        assert_eq!(l.number(0, "a").expect("num"), 1.5);
        assert_eq!(l.number(1, "b").expect("num"), 20.0);
        assert!(!l.next_line().expect("end"));
    }

    #[test]
    fn long_lines_utf16_and_long_fields_are_refused() {
        let long = vec![b'x'; MAX_LINE_BYTES + 1];
        let e = lines(&long, Delimiter::Comma)
            .next_line()
            .expect_err("long");
        assert!(e.to_string().contains("longer than"), "{e}");
        let e = lines(b"\xFF\xFEt\0", Delimiter::Comma).next_line();
        assert!(e.expect_err("utf-16").to_string().contains("UTF-16"));
        let mut l = lines(
            b"1111111111111111111111111111111111111111111111111111111111111111111\n",
            Delimiter::Comma,
        );
        assert!(l.next_line().expect("line"));
        let e = l.number(0, "t").expect_err("too long").to_string();
        assert!(e.contains('…') && e.len() < 200, "{e}");
    }

    /// Hands out at most `n` bytes per read, so lines cross every read's end.
    struct Trickle<'a>(&'a [u8], usize);

    impl Read for Trickle<'_> {
        fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
            let n = self.1.min(out.len()).min(self.0.len());
            out[..n].copy_from_slice(&self.0[..n]);
            self.0 = &self.0[n..];
            Ok(n)
        }
    }

    #[test]
    fn lines_across_reads_and_blocks_come_whole() {
        let mut text = Vec::new();
        for k in 0..40_000u32 {
            text.extend_from_slice(format!("{k},{}.5\r\n", k * 3).as_bytes());
            if k % 1000 == 0 {
                text.extend_from_slice(b"\n  \n");
            }
        }
        text.extend_from_slice(b"7,8");
        for step in [7, 4096, usize::MAX] {
            let mut l = Lines::new(Trickle(&text, step), "f", Delimiter::Comma);
            for k in 0..40_000u32 {
                assert!(l.next_line().expect("row"));
                assert_eq!(l.number(0, "a").expect("a"), f64::from(k));
                assert_eq!(l.number(1, "b").expect("b"), f64::from(k * 3) + 0.5);
            }
            assert!(l.next_line().expect("last line, no line end"));
            assert_eq!(l.number(1, "b").expect("b"), 8.0);
            assert_eq!(l.line(), 40_000 + 2 * 40 + 1);
            assert!(!l.next_line().expect("end"));
        }
        let mut long = b"1,2\n".to_vec();
        long.extend(std::iter::repeat_n(b'9', MAX_LINE_BYTES + 1));
        let mut l = Lines::new(Trickle(&long, 100), "f", Delimiter::Comma);
        assert!(l.next_line().expect("short line"));
        let e = l.next_line().expect_err("long line").to_string();
        assert!(e.contains("longer than") && e.contains('2'), "{e}");
    }

    #[test]
    fn numbers_parse_as_str_parse_does() {
        let cases = [
            "0",
            "-0",
            "+1",
            "1.",
            ".5",
            "+.5",
            "-.5e-3",
            "1e5",
            "1E+05",
            "1e",
            "1e+",
            "e5",
            ".",
            "-",
            "+",
            "+-1",
            "--1",
            "1..2",
            "1e5e5",
            "1.5.",
            "0x10",
            "inf",
            "-Infinity",
            "NaN",
            "1_000",
            "00012.5000",
            "1e400",
            "1e-400",
            "4.9e-324",
            "2.2250738585072014e-308",
            "0.1000000000000000055511151231257827",
            "9007199254740993",
            "1-",
            "1+1",
            "5e-",
            "-4.8400348763759684e-8",
            "infinity",
            "INF",
            "infin",
            "nan(1)",
            "-nan",
            "+inf",
            "infinityx",
            "in",
            "1 ",
            " 1",
            "1\u{0}",
            "١",
            "0.09806097695880113",
            "123456789012345678901234567890",
        ];
        for c in cases {
            let want: Option<f64> = c.parse().ok();
            let got = parse_f64(c.as_bytes());
            assert_eq!(
                got.map(f64::to_bits),
                want.map(f64::to_bits),
                "{c}: {got:?} vs {want:?}"
            );
        }
        // A sweep of decimal strings round-trips bit for bit.
        let mut x = 1.234_567_890_123e-9_f64;
        for _ in 0..20_000 {
            x = (x * 1.618_033_988_749_895 + 1e-7) % 1e9;
            for t in [
                format!("{x}"),
                format!("{x:e}"),
                format!("{:.17e}", -x),
                format!("{x:.3}"),
            ] {
                let want: f64 = t.parse().expect("std");
                assert_eq!(
                    parse_f64(t.as_bytes()).map(f64::to_bits),
                    Some(want.to_bits()),
                    "{t}"
                );
            }
        }
    }

    /// `fast_row` either reads what `split` + `number` read, bit for bit, or declines.
    #[test]
    fn the_one_pass_row_reads_what_the_split_reads_or_declines() {
        let slots = [Some(0), None, Some(1)];
        let cases: [(&[u8], bool); 15] = [
            (b"1.5,x,-2e-3", true),
            (b"0.1000000000000000055511151231257827,q,7", true),
            (b"1,\"q\",7", false),
            (b"1,,2", true),
            (b"1,2,3,", false),
            (b"1,2", false),
            (b" 1,2,3", false),
            (b"1 ,2,3", false),
            (b"\"1\",2,3", false),
            (b"1,\"a,b\",3", false),
            (b"inf,2,3", false),
            (b"1e400,2,3", false),
            (b"1.5x,2,3", false),
            (b",2,3", false),
            (b"1,2,3\r", true),
        ];
        for (text, fast) in cases {
            let mut l = lines(text, Delimiter::Comma);
            assert!(l.next_unsplit().expect("line"));
            let mut out = [f64::NAN; 2];
            assert_eq!(l.fast_row(&slots, &mut out), fast, "{text:?}");
            if fast {
                l.split().expect("split");
                for (k, j) in [(0, 0), (1, 2)] {
                    let want = l.number(j, "f").expect("a number");
                    assert_eq!(out[k].to_bits(), want.to_bits(), "{text:?}");
                }
            }
        }
        let mut l = lines(b"1;2;3\n", Delimiter::Semicolon);
        assert!(l.next_unsplit().expect("line"));
        let mut out = [0.0; 2];
        assert!(l.fast_row(&slots, &mut out) && out == [1.0, 3.0]);
        let mut l = lines(b"1 2 3\n", Delimiter::Whitespace);
        assert!(l.next_unsplit().expect("line"));
        assert!(
            !l.fast_row(&slots, &mut out),
            "blank-delimited lines are split"
        );
    }

    #[test]
    fn whitespace_and_semicolons_delimit() {
        let mut l = lines(b"  1 \t 2   3\n", Delimiter::Whitespace);
        assert!(l.next_line().expect("line"));
        assert_eq!(l.fields.len(), 3);
        let mut l = lines(b"\"a,b\",\"\"\"c\",3,\n", Delimiter::Comma);
        assert!(l.next_line().expect("line"));
        assert_eq!(l.fields, [(0, 5), (6, 11), (12, 13), (14, 14)]);
        let e = lines(b"1,\"2,3\n", Delimiter::Comma).next_line();
        assert!(
            e.expect_err("open quote")
                .to_string()
                .contains("not closed")
        );
        let mut l = lines(b"1;2\n", Delimiter::Semicolon);
        assert!(l.next_line().expect("line"));
        assert_eq!(l.number(1, "b").expect("num"), 2.0);
    }
}

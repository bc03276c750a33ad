//! The one algorithm behind both ways of reading a drive: row sources (a CSV file
//! read with one reused record, or a log already in memory), the validation of a log
//! as it streams by ([`LogScan`]), the layout of the synchronised drive
//! ([`scan_pair`]), and the samples on the uniform grid ([`SampleStream`]), which
//! holds at most a few rows of each file at a time.
//!
//! The batch readers ([`read_imu`](super::read_imu), [`read_odo`](super::read_odo),
//! [`synchronise`](super::synchronise)) run the same code over in-memory sources; the
//! streaming reader ([`DriveFiles`](super::DriveFiles)) runs it over the files, reading
//! them again for each pass.

use std::io::Read;

use odoins_attitude::Vec3;
use odoins_attitude::frame::B;
use odoins_strapdown::ImuIncrement;

use super::median::IntervalMedian;
use super::{
    Columns, DriveLayout, GAP_FACTOR, INC_COLS, ImuAxes, ImuKind, ImuLog, IoError, MAX_RATE_RADPS,
    MAX_SPECIFIC_FORCE_MPS2, MAX_SPEED_MPS, MIN_OVERLAP_SAMPLES, OdoKind, OdoLog, RATE_COLS,
};

/// One data row: its line, its time, and its values (IMU: gyro then accelerometer,
/// already in RFU; odometer: the value in `v[0]`).
#[derive(Debug, Clone, Copy)]
pub(super) struct Row {
    pub(super) line: u64,
    pub(super) t: f64,
    pub(super) v: [f64; 6],
}

/// What a log holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum LogKind {
    Imu(ImuKind),
    Odo(OdoKind),
}

/// Which of the two files a reader is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Which {
    Imu,
    Odo,
}

/// What the header of a log said: its kind, where its columns are, and the names
/// the messages use.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Spec {
    pub(super) path: String,
    pub(super) kind: LogKind,
    /// Header index of the time column, then of each value column.
    idx: [usize; 7],
    /// Number of value columns (6 for an IMU, 1 for an odometer).
    width: usize,
    /// Names of the time column, then of each value column.
    names: Vec<String>,
    /// Fields the magnitude checks name: IMU gyro and accelerometer triples
    /// (`a|b|c`); odometer value column.
    mag_fields: [String; 2],
    axes: ImuAxes,
}

impl Spec {
    fn imu(path: &str, kind: ImuKind, time: &str, idx: [usize; 7], axes: ImuAxes) -> Self {
        let cols = match kind {
            ImuKind::Increments => INC_COLS,
            ImuKind::Rates => RATE_COLS,
        };
        let mut names = vec![time.to_owned()];
        names.extend(cols.iter().map(|s| (*s).to_owned()));
        Self {
            path: path.to_owned(),
            kind: LogKind::Imu(kind),
            idx,
            width: 6,
            names,
            mag_fields: [cols[..3].join("|"), cols[3..].join("|")],
            axes,
        }
    }

    fn odo(path: &str, kind: OdoKind, time: &str, value: &str, idx: [usize; 7]) -> Self {
        Self {
            path: path.to_owned(),
            kind: LogKind::Odo(kind),
            idx,
            width: 1,
            names: vec![time.to_owned(), value.to_owned()],
            mag_fields: [value.to_owned(), String::new()],
            axes: ImuAxes::RFU,
        }
    }

    /// Chooses the columns from a header (the schema of the [module](super) docs).
    fn from_header(
        path: &str,
        names: &[String],
        columns: &Columns,
        axes: ImuAxes,
        which: Which,
    ) -> Result<Self, IoError> {
        let has = |name: &str| names.iter().any(|h| h == name);
        let index = |name: &str, expected: &str| {
            names
                .iter()
                .position(|h| h == name)
                .ok_or_else(|| IoError::MissingColumn {
                    path: path.to_owned(),
                    column: name.to_owned(),
                    expected: expected.to_owned(),
                    found: names.join(","),
                })
        };
        let mut idx = [0usize; 7];
        match which {
            Which::Imu => {
                let expected = format!(
                    "`{}` and either {} or {}",
                    columns.time,
                    INC_COLS.join(","),
                    RATE_COLS.join(",")
                );
                let (kind, cols) = if has(RATE_COLS[0]) && !has(INC_COLS[0]) {
                    (ImuKind::Rates, RATE_COLS)
                } else {
                    (ImuKind::Increments, INC_COLS)
                };
                idx[0] = index(&columns.time, &expected)?;
                for (i, name) in cols.iter().enumerate() {
                    idx[i + 1] = index(name, &expected)?;
                }
                Ok(Self::imu(path, kind, &columns.time, idx, axes))
            }
            Which::Odo => {
                let expected = format!(
                    "`{}` and one of `{}`, `dist_m`, `cum_dist_m`",
                    columns.time, columns.speed
                );
                let (kind, name) = if has(&columns.speed) {
                    (OdoKind::Speed, columns.speed.as_str())
                } else if has("dist_m") {
                    (OdoKind::DistanceIncrement, "dist_m")
                } else if has("cum_dist_m") {
                    (OdoKind::Distance, "cum_dist_m")
                } else {
                    (OdoKind::Speed, columns.speed.as_str())
                };
                idx[0] = index(&columns.time, &expected)?;
                idx[1] = index(name, &expected)?;
                Ok(Self::odo(path, kind, &columns.time, name, idx))
            }
        }
    }

    /// The spec of a log already in memory (default column names in messages).
    fn of_imu_log(log: &ImuLog) -> Self {
        Self::imu(
            &log.path,
            log.kind,
            &Columns::default().time,
            [0, 1, 2, 3, 4, 5, 6],
            ImuAxes::RFU,
        )
    }

    fn of_odo_log(log: &OdoLog) -> Self {
        let value = match log.kind {
            OdoKind::Speed => Columns::default().speed,
            OdoKind::DistanceIncrement => "dist_m".to_owned(),
            OdoKind::Distance => "cum_dist_m".to_owned(),
        };
        Self::odo(
            &log.path,
            log.kind,
            &Columns::default().time,
            &value,
            [0, 1, 0, 0, 0, 0, 0],
        )
    }

    pub(super) fn imu_kind(&self) -> Option<ImuKind> {
        match self.kind {
            LogKind::Imu(k) => Some(k),
            LogKind::Odo(_) => None,
        }
    }

    pub(super) fn odo_kind(&self) -> Option<OdoKind> {
        match self.kind {
            LogKind::Odo(k) => Some(k),
            LogKind::Imu(_) => None,
        }
    }
}

/// Which fields a pass parses; the others read as NaN (time) or zero (values).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Fields {
    /// Time and values (validation, resampling).
    All,
    /// The time column only (median narrowing, gap search, overlap rows).
    Time,
    /// The value columns only (rows used unchanged, whose times the scan checked).
    Values,
}

/// A forward-only source of validated-number rows.
pub(super) trait RowSource {
    /// The next row, `None` at the end.
    fn next_row(&mut self) -> Result<Option<Row>, IoError>;
    /// The header's reading.
    fn spec(&self) -> &Spec;
    /// After the last row: where the data rows start, if every row was plain (see
    /// [`PlainStart`]).
    fn plain_start(&self) -> Option<PlainStart> {
        None
    }
}

/// Where the data of a *plain* CSV file starts: every data row one line of unquoted
/// fields ending in one `\n` or `\r` (the last may lack it), no blank lines. The scan's
/// CSV reader proves this (each record's bytes in the file are its fields, its commas
/// and one newline); later passes then split such a file's lines themselves
/// ([`PlainRows`]), which gives the same fields as the CSV reader at a tenth of its
/// cost per byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct PlainStart {
    /// Byte offset of the first data row.
    byte: u64,
    /// Its line.
    line: u64,
    /// Fields per row (the header's).
    columns: usize,
}

/// A log that can be read from its beginning again (one pass per call).
pub(super) trait Rewind {
    /// The rows type of one pass.
    type Rows: RowSource;
    /// Starts a pass parsing `fields` (passes after the first, which validated every
    /// field, parse only what they use).
    fn rows(&self, fields: Fields) -> Result<Self::Rows, IoError>;
}

fn csv_err(path: &str, e: csv::Error) -> IoError {
    let line = e.position().map_or(0, csv::Position::line);
    match e.into_kind() {
        csv::ErrorKind::Io(source) => IoError::file(path, source),
        kind => IoError::Csv {
            path: path.to_owned(),
            line,
            message: csv_kind_message(&kind),
        },
    }
}

fn csv_kind_message(kind: &csv::ErrorKind) -> String {
    match kind {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => format!("{len} fields where the header has {expected_len}"),
        csv::ErrorKind::Utf8 { err, .. } => format!("invalid UTF-8 ({err})"),
        other => format!("{other:?}"),
    }
}

/// Parses one (trimmed) field as a finite number; `text` is the field as `str` when
/// it is known to be UTF-8 (else the bytes are checked here).
#[inline]
pub(super) fn number(
    path: &str,
    field: &str,
    line: u64,
    bytes: &[u8],
    text: Option<&str>,
) -> Result<f64, IoError> {
    let text = text.or_else(|| std::str::from_utf8(bytes).ok());
    match text.and_then(|t| t.parse::<f64>().ok()) {
        Some(value) if value.is_finite() => Ok(value),
        Some(value) => Err(not_finite(path, field, line, value)),
        None => Err(not_a_number(path, field, line, bytes)),
    }
}

#[cold]
fn not_finite(path: &str, field: &str, line: u64, value: f64) -> IoError {
    IoError::NotFinite {
        path: path.to_owned(),
        line,
        field: field.to_owned(),
        value,
    }
}

#[cold]
fn not_a_number(path: &str, field: &str, line: u64, bytes: &[u8]) -> IoError {
    IoError::NotANumber {
        path: path.to_owned(),
        line,
        field: field.to_owned(),
        text: String::from_utf8_lossy(bytes).into_owned(),
    }
}

/// Parses the chosen fields of one record: `all` is the record's bytes, `slot(j)` the
/// byte range in it of the time (`j = 0`) or value column `j`.
#[inline]
fn parse_row(
    spec: &Spec,
    fields: Fields,
    line: u64,
    all: &[u8],
    slot: impl Fn(usize) -> Option<std::ops::Range<usize>>,
) -> Result<Row, IoError> {
    // One UTF-8 check of the record's bytes instead of one per field; a field whose
    // range is not a boundary of that text is checked on its own.
    let text = std::str::from_utf8(all).ok();
    let field = |j: usize| {
        let range = slot(j);
        let bytes = range.clone().map_or(&b""[..], |r| &all[r]).trim_ascii();
        let t = text
            .zip(range)
            .and_then(|(text, r)| text.get(r))
            .map(str::trim_ascii);
        number(&spec.path, &spec.names[j], line, bytes, t)
    };
    let t = if fields == Fields::Values {
        f64::NAN
    } else {
        field(0)?
    };
    let mut v = [0.0; 6];
    if fields != Fields::Time {
        for (j, x) in v.iter_mut().enumerate().take(spec.width) {
            *x = field(j + 1)?;
        }
        if spec.width == 6 {
            let g = spec.axes.to_rfu([v[0], v[1], v[2]]);
            let a = spec.axes.to_rfu([v[3], v[4], v[5]]);
            v = [g[0], g[1], g[2], a[0], a[1], a[2]];
        }
    }
    Ok(Row { line, t, v })
}

/// Tracks whether a CSV file's records are plain (see [`PlainStart`]).
#[derive(Debug, Clone, Copy)]
struct PlainTrack {
    plain: bool,
    first: Option<PlainStart>,
    /// Start byte of the previous record and the bytes it spans if plain.
    prev: Option<(u64, u64)>,
    ended: bool,
}

/// The rows of a CSV file: one reused [`csv::ByteRecord`], fields trimmed in place and
/// parsed from bytes, nothing allocated per row.
pub(super) struct CsvRows<R: Read> {
    rdr: csv::Reader<R>,
    rec: csv::ByteRecord,
    spec: Spec,
    fields: Fields,
    track: PlainTrack,
}

impl<R: Read> CsvRows<R> {
    /// Reads the header and chooses the columns.
    pub(super) fn open(
        reader: R,
        path: &str,
        columns: &Columns,
        axes: ImuAxes,
        which: Which,
        fields: Fields,
    ) -> Result<Self, IoError> {
        // Fields are trimmed here, not by the reader (whose trimming copies every record);
        // the header is trimmed by the reader, once.
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::Headers)
            .buffer_capacity(1 << 16)
            .from_reader(reader);
        let names: Vec<String> = rdr
            .headers()
            .map_err(|e| csv_err(path, e))?
            .iter()
            .map(str::to_owned)
            .collect();
        if names.is_empty() || names.iter().all(String::is_empty) {
            return Err(IoError::Empty {
                path: path.to_owned(),
            });
        }
        let spec = Spec::from_header(path, &names, columns, axes, which)?;
        Ok(Self {
            rdr,
            rec: csv::ByteRecord::new(),
            spec,
            fields,
            track: PlainTrack {
                plain: true,
                first: None,
                prev: None,
                ended: false,
            },
        })
    }
}

impl<R: Read> RowSource for CsvRows<R> {
    fn next_row(&mut self) -> Result<Option<Row>, IoError> {
        loop {
            if !self
                .rdr
                .read_byte_record(&mut self.rec)
                .map_err(|e| csv_err(&self.spec.path, e))?
            {
                let end = self.rdr.position().byte();
                let t = &mut self.track;
                if let Some((start, span)) = t.prev {
                    // The last row may lack its newline.
                    t.plain &= end - start == span || end - start + 1 == span;
                }
                t.ended = true;
                return Ok(None);
            }
            let (line, byte) = self.rec.position().map_or((0, 0), |p| (p.line(), p.byte()));
            let t = &mut self.track;
            if let Some((start, span)) = t.prev {
                t.plain &= byte - start == span;
            } else {
                t.first = Some(PlainStart {
                    byte,
                    line,
                    columns: self.rec.len(),
                });
            }
            // Fields, the commas between them, one newline.
            t.prev = Some((byte, (self.rec.as_slice().len() + self.rec.len()) as u64));
            if self.rec.len() == 1 && self.rec.get(0).is_some_and(|f| f.trim_ascii().is_empty()) {
                t.plain = false;
                continue;
            }
            let rec = &self.rec;
            let s = &self.spec;
            return parse_row(s, self.fields, line, rec.as_slice(), |j| {
                rec.range(s.idx[j])
            })
            .map(Some);
        }
    }

    fn spec(&self) -> &Spec {
        &self.spec
    }

    fn plain_start(&self) -> Option<PlainStart> {
        let t = &self.track;
        t.first.filter(|f| t.plain && t.ended && f.byte > 0)
    }
}

/// The rows of a plain CSV file (see [`PlainStart`]), split into lines and fields here
/// in one scan of each line's bytes: one reused buffer (64 KiB, grown only for a
/// longer line).
pub(super) struct PlainRows {
    file: std::fs::File,
    buf: Vec<u8>,
    lo: usize,
    hi: usize,
    eof: bool,
    line: u64,
    columns: usize,
    /// For each header column, the bit set of the slots (time, values) it fills.
    slots_of: Vec<u8>,
    spec: Spec,
    fields: Fields,
}

type Slots = [Option<std::ops::Range<usize>>; 7];

/// The bytes of `w` equal to `c`, as their high bits (exact: no borrow crosses bytes).
#[inline]
fn eq_mask(w: u64, c: u8) -> u64 {
    const ONES: u64 = 0x0101_0101_0101_0101;
    const LOW7: u64 = 0x7F7F_7F7F_7F7F_7F7F;
    let x = w ^ (ONES * u64::from(c));
    !(((x & LOW7) + LOW7) | x) & !LOW7
}

impl PlainRows {
    fn new(file: std::fs::File, start: PlainStart, spec: Spec, fields: Fields) -> Self {
        let mut slots_of = vec![0u8; start.columns];
        for j in 0..=spec.width {
            if let Some(m) = slots_of.get_mut(spec.idx[j]) {
                *m |= 1 << j;
            }
        }
        Self {
            file,
            buf: vec![0; 1 << 16],
            lo: 0,
            hi: 0,
            eof: false,
            line: start.line,
            columns: start.columns,
            slots_of,
            spec,
            fields,
        }
    }

    fn put(&self, slots: &mut Slots, col: usize, r: std::ops::Range<usize>) {
        let mut m = self.slots_of.get(col).copied().unwrap_or(0);
        while m != 0 {
            let j = m.trailing_zeros() as usize;
            slots[j] = Some(r.clone());
            m &= m - 1;
        }
    }
}

impl RowSource for PlainRows {
    fn next_row(&mut self) -> Result<Option<Row>, IoError> {
        loop {
            let bytes = &self.buf[self.lo..self.hi];
            let mut slots: Slots = Default::default();
            let (mut col, mut from, mut end) = (0usize, 0usize, None);
            // Eight bytes at a time: the delimiters of a word, lowest byte first.
            let mut k = 0usize;
            'line: while end.is_none() && k < bytes.len() {
                let mut m = match bytes.get(k..k + 8) {
                    Some(w) => {
                        let w = u64::from_le_bytes(w.try_into().expect("eight bytes"));
                        eq_mask(w, b',') | eq_mask(w, b'\n') | eq_mask(w, b'\r')
                    }
                    // The tail, byte by byte (as a mask of one byte).
                    None => u64::from(matches!(bytes[k], b',' | b'\n' | b'\r')) << 7,
                };
                while m != 0 {
                    let p = k + (m.trailing_zeros() / 8) as usize;
                    m &= m - 1;
                    if bytes[p] == b',' {
                        self.put(&mut slots, col, from..p);
                        col += 1;
                        from = p + 1;
                    } else {
                        end = Some(p);
                        break 'line;
                    }
                }
                k += if bytes.len() - k >= 8 { 8 } else { 1 };
            }
            let end = match end {
                Some(k) => k,
                None if self.eof && bytes.is_empty() => return Ok(None),
                None if self.eof => bytes.len(),
                None => {
                    // Refill (the partial line moves to the front) and scan it again.
                    self.buf.copy_within(self.lo..self.hi, 0);
                    self.hi -= self.lo;
                    self.lo = 0;
                    if self.hi == self.buf.len() {
                        self.buf.resize(2 * self.buf.len(), 0);
                    }
                    let n = self
                        .file
                        .read(&mut self.buf[self.hi..])
                        .map_err(|e| IoError::file(&self.spec.path, e))?;
                    self.eof = n == 0;
                    self.hi += n;
                    continue;
                }
            };
            self.put(&mut slots, col, from..end);
            if col + 1 != self.columns {
                return Err(IoError::Changed {
                    path: self.spec.path.clone(),
                });
            }
            let (line, a) = (self.line, self.lo);
            self.line += 1;
            self.lo = (a + end + 1).min(self.hi);
            let row = &self.buf[a..a + end];
            return parse_row(&self.spec, self.fields, line, row, |j| slots[j].clone()).map(Some);
        }
    }

    fn spec(&self) -> &Spec {
        &self.spec
    }
}

/// The rows of a file on disk: read by the CSV reader, or, for a later pass over a
/// file its scan found plain, split directly.
pub(super) enum FileRows {
    Csv(Box<CsvRows<std::fs::File>>),
    Plain(Box<PlainRows>),
}

impl RowSource for FileRows {
    #[inline]
    fn next_row(&mut self) -> Result<Option<Row>, IoError> {
        match self {
            Self::Csv(r) => r.next_row(),
            Self::Plain(r) => r.next_row(),
        }
    }

    fn spec(&self) -> &Spec {
        match self {
            Self::Csv(r) => r.spec(),
            Self::Plain(r) => r.spec(),
        }
    }

    fn plain_start(&self) -> Option<PlainStart> {
        match self {
            Self::Csv(r) => r.plain_start(),
            Self::Plain(_) => None,
        }
    }
}

/// A file on disk, opened again for each pass.
pub(super) struct FileSource<'a> {
    pub(super) path: &'a std::path::Path,
    pub(super) columns: &'a Columns,
    pub(super) axes: ImuAxes,
    pub(super) which: Which,
}

impl Rewind for FileSource<'_> {
    type Rows = FileRows;

    fn rows(&self, fields: Fields) -> Result<FileRows, IoError> {
        let name = self.path.display().to_string();
        let file = std::fs::File::open(self.path).map_err(|e| IoError::file(&name, e))?;
        CsvRows::open(file, &name, self.columns, self.axes, self.which, fields)
            .map(|r| FileRows::Csv(Box::new(r)))
    }
}

impl FileSource<'_> {
    /// A pass over a file that `start` says is plain: the header is read again by the
    /// CSV reader (the same columns must be found), the rows are split directly.
    pub(super) fn plain_rows(
        &self,
        fields: Fields,
        start: PlainStart,
    ) -> Result<FileRows, IoError> {
        use std::io::{Seek, SeekFrom};
        let spec = self.rows(fields)?.spec().clone();
        let err = |e| IoError::file(&spec.path, e);
        let mut file = std::fs::File::open(self.path).map_err(err)?;
        // The header's line must still end just before the data.
        let mut before = [0u8; 1];
        file.seek(SeekFrom::Start(start.byte - 1)).map_err(err)?;
        file.read_exact(&mut before).map_err(err)?;
        if before != *b"\n" && before != *b"\r" {
            return Err(IoError::Changed { path: spec.path });
        }
        Ok(FileRows::Plain(Box::new(PlainRows::new(
            file, start, spec, fields,
        ))))
    }
}

/// The columns of a log in memory.
#[derive(Clone, Copy)]
enum MemValues<'a> {
    Imu(&'a [[f64; 3]], &'a [[f64; 3]]),
    Odo(&'a [f64]),
}

/// A log in memory, as a row source.
pub(super) struct MemSource<'a> {
    t: &'a [f64],
    line: &'a [u64],
    values: MemValues<'a>,
    spec: Spec,
}

impl<'a> MemSource<'a> {
    pub(super) fn imu(log: &'a ImuLog, spec: Option<Spec>) -> Self {
        Self {
            t: &log.t_s,
            line: &log.line,
            values: MemValues::Imu(&log.gyro, &log.accel),
            spec: spec.unwrap_or_else(|| Spec::of_imu_log(log)),
        }
    }

    pub(super) fn odo(log: &'a OdoLog, spec: Option<Spec>) -> Self {
        Self {
            t: &log.t_s,
            line: &log.line,
            values: MemValues::Odo(&log.value),
            spec: spec.unwrap_or_else(|| Spec::of_odo_log(log)),
        }
    }
}

/// One pass over a log in memory.
pub(super) struct MemRows<'a> {
    t: &'a [f64],
    line: &'a [u64],
    values: MemValues<'a>,
    k: usize,
    spec: Spec,
}

impl RowSource for MemRows<'_> {
    fn next_row(&mut self) -> Result<Option<Row>, IoError> {
        let k = self.k;
        let Some(&t) = self.t.get(k) else {
            return Ok(None);
        };
        self.k += 1;
        let line = self.line.get(k).copied().unwrap_or(0);
        let v = match self.values {
            MemValues::Imu(g, a) => {
                let (g, a) = (g[k], a[k]);
                [g[0], g[1], g[2], a[0], a[1], a[2]]
            }
            MemValues::Odo(v) => [v[k], 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        Ok(Some(Row { line, t, v }))
    }

    fn spec(&self) -> &Spec {
        &self.spec
    }
}

impl<'a> Rewind for MemSource<'a> {
    type Rows = MemRows<'a>;

    fn rows(&self, _fields: Fields) -> Result<MemRows<'a>, IoError> {
        let n = self.t.len();
        let lengths_agree = match self.values {
            MemValues::Imu(g, a) => g.len() == n && a.len() == n,
            MemValues::Odo(v) => v.len() == n,
        };
        if !lengths_agree || self.line.len() != n {
            return Err(IoError::Changed {
                path: self.spec.path.clone(),
            });
        }
        Ok(MemRows {
            t: self.t,
            line: self.line,
            values: self.values,
            k: 0,
            spec: self.spec.clone(),
        })
    }
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The magnitude check of one row; `prev` is the previous row (`None` for the first,
/// whose interval is taken as `nominal`).
fn magnitude_error(spec: &Spec, row: &Row, prev: Option<&Row>, nominal: f64) -> Option<IoError> {
    let implausible = |field: &str, quantity, value, limit, unit, hint| IoError::Implausible {
        path: spec.path.clone(),
        line: row.line,
        field: field.to_owned(),
        quantity,
        value,
        limit,
        unit,
        hint,
    };
    match spec.kind {
        LogKind::Imu(kind) => {
            let scale = match (kind, prev) {
                (ImuKind::Rates, _) => 1.0,
                (ImuKind::Increments, Some(p)) => 1.0 / (row.t - p.t),
                (ImuKind::Increments, None) => 1.0 / nominal,
            };
            let v = &row.v;
            let (w, f) = (
                norm([v[0], v[1], v[2]]) * scale,
                norm([v[3], v[4], v[5]]) * scale,
            );
            if w > MAX_RATE_RADPS {
                return Some(implausible(
                    &spec.mag_fields[0],
                    "angular rate",
                    w,
                    MAX_RATE_RADPS,
                    "rad/s",
                    "deg/s given as rad/s?",
                ));
            }
            if f > MAX_SPECIFIC_FORCE_MPS2 {
                return Some(implausible(
                    &spec.mag_fields[1],
                    "specific force",
                    f,
                    MAX_SPECIFIC_FORCE_MPS2,
                    "m/s²",
                    "mm/s² or a wrong unit?",
                ));
            }
            None
        }
        LogKind::Odo(kind) => {
            let v = row.v[0];
            let speed = match (kind, prev) {
                (OdoKind::Speed, _) => v.abs(),
                (OdoKind::Distance, Some(p)) => (v - p.v[0]).abs() / (row.t - p.t),
                (OdoKind::DistanceIncrement, Some(p)) => v.abs() / (row.t - p.t),
                (OdoKind::DistanceIncrement, None) => v.abs() / nominal,
                (OdoKind::Distance, None) => 0.0,
            };
            (speed > MAX_SPEED_MPS).then(|| {
                implausible(
                    &spec.mag_fields[0],
                    "speed",
                    speed,
                    MAX_SPEED_MPS,
                    "m/s",
                    "km/h given as m/s?",
                )
            })
        }
    }
}

/// The snap of the module's time-base rule: a rate within 1e-6 of whole hertz is whole.
pub(super) fn snap_interval(dt: f64) -> f64 {
    let rate = 1.0 / dt;
    let whole = rate.round();
    if whole >= 1.0 && (rate - whole).abs() <= 1e-6 * rate {
        1.0 / whole
    } else {
        dt
    }
}

/// The validation of one log as its rows stream by, in the order the checks report:
/// parse errors (by the source, first row first), no rows, the first non-increasing
/// time, too few rows, the first gap, the first implausible magnitude.
pub(super) struct LogScan {
    n: usize,
    first: Option<Row>,
    prev: Option<Row>,
    nonmono: Option<IoError>,
    magnitude: Option<IoError>,
    median: IntervalMedian,
    min_d: f64,
    max_d: f64,
}

/// What a valid log's scan found.
#[derive(Debug, Clone, Copy)]
pub(super) struct Checked {
    pub(super) n: usize,
    pub(super) t_first: f64,
    pub(super) t_last: f64,
    /// The nominal interval (median rule, snapped).
    pub(super) nominal: f64,
    pub(super) min_d: f64,
    pub(super) max_d: f64,
}

impl LogScan {
    pub(super) fn new() -> Self {
        Self {
            n: 0,
            first: None,
            prev: None,
            nonmono: None,
            magnitude: None,
            median: IntervalMedian::new(),
            min_d: f64::INFINITY,
            max_d: 0.0,
        }
    }

    #[inline]
    pub(super) fn push(&mut self, spec: &Spec, row: Row) {
        if let Some(p) = self.prev {
            if row.t <= p.t {
                if self.nonmono.is_none() {
                    self.nonmono = Some(IoError::NonMonotonicTime {
                        path: spec.path.clone(),
                        line: row.line,
                        field: spec.names[0].clone(),
                        prev_s: p.t,
                        next_s: row.t,
                    });
                }
            } else {
                let d = row.t - p.t;
                self.median.push(d);
                self.min_d = self.min_d.min(d);
                self.max_d = self.max_d.max(d);
                if self.magnitude.is_none() {
                    self.magnitude = magnitude_error(spec, &row, Some(&p), f64::NAN);
                }
            }
        } else {
            self.first = Some(row);
        }
        self.prev = Some(row);
        self.n += 1;
    }

    /// The remaining checks; `src` is read again only if the median needs narrowing
    /// passes or to find the line of a gap.
    pub(super) fn finish(self, spec: &Spec, src: &impl Rewind) -> Result<Checked, IoError> {
        let (Some(first), Some(last)) = (self.first, self.prev) else {
            return Err(IoError::NoRows {
                path: spec.path.clone(),
            });
        };
        if let Some(e) = self.nonmono {
            return Err(e);
        }
        let changed = || IoError::Changed {
            path: spec.path.clone(),
        };
        let median = self
            .median
            .finish(&spec.path, |f| {
                let mut rows = src.rows(Fields::Time)?;
                let mut prev: Option<f64> = None;
                while let Some(r) = rows.next_row()? {
                    if let Some(p) = prev.filter(|&p| r.t > p) {
                        f(r.t - p);
                    }
                    prev = Some(r.t);
                }
                Ok(())
            })?
            .ok_or_else(|| IoError::TooFewRows {
                path: spec.path.clone(),
                rows: self.n,
            })?;
        let nominal = snap_interval(median);
        if self.max_d > GAP_FACTOR * nominal {
            let mut rows = src.rows(Fields::Time)?;
            let mut prev: Option<f64> = None;
            while let Some(r) = rows.next_row()? {
                if let Some(p) = prev {
                    let gap = r.t - p;
                    if gap > GAP_FACTOR * nominal {
                        return Err(IoError::Gap {
                            path: spec.path.clone(),
                            line: r.line,
                            field: spec.names[0].clone(),
                            prev_s: p,
                            gap_s: gap,
                            nominal_s: nominal,
                        });
                    }
                }
                prev = Some(r.t);
            }
            return Err(changed());
        }
        if let Some(e) = magnitude_error(spec, &first, None, nominal) {
            return Err(e);
        }
        if let Some(e) = self.magnitude {
            return Err(e);
        }
        Ok(Checked {
            n: self.n,
            t_first: first.t,
            t_last: last.t,
            nominal,
            min_d: self.min_d,
            max_d: self.max_d,
        })
    }
}

/// Validates one log (every check of the module), reading it once, more if needed.
pub(super) fn validate(src: &impl Rewind) -> Result<(Checked, Spec), IoError> {
    let mut rows = src.rows(Fields::All)?;
    let spec = rows.spec().clone();
    let mut scan = LogScan::new();
    while let Some(r) = rows.next_row()? {
        scan.push(&spec, r);
    }
    Ok((scan.finish(&spec, src)?, spec))
}

/// The result of reading one file in the lockstep pass.
struct Side<R> {
    rows: Option<R>,
    spec: Option<Spec>,
    err: Option<IoError>,
    scan: LogScan,
    plain: Option<PlainStart>,
}

impl<R: RowSource> Side<R> {
    fn new(rows: Result<R, IoError>) -> Self {
        match rows {
            Ok(r) => Self {
                spec: Some(r.spec().clone()),
                rows: Some(r),
                err: None,
                scan: LogScan::new(),
                plain: None,
            },
            Err(e) => Self {
                rows: None,
                spec: None,
                err: Some(e),
                scan: LogScan::new(),
                plain: None,
            },
        }
    }

    /// The next row, fed to the scan; a read error ends this side (reported later, in
    /// file order).
    fn step(&mut self) -> Option<Row> {
        let rows = self.rows.as_mut()?;
        match rows.next_row() {
            Ok(Some(r)) => {
                self.scan.push(rows.spec(), r);
                Some(r)
            }
            Ok(None) => {
                self.plain = rows.plain_start();
                self.rows = None;
                None
            }
            Err(e) => {
                self.err = Some(e);
                self.rows = None;
                None
            }
        }
    }

    fn finish(self, src: &impl Rewind) -> Result<(Checked, Spec, Option<PlainStart>), IoError> {
        if let Some(e) = self.err {
            return Err(e);
        }
        let spec = self.spec.expect("a side without an error was opened");
        Ok((self.scan.finish(&spec, src)?, spec, self.plain))
    }
}

/// Reads both logs in lockstep once (again only where [`LogScan::finish`] must),
/// validates them (IMU errors before odometer errors, as the batch readers report
/// them), and lays out the synchronised drive (the module's time-base rule).
pub(super) fn scan_pair(imu: &impl Rewind, odo: &impl Rewind) -> Result<DriveLayout, IoError> {
    let mut a = Side::new(imu.rows(Fields::All));
    // The odometer is opened even when the IMU failed, but its errors come second.
    let mut b = Side::new(odo.rows(Fields::All));
    let mut max_stamp_diff = 0.0f64;
    loop {
        let (ra, rb) = (a.step(), b.step());
        match (ra, rb) {
            (Some(x), Some(y)) => max_stamp_diff = max_stamp_diff.max((y.t - x.t).abs()),
            (None, None) => break,
            _ => {}
        }
    }
    let (ic, ispec, imu_plain) = a.finish(imu)?;
    let (oc, ospec, odo_plain) = b.finish(odo)?;
    let imu_kind = ispec.imu_kind().expect("the IMU side reads an IMU log");
    let odo_kind = ospec
        .odo_kind()
        .expect("the odometer side reads an odometer log");

    let dt = ic.nominal;
    let rate_hz = 1.0 / dt;
    let n = ic.n;
    let tol = 1e-6 * dt;
    // |d − dt| is largest at the extreme intervals (subtraction rounds monotonically).
    let uniform = imu_kind == ImuKind::Increments
        && (ic.min_d - dt).abs() <= tol
        && (ic.max_d - dt).abs() <= tol;
    let imu_start = match imu_kind {
        // Row k integrates over (t_{k-1}, t_k]; the first row's interval is one nominal dt.
        ImuKind::Increments => ic.t_first - dt,
        ImuKind::Rates => ic.t_first,
    };
    let imu_end = ic.t_last;
    // An odometer sampled at the IMU's own epochs covers the IMU's intervals, the first
    // one included (its speed at t_k stands for the interval ending at t_k).
    let same_stamps = uniform && odo_kind == OdoKind::Speed && oc.n == n && max_stamp_diff <= tol;
    let odo_start = if same_stamps {
        imu_start
    } else if odo_kind == OdoKind::DistanceIncrement {
        oc.t_first - oc.nominal
    } else {
        oc.t_first
    };
    let odo_end = oc.t_last;
    let start = imu_start.max(odo_start);
    let end = imu_end.min(odo_end);
    let no_overlap = || IoError::NoOverlap {
        imu_path: ispec.path.clone(),
        imu_start_s: imu_start,
        imu_end_s: imu_end,
        odo_path: ospec.path.clone(),
        odo_start_s: odo_start,
        odo_end_s: odo_end,
    };
    // Timestamps are validated finite, so the span is a number.
    if end - start < MIN_OVERLAP_SAMPLES as f64 * dt {
        return Err(no_overlap());
    }
    let (t0_s, samples, first_row) = if uniform {
        // Rows whose whole interval lies in the overlap, used unchanged. Both conditions
        // hold on a prefix/suffix (times increase), so the ends decide when they can.
        let starts_in = |t: f64| t - dt >= start - tol;
        let ends_in = |t: f64| t <= end + tol;
        let (first, t_first, rows_ending_in) = if starts_in(ic.t_first) && ends_in(ic.t_last) {
            (0, Some(ic.t_first), n)
        } else {
            let mut rows = imu.rows(Fields::Time)?;
            let (mut first, mut t_first, mut ending_in, mut k) = (None, None, 0usize, 0usize);
            while let Some(r) = rows.next_row()? {
                if first.is_none() && starts_in(r.t) {
                    first = Some(k);
                    t_first = Some(r.t);
                }
                if ends_in(r.t) {
                    ending_in = k + 1;
                }
                k += 1;
            }
            (first.unwrap_or(k), t_first, ending_in)
        };
        let count = rows_ending_in.saturating_sub(first);
        (t_first.map_or(start, |t| t - dt), count, first)
    } else {
        (start, ((end - start) / dt).floor() as usize, 0)
    };
    if samples < MIN_OVERLAP_SAMPLES {
        return Err(no_overlap());
    }
    Ok(DriveLayout {
        rate_hz,
        dt_s: dt,
        t0_s,
        samples,
        imu_resampled: !uniform,
        odo_resampled: !same_stamps,
        overlap_s: [start, end],
        imu_kind,
        odo_kind,
        imu_rows: n,
        odo_rows: oc.n,
        first_row,
        odo_nominal_s: oc.nominal,
        imu_plain,
        odo_plain,
        stamps: None,
    })
}

/// A knot of a cumulative integral: time, integrals (per column) from the first
/// knot, and the column values there (for trapezoid-integrated rates).
#[derive(Debug, Clone, Copy)]
struct Knot {
    t: f64,
    cum: [f64; 6],
    rate: [f64; 6],
}

/// How rows become knots.
#[derive(Debug, Clone, Copy, PartialEq)]
enum KnotMode {
    /// Rows are increments over (t_{k−1}, t_k]; a first knot one `offset` before the
    /// first row starts the sum.
    Increment { offset: f64 },
    /// Rows are rates at t_k, integrated by trapezoids.
    Trapezoid,
    /// Rows are the cumulative value itself.
    Value,
}

/// The knots of a log, one row at a time.
struct KnotGen<R> {
    rows: R,
    mode: KnotMode,
    last: Option<Knot>,
    pending: Option<Row>,
}

impl<R: RowSource> KnotGen<R> {
    fn next_knot(&mut self) -> Result<Option<Knot>, IoError> {
        let row = match self.pending.take() {
            Some(r) => r,
            None => match self.rows.next_row()? {
                Some(r) => r,
                None => return Ok(None),
            },
        };
        // The scan proved the times strictly increasing; a later pass that sees
        // otherwise reads a file that changed since.
        if self.last.is_some_and(|p| row.t <= p.t) {
            return Err(changed(&self.rows));
        }
        let knot = match (self.mode, self.last) {
            (KnotMode::Increment { offset }, None) => {
                self.pending = Some(row);
                Knot {
                    t: row.t - offset,
                    cum: [0.0; 6],
                    rate: [0.0; 6],
                }
            }
            (KnotMode::Increment { .. }, Some(p)) => Knot {
                t: row.t,
                cum: std::array::from_fn(|i| p.cum[i] + row.v[i]),
                rate: row.v,
            },
            (KnotMode::Trapezoid, None) => Knot {
                t: row.t,
                cum: [0.0; 6],
                rate: row.v,
            },
            (KnotMode::Trapezoid, Some(p)) => {
                let h = row.t - p.t;
                Knot {
                    t: row.t,
                    cum: std::array::from_fn(|i| p.cum[i] + 0.5 * h * (p.rate[i] + row.v[i])),
                    rate: row.v,
                }
            }
            (KnotMode::Value, _) => Knot {
                t: row.t,
                cum: row.v,
                rate: row.v,
            },
        };
        self.last = Some(knot);
        Ok(Some(knot))
    }
}

/// A cursor over the segments of the knots: the segment `[a, b]` holding the last
/// abscissa asked for (clamped to the ends), and the next knot once read.
struct KnotCursor<R> {
    knots: KnotGen<R>,
    a: Knot,
    b: Knot,
    next: Option<Knot>,
    exhausted: bool,
}

impl<R: RowSource> KnotCursor<R> {
    fn new(mut knots: KnotGen<R>) -> Result<Self, IoError> {
        let changed = |k: &KnotGen<R>| IoError::Changed {
            path: k.rows.spec().path.clone(),
        };
        let a = knots.next_knot()?.ok_or_else(|| changed(&knots))?;
        let b = knots.next_knot()?.ok_or_else(|| changed(&knots))?;
        Ok(Self {
            knots,
            a,
            b,
            next: None,
            exhausted: false,
        })
    }

    /// Moves to the segment holding `x` (which must not decrease between calls) and
    /// returns the weight of `b` in it.
    fn locate(&mut self, x: f64) -> Result<f64, IoError> {
        while self.b.t < x {
            if self.next.is_none() && !self.exhausted {
                self.next = self.knots.next_knot()?;
                self.exhausted = self.next.is_none();
            }
            match self.next.take() {
                Some(k) => {
                    self.a = self.b;
                    self.b = k;
                }
                // The scan put every grid point inside the file's time range (up to
                // rounding); running out of knots before one means the file got shorter.
                None if x > self.b.t + 1e-9 * (1.0 + x.abs()) => {
                    return Err(changed(&self.knots.rows));
                }
                None => break,
            }
        }
        let (t0, t1) = (self.a.t, self.b.t);
        Ok(((x - t0) / (t1 - t0)).clamp(0.0, 1.0))
    }

    /// The linear interpolant of the cumulative values at the last located `x`.
    fn interp(&self, w: f64, i: usize) -> f64 {
        self.a.cum[i] + w * (self.b.cum[i] - self.a.cum[i])
    }

    /// The integral from the first knot to `x` of the piecewise-linear interpolant of
    /// the rates: exact for a rate linear between knots, where interpolating the
    /// cumulative trapezoid integral linearly would not be.
    fn integral(&self, w: f64, i: usize) -> f64 {
        let h = w * (self.b.t - self.a.t);
        self.a.cum[i] + h * (self.a.rate[i] + 0.5 * w * (self.b.rate[i] - self.a.rate[i]))
    }

    fn buffered(&self) -> usize {
        2 + usize::from(self.next.is_some()) + usize::from(self.knots.pending.is_some())
    }
}

enum ImuSide<R> {
    /// Rows used unchanged.
    Direct(R),
    /// Cumulative integrals interpolated at the grid and differenced (boxed: the
    /// knots are large beside a row reader, and allocated once per pass).
    Resampled {
        cursor: Box<KnotCursor<R>>,
        rates: bool,
        prev: [f64; 6],
    },
}

enum OdoSide<R> {
    /// Speeds at the IMU's stamps, used unchanged.
    Direct(R),
    /// Mean speed per interval from the cumulative distance.
    Resampled {
        cursor: Box<KnotCursor<R>>,
        speed: bool,
        prev: f64,
    },
}

fn changed<R: RowSource>(rows: &R) -> IoError {
    IoError::Changed {
        path: rows.spec().path.clone(),
    }
}

fn skip_rows<R: RowSource>(rows: &mut R, count: usize) -> Result<(), IoError> {
    for _ in 0..count {
        if rows.next_row()?.is_none() {
            return Err(changed(rows));
        }
    }
    Ok(())
}

/// The samples of a laid-out drive, computed from a window of rows as both logs stream
/// by: the same values, bit for bit, that [`synchronise`](super::synchronise) puts into a
/// [`Drive`](super::Drive).
pub(super) struct SampleStream<I, O> {
    dt: f64,
    t0: f64,
    samples: usize,
    k: usize,
    failed: bool,
    imu: ImuSide<I>,
    odo: OdoSide<O>,
}

impl<I: RowSource, O: RowSource> SampleStream<I, O> {
    pub(super) fn new(layout: &DriveLayout, mut imu: I, mut odo: O) -> Result<Self, IoError> {
        if imu.spec().imu_kind() != Some(layout.imu_kind) {
            return Err(changed(&imu));
        }
        if odo.spec().odo_kind() != Some(layout.odo_kind) {
            return Err(changed(&odo));
        }
        let (dt, t0) = (layout.dt_s, layout.t0_s);
        let imu = if layout.imu_resampled {
            let rates = layout.imu_kind == ImuKind::Rates;
            let mode = if rates {
                KnotMode::Trapezoid
            } else {
                KnotMode::Increment { offset: dt }
            };
            let mut cursor = Box::new(KnotCursor::new(KnotGen {
                rows: imu,
                mode,
                last: None,
                pending: None,
            })?);
            let prev = imu_at(&mut cursor, rates, t0 + 0.0 * dt)?;
            ImuSide::Resampled {
                cursor,
                rates,
                prev,
            }
        } else {
            skip_rows(&mut imu, layout.first_row)?;
            ImuSide::Direct(imu)
        };
        let odo = if layout.odo_resampled {
            let speed = layout.odo_kind == OdoKind::Speed;
            let mode = match layout.odo_kind {
                OdoKind::Speed => KnotMode::Trapezoid,
                OdoKind::Distance => KnotMode::Value,
                OdoKind::DistanceIncrement => KnotMode::Increment {
                    offset: layout.odo_nominal_s,
                },
            };
            let mut cursor = Box::new(KnotCursor::new(KnotGen {
                rows: odo,
                mode,
                last: None,
                pending: None,
            })?);
            let prev = dist_at(&mut cursor, speed, t0)?;
            OdoSide::Resampled {
                cursor,
                speed,
                prev,
            }
        } else {
            skip_rows(&mut odo, layout.first_row)?;
            OdoSide::Direct(odo)
        };
        Ok(Self {
            dt,
            t0,
            samples: layout.samples,
            k: 0,
            failed: false,
            imu,
            odo,
        })
    }

    /// Samples not yet yielded.
    pub(super) fn remaining(&self) -> usize {
        if self.failed {
            0
        } else {
            self.samples - self.k
        }
    }

    /// Rows (or knots) held now: at most 4 per file.
    pub(super) fn buffered_rows(&self) -> usize {
        let imu = match &self.imu {
            ImuSide::Direct(_) => 1,
            ImuSide::Resampled { cursor, .. } => cursor.buffered(),
        };
        let odo = match &self.odo {
            OdoSide::Direct(_) => 1,
            OdoSide::Resampled { cursor, .. } => cursor.buffered(),
        };
        imu + odo
    }

    fn step(&mut self) -> Result<(ImuIncrement, f64), IoError> {
        let x = self.t0 + (self.k + 1) as f64 * self.dt;
        let v = match &mut self.imu {
            ImuSide::Direct(rows) => {
                let r = rows.next_row()?.ok_or_else(|| changed(rows))?;
                r.v
            }
            ImuSide::Resampled {
                cursor,
                rates,
                prev,
            } => {
                let now = imu_at(cursor, *rates, x)?;
                let d = std::array::from_fn(|i| now[i] - prev[i]);
                *prev = now;
                d
            }
        };
        let speed = match &mut self.odo {
            OdoSide::Direct(rows) => rows.next_row()?.ok_or_else(|| changed(rows))?.v[0],
            OdoSide::Resampled {
                cursor,
                speed,
                prev,
            } => {
                let d = dist_at(cursor, *speed, x)?;
                let v = (d - *prev) / self.dt;
                *prev = d;
                v
            }
        };
        self.k += 1;
        Ok((
            ImuIncrement {
                dtheta_b: Vec3::<B>::new(v[0], v[1], v[2]),
                dv_b: Vec3::<B>::new(v[3], v[4], v[5]),
            },
            speed,
        ))
    }
}

fn imu_at<R: RowSource>(
    cursor: &mut KnotCursor<R>,
    rates: bool,
    x: f64,
) -> Result<[f64; 6], IoError> {
    let w = cursor.locate(x)?;
    Ok(std::array::from_fn(|i| {
        if rates {
            cursor.integral(w, i)
        } else {
            cursor.interp(w, i)
        }
    }))
}

fn dist_at<R: RowSource>(cursor: &mut KnotCursor<R>, speed: bool, x: f64) -> Result<f64, IoError> {
    let w = cursor.locate(x)?;
    Ok(if speed {
        cursor.integral(w, 0)
    } else {
        cursor.interp(w, 0)
    })
}

impl<I: RowSource, O: RowSource> Iterator for SampleStream<I, O> {
    type Item = Result<(ImuIncrement, f64), IoError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed || self.k >= self.samples {
            return None;
        }
        let r = self.step();
        self.failed = r.is_err();
        Some(r)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        (0, Some(self.remaining()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows from plain vectors, as a source.
    struct VecRows(std::vec::IntoIter<Row>, Spec);

    impl RowSource for VecRows {
        fn next_row(&mut self) -> Result<Option<Row>, IoError> {
            Ok(self.0.next())
        }
        fn spec(&self) -> &Spec {
            &self.1
        }
    }

    /// The cursor's segment search against a search over the whole knot slice (the
    /// batch formulation: advance while a next knot exists and is before x).
    #[test]
    fn knot_cursor_finds_the_segments_a_slice_search_finds() {
        let t: Vec<f64> = (0..40)
            .map(|k| k as f64 * 0.1 + 0.03 * (k as f64 * 2.1).sin())
            .collect();
        let y: Vec<f64> = t.iter().map(|x| x * x - 0.5 * x).collect();
        let spec = Spec::odo("odo", OdoKind::Distance, "t_s", "cum_dist_m", [0; 7]);
        let rows: Vec<Row> = t
            .iter()
            .zip(&y)
            .enumerate()
            .map(|(k, (&t, &y))| Row {
                line: k as u64 + 2,
                t,
                v: [y, 0.0, 0.0, 0.0, 0.0, 0.0],
            })
            .collect();
        let mut cursor = KnotCursor::new(KnotGen {
            rows: VecRows(rows.into_iter(), spec),
            mode: KnotMode::Value,
            last: None,
            pending: None,
        })
        .expect("two knots");
        let mut j = 0usize;
        let last = *t.last().expect("knots");
        for i in 0..500 {
            // From before the first knot (clamps) to the last one.
            let x = (-0.3 + i as f64 * 0.01).min(last);
            while j + 2 < t.len() && t[j + 1] < x {
                j += 1;
            }
            let w_ref = ((x - t[j]) / (t[j + 1] - t[j])).clamp(0.0, 1.0);
            let want = y[j] + w_ref * (y[j + 1] - y[j]);
            let w = cursor.locate(x).expect("in memory");
            assert_eq!(w.to_bits(), w_ref.to_bits(), "x {x}");
            assert_eq!(cursor.interp(w, 0).to_bits(), want.to_bits(), "x {x}");
            assert!(cursor.buffered() <= 4);
        }
        // Past the last knot the rows have run out: the file shrank since its scan.
        assert!(matches!(
            cursor.locate(last + 0.05),
            Err(IoError::Changed { .. })
        ));
    }

    /// Trapezoid knots integrate a rate linear between samples exactly, and the
    /// integral inside a segment is that of the linear interpolant.
    #[test]
    fn trapezoid_knots_integrate_linear_rates_exactly() {
        let rate = |t: f64| 2.0 + 0.5 * t;
        let integral = |t: f64| 2.0 * t + 0.25 * t * t;
        let spec = Spec::odo("odo", OdoKind::Speed, "t_s", "speed_mps", [0; 7]);
        let rows: Vec<Row> = (0..=20)
            .map(|k| {
                let t = k as f64 * 0.25;
                Row {
                    line: k + 2,
                    t,
                    v: [rate(t), 0.0, 0.0, 0.0, 0.0, 0.0],
                }
            })
            .collect();
        let mut cursor = KnotCursor::new(KnotGen {
            rows: VecRows(rows.into_iter(), spec),
            mode: KnotMode::Trapezoid,
            last: None,
            pending: None,
        })
        .expect("two knots");
        for i in 0..=100 {
            let x = i as f64 * 0.05;
            let got = dist_at(&mut cursor, true, x).expect("in memory");
            assert!((got - integral(x)).abs() < 1e-12, "x {x}: {got}");
        }
    }

    #[test]
    fn eq_mask_finds_exactly_the_equal_bytes() {
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        for _ in 0..20_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let mut bytes = x.to_le_bytes();
            // Plant delimiters and their neighbours (',' ^ 1 is '-').
            bytes[(x >> 60) as usize % 8] = b',';
            bytes[(x >> 56) as usize % 8] = b'-';
            for c in [b',', b'\n', b'\r', 0u8, 0x80, 0xFF] {
                let m = eq_mask(u64::from_le_bytes(bytes), c);
                for (i, &b) in bytes.iter().enumerate() {
                    assert_eq!((m >> (8 * i + 7)) & 1 == 1, b == c, "{bytes:?} {c}");
                }
                assert_eq!(m & 0x7F7F_7F7F_7F7F_7F7F, 0);
            }
        }
    }

    #[test]
    fn a_log_with_columns_of_different_lengths_is_refused() {
        let log = OdoLog {
            path: "odo".into(),
            kind: OdoKind::Speed,
            t_s: vec![0.0, 0.1, 0.2],
            value: vec![1.0, 1.0],
            line: vec![2, 3, 4],
        };
        let r = MemSource::odo(&log, None).rows(Fields::All).map(|_| ());
        assert!(matches!(r, Err(IoError::Changed { .. })), "{r:?}");
    }

    #[test]
    fn whitespace_around_fields_and_blank_lines_are_accepted() {
        let text = "t_s , speed_mps\n0.01, 1.5\n\n 0.02 ,2.5 \n";
        let mut rows = CsvRows::open(
            text.as_bytes(),
            "odo",
            &Columns::default(),
            ImuAxes::RFU,
            Which::Odo,
            Fields::All,
        )
        .expect("header");
        let a = rows.next_row().expect("row").expect("some");
        let b = rows.next_row().expect("row").expect("some");
        assert_eq!((a.line, a.t, a.v[0]), (2, 0.01, 1.5));
        // (The csv reader numbers a row after blank lines from the first blank line.)
        assert_eq!((b.t, b.v[0]), (0.02, 2.5));
        assert!(rows.next_row().expect("end").is_none());
    }
}

//! CSV records for the measured-data readers, through the `csv` crate: quoted fields (with
//! `""` for a quote, commas and line breaks inside), LF or CRLF line ends, a UTF-8 byte-order
//! mark, blank lines anywhere (trailing ones included) and `#` comment lines.
//!
//! A quoted field starts with its quote (RFC 4180). Fields are trimmed. Each record keeps the 1-based line it starts on, so a reader's messages
//! can name it, and its raw text, so a command can echo the rows it read.

use super::IoError;

/// One record of a CSV text.
#[derive(Clone, Debug, PartialEq)]
pub struct CsvRecord {
    /// The 1-based line the record starts on.
    pub line: usize,
    /// The fields, unquoted and trimmed.
    pub fields: Vec<String>,
    /// The record's text as written (without its line end).
    pub raw: String,
}

/// Reads the records of `text` (the header is the first one); `path` names the file in
/// messages. Records may differ in field count: the caller checks them against its header.
///
/// # Errors
/// [`IoError::Parse`] with the line of a record the `csv` crate cannot read.
pub fn read_csv_records(path: &str, text: &str) -> Result<Vec<CsvRecord>, IoError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut reader =
        csv::ReaderBuilder::new().has_headers(false).flexible(true).trim(csv::Trim::All).from_reader(text.as_bytes());
    let mut starts: Vec<(usize, usize)> = Vec::new();
    let mut records = Vec::new();
    let mut record = csv::StringRecord::new();
    // Lines counted from byte offsets, onward from the last record (the crate's own count
    // is behind after CRLF line ends).
    let mut counted = (0, 1);
    let mut line_of = |byte: usize| {
        let (from, line) = counted;
        let byte = byte.clamp(from, text.len());
        let line = line + text.as_bytes()[from..byte].iter().filter(|&&b| b == b'\n').count();
        counted = (byte, line);
        line
    };
    loop {
        match reader.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {
                let position = record.position().expect("a record read from a reader has a position");
                // After a CRLF the crate's position is at the `\n` (or a blank line's ends):
                // the record starts past them.
                let mut byte = position.byte() as usize;
                while matches!(text.as_bytes().get(byte), Some(b'\r' | b'\n')) {
                    byte += 1;
                }
                let line = line_of(byte);
                let blank = record.iter().all(str::is_empty);
                let comment = record.get(0).is_some_and(|f| f.starts_with('#'));
                if blank || comment {
                    continue;
                }
                starts.push((records.len(), byte));
                records.push(CsvRecord {
                    line,
                    fields: record.iter().map(str::to_string).collect(),
                    raw: String::new(),
                });
            }
            Err(e) => {
                let line = e.position().map_or(0, |p| line_of(p.byte() as usize));
                return Err(IoError::Parse { path: path.to_string(), line, message: e.to_string() });
            }
        }
    }
    // A record's raw text runs from its first byte to the end of its last line.
    for (k, &(at, byte)) in starts.iter().enumerate() {
        let end = starts.get(k + 1).map_or(text.len(), |&(_, next)| next);
        let chunk = &text[byte..end];
        records[at].raw = raw_record(chunk).to_string();
    }
    Ok(records)
}

/// The record at the start of `chunk` (which may be followed by blank or comment lines) without
/// its line end: lines are taken while a quote is open.
fn raw_record(chunk: &str) -> &str {
    let mut quoted = false;
    for (i, c) in chunk.char_indices() {
        match c {
            '"' => quoted = !quoted,
            '\n' | '\r' if !quoted => return &chunk[..i],
            _ => {}
        }
    }
    chunk.trim_end_matches(['\r', '\n'])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fields(records: &[CsvRecord]) -> Vec<Vec<&str>> {
        records.iter().map(|r| r.fields.iter().map(String::as_str).collect()).collect()
    }

    #[test]
    fn quoted_fields_crlf_bom_and_blank_lines() {
        let text = "\u{feff}mode,stretch\r\n\"uniaxial\",1.5\r\n# a comment\r\n\r\n\"pure, shear\" , 2\r\n\r\n\r\n";
        let records = read_csv_records("t.csv", text).unwrap();
        assert_eq!(fields(&records), vec![vec!["mode", "stretch"], vec!["uniaxial", "1.5"], vec!["pure, shear", "2"]]);
        assert_eq!(records.iter().map(|r| r.line).collect::<Vec<_>>(), vec![1, 2, 5]);
        assert_eq!(records[1].raw, "\"uniaxial\",1.5");
        assert_eq!(records[2].raw, "\"pure, shear\" , 2");
    }

    #[test]
    fn a_quoted_line_break_stays_in_its_record() {
        let text = "trial,x\n\"two\nlines\",1\nnext,2\n";
        let records = read_csv_records("t.csv", text).unwrap();
        assert_eq!(fields(&records), vec![vec!["trial", "x"], vec!["two\nlines", "1"], vec!["next", "2"]]);
        assert_eq!(records[1].raw, "\"two\nlines\",1");
        assert_eq!(records[2].line, 4);
        let records = read_csv_records("t.csv", "a,\"b \"\"quoted\"\"\"\n").unwrap();
        assert_eq!(fields(&records), vec![vec!["a", "b \"quoted\""]]);
    }

    #[test]
    fn ragged_records_are_left_to_the_caller() {
        let records = read_csv_records("t.csv", "a,b\n1,2,3\n4\n").unwrap();
        assert_eq!(records.iter().map(|r| r.fields.len()).collect::<Vec<_>>(), vec![2, 3, 1]);
        assert!(read_csv_records("t.csv", "").unwrap().is_empty());
        assert!(read_csv_records("t.csv", "\u{feff}\r\n\n").unwrap().is_empty());
    }
}

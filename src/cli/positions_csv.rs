//! Agent positions as CSV `x,y`: the input of `swarmcover cells` and `bench --positions`.
//!
//! Input: UTF-8 text, one `x,y` row per line. Output: the positions in file order, or an
//! error naming the source and the 1-based line. Rules (the README's "Bad input" lists them):
//! - blank lines and lines starting with `#` are skipped;
//! - the first other line may be a header: every field not a number (`x,y`, `"px","py"`);
//!   no later line can be one, so a row that fails to parse is always an error, never
//!   silently dropped;
//! - fields may be quoted (`"2","5"`, with `""` for a quote inside) and padded with spaces;
//! - a UTF-8 byte-order mark at the very start of the input is skipped (spreadsheets write
//!   one); anywhere else, as where two files were concatenated, it is an error that names it;
//! - every row has exactly two finite numbers; there must be at least one row.

use crate::error::{Error, Result};
use glam::DVec2;
use std::io::BufRead;

/// The UTF-8 byte-order mark.
const BOM: char = '\u{feff}';

/// Reads `x,y` rows from `reader`; `source` (a path or `stdin`) prefixes every error.
pub fn read_positions(mut reader: impl BufRead, source: &str) -> Result<Vec<DVec2>> {
    let mut out = Vec::new();
    let mut header_allowed = true;
    let mut bytes = Vec::new();
    for number in 1.. {
        bytes.clear();
        let read = reader
            .read_until(b'\n', &mut bytes)
            .map_err(|e| Error::Io {
                path: source.to_string(),
                source: e,
            })?;
        if read == 0 {
            break;
        }
        let bad = |what: String| Error::Input(format!("{source}:{number}: {what}"));
        let line = std::str::from_utf8(&bytes).map_err(|_| {
            bad(if bytes.starts_with(&[0xff, 0xfe]) || bytes.starts_with(&[0xfe, 0xff]) {
                "the input is UTF-16 (it starts with a UTF-16 byte-order mark); save it as UTF-8"
                    .to_string()
            } else {
                "not valid UTF-8 text".to_string()
            })
        })?;
        let line = if number == 1 {
            line.strip_prefix(BOM).unwrap_or(line)
        } else {
            line
        };
        let text = line.trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        if text.contains(BOM) {
            return Err(bad(format!(
                "a byte-order mark (U+FEFF) inside the data, as where two files were \
                 concatenated; remove it: `{}`",
                text.replace(BOM, "<U+FEFF>")
            )));
        }
        let fields = split_fields(text).map_err(|e| bad(format!("{e} in `{text}`")))?;
        let numbers: Vec<Option<f64>> = fields.iter().map(|f| f.parse().ok()).collect();
        let first_content_line = std::mem::replace(&mut header_allowed, false);
        match numbers[..] {
            [Some(x), Some(y)] => {
                if !x.is_finite() || !y.is_finite() {
                    return Err(bad(format!("position `{text}` is not finite")));
                }
                out.push(DVec2::new(x, y));
            }
            _ if first_content_line && numbers.iter().all(Option::is_none) => {}
            _ => {
                return Err(bad(format!(
                    "expected two numbers `x,y`{}, got `{text}`",
                    if first_content_line {
                        " (or a header of names)"
                    } else {
                        ""
                    }
                )))
            }
        }
    }
    if out.is_empty() {
        return Err(Error::NoAgents);
    }
    Ok(out)
}

/// The fields of one CSV line, unquoted and trimmed.
fn split_fields(text: &str) -> std::result::Result<Vec<String>, &'static str> {
    let mut fields = Vec::new();
    let mut chars = text.chars().peekable();
    loop {
        while chars.next_if(|c| c.is_whitespace()).is_some() {}
        let mut field = String::new();
        if chars.next_if_eq(&'"').is_some() {
            loop {
                match chars.next() {
                    None => return Err("an unclosed quote"),
                    Some('"') if chars.next_if_eq(&'"').is_some() => field.push('"'),
                    Some('"') => break,
                    Some(c) => field.push(c),
                }
            }
            while chars.next_if(|c| c.is_whitespace()).is_some() {}
            if chars.peek().is_some_and(|&c| c != ',') {
                return Err("text after a closing quote");
            }
            field = field.trim().to_string();
        } else {
            while let Some(c) = chars.next_if(|&c| c != ',') {
                field.push(c);
            }
            field.truncate(field.trim_end().len());
        }
        fields.push(field);
        if chars.next().is_none() {
            return Ok(fields);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &[u8]) -> Result<Vec<DVec2>> {
        read_positions(text, "in.csv")
    }

    fn msg(text: &[u8]) -> String {
        read(text).unwrap_err().to_string()
    }

    #[test]
    fn quoted_rows_are_data_not_headers() {
        let want = vec![DVec2::new(2.0, 5.0), DVec2::new(7.0, 6.0)];
        assert_eq!(read(b"\"2\",\"5\"\n7,6\n").unwrap(), want);
        assert_eq!(read(b"x,y\n\"2\",\"5\"\n7,6\n").unwrap(), want);
        assert_eq!(read(b"\"x\", \"y\"\n \" 2 \" , 5\n7,6").unwrap(), want);
    }

    #[test]
    fn only_the_first_content_line_may_be_a_header() {
        assert_eq!(
            read(b"# agents\n\nx,y\n1,2\n").unwrap(),
            vec![DVec2::new(1.0, 2.0)]
        );
        assert_eq!(
            msg(b"x,y\npx,py\n1,2\n"),
            "in.csv:2: expected two numbers `x,y`, got `px,py`"
        );
        assert_eq!(
            msg(b"1,2\nx,y\n"),
            "in.csv:2: expected two numbers `x,y`, got `x,y`"
        );
        assert_eq!(
            msg(b"x,5\n1,2\n"),
            "in.csv:1: expected two numbers `x,y` (or a header of names), got `x,5`"
        );
    }

    #[test]
    fn every_bad_line_is_named() {
        assert_eq!(
            msg(b"1,2\n3;4\n"),
            "in.csv:2: expected two numbers `x,y`, got `3;4`"
        );
        assert_eq!(
            msg(b"1,2\n3,4,5\n"),
            "in.csv:2: expected two numbers `x,y`, got `3,4,5`"
        );
        assert_eq!(
            msg(b"1,2\n\"3,4\"\n"),
            "in.csv:2: expected two numbers `x,y`, got `\"3,4\"`"
        );
        assert_eq!(
            msg(b"1,2\n\"3,4\n"),
            "in.csv:2: an unclosed quote in `\"3,4`"
        );
        assert_eq!(
            msg(b"1,2\n\"3\"x,4\n"),
            "in.csv:2: text after a closing quote in `\"3\"x,4`"
        );
        assert_eq!(
            msg(b"1,2\nnan,4\n"),
            "in.csv:2: position `nan,4` is not finite"
        );
        assert_eq!(msg(b"1,2\n\xff,4\n"), "in.csv:2: not valid UTF-8 text");
        assert!(msg(b"\xff\xfe1\x00").contains("UTF-16"));
        assert!(matches!(read(b"x,y\n# none\n"), Err(Error::NoAgents)));
    }

    #[test]
    fn byte_order_marks() {
        // At the start of the input (as spreadsheets write it): skipped, header or data.
        assert_eq!(
            read("\u{feff}2,5\n".as_bytes()).unwrap(),
            vec![DVec2::new(2.0, 5.0)]
        );
        assert_eq!(
            read("\u{feff}x,y\n2,5\n".as_bytes()).unwrap(),
            vec![DVec2::new(2.0, 5.0)]
        );
        // Before a later data line: named.
        assert_eq!(
            msg("1,2\n\u{feff}2,5\n".as_bytes()),
            "in.csv:2: a byte-order mark (U+FEFF) inside the data, as where two files were \
             concatenated; remove it: `<U+FEFF>2,5`"
        );
        assert!(msg("1,2\n\u{feff}x,y\n".as_bytes()).starts_with("in.csv:2: a byte-order mark"));
    }
}

//! A small, tolerant XML tree: element local names (namespace prefixes dropped), attributes and
//! children, with line numbers for error messages. Text content is not kept: neither
//! modelDescription.xml nor SSP files carry data in it that cosim needs.
use crate::error::{Error, Result};
use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;
use std::path::Path;

#[derive(Debug, Clone)]
pub struct XmlElement {
    pub name: String,
    pub attributes: Vec<(String, String)>,
    pub children: Vec<XmlElement>,
    pub line: usize,
}

impl XmlElement {
    pub fn attr(&self, name: &str) -> Option<&str> {
        self.attributes
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    }

    pub fn child(&self, name: &str) -> Option<&XmlElement> {
        self.children.iter().find(|c| c.name == name)
    }

    pub fn children_named<'a>(
        &'a self,
        name: &'a str,
    ) -> impl Iterator<Item = &'a XmlElement> + 'a {
        self.children.iter().filter(move |c| c.name == name)
    }
}

/// Line numbers of byte offsets, counted on from the previous offset (the parser asks in
/// increasing order; counting from the start each time made a parse quadratic in the file's
/// length: most of the time `cosim run` spent before the first step of a system of large FMUs).
struct LineCounter<'a> {
    bytes: &'a [u8],
    offset: usize,
    line: usize,
}

impl<'a> LineCounter<'a> {
    fn new(text: &'a str) -> Self {
        Self {
            bytes: text.as_bytes(),
            offset: 0,
            line: 1,
        }
    }

    fn line_at(&mut self, byte_position: u64) -> usize {
        let end = (byte_position as usize).min(self.bytes.len());
        if end < self.offset {
            *self = Self {
                offset: 0,
                line: 1,
                ..*self
            };
        }
        let newlines = self.bytes[self.offset..end].iter().filter(|&&b| b == b'\n');
        self.line += newlines.count();
        self.offset = end;
        self.line
    }
}

fn local_name(raw: &[u8]) -> String {
    let local = match raw.iter().rposition(|&b| b == b':') {
        Some(i) => &raw[i + 1..],
        None => raw,
    };
    String::from_utf8_lossy(local).into_owned()
}

fn element_from(
    start: &BytesStart,
    reader: &Reader<&[u8]>,
    lines: &mut LineCounter,
    file: &Path,
) -> Result<XmlElement> {
    let line = lines.line_at(reader.buffer_position());
    let mut attributes = Vec::new();
    for attribute in start.attributes() {
        let attribute = attribute.map_err(|e| {
            Error(format!(
                "{}:{line}: malformed attribute: {e}",
                file.display()
            ))
        })?;
        let key = attribute.key.as_ref();
        if key == b"xmlns" || key.starts_with(b"xmlns:") {
            continue;
        }
        let value = attribute
            .decode_and_unescape_value(reader.decoder())
            .map_err(|e| {
                Error(format!(
                    "{}:{line}: malformed attribute value: {e}",
                    file.display()
                ))
            })?;
        attributes.push((local_name(key), value.into_owned()));
    }
    Ok(XmlElement {
        name: local_name(start.name().as_ref()),
        attributes,
        children: Vec::new(),
        line,
    })
}

/// Parses `text` (the content of `file`, named in errors) and returns its root element.
pub fn parse(text: &str, file: &Path) -> Result<XmlElement> {
    let mut reader = Reader::from_str(text);
    let mut lines = LineCounter::new(text);
    let mut stack: Vec<XmlElement> = Vec::new();
    let mut root: Option<XmlElement> = None;
    loop {
        let event = reader.read_event().map_err(|e| {
            Error(format!(
                "{}:{}: malformed XML: {e}",
                file.display(),
                lines.line_at(reader.error_position())
            ))
        })?;
        match event {
            Event::Start(start) => {
                let element = element_from(&start, &reader, &mut lines, file)?;
                stack.push(element);
            }
            Event::Empty(start) => {
                let element = element_from(&start, &reader, &mut lines, file)?;
                match stack.last_mut() {
                    Some(parent) => parent.children.push(element),
                    None if root.is_none() => root = Some(element),
                    None => bail!("{}: more than one root element", file.display()),
                }
            }
            Event::End(_) => {
                let element = stack.pop().ok_or_else(|| {
                    Error(format!(
                        "{}:{}: unexpected closing tag",
                        file.display(),
                        lines.line_at(reader.buffer_position())
                    ))
                })?;
                match stack.last_mut() {
                    Some(parent) => parent.children.push(element),
                    None if root.is_none() => root = Some(element),
                    None => bail!("{}: more than one root element", file.display()),
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    if let Some(open) = stack.last() {
        bail!(
            "{}:{}: element <{}> is not closed",
            file.display(),
            open.line,
            open.name
        );
    }
    root.ok_or_else(|| Error(format!("{}: no XML element found", file.display())))
}

/// Reads and parses an XML file.
pub fn parse_file(file: &Path) -> Result<XmlElement> {
    let bytes =
        std::fs::read(file).map_err(|e| Error(format!("{}: cannot read: {e}", file.display())))?;
    let text = String::from_utf8(bytes)
        .map_err(|_| Error(format!("{}: not UTF-8 text", file.display())))?;
    parse(&text, file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drops_prefixes_and_keeps_lines() {
        let text = "<?xml version=\"1.0\"?>\n<ssd:A xmlns:ssd=\"x\" ssd:k=\"v&amp;w\">\n  <ssc:B n=\"1\"/>\n</ssd:A>";
        let root = parse(text, Path::new("t.xml")).unwrap();
        assert_eq!(root.name, "A");
        assert_eq!(root.attr("k"), Some("v&w"));
        assert_eq!(root.children[0].name, "B");
        assert_eq!(root.children[0].line, 3);
    }

    #[test]
    fn reports_unclosed_element() {
        let err = parse("<a>\n<b>\n</a>", Path::new("bad.xml")).unwrap_err();
        assert!(err.0.starts_with("bad.xml:"), "{err}");
    }
}

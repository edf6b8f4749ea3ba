//! A small XML element tree for `.osim` files: element names, `name` attributes, text and
//! children, with the line of each element for error messages.
use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;

use super::OsimError;

/// One XML element.
#[derive(Debug, Clone)]
pub struct Element {
    /// Tag name (`Body`, `PathPoint`, ...).
    pub tag: String,
    /// The `name` attribute, empty when absent.
    pub name: String,
    /// Concatenated text content (whitespace kept).
    pub text: String,
    /// Child elements in document order.
    pub children: Vec<Element>,
    /// Line of the opening tag (1-based).
    pub line: usize,
}

impl Element {
    /// First child with tag `tag`.
    pub fn child(&self, tag: &str) -> Option<&Element> {
        self.children.iter().find(|c| c.tag == tag)
    }

    /// All children with tag `tag`.
    pub fn children_tagged<'a>(&'a self, tag: &'a str) -> impl Iterator<Item = &'a Element> {
        self.children.iter().filter(move |c| c.tag == tag)
    }

    /// Trimmed text of child `tag`, if present.
    pub fn child_text(&self, tag: &str) -> Option<&str> {
        self.child(tag).map(|c| c.text.trim())
    }

    /// The children of `<tag><objects>...</objects></tag>` (OpenSim sets), empty when absent.
    pub fn set_objects(&self, tag: &str) -> Vec<&Element> {
        self.child(tag)
            .and_then(|s| s.child("objects"))
            .map(|o| o.children.iter().collect())
            .unwrap_or_default()
    }
}

/// The line of a byte offset, counted on from the last offset asked for: the parser asks in
/// increasing order, so a file is scanned once (counting from the start each time was
/// quadratic: 13 ms of arm26's 14 ms load).
struct Lines<'a> {
    text: &'a [u8],
    byte: usize,
    line: usize,
}

impl<'a> Lines<'a> {
    fn new(text: &'a str) -> Self {
        Self {
            text: text.as_bytes(),
            byte: 0,
            line: 1,
        }
    }

    fn of(&mut self, byte: u64) -> usize {
        let end = (byte as usize).min(self.text.len());
        if end < self.byte {
            self.byte = 0;
            self.line = 1;
        }
        self.line += self.text[self.byte..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        self.byte = end;
        self.line
    }
}

fn open(start: &BytesStart, line: usize, file: &str) -> Result<Element, OsimError> {
    let tag = String::from_utf8_lossy(start.local_name().as_ref()).into_owned();
    let mut name = String::new();
    for attribute in start.attributes() {
        let attribute = attribute.map_err(|e| OsimError::Xml {
            file: file.to_string(),
            line,
            message: format!("malformed attribute: {e}"),
        })?;
        if attribute.key.as_ref() == b"name" {
            name = String::from_utf8_lossy(&attribute.value).into_owned();
        }
    }
    Ok(Element {
        tag,
        name,
        text: String::new(),
        children: Vec::new(),
        line,
    })
}

/// Parses `text` (from `file`, named in errors) into its root element.
pub fn parse(text: &str, file: &str) -> Result<Element, OsimError> {
    let mut reader = Reader::from_str(text);
    let mut lines = Lines::new(text);
    let mut stack: Vec<Element> = Vec::new();
    let mut root: Option<Element> = None;
    let xml_error = |line: usize, message: String| OsimError::Xml {
        file: file.to_string(),
        line,
        message,
    };
    loop {
        let position = reader.buffer_position();
        let event = reader
            .read_event()
            .map_err(|e| xml_error(lines.of(reader.error_position()), e.to_string()))?;
        match event {
            Event::Start(start) => stack.push(open(&start, lines.of(position), file)?),
            Event::Empty(start) => {
                let element = open(&start, lines.of(position), file)?;
                match stack.last_mut() {
                    Some(parent) => parent.children.push(element),
                    None => root = Some(element),
                }
            }
            Event::End(_) => {
                let element = stack.pop().ok_or_else(|| {
                    xml_error(lines.of(position), "unexpected closing tag".into())
                })?;
                match stack.last_mut() {
                    Some(parent) => parent.children.push(element),
                    None => root = Some(element),
                }
            }
            Event::Text(t) => {
                if let Some(top) = stack.last_mut() {
                    let decoded = t
                        .decode()
                        .map_err(|e| xml_error(lines.of(position), e.to_string()))?;
                    top.text.push_str(&decoded);
                }
            }
            Event::CData(t) => {
                if let Some(top) = stack.last_mut() {
                    top.text.push_str(&String::from_utf8_lossy(&t));
                }
            }
            Event::GeneralRef(r) => {
                if let Some(top) = stack.last_mut() {
                    let entity = String::from_utf8_lossy(&r).into_owned();
                    let replacement = match entity.as_str() {
                        "amp" => "&",
                        "lt" => "<",
                        "gt" => ">",
                        "quot" => "\"",
                        "apos" => "'",
                        _ => "",
                    };
                    top.text.push_str(replacement);
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    if let Some(unclosed) = stack.last() {
        return Err(xml_error(
            unclosed.line,
            format!("element <{}> is not closed", unclosed.tag),
        ));
    }
    root.ok_or_else(|| xml_error(1, "no XML element found".into()))
}

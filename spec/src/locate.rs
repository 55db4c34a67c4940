//! Where an entry of a spec sits in its TOML text: line and column for errors.
//!
//! The checks walk a `toml::Table` (values only); this module parses the same
//! text once more with `toml_edit`, which keeps the byte span of every key and
//! value, and turns a key path such as `body[1].mass` into `LINE:COLUMN`.

use std::ops::Range;

use toml_edit::{ImDocument, Item, Table, Value};

/// A 1-based line and column (in characters) in the spec's text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    pub line: usize,
    pub column: usize,
}

impl std::fmt::Display for Location {
    /// `:LINE:COLUMN`, to follow a file name as compilers print it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, ":{}:{}", self.line, self.column)
    }
}

/// One step of a key path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Seg {
    /// The value under a key.
    Key(String),
    /// The key itself (for a key that is not allowed).
    KeyName(String),
    /// An element of an array or array of tables.
    Index(usize),
}

/// The line and column of byte `offset` in `text`.
pub(crate) fn location(text: &str, offset: usize) -> Location {
    let offset = offset.min(text.len());
    let before = text.get(..offset).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    Location {
        line,
        column: before[line_start..].chars().count() + 1,
    }
}

/// The spans of a spec's text, looked up by key path.
pub(crate) struct Locator<'a> {
    text: &'a str,
    doc: Option<ImDocument<&'a str>>,
}

/// A node of the `toml_edit` tree: tables and values are separate types there.
enum Node<'a> {
    Item(&'a Item),
    Table(&'a Table),
    Value(&'a Value),
}

impl<'a> Locator<'a> {
    pub fn new(text: &'a str) -> Self {
        Locator {
            text,
            doc: ImDocument::parse(text).ok(),
        }
    }

    /// The place of the entry at `path`, or of its nearest ancestor that has one.
    pub fn find(&self, path: &[Seg]) -> Option<Location> {
        let doc = self.doc.as_ref()?;
        let mut node = Node::Table(doc.as_table());
        let mut best = None;
        for seg in path {
            let (next, key_span) = match step(node, seg) {
                Some(n) => n,
                None => break,
            };
            if let Some(s) = key_span.or_else(|| span(&next)) {
                best = Some(s);
            }
            node = next;
        }
        best.map(|s| location(self.text, s.start))
    }
}

/// One step down the tree; a `KeyName` step also gives the key's own span.
fn step<'a>(node: Node<'a>, seg: &Seg) -> Option<(Node<'a>, Option<Range<usize>>)> {
    let node = match node {
        Node::Item(Item::Table(t)) => Node::Table(t),
        Node::Item(Item::Value(v)) => Node::Value(v),
        other => other,
    };
    match (node, seg) {
        (Node::Table(t), Seg::Key(k)) => t.get(k).map(|i| (Node::Item(i), None)),
        (Node::Table(t), Seg::KeyName(k)) => {
            let key = t.key(k)?.span();
            t.get(k).map(|i| (Node::Item(i), key))
        }
        (Node::Value(Value::InlineTable(t)), Seg::Key(k)) => t.get(k).map(|v| (Node::Value(v), None)),
        (Node::Value(Value::InlineTable(t)), Seg::KeyName(k)) => {
            let key = t.key(k)?.span();
            t.get(k).map(|v| (Node::Value(v), key))
        }
        (Node::Item(Item::ArrayOfTables(a)), Seg::Index(i)) => a.get(*i).map(|t| (Node::Table(t), None)),
        (Node::Value(Value::Array(a)), Seg::Index(i)) => a.get(*i).map(|v| (Node::Value(v), None)),
        _ => None,
    }
}

fn span(node: &Node<'_>) -> Option<Range<usize>> {
    match node {
        Node::Item(i) => i.span(),
        Node::Table(t) => t.span(),
        Node::Value(v) => v.span(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_paths_find_their_lines() {
        let text = "schema = 1\n[[body]]\nname = \"a\"\n\n[[body]]\nname = \"b\"\nmass = 2.0\nk = { x = [1, 2] }\n";
        let l = Locator::new(text);
        let at = |p: &[Seg]| l.find(p).map(|l| (l.line, l.column));
        let key = |k: &str| Seg::Key(k.into());
        assert_eq!(at(&[key("schema")]), Some((1, 10)));
        assert_eq!(at(&[key("body"), Seg::Index(1), key("mass")]), Some((7, 8)));
        assert_eq!(at(&[key("body"), Seg::Index(1), Seg::KeyName("mass".into())]), Some((7, 1)));
        assert_eq!(at(&[key("body"), Seg::Index(1), key("k"), key("x"), Seg::Index(1)]), Some((8, 15)));
        // A missing key: the nearest ancestor (the table's header).
        assert_eq!(at(&[key("body"), Seg::Index(1), key("izz")]).map(|p| p.0), Some(5));
    }
}

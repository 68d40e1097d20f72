//! A plug-in's table of a tools file (`[robot]`, `[feature]`, `[reconstruct]`), read with the
//! places of its keys in the file, so that a plug-in's parameter error is reported at
//! `file:line:column` and key exactly as a built-in's.

use crate::RegistryError;
use crate::config::{Source, missing_field};
use serde::de::DeserializeOwned;
use std::ops::Range;
use toml::Spanned;
use toml::de::{DeTable, DeValue, ValueDeserializer};

/// A plug-in's parameter error: what is wrong, and the key it is about if one is (the table's
/// header is named otherwise). A plug-in returns it from its constructor; the tools place it
/// in the file.
///
/// ```
/// use vislink_registry::ParamError;
/// let e = ParamError::at("h", "the head height must be positive");
/// assert_eq!(e.to_string(), "key `h`: the head height must be positive");
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    key: Option<String>,
    message: String,
}

impl ParamError {
    /// A problem of the table as a whole.
    pub fn new(message: impl Into<String>) -> Self {
        ParamError {
            key: None,
            message: message.into(),
        }
    }

    /// A problem of the value at `key` (a key of the plug-in's own table).
    pub fn at(key: impl Into<String>, message: impl Into<String>) -> Self {
        ParamError {
            key: Some(key.into()),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for ParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.key {
            Some(key) => write!(f, "key `{key}`: {}", self.message),
            None => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for ParamError {}

impl From<vislink_core::CoreError> for ParamError {
    fn from(e: vislink_core::CoreError) -> Self {
        ParamError::new(e.to_string())
    }
}

/// One table of a tools file as a plug-in reads it: its keys, values and their places.
/// The tools first take out the keys that are theirs (`kind`, `start`, `goal`, `feature`),
/// so that the plug-in's parameter struct (with `#[serde(deny_unknown_fields)]`) sees its own
/// keys only.
#[derive(Debug, Clone)]
pub struct Table<'a> {
    source: Source<'a>,
    name: String,
    span: Range<usize>,
    table: DeTable<'a>,
}

impl<'a> Table<'a> {
    /// The top-level table `name` of the parsed `document` of `source`, if there is one.
    pub fn of_document(
        source: Source<'a>,
        document: &DeTable<'a>,
        name: &str,
    ) -> Option<Result<Table<'a>, RegistryError>> {
        let value = document.get(name)?;
        Some(match value.get_ref() {
            DeValue::Table(t) => Ok(Table {
                source,
                name: name.to_string(),
                span: value.span(),
                table: t.clone(),
            }),
            other => Err(source.error_at(
                value.span().start,
                Some(name.to_string()),
                &format!("expected a table, found {}", other.type_str()),
            )),
        })
    }

    /// The top-level table `name` of the parsed `document` of `source`, or an empty table
    /// of that name (its defaults) when the document has none.
    ///
    /// # Errors
    /// A value `name` that is not a table, placed at it.
    pub fn in_document(
        source: Source<'a>,
        document: &DeTable<'a>,
        name: &str,
    ) -> Result<Table<'a>, RegistryError> {
        Self::of_document(source, document, name).unwrap_or_else(|| Ok(Self::empty(source, name)))
    }

    /// An empty table named `name` (a plug-in without a table in the file: its defaults).
    pub fn empty(source: Source<'a>, name: &str) -> Table<'a> {
        Table {
            source,
            name: name.to_string(),
            span: 0..0,
            table: DeTable::new(),
        }
    }

    /// The file it comes from.
    pub fn source(&self) -> Source<'a> {
        self.source
    }

    /// The table's name (`robot`, `feature`, `reconstruct`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Takes the key `key` out of the table (a key of the tools, not of the plug-in),
    /// with its value and place.
    pub fn take(&mut self, key: &str) -> Option<Spanned<DeValue<'a>>> {
        self.table.remove(key)
    }

    /// Takes the string at `key` out of the table.
    ///
    /// # Errors
    /// A value at `key` that is not a string, placed at it.
    pub fn take_string(&mut self, key: &str) -> Result<Option<Spanned<String>>, RegistryError> {
        match self.take(key) {
            None => Ok(None),
            Some(v) => match v.get_ref().as_str() {
                Some(s) => Ok(Some(Spanned::new(v.span(), s.to_string()))),
                None => Err(self.source.error_at(
                    v.span().start,
                    Some(self.dotted(key)),
                    &format!("expected a string, found {}", v.get_ref().type_str()),
                )),
            },
        }
    }

    /// Reads the value `value` (taken from this table at `key`) as a `T`, its errors placed
    /// at it.
    ///
    /// # Errors
    /// A value of the wrong type, placed at the key.
    pub fn read<T: DeserializeOwned>(
        &self,
        key: &str,
        value: Spanned<DeValue<'a>>,
    ) -> Result<T, RegistryError> {
        let start = value.span().start;
        T::deserialize(ValueDeserializer::from(value)).map_err(|e| match e.span() {
            Some(_) => self.source.toml_error(&e),
            None => self
                .source
                .error_at(start, Some(self.dotted(key)), e.message().trim_end()),
        })
    }

    /// The rest of the table read as the plug-in's parameters `P`: a wrong type, an unknown
    /// key (with `deny_unknown_fields`) or a missing one are placed at `file:line:column`
    /// with the key.
    ///
    /// # Errors
    /// [`RegistryError::Located`].
    pub fn deserialize<P: DeserializeOwned>(&self) -> Result<P, RegistryError> {
        let value = Spanned::new(self.span.clone(), DeValue::Table(self.table.clone()));
        P::deserialize(ValueDeserializer::from(value)).map_err(|e| {
            let missing = missing_field(e.message());
            match (e.span(), missing) {
                // A missing key: named in this table, placed at its header.
                (_, Some(field)) => self.source.error_at(
                    self.span.start,
                    Some(self.dotted(field)),
                    e.message().trim_end(),
                ),
                (Some(_), None) => self.source.toml_error(&e),
                (None, None) => self.source.error_at(
                    self.span.start,
                    Some(self.name.clone()),
                    e.message().trim_end(),
                ),
            }
        })
    }

    /// Refuses any key left in the table (after the tools took theirs): an unknown key,
    /// placed at it, with the keys the table takes, as serde's `deny_unknown_fields` says it.
    ///
    /// # Errors
    /// [`RegistryError::Located`] at the first key left.
    pub fn refuse_others(&self, known: &[String]) -> Result<(), RegistryError> {
        match self.table.iter().next() {
            None => Ok(()),
            Some((key, _)) => {
                let expected = known
                    .iter()
                    .map(|k| format!("`{k}`"))
                    .collect::<Vec<_>>()
                    .join(", ");
                Err(self.source.error_at(
                    key.span().start,
                    Some(self.dotted(key.get_ref())),
                    &format!(
                        "unknown field `{}`, expected one of {expected}",
                        key.get_ref()
                    ),
                ))
            }
        }
    }

    /// The table's header position (its span's start), for a key that is missing.
    pub fn missing(&self, key: &str) -> RegistryError {
        self.source.error_at(
            self.span.start,
            Some(self.dotted(key)),
            &format!("missing field `{key}`"),
        )
    }

    /// A missing key `key`, placed at the table's header, with `message` (which says what
    /// to give instead).
    pub fn missing_because(&self, key: &str, message: &str) -> RegistryError {
        self.source
            .error_at(self.span.start, Some(self.dotted(key)), message)
    }

    /// A problem with the value of `key` that starts at byte `offset` of the file.
    pub fn error_at_value(&self, key: &str, offset: usize, message: &str) -> RegistryError {
        self.source
            .error_at(offset, Some(self.dotted(key)), message)
    }

    /// `key` dotted under this table (`robot.dx`).
    pub fn dotted(&self, key: &str) -> String {
        format!("{}.{key}", self.name)
    }

    /// A plug-in's parameter error placed in the file: at its key if it names one of the
    /// table, else at the table's header.
    pub fn error(&self, e: ParamError) -> RegistryError {
        let key = match &e.key {
            Some(key) => self.dotted(key),
            None => self.name.clone(),
        };
        let offset = self.source.position_of(&key).unwrap_or(self.span.start);
        self.source.error_at(offset, Some(key), &e.message)
    }
}
